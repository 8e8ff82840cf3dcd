"""Rendering (vo_eval/sim/render.py, scene.py) and the sensor noise (noise.py)."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import cv2
import numpy as np
import pytest

from vo_eval.sim.config import SimConfig, sim_config_from_table
from vo_eval.sim.noise import edge_mask, noisy_depth, rounded_gaussian_table
from vo_eval.sim.render import Renderer, camera_in_world, shade
from vo_eval.sim.scene import build_scene


def small(**tables: Any) -> SimConfig:
    base: dict[str, Any] = {
        "camera": {
            "width_px": 160,
            "height_px": 120,
            "fx": 150.0,
            "fy": 148.0,
            "cx": 80.3,
            "cy": 59.6,
        },
        "room": {"boxes": [], "texel_m": 0.02, "tile_px": 64},
    }
    for name, table in tables.items():
        base[name] = {**base.get(name, {}), **table}
    return sim_config_from_table(base, "test")


def renderer(cfg: SimConfig) -> Renderer:
    return Renderer(cfg.camera, build_scene(cfg.room))


def test_point_on_wall_projects_to_its_pixel_and_depth() -> None:
    cfg = small(camera={"pitch_rad": 0.0, "height_m": 0.5, "forward_m": 0.1, "left_m": 0.05})
    cam, room = cfg.camera, cfg.room
    pose = np.array([2.0, 3.0, 0.0])  # facing +x: the wall x = size_x is ahead
    r = renderer(cfg)
    # Camera centre and axes worked out by hand for yaw 0, no pitch: optical z = +x,
    # optical x (right) = −y, optical y (down) = −z.
    c = np.array([2.0 + cam.forward_m, 3.0 + cam.left_m, cam.height_m])
    assert np.allclose(camera_in_world(cam, pose)[1], c)
    u, v = 101, 37
    depth = room.size_x_m - c[0]
    point = np.array(
        [room.size_x_m, c[1] - depth * (u - cam.cx) / cam.fx, c[2] - depth * (v - cam.cy) / cam.fy]
    )
    hit = r.cast(pose)
    assert hit.depth_m[v, u] == pytest.approx(depth, rel=1e-6)
    assert hit.face[v, u] == 1  # wall x = size_x
    assert np.allclose(r.project(pose, point[None, :])[0], [u, v, depth])


def test_floor_depth_for_camera_height_and_pitch() -> None:
    h, pitch = 0.42, 0.12
    cfg = small(camera={"pitch_rad": pitch, "height_m": h})
    cam = cfg.camera
    r = renderer(cfg)
    hit = r.cast(np.array([4.0, 3.2, 0.7]))
    for v in (90, 119):
        for u in (0, 80, 159):
            ry = (v - cam.cy) / cam.fy
            # Down component of the ray (rx, ry, 1) pitched down by φ: cos φ·ry + sin φ.
            expected = h / (math.cos(pitch) * ry + math.sin(pitch))
            assert hit.depth_m[v, u] == pytest.approx(expected, rel=1e-5)
            assert hit.face[v, u] == 4  # floor
            ray = np.array([(u - cam.cx) / cam.fx, ry, 1.0])
            cos_inc = (math.cos(pitch) * ry + math.sin(pitch)) / np.linalg.norm(ray)
            assert hit.cos_incidence[v, u] == pytest.approx(cos_inc, rel=1e-5)


def test_box_occludes_the_wall() -> None:
    cfg = small(
        camera={"pitch_rad": 0.0, "height_m": 0.5, "forward_m": 0.0},
        room={"boxes": [{"center_xy_m": [5.0, 3.0], "size_m": [0.4, 0.6, 1.0]}]},
    )
    r = renderer(cfg)
    hit = r.cast(np.array([2.0, 3.0, 0.0]))
    cy, cx = round(cfg.camera.cy), round(cfg.camera.cx)
    assert hit.depth_m[cy, cx] == pytest.approx(5.0 - 0.2 - 2.0, rel=1e-6)
    assert hit.face[cy, cx] == 6  # box 0, face x = low (seen from −x)
    assert hit.face[2, 2] == 1 or hit.face[2, 2] in (2, 3, 5)  # the corner sees the room


def test_every_pixel_samples_its_own_face_texture() -> None:
    cfg = small(room={"boxes": [{"center_xy_m": [6.0, 2.5], "size_m": [0.5, 0.5, 0.6]}]})
    r = renderer(cfg)
    hit = r.cast(np.array([3.0, 3.0, -0.4]))
    assert len(np.unique(hit.face)) >= 4
    for f in np.unique(hit.face):
        x0, y0, w, h = r.scene.block[f]
        sel = hit.face == f
        # bilinear taps stay inside the face's block (its border is replicated)
        assert hit.map_x[sel].min() >= x0 and hit.map_x[sel].max() <= x0 + w - 1
        assert hit.map_y[sel].min() >= y0 and hit.map_y[sel].max() <= y0 + h - 1


def test_image_motion_matches_the_geometry() -> None:
    """Texture is glued to the surfaces: tracked corners move as depth + motion predict."""
    cfg = small(
        camera={
            "width_px": 320,
            "height_px": 240,
            "fx": 295.0,
            "fy": 291.0,
            "cx": 160.2,
            "cy": 118.7,
        },
        room={
            "texel_m": 0.012,
            "tile_px": 96,
            "boxes": [{"center_xy_m": [6.0, 2.0], "size_m": [0.6, 0.6, 0.9]}],
        },
    )
    cam = cfg.camera
    r = renderer(cfg)
    p0, p1 = np.array([3.0, 3.0, -0.2]), np.array([3.012, 2.998, -0.17])  # 1.2 cm, 0.03 rad
    h0, h1 = r.cast(p0), r.cast(p1)
    g0 = cv2.cvtColor(shade(h0, r.scene), cv2.COLOR_BGR2GRAY)
    g1 = cv2.cvtColor(shade(h1, r.scene), cv2.COLOR_BGR2GRAY)
    corners = cv2.goodFeaturesToTrack(g0, 200, 0.01, 5).reshape(-1, 2)
    ij = np.rint(corners).astype(int)
    z = h0.depth_m[ij[:, 1], ij[:, 0]].astype(np.float64)
    ray = np.stack([(ij[:, 0] - cam.cx) / cam.fx, (ij[:, 1] - cam.cy) / cam.fy, np.ones(len(z))], 1)
    r_wc, o = camera_in_world(cam, p0)
    predicted = r.project(p1, (z[:, None] * ray) @ r_wc.T + o)[:, :2] + (corners - ij)
    tracked, status, _ = cv2.calcOpticalFlowPyrLK(g0, g1, corners.astype(np.float32), None)
    resid = np.linalg.norm(tracked.reshape(-1, 2) - predicted, axis=1)[status.ravel() == 1]
    assert len(resid) > 50
    assert np.median(resid) < 0.2  # px; outliers are occlusion T-junctions


def _far_floor(antialias: bool, supersample: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Grey rows 70–95 of a small camera looking down the room along the floor (2–5 m),
    rendered at ``supersample``× the resolution and area-averaged back; and the floor mask."""
    cfg = small(
        camera={"pitch_rad": 0.0, "height_m": 0.45, "antialias": antialias},
        room={"texel_m": 0.01, "tile_px": 64},
    )
    v0, v1, s = 70, 96, supersample
    cam = cfg.camera
    crop = dataclasses.replace(
        cam,
        width_px=cam.width_px * s,
        height_px=(v1 - v0) * s,
        fx=cam.fx * s,
        fy=cam.fy * s,
        cx=(cam.cx + 0.5) * s - 0.5,  # pixel u spans [u − ½, u + ½]: s sub-pixels
        cy=(cam.cy - v0 + 0.5) * s - 0.5,
    )
    r = Renderer(crop, build_scene(cfg.room))
    hit = r.cast(np.array([0.6, 3.25, 0.0]))  # facing +x: 7 m of floor ahead
    grey = cv2.cvtColor(shade(hit, r.scene), cv2.COLOR_BGR2GRAY).astype(np.float64)
    small_grey = cv2.resize(grey, (cam.width_px, v1 - v0), interpolation=cv2.INTER_AREA)
    floor = cv2.resize((hit.face == 4).astype(np.float64), small_grey.shape[::-1],
                       interpolation=cv2.INTER_AREA) == 1.0
    return small_grey, cv2.erode(floor.astype(np.uint8), np.ones((3, 3))) > 0


