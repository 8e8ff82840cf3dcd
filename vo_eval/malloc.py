"""Freed memory kept in the process between frames (glibc's malloc), not mapped afresh.

OpenCV's corner detector (``cv2.goodFeaturesToTrack``) allocates about 28 bytes a pixel of
temporaries on every call (8.4 MB at 640 × 480: the two image gradients, their three
products, the eigenvalue image and its dilation) and frees them before it returns. glibc
hands a free top of the heap larger than its trim threshold back to the system (by
default twice the largest block it has mapped, ≈ 7 MB here), so the next frame maps and
zero-fills the same pages again: ≈ 1800 page faults a frame, as much system time as the
detector's own arithmetic (measured on one core: 1.3–1.9 ms of system time in a
3.3–4.7 ms call).

With the mapping threshold fixed at 4 MiB (above the detector's largest block at
640 × 480, 3.7 MB) and the trim threshold at 16 MiB, those blocks come from the heap and
up to 16 MiB of free top stay mapped, per allocation arena (one per thread that
allocates), for the next frame. Nothing is computed differently. The price is memory
kept: ``vo-eval run`` on 200 real 640 × 480 frames (decode pool and figures) faults
55 000–72 000 times instead of 190 000–285 000, 0.26–0.45 s of system time instead of
0.50–0.86 s, and peaks at 253–262 MB instead of 229–249 MB; on synthetic trials
(``benchmarks/memory.py``'s) the peak is unchanged at 160 × 120 (1 000 and 20 000 frames)
and at 640 × 480 unchanged or 12–15 MB higher from run to run. Higher thresholds keep more
(32 MiB / 64 MiB: +30 MB). Larger images (blocks above 4 MiB) are mapped afresh as before.
"""

from __future__ import annotations

import functools

# mallopt parameters (glibc <malloc.h>).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 4 * 1024 * 1024
TRIM_THRESHOLD_BYTES = 16 * 1024 * 1024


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

