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
        face: int16 face id (see :mod:`vo_eval.sim.scene`).
        cos_incidence: float32 |cos| of the angle between the ray and the face normal.
        map_x, map_y: float32 texture atlas coordinates for ``cv2.remap``.
    """

    depth_m: NDArray[np.float32]
    face: NDArray[np.int16]
    cos_incidence: NDArray[np.float32]
    map_x: NDArray[np.float32]
    map_y: NDArray[np.float32]


class Renderer:
    """Casts the scene for a camera; build once per trial, call :meth:`cast` per frame."""

    def __init__(self, cam: CameraSimConfig, scene: Scene) -> None:
        self.cam = cam
        self.scene = scene
        u = np.arange(cam.width_px, dtype=np.float64)
        v = np.arange(cam.height_px, dtype=np.float64)
        self.rx = np.broadcast_to(((u - cam.cx) / cam.fx).astype(F32)[None, :], (cam.height_px, cam.width_px))
        self.ry = np.broadcast_to(((v - cam.cy) / cam.fy).astype(F32)[:, None], (cam.height_px, cam.width_px))
        self.inv_norm = (1.0 / np.sqrt(self.rx.astype(np.float64) ** 2 + self.ry**2 + 1.0)).astype(F32)
        self.axis_lut = scene.face_axis.astype(np.int8)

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
        if np.any(p[:, 2] <= 1e-6):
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
        r = r_wc.astype(F32)
        # World ray directions, one (H, W) array per axis: D = R_wc · (rx, ry, 1).
        d = [r[a, 0] * self.rx + r[a, 1] * self.ry + r[a, 2] for a in range(3)]
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = [F32(1.0) / da for da in d]
        sc = self.scene
        # The room, seen from inside: the exit plane of its slab on each axis.
        t = face = None
        for a in range(3):
            pos = d[a] > 0
            lo, hi = F32(sc.room_lo[a] - o[a]), F32(sc.room_hi[a] - o[a])
            ta = np.where(pos, hi, lo) * inv[a]
            fa = (2 * a + pos).astype(np.int16)
            if t is None or face is None:
                t, face = ta, fa
            else:
                closer = ta < t
                t = np.where(closer, ta, t)
                face = np.where(closer, fa, face)
        assert t is not None and face is not None
        for b, (blo, bhi) in enumerate(zip(sc.box_lo, sc.box_hi, strict=True)):
            rect = self._rect(pose, blo, bhi)
            if rect is not None:
                self._box(rect, b, blo - o, bhi - o, d, inv, t, face)
        axis = self.axis_lut[face]
        on_x, on_z = axis == 0, axis == 2
        px, py, pz = (F32(o[a]) + t * d[a] for a in range(3))
        d_normal = np.where(on_x, d[0], np.where(on_z, d[2], d[1]))
        cos_inc = np.abs(d_normal) * self.inv_norm
        inv_texel = F32(1.0 / sc.texel_m)
        map_x = np.where(on_x, py, px) * inv_texel + sc.off_x[face]
        map_y = np.where(on_z, py, -pz) * inv_texel + sc.off_y[face]
        return Hit(depth_m=t, face=face, cos_incidence=cos_inc, map_x=map_x, map_y=map_y)

    def _box(
        self,
        rect: tuple[slice, slice],
        b: int,
        lo: NDArray[np.float64],
        hi: NDArray[np.float64],
        d: list[NDArray[np.float32]],
        inv: list[NDArray[np.float32]],
        t: NDArray[np.float32],
        face: NDArray[np.int16],
    ) -> None:
        """Slab test of one box (camera-relative corners) inside ``rect``; updates t, face."""
        near = far = near_face = None
        for a in range(3):
            ia, pos = inv[a][rect], d[a][rect] > 0
            t_lo, t_hi = F32(lo[a]) * ia, F32(hi[a]) * ia
            ta_near, ta_far = np.where(pos, t_lo, t_hi), np.where(pos, t_hi, t_lo)
            fa = (6 + 6 * b + 2 * a + (~pos)).astype(np.int16)  # entering through lo when D > 0
            if near is None or far is None or near_face is None:
                near, far, near_face = ta_near, ta_far, fa
            else:
                later = ta_near > near
                near = np.where(later, ta_near, near)
                near_face = np.where(later, fa, near_face)
                far = np.minimum(far, ta_far)
        assert near is not None and far is not None and near_face is not None
        t_sub, f_sub = t[rect], face[rect]
        hit = (near <= far) & (near > 0) & (near < t_sub)
        t_sub[hit] = near[hit]
        f_sub[hit] = near_face[hit]


def shade(hit: Hit, atlas: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """Colour image (H, W, 3) uint8 BGR: bilinear lookup of the texture atlas."""
    out = cv2.remap(atlas, hit.map_x, hit.map_y, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return np.asarray(out, dtype=np.uint8)
