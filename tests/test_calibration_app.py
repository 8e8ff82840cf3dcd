"""``vo-eval calibrate-noise`` end to end: a simulated stationary capture with a known noise
model, the real (moving) TUM fr1_xyz, captures without ground truth, the CLI."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner
from conftest import ROOT, shared_dataset
from vo_eval.cli import main

from vo_eval.app.calibrate import calibrate_noise
from vo_eval.calibration.fits import huber_location
from vo_eval.calibration.options import CalibrationOptions
from vo_eval.config import load_config
from vo_eval.io.convert import convert_to_mcap as tum_to_mcap
from vo_eval.sim.config import load_sim_config, replace_in
from vo_eval.sim.noise import noisy_depth, to_raw
from vo_eval.sim.simulate import simulate

FRAMES = 45


@pytest.fixture(scope="session")
def still(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped stationary benchmark, first FRAMES frames (q = 1.4e-3, ±1.5 steps)."""
    cfg = load_sim_config(ROOT / "configs" / "benchmarks" / "stationary.toml")
    cfg = replace_in(cfg, "simulation", max_frames=FRAMES)
    out = tmp_path_factory.mktemp("sim") / "still"
    simulate(cfg, out)
    return out


@pytest.fixture(scope="session")
def calibrated(still: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("calib") / "calib"
    calibrate_noise(still, out, options=CalibrationOptions(bootstrap=200))
    return out


def _model_prediction(z_m: np.ndarray, n_obs: np.ndarray, seed: int = 0, reps: int = 20
                      ) -> tuple[float, float]:
    """What the injected noise model predicts for these features: the robust fit of
    max|z − mean|/z² and the fraction within the injected bound 2 Qz.

    Each feature is re-simulated with the simulator's own noise (its n observations of a
    pixel at its depth, a random sub-step phase, the 1/5000 m storage rounding).
    """
    cfg = load_sim_config(ROOT / "configs" / "benchmarks" / "stationary.toml").depth_noise
    q = cfg.quantization_coeff
    rng = np.random.default_rng(seed)
    ratios = np.zeros((reps, z_m.size))
    for i, (z, n) in enumerate(zip(z_m, n_obs, strict=True)):
        disparity = np.floor(1.0 / (q * z)) + rng.random(reps)
        truth = np.repeat((1.0 / (q * disparity))[None, :].astype(np.float32), n, axis=0)
        meas = to_raw(noisy_depth(truth, np.ones_like(truth), cfg, rng), 5000.0) / 5000.0
        ratios[:, i] = np.max(np.abs(meas - meas.mean(axis=0)), axis=0) / meas.mean(axis=0) ** 2
    return float(huber_location(ratios).mean()), float(np.mean(ratios <= 2 * q))


def test_simulated_stationary_capture_recovers_the_injected_noise(calibrated: Path) -> None:
    info = json.loads((calibrated / "summary.json").read_text())
    tracks = pd.read_csv(calibrated / "calibration.csv")
    q = 1.4e-3  # injected E1; ±1.5 steps of fluctuation bound a reading by 2 Qz
    assert info["stationarity"]["by"] == "ground truth"
    assert info["stationarity"]["windows"] == [[0, FRAMES, FRAMES]]
    assert len(tracks) == info["tracks"] >= 60
    fits = info["fits"]
    # E1 from the raw steps.
    assert fits["q_steps"]["value"] == pytest.approx(q, rel=0.03)
    # The fitted typical maximum deviation, against what the injected model predicts
    # for these features (≈ 1.7 Qz; it depends on how many frames each was seen in).
    ok = tracks["dev_z_fixed_m"].notna()
    pred_c, pred_within = _model_prediction(
        tracks.loc[ok, "z_m"].to_numpy(), tracks.loc[ok, "n_fixed"].to_numpy()
    )
    assert fits["c_fit"]["value"] == pytest.approx(pred_c, rel=0.10)
    assert fits["c_fit"]["std"] < 0.05 * fits["c_fit"]["value"]
    # The 95 % bound against the injected bound 2 Qz (the simulator's vo-eval.toml).
    assert fits["c_bound"]["value"] == pytest.approx(2 * q, rel=0.10)
    assert info["sensor_configured"]["depth_error_factor"] == 2.0
    # The fraction within the injected bound matches the model's prediction.
    assert info["within_configured"]["z_fixed"] == pytest.approx(pred_within, abs=0.08)
    # Up to four consecutive raw values per pixel, as the paper saw.
    raw = info["raw_depth"]
    assert raw["n_distinct_max"] == 4
    assert raw["n_distinct_counts"]["4"] > 0.5 * raw["pixels"]
    assert raw["range_steps_median"] == pytest.approx(3.0, abs=0.2)
    for name in ("deviation.png", "raw_depth.png"):
        assert (calibrated / "figures" / name).stat().st_size > 10_000
    text = (calibrated / "summary.md").read_text()
    assert "is tighter" in text and "Windows used: frames 0–44 (45)" in text


def test_sensor_file_is_accepted_by_load_config_and_run(
    calibrated: Path, sample_copy: Path, tmp_path: Path
) -> None:
    sensor_file = calibrated / "sensor.toml"
    cfg = load_config(sensor=sensor_file)
    info = json.loads((calibrated / "summary.json").read_text())
    cal = info["sensor_calibrated"]
    assert cfg.sensor.source.startswith("calibrate-noise: ")
    assert cfg.sensor.depth_error_factor == cal["depth_error_factor"]
    assert cfg.sensor.quantization_coeff == cal["quantization_coeff"]
    assert cfg.sensor.pixel_error_px == cal["pixel_error_px"]
    # `run --sensor` uses it, and says so in its report.
    out = tmp_path / "results"
    res = CliRunner().invoke(
        main, ["run", str(sample_copy), "--sensor", str(sensor_file), "--out", str(out),
               "--no-figures"],
    )
    assert res.exit_code == 0, res.output
    run = json.loads((out / "run.json").read_text())
    assert run["config"]["sensor"]["depth_error_factor"] == cal["depth_error_factor"]
    assert run["config"]["sensor"]["source"] == cfg.sensor.source
    assert f"Sensor error model: {cfg.sensor.source}" in (out / "summary.md").read_text()


def test_real_fr1_xyz_is_detected_as_moving(tmp_path: Path) -> None:
    data = shared_dataset("tum_fr1_xyz")
    out = tmp_path / "calib"
    res = CliRunner().invoke(main, ["calibrate-noise", str(data), "--out", str(out)])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert lines[-1].startswith("vo-eval: error: ") and "not a stationary capture" in lines[-1]
    assert "by ground truth" in lines[-1] and "--stationary-windows" in lines[-1]
    assert sum(line.startswith("vo-eval: error") for line in lines) == 1
    assert not out.exists()
    assert not list(tmp_path.iterdir())  # no temporary folder left behind


def test_mcap_capture_gives_the_same_model(still: Path, tmp_path: Path) -> None:
    bag = tmp_path / "still.mcap"
    tum_to_mcap(still, bag, load_config(dataset_dir=still))  # depth as 16UC1 mm
    out = tmp_path / "calib"
    outcome = calibrate_noise(bag, out, options=CalibrationOptions(bootstrap=50), figures=False)
    r = outcome.result
    assert outcome.stationarity_by == "ground truth"
    assert r.q_steps.value == pytest.approx(1.4e-3, rel=0.05)
    assert r.calibrated_depth_coeff == pytest.approx(2 * 1.4e-3, rel=0.10)
    assert r.calibrated.source == f"calibrate-noise: {bag}"
    assert load_config(sensor=out / "sensor.toml").sensor == r.calibrated
    # A bag carries no vo-eval.toml: the comparison is with the paper's dz = 4 Qz.
    info = json.loads((out / "summary.json").read_text())
    assert r.configured.depth_error_factor == 4.0 and info["tighter"] == "calibrated"
    assert "The **calibrated** model is tighter" in (out / "summary.md").read_text()


def _copy_without_gt(src: Path, dst: Path, shift_from: int | None = None) -> Path:
    """A copy of a TUM folder without groundtruth.txt; frames from ``shift_from`` on are
    shifted 24 px sideways (colour and depth alike), as if the camera had been moved."""
    shutil.copytree(src, dst, ignore=shutil.ignore_patterns("groundtruth.txt", "truth.txt"))
    if shift_from is not None:
        for kind in ("rgb", "depth"):
            for path in sorted((dst / kind).iterdir())[shift_from:]:
                img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
                cv2.imwrite(str(path), np.roll(img, 24, axis=1))
    return dst


def test_without_ground_truth_stationarity_comes_from_images(still: Path, tmp_path: Path) -> None:
    data = _copy_without_gt(still, tmp_path / "still_nogt", shift_from=25)
    out = tmp_path / "calib"
    runner = CliRunner()
    res = runner.invoke(main, ["calibrate-noise", str(data), "--out", str(out)])
    assert res.exit_code == 2
    assert "by image differences, frame 25" in res.stderr
    res = runner.invoke(main, ["calibrate-noise", str(data), "--out", str(out),
                               "--stationary-windows", "--min-window-frames", "15",
                               "--no-figures", "--bootstrap", "50"])
    assert res.exit_code == 0, res.output
    info = json.loads((out / "summary.json").read_text())
    assert info["stationarity"]["by"] == "image differences"
    assert info["stationarity"]["windows"] == [[0, 25, 25], [25, FRAMES, FRAMES - 25]]
    tracks = pd.read_csv(out / "calibration.csv")
    assert set(tracks["window"]) == {0, 1}
    assert "Windows used: frames 0–24 (25), frames 25–44 (20)" in (out / "summary.md").read_text()
    assert "2 stationary window(s)" in res.stdout


def test_cli_refuses_bad_input(still: Path, tmp_path: Path) -> None:
    runner = CliRunner()
    out = str(tmp_path / "o")
    res = runner.invoke(main, ["calibrate-noise", str(tmp_path / "nope"), "-o", out])
    assert res.exit_code == 2 and "no such file or folder" in res.stderr
    (tmp_path / "empty").mkdir()
    res = runner.invoke(main, ["calibrate-noise", str(tmp_path / "empty"), "-o", out])
    assert res.exit_code == 2 and "not a TUM RGB-D folder" in res.stderr
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "keep.txt").write_text("mine")
    res = runner.invoke(main, ["calibrate-noise", str(still), "-o", str(busy)])
    assert res.exit_code == 2 and "--force" in res.stderr
    assert (busy / "keep.txt").read_text() == "mine"
    res = runner.invoke(main, ["calibrate-noise", str(still), "-o", str(tmp_path / "o"),
                               "--coverage", "1.5"])
    assert res.exit_code == 2 and "--coverage" in res.stderr
    res = runner.invoke(main, ["calibrate-noise", str(still), "-o", str(tmp_path / "o"),
                               "--set", "sensor.depth_error_factor=-1"])
    assert res.exit_code == 2 and "depth_error_factor" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    # A wrong depth scale puts (nearly) every feature out of range: the message says so.
    res = runner.invoke(main, ["calibrate-noise", str(still), "-o", str(tmp_path / "o"),
                               "--set", "camera.depth_scale=1000", "--no-figures"])
    assert res.exit_code == 2 and re.search(r"only [0-9] features", res.stderr)
    assert "camera.depth_scale = 1000" in res.stderr
    assert not (tmp_path / "o").exists()


