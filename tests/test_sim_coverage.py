"""Monte Carlo over seeds: do the error bounds cover the simulated errors at the claimed rate?

Issue 3: "with the paper's noise, the bounds E2/E5/E6 cover the simulated feature-location
errors at the rate the model claims, and E24/E25 cover the per-frame VO errors".

The paper's noise is the simulator's default: Kinect disparity quantisation (E1,
``c = 1.4e-3 /m``) with ±1.5 raw steps of per-pixel fluctuation, image noise σ = 1.5 grey
levels. The run config is the one the simulator writes (``vo-eval.toml``), whose E2
factor is the one the injected noise implies: a reading is off by at most 1.5 + 0.5 = 2
disparity steps, i.e. ``dz = 2 Qz`` is a *maximum* bound, not the paper's
``4 Qz`` (which would cover everything twice over and so test nothing).

Measured 2026-12-13 (6 seeds × 4 poses of the 10 m oval, ≈ 8200 features; 5 seeds × 24
frames, ≈ 29 000 matches; FAST, 640×480):

- feature location, exact calibration: x 100 %, y 100 %, z 100 % within E5/E6/E2
  (largest |error| / bound 0.92, 0.64, 0.99). Half of dz covers only 67 % in z.
- feature location, calibration errors drawn within the paper's bounds (u0 ±3.6,
  v0 ±4.5, fx ±4.9, fy ±7.7 px) per seed: x 98.6 %, y 100 %, z 100 %.
- per frame (E24/E25 combined over the frame's matches, dL_k / dθ12,k): 100 % for
  unweighted and error-weighted, with median |error| / bound 0.02 (L) and 0.08 (θ12).
- per match (E24/E25): L 92 %, θ12 84 % (halving dz: 66 %, 77 %).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from vo_eval.config import CameraConfig, Config, Weighting, config_from_tables
from vo_eval.sim.config import SimConfig, sim_config_from_table
from vo_eval.sim.noise import max_depth_error_factor
from vo_eval.sim.render import Renderer, extrinsic_of
from vo_eval.sim.scene import build_scene
from vo_eval.sim.simulate import (
    DEPTH_SCALE,
    render_frame,
    trial_motion,
    trial_seed,
    trial_wheel_odometry,
    vo_eval_toml,
)
from vo_eval.sim.trajectory import frame_steps
from vo_eval.vo.bounds import correct_match_bounds
from vo_eval.vo.features import FeatureExtractor, Features, back_project, camera_to_base_rotation
from vo_eval.vo.kinematics import solve_one_point
from vo_eval.vo.matching import match_features
from vo_eval.vo.odometry import StepPrior, run_odometry

SEEDS = 6  # feature-location trials
VO_SEEDS = 5  # VO trials
VO_FRAMES = 24  # frames per VO trial
# The paper's calibration uncertainty (3σ, px), drawn uniformly within ± per trial.
PAPER_CALIBRATION = {"d_fx_px": 4.9, "d_fy_px": 7.7, "d_u0_px": 3.6, "d_v0_px": 4.5}
# Where in the oval each VO trial starts (fraction of its frames): straights and turns.
VO_STARTS = (0.25, 0.45, 0.7, 0.35, 0.6)
FloatArray = NDArray[np.float64]


def sim_config(index: int, calibration: bool) -> SimConfig:
    table: dict[str, Any] = {
        "simulation": {"name": f"coverage_{index}", "seed": trial_seed(7, index)},
        "trajectory": {"kind": "oval", "length_m": 10.0, "oval_straight_m": 2.0},
    }
    if calibration:
        table["vo"] = {**PAPER_CALIBRATION, "random_calibration_error": True}
    return sim_config_from_table(table, "test")


def run_config(sim: SimConfig, **sensor: float) -> Config:
    """The trial's ``vo-eval.toml``, with optional sensor overrides, and the paper's
    matching: these features are re-detected in every frame, one depth reading each,
    which is what E2/E5/E6 and E24/E25 describe."""
    tables = vo_eval_toml(sim)
    tables["sensor"].update(sensor)
    tables["matching"] = {"correspondence": "redetect"}
    return config_from_tables([("simulated", tables)])


def frame_features(sim: SimConfig, cfg: Config, pose: FloatArray, index: int) -> Features:
    """Features of the simulator's noisy render of frame ``index``, as the VO sees them."""
    bgr, raw = render_frame(sim, pose, index)
    extract = FeatureExtractor(cfg.features, cfg.camera, cfg.sensor)
    return extract(bgr, raw.astype(np.float32) / np.float32(DEPTH_SCALE))


