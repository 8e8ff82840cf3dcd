"""``vo-eval simulate --format mcap|both``: a trial as a ROS 2 bag runs like its TUM folder."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner
from vo_eval.cli import main

from vo_eval.config import load_config
from vo_eval.io.source import open_source
from vo_eval.io.tum import read_tum_trajectory

TINY = """
[simulation]
name = "tiny_mcap"
seed = 5
trials = {trials}
lead_in_s = 0.1
max_frames = {frames}

[trajectory]
kind = "oval"
oval_straight_m = 0.0
length_m = 2.5
speed_m_s = 0.3

[groundtruth]
time_offset_s = 0.02

[vo]
d_fx_px = 2.0
random_calibration_error = true
"""
SIDECARS = ("vo-eval.toml", "simulation.toml", "truth.txt", "odometry.txt")


def simulate(tmp_path: Path, out: Path, fmt: str, trials: int = 1, frames: int = 12) -> None:
    config = tmp_path / f"tiny_{trials}_{frames}.toml"
    config.write_text(TINY.format(trials=trials, frames=frames))
    result = CliRunner().invoke(main, ["simulate", str(config), "--out", str(out), "--format", fmt])
    assert result.exit_code == 0, result.stderr


def run(inputs: Path, out: Path, *extra: str) -> str:
    # The bag has no wheel odometry: both runs use the seeded ground-truth prior.
    args = ["run", str(inputs), "--out", str(out), "--prior", "ground_truth", "--no-figures"]
    result = CliRunner().invoke(main, [*args, *extra])
    assert result.exit_code == 0, result.stderr
    (folder,) = (out / "trials").iterdir()
    return (folder / "frames.csv").read_text()


def test_mcap_trial_gives_the_same_frames_as_its_tum_folder(tmp_path: Path) -> None:
    """32FC1 depth carries the PNG's metres exactly, colour is lossless PNG, and the
    CameraInfo holds the run config's (calibration-error) intrinsics, so the VO sees the
    same frames: frames.csv is byte-identical."""
    both = tmp_path / "both"
    simulate(tmp_path, both, "both")
    bag = both / "trial.mcap"
    assert bag.is_file()
    for name in SIDECARS:
        assert (both / f"trial.{name}").read_bytes() == (both / name).read_bytes()
    with open_source(bag, load_config([both / "trial.vo-eval.toml"])) as src:
        assert len(src) == 12
        gt = src.ground_truth()
        assert gt is not None
        assert len(gt) == len(read_tum_trajectory(both / "groundtruth.txt"))
    tum_frames = run(both, tmp_path / "r_tum")
    mcap_frames = run(bag, tmp_path / "r_mcap", "--config", str(both / "trial.vo-eval.toml"))
    assert tum_frames.count("\n") == 13
    assert mcap_frames == tum_frames


def test_mcap_format_keeps_only_bags_and_sidecars(tmp_path: Path) -> None:
    out = tmp_path / "bench"
    simulate(tmp_path, out, "mcap", trials=2, frames=3)
    expected = {f"trial_{i:02d}.{n}" for i in range(2) for n in ("mcap", *SIDECARS)}
    assert {p.name for p in out.iterdir()} == {*expected, "trials.toml"}
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp left
    cfg = load_config([out / "trial_01.vo-eval.toml"])
    with open_source(out / "trial_01.mcap", cfg) as src:
        assert len(src) == 3
    # The manifest runs the benchmark from the bags, each with its own run config.
    res = tmp_path / "res"
    result = CliRunner().invoke(main, ["run", str(out / "trials.toml"), "--out", str(res),
                                       "--no-figures"])  # fmt: skip
    assert result.exit_code == 0, result.stderr
    assert sorted(p.name for p in (res / "trials").iterdir()) == ["trial_00", "trial_01"]
    summary = (res / "summary.csv").read_text()
    # Each trial's own config (its prior seed is its simulation seed) was applied.
    assert summary.count("ground_truth_perturbed(seed=") == 6
    seeds = {line.split("seed=")[1].split(")")[0] for line in summary.splitlines()[1:]}
    assert len(seeds) == 2


def test_single_trial_mcap_has_no_tum_folder_and_is_deterministic(tmp_path: Path) -> None:
    out = tmp_path / "one"
    simulate(tmp_path, out, "mcap", frames=2)
    names = {"trial.mcap", "trials.toml", *(f"trial.{n}" for n in SIDECARS)}
    assert {p.name for p in out.iterdir()} == names
    assert (out / "trial.mcap").stat().st_mode & 0o777 == 0o644
    simulate(tmp_path, tmp_path / "again", "mcap", frames=2)
    assert (tmp_path / "again" / "trial.mcap").read_bytes() == (out / "trial.mcap").read_bytes()


def test_bad_format_is_rejected(tmp_path: Path) -> None:
    config = tmp_path / "t.toml"
    config.write_text(TINY.format(trials=1, frames=2))
    result = CliRunner().invoke(
        main, ["simulate", str(config), "--out", str(tmp_path / "o"), "--format", "bag"]
    )
    assert result.exit_code == 2
    assert "--format" in result.stderr
