"""vo_eval/eval/timesync.py: the mocap–camera clock offset from the yaw rates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.typing import NDArray

from vo_eval.eval.timesync import estimate_time_offset

T0 = 1_700_000_000_000_000_000
Signals = tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]


def turning_yaw(t_s: NDArray[np.float64], rng: np.random.Generator) -> NDArray[np.float64]:
    """A robot's turns: yaw-rate pulses of ±0.3..1 rad/s lasting 0.8..2 s with 0.3 s
    raised-cosine edges, 0.5..2 s apart; yaw integrated by the trapezoid rule."""
    rate = np.zeros_like(t_s)
    start = float(t_s[0]) + 0.5
    while start < t_s[-1]:
        length, ramp = rng.uniform(0.8, 2.0), 0.3
        peak = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 1.0)
        u = t_s - start
        edge = np.clip(np.minimum(u, length - u) / ramp, 0.0, 1.0)
        rate += peak * 0.5 * (1.0 - np.cos(np.pi * edge))
        start += length + rng.uniform(0.5, 2.0)
    steps = 0.5 * (rate[1:] + rate[:-1]) * np.diff(t_s)
    return np.concatenate([[0.0], np.cumsum(steps)])


def signals(
    offset_s: float,
    seed: int,
    duration_s: float = 60.0,
    vo_step_noise_rad: float = 0.0005,
    gt_noise_rad: float = 0.001,
    fine_step_s: float = 5e-4,
) -> Signals:
    """A 30 Hz VO (jittered stamps, random-walk heading error per frame) and a 120 Hz
    mocap (white yaw noise) of the same turns; the mocap stamps a pose taken at camera
    time t as t - offset_s, so ``offset_s`` is what must be added to them."""
    rng = np.random.default_rng(seed)
    fine = np.arange(-2.0, duration_s + 2.0, fine_step_s)
    yaw = turning_yaw(fine, rng)
    n = round(duration_s * 30)
    t_vo = np.sort(np.arange(n) / 30 + rng.uniform(0, 1 / 30) + rng.normal(0, 5e-4, n))
    heading = np.interp(t_vo, fine, yaw) + np.cumsum(rng.normal(0, vo_step_noise_rad, n))
    t_cam = np.arange(-1.0, duration_s + 1.0, 1 / 120)
    gt_yaw = np.interp(t_cam, fine, yaw) + rng.normal(0, gt_noise_rad, t_cam.shape)
    t_mocap = t_cam - offset_s
    return (
        T0 + np.rint(t_vo * 1e9).astype(np.int64),
        heading,
        T0 + np.rint(t_mocap * 1e9).astype(np.int64),
        gt_yaw,
    )


@pytest.mark.parametrize("offset_s", [0.137, -0.05])
@pytest.mark.parametrize("seed", [1, 2])
def test_known_offset_is_recovered_within_2_ms(offset_s: float, seed: int) -> None:
    est = estimate_time_offset(*signals(offset_s, seed))
    assert est.reliable and est.reason == ""
    assert est.offset_s == pytest.approx(offset_s, abs=0.002)
    assert est.correlation > 0.95
    assert est.n_samples == pytest.approx(60_000, rel=0.01)  # 60 s of 1 ms samples


def test_sub_step_refinement_and_heading_origin() -> None:
    vo_ns, heading, gt_ns, gt_yaw = signals(0.13745, 3, 30.0, 0.0, 0.0)
    # headings are compared through their rates: constant origins do not matter
    est = estimate_time_offset(vo_ns, heading - 1.0, gt_ns, gt_yaw + 4 * math.pi)
    assert abs(est.offset_s - 0.13745) < 1e-4  # a tenth of the 1 ms grid step
    assert est.correlation == pytest.approx(1.0, abs=1e-4)


def test_mocap_dropout_is_not_interpolated_across() -> None:
    vo_ns, heading, gt_ns, gt_yaw = signals(0.08, 4)
    t = (gt_ns - T0) / 1e9
    keep = (t < 20.0) | (t > 21.5)  # the body is lost for 1.5 s
    gt_yaw = gt_yaw.copy()
    gt_yaw[::50] = np.nan  # and a lost sample now and then, reported as NaN
    est = estimate_time_offset(vo_ns, heading, gt_ns[keep], gt_yaw[keep])
    assert est.reliable and est.offset_s == pytest.approx(0.08, abs=0.002)
    assert est.n_samples < 59_000  # the gap is left out of the overlap


def test_no_rotation_gives_nan_or_weak_correlation_and_a_flag() -> None:
    vo_ns, heading, gt_ns, gt_yaw = signals(0.1, 5, 20.0)
    still = estimate_time_offset(vo_ns, np.zeros_like(heading), gt_ns, np.full_like(gt_yaw, 0.3))
    assert not still.reliable and math.isnan(still.correlation) and math.isnan(still.offset_s)
    assert "no rotation in the VO heading" in still.reason
    rng = np.random.default_rng(6)
    noise_only = estimate_time_offset(
        vo_ns,
        np.cumsum(rng.normal(0, 0.002, heading.shape)),
        gt_ns,
        rng.normal(0, 0.002, gt_yaw.shape),
    )
    assert not noise_only.reliable and noise_only.correlation < 0.5
    assert "weak yaw-rate correlation" in noise_only.reason


def test_offset_beyond_the_search_range_is_flagged() -> None:
    est = estimate_time_offset(*signals(0.7, 7, 30.0), max_offset_s=0.5)
    assert not est.reliable and "widen max_offset_s" in est.reason
    wide = estimate_time_offset(*signals(0.7, 7, 30.0), max_offset_s=1.0)
    assert wide.reliable and wide.offset_s == pytest.approx(0.7, abs=0.002)


def test_degenerate_input() -> None:
    vo_ns, heading, gt_ns, gt_yaw = signals(0.0, 8, 10.0)
    apart = estimate_time_offset(vo_ns, heading, gt_ns + 100 * 10**9, gt_yaw)
    assert not apart.reliable and "does not overlap" in apart.reason
    few = estimate_time_offset(vo_ns[:2], heading[:2], gt_ns, gt_yaw)
    assert not few.reliable and "too few samples" in few.reason
    with pytest.raises(ValueError, match="must both be"):
        estimate_time_offset(vo_ns, heading[:-1], gt_ns, gt_yaw)
    with pytest.raises(ValueError, match="step_s"):
        estimate_time_offset(vo_ns, heading, gt_ns, gt_yaw, step_s=0.0)


@pytest.mark.parametrize("block", [997, 1 << 20])
def test_block_size_does_not_change_the_estimate(
    block: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The correlation is summed block by block: a tiny odd block (61 blocks, each
    meeting the ground truth over ±k_max around it) and one block over the whole grid
    must give the same sums, so the same estimate, as the default blocks."""
    import vo_eval.eval.timesync as ts

    sig = signals(0.061, 5)
    default = estimate_time_offset(*sig)
    monkeypatch.setattr(ts, "_BLOCK", block)
    other = estimate_time_offset(*sig)
    assert other.reliable and default.reliable
    assert other.offset_s == pytest.approx(default.offset_s, abs=1e-9)
    assert other.correlation == pytest.approx(default.correlation, abs=1e-12)
    assert other.n_samples == default.n_samples


