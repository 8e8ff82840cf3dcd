"""Planar differential-drive motion: exact arcs of constant (v, ω).

The motion of the base frame (ROS ``base_link`` on the floor, world z-up) is a chain
of segments of constant forward speed ``v`` and turn rate ``ω`` — exact circular arcs.
With the default :attr:`ArcModel.CIRCULAR` each frame interval is one segment, so the
motion between two frames is exactly the 1-pt model's arc (E15/E18): heading change
``θ12 = ω Δt`` and chord ``L = v Δt · sinc(θ12/2)`` along the mid-heading. With
:attr:`ArcModel.VARYING_WHEEL_SPEEDS` each interval is split into substeps whose wheel
speeds ripple around the interval's mean, so the chord leaves the mid-heading direction
and the model error becomes visible.

Poses are ``(x_m, y_m, yaw_rad)`` in the world; yaw > 0 is a left (CCW) turn.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from vo_eval.errors import ConfigError, InputError
from vo_eval.io.tum import read_tum_trajectory
from vo_eval.sim.config import ArcModel, RoomConfig, SimConfig, TrajectoryConfig, TrajectoryKind

_MAX_STEPS = 1_000_000
_CREEP = 0.02  # fraction of the cruise rate kept near the end so a profile always finishes


@dataclass(frozen=True)
class Motion:
    """Exact planar motion of the base frame.

    Attributes:
        seg_t_s: (m+1,) segment boundaries, s since the first frame.
        v_m_s: (m,) forward speed per segment.
        omega_rad_s: (m,) turn rate per segment, > 0 turns left.
        seg_pose: (m+1, 3) ``x_m, y_m, yaw_rad`` at the boundaries (world; yaw unwrapped).
        frame_t_s: (n,) frame times, s since the first frame (a subset of ``seg_t_s``).
    """

    seg_t_s: NDArray[np.float64]
    v_m_s: NDArray[np.float64]
    omega_rad_s: NDArray[np.float64]
    seg_pose: NDArray[np.float64]
    frame_t_s: NDArray[np.float64]

    def pose_at(self, t_s: NDArray[np.float64]) -> NDArray[np.float64]:
        """Exact ``(k, 3)`` poses at times ``t_s`` (s); held constant outside the motion."""
        t = np.clip(np.asarray(t_s, dtype=np.float64), self.seg_t_s[0], self.seg_t_s[-1])
        i = np.clip(np.searchsorted(self.seg_t_s, t, side="right") - 1, 0, len(self.v_m_s) - 1)
        return arc_end(self.seg_pose[i], self.v_m_s[i], self.omega_rad_s[i], t - self.seg_t_s[i])

    @property
    def frame_pose(self) -> NDArray[np.float64]:
        """``(n, 3)`` poses at the frame times."""
        return self.pose_at(self.frame_t_s)

    @property
    def duration_s(self) -> float:
        return float(self.seg_t_s[-1] - self.seg_t_s[0])


def arc_end(
    pose: NDArray[np.float64],
    v_m_s: NDArray[np.float64],
    omega_rad_s: NDArray[np.float64],
    dt_s: NDArray[np.float64],
) -> NDArray[np.float64]:
    """End poses ``(k, 3)`` of arcs of constant ``(v, ω)`` lasting ``dt_s`` from ``pose``.

    The chord ``v dt sinc(ω dt / 2)`` points along the mid-heading (the E15 form);
    ``np.sinc`` keeps it exact and smooth through ω = 0.
    """
    dtheta = omega_rad_s * dt_s
    chord = v_m_s * dt_s * np.sinc(dtheta / (2.0 * np.pi))
    mid = pose[..., 2] + 0.5 * dtheta
    return np.stack(
        [
            pose[..., 0] + chord * np.cos(mid),
            pose[..., 1] + chord * np.sin(mid),
            pose[..., 2] + dtheta,
        ],
        axis=-1,
    )


def chain(
    start: tuple[float, float, float],
    v_m_s: NDArray[np.float64],
    omega_rad_s: NDArray[np.float64],
    dt_s: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Poses ``(m+1, 3)`` at the boundaries of consecutive arcs starting at ``start``."""
    m = len(v_m_s)
    dtheta = omega_rad_s * dt_s
    yaw = start[2] + np.concatenate([[0.0], np.cumsum(dtheta)])
    chord = v_m_s * dt_s * np.sinc(dtheta / (2.0 * np.pi))
    mid = yaw[:m] + 0.5 * dtheta
    x = start[0] + np.concatenate([[0.0], np.cumsum(chord * np.cos(mid))])
    y = start[1] + np.concatenate([[0.0], np.cumsum(chord * np.sin(mid))])
    return np.stack([x, y, yaw], axis=1)


def frame_times_s(n: int, fps: float) -> NDArray[np.float64]:
    """Frame times on a µs grid, so that the written stamps are the simulated ones."""
    us = np.round(np.arange(n) * (1e6 / fps))
    return us / 1e6


