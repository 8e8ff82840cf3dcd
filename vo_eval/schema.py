"""The results schema: every column ``vo-eval run`` writes, defined once.

``summary.csv`` is :class:`SummaryRow`: a frozen dataclass whose fields are the columns
in order and whose annotations are the types a cell parses to (``str``, ``int``,
``float``, ``bool``; ``bool | None`` where a verdict may be open). Each field's metadata
(:func:`_column`) says the rest:

- ``unit``: of the number ("%", "m", "rad", "m/s", "deg/s", "deg"; "" for none);
- ``nullable``: a trial's row may leave the cell empty (a percentage below the
  evaluation floor, an RPE without a pair spanning ``rpe_delta_s``, …); a float left
  empty is NaN, a flag None. The bound columns and within flags are always empty in a
  row of another source (:data:`OTHER_SOURCES`, an ``--estimate``): it predicts no bound;
- ``vo_only``: a number about this VO's own run (matches, fallbacks): required in a row
  of a paper method (:data:`METHOD_ORDER`), empty in any other row;
- ``non_negative``: a magnitude, so a negative value is as impossible as an infinite one;
- ``required``: every ``summary.csv`` ever written has the column, so the header must;
- ``goal``: for the metrics that ``compare`` and ``check`` judge, which way is better.

:data:`COLUMNS` describes each column from those; the CSV reader and writer, with the
finite-value policy, are :mod:`vo_eval.io.summary`. ``docs/ARCHITECTURE.md`` lists the
columns as generated from here (``tests/test_schema.py`` checks it).

``frames.csv`` and ``series.csv`` have columns shared by every method and columns per
method, named ``<field>_<method>`` (:func:`method_column`): :data:`FRAMES_COLUMNS` and
:data:`FRAMES_METHOD_COLUMNS`; :class:`MethodSeries` and :class:`GroundTruthSeries`,
whose fields are the series columns.
"""

from __future__ import annotations

import dataclasses
import enum
import typing
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vo_eval.config import Weighting

FAILED = "failed"  # the method of the placeholder row ``run`` writes for a trial that failed
METHOD_ORDER: tuple[str, ...] = tuple(w.value for w in Weighting)  # the paper's order
# The trial's wheel odometry as a method row (``evaluation.wheel_odometry_row``).
WHEEL_ODOMETRY = "wheel_odometry"
# Rows of other sources the tool itself adds, in this order after the paper's methods;
# the user's ``--estimate`` rows follow in the order given.
OPENCV_RGBD = "opencv_rgbd"  # cv2.Odometry RGB_DEPTH on the VO's frames (vo_eval.eval.baselines)
OTHER_SOURCES: tuple[str, ...] = (WHEEL_ODOMETRY, OPENCV_RGBD)


class Goal(enum.StrEnum):
    """Which direction of a metric is better."""

    SMALLER_MAGNITUDE = "abs"  # |value| lower is better (signed errors)
    LOWER = "lower"  # value lower is better (non-negative errors)


def _column(
    unit: str = "",
    *,
    nullable: bool = False,
    non_negative: bool = False,
    required: bool = False,
    goal: Goal | None = None,
    vo_only: bool = False,
    default: Any = dataclasses.MISSING,
) -> Any:
    """A :class:`SummaryRow` field with the column's metadata (module docstring)."""
    meta = {
        "unit": unit, "nullable": nullable, "non_negative": non_negative,
        "required": required, "goal": goal, "vo_only": vo_only,
    }  # fmt: skip
    return dataclasses.field(default=default, metadata=meta)


def _required(unit: str = "", **meta: Any) -> Any:
    """A column every ``summary.csv`` has had (``required``: the header must hold it)."""
    return _column(unit, required=True, **meta)


