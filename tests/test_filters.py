"""vo_eval/eval/filters.py: Savitzky–Golay smoothing and FFT cross-correlation, against
scipy.signal's own and against values derived by hand."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from vo_eval.eval.filters import correlate_valid, savgol_filter


@pytest.mark.parametrize(
    ("m", "window", "order"),
    [(5, 5, 2), (6, 5, 2), (20, 5, 2), (17, 17, 2), (1000, 15, 2), (300, 31, 3), (40, 7, 1),
     (9, 3, 2), (200_000, 201, 2)],
)
def test_savgol_is_scipy_signals_interp_mode(m: int, window: int, order: int) -> None:
    rng = np.random.default_rng(m + window)
    y = rng.normal(size=(m, 3)).cumsum(axis=0)
    ours = savgol_filter(y, window, order)
    theirs = signal.savgol_filter(y, window, order, axis=0, mode="interp")
    scale = float(np.abs(theirs).max())
    assert np.abs(ours - theirs).max() <= 1e-12 * scale
    one = savgol_filter(y[:, 1], window, order)  # 1-D input: the same up to rounding
    np.testing.assert_allclose(one, ours[:, 1], rtol=0, atol=1e-13 * scale)


def test_savgol_keeps_a_polynomial_of_its_order_everywhere() -> None:
    """A least-squares fit of degree 2 reproduces any quadratic exactly, at the edges
    too (mode interp evaluates the edge fit); a cubic it does not."""
    x = np.linspace(-3.0, 5.0, 41)
    quadratic = 0.7 - 1.3 * x + 0.45 * x**2
    np.testing.assert_allclose(savgol_filter(quadratic, 15, 2), quadratic, rtol=0, atol=1e-12)
    cubic = quadratic + 0.2 * x**3
    assert np.abs(savgol_filter(cubic, 15, 2) - cubic).max() > 1e-3


def test_savgol_centre_weight_is_the_hand_derived_one() -> None:
    """An impulse in the interior gives the hat matrix's centre entry back:
    h0 = 3(3k² + 3k − 1)/((2k − 1)(2k + 1)(2k + 3)) for a quadratic over 2k + 1 samples."""
    for k in (2, 7, 30):
        impulse = np.zeros(8 * k + 1)
        impulse[4 * k] = 1.0
        h0 = 3 * (3 * k**2 + 3 * k - 1) / ((2 * k - 1) * (2 * k + 1) * (2 * k + 3))
        assert savgol_filter(impulse, 2 * k + 1, 2)[4 * k] == pytest.approx(h0, rel=1e-13)


@pytest.mark.parametrize(("m", "window"), [(10, 4), (10, 11), (10, 1), (3, 5)])
def test_savgol_refuses_a_window_it_cannot_fit(m: int, window: int) -> None:
    with pytest.raises(ValueError, match="odd window"):
        savgol_filter(np.zeros(m), window, 2)


@pytest.mark.parametrize(("n", "size"), [(1, 1), (5, 5), (100, 1101), (4096, 5097), (777, 778)])
def test_correlate_valid_is_the_definition(n: int, size: int) -> None:
    rng = np.random.default_rng(n)
    a = tuple(rng.normal(size=n) for _ in range(2))
    b = tuple(rng.normal(size=size) for _ in range(3))
    pairs = ((0, 0), (1, 2), (0, 2), (1, 1))
    got = correlate_valid(a, b, pairs)
    for (p, q), c in zip(pairs, got, strict=True):
        direct = np.array([a[p] @ b[q][j : j + n] for j in range(size - n + 1)])
        np.testing.assert_allclose(c, direct, rtol=0, atol=1e-10 * np.sqrt(n))
        assert np.array_equal(c, signal.correlate(b[q], a[p], mode="valid", method="fft"))