# --- (a) feature location: E2 / E5 / E6 ------------------------------------------------


def location_ratios(calibration: bool) -> FloatArray:
    """(N, 3) |error| / bound per feature and axis (level base frame x, y, z).

    The error is the back-projected feature (noisy depth, the VO's intrinsics) minus the
    exact surface point under the same pixel (noise-free depth of the same pose, the true
    intrinsics), both levelled by the same extrinsic.
    """
    out = []
    for i in range(SEEDS):
        sim = sim_config(i, calibration)
        cfg = run_config(sim)
        cam = sim.camera
        true_cam = CameraConfig(fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, distortion=(0.0,) * 5)
        ext = extrinsic_of(cam)
        rot, offset = camera_to_base_rotation(ext), np.asarray(ext.offset_m)
        renderer = Renderer(cam, build_scene(sim.room))
        poses = trial_motion(sim).frame_pose
        for k in np.linspace(0, len(poses) - 1, 4).astype(int).tolist():
            feats = frame_features(sim, cfg, poses[k], k)
            assert len(feats) > 100
            col, row = np.rint(feats.uv_px).astype(np.intp).T  # FAST: integer corners
            z_true = renderer.cast(poses[k]).depth_m[row, col].astype(np.float64)
            xyz_true = back_project(feats.uv_px, z_true, true_cam) @ rot.T + offset
            out.append(np.abs(feats.xyz_m - xyz_true) / feats.err_m)
    return np.concatenate(out)


def test_e2_is_the_largest_error_the_injected_noise_makes() -> None:
    assert run_config(sim_config(0, False)).sensor.depth_error_factor == 2.0
    assert max_depth_error_factor(sim_config(0, False).depth_noise) == 2.0


def test_feature_location_bounds_cover_the_errors_exact_calibration() -> None:
    """With exact intrinsics every bound is a maximum bound: the claimed rate is 100 %.

    E2 is the largest depth error of a reading (2 Qz); x and y err only through z at the
    same pixel (``x = z (u − u0)/fx``), and E5/E6 contain that term plus the 1 px
    localisation term. The margin (1 %) is for two second-order effects: the bound is
    evaluated at the measured, not the true, depth, and raw depth is rounded to 0.2 mm.
    Halving dz would cover only ≈ 67 % in z (the errors spread over ±2 Qz), so the z
    assertion fails for a wrong E2 coefficient or factor.
    """
    ratio = location_ratios(calibration=False)
    rates = np.mean(ratio <= 1.0, axis=0)
    print(f"\nfeature location within bound, exact calibration ({len(ratio)} features): "
          f"x {rates[0]:.4f}, y {rates[1]:.4f}, z {rates[2]:.4f}; "
          f"max |error|/bound {np.round(ratio.max(axis=0), 3).tolist()}")  # fmt: skip
    assert np.all(rates >= 0.99), rates
    # The bound is tight, not vacuous: the largest depth error reaches most of it, and a
    # halved dz leaves a third of the features uncovered.
    assert ratio[:, 2].max() > 0.8
    assert np.mean(ratio[:, 2] <= 0.5) < 0.85


