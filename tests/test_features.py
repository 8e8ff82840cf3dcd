from __future__ import annotations

import cv2
import numpy as np
import pytest
from conftest import SAMPLE

from vo_eval.config import CameraConfig, Detector, ExtrinsicConfig, FeatureConfig, SensorConfig
from vo_eval.features import (
    FeatureExtractor,
    back_project,
    camera_to_base_rotation,
    level_from_gravity,
    undistort_pixels,
)

CAM = CameraConfig(fx=500.0, fy=510.0, cx=320.0, cy=240.0, distortion=(0.0,) * 5)


def test_e3_back_projection() -> None:
    uv = np.array([[320.0, 240.0], [420.0, 140.0]])
    z = np.array([2.0, 1.5])
    xyz = back_project(uv, z, CAM)
    # x = z (u − u0)/fx = 1.5·100/500 = 0.3; y = 1.5·(−100)/510.
    np.testing.assert_allclose(xyz, [[0, 0, 2.0], [0.3, -150 / 510, 1.5]])


def test_undistortion_inverts_opencv_projection() -> None:
    cam = CameraConfig(distortion=(0.2624, -0.9531, -0.0054, 0.0026, 1.1633))
    k = np.array([[cam.fx, 0, cam.cx], [0, cam.fy, cam.cy], [0, 0, 1]])
    rng = np.random.default_rng(0)
    ideal = np.column_stack([rng.uniform(60, 580, 50), rng.uniform(40, 440, 50)])
    rays = np.column_stack(
        [(ideal[:, 0] - cam.cx) / cam.fx, (ideal[:, 1] - cam.cy) / cam.fy, np.ones(50)]
    )
    distorted, _ = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), k, np.array(cam.distortion))
    back = undistort_pixels(distorted.reshape(-1, 2), cam)
    np.testing.assert_allclose(back, ideal, atol=0.05)
    assert np.max(np.abs(distorted.reshape(-1, 2) - ideal)) > 1.0  # the lens really distorts


def test_pitch_down_rotation_and_levelling() -> None:
    r = camera_to_base_rotation(ExtrinsicConfig(pitch_rad=0.3))
    np.testing.assert_allclose(r @ [0, 0, 1], [0, np.sin(0.3), np.cos(0.3)], atol=1e-12)
    rng = np.random.default_rng(1)
    for _ in range(20):
        g = rng.normal(size=3) + [0, 3, 0]
        lev = level_from_gravity(g)
        np.testing.assert_allclose(
            camera_to_base_rotation(lev) @ (g / np.linalg.norm(g)), [0, 1, 0], atol=1e-12
        )


def _scene() -> tuple[np.ndarray, np.ndarray]:
    img = cv2.imread(str(SAMPLE / "rgb" / "1305031102.175304.png"))
    depth = np.full((480, 640), 2.0, np.float32)
    depth[:, 560:] = 0.0  # no reading on the right
    depth[360:, :300] = 9.0  # beyond depth_max
    return img, depth


@pytest.mark.parametrize("detector", list(Detector))
def test_extractor_drops_invalid_depth(detector: Detector) -> None:
    img, depth = _scene()
    ext = FeatureExtractor(FeatureConfig(detector=detector), CAM, SensorConfig())
    f = ext(img, depth)
    assert f.n_detected > len(f) > 0
    assert np.all(f.uv_px[:, 0] < 560) and not np.any((f.uv_px[:, 0] < 300) & (f.uv_px[:, 1] > 360))
    np.testing.assert_allclose(f.xyz_m[:, 2], 2.0)
    assert f.err_m.shape == f.xyz_m.shape and np.all(f.err_m > 0)


def test_extrinsic_offset_and_pitch_applied() -> None:
    img, depth = _scene()
    ext = ExtrinsicConfig(pitch_rad=0.2, offset_m=(0.0, -0.3, 0.1))
    plain = FeatureExtractor(FeatureConfig(), CAM, SensorConfig())(img, depth)
    moved = FeatureExtractor(FeatureConfig(), CAM, SensorConfig(), ext)(img, depth)
    r = camera_to_base_rotation(ext)
    np.testing.assert_allclose(moved.xyz_m, plain.xyz_m @ r.T + [0.0, -0.3, 0.1], atol=1e-12)


def test_depth_sampling_bilinear_on_surfaces_nearest_at_edges() -> None:
    from vo_eval.features import sample_depth

    v, u = np.mgrid[0:40, 0:60].astype(np.float32)
    plane = (1.0 + 0.01 * u + 0.005 * v).astype(np.float32)  # a slanted surface
    pts = np.array([[10.25, 20.5], [33.7, 5.1]])
    np.testing.assert_allclose(
        sample_depth(plane, pts, 0.02), 1.0 + 0.01 * pts[:, 0] + 0.005 * pts[:, 1], rtol=1e-6
    )
    step = plane.copy()
    step[:, 11:] += 1.0  # an object edge between columns 10 and 11
    np.testing.assert_allclose(sample_depth(step, np.array([[10.25, 20.5]]), 0.02), [step[20, 10]])
    holes = plane.copy()
    holes[21, 11] = 0.0
    np.testing.assert_allclose(
        sample_depth(holes, np.array([[10.25, 20.5]]), 0.02), [plane[20, 10]]
    )
    # Integer positions read exactly the pixel.
    np.testing.assert_array_equal(sample_depth(step, np.array([[11.0, 3.0]]), 0.02), [step[3, 11]])


def test_subpixel_refinement_finds_a_known_corner() -> None:
    from vo_eval.features import refine_subpixel

    img = np.zeros((60, 60), np.uint8)
    # A corner at (30.4, 25.7), drawn with 16× supersampling.
    big = np.zeros((960, 960), np.uint8)
    big[int(25.7 * 16) :, int(30.4 * 16) :] = 255
    img = cv2.resize(big, (60, 60), interpolation=cv2.INTER_AREA)
    # OpenCV puts pixel centres at integers: the corner is at (29.9, 25.19) there.
    truth = np.array([30.4 - 0.5, int(25.7 * 16) / 16 - 0.5])
    start = np.array([[30.0, 26.0]])
    out = refine_subpixel(img, start)
    assert np.linalg.norm(out[0] - truth) < 0.3 < np.linalg.norm(start[0] - truth)
