"""Trajectories (vo_eval/sim/trajectory.py) and the mocap/odometry streams (streams.py)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from vo_eval.sim.config import SimConfig, sim_config_from_table
from vo_eval.sim.streams import mocap, wheel_distances, wheel_odometry
from vo_eval.sim.trajectory import Motion, build_motion, frame_steps

ROOT = Path(__file__).resolve().parents[1]


def motion(**trajectory: Any) -> tuple[SimConfig, Motion]:
    cfg = sim_config_from_table({"trajectory": trajectory}, "test")
    return cfg, build_motion(cfg, np.random.default_rng(0))


def check_limits(cfg: SimConfig, m: Motion) -> None:
    tr = cfg.trajectory
    dt = np.diff(m.seg_t_s)
    # (the frame clock is on a µs grid: intervals differ from 1/fps by up to 1e-5)
    assert m.v_m_s.max() <= tr.speed_m_s * (1 + 1e-4)
    assert np.abs(m.omega_rad_s).max() <= tr.max_turn_rate_rad_s * (1 + 1e-4)
    assert np.all(np.abs(np.diff(m.v_m_s)) / dt[1:] <= tr.accel_m_s2 * (1 + 1e-3))
    assert np.all(np.abs(np.diff(m.omega_rad_s)) / dt[1:] <= tr.angular_accel_rad_s2 * (1 + 1e-3))
    assert m.v_m_s[0] == 0 and m.v_m_s[-1] == 0  # starts and ends at rest


def test_paper_oval_length_frames_and_limits() -> None:
    cfg, m = motion(kind="oval")
    check_limits(cfg, m)
    length = float(np.sum(m.v_m_s * np.diff(m.seg_t_s)))
    assert length == pytest.approx(10.0, rel=1e-3)
    assert 760 <= len(m.frame_t_s) <= 840  # "about 800 frames"
    poses = m.frame_pose
    assert poses[-1, 2] - poses[0, 2] == pytest.approx(2 * math.pi, abs=1e-3)
    assert np.linalg.norm(poses[-1, :2] - poses[0, :2]) < 0.02  # the oval closes


@pytest.mark.parametrize("kind", ["straight", "slalom"])
def test_other_paths_respect_the_limits(kind: str) -> None:
    cfg, m = motion(kind=kind, length_m=4.0)
    check_limits(cfg, m)
    poses = m.frame_pose
    heading_change = np.abs(np.diff(poses[:, 2]))
    if kind == "straight":
        assert heading_change.max() == 0.0
        assert np.linalg.norm(poses[-1, :2] - poses[0, :2]) == pytest.approx(4.0, rel=1e-9)
    else:
        assert np.abs(m.omega_rad_s).max() > 0.3


def test_rotate_in_place_is_a_full_turn_without_translation() -> None:
    cfg, m = motion(kind="rotate_in_place")
    poses = m.frame_pose
    assert poses[-1, 2] - poses[0, 2] == pytest.approx(2 * math.pi, abs=1e-9)
    assert np.abs(poses[:, :2] - poses[0, :2]).max() < 1e-12
    assert np.abs(m.omega_rad_s).max() <= cfg.trajectory.rotation_rate_rad_s * (1 + 1e-4)
    assert np.all(np.abs(np.diff(m.omega_rad_s)) * cfg.simulation.fps <= 1.0 + 1e-3)


def level_coords(pose: np.ndarray, p_world: np.ndarray) -> np.ndarray:
    """World points (k, 2) in the level base frame ``[x right, z forward]`` at ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = p_world - pose[:2]
    fwd, left = c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]
    return np.stack([-left, fwd], axis=1)


def e18(p_prev: np.ndarray, length: float, theta: float) -> np.ndarray:
    """The paper's motion model E18: a static point seen after an arc (L, θ12)."""
    q = np.stack(
        [p_prev[:, 0] + length * math.sin(theta / 2), p_prev[:, 1] - length * math.cos(theta / 2)],
        axis=1,
    )
    rot = np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
    return np.asarray(q @ rot.T)


def test_circular_motion_is_explained_exactly_by_the_1pt_model() -> None:
    _, m = motion(kind="slalom", length_m=3.0)
    poses = m.frame_pose
    length, theta = frame_steps(poses)
    rng = np.random.default_rng(3)
    pts = rng.uniform(-3, 3, size=(50, 2)) + poses[0, :2]
    moving = np.flatnonzero(np.abs(theta) > 1e-3)
    assert len(moving) > 50
    for k in moving[::7]:
        p0, p1 = level_coords(poses[k], pts), level_coords(poses[k + 1], pts)
        assert np.abs(e18(p0, length[k], theta[k]) - p1).max() < 1e-12
    # E15 integrates (L, θ12) back into the poses: X ← X − L sin(Θ + θ/2) in x-right terms.
    heading = poses[0, 2] + np.concatenate([[0.0], np.cumsum(theta)])
    mid = heading[:-1] + theta / 2
    xy = poses[0, :2] + np.concatenate(
        [[[0.0, 0.0]], np.cumsum(length[:, None] * np.stack([np.cos(mid), np.sin(mid)], 1), 0)]
    )
    assert np.abs(xy - poses[:, :2]).max() < 1e-9