def test_feature_location_bounds_cover_the_errors_paper_calibration() -> None:
    """Calibration errors drawn uniformly within the paper's bounds, once per trial.

    z does not depend on the intrinsics: still a maximum bound (≥ 99 %). x and y now
    carry up to three independent bounded errors (depth, focal length, principal point)
    that E4 adds in quadrature; the quadrature sum of independent uniform errors covers
    their actual sum with probability ≥ ≈ 91 % (two equal terms: 91.4 %; many: the
    Gaussian's P(|n| ≤ √3 σ) = 91.7 %; one dominant term: 100 %). Asserted: ≥ 90 %.
    Half the x bound covers only 55 % (half the y bound 51 %), so an E5/E6 off by 2×
    fails.
    """
    ratio = location_ratios(calibration=True)
    rates = np.mean(ratio <= 1.0, axis=0)
    print(f"\nfeature location within bound, paper calibration errors ({len(ratio)} "
          f"features): x {rates[0]:.4f}, y {rates[1]:.4f}, z {rates[2]:.4f}")  # fmt: skip
    assert rates[2] >= 0.99, rates
    assert np.all(rates[:2] >= 0.90), rates


# --- (b) VO errors: E24 / E25 -----------------------------------------------------------


@dataclass(frozen=True)
class VoTrial:
    """One short VO trial: the features of its frames and the exact steps between them."""

    features: list[Features]
    stamps_ns: list[int]
    prior: list[tuple[float, float]]  # wheel odometry (L m, θ12 rad) per step
    length_true: FloatArray  # (n−1,) m
    theta_true: FloatArray  # (n−1,) rad


def vo_trial(index: int, **sensor: float) -> tuple[VoTrial, Config]:
    sim = sim_config(index, calibration=False)
    cfg = run_config(sim, **sensor)
    motion = trial_motion(sim)
    poses = motion.frame_pose
    first = int(VO_STARTS[index] * len(poses))
    ks = range(first, first + VO_FRAMES)
    odo_l, odo_th = frame_steps(trial_wheel_odometry(sim, motion).pose)
    length, theta = frame_steps(poses[first : first + VO_FRAMES])
    trial = VoTrial(
        features=[frame_features(sim, cfg, poses[k], k) for k in ks],
        stamps_ns=[round(1e9 * motion.frame_t_s[k]) for k in ks],
        prior=[(float(odo_l[k - 1]), float(odo_th[k - 1])) for k in ks[1:]],
        length_true=length,
        theta_true=theta,
    )
    return trial, cfg


@pytest.fixture(scope="module")
def vo_trials() -> list[tuple[VoTrial, Config]]:
    return [vo_trial(i) for i in range(VO_SEEDS)]


def replay_prior(steps: list[tuple[float, float]]) -> StepPrior:
    """The wheel-odometry steps, one per call, as the VO's prior (unperturbed)."""
    it = iter(steps)
    return StepPrior("wheel odometry", lambda _t0, _t1: next(it))


def per_match_ratios(trial: VoTrial, cfg: Config) -> FloatArray:
    """(M, 2) |error| / bound of every match's (L, θ12) against E24 / E25."""
    out = []
    for k in range(1, len(trial.features)):
        prev, cur = trial.features[k - 1], trial.features[k]
        m = match_features(prev.xyz_m, prev.err_m, cur.xyz_m, *trial.prior[k - 1], cfg.matching)
        p0, p1 = prev.xyz_m[m.prev_idx][:, [0, 2]], cur.xyz_m[m.cur_idx][:, [0, 2]]
        sol = solve_one_point(p0, p1)
        b = correct_match_bounds(
            p0, p1, prev.err_m[m.prev_idx][:, [0, 2]], cur.err_m[m.cur_idx][:, [0, 2]], sol
        )
        ok = sol.valid & np.isfinite(b.d_L_m)
        err_l = np.abs(sol.L_m - trial.length_true[k - 1])
        err_th = np.abs(sol.theta12 - trial.theta_true[k - 1])
        out.append(np.column_stack([err_l / b.d_L_m, err_th / b.d_theta12])[ok])
    return np.concatenate(out)


