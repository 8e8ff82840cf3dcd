"""The per-frame visual odometry loop (Sections IV–VI) and the motion priors.

For each frame k: features → prior (L̂, θ̂) → 3-D spatial matching against frame
k−1 (E18–E22) → per-match 1-pt solutions (E12–E14) and bounds (E23–E25, E32/E34,
E42) → per-frame motion for every configured weighting (mean, E44/E45, 1/d²).
All methods share the matches: the paper re-weights the same matched features.
"""

from __future__ import annotations

import functools
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vo_eval.config import Config, Correspondence, PriorKind, Weighting
from vo_eval.errors import ConfigError
from vo_eval.schema import method_column
from vo_eval.vo.bounds import CorrectMatchBounds, correct_match_bounds, incorrect_match_bounds
from vo_eval.vo.combine import combine_matches
from vo_eval.vo.features import FeatureExtractor, Features
from vo_eval.vo.kinematics import OnePointSolution, solve_one_point
from vo_eval.vo.matching import Matches, gate_tracks, match_features, predicted_regions

StepFn = Callable[[int, int], "tuple[float, float] | None"]


class MotionPrior:
    """Base class: a prior (L̂ m, θ̂ rad) for the step from ``t_prev_ns`` to ``t_ns``."""

    label = "prior"

    def predict(self, t_prev_ns: int, t_ns: int) -> tuple[float, float]:
        raise NotImplementedError

    def observe(self, t_prev_ns: int, t_ns: int, record: FrameRecord) -> None:
        """Tell the prior what the odometry measured for the step (used by constant velocity)."""


class ZeroPrior(MotionPrior):
    """No motion expected: the matching region must cover the whole step."""

    label = "zero"

    def predict(self, t_prev_ns: int, t_ns: int) -> tuple[float, float]:
        return 0.0, 0.0


class ConstantVelocityPrior(MotionPrior):
    """Total motion over total time of the last ``window_frames`` well-matched frames,
    scaled to this step's duration.

    A frame's motion here is the prior's own estimate, the median of the frame's per-match
    1-pt solutions (:attr:`FrameRecord.median_L_m`): robust to a few wrong matches and the
    same whichever weighting methods run, and in whatever order. A frame with fewer than
    ``min_matches`` matches (a fallback frame has none) does not update it, so a frame
    read from one or two matches cannot set the velocity that later frames repeat.
    Before the first well-matched frame the prior is zero motion.
    """

    label = "constant_velocity"

    def __init__(self, window_frames: int = 1, min_matches: int = 10) -> None:
        self._recent: deque[tuple[float, float, float]] = deque(maxlen=window_frames)
        self._min_matches = min_matches

    def predict(self, t_prev_ns: int, t_ns: int) -> tuple[float, float]:
        dt = (t_ns - t_prev_ns) * 1e-9
        total_s = sum(r[2] for r in self._recent)
        if total_s <= 0:
            return 0.0, 0.0
        return (
            sum(r[0] for r in self._recent) / total_s * dt,
            sum(r[1] for r in self._recent) / total_s * dt,
        )

    def observe(self, t_prev_ns: int, t_ns: int, record: FrameRecord) -> None:
        dt = (t_ns - t_prev_ns) * 1e-9
        length, theta = record.median_L_m, record.median_theta_rad
        if (
            dt > 0
            and record.n_matches >= self._min_matches
            and np.isfinite(length)
            and np.isfinite(theta)
        ):
            self._recent.append((length, theta, dt))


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
        fallback: ConstantVelocityPrior | None = None,
    ) -> None:
        self.label = label
        self._step = step
        self._box = box
        self._rng = np.random.default_rng(seed)
        self._fallback = fallback if fallback is not None else ConstantVelocityPrior()
        self.gaps = 0

    def predict(self, t_prev_ns: int, t_ns: int) -> tuple[float, float]:
        # Draw the perturbation every step so a gap does not shift later draws.
        noise = self._rng.uniform(-1.0, 1.0, size=2) * np.asarray(self._box)
        value = self._step(t_prev_ns, t_ns)
        if value is None:
            self.gaps += 1
            return self._fallback.predict(t_prev_ns, t_ns)
        return value[0] + float(noise[0]), value[1] + float(noise[1])

    def observe(self, t_prev_ns: int, t_ns: int, record: FrameRecord) -> None:
        self._fallback.observe(t_prev_ns, t_ns, record)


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
    # The median of the frame's per-match solutions: the constant-velocity prior's own,
    # method-independent estimate of the frame's motion (not written to frames.csv).
    median_L_m: float = float("nan")
    median_theta_rad: float = float("nan")


