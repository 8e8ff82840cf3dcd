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

from collections.abc import Iterable, Iterator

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
    columns = data.reshape(m, -1)
    _check_window(window, order, m)
    out = np.empty_like(columns)
    given = (columns[:, j] for j in range(columns.shape[1]))
    ends = (columns[:window], columns[m - window :])
    for j, filtered in enumerate(savgol_columns(given, ends, m, window, order)):
        out[:, j] = filtered
    return out.reshape(data.shape)


def savgol_columns(
    columns: Iterable[NDArray[np.float64]],
    ends: tuple[NDArray[np.float64], NDArray[np.float64]],
    m: int,
    window: int,
    order: int,
) -> Iterator[NDArray[np.float64]]:
    """:func:`savgol_filter` of k columns of ``m`` samples, taken and given one after the
    other, each filtered into the same (m,) buffer (valid until the next is asked for):
    an (m, k) array is never needed, neither in nor out.

    Args:
        columns: the k columns, (m,) each; an iterator may make each as it is asked for.
        ends: the first and the last ``window`` samples of every column, (window, k)
            each: the polynomials fitted there give the first and last ``window // 2``
            samples (taken as matrices, as :func:`savgol_filter` of (m, k) did, so the
            result is the same to the bit).

    Raises:
        ValueError: as :func:`savgol_filter`.
    """
    _check_window(window, order, m)
    half = window // 2
    vander = np.polynomial.polynomial.polyvander(np.arange(-half, half + 1) / max(half, 1), order)
    fit = np.linalg.pinv(vander)  # (order + 1, window): the coefficients from the samples
    head = vander[:half] @ (fit @ ends[0])
    tail = vander[half + 1 :] @ (fit @ ends[1])
    centre = fit[0]  # the fitted value at the centre, as weights of the window's samples
    buffer = np.empty(m)
    for j, column in enumerate(columns):
        buffer[half : m - half] = np.correlate(column, centre, mode="valid")
        del column  # not held while the next is made
        buffer[:half] = head[:, j]
        buffer[m - half :] = tail[:, j]
        yield buffer


def _check_window(window: int, order: int, m: int) -> None:
    if window % 2 != 1 or not order < window <= m:
        raise ValueError(f"need an odd window in ({order}, {m}], got {window}")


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