def test_far_floor_is_each_pixels_mean_not_a_point_sample() -> None:
    """Anti-aliasing: on the floor 2–5 m ahead one pixel spans 4–28 texels along the line
    of sight (z²/(h f_y texel)) and 1.4–3.4 across; a camera pixel integrates all of them,
    as the 8×8-supersampled render does (64 samples a pixel, area-averaged)."""
    reference, floor = _far_floor(False, supersample=8)
    point, _ = _far_floor(False)
    filtered, _ = _far_floor(True)
    assert floor.sum() > 1500
    rms_point = float(np.sqrt(np.mean((point - reference)[floor] ** 2)))
    rms_filtered = float(np.sqrt(np.mean((filtered - reference)[floor] ** 2)))
    print(f"\nfar floor rms vs 8x8 supersampling: point {rms_point:.2f}, AA {rms_filtered:.2f}")
    assert rms_filtered < 0.3 * rms_point  # measured 4.25 against 18.47
    # Aliasing is spurious high frequency: the point sample has much more of it.
    def high_freq(img: np.ndarray) -> float:
        return float(np.mean(np.abs(cv2.Laplacian(img, cv2.CV_64F))[floor]))
    assert high_freq(filtered) < 1.3 * high_freq(reference) < high_freq(point)


def test_footprint_is_the_texture_map_derivative_and_only_minified_pixels_change() -> None:
    """The renderer's analytic footprint against central differences of the texture
    coordinates of neighbouring pixels; pixels within one texel keep the bilinear lookup."""
    cfg = small()
    scene = build_scene(cfg.room)
    pose = np.array([2.0, 1.5, -1.2])  # the wall y = 0 1.5 m ahead, the room's length aside
    hit = Renderer(cfg.camera, scene).cast(pose)
    plain = Renderer(dataclasses.replace(cfg.camera, antialias=False), scene).cast(pose)
    assert np.array_equal(hit.map_x, plain.map_x) and plain.minified.size == 0
    mx, my, face = hit.map_x.astype(np.float64), hit.map_y.astype(np.float64), hit.face
    h, w = face.shape
    jac = np.full((4, h * w), np.nan)
    jac[:, hit.minified] = hit.footprint
    jac = jac.reshape(4, h, w)[:, 1:-1, 1:-1]
    same = (face[1:-1, 1:-1] == face[1:-1, 2:]) & (face[1:-1, 1:-1] == face[1:-1, :-2])
    same &= (face[1:-1, 1:-1] == face[2:, 1:-1]) & (face[1:-1, 1:-1] == face[:-2, 1:-1])
    central = np.stack([
        (mx[1:-1, 2:] - mx[1:-1, :-2]) / 2, (my[1:-1, 2:] - my[1:-1, :-2]) / 2,
        (mx[2:, 1:-1] - mx[:-2, 1:-1]) / 2, (my[2:, 1:-1] - my[:-2, 1:-1]) / 2,
    ])
    known = same & np.all(np.isfinite(jac), axis=0)
    assert known.sum() > 2000
    scale = np.max(np.abs(central[:, known]), axis=0)
    assert np.max(np.abs(jac[:, known] - central[:, known]) / scale) < 0.05
    # Pixels not listed as possibly minified have footprints below a texel.
    unlisted = same & ~np.all(np.isfinite(jac), axis=0)
    assert unlisted.sum() > 2000
    assert np.max(np.hypot(central[0], central[1])[unlisted]) < 1.0
    assert np.max(np.hypot(central[2], central[3])[unlisted]) < 1.0
    major = np.maximum(np.hypot(central[0], central[1]), np.hypot(central[2], central[3]))
    differs = np.any(shade(hit, scene) != shade(plain, scene), axis=2)[1:-1, 1:-1]
    assert differs.any()
    assert not differs[same & (major < 0.95)].any()


