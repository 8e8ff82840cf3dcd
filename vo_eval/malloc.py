"""Freed memory kept in the process between frames (glibc's malloc), not mapped afresh.

OpenCV's corner detector (``cv2.goodFeaturesToTrack``) allocates about 28 bytes a pixel of
temporaries on every call (8.4 MB at 640 × 480: the two image gradients, their three
products, the eigenvalue image and its dilation) and frees them before it returns. glibc
hands a free top of the heap larger than its trim threshold back to the system (by
default twice the largest block it has mapped, ≈ 7 MB here), so the next frame maps and
zero-fills the same pages again: ≈ 1800 page faults a frame, as much system time as the
detector's own arithmetic (measured: 1.5–1.9 ms of a 3.3–4.0 ms call on one core).

With the mapping threshold raised to 32 MiB (glibc's upper limit on 64-bit) and the trim
threshold to 64 MiB, blocks below 32 MiB come from the heap and up to 64 MiB of free top
stay mapped for the next frame. Nothing is computed differently. The peak memory does
not grow: the pages kept were in use at the peak; what is kept beyond it is at most the
trim threshold per allocation arena (one per thread that allocates).
"""

from __future__ import annotations

import functools

# mallopt parameters (glibc <malloc.h>).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 * 1024 * 1024
TRIM_THRESHOLD_BYTES = 64 * 1024 * 1024


@functools.cache
def retain_freed_memory() -> bool:
    """Raise glibc's mapping and trim thresholds for the whole process (module docstring);
    done once, later calls return the first answer.

    Returns:
        Whether the C library took both settings: False where there is no glibc
        ``mallopt`` (macOS, Windows, musl's no-op), and nothing is changed there.
    """
    import ctypes  # only here: the one use, once per process

    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    # Both or neither: setting the trim threshold alone freezes the mapping threshold at
    # its 128 KiB default, and every detector temporary would be mapped afresh.
    if mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) != 1:
        return False
    return bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1)
