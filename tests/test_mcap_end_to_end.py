"""The same frames as a TUM folder and as an MCAP bag give the same results."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner
from vo_eval.cli import main

# The bag carries no accelerometer, so both runs level the camera from the config alone.
NO_ACCEL = ["--set", "camera.extrinsic.level_from_accelerometer=false", "--no-figures"]


def test_tum_folder_and_mcap_give_identical_results(sample_copy: Path, tmp_path: Path) -> None:
    bag = tmp_path / "bag" / "sample.mcap"  # same stem → same trial name
    bag.parent.mkdir()
    runner = CliRunner()
    conv = runner.invoke(
        main, ["convert", "tum", str(sample_copy), str(bag), "--depth-format", "32FC1"]
    )
    assert conv.exit_code == 0, conv.output
    a = runner.invoke(main, ["run", str(sample_copy), "--out", str(tmp_path / "a"), *NO_ACCEL])
    assert a.exit_code == 0, a.output
    # a bag has no vo-eval.toml beside it: give the same config explicitly
    b = runner.invoke(
        main,
        [
            "run",
            str(bag),
            "--out",
            str(tmp_path / "b"),
            "--config",
            str(sample_copy / "vo-eval.toml"),
            *NO_ACCEL,
        ],
    )
    assert b.exit_code == 0, b.output
    for name in ("trials/sample/frames.csv", "trials/sample/series.csv", "summary.csv"):
        assert (tmp_path / "a" / name).read_text() == (tmp_path / "b" / name).read_text(), name
