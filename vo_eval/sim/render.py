"""Exact ray casting of the room into a pinhole camera: colour and depth.

Each pixel ``(u, v)`` (integer coordinates are pixel centres, as in OpenCV) has the
camera-frame ray ``d = ((u − cx)/fx, (v − cy)/fy, 1)``. Because ``d_z = 1``, the ray
parameter ``t`` of a hit *is* the depth along the optical axis that a Kinect reports.
All planes are axis-aligned in the world, so ``t = (c − o_a) / D_a`` per axis ``a``:
one reciprocal per axis and frame, then multiplications. Boxes are slabs, culled to
their projected rectangle. All per-pixel work is float32.

Texture filtering (``camera.antialias``): a camera pixel integrates the light over its
footprint on the surface, which on the floor seen at a grazing angle spans several texels
along the line of sight (Δ per image row ≈ z²/(h f_y), 8 texels at 4 m). Point sampling
that aliases. With anti-aliasing every minified pixel averages ``n`` probes spread along
the major axis of its footprint (the Jacobian of the texture coordinates in the pixel),
each a trilinear lookup in the face's mip chain at the level whose texel matches the
probe spacing (``n`` = anisotropy rounded up to a power of two, at most
:data:`MAX_PROBES`); magnified pixels keep the plain bilinear lookup.

Camera mounting: ``p_base_level = R(pitch, roll) · p_cam + offset`` with vo-eval's
convention (:func:`vo_eval.vo.features.camera_to_base_rotation`; level frame x right,
y down, z forward), and the level frame is turned into ROS ``base_link`` axes
(x forward, y left, z up) by :data:`LEVEL_TO_BASE_LINK`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval.config import ExtrinsicConfig
from vo_eval.errors import ConfigError
from vo_eval.sim.config import CameraSimConfig
from vo_eval.sim.scene import MIP_LEVELS, Scene
from vo_eval.vo.features import camera_to_base_rotation

F32 = np.float32
Rect = tuple[slice, slice]  # rows, columns
# Columns: level x (right) → −y_base, level y (down) → −z_base, level z (forward) → x_base.
LEVEL_TO_BASE_LINK = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
MAX_PROBES = 4  # probes per pixel along its footprint's major axis
_ROW = 1024  # pixels per row of the maps of a probe lookup


def extrinsic_of(cam: CameraSimConfig) -> ExtrinsicConfig:
    """The camera mounting in vo-eval's ``[camera.extrinsic]`` form (level base frame)."""
    return ExtrinsicConfig(
        pitch_rad=cam.pitch_rad,
        roll_rad=cam.roll_rad,
        offset_m=(0.0 - cam.left_m, 0.0 - cam.height_m, cam.forward_m),  # no "-0.0" in files
    )


def camera_in_base(cam: CameraSimConfig) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(R, p)``: camera-optical → ``base_link`` rotation (3, 3) and camera centre (3,) in m."""
    rot = LEVEL_TO_BASE_LINK @ camera_to_base_rotation(extrinsic_of(cam))
    return rot, np.array([cam.forward_m, cam.left_m, cam.height_m])


def camera_in_world(
    cam: CameraSimConfig, pose: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(R_wc, o)`` of the camera for base pose ``(x, y, yaw)``."""
    r_bc, p_bc = camera_in_base(cam)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    r_wb = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return r_wb @ r_bc, np.array([pose[0], pose[1], 0.0]) + r_wb @ p_bc


@dataclass(frozen=True)
class Hit:
    """Per-pixel result of casting one frame; all (H, W).

    Attributes:
        depth_m: float32 depth along the optical axis.
        face: uint8 face id (see :mod:`vo_eval.sim.scene`).
        cos_incidence: float32 |cos| of the angle between the ray and the face normal.
        map_x, map_y: float32 texture atlas coordinates for ``cv2.remap``.
        minified: (k,) flat indices of the pixels whose footprint may exceed one texel
            (empty when the camera does not anti-alias).
        footprint: (4, k) float32 ``∂(map_x, map_y)/∂u`` then ``∂(map_x, map_y)/∂v`` of
            those pixels (texels per pixel).
    """

    depth_m: NDArray[np.float32]
    face: NDArray[np.uint8]
    cos_incidence: NDArray[np.float32]
    map_x: NDArray[np.float32]
    map_y: NDArray[np.float32]
    minified: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    footprint: NDArray[np.float32] = field(
        default_factory=lambda: np.zeros((4, 0), dtype=np.float32)
    )