def test_depth_quantisation_step_grows_as_z_squared() -> None:
    cfg = small(
        depth_noise={
            "fluctuation_raw_steps": 0.0,
            "grazing_max_deg": 90.0,
            "edge_dropout_px": 0,
            "depth_max_m": 6.0,
        }
    )
    c = cfg.depth_noise.quantization_coeff
    z = np.linspace(0.8, 5.0, 200_000, dtype=np.float32)[None, :]
    out = noisy_depth(z, np.ones_like(z), cfg.depth_noise, np.random.default_rng(0))[0].astype(
        np.float64
    )
    levels = np.unique(out[out > 0])
    steps = np.diff(levels)
    mid = 0.5 * (levels[1:] + levels[:-1])
    assert np.allclose(steps, c * mid**2, rtol=0.02)  # E1: Qz = c z²
    assert (
        np.max(np.abs(out - z[0]) / (c * z[0].astype(np.float64) ** 2)) <= 0.51
    )  # half a step (of the neighbouring level)


def test_depth_fluctuation_spread_matches_its_parameter() -> None:
    cfg = small(depth_noise={"grazing_max_deg": 90.0, "edge_dropout_px": 0})
    c, f = cfg.depth_noise.quantization_coeff, cfg.depth_noise.fluctuation_raw_steps
    rng = np.random.default_rng(1)
    z_true = rng.uniform(1.0, 4.0, size=(400, 400)).astype(np.float32)
    out = noisy_depth(z_true, np.ones_like(z_true), cfg.depth_noise, rng).astype(np.float64)
    n_true = 1.0 / (c * z_true.astype(np.float64))
    n_meas = 1.0 / (c * out)
    assert np.allclose(n_meas, np.rint(n_meas), atol=1e-3)  # integer disparity steps
    offset = n_meas - n_true
    assert np.abs(offset).max() <= f + 0.5 + 1e-3
    # uniform(±f) then rounding: variance (2f)²/12 + 1/12
    assert offset.std() == pytest.approx(math.sqrt((2 * f) ** 2 / 12 + 1 / 12), rel=0.02)
    assert abs(offset.mean()) < 0.01
    # a pixel at fixed depth takes at most four consecutive raw values (the paper's Fig. 2)
    z_fixed = np.full((1, 50_000), 2.345, dtype=np.float32)
    vals = np.unique(noisy_depth(z_fixed, np.ones_like(z_fixed), cfg.depth_noise, rng))
    assert 3 <= len(vals) <= 4
    qz = c * 2.345**2
    assert np.all(np.abs(vals - 2.345) <= (f + 0.5) * qz * 1.01)