def test_csv_files_hold_the_exact_numbers(still: Path, tmp_path: Path) -> None:
    """calibration.csv and depth_pixels.csv read back to the very doubles computed
    (the project's one cell format; a 6-digit format lost up to 5e-7 relative)."""
    import csv

    out = tmp_path / "calib"
    r = calibrate_noise(still, out, options=CalibrationOptions(bootstrap=20), figures=False).result

    def column(name: str, key: str) -> list[str]:
        with open(out / name, newline="") as fh:
            return [row[key] for row in csv.DictReader(fh)]

    def same(cells: list[str], values: np.ndarray) -> bool:
        back = np.array([float(c) if c else np.nan for c in cells])
        return bool(np.array_equal(back, values, equal_nan=True))

    t = r.tracks
    assert same(column("calibration.csv", "z_m"), t.xyz_m[:, 2])
    assert same(column("calibration.csv", "dev_z_fixed_m"), t.dev_z_fixed_m)
    assert same(column("calibration.csv", "du_px"), t.pixel_dev_px[:, 0])
    assert same(column("calibration.csv", "bound_cal_z_m"), r.bound_calibrated[:, 2])
    assert column("calibration.csv", "within_z") == [
        "true" if w else "false" for w in t.max_dev_m[:, 2] <= r.bound_configured[:, 2]
    ]
    assert column("calibration.csv", "n_obs") == [str(n) for n in t.n_obs]
    assert same(column("depth_pixels.csv", "z_m"), r.pixels.z_m)
    assert same(column("depth_pixels.csv", "gap_raw"), r.pixels.gap_raw)
    assert any(len(c) > 10 for c in column("calibration.csv", "z_m"))  # more than 6 digits