class Renderer:
    """Casts the scene for a camera; build once per trial, call :meth:`cast` per frame."""

    def __init__(self, cam: CameraSimConfig, scene: Scene) -> None:
        if len(scene.face_axis) > 256:
            raise ConfigError(
                f"room.boxes: at most {(256 - 6) // 6} boxes, got {len(scene.box_lo)}"
            )
        self.cam = cam
        self.scene = scene
        # Ray components are separable: rx depends on the column, ry on the row.
        self.rx = (np.arange(cam.width_px) - cam.cx) / cam.fx
        self.ry = (np.arange(cam.height_px) - cam.cy) / cam.fy
        norm2 = self.rx[None, :] ** 2 + self.ry[:, None] ** 2 + 1.0
        self.inv_norm = (1.0 / np.sqrt(norm2)).astype(F32)

    def _affine(self, coef: NDArray[np.float64], rect: Rect | None = None) -> NDArray[np.float32]:
        """``coef · (rx, ry, 1)`` over the image or a rectangle of it, in one float32 pass."""
        rows_sl, cols_sl = rect if rect is not None else (slice(None), slice(None))
        cols = (coef[0] * self.rx[cols_sl] + coef[2]).astype(F32)
        rows = (coef[1] * self.ry[rows_sl]).astype(F32)
        return np.asarray(rows[:, None] + cols[None, :], dtype=F32)

    def project(
        self, pose: NDArray[np.float64], points_w: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Pixel ``(u, v)`` and depth ``z`` (k, 3) of world points (k, 3) for base pose ``pose``."""
        return self._project(*camera_in_world(self.cam, pose), points_w)

    def _project(
        self, r_wc: NDArray[np.float64], o: NDArray[np.float64], points_w: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        pc = (np.asarray(points_w, dtype=np.float64) - o) @ r_wc
        z = pc[:, 2]
        return np.stack(
            [self.cam.fx * pc[:, 0] / z + self.cam.cx, self.cam.fy * pc[:, 1] / z + self.cam.cy, z],
            axis=1,
        )

    def _rect(
        self, r_wc: NDArray[np.float64], o: NDArray[np.float64], corners: NDArray[np.float64]
    ) -> Rect | None:
        """Image rectangle that can see the convex polygon ``corners`` (None: not visible)."""
        p = self._project(r_wc, o, corners)
        h, w = self.cam.height_px, self.cam.width_px
        if np.all(p[:, 2] <= 1e-6):
            return None
        if np.any(p[:, 2] <= 1e-6):  # straddles the camera plane: no finite bound
            return slice(0, h), slice(0, w)
        u0, u1 = int(np.floor(p[:, 0].min())), int(np.ceil(p[:, 0].max())) + 1
        v0, v1 = int(np.floor(p[:, 1].min())), int(np.ceil(p[:, 1].max())) + 1
        u0, u1, v0, v1 = max(u0, 0), min(u1, w), max(v0, 0), min(v1, h)
        if u0 >= u1 or v0 >= v1:
            return None
        return slice(v0, v1), slice(u0, u1)

    def cast(self, pose: NDArray[np.float64]) -> Hit:
        """Cast every pixel for base pose ``(x, y, yaw)`` (world, m and rad).

        Works in inverse depth ``w = 1/t``: for the plane ``X_a = c`` it is
        ``D_a / (c − o_a)``, affine in the pixel, as is every edge test of a face
        (``P_b ≥ β ⇔ D_b − (β − o_b) w ≥ 0`` for ``w > 0``). The nearest surface has the
        largest ``w``.
        """
        r_wc, o = camera_in_world(self.cam, pose)
        sc = self.scene
        d = [self._affine(r_wc[a]) for a in range(3)]
        # The room seen from inside: per axis the exit plane is the one on D_a's side,
        # the one with positive (hence the larger) inverse depth.
        inv_w = []
        for a in range(3):
            w_lo = self._affine(r_wc[a] / (sc.room_lo[a] - o[a]))
            w_hi = self._affine(r_wc[a] / (sc.room_hi[a] - o[a]))
            np.maximum(w_lo, w_hi, out=w_lo)
            inv_w.append(w_lo)
        on_y = inv_w[1] > inv_w[0]
        w_max = np.maximum(inv_w[0], inv_w[1])
        on_z = inv_w[2] > w_max
        np.maximum(w_max, inv_w[2], out=w_max)
        on_y &= ~on_z
        on_x = ~(on_y | on_z)
        side = (on_x & (d[0] > 0)) | (on_y & (d[1] > 0)) | (on_z & (d[2] > 0))
        face = (on_y.view(np.uint8) * np.uint8(2) + on_z.view(np.uint8) * np.uint8(4)) + side.view(
            np.uint8
        )
        masks = (on_x, on_z)
        for b, (lo, hi) in enumerate(zip(sc.box_lo, sc.box_hi, strict=True)):
            for a in range(3):
                # Only the face on the camera's side of the box can be seen.
                if o[a] < lo[a]:
                    self._face(r_wc, o, lo, hi, a, 0, 6 + 6 * b + 2 * a, w_max, face, masks)
                elif o[a] > hi[a]:
                    self._face(r_wc, o, lo, hi, a, 1, 6 + 6 * b + 2 * a + 1, w_max, face, masks)
        t = np.reciprocal(w_max)
        px, py, pz = (np.asarray(F32(o[a]) + t * d[a], dtype=F32) for a in range(3))
        u_coord = px
        np.copyto(u_coord, py, where=on_x)
        v_coord = np.negative(pz)
        np.copyto(v_coord, py, where=on_z)
        d_normal = d[1]
        np.copyto(d_normal, d[0], where=on_x)
        np.copyto(d_normal, d[2], where=on_z)
        cos_inc = np.abs(d_normal)
        cos_inc *= self.inv_norm
        inv_texel = F32(1.0 / sc.texel_m)
        u_coord *= inv_texel
        u_coord += np.take(sc.off_x, face)
        v_coord *= inv_texel
        v_coord += np.take(sc.off_y, face)
        if not self.cam.antialias:
            return Hit(depth_m=t, face=face, cos_incidence=cos_inc, map_x=u_coord, map_y=v_coord)
        # A pixel's footprint is at most t / (f cos_incidence) long (see _footprint):
        # only pixels where that exceeds a texel can need more than one lookup.
        f_texel = F32(min(self.cam.fx, self.cam.fy) * sc.texel_m)
        minified = np.flatnonzero(t > f_texel * cos_inc)
        return Hit(
            depth_m=t,
            face=face,
            cos_incidence=cos_inc,
            map_x=u_coord,
            map_y=v_coord,
            minified=minified,
            footprint=self._footprint(r_wc, t, face, minified),
        )

    def _footprint(
        self,
        r_wc: NDArray[np.float64],
        t: NDArray[np.float32],
        face: NDArray[np.uint8],
        pixels: NDArray[np.intp],
    ) -> NDArray[np.float32]:
        """``∂(map_x, map_y)/∂(u, v)`` (4, k) at flat ``pixels``, exact for the plane hit.

        The hit ``P = o + t D`` on the plane ``X_a = c`` moves with the pixel as
        ``∂P/∂u = t (∂D/∂u − D (∂D_a/∂u) / D_a)``, ``∂D/∂u = R[:, 0] / f_x`` (v: column 1,
        f_y): the oblique projection along the ray onto the plane of a vector of length
        ``1/f``, hence at most ``t / (f cos_incidence)`` long. The texture coordinates are
        two components of P over the texel size.
        """
        row, col = np.divmod(pixels, self.cam.width_px)
        rx, ry = self.rx.astype(F32)[col], self.ry.astype(F32)[row]
        r32 = r_wc.astype(F32)
        d = [r32[a, 0] * rx + r32[a, 1] * ry + r32[a, 2] for a in range(3)]  # world ray
        axis = np.take(self.scene.face_axis, face.reshape(-1)[pixels]).astype(np.uint8)
        on_x, on_z = axis == 0, axis == 2
        d_normal = np.where(on_x, d[0], np.where(on_z, d[2], d[1]))
        tk = t.reshape(-1)[pixels] / d_normal
        out = np.empty((4, pixels.shape[0]), dtype=F32)
        for c, f in ((0, self.cam.fx), (1, self.cam.fy)):
            q = np.take(r32[:, c], axis)  # ∂D_a/∂u · f
            tq = tk * F32(1.0 / (f * self.scene.texel_m))
            scale = t.reshape(-1)[pixels] * F32(1.0 / (f * self.scene.texel_m))
            # ∂P_b/∂u = t (R[b, c] − D_b (∂D_a/∂u)/D_a) / f for the two in-plane axes b.
            g0 = r32[0, c] * scale - d[0] * q * tq
            g1 = r32[1, c] * scale - d[1] * q * tq
            g2 = r32[2, c] * scale - d[2] * q * tq
            # map_x: y on faces normal to x, else x; map_y: y on faces normal to z, else −z.
            out[2 * c] = np.where(on_x, g1, g0)
            out[2 * c + 1] = np.where(on_z, g1, -g2)
        return out

    def _face(
        self,
        r_wc: NDArray[np.float64],
        o: NDArray[np.float64],
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        axis: int,
        side: int,
        face_id: int,
        w_max: NDArray[np.float32],
        face: NDArray[np.uint8],
        masks: tuple[NDArray[np.bool_], NDArray[np.bool_]],
    ) -> None:
        """Draw one box face (the rectangle ``X_axis = lo|hi`` within the box) where nearer.

        Updates ``w_max``, ``face`` and the per-pixel "normal is x / z" ``masks`` in place.
        """
        c = (lo, hi)[side][axis]
        others = [b for b in range(3) if b != axis]
        corners = np.empty((4, 3))
        corners[:, axis] = c
        corners[:, others[0]] = [lo[others[0]], hi[others[0]], hi[others[0]], lo[others[0]]]
        corners[:, others[1]] = [lo[others[1]], lo[others[1]], hi[others[1]], hi[others[1]]]
        rect = self._rect(r_wc, o, corners)
        if rect is None:
            return
        coef_w = r_wc[axis] / (c - o[axis])
        w = self._affine(coef_w, rect)
        w_sub = w_max[rect]
        hit = w > w_sub
        for b in others:
            hit &= self._affine(r_wc[b] - (lo[b] - o[b]) * coef_w, rect) >= 0  # P_b ≥ lo_b
            hit &= self._affine((hi[b] - o[b]) * coef_w - r_wc[b], rect) >= 0  # P_b ≤ hi_b
        if not hit.any():
            return
        np.copyto(w_sub, w, where=hit)
        face[rect][hit] = face_id
        masks[0][rect][hit] = axis == 0
        masks[1][rect][hit] = axis == 2


def _lookup(
    atlas: NDArray[np.uint8], map_x: NDArray[np.float32], map_y: NDArray[np.float32]
) -> NDArray[np.uint8]:
    out = cv2.remap(
        atlas, map_x, map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
    )
    return np.asarray(out, dtype=np.uint8)


def shade(hit: Hit, scene: Scene) -> NDArray[np.uint8]:
    """Colour image (H, W, 3) uint8 BGR: bilinear lookup of the texture atlas, and for
    the minified pixels of an anti-aliased hit, the mean of probes along the footprint
    (module docstring)."""
    out = _lookup(scene.atlas, hit.map_x, hit.map_y)
    jac = hit.footprint
    len2_u = jac[0] * jac[0] + jac[1] * jac[1]
    len2_v = jac[2] * jac[2] + jac[3] * jac[3]
    along_u = len2_u >= len2_v
    major2 = np.where(along_u, len2_u, len2_v)
    keep = np.flatnonzero(major2 > 1.0)  # within a texel a pixel, bilinear is the mean
    if keep.size == 0:
        return out
    sel = hit.minified[keep]
    along_u = along_u[keep]
    major = np.sqrt(major2[keep])
    minor = np.sqrt(np.where(along_u, len2_v[keep], len2_u[keep]))
    with np.errstate(divide="ignore"):
        probes = np.ceil(np.minimum(major / minor, MAX_PROBES)).astype(np.intp)
    lod = np.clip(np.log2(major / probes), 0.0, MIP_LEVELS - 1.0)
    ax = np.where(along_u, jac[0, keep], jac[2, keep])
    ay = np.where(along_u, jac[1, keep], jac[3, keep])
    mx, my = hit.map_x.reshape(-1)[sel], hit.map_y.reshape(-1)[sel]
    face = hit.face.reshape(-1)[sel].astype(np.intp)
    flat = out.reshape(-1, 3)
    # Groups of equal probe count; level 0 alone (lod 0) needs one lookup per probe.
    group = 2 * probes + (lod > 0)
    for key in np.flatnonzero(np.bincount(group)).tolist():
        g = np.flatnonzero(group == key)
        n, trilinear = divmod(key, 2)
        flat[sel[g]] = _probe_mean(
            scene, mx[g], my[g], ax[g], ay[g], lod[g], face[g], n, bool(trilinear)
        )
    return out


def _probe_mean(
    scene: Scene,
    mx: NDArray[np.float32],
    my: NDArray[np.float32],
    ax: NDArray[np.float32],
    ay: NDArray[np.float32],
    lod: NDArray[np.float64],
    face: NDArray[np.intp],
    n: int,
    trilinear: bool,
) -> NDArray[np.uint8]:
    """(k, 3) mean of ``n`` trilinear probes at ``(mx, my) + ((i + ½)/n − ½)(ax, ay)``
    (bilinear in level 0 when not ``trilinear``: every ``lod`` is 0)."""
    k = mx.shape[0]
    # cv2.remap takes maps below 32767 in each dimension: look up in rows of _ROW.
    pad = -k % _ROW
    px, py, pax, pay = (np.pad(a, (0, pad), mode="edge") for a in (mx, my, ax, ay))
    plod = np.pad(lod, (0, pad), mode="edge")
    pface = np.pad(face, (0, pad), mode="edge")
    lo = np.floor(plod).astype(np.intp)
    hi = np.minimum(lo + 1, MIP_LEVELS - 1)
    frac = (plod - lo).astype(F32).reshape(-1, _ROW, 1)
    acc = np.zeros(((k + pad) // _ROW, _ROW, 3), dtype=F32)
    levels = ((lo, F32(1.0) - frac), (hi, frac)) if trilinear else ((lo, F32(1.0)),)
    for level, weight in levels:
        scale = np.exp2(-level).astype(F32)
        bx = (px * scale + scene.mip_off_x[pface, level]).reshape(-1, _ROW)
        by = (py * scale + scene.mip_off_y[pface, level]).reshape(-1, _ROW)
        sx, sy = (pax * scale).reshape(-1, _ROW), (pay * scale).reshape(-1, _ROW)
        total = np.zeros(acc.shape, dtype=np.uint16)
        for i in range(n):
            step = F32((i + 0.5) / n - 0.5)
            total += _lookup(scene.mip_atlas, bx + step * sx, by + step * sy)
        acc += total * weight
    return np.asarray(np.rint(acc.reshape(-1, 3)[:k] / F32(n)), dtype=np.uint8)