# The stored columns with their dtypes: these, shared by all methods (frames.csv has
# them, and t_s and evaluated: vo_eval.schema.FRAMES_COLUMNS), …
_COMMON = (
    ("stamp_ns", np.int64),
    ("n_features", np.int64),
    ("n_matches", np.int64),
    ("fallback", np.bool_),
    ("prior_L_m", np.float64),
    ("prior_theta_rad", np.float64),
    ("eL_max_m", np.float64),
    ("etheta_max_rad", np.float64),
)
# … and per method (FrameRecord attribute → dtype), each as <field>_<method>.
_PER_METHOD = (
    ("L_m", np.float64),
    ("theta12_rad", np.float64),
    ("dL_m", np.float64),
    ("dtheta12_rad", np.float64),
    ("weight_fallback", np.bool_),
)
# Rows per block of a column. Fixed-size blocks are never reallocated as a trial grows:
# a buffer grown in place (array.array, list) leaves its old copies as holes in the
# heap between the frames' images, which the process's peak memory keeps.
_BLOCK_ROWS = 4096


class Column:
    """A typed column that grows by appending, stored in fixed-size numpy blocks of
    :data:`_BLOCK_ROWS` rows (one dtype-sized value a row, no Python object kept)."""

    def __init__(self, dtype: type[np.generic]) -> None:
        self.dtype = np.dtype(dtype)
        self._blocks: list[NDArray[Any]] = []
        self._n = 0

    def append(self, value: float | int | bool) -> None:
        row = self._n % _BLOCK_ROWS
        if row == 0:
            self._blocks.append(np.empty(_BLOCK_ROWS, self.dtype))
        self._blocks[-1][row] = value
        self._n += 1

    def __len__(self) -> int:
        return self._n

    @property
    def nbytes(self) -> int:
        """Bytes held by the blocks (at most one block more than the rows need)."""
        return sum(b.nbytes for b in self._blocks)

    def to_array(self) -> NDArray[Any]:
        """The rows as one new (n,) array."""
        if not self._blocks:
            return np.empty(0, self.dtype)
        last = self._n - (len(self._blocks) - 1) * _BLOCK_ROWS
        return np.concatenate([*self._blocks[:-1], self._blocks[-1][:last]])


class OdometryResult:
    """Per-frame results of a whole trial, stored column-wise in typed blocks
    (:class:`Column`: about 160 bytes a frame with three methods), and the prior that ran.

    Columns: the :data:`_COMMON` fields of :class:`FrameRecord`, and per method
    ``<field>_<method>`` for each :data:`_PER_METHOD` field. Frame 0 has no step: its
    step columns are NaN / 0.
    """

    def __init__(self, prior_label: str, methods: tuple[Weighting, ...]) -> None:
        self.prior_label = prior_label
        self.methods = methods
        self._cols: dict[str, Column] = {name: Column(dtype) for name, dtype in _COMMON}
        for m in methods:
            for name, dtype in _PER_METHOD:
                self._cols[method_column(name, m.value)] = Column(dtype)

    def append(self, rec: FrameRecord) -> None:
        """Store one frame's record (the record itself is not kept)."""
        for name, _ in _COMMON:
            self._cols[name].append(getattr(rec, name))
        nan = float("nan")
        for m in self.methods:
            for name, dtype in _PER_METHOD:
                value = getattr(rec, name).get(m, False if dtype is np.bool_ else nan)
                self._cols[method_column(name, m.value)].append(value)

    def __len__(self) -> int:
        return len(self._cols["stamp_ns"])

    @property
    def nbytes(self) -> int:
        """Bytes held by the columns."""
        return sum(c.nbytes for c in self._cols.values())

    def column(self, name: str) -> NDArray[Any]:
        """One column as a new numpy array: int64, bool or float64."""
        return self._cols[name].to_array()

    def of_method(self, field: str, method: Weighting) -> NDArray[Any]:
        """The per-method column ``<field>_<method>`` (a :data:`_PER_METHOD` field)."""
        return self.column(method_column(field, method.value))

    def steps(self, method: Weighting) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(n−1,) per-step L (m) and θ12 (rad) of ``method`` for frames 1…n−1."""
        return self.of_method("L_m", method)[1:], self.of_method("theta12_rad", method)[1:]

    def step_bounds(self, method: Weighting) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(n−1,) per-frame bounds dL_k (m) and dθ12,k (rad) (E26/E27 inputs)."""
        return self.of_method("dL_m", method)[1:], self.of_method("dtheta12_rad", method)[1:]

    @property
    def stamps_ns(self) -> NDArray[np.int64]:
        return self.column("stamp_ns")