def test_a_capture_of_copied_frames_is_refused_and_options_are_bounded(tmp_path: Path) -> None:
    """The sample's first frame 25 times over: no depth varies, so the calibration would
    write depth_error_factor = 1e-6 (a sensor without noise). A negative seed and a
    bootstrap that would hold billions of indices are refused as options."""
    from conftest import SAMPLE

    still = tmp_path / "copies"
    (still / "rgb").mkdir(parents=True)
    (still / "depth").mkdir()
    shutil.copy(SAMPLE / "vo-eval.toml", still)
    rgb = next(ln.split()[1] for ln in (SAMPLE / "rgb.txt").read_text().splitlines()
               if not ln.startswith("#"))  # fmt: skip
    depth = next(ln.split()[1] for ln in (SAMPLE / "depth.txt").read_text().splitlines()
                 if not ln.startswith("#"))  # fmt: skip
    lists: dict[str, list[str]] = {"rgb": [], "depth": []}
    for i in range(25):
        t = f"{1000 + i / 30:.6f}"
        for kind, src in (("rgb", rgb), ("depth", depth)):
            shutil.copy(SAMPLE / src, still / kind / f"{t}.png")
            lists[kind].append(f"{t} {kind}/{t}.png")
    for kind, lines in lists.items():
        (still / f"{kind}.txt").write_text("\n".join(lines) + "\n")
    (still / "groundtruth.txt").write_text(
        "".join(f"{999.5 + i / 100:.4f} 1 0.5 1.5 0 0 0 1\n" for i in range(200))
    )
    runner = CliRunner()
    res = runner.invoke(main, ["calibrate-noise", str(still), "--out", str(tmp_path / "c"),
                               "--bootstrap", "20", "--no-figures"])  # fmt: skip
    assert res.exit_code == 2, res.output
    assert "kept one raw depth through its stationary window: the frames are copies" in res.stderr
    assert not (tmp_path / "c").exists()
    for option in (["--seed", "-1"], ["--bootstrap", "100000000000000000000"]):
        res = runner.invoke(main, ["calibrate-noise", str(still), "--out", str(tmp_path / "d"),
                                   *option])  # fmt: skip
        assert res.exit_code == 2 and "Invalid value for" in res.stderr, res.output