def test_memory_is_bounded_for_a_long_trial() -> None:
    """A 10-minute trial is 600 k grid samples; correlating whole-grid arrays allocated
    74 MB at the peak (a dozen float arrays, complex FFTs of 1.2 M points; measured
    2026-12-13 before the blocks). Blocks keep the peak near 7 MB, and it no longer
    grows with the trial."""
    import tracemalloc

    sig = signals(-0.083, 9, duration_s=600.0, fine_step_s=5e-3)
    tracemalloc.start()
    try:
        est = estimate_time_offset(*sig)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert est.reliable and est.offset_s == pytest.approx(-0.083, abs=0.002)
    assert peak < 16 * 2**20, f"peak {peak / 2**20:.1f} MB"


# Recorded from estimate_time_offset before it was split into steps (commit 1bd9506,
# numpy 2.4.6, scipy 1.17.1): a refactoring pin, not an accuracy test (the tests above
# check the offsets against the known truth). The last bits come from the FFT library,
# so a numpy/scipy upgrade that changes its rounding may need these re-recorded; a
# change of the code under the same libraries must not.
_PINNED = [
    ("reliable_60s", "0x1.18555afc950fcp-3", "0x1.ff7c58defa1cap-1", 59900, True, ""),
    ("dropout", "0x1.462e99fd2daf7p-4", "0x1.ff77bd515ad87p-1", 58323, True, ""),
    ("edge", "0x1.0000000000000p-1", "0x1.c461593f34a13p-1", 29899, False,
     "the correlation peaks at the end of the search range (+0.500 s): widen max_offset_s = 0.5"),
    ("coarse_window", "-0x1.597576391e40bp-5", "0x1.ffa950edaff54p-1", 9934, True, ""),
    ("weak", "0x1.416af5304c2b7p-2", "0x1.6e15a798a4bc2p-5", 19900, False,
     "weak yaw-rate correlation 0.04 < 0.5: too little rotation, or the VO heading and the "
     "ground-truth yaw disagree"),
]


