"""``vo-eval simulate`` (cli/simulate.py, vo_eval/sim/simulate.py): output, determinism, errors."""

from __future__ import annotations

import hashlib
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from vo_eval.cli import main

from vo_eval.config import load_config
from vo_eval.io.tum import read_image_list, read_tum_trajectory
from vo_eval.sim.config import load_sim_config
from vo_eval.sim.simulate import simulate, trial_seed

ROOT = Path(__file__).resolve().parents[1]
SMALL = """
[simulation]
name = "tiny"
seed = 11
trials = {trials}
lead_in_s = 0.1

[trajectory]
kind = "oval"

[camera]
width_px = 96
height_px = 72
fx = 90.0
fy = 89.0
cx = 48.2
cy = 35.7

[room]
texel_m = 0.03
tile_px = 48

[groundtruth]
time_offset_s = 0.02

[vo]
d_fx_px = 1.0
random_calibration_error = true
"""


def write_config(tmp_path: Path, trials: int = 1) -> Path:
    path = tmp_path / f"tiny_{trials}.toml"
    path.write_text(SMALL.format(trials=trials))
    return path


def folder_hash(path: Path) -> dict[str, str]:
    return {
        str(p.relative_to(path)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(path.rglob("*"))
        if p.is_file()
    }


def run_cli(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, ["simulate", *args])
    return result.exit_code, result.stdout, result.stderr


def test_trial_folder_is_a_tum_dataset_with_its_run_config(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    code, stdout, stderr = run_cli(str(write_config(tmp_path)), "--out", str(out), "--frames", "12")
    assert code == 0, stderr
    assert "12 frames" in stdout and "frames (100 %" in stderr
    expected = {
        "rgb.txt",
        "depth.txt",
        "groundtruth.txt",
        "odometry.txt",
        "truth.txt",
        "simulation.toml",
        "vo-eval.toml",
        "rgb",
        "depth",
    }
    assert {p.name for p in out.iterdir()} == expected
    stamps, files = read_image_list(out / "rgb.txt")
    assert len(stamps) == 12 and stamps[0] == 1_700_000_000 * 10**9
    assert np.all(np.abs(np.diff(stamps) - 1e9 / 30) <= 1000)
    rgb = cv2.imread(str(out / files[3]), cv2.IMREAD_UNCHANGED)
    depth = cv2.imread(str(out / "depth" / Path(files[3]).name), cv2.IMREAD_UNCHANGED)
    assert rgb is not None and depth is not None
    assert rgb.shape == (72, 96, 3) and rgb.dtype == np.uint8
    assert depth.shape == (72, 96) and depth.dtype == np.uint16
    assert 0.5 * 5000 <= depth[depth > 0].min() and depth.max() <= 5.0 * 5000
    truth = read_tum_trajectory(out / "truth.txt")
    assert np.array_equal(truth.stamp_ns, stamps)
    gt = read_tum_trajectory(out / "groundtruth.txt")
    assert np.median(np.diff(gt.stamp_ns)) == 10_000_000
    assert len(read_tum_trajectory(out / "odometry.txt")) == 12
    cfg = load_config(dataset_dir=out)  # the lead's schema accepts the run config
    assert cfg.camera.depth_scale == 5000.0 and cfg.camera.distortion == (0.0,) * 5
    assert cfg.camera.extrinsic.offset_m == (0.0, -0.45, 0.1)
    assert abs(cfg.camera.fx - 90.0) <= 1.0 and cfg.camera.fy == 89.0
    assert cfg.sensor.d_fx_px == 1.0 and cfg.sensor.d_u0_px == 0.0
    assert cfg.sensor.depth_error_factor == 2.0  # ±1.5 steps + half a step of rounding
    assert cfg.prior.kind.value == "wheel_odometry"
    assert cfg.evaluation.time_offset_s == -0.02
    assert cfg.evaluation.gt_forward_axis == (1.0, 0.0, 0.0)  # base_link x is forward
    assert cfg.sensor.source == "simulated: tiny"


def test_same_config_gives_identical_bytes_and_trials_reproduce(tmp_path: Path) -> None:
    cfg = load_sim_config(write_config(tmp_path, trials=2))
    cfg = cfg.__class__(
        **{
            **cfg.__dict__,
            "simulation": cfg.simulation.__class__(**{**cfg.simulation.__dict__, "max_frames": 8}),
        }
    )
    a = simulate(cfg, tmp_path / "a", jobs=1)
    simulate(cfg, tmp_path / "b", jobs=2)  # other process layout, same bytes
    assert [t.name for t in a.trials] == ["trial_00", "trial_01"]
    ha, hb = folder_hash(tmp_path / "a"), folder_hash(tmp_path / "b")
    assert ha == hb and len(ha) == 2 * (7 + 2 * 8)
    # The trials differ (seeds), and one trial's simulation.toml reproduces it bit for bit.
    assert ha["trial_00/rgb/1700000000.000000.png"] != ha["trial_01/rgb/1700000000.000000.png"]
    code, _, stderr = run_cli(
        str(tmp_path / "a" / "trial_01" / "simulation.toml"), "--out", str(tmp_path / "c")
    )
    assert code == 0, stderr
    assert folder_hash(tmp_path / "c") == folder_hash(tmp_path / "a" / "trial_01")


def test_a_version_1_config_renders_without_anti_aliasing(tmp_path: Path) -> None:
    """Format 1 predates anti-aliased textures: its files still render the images they did."""
    v1 = tmp_path / "v1.toml"
    v1.write_text("version = 1\n" + write_config(tmp_path, trials=1).read_text())
    old = load_sim_config(v1)
    assert old.version == 2 and old.camera.antialias is False
    assert load_sim_config(write_config(tmp_path, trials=1)).camera.antialias is True
    v1.write_text("version = 1\n[camera]\nantialias = true\n")
    assert load_sim_config(v1).camera.antialias is True  # said explicitly: kept


def test_refuses_a_non_empty_out_without_force(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    config = str(write_config(tmp_path))
    code, _, stderr = run_cli(config, "--out", str(out), "--frames", "2")
    assert code == 2
    assert stderr.count("\n") == 1 and "--force" in stderr and "not empty" in stderr
    assert (out / "keep.txt").exists()
    code, _, stderr = run_cli(config, "--out", str(out), "--frames", "2", "--force")
    assert code == 0, stderr
    assert not (out / "keep.txt").exists() and (out / "rgb.txt").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp left


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("[camera]\nfx = -3.0\n", "camera.fx"),
        ("[trajectory]\nkind = 'spiral'\n", "trajectory.kind"),
        ("[depth_noise]\nfluctuation = 1.0\n", "fluctuation"),
        ("[room]\ntexture_dir = 'no/such/dir'\n", "room.texture_dir"),
        ("[trajectory]\nkind = 'tum_file'\n", "trajectory.file"),
        ("[room]\nsize_x_m = 2.0\nboxes = []\n", "room"),
        ("[simulation\n", "invalid TOML"),
    ],
)
def test_bad_config_is_one_line_and_exit_2(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    code, _, stderr = run_cli(str(path), "--out", str(tmp_path / "o"), "--frames", "2")
    assert code == 2, stderr
    assert stderr.startswith("vo-eval: error: ") and stderr.count("\n") == 1
    assert needle in stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    "name", ["paper_oval", "rotate_in_place", "slalom", "straight", "stationary",
             "fast_turns_15fps", "fast_turns_10fps", "slalom_fast"]
)  # fmt: skip
def test_shipped_benchmarks_load_and_start(tmp_path: Path, name: str) -> None:
    path = ROOT / "configs" / "benchmarks" / f"{name}.toml"
    cfg = load_sim_config(path)
    assert cfg.simulation.name == name
    code, _, stderr = run_cli(
        str(path), "--out", str(tmp_path / name), "--frames", "1", "--trials", "2"
    )
    assert code == 0, stderr
    assert (tmp_path / name / "trial_01" / "vo-eval.toml").is_file()


@pytest.mark.parametrize(
    "path", sorted((ROOT / "configs" / "benchmarks" / "regimes").glob("*.toml")),
    ids=lambda p: p.stem,
)
def test_the_regimes_of_benchmarks_regimes_py_load(path: Path) -> None:
    """Two trials each, no wheel odometry; room_rpy's photographs are ../shared's."""
    if path.stem == "room_rpy":
        from conftest import shared_dataset

        shared_dataset("tum_fr1_rpy")
    cfg = load_sim_config(path)
    assert cfg.simulation.name == path.stem and cfg.simulation.trials == 2


def test_trial_seeds_fit_a_config_integer() -> None:
    seeds = {trial_seed(s, i) for s in (0, 2014, 2**31 - 1) for i in range(100)}
    assert len(seeds) == 300 and all(0 <= s < 2**31 for s in seeds)


def test_relative_texture_dir_resolves_from_the_working_folder(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A config elsewhere naming a path from the folder its command runs in (as the
    shipped configs name paths from the repository root) finds it there; a path found
    nowhere is one error naming where it looked."""
    from vo_eval.errors import ConfigError

    textures = tmp_path / "work" / "photos"
    textures.mkdir(parents=True)
    cv2.imwrite(str(textures / "a.png"), np.full((8, 8, 3), 128, np.uint8))
    (tmp_path / "cfgs").mkdir()
    cfg_path = tmp_path / "cfgs" / "sim.toml"
    cfg_path.write_text('version = 1\n[room]\ntexture_dir = "photos"\n')
    monkeypatch.chdir(tmp_path / "work")
    assert load_sim_config(cfg_path).room.texture_dir == str(textures.resolve())
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ConfigError, match=r"sim\.toml: room\.texture_dir = 'photos': folder "
                       r"not found \(looked beside the config, in the working folder and in "):
        load_sim_config(cfg_path)