def _profile(
    total: float, cruise: float, accel: float, dt: float, limit: Callable[[float], float]
) -> list[float]:
    """Per-interval rates that cover ``total`` (≥ 0) with accel/brake limits.

    ``limit(s)`` caps the rate at progress ``s`` (e.g. the turn-rate limit in a curve).
    Starts and ends at rest; the last interval is shortened in rate to land on ``total``.
    """
    rates: list[float] = []
    s, rate = 0.0, 0.0
    creep = _CREEP * cruise
    while total - s > 1e-12:
        if len(rates) > _MAX_STEPS:
            raise ConfigError(f"trajectory needs more than {_MAX_STEPS} frames; check its speeds")
        brake = math.sqrt(2.0 * accel * max(total - s - rate * dt, 0.0))
        target = min(cruise, limit(s), brake)
        rate = min(max(target, creep), rate + accel * dt)
        if s + rate * dt > total:
            rate = (total - s) / dt
        rates.append(rate)
        s += rate * dt
    return rates


def _curvature_fn(cfg: TrajectoryConfig) -> tuple[float, Callable[[float], float]]:
    """Total length and curvature κ(s) (1/m, > 0 left) of a path-following trajectory."""
    if cfg.kind is TrajectoryKind.STRAIGHT:
        return cfg.length_m, lambda s: 0.0
    if cfg.kind is TrajectoryKind.SLALOM:
        k = 2.0 * math.pi / cfg.slalom_wavelength_m
        kappa0 = cfg.slalom_amplitude_m * k * k  # κ = K cos(ks) → lateral amplitude K/k²
        return cfg.length_m, lambda s: kappa0 * math.cos(k * s)
    # Oval: half straight, half circle, straight, half circle, half straight.
    a = cfg.oval_straight_m
    radius = (cfg.length_m - 2.0 * a) / (2.0 * math.pi)
    turn = math.pi * radius
    edges = np.array([a / 2, a / 2 + turn, 1.5 * a + turn, 1.5 * a + 2 * turn])
    ramp = min(cfg.curvature_ramp_m, a / 2, turn / 2)

    def kappa(s: float) -> float:
        # A linear ramp centred on each edge keeps ∫κ ds of every turn exactly π.
        weights = np.clip((s - edges) / ramp + 0.5, 0.0, 1.0) if ramp > 0 else (s >= edges) * 1.0
        inside = weights[0] - weights[1] + weights[2] - weights[3]
        return float(inside) / radius

    return cfg.length_m, kappa