def test_per_frame_bounds_cover_the_vo_errors(vo_trials: list[tuple[VoTrial, Config]]) -> None:
    """|L − L_true| ≤ dL_k and |θ12 − θ12_true| ≤ dθ12,k per frame, both paper methods.

    dL_k is the combination of the per-match E24 bounds (the mean for unweighted, E44/E45
    weights for error-weighted), i.e. a bound on *one* match's error, while the frame's
    estimate averages ≈ 250 matches whose errors are largely independent: the claimed
    rate is 100 % and the bound is conservative by about √N (measured median |error| /
    bound 0.02 for L, 0.08 for θ12). Asserted: ≥ 95 % per method and quantity, and a
    median ratio well below 1. Because of that √N slack, halving dz would *not* fail this
    test; the per-match test below is the one that pins E24/E25 themselves.
    """
    ratios: dict[Weighting, list[FloatArray]] = {}
    for trial, cfg in vo_trials:
        result = run_odometry(
            zip(trial.stamps_ns, trial.features, strict=True), cfg, replay_prior(trial.prior)
        )
        assert np.count_nonzero(result.column("fallback")) == 0
        for method in (Weighting.UNWEIGHTED, Weighting.ERROR_WEIGHTED):
            length, theta = result.steps(method)
            d_l, d_th = result.step_bounds(method)
            ratios.setdefault(method, []).append(
                np.column_stack(
                    [
                        np.abs(length - trial.length_true) / d_l,
                        np.abs(theta - trial.theta_true) / d_th,
                    ]
                )
            )
    for method, parts in ratios.items():
        r = np.concatenate(parts)
        rates = np.mean(r <= 1.0, axis=0)
        med = np.median(r, axis=0)
        print(f"\nper-frame coverage {method.value} ({len(r)} frames): dL {rates[0]:.3f}, "
              f"dθ12 {rates[1]:.3f}; median |error|/bound {med[0]:.3f}, {med[1]:.3f}")  # fmt: skip
        assert np.all(rates >= 0.95), (method, rates)
        assert np.all(med < 0.5), (method, med)


def test_per_match_bounds_cover_the_match_errors(
    vo_trials: list[tuple[VoTrial, Config]],
) -> None:
    """Each match's (L, θ12) against its own E24 / E25 bound.

    The claim for a correct match is the quadrature of ≈ 3σ location bounds, i.e. nearly
    all; the measured rates (GFTT: L 90 %, θ12 88 %) are lower because some matches are wrong
    (a different corner inside the E22 region: E32/E42, not E24/E25) and corners move by
    up to a pixel between frames on a noisy image. Asserted: L ≥ 85 %, θ12 ≥ 80 %. The
    same trials with dz halved (E2 factor 1 instead of 2) give, with the default GFTT
    detector, L 60 % (below the threshold) and θ12 81 % (dθ12 depends mostly on dx, so
    it only loses a few points): the second half checks that L fails its threshold and
    that θ12's coverage drops by at least 3 points.
    """
    rates = {}
    for factor in (1.0, 0.5):
        trials = vo_trials if factor == 1.0 else [
            vo_trial(i, depth_error_factor=factor * t[1].sensor.depth_error_factor)
            for i, t in enumerate(vo_trials)
        ]  # fmt: skip
        r = np.concatenate([per_match_ratios(trial, cfg) for trial, cfg in trials])
        rates[factor] = np.mean(r <= 1.0, axis=0)
        print(f"\nper-match coverage, dz × {factor:g} ({len(r)} matches): "
              f"dL {rates[factor][0]:.3f}, dθ12 {rates[factor][1]:.3f}")  # fmt: skip
    assert rates[1.0][0] >= 0.85 and rates[1.0][1] >= 0.80, rates[1.0]
    assert rates[0.5][0] < 0.85 and rates[0.5][1] < rates[1.0][1] - 0.03, rates