@dataclass(frozen=True, kw_only=True)
class SummaryRow:
    """One trial × method of ``summary.csv`` (docs/ARCHITECTURE.md, "Results layout")."""

    trial: str = _required()
    # A Weighting's value (the paper's methods), wheel_odometry, an --estimate's NAME;
    # "failed" only in failed_row().
    method: str = _required()
    prior: str = _required()  # the VO's motion prior; "" in a row of another source
    frames: int = _required(non_negative=True)
    frames_evaluated: int = _required(non_negative=True)
    fallback_frames: int | None = _required(non_negative=True, vo_only=True)  # took the prior
    mean_matches: float = _required(non_negative=True, vo_only=True)
    gt_distance_m: float = _required("m", non_negative=True)  # S_gt(n)
    gt_heading_rad: float = _required("rad", non_negative=True)  # Ψ_gt(n)
    distance_error_pct: float = _required("%", nullable=True, goal=Goal.SMALLER_MAGNITUDE)
    heading_error_pct: float = _required("%", nullable=True, goal=Goal.SMALLER_MAGNITUDE)
    distance_bound_pct: float = _required("%", nullable=True, non_negative=True)  # E26
    heading_bound_pct: float = _required("%", nullable=True, non_negative=True)  # E27
    within_distance_bound: bool | None = _required(nullable=True)
    within_heading_bound: bool | None = _required(nullable=True)
    ate_rmse_m: float = _required("m", non_negative=True, goal=Goal.LOWER)
    rpe_trans_m_s: float = _required("m/s", nullable=True, non_negative=True, goal=Goal.LOWER)
    rpe_rot_deg_s: float = _required("deg/s", nullable=True, non_negative=True, goal=Goal.LOWER)
    planar_warning: bool = _required()
    # Not estimated where the smoothing window is too long for the residual (notes say so).
    gt_distance_noise_m: float = _column("m", nullable=True, non_negative=True)
    gt_heading_noise_rad: float = _column("rad", nullable=True, non_negative=True)
    gt_position_sigma_m: float = _column("m", nullable=True, non_negative=True)
    gt_yaw_sigma_rad: float = _column("rad", nullable=True, non_negative=True)
    distance_final_ratio_pct: float = _column("%", nullable=True)
    heading_final_ratio_pct: float = _column("%", nullable=True)
    distance_r2: float = _column(nullable=True)
    heading_r2: float = _column(nullable=True)
    drift_pct: float = _column("%", nullable=True, goal=Goal.SMALLER_MAGNITUDE)
    weight_fallback_frames: int | None = _column(non_negative=True, vo_only=True)
    fallback_fraction: float = _column(vo_only=True)
    out_of_plane_m: float = _column("m", non_negative=True)
    tilt_rms_deg: float = _column("deg", non_negative=True)
    detector: str = _column()
    correspondence: str = _column()  # matching.correspondence: tracked or redetect
    vertical: str = _column()
    run_label: str = _column(default="")  # the swept keys, key=value joined by ","
    # The log was cut short; empty in summaries written before the column existed.
    truncated: bool = _column(nullable=True)
    notes: str = _column(default="")

    def cells(self) -> dict[str, object]:
        """The row as ``{column: value}`` in column order."""
        return {name: getattr(self, name) for name in SUMMARY_COLUMNS}


def failed_row(trial: str, message: str, run_label: str = "") -> dict[str, object]:
    """The placeholder row of a trial that produced no result (its other cells empty)."""
    return {"trial": trial, "method": FAILED, "notes": f"error: {message}", "run_label": run_label}


@dataclass(frozen=True)
class Column:
    """A ``summary.csv`` column as :class:`SummaryRow` declares it.

    Attributes:
        kind: what a cell parses to: ``str``, ``int``, ``float`` or ``bool``.
        The rest: the field's metadata (module docstring).
    """

    name: str
    kind: type
    unit: str
    nullable: bool
    non_negative: bool
    required: bool
    goal: Goal | None
    vo_only: bool


def _columns() -> dict[str, Column]:
    hints = typing.get_type_hints(SummaryRow)
    out = {}
    for f in dataclasses.fields(SummaryRow):
        hint = hints[f.name]
        (kind,) = (k for k in typing.get_args(hint) or (hint,) if k is not type(None))
        out[f.name] = Column(f.name, kind, **f.metadata)
    return out


COLUMNS: Mapping[str, Column] = _columns()
SUMMARY_COLUMNS: tuple[str, ...] = tuple(COLUMNS)
REQUIRED_COLUMNS: tuple[str, ...] = tuple(c.name for c in COLUMNS.values() if c.required)


def ordered_methods(methods: Iterable[object]) -> list[str]:
    """The distinct methods among ``methods``: the paper's in its order, then the other
    sources the tool adds (:data:`OTHER_SOURCES`), then any others (the ``--estimate``
    rows) as they come; ``failed`` (a trial that produced no row) left out."""
    present = [m for m in dict.fromkeys(str(m) for m in methods) if m != FAILED]
    known = (*METHOD_ORDER, *OTHER_SOURCES)
    return [m for m in known if m in present] + [m for m in present if m not in known]