def _planned_steps(cfg: SimConfig, dt: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-interval arc length (m) and heading change (rad) of the planned motion.

    Planned with the nominal interval ``dt``; the caller divides by the actual (µs-grid)
    intervals, so the totals (length, 360°) come out exact.
    """
    tr = cfg.trajectory
    if tr.kind is TrajectoryKind.STATIONARY:
        n = max(1, round(tr.duration_s / dt))
        return np.zeros(n), np.zeros(n)
    if tr.kind is TrajectoryKind.ROTATE_IN_PLACE:
        rate = min(tr.rotation_rate_rad_s, tr.max_turn_rate_rad_s)
        w = np.asarray(
            _profile(abs(tr.rotation_rad), rate, tr.angular_accel_rad_s2, dt, lambda s: rate)
        )
        return np.zeros_like(w), math.copysign(dt, tr.rotation_rad) * w
    total, kappa = _curvature_fn(tr)

    def limit(s: float) -> float:
        k = abs(kappa(s))
        return tr.max_turn_rate_rad_s / k if k > 1e-12 else math.inf

    ds = dt * np.asarray(_profile(total, tr.speed_m_s, tr.accel_m_s2, dt, limit))
    s_mid = np.cumsum(ds) - 0.5 * ds
    return ds, ds * np.array([kappa(s) for s in s_mid])


def _file_steps(
    tr: TrajectoryConfig, dt: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], tuple[float, float, float]]:
    """Arc length and heading change per interval that follow a TUM file's path, and its start pose.

    The file is resampled at the frame rate (linear position, linear unwrapped yaw);
    each interval becomes the arc with the file's heading change whose chord is the
    file's displacement projected on the mid-heading (a wheeled robot cannot slide).
    """
    traj = read_tum_trajectory(Path(tr.file))
    if len(traj) < 2:
        raise InputError(f"{tr.file}: a trajectory needs at least 2 poses")
    t = (traj.stamp_ns - traj.stamp_ns[0]) / 1e9
    q = traj.quat_xyzw
    yaw = np.unwrap(
        np.arctan2(
            2 * (q[:, 3] * q[:, 2] + q[:, 0] * q[:, 1]), 1 - 2 * (q[:, 1] ** 2 + q[:, 2] ** 2)
        )
    )
    n = math.floor(t[-1] / dt) + 1
    ts = frame_times_s(n, 1.0 / dt)
    x, y, psi = (np.interp(ts, t, c) for c in (traj.position_m[:, 0], traj.position_m[:, 1], yaw))
    dpsi = np.diff(psi)
    mid = psi[:-1] + 0.5 * dpsi
    chord = np.diff(x) * np.cos(mid) + np.diff(y) * np.sin(mid)
    return chord / np.sinc(dpsi / (2 * np.pi)), dpsi, (float(x[0]), float(y[0]), float(psi[0]))


def _ripple(
    cfg: TrajectoryConfig,
    v: NDArray[np.float64],
    omega: NDArray[np.float64],
    dts: NDArray[np.float64],
    rng: np.random.Generator,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Split each interval into substeps whose wheel speeds ripple (zero mean) around it.

    Each wheel gets ``A sin(2π τ/Δt + φ)`` with its own random phase, sampled at the
    substep midpoints (which sum to zero), so the mean wheel speeds — and the heading
    change of the interval — are unchanged but the path inside it is not a circle.
    """
    n, k = len(v), cfg.substeps
    half_b = 0.5 * cfg.wheel_base_m
    moving = (np.abs(v) + half_b * np.abs(omega)) > 0
    phase = rng.uniform(0.0, 2.0 * np.pi, size=(n, 2))
    tau = (np.arange(k) + 0.5) / k
    amp = cfg.wheel_speed_ripple_m_s * moving[:, None]
    ripple_r = amp * np.sin(2 * np.pi * tau[None, :] + phase[:, :1])
    ripple_l = amp * np.sin(2 * np.pi * tau[None, :] + phase[:, 1:])
    vr = (v + half_b * omega)[:, None] + ripple_r
    vl = (v - half_b * omega)[:, None] + ripple_l
    sub_v = 0.5 * (vr + vl)
    sub_w = (vr - vl) / cfg.wheel_base_m
    sub_dt = np.repeat(dts / k, k)
    return sub_v.ravel(), sub_w.ravel(), sub_dt


def build_motion(cfg: SimConfig, rng: np.random.Generator) -> Motion:
    """The exact motion of one trial (lead-in, planned path, lead-out), placed in the room."""
    sim, tr = cfg.simulation, cfg.trajectory
    dt = 1.0 / sim.fps
    start = (tr.start_x_m, tr.start_y_m, tr.start_heading_rad)
    if tr.kind is TrajectoryKind.TUM_FILE:
        ds, dth, file_start = _file_steps(tr, dt)
        start = file_start if not tr.center_in_room else (0.0, 0.0, file_start[2])
    else:
        ds, dth = _planned_steps(cfg, dt)
    n_in, n_out = round(sim.lead_in_s * sim.fps), round(sim.lead_out_s * sim.fps)
    ds = np.concatenate([np.zeros(n_in), ds, np.zeros(n_out)])
    dth = np.concatenate([np.zeros(n_in), dth, np.zeros(n_out)])
    n_frames = len(ds) + 1
    if sim.max_frames:
        n_frames = min(n_frames, sim.max_frames)
        ds, dth = ds[: n_frames - 1], dth[: n_frames - 1]
    frame_t = frame_times_s(n_frames, sim.fps)
    dts = np.diff(frame_t)
    v, omega = ds / dts, dth / dts
    if tr.arc_model is ArcModel.VARYING_WHEEL_SPEEDS and len(v):
        sub_v, sub_w, sub_dt = _ripple(tr, v, omega, dts, rng)
        seg_t = np.concatenate([[0.0], np.cumsum(sub_dt)])
        seg_t[:: tr.substeps] = frame_t  # boundaries land exactly on the frame times
    else:
        sub_v, sub_w, sub_dt, seg_t = v, omega, dts, frame_t
    if not len(sub_v):  # a single frame: one resting segment of zero length
        sub_v, sub_w, sub_dt, seg_t = np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(2)
    poses = chain(start, sub_v, sub_w, np.diff(seg_t))
    if tr.center_in_room:
        poses = _centred(poses, cfg.room)
    return Motion(seg_t_s=seg_t, v_m_s=sub_v, omega_rad_s=sub_w, seg_pose=poses, frame_t_s=frame_t)


def _centred(poses: NDArray[np.float64], room: RoomConfig) -> NDArray[np.float64]:
    lo, hi = poses[:, :2].min(axis=0), poses[:, :2].max(axis=0)
    shift = np.array([room.size_x_m, room.size_y_m]) / 2 - (lo + hi) / 2
    out = poses.copy()
    out[:, :2] += shift
    return out


def frame_steps(poses: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per-interval ``(L_m, θ12_rad)`` between consecutive frame poses ``(n, 3)``.

    ``L`` is the chord projected on the mid-heading (signed; the 1-pt model's L).
    """
    dpsi = np.diff(poses[:, 2])
    mid = poses[:-1, 2] + 0.5 * dpsi
    d = np.diff(poses[:, :2], axis=0)
    return d[:, 0] * np.cos(mid) + d[:, 1] * np.sin(mid), dpsi
