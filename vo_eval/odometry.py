"""The per-frame visual odometry loop (Sections IV–VI) and the motion priors.

For each frame k: features → prior (L̂, θ̂) → 3-D spatial matching against frame
k−1 (E18–E22) → per-match 1-pt solutions (E12–E14) and bounds (E23–E25, E32/E34,
E42) → per-frame motion for every configured weighting (mean, E44/E45, 1/d²).
All methods share the matches: the paper re-weights the same matched features.
"""

from __future__ import annotations

import array
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vo_eval.bounds import correct_match_bounds, incorrect_match_bounds
from vo_eval.combine import combine_matches
from vo_eval.config import Config, PriorKind, Weighting
from vo_eval.features import Features
from vo_eval.kinematics import solve_one_point
from vo_eval.matching import match_features

StepFn = Callable[[int, int], "tuple[float, float] | None"]


class MotionPrior:
    """Base class: a prior (L̂ m, θ̂ rad) for the step from ``t_prev_ns`` to ``t_ns``."""

    label = "prior"

    def predict(self, t_prev_ns: int, t_ns: int) -> tuple[float, float]:
        raise NotImplementedError

    def observe(self, t_prev_ns: int, t_ns: int, length_m: float, theta_rad: float) -> None:
        """Tell the prior what the odometry measured for the step (used by constant velocity)."""


class ZeroPrior(MotionPrior):
    """No motion expected: the matching region must cover the whole step."""

    label = "zero"

    def predict(self, t_prev_ns: int, t_ns: int) -> tuple[float, float]:
        return 0.0, 0.0


class ConstantVelocityPrior(MotionPrior):
    """The previous step's motion, rescaled to this step's duration."""

    label = "constant_velocity"

    def __init__(self) -> None:
        self._rate: tuple[float, float] = (0.0, 0.0)  # (m/s, rad/s)

    def predict(self, t_prev_ns: int, t_ns: int) -> tuple[float, float]:
        dt = (t_ns - t_prev_ns) * 1e-9
        return self._rate[0] * dt, self._rate[1] * dt

    def observe(self, t_prev_ns: int, t_ns: int, length_m: float, theta_rad: float) -> None:
        dt = (t_ns - t_prev_ns) * 1e-9
        if dt > 0 and np.isfinite(length_m) and np.isfinite(theta_rad):
            self._rate = (length_m / dt, theta_rad / dt)


class StepPrior(MotionPrior):
    """Steps from another source (ground truth or wheel odometry), optionally perturbed
    uniformly inside the prior error box (E19) to emulate the paper's planned-path prior.

    Where the source has no value for a step (a gap) the constant-velocity prior stands in,
    and the step is counted in ``gaps``.
    """

    def __init__(
        self,
        label: str,
        step: StepFn,
        box: tuple[float, float] = (0.0, 0.0),
        seed: int = 0,
    ) -> None:
        self.label = label
        self._step = step
        self._box = box
        self._rng = np.random.default_rng(seed)
        self._fallback = ConstantVelocityPrior()
        self.gaps = 0

    def predict(self, t_prev_ns: int, t_ns: int) -> tuple[float, float]:
        # Draw the perturbation every step so a gap does not shift later draws.
        noise = self._rng.uniform(-1.0, 1.0, size=2) * np.asarray(self._box)
        value = self._step(t_prev_ns, t_ns)
        if value is None:
            self.gaps += 1
            return self._fallback.predict(t_prev_ns, t_ns)
        return value[0] + float(noise[0]), value[1] + float(noise[1])

    def observe(self, t_prev_ns: int, t_ns: int, length_m: float, theta_rad: float) -> None:
        self._fallback.observe(t_prev_ns, t_ns, length_m, theta_rad)


@dataclass
class FrameRecord:
    """What the odometry did on one frame (frame 0 has no step)."""

    stamp_ns: int
    n_features: int
    n_matches: int = 0
    fallback: bool = False
    prior_L_m: float = float("nan")
    prior_theta_rad: float = float("nan")
    eL_max_m: float = float("nan")  # E34, mean over the frame's matches
    etheta_max_rad: float = float("nan")  # E42, mean over the frame's matches
    L_m: dict[Weighting, float] = field(default_factory=dict)
    theta12_rad: dict[Weighting, float] = field(default_factory=dict)
    dL_m: dict[Weighting, float] = field(default_factory=dict)
    dtheta12_rad: dict[Weighting, float] = field(default_factory=dict)
    weight_fallback: dict[Weighting, bool] = field(default_factory=dict)


# frames.csv columns shared by all methods, with their array.array type codes.
_COMMON = (
    ("stamp_ns", "q"),
    ("n_features", "q"),
    ("n_matches", "q"),
    ("fallback", "b"),
    ("prior_L_m", "d"),
    ("prior_theta_rad", "d"),
    ("eL_max_m", "d"),
    ("etheta_max_rad", "d"),
)
# Per-method columns: FrameRecord attribute → type code.
_PER_METHOD = (
    ("L_m", "d"),
    ("theta12_rad", "d"),
    ("dL_m", "d"),
    ("dtheta12_rad", "d"),
    ("weight_fallback", "b"),
)


