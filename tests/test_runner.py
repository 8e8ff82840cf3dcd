from __future__ import annotations

import threading
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from conftest import simulated_trial

from vo_eval.app.executors import prefetch
from vo_eval.config import Weighting, load_config
from vo_eval.errors import InputError
from vo_eval.io.tum import TumSource
from vo_eval.runner import TrialResult, evaluate_trial


def test_prefetch_keeps_order_and_bounds_lookahead() -> None:
    produced: list[int] = []

    def items() -> Iterator[int]:
        for i in range(50):
            produced.append(i)
            yield i

    it = prefetch(items(), depth=2)
    assert next(it) == 0
    threading.Event().wait(0.2)
    assert len(produced) <= 4  # one consumed, two queued, one waiting to be queued
    assert [0, *it] == list(range(50))


def test_prefetch_reraises_the_readers_error_in_order() -> None:
    def items() -> Iterator[int]:
        yield 1
        yield 2
        raise InputError("frame 3: corrupt")

    it = prefetch(items())
    assert next(it) == 1 and next(it) == 2
    with pytest.raises(InputError, match="frame 3: corrupt"):
        next(it)


def test_prefetch_stops_its_thread_when_abandoned() -> None:
    def items() -> Iterator[int]:
        yield from range(10_000)

    before = threading.active_count()
    it = prefetch(items(), depth=1)
    next(it)
    it.close()
    assert threading.active_count() == before


# --- a small simulated trial through evaluate_trial -----------------------------------

SMALL_TRIAL = {
    "simulation": {"name": "small", "seed": 3, "lead_in_s": 0.1, "max_frames": 40},
    "trajectory": {"kind": "oval", "oval_straight_m": 0.0, "length_m": 2.5, "speed_m_s": 0.3},
    "camera": {"width_px": 320, "height_px": 240, "fx": 295.0, "fy": 291.0, "cx": 160.2,
               "cy": 118.7},
}


@pytest.fixture(scope="module")
def small_trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulated_trial(tmp_path_factory.mktemp("runner") / "small", SMALL_TRIAL)


def _evaluate(folder: Path, *overrides: str) -> TrialResult:
    cfg = load_config(overrides=overrides, dataset_dir=folder)
    with TumSource(folder, cfg) as src:
        return evaluate_trial("small", src, cfg)


@pytest.mark.parametrize("prior", ["constant_velocity", "wheel_odometry"])
def test_reordering_methods_changes_nothing(small_trial: Path, prior: str) -> None:
    base = _evaluate(small_trial, f"prior.kind={prior}")
    again = _evaluate(
        small_trial,
        f"prior.kind={prior}",
        'methods=["inverse_variance", "unweighted", "error_weighted"]',
    )
    rows = {m.method: m.row for m in base.methods}
    assert len(rows) == 3 and rows[Weighting.UNWEIGHTED].fallback_frames == 0
    for m in again.methods:
        for key, value in m.row.cells().items():
            other = rows[m.method].cells()[key]
            assert value == other or (value != value and other != other), (m.method, key)
    for name in base.series:
        assert np.array_equal(base.series[name], again.series[name], equal_nan=True), name
    assert base.info == again.info


def test_a_trial_that_falls_back_is_flagged_and_claims_no_bound(small_trial: Path) -> None:
    """Depth runs out (beyond 0.9 m nothing counts): most frames take the prior, whose box
    then carries the bound. The summary says how many, and within-bound is not claimed."""
    result = _evaluate(small_trial, "sensor.depth_max_m=0.9", "prior.kind=wheel_odometry")
    for m in result.methods:
        row = m.row
        assert row.fallback_fraction == pytest.approx(row.fallback_frames / 39)
        assert row.fallback_fraction > 0.5
        assert row.within_distance_bound is None and row.within_heading_bound is None
        assert "from fallback frames (prior box): within-bound not claimed" in row.notes
        assert "had no match and took the prior" in row.notes
    clean = _evaluate(small_trial, "prior.kind=wheel_odometry")
    for m in clean.methods:
        assert m.row.fallback_fraction == 0.0 and "fallback" not in m.row.notes
        assert m.row.within_distance_bound is not None


def test_frames_left_with_a_few_matches_are_noted() -> None:
    """Frames that kept 1–9 matches are counted apart from the fallback frames and noted
    above 5 %; where the usual frame has hundreds, as the prior's miss (a lost lock)."""
    from vo_eval.runner import odometry_stats

    class Steps:
        def __init__(self, n_matches: list[int]) -> None:
            self.cols = {"n_matches": np.array([0, *n_matches]),
                         "fallback": np.array([False, *(n == 0 for n in n_matches)])}  # fmt: skip

        def column(self, name: str) -> np.ndarray:
            return self.cols[name]

    lost = [300] * 14 + [3, 1, 0, 2, 9, 300]  # 20 steps: 4 weak (20 %), 1 fallback (5 %)
    stats = odometry_stats(Steps(lost), min_matches=10)  # type: ignore[arg-type]
    assert stats.fallback_frames == 1 and stats.note == (
        "4 of 20 frames (20.0 %) had only 1–9 matches: their steps rest on a few, possibly "
        "wrong, matches (a frame has 300 usually: the prior has probably missed the motion "
        "there)"
    )
    # a scene with few features everywhere: no blame on the prior
    sparse = odometry_stats(Steps([12] * 10 + [5] * 10), 10)  # type: ignore[arg-type]
    assert sparse.note == ("10 of 20 frames (50.0 %) had only 1–9 matches: their steps rest "
                           "on a few, possibly wrong, matches")  # fmt: skip
    assert odometry_stats(Steps([300] * 19 + [9]), 10).note == ""  # 1 of 20: 5 %, not over
    assert odometry_stats(Steps(lost), min_matches=2).note == (  # 1 is weak (5 %): no note
        ""
    )


def test_fallback_bound_share() -> None:
    from vo_eval.eval.evaluation import fallback_bound_share

    d = np.array([0.001, 0.008, np.nan, 0.002, 0.008])
    fb = np.array([False, True, False, False, True])
    # 2 · 64e-6 of (1 + 64 + 4 + 64)e-6: NaN frames count as nothing, as in E26.
    assert fallback_bound_share(d, fb) == pytest.approx(128 / 133)
    assert fallback_bound_share(np.zeros(3), np.ones(3, bool)) == 0.0