def correspond(
    prev: Features,
    cur: Features,
    prior: tuple[float, float],
    cfg: Config,
    tracker: FeatureExtractor | None = None,
) -> tuple[Matches, Features]:
    """The matches of ``prev`` in frame k, and the features their ``cur_idx`` index:
    ``cur`` itself when re-detecting (3-D matching, E18–E22), the tracked positions of
    ``prev``'s features when tracking (gated by the same E22 regions)."""
    l_hat, th_hat = prior
    if cfg.matching.correspondence is Correspondence.REDETECT:
        return match_features(prev.xyz_m, prev.err_m, cur.xyz_m, l_hat, th_hat, cfg.matching), cur
    if tracker is None or prev.images is None or cur.images is None:
        raise ConfigError(
            "matching.correspondence = 'tracked' needs the frames' images and a tracker "
            "(FeatureExtractor built with correspondence='tracked')"
        )
    pred, eps = predicted_regions(prev.xyz_m, prev.err_m, l_hat, th_hat, cfg.matching)
    tracked = tracker.track(prev, cur, tracker.project(pred))
    return gate_tracks(pred, eps, tracked.xyz_m), tracked


# A frame's matches are searched for (odometry_step) below a quarter of the median of
# this many frames before it.
SEARCH_HISTORY_FRAMES = 10


@dataclass(frozen=True)
class _Matched:
    """One try at a frame's matches under ``prior``: the 1-pt solutions and their bounds,
    ``ok`` where both are usable."""

    prior: tuple[float, float]
    matches: Matches
    cur: Features
    sol: OnePointSolution
    bounds: CorrectMatchBounds
    ok: NDArray[np.bool_]

    @property
    def usable(self) -> int:
        return int(np.count_nonzero(self.ok))

    @functools.cached_property
    def solutions(self) -> NDArray[np.float64]:
        """(2, usable) ``[L, θ12]`` of the usable 1-pt solutions."""
        return np.stack([self.sol.L_m[self.ok], self.sol.theta12[self.ok]])

    @functools.cached_property
    def median(self) -> NDArray[np.float64]:
        """``[L, θ12]``: the median usable 1-pt solution (NaN without one)."""
        if not self.usable:
            return np.full(2, np.nan)
        return np.median(self.solutions, axis=1)

    def agreeing(self, box: NDArray[np.float64]) -> int:
        """How many usable 1-pt solutions lie within ``box`` of their median."""
        near = np.abs(self.solutions - self.median[:, None]) <= box[:, None]
        return int(np.count_nonzero(near.all(axis=0)))


def _matched(
    prev: Features,
    cur: Features,
    prior: tuple[float, float],
    cfg: Config,
    tracker: FeatureExtractor | None,
) -> _Matched:
    matches, found = correspond(prev, cur, prior, cfg, tracker)
    # The planar [x, z] columns of the matched rows (strided views).
    p_prev = prev.xyz_m[matches.prev_idx][:, ::2]
    p_cur = found.xyz_m[matches.cur_idx][:, ::2]
    sol = solve_one_point(p_prev, p_cur)  # E12–E14
    bounds = correct_match_bounds(  # E23–E25
        p_prev,
        p_cur,
        prev.err_m[matches.prev_idx][:, ::2],
        found.err_m[matches.cur_idx][:, ::2],
        sol,
    )
    ok = sol.valid & np.isfinite(bounds.d_L_m) & np.isfinite(bounds.d_theta12)
    return _Matched(prior, matches, found, sol, bounds, ok)


def _recentred(
    prev: Features, cur: Features, tried: _Matched, cfg: Config, tracker: FeatureExtractor | None
) -> _Matched:
    """``tried``, or the frame matched again around its matches' median motion while that
    lies outside the box around the prior used (the prior missed the motion: a speed
    change or a turn between two frames) and more of the new try's solutions agree (lie
    within the box of their median: in a fast turn more matches, wrong ones, came with
    a wrong centre), at most ``matching.prior_recentre_steps`` times; never from fewer than
    ``prior.min_matches`` (a lost lock, noted as such). Re-detected matches only: there
    the box alone decides which features pair up, while Lucas–Kanade follows the motion
    from the box's centre over its pyramid (tracked, the fast regimes of
    ``benchmarks/regimes.py`` read the same within 0.03 points with it)."""
    if cfg.matching.correspondence is not Correspondence.REDETECT:
        return tried
    box = np.array([cfg.matching.delta_max_m, cfg.matching.alpha_max_rad])
    for _ in range(cfg.matching.prior_recentre_steps):
        if tried.usable < max(cfg.prior.min_matches, 1):  # lost lock: chance matches' median
            break
        median = tried.median
        if np.all(np.abs(median - np.asarray(tried.prior)) <= box):
            break
        again = _matched(prev, cur, (float(median[0]), float(median[1])), cfg, tracker)
        if again.agreeing(box) <= tried.agreeing(box):
            break
        tried = again
    return tried