# --------------------------------------------------------------------------- per-trial files


def method_column(field: str, method: str) -> str:
    """A per-method column of ``frames.csv`` or ``series.csv``: ``<field>_<method>``."""
    return f"{field}_{method}"


def methods_with(columns: Iterable[str], field: str) -> list[str]:
    """The methods that have a ``<field>_<method>`` column, in the columns' order."""
    prefix = method_column(field, "")
    return [c.removeprefix(prefix) for c in columns if c.startswith(prefix)]


# frames.csv, per frame: the VO's record (vo_eval.vo.odometry.FrameRecord) and "evaluated"
# (the frame has ground truth within max_gap_s), then per method FRAMES_METHOD_COLUMNS.
FRAMES_COLUMNS: tuple[str, ...] = (
    "stamp_ns", "t_s", "n_features", "n_matches", "fallback", "evaluated",
    "prior_L_m", "prior_theta_rad", "eL_max_m", "etheta_max_rad",
)  # fmt: skip
FRAMES_METHOD_COLUMNS: tuple[str, ...] = (
    "L_m", "theta12_rad", "dL_m", "dtheta12_rad", "weight_fallback",
)  # fmt: skip

# series.csv, per evaluated frame: these, then per method the fields of MethodSeries,
# then those of GroundTruthSeries.
SERIES_COLUMNS: tuple[str, ...] = ("stamp_ns", "t_s")


@dataclass(frozen=True)
class MethodSeries:
    """One method's ``series.csv`` columns (each ``<field>_<method>``), all (n,).

    Attributes:
        S_vo_m, Theta_vo_rad: cumulative VO distance and heading (Fig. 5/7).
        e_dt_m, e_h_rad: their errors against the ground truth (Fig. 5).
        vo_x_m, vo_y_m, vo_yaw_rad: the VO pose aligned onto the ground truth by SE(2).
    """

    S_vo_m: NDArray[np.float64]
    Theta_vo_rad: NDArray[np.float64]
    e_dt_m: NDArray[np.float64]
    e_h_rad: NDArray[np.float64]
    vo_x_m: NDArray[np.float64]
    vo_y_m: NDArray[np.float64]
    vo_yaw_rad: NDArray[np.float64]


@dataclass(frozen=True)
class GroundTruthSeries:
    """The ground truth's ``series.csv`` columns, all (n,).

    Attributes:
        S_gt_m, Psi_gt_rad, Theta_gt_rad: path length, Σ|Δψ| and signed heading change.
        gt_x_m, gt_y_m, gt_yaw_rad: the planar pose.
    """

    S_gt_m: NDArray[np.float64]
    Psi_gt_rad: NDArray[np.float64]
    Theta_gt_rad: NDArray[np.float64]
    gt_x_m: NDArray[np.float64]
    gt_y_m: NDArray[np.float64]
    gt_yaw_rad: NDArray[np.float64]


SERIES_METHOD_COLUMNS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(MethodSeries))
SERIES_GT_COLUMNS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(GroundTruthSeries))


def series_columns(
    methods: Mapping[str, MethodSeries], gt: GroundTruthSeries
) -> dict[str, NDArray[np.float64]]:
    """The series columns after ``stamp_ns, t_s``: each method's, then the ground truth's."""
    out = {
        method_column(name, m): getattr(s, name)
        for m, s in methods.items()
        for name in SERIES_METHOD_COLUMNS
    }
    out.update((name, getattr(gt, name)) for name in SERIES_GT_COLUMNS)
    return out


def frames_header(methods: Sequence[str]) -> list[str]:
    """The ``frames.csv`` header of a trial run with ``methods``."""
    per = [method_column(f, m) for m in methods for f in FRAMES_METHOD_COLUMNS]
    return [*FRAMES_COLUMNS, *per]


def series_header(methods: Sequence[str]) -> list[str]:
    """The ``series.csv`` header of a trial run with ``methods``."""
    per = [method_column(f, m) for m in methods for f in SERIES_METHOD_COLUMNS]
    return [*SERIES_COLUMNS, *per, *SERIES_GT_COLUMNS]
