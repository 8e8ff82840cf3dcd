"""The same frames as a TUM folder and as an MCAP bag give the same results."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from click.testing import CliRunner
from vo_eval.cli import main

from vo_eval.config import load_config

OPTIONS = ["--no-figures"]


def test_tum_folder_and_mcap_give_identical_results(sample_copy: Path, tmp_path: Path) -> None:
    # The sample levels the camera from its accelerometer; the bag carries it as /imu.
    assert load_config(dataset_dir=sample_copy).camera.extrinsic.level_from_accelerometer
    bag = tmp_path / "bag" / "sample.mcap"  # same stem → same trial name
    bag.parent.mkdir()
    runner = CliRunner()
    conv = runner.invoke(
        main, ["convert", "tum", str(sample_copy), str(bag), "--depth-format", "32FC1"]
    )
    assert conv.exit_code == 0, conv.output
    assert "/imu" in conv.output
    a = runner.invoke(main, ["run", str(sample_copy), "--out", str(tmp_path / "a"), *OPTIONS])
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
            *OPTIONS,
        ],
    )
    assert b.exit_code == 0, b.output
    for name in ("trials/sample/frames.csv", "trials/sample/series.csv", "summary.csv"):
        assert (tmp_path / "a" / name).read_text() == (tmp_path / "b" / name).read_text(), name
    # ... and both runs were levelled by the same accelerometer samples
    notes = [
        json.loads((tmp_path / r / "summary.json").read_text())["run"]["trials"][0]["notes"]
        for r in ("a", "b")
    ]
    # the bag's trial also says which topic it took as the ground truth (found, not named)
    assert notes[1][0] == "ground truth from '/groundtruth' (by type)"
    assert notes[0] == notes[1][1:]
    run = json.loads((tmp_path / "b" / "run.json").read_text())
    assert run["trials"][0]["info"]["topics"]["gt"] == {"topic": "/groundtruth", "how": "by type"}
    assert any(n.startswith("levelled from the accelerometer: pitch") for n in notes[0]), notes


def test_a_cut_log_converts_only_when_asked_and_stays_cut(sample_copy: Path,
                                                          tmp_path: Path) -> None:
    """``convert bag`` of a cut log wrote a clean, indexed MCAP that ran as complete
    (``truncated`` false): refused unless --allow-truncated, which marks the output in
    its metadata, so that runs on it are marked truncated too."""
    runner = CliRunner()
    whole = tmp_path / "whole.mcap"
    assert runner.invoke(main, ["convert", "tum", str(sample_copy), str(whole)]).exit_code == 0
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size * 2 // 3])
    out = tmp_path / "again.mcap"
    refused = runner.invoke(main, ["convert", "bag", str(cut), str(out)])
    assert refused.exit_code == 2 and "--allow-truncated converts" in refused.stderr
    assert not out.exists()
    conv = runner.invoke(main, ["convert", "bag", str(cut), str(out), "--allow-truncated"])
    assert conv.exit_code == 0, conv.output
    assert f"{out} holds the frames before the cut" in conv.stderr
    res = runner.invoke(main, ["run", str(out), "--out", str(tmp_path / "r"), *OPTIONS,
                               "--config", str(sample_copy / "vo-eval.toml")])
    assert res.exit_code == 0, res.output
    assert "converted from a cut log (" in res.stderr
    with open(tmp_path / "r" / "summary.csv", newline="") as fh:
        assert {row["truncated"] for row in csv.DictReader(fh)} == {"true"}
    # without its summary (read by scanning) the mark is still found, and still refused
    data = bytearray(out.read_bytes())
    footer = len(data) - 8 - 29  # the footer record, then the magic
    data[footer + 9:footer + 17] = bytes(8)  # summary_start = 0: no summary
    scanned = tmp_path / "scanned.mcap"
    scanned.write_bytes(bytes(data))
    res = runner.invoke(main, ["run", str(scanned), "--out", str(tmp_path / "s"), *OPTIONS,
                               "--config", str(sample_copy / "vo-eval.toml")])
    assert res.exit_code == 0 and "converted from a cut log (" in res.stderr, res.output
    again = runner.invoke(main, ["convert", "bag", str(scanned), str(tmp_path / "z.mcap")])
    assert again.exit_code == 2 and "--allow-truncated" in again.stderr
    # the other subcommand's input is named, not converted
    wrong = runner.invoke(main, ["convert", "tum", str(whole), str(tmp_path / "w.mcap")])
    assert wrong.exit_code == 2 and "not a TUM RGB-D folder: use `vo-eval convert bag`" \
        in wrong.stderr
    wrong = runner.invoke(main, ["convert", "bag", str(sample_copy), str(tmp_path / "w.mcap")])
    assert wrong.exit_code == 2 and "not a log: use `vo-eval convert tum`" in wrong.stderr