class OdometryResult:
    """Per-frame results of a whole trial, stored column-wise in compact arrays (about
    150 bytes a frame), and the prior that ran.

    Columns: the :data:`_COMMON` fields of :class:`FrameRecord`, and per method
    ``<field>_<method>`` for each :data:`_PER_METHOD` field. Frame 0 has no step: its
    step columns are NaN / 0.
    """

    def __init__(self, prior_label: str, methods: tuple[Weighting, ...]) -> None:
        self.prior_label = prior_label
        self.methods = methods
        self._cols: dict[str, array.array[Any]] = {
            name: array.array(code) for name, code in _COMMON
        }
        for m in methods:
            for name, code in _PER_METHOD:
                self._cols[f"{name}_{m.value}"] = array.array(code)

    def append(self, rec: FrameRecord) -> None:
        """Store one frame's record (the record itself is not kept)."""
        for name, _ in _COMMON:
            self._cols[name].append(getattr(rec, name))
        nan = float("nan")
        for m in self.methods:
            for name, code in _PER_METHOD:
                value = getattr(rec, name).get(m, False if code == "b" else nan)
                self._cols[f"{name}_{m.value}"].append(value)

    def __len__(self) -> int:
        return len(self._cols["stamp_ns"])

    def column(self, name: str) -> NDArray[Any]:
        """One column as a numpy array: int64, bool or float64."""
        col = self._cols[name]
        dtype = {"q": np.int64, "b": np.bool_, "d": np.float64}[col.typecode]
        return np.frombuffer(col, dtype=np.int8 if dtype is np.bool_ else dtype).astype(dtype)

    def steps(self, method: Weighting) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(n−1,) per-step L (m) and θ12 (rad) of ``method`` for frames 1…n−1."""
        m = method.value
        return self.column(f"L_m_{m}")[1:], self.column(f"theta12_rad_{m}")[1:]

    def step_bounds(self, method: Weighting) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(n−1,) per-frame bounds dL_k (m) and dθ12,k (rad) (E26/E27 inputs)."""
        m = method.value
        return self.column(f"dL_m_{m}")[1:], self.column(f"dtheta12_rad_{m}")[1:]

    @property
    def stamps_ns(self) -> NDArray[np.int64]:
        return self.column("stamp_ns")


def odometry_step(
    prev: Features,
    cur: Features,
    prior: tuple[float, float],
    cfg: Config,
    record: FrameRecord,
) -> None:
    """Match ``prev`` to ``cur`` under ``prior`` and fill ``record`` for every method."""
    l_hat, th_hat = prior
    record.prior_L_m, record.prior_theta_rad = l_hat, th_hat
    matches = match_features(prev.xyz_m, prev.err_m, cur.xyz_m, l_hat, th_hat, cfg.matching)
    p_prev = prev.xyz_m[matches.prev_idx][:, [0, 2]]
    p_cur = cur.xyz_m[matches.cur_idx][:, [0, 2]]
    sol = solve_one_point(p_prev, p_cur)  # E12–E14
    bounds = correct_match_bounds(  # E23–E25
        p_prev,
        p_cur,
        prev.err_m[matches.prev_idx][:, [0, 2]],
        cur.err_m[matches.cur_idx][:, [0, 2]],
        sol,
    )
    ok = sol.valid & np.isfinite(bounds.d_L_m) & np.isfinite(bounds.d_theta12)
    record.n_matches = int(np.count_nonzero(ok))
    if record.n_matches == 0:
        # No usable match: the prior stands in (Section IV-C), bounded by the prior box.
        record.fallback = True
        for m in cfg.methods:
            record.L_m[m], record.theta12_rad[m] = l_hat, th_hat
            record.dL_m[m] = cfg.matching.delta_max_m
            record.dtheta12_rad[m] = cfg.matching.alpha_max_rad
            record.weight_fallback[m] = False
        return
    wrong = incorrect_match_bounds(p_prev, p_cur, matches.eps_x, matches.eps_z, sol)
    wrong_l, wrong_th = wrong.eL_max_e34[ok], wrong.etheta_max_e42[ok]
    record.eL_max_m = float(np.mean(wrong_l))
    record.etheta_max_rad = float(np.mean(wrong_th))
    for m in cfg.methods:
        motion = combine_matches(
            sol.theta12[ok], sol.L_m[ok], bounds.d_theta12[ok], bounds.d_L_m[ok], m
        )
        record.L_m[m], record.theta12_rad[m] = motion.L_m, motion.theta12_rad
        record.dL_m[m], record.dtheta12_rad[m] = motion.d_L_m, motion.d_theta12_rad
        record.weight_fallback[m] = motion.weight_fallback


def run_odometry(
    frames: Iterable[tuple[int, Features]],
    cfg: Config,
    prior: MotionPrior,
    progress: Callable[[int], None] | None = None,
) -> OdometryResult:
    """Run the VO over ``(stamp_ns, features)`` pairs in time order."""
    result = OdometryResult(prior.label, cfg.methods)
    prev: Features | None = None
    prev_t = 0
    primary = cfg.methods[0]
    for i, (stamp, feats) in enumerate(frames):
        rec = FrameRecord(stamp_ns=stamp, n_features=len(feats))
        if prev is not None:
            guess = prior.predict(prev_t, stamp)
            odometry_step(prev, feats, guess, cfg, rec)
            prior.observe(prev_t, stamp, rec.L_m[primary], rec.theta12_rad[primary])
        result.append(rec)
        prev, prev_t = feats, stamp
        if progress is not None:
            progress(i + 1)
    return result


def make_prior(cfg: Config, step: StepFn | None) -> MotionPrior:
    """Build the configured prior; ``step`` supplies truth / wheel-odometry steps."""
    kind = cfg.prior.kind
    if kind is PriorKind.ZERO:
        return ZeroPrior()
    if kind is PriorKind.CONSTANT_VELOCITY:
        return ConstantVelocityPrior()
    assert step is not None
    if kind is PriorKind.GROUND_TRUTH:
        box = (cfg.matching.delta_max_m, cfg.matching.alpha_max_rad)
        # The box is in run.json's config; the label stays short for the tables.
        label = f"ground_truth_perturbed(seed={cfg.prior.seed})"
        return StepPrior(label, step, box=box, seed=cfg.prior.seed)
    return StepPrior("wheel_odometry", step)
