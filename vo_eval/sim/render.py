"""Exact ray casting of the room into a pinhole camera: colour and depth.

Each pixel ``(u, v)`` (integer coordinates are pixel centres, as in OpenCV) has the
camera-frame ray ``d = ((u − cx)/fx, (v − cy)/fy, 1)``. Because ``d_z = 1``, the ray
parameter ``t`` of a hit *is* the depth along the optical axis that a Kinect reports.
All planes are axis-aligned in the world, so ``t = (c − o_a) / D_a`` per axis ``a``:
one reciprocal per axis and frame, then multiplications. Boxes are slabs, culled to
their projected rectangle. All per-pixel work is float32.

Camera mounting: ``p_base_level = R(pitch, roll) · p_cam + offset`` with vo-eval's
convention (:func:`vo_eval.features.camera_to_base_rotation`; level frame x right,
y down, z forward), and the level frame is turned into ROS ``base_link`` axes
(x forward, y left, z up) by :data:`LEVEL_TO_BASE_LINK`.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval.config import ExtrinsicConfig
from vo_eval.errors import ConfigError
from vo_eval.features import camera_to_base_rotation
from vo_eval.sim.config import CameraSimConfig
from vo_eval.sim.scene import Scene

F32 = np.float32
# Columns: level x (right) → −y_base, level y (down) → −z_base, level z (forward) → x_base.
LEVEL_TO_BASE_LINK = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def extrinsic_of(cam: CameraSimConfig) -> ExtrinsicConfig:
    """The camera mounting in vo-eval's ``[camera.extrinsic]`` form (level base frame)."""
    return ExtrinsicConfig(
        pitch_rad=cam.pitch_rad,
        roll_rad=cam.roll_rad,
        offset_m=(-cam.left_m, -cam.height_m, cam.forward_m),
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
    """

    depth_m: NDArray[np.float32]
    face: NDArray[np.uint8]
    cos_incidence: NDArray[np.float32]
    map_x: NDArray[np.float32]
    map_y: NDArray[np.float32]


class Renderer:
    """Casts the scene for a camera; build once per trial, call :meth:`cast` per frame."""

    def __init__(self, cam: CameraSimConfig, scene: Scene) -> None:
        if len(scene.face_axis) > 256:
            raise ConfigError(f"room.boxes: at most {(256 - 6) // 6} boxes, got {len(scene.box_lo)}")
        self.cam = cam
        self.scene = scene
        # Ray components are separable: rx depends on the column, ry on the row.
        self.rx = (np.arange(cam.width_px) - cam.cx) / cam.fx
        self.ry = (np.arange(cam.height_px) - cam.cy) / cam.fy
        norm2 = self.rx[None, :] ** 2 + self.ry[:, None] ** 2 + 1.0
        self.inv_norm = (1.0 / np.sqrt(norm2)).astype(F32)
        self.axis_lut = scene.face_axis.astype(np.uint8)

    def _affine(self, row: NDArray[np.float64], k: float = 1.0) -> NDArray[np.float32]:
        """``k · (row · (rx, ry, 1))`` over the image (H, W), in one float32 pass."""
        cols = (k * (row[0] * self.rx + row[2])).astype(F32)
        rows = (k * row[1] * self.ry).astype(F32)
        return rows[:, None] + cols[None, :]

    def project(self, pose: NDArray[np.float64], points_w: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pixel ``(u, v)`` and depth ``z`` (k, 3) of world points (k, 3) for base pose ``pose``."""
        r_wc, o = camera_in_world(self.cam, pose)
        pc = (np.asarray(points_w, dtype=np.float64) - o) @ r_wc
        z = pc[:, 2]
        return np.stack([self.cam.fx * pc[:, 0] / z + self.cam.cx, self.cam.fy * pc[:, 1] / z + self.cam.cy, z], axis=1)

    def _rect(self, pose: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]) -> tuple[slice, slice] | None:
        """Image rectangle that can see the box ``[lo, hi]`` (None: not visible)."""
        corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        p = self.project(pose, corners)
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
        """Cast every pixel for base pose ``(x, y, yaw)`` (world, m and rad)."""
        r_wc, o = camera_in_world(self.cam, pose)
        sc = self.scene
        # World ray directions D = R_wc · (rx, ry, 1), one (H, W) array per axis.
        d = [self._affine(r_wc[a]) for a in range(3)]
        pos = [da > 0 for da in d]
        # The room seen from inside: per axis, the inverse depth of the exit plane is
        # D_a / (bound − o_a) with the bound on D_a's side, i.e. the larger of the two
        # (both affine in the pixel); the visible plane has the largest inverse depth.
        w = [
            np.maximum(self._affine(r_wc[a], 1.0 / (sc.room_hi[a] - o[a])),
                       self._affine(r_wc[a], 1.0 / (sc.room_lo[a] - o[a])))
            for a in range(3)
        ]
        on_y = w[1] > w[0]
        w_max = np.maximum(w[0], w[1])
        on_z = w[2] > w_max
        np.maximum(w_max, w[2], out=w_max)
        t = F32(1.0) / w_max
        on_y &= ~on_z
        on_x = ~(on_y | on_z)
        side = (on_x & pos[0]) | (on_y & pos[1]) | (on_z & pos[2])
        face = on_y.view(np.uint8) * np.uint8(2) + on_z.view(np.uint8) * np.uint8(4) + side.view(np.uint8)
        boxes = False
        for b, (blo, bhi) in enumerate(zip(sc.box_lo, sc.box_hi, strict=True)):
            rect = self._rect(pose, blo, bhi)
            if rect is not None:
                boxes |= self._box(rect, b, blo - o, bhi - o, d, pos, t, face)
        if boxes:
            axis = np.take(self.axis_lut, face)
            on_x, on_z = axis == 0, axis == 2
        px, py, pz = (F32(o[a]) + t * d[a] for a in range(3))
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
        return Hit(depth_m=t, face=face, cos_incidence=cos_inc, map_x=u_coord, map_y=v_coord)

    def _box(
        self,
        rect: tuple[slice, slice],
        b: int,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        d: list[NDArray[np.float32]],
        pos: list[NDArray[np.bool_]],
        t: NDArray[np.float32],
        face: NDArray[np.uint8],
    ) -> bool:
        """Slab test of one box (camera-relative corners) inside ``rect``; updates t and face."""
        near: list[NDArray[np.float32]] = []
        far: list[NDArray[np.float32]] = []
        for a in range(3):
            inv = F32(1.0) / d[a][rect]
            t_lo, t_hi = F32(lo[a]) * inv, F32(hi[a]) * inv
            near.append(np.minimum(t_lo, t_hi))
            far.append(np.maximum(t_lo, t_hi))
        on_y = near[1] > near[0]
        t_near = np.maximum(near[0], near[1])
        on_z = near[2] > t_near
        np.maximum(t_near, near[2], out=t_near)
        on_y &= ~on_z
        on_x = ~(on_y | on_z)
        t_far = np.minimum(np.minimum(far[0], far[1]), far[2])
        t_sub = t[rect]
        hit = (t_near <= t_far) & (t_near > 0) & (t_near < t_sub)
        if not hit.any():
            return False
        # A ray entering an axis' slab with D > 0 comes in through its low plane (side 0).
        side = (on_x & ~pos[0][rect]) | (on_y & ~pos[1][rect]) | (on_z & ~pos[2][rect])
        f = on_y.view(np.uint8) * np.uint8(2) + on_z.view(np.uint8) * np.uint8(4) + side.view(np.uint8)
        f += np.uint8(6 + 6 * b)
        np.copyto(t_sub, t_near, where=hit)
        np.copyto(face[rect], f, where=hit)
        return True


def shade(hit: Hit, atlas: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Colour image (H, W, 3) uint8 BGR: bilinear lookup of the texture atlas."""
    out = cv2.remap(atlas, hit.map_x, hit.map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.asarray(out, dtype=np.uint8)
