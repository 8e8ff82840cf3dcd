from __future__ import annotations

import itertools
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest
from conftest import SAMPLE

import vo_eval.vo.features as features_mod
from vo_eval.config import (
    CameraConfig,
    Correspondence,
    Detector,
    ExtrinsicConfig,
    FeatureConfig,
    SensorConfig,
)
from vo_eval.vo.features import (
    FeatureExtractor,
    back_project,
    camera_to_base_rotation,
    detect_frame,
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
    from vo_eval.vo.features import sample_depth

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
    from vo_eval.vo.features import refine_subpixel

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


# --- sub-pixel depth from a local inverse-depth plane (tracking, slope term) ------------


def _plane_image(
    normal: tuple[float, float, float], c: float, shape: tuple[int, int] = (480, 640)
) -> np.ndarray:
    """Depth (float32, m) of the plane n·X = c seen through CAM, at the pixel centres."""
    v, u = np.mgrid[0 : shape[0], 0 : shape[1]].astype(np.float64)
    n = np.asarray(normal)
    ray = n[0] * (u - CAM.cx) / CAM.fx + n[1] * (v - CAM.cy) / CAM.fy + n[2]
    with np.errstate(divide="ignore"):
        return np.where(c * ray > 0, c / ray, np.inf).astype(np.float32)  # inf: not seen


def _plane_truth(
    normal: tuple[float, float, float], c: float, uv: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth at sub-pixel positions and its image gradient, worked out by hand:
    z = c / (n·r), r = ((u − cx)/fx, (v − cy)/fy, 1), so ∂z/∂u = −z² n_x / (c fx)."""
    n = np.asarray(normal)
    ray = n[0] * (uv[:, 0] - CAM.cx) / CAM.fx + n[1] * (uv[:, 1] - CAM.cy) / CAM.fy + n[2]
    z = c / ray
    return z, -(z**2) * n[0] / (c * CAM.fx), -(z**2) * n[1] / (c * CAM.fy)


def _tolerance(sensor: SensorConfig) -> Callable[[np.ndarray], np.ndarray]:
    from vo_eval.vo.sensor import inverse_depth_error

    return lambda z: inverse_depth_error(z, sensor, 1 / 5000)


EXACT = SensorConfig(depth_error_factor=1e-6)  # what the simulator writes for exact depth


def test_plane_depth_is_exact_on_a_sloped_plane_at_sub_pixel_positions() -> None:
    from vo_eval.vo.features import plane_depth

    normal, c = (0.4, -0.6, 1.0), 2.0  # a floor-like plane, steep in both directions
    depth = _plane_image(normal, c)
    rng = np.random.default_rng(3)
    uv = np.column_stack([rng.uniform(20, 620, 200), rng.uniform(20, 460, 200)])
    z, gu, gv = _plane_truth(normal, c, uv)
    fit = plane_depth(depth, uv, 7, _tolerance(EXACT))
    assert fit.flat.all()
    np.testing.assert_allclose(fit.z_m, z, rtol=2e-6)
    np.testing.assert_allclose(fit.dz_du, gu, rtol=1e-3)
    np.testing.assert_allclose(fit.dz_dv, gv, rtol=1e-3)


def test_plane_depth_rejects_creases_edges_and_holes_but_not_sensor_noise() -> None:
    from vo_eval.vo.features import plane_depth

    floor = _plane_image((0.0, 1.0, 0.3), 0.9)  # seen at a grazing angle
    wall = _plane_image((0.0, 0.0, 1.0), 3.0)
    crease = np.where(floor < wall, floor, wall)  # continuous where they meet
    meet = int(np.flatnonzero(np.abs(crease[:, 320] - 3.0) > 1e-4)[0])  # first floor row
    near = np.array([[320.0, meet + 0.3], [320.0, meet - 1.6]])
    far = np.array([[320.0, meet + 30.0], [320.0, meet - 30.0]])
    fit = plane_depth(crease, np.vstack([near, far]), 7, _tolerance(EXACT))
    assert fit.flat.tolist() == [False, False, True, True]
    edge = wall.copy()
    edge[:, 330:] = 2.0  # an object in front: a jump in depth
    holes = wall.copy()
    holes[200:280, 322:329] = 0.0  # no reading under 5 of the window's 7 columns
    noise = SensorConfig()  # E2: dz = 4 · 1.4e-3 z², i.e. 5.6e-3 /m in inverse depth
    for img in (edge, holes):
        assert not plane_depth(img, np.array([[327.0, 240.0]]), 7, _tolerance(noise)).flat[0]
    # A box standing on the floor: a bend whose residuals from one plane stay well inside
    # one reading's E2 bound, but it is curvature, many σ of the fit. Near the bend the
    # plane reads the wrong depth; the windows where that error is a sizeable fraction of
    # the sensor's σ (E2 / 3) are caught, the rest read within a fraction of it.
    box = _plane_image((0.0, 0.0, 1.0), 2.0)
    low = _plane_image((0.0, 1.0, 0.05), 0.45)  # floor 0.45 m below, camera pitched 0.05
    base = np.where(low < box, low, box)
    row = int(np.flatnonzero(np.abs(base[:, 320] - 2.0) > 1e-4)[0])  # the box's bottom row
    rows = np.arange(row - 5, row + 6, dtype=np.float64)
    bent = plane_depth(base, np.column_stack([np.full(rows.size, 320.0), rows]), 7,
                       _tolerance(noise))
    true = base[rows.astype(int), 320].astype(np.float64)
    sigma = noise.depth_error_factor * noise.quantization_coeff * true**2 / 3
    err = np.abs(bent.z_m - true)
    assert err.max() > sigma.max()  # the bend does matter
    assert not bent.flat[err > 0.6 * sigma].any()
    assert np.all(err[bent.flat] < 0.6 * sigma[bent.flat])
    w_win = 1.0 / base[row - 3 : row + 4, 317:324].astype(np.float64)  # centred on the bend
    fit = np.polyval(np.polyfit(np.arange(7.0), w_win[:, 3], 1), np.arange(7.0))[:, None]
    assert np.max(np.abs(w_win - fit)) < noise.depth_error_factor * noise.quantization_coeff
    # Readings anywhere within E2 of a plane: one surface.
    rng = np.random.default_rng(4)
    dw = noise.depth_error_factor * noise.quantization_coeff
    noisy = (1.0 / (1.0 / wall + rng.uniform(-dw, dw, wall.shape))).astype(np.float32)
    uv = np.column_stack([rng.uniform(20, 620, 300), rng.uniform(20, 460, 300)])
    assert plane_depth(noisy, uv, 7, _tolerance(noise)).flat.all()
    # Windows leaving the image, and NaN positions, have no fit.
    out = plane_depth(wall, np.array([[1.0, 240.0], [np.nan, 3.0]]), 7, _tolerance(noise))
    assert not out.flat.any() and np.isnan(out.z_m).all()


@pytest.mark.parametrize("tracked", [True, False])
def test_slope_term_adds_the_planes_depth_gradient_to_e2(tracked: bool) -> None:
    """With the slope term on, dz = E2 + du |∂z/∂u| + dv |∂z/∂v| with the gradient of the
    plane the features lie on (worked out from the plane, not the code); off: E2 only."""
    from vo_eval.config import Correspondence

    img, _ = _scene()
    normal, c = (0.3, -0.5, 1.0), 2.2
    depth = _plane_image(normal, c)
    mode = Correspondence.TRACKED if tracked else Correspondence.REDETECT
    for slope in (False, True):
        sensor = SensorConfig(slope_term=slope, pixel_error_px=0.8)
        f = FeatureExtractor(FeatureConfig(undistort=False), CAM, sensor, None, mode)(img, depth)
        assert len(f) > 100
        z, gu, gv = _plane_truth(normal, c, f.uv_px)
        e2 = sensor.depth_error_factor * sensor.quantization_coeff * z**2
        expected = e2 + (0.8 * (np.abs(gu) + np.abs(gv)) if slope else 0.0)
        np.testing.assert_allclose(f.err_m[:, 2], expected, rtol=1e-3)
        assert np.all(expected - e2 > 0.02 * e2) if slope else True  # the term is felt


def test_tracked_features_land_on_the_exact_image_motion() -> None:
    """Tracking on a noise-free render: each feature lands where the exact 3-D point
    projects in the next frame, from a start 1.5 px off, with the plane's depth there."""
    from vo_eval.config import Correspondence
    from vo_eval.sim.config import sim_config_from_table
    from vo_eval.sim.render import Renderer, camera_in_world, extrinsic_of, shade
    from vo_eval.sim.scene import build_scene

    sim = sim_config_from_table(
        {
            "camera": {"width_px": 320, "height_px": 240, "fx": 295.0, "fy": 291.0,
                       "cx": 160.2, "cy": 118.7},
            "room": {"texel_m": 0.012, "tile_px": 96},
        },
        "test",
    )
    cam = sim.camera
    r = Renderer(cam, build_scene(sim.room))
    poses = np.array([[3.0, 3.0, -0.2], [3.012, 2.998, -0.18]])  # 1.2 cm, 0.02 rad
    hits = [r.cast(p) for p in poses]
    camera = CameraConfig(fx=cam.fx, fy=cam.fy, cx=cam.cx, cy=cam.cy, distortion=(0.0,) * 5)
    ext = FeatureExtractor(FeatureConfig(), camera, EXACT, extrinsic_of(cam),
                           Correspondence.TRACKED)
    f0, f1 = (ext(shade(h, r.scene), h.depth_m) for h in hits)
    assert len(f0) > 80
    ij = np.rint(f0.uv_px).astype(np.intp)
    z0 = hits[0].depth_m[ij[:, 1], ij[:, 0]].astype(np.float64)
    ray = np.column_stack([(ij[:, 0] - cam.cx) / cam.fx, (ij[:, 1] - cam.cy) / cam.fy,
                           np.ones(len(z0))])
    r_wc, o = camera_in_world(cam, poses[0])
    exact = r.project(poses[1], (z0[:, None] * ray) @ r_wc.T + o)  # (u, v, z) in frame 1
    tracked = ext.track(f0, f1, exact[:, :2] + 1.5)
    ok = np.all(np.isfinite(tracked.xyz_m), axis=1)
    assert ok.mean() > 0.8
    px_err = np.linalg.norm(tracked.uv_px[ok] - exact[ok, :2], axis=1)
    assert np.median(px_err) < 0.05
    z_cam = ((tracked.xyz_m[ok] - ext.offset) @ ext.rotation)[:, 2]
    assert np.median(np.abs(z_cam - exact[ok, 2])) < 1e-3
    # Rows are the previous features: the lifted point projects back to its pixel.
    np.testing.assert_allclose(ext.project(tracked.xyz_m[ok]), tracked.uv_px[ok], atol=1e-6)


def test_tracking_across_a_change_of_image_size_loses_every_track() -> None:
    from vo_eval.config import Correspondence

    img, depth = _scene()
    ext = FeatureExtractor(FeatureConfig(), CAM, SensorConfig(), None, Correspondence.TRACKED)
    f0 = ext(img, depth)
    f1 = ext(img[:240, :320], depth[:240, :320])
    lost = ext.track(f0, f1, f0.uv_px)
    assert len(f0) > 0 and np.isnan(lost.xyz_m).all()
    same = ext.track(f0, ext(img, depth), f0.uv_px)  # the same frame: every track stays put
    ok = np.isfinite(same.xyz_m).all(axis=1)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(same.xyz_m[ok], f0.xyz_m[ok], atol=1e-6)


def test_depth_step_is_read_from_the_data() -> None:
    from vo_eval.vo.features import depth_step_m

    plane = _plane_image((0.3, -0.2, 1.0), 2.0)
    tum = (np.rint(plane * 5000) / np.float32(5000)).astype(np.float32)  # a 16-bit PNG's
    mm = (np.rint(plane * 1000) / np.float32(1000)).astype(np.float32)  # ROS 16UC1's
    assert depth_step_m(tum) == pytest.approx(1 / 5000, rel=5e-3)  # float32 of k/5000
    assert depth_step_m(mm) == pytest.approx(1 / 1000, rel=5e-3)
    assert depth_step_m(plane) < 1e-4  # float depth: a step well below a 16-bit unit
    assert depth_step_m(np.full((64, 64), 2.0, np.float32)) == 0.0  # one value only
    assert depth_step_m(np.full((8, 8), np.nan, np.float32)) == 0.0


def _sample_frames(n: int) -> list[tuple[np.ndarray, np.ndarray]]:
    from vo_eval.config import load_config
    from vo_eval.io.tum import TumSource

    with TumSource(SAMPLE, load_config([], dataset_dir=SAMPLE)) as src:
        frames = list(itertools.islice(src.frames(), 0, 4 * n, 4))  # some motion between
    return [(f.bgr, f.depth_m) for f in frames]


@pytest.mark.parametrize(
    ("tracked", "features"),
    [(True, FeatureConfig()), (False, FeatureConfig(subpixel=True)),
     (False, FeatureConfig(detector=Detector.ORB, max_features=150))],
)
def test_a_detection_made_on_another_thread_gives_the_features_bit_for_bit(
    tracked: bool, features: FeatureConfig, monkeypatch: pytest.MonkeyPatch
) -> None:
    frames = _sample_frames(3)
    # A frame of coarser depth first: the running depth step must come out the same.
    frames[0] = (frames[0][0], (np.round(frames[0][1] * 250.0) / 250.0).astype(np.float32))
    corr = Correspondence.TRACKED if tracked else Correspondence.REDETECT
    cam, sensor = CameraConfig(), SensorConfig(slope_term=True)
    in_core = FeatureExtractor(features, cam, sensor, correspondence=corr)
    beside = FeatureExtractor(features, cam, sensor, correspondence=corr)
    with ThreadPoolExecutor(2) as pool:
        found = list(pool.map(lambda f: detect_frame(f[0], f[1], features, tracked), frames))
    calls: list[int] = []
    detect_here = features_mod.detect_frame

    def counted(*args: object, **kwargs: object) -> features_mod.Detection:
        calls.append(1)
        return detect_here(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(features_mod, "detect_frame", counted)
    for (bgr, depth), det in zip(frames, found, strict=True):
        want = in_core(bgr, depth)
        detected_here = len(calls)
        got = beside(bgr, depth, det)
        assert len(calls) == detected_here  # the detection given was used
        assert len(want) > 20
        for name in ("uv_px", "xyz_m", "err_m"):
            assert np.array_equal(getattr(want, name), getattr(got, name), equal_nan=True)
        assert want.n_detected == got.n_detected
        if tracked:
            assert want.images is not None and got.images is not None
            assert np.array_equal(want.images.gray, got.images.gray)
            assert want.images.depth_step_m == got.images.depth_step_m
    assert in_core._depth_step == beside._depth_step


def test_a_detection_made_with_another_config_is_not_used() -> None:
    (bgr, depth), = _sample_frames(1)
    few = detect_frame(bgr, depth, FeatureConfig(max_features=10), True)
    extract = FeatureExtractor(FeatureConfig(), CameraConfig(), SensorConfig(),
                               correspondence=Correspondence.TRACKED)
    assert few.n_detected == 10
    assert extract(bgr, depth, few).n_detected == extract(bgr, depth).n_detected > 100
    # Nor one made for re-detection by a tracking extractor (no smoothed image, no step).
    redetected = detect_frame(bgr, depth, FeatureConfig(), False)
    got = extract(bgr, depth, redetected)
    assert got.images is not None and got.images.depth_step_m > 0