def _pinned_input(name: str) -> tuple[Signals, dict[str, float]]:
    if name == "reliable_60s":
        return signals(0.137, 11), {}
    if name == "dropout":
        vo_ns, heading, gt_ns, gt_yaw = signals(0.08, 15)
        t = (gt_ns - T0) / 1e9
        keep = (t < 20.0) | (t > 21.5)
        gt_yaw = gt_yaw.copy()
        gt_yaw[::50] = np.nan
        return (vo_ns, heading, gt_ns[keep], gt_yaw[keep]), {}
    if name == "edge":
        return signals(0.7, 12, 30.0), {"max_offset_s": 0.5}
    if name == "coarse_window":
        return signals(-0.042, 13, 20.0), {"step_s": 0.002, "window_s": 0.1, "max_offset_s": 0.3}
    rng = np.random.default_rng(14)
    vo_ns, heading, gt_ns, gt_yaw = signals(0.1, 14, 20.0)
    noisy = np.cumsum(rng.normal(0, 0.002, heading.shape))
    return (vo_ns, noisy, gt_ns, rng.normal(0, 0.002, gt_yaw.shape)), {}


@pytest.mark.parametrize(("name", "offset", "corr", "n", "reliable", "reason"), _PINNED)
def test_estimate_is_bit_identical_to_the_recorded_one(
    name: str, offset: str, corr: str, n: int, reliable: bool, reason: str
) -> None:
    sig, kwargs = _pinned_input(name)
    est = estimate_time_offset(*sig, **kwargs)
    assert (est.offset_s.hex(), est.correlation.hex()) == (offset, corr)
    assert (est.n_samples, est.reliable, est.reason) == (n, reliable, reason)


@pytest.mark.parametrize("stray_ns", [0, T0 - 3_600 * 10**9, T0 + 40 * 365 * 86_400 * 10**9])
def test_one_frame_stamped_far_from_the_others_is_no_grid_over_the_gap(stray_ns: int) -> None:
    """A first frame stamped 0 (a driver's), an hour early or one 40 years late: the 1 ms
    grid spans the gap (10^12 samples for 1970) but only its blocks near a frame are
    walked; the estimate is the one without the stray frame, to the grid's resolution."""
    vo_ns, vo_h, gt_ns, gt_y = signals(0.123, seed=4, duration_s=20.0)
    clean = estimate_time_offset(vo_ns, vo_h, gt_ns, gt_y)
    early = stray_ns < vo_ns[0]
    stray = (np.r_[stray_ns, vo_ns], np.r_[vo_h[0], vo_h]) if early else (
        np.r_[vo_ns, stray_ns], np.r_[vo_h, vo_h[-1]])
    got = estimate_time_offset(*stray, gt_ns, gt_y)
    assert clean.reliable and got.reliable
    assert got.offset_s == pytest.approx(clean.offset_s, abs=1e-3)
    assert got.correlation == pytest.approx(clean.correlation, abs=1e-3)


@pytest.mark.parametrize("strays", [(0,), (0, T0 + 10**18)])
def test_a_short_trial_of_stray_stamps_is_unreliable_at_once(strays: tuple[int, ...]) -> None:
    """Three or four frames, one or two of them stray: the median step is the stray jump,
    which widened the rate window and the gaps over the whole 10^12-sample grid (the
    second review: run hung again). The sampling is capped at 1 s: no rate, at once."""
    vo_ns = np.sort(np.r_[T0 + np.arange(2) * 33_000_000, strays]).astype(np.int64)
    gt_ns = T0 + np.arange(-100, 200) * 8_333_333
    got = estimate_time_offset(vo_ns, np.arange(vo_ns.size) * 0.1, gt_ns,
                               np.sin(np.arange(gt_ns.size) / 30.0))
    assert not got.reliable