def test_varying_wheel_speeds_break_the_model_but_keep_the_heading_change() -> None:
    _, circ = motion(kind="slalom", length_m=3.0)
    _, vary = motion(
        kind="slalom", length_m=3.0, arc_model="varying_wheel_speeds", wheel_speed_ripple_m_s=0.05
    )
    _, th_c = frame_steps(circ.frame_pose)
    _, th_v = frame_steps(vary.frame_pose)
    assert np.allclose(th_c, th_v, atol=1e-12)  # zero-mean ripple: same θ12 per frame
    poses = vary.frame_pose
    length, theta = frame_steps(poses)
    pts = poses[0, :2] + np.array([[2.0, 1.0], [-1.0, 2.5]])
    k = len(theta) // 2
    resid = e18(level_coords(poses[k], pts), length[k], theta[k]) - level_coords(poses[k + 1], pts)
    assert np.abs(resid).max() > 1e-6  # the chord leaves the mid-heading: model error


def test_tum_file_path_is_followed(tmp_path: Path) -> None:
    t = np.arange(0, 20, 0.01)
    yaw = 0.3 * t
    x, y = np.sin(yaw) / 0.3 * 0.25, (1 - np.cos(yaw)) / 0.3 * 0.25  # circle of radius 0.83 m
    lines = [
        f"{1e9 + ti:.6f} {xi:.6f} {yi:.6f} 0 0 0 {math.sin(a / 2):.9f} {math.cos(a / 2):.9f}"
        for ti, xi, yi, a in zip(t, x, y, yaw, strict=True)
    ]
    path = tmp_path / "path.txt"
    path.write_text("\n".join(lines) + "\n")
    cfg, m = motion(kind="tum_file", file=str(path), center_in_room=False)
    poses = m.frame_pose
    n_in = round(cfg.simulation.lead_in_s * cfg.simulation.fps)
    tf = m.frame_t_s[n_in:] - m.frame_t_s[n_in]
    tf = tf[tf <= t[-1]]
    ref = np.interp(tf, t, x), np.interp(tf, t, y)
    got = poses[n_in : n_in + len(tf)]
    assert np.hypot(got[:, 0] - ref[0], got[:, 1] - ref[1]).max() < 0.01


def test_mocap_stream_rate_noise_and_clock() -> None:
    cfg = sim_config_from_table(
        {
            "trajectory": {"kind": "straight", "length_m": 2.0},
            "groundtruth": {
                "time_offset_s": 0.25,
                "position_noise_m": 0.0028,
                "heading_noise_rad": 0.002,
            },
        },
        "test",
    )
    m = build_motion(cfg, np.random.default_rng(0))
    gt = mocap(m, cfg.groundtruth, np.random.default_rng(1))
    assert np.allclose(np.diff(gt.t_s), 0.01, atol=1.1e-6)
    exact = m.pose_at(gt.t_s - 0.25)
    err = gt.pose - exact
    assert err[:, :2].std() == pytest.approx(0.0028, rel=0.05)
    assert err[:, 2].std() == pytest.approx(0.002, rel=0.1)
    assert gt.t_s[0] <= m.frame_t_s[0] + 0.25 and gt.t_s[-1] >= m.frame_t_s[-1] + 0.25


def test_wheel_odometry_is_exact_without_slip_and_noisy_with_it() -> None:
    cfg = sim_config_from_table({"trajectory": {"kind": "slalom", "length_m": 3.0}}, "test")
    m = build_motion(cfg, np.random.default_rng(0))
    b = cfg.trajectory.wheel_base_m
    d_r, d_l = wheel_distances(m, b)
    assert np.sum(0.5 * (d_r + d_l)) == pytest.approx(3.0, rel=1e-9)
    exact = wheel_odometry(
        m, dataclass_replace(cfg.odometry, slip_noise_frac=0.0), b, np.random.default_rng(0)
    )
    L_true, th_true = frame_steps(m.frame_pose)
    L_odo, th_odo = frame_steps(exact.pose)
    assert np.allclose(L_odo, L_true, atol=1e-12) and np.allclose(th_odo, th_true, atol=1e-12)
    noisy = wheel_odometry(m, cfg.odometry, b, np.random.default_rng(0))
    L_n, _ = frame_steps(noisy.pose)
    moving = L_true > 1e-3
    rel = (L_n[moving] - L_true[moving]) / L_true[moving]
    assert rel.std() == pytest.approx(0.02 / math.sqrt(2), rel=0.15)


def dataclass_replace(obj: Any, **changes: Any) -> Any:
    import dataclasses

    return dataclasses.replace(obj, **changes)
