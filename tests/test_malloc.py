"""Freed memory kept between frames: the corner detector's temporaries are not mapped
(page-faulted) afresh on every frame (vo_eval/malloc.py)."""

from __future__ import annotations

import platform

import cv2
import numpy as np

from vo_eval.config import FeatureConfig
from vo_eval.malloc import retain_freed_memory
from vo_eval.vo.features import detect_keypoints


def _page_faults_per_detection(images: list[np.ndarray], calls: int) -> list[int]:
    import resource

    faults = []
    for i in range(calls):
        before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        cv2.goodFeaturesToTrack(images[i % len(images)], 400, 0.01, 7.0)
        faults.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
    return faults


def test_detecting_keypoints_keeps_the_detectors_memory_mapped_between_frames() -> None:
    # The first detection sets it, wherever it runs (the decode pool detects before any
    # FeatureExtractor exists).
    detect_keypoints(np.zeros((48, 64), np.uint8), FeatureConfig())
    if platform.libc_ver()[0] != "glibc":
        assert retain_freed_memory() is False  # nothing to set: nothing was changed
        return
    assert retain_freed_memory() is True
    rng = np.random.default_rng(0)
    # Frames that stay alive around the detector, as in a run. Its 640 × 480 temporaries
    # are 8.4 MB: returned to the system after every call, they cost ≈ 1800 page faults
    # the next time; kept, none after the first call.
    images = [
        cv2.GaussianBlur(rng.integers(0, 256, (480, 640), dtype=np.uint8), (5, 5), 1.5)
        for _ in range(4)
    ]
    faults = _page_faults_per_detection(images, 8)
    assert max(faults[2:]) < 100, faults
