"""The two filters of scipy.signal the evaluation needs, built on numpy and scipy.fft.

Importing scipy.signal costs a run about 0.7 s of CPU holding the GIL (it imports
scipy.stats, scipy.interpolate and scipy.optimize whole, and scipy 1.17 parses every
decorated function's docstring while doing so). What the two do on the 200 frames of
``tum_fr1_xyz`` is far less: 0.13 ms to smooth its 664 mocap samples (three columns),
5.5 ms for the clock-offset estimate. ``benchmarks/end_to_end.py`` measures the run.
The tests compare both with scipy.signal's own: the correlation gives the same bits, the
smoothing agrees to 1e-12 of the signal's size.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

# scipy.fft is imported in the function that uses it: a run starts decoding its frames
# before it loads (vo_eval.app.executors.HEAVY_MODULES).


def savgol_filter(y: NDArray[np.float64], window: int, order: int) -> NDArray[np.float64]:
    """``scipy.signal.savgol_filter(y, window, order, axis=0, mode="interp")``.

    Each output sample is the least-squares polynomial of degree ``order`` over the
    ``window`` samples centred on it, evaluated there; the first and last ``window // 2``
    samples take the polynomial fitted to the first (last) ``window`` samples, evaluated
    at their own positions. The fit is posed on positions scaled to [−1, 1], which leaves
    every fitted value unchanged and keeps the normal equations well conditioned for any
    window.

    Args:
        y: (m,) or (m, k) samples on a uniform grid, filtered along axis 0.
        window: odd, order < window ≤ m.
        order: polynomial degree.

    Returns:
        A new array shaped like ``y``.

    Raises:
        ValueError: an even window, or one not in (order, m].
    """
    data = np.asarray(y, dtype=np.float64)
    m = data.shape[0]
    if window % 2 != 1 or not order < window <= m:
        raise ValueError(f"need an odd window in ({order}, {m}], got {window}")
    half = window // 2
    vander = np.polynomial.polynomial.polyvander(np.arange(-half, half + 1) / max(half, 1), order)
    fit = np.linalg.pinv(vander)  # (order + 1, window): the coefficients from the samples
    columns = data.reshape(m, -1)
    out = np.empty_like(columns)
    centre = fit[0]  # the fitted value at the centre, as weights of the window's samples
    for j in range(columns.shape[1]):
        out[half : m - half, j] = np.correlate(columns[:, j], centre, mode="valid")
    out[:half] = vander[:half] @ (fit @ columns[:window])
    out[m - half :] = vander[half + 1 :] @ (fit @ columns[m - window :])
    return out.reshape(data.shape)


def correlate_valid(
    a: tuple[NDArray[np.float64], ...], b: tuple[NDArray[np.float64], ...],
    pairs: tuple[tuple[int, int], ...],
) -> list[NDArray[np.float64]]:
    """``scipy.signal.correlate(b[q], a[p], mode="valid")`` for each ``(p, q)`` of
    ``pairs``: ``c[j] = Σ_i a[p][i] b[q][i + j]`` for 0 ≤ j ≤ len(b) − len(a), through
    FFTs, each input transformed once however many pairs use it.

    Args:
        a: 1-D arrays of one length n.
        b: 1-D arrays of one length ≥ n.
        pairs: indices into ``a`` and ``b``.

    Returns:
        One (len(b) − n + 1,) array per pair.
    """
    from scipy import fft

    n, size = a[0].shape[0], b[0].shape[0]
    # scipy.signal's transform length (the full correlation's) and its order of the
    # product (numpy's may fuse multiply-adds): the same bits as scipy.signal.correlate.
    # len(b) would do unaliased, but every estimate would move in its last bits.
    nfft = fft.next_fast_len(n + size - 1, real=True)
    fa = [fft.rfft(x[::-1], nfft) for x in a]
    fb = [fft.rfft(x, nfft) for x in b]
    return [fft.irfft(fb[q] * fa[p], nfft)[n - 1 : size] for p, q in pairs]