def odometry_step(
    prev: Features,
    cur: Features,
    prior: tuple[float, float],
    cfg: Config,
    record: FrameRecord,
    tracker: FeatureExtractor | None = None,
    search_below: int = 0,
) -> None:
    """Match ``prev`` to ``cur`` under ``prior`` and fill ``record`` for every method
    (``tracker``: the extractor that made the features, needed when tracking).

    A frame left with fewer than ``search_below`` usable matches (:func:`run_odometry`:
    a quarter of the recent frames' usual count, at least ``prior.min_matches``) is
    matched again with the prior's heading moved by ±2 α_max, ±4 α_max, …
    (``matching.prior_search_steps`` each way): the try with the most usable matches is
    kept when it has twice ``search_below`` (half the usual count), else the prior's own.
    A lower bar let a wrong heading win on handheld frames that leave the planar model."""
    tried = _matched(prev, cur, prior, cfg, tracker)
    alpha, steps = cfg.matching.alpha_max_rad, cfg.matching.prior_search_steps
    if tried.usable < search_below and steps and alpha > 0:
        best = tried
        for k in range(1, steps + 1):
            for sign in (1, -1):
                again = _matched(prev, cur, (prior[0], prior[1] + sign * 2 * k * alpha), cfg,
                                 tracker)  # fmt: skip
                best = again if again.usable > best.usable else best
        # Kept only when clearly found: twice the trigger (half the usual count).
        tried = best if best.usable >= 2 * search_below else tried
    tried = _recentred(prev, cur, tried, cfg, tracker)
    l_hat, th_hat = tried.prior
    record.prior_L_m, record.prior_theta_rad = l_hat, th_hat
    matches, cur, sol, bounds, ok = tried.matches, tried.cur, tried.sol, tried.bounds, tried.ok
    p_prev = prev.xyz_m[matches.prev_idx][:, ::2]
    p_cur = cur.xyz_m[matches.cur_idx][:, ::2]
    record.n_matches = tried.usable
    if record.n_matches == 0:
        # No usable match: the prior stands in (Section IV-C), bounded by the prior box.
        record.fallback = True
        for m in cfg.methods:
            record.L_m[m], record.theta12_rad[m] = l_hat, th_hat
            record.dL_m[m] = cfg.matching.delta_max_m
            record.dtheta12_rad[m] = cfg.matching.alpha_max_rad
            record.weight_fallback[m] = False
        return
    length, theta12 = tried.solutions
    d_theta12, d_length = bounds.d_theta12[ok], bounds.d_L_m[ok]
    record.median_L_m, record.median_theta_rad = (float(v) for v in tried.median)
    wrong = incorrect_match_bounds(p_prev, p_cur, matches.eps_x, matches.eps_z, sol)
    wrong_l, wrong_th = wrong.eL_max_e34[ok], wrong.etheta_max_e42[ok]
    record.eL_max_m = float(np.mean(wrong_l))
    record.etheta_max_rad = float(np.mean(wrong_th))
    for m in cfg.methods:
        motion = combine_matches(theta12, length, d_theta12, d_length, m)
        record.L_m[m], record.theta12_rad[m] = motion.L_m, motion.theta12_rad
        record.dL_m[m], record.dtheta12_rad[m] = motion.d_L_m, motion.d_theta12_rad
        record.weight_fallback[m] = motion.weight_fallback


def run_odometry(
    frames: Iterable[tuple[int, Features]],
    cfg: Config,
    prior: MotionPrior,
    progress: Callable[[int], None] | None = None,
    tracker: FeatureExtractor | None = None,
) -> OdometryResult:
    """Run the VO over ``(stamp_ns, features)`` pairs in time order (``tracker``: the
    extractor that made the features, needed when tracking)."""
    result = OdometryResult(prior.label, cfg.methods)
    prev: Features | None = None
    prev_t = 0
    usual: deque[int] = deque(maxlen=SEARCH_HISTORY_FRAMES)  # recent usable match counts
    for i, (stamp, feats) in enumerate(frames):
        rec = FrameRecord(stamp_ns=stamp, n_features=len(feats))
        if prev is not None:
            guess = prior.predict(prev_t, stamp)
            below = max(cfg.prior.min_matches, int(np.median(usual)) // 4) if usual else 0
            odometry_step(prev, feats, guess, cfg, rec, tracker, below)
            prior.observe(prev_t, stamp, rec)
            usual.append(rec.n_matches)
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
    velocity = ConstantVelocityPrior(cfg.prior.window_frames, cfg.prior.min_matches)
    if kind is PriorKind.CONSTANT_VELOCITY:
        return velocity
    assert step is not None
    if kind is PriorKind.GROUND_TRUTH:
        box = (cfg.matching.delta_max_m, cfg.matching.alpha_max_rad)
        # The box is in run.json's config; the label stays short for the tables.
        label = f"ground_truth_perturbed(seed={cfg.prior.seed})"
        return StepPrior(label, step, box=box, seed=cfg.prior.seed, fallback=velocity)
    return StepPrior("wheel_odometry", step, fallback=velocity)