def test_depth_dropouts_range_grazing_and_edges() -> None:
    cfg = small(
        depth_noise={"quantize": False, "fluctuation_raw_steps": 0.0, "grazing_max_deg": 75.0}
    )
    z = np.full((20, 20), 2.0, dtype=np.float32)
    z[:, 10:] = 3.0  # a depth edge between columns 9 and 10
    z[0, 0], z[0, 1] = 0.3, 7.0  # out of range
    cos_inc = np.ones_like(z)
    cos_inc[5, 3] = math.cos(math.radians(80.0))
    out = noisy_depth(z, cos_inc, cfg.depth_noise, np.random.default_rng(0))
    assert out[0, 0] == 0 and out[0, 1] == 0 and out[5, 3] == 0
    assert np.all(out[1:, 9:11] == 0)
    assert np.all(out[10, :9] == 2.0) or out[10, 3] == 2.0
    assert out[10, 5] == 2.0 and out[10, 15] == 3.0
    wide = edge_mask(z, 0.05, 2)
    assert wide[10, 8] and wide[10, 11] and not wide[10, 7]


def test_image_noise_table_is_the_rounded_gaussian() -> None:
    for sigma in (0.7, 1.5, 4.0):
        table = rounded_gaussian_table(sigma).astype(np.float64)
        assert table.mean() == pytest.approx(0.0, abs=1e-3)
        assert table.std() == pytest.approx(math.sqrt(sigma**2 + 1 / 12), rel=0.01)


def test_texture_photos_are_read_as_frames_are_and_a_damaged_one_is_named(tmp_path: Any) -> None:
    """``room.texture_dir``'s photos go through the frames' reader: the same pixels as
    OpenCV's for good ones, a damaged JPEG (which OpenCV would fill grey) refused by name."""
    from vo_eval.errors import InputError
    from vo_eval.sim.scene import load_photos

    rng = np.random.default_rng(3)
    photo = cv2.GaussianBlur(rng.integers(0, 256, (60, 80, 3)).astype(np.uint8), (5, 5), 0)
    cv2.imwrite(str(tmp_path / "a.png"), photo)
    good = bytes(cv2.imencode(".jpg", photo)[1].tobytes())
    (tmp_path / "b.jpg").write_bytes(good)
    got = load_photos(tmp_path)
    assert np.array_equal(got[0], photo)
    assert np.array_equal(got[1], cv2.imdecode(np.frombuffer(good, np.uint8), cv2.IMREAD_COLOR))
    (tmp_path / "b.jpg").write_bytes(good[: len(good) * 2 // 3] + b"\xff\xd9")
    with pytest.raises(InputError, match=r"b\.jpg: corrupt or unsupported image: JPEG: Corrupt"):
        load_photos(tmp_path)
