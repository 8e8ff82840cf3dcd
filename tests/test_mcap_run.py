"""`vo-eval run LOG.mcap` with explicit topics and `--mcap-out` for Foxglove."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner
from mcap.reader import make_reader
from vo_eval.cli import main


def test_run_on_a_bag_with_topics_writes_trajectories_mcap(
    sample_copy: Path, tmp_path: Path
) -> None:
    bag = tmp_path / "sample.mcap"
    runner = CliRunner()
    res = runner.invoke(main, ["convert", "tum", str(sample_copy), str(bag)])
    assert res.exit_code == 0, res.output
    info = runner.invoke(main, ["inspect", str(bag)])
    assert info.exit_code == 0
    rgb = next(w for w in info.stdout.split() if w.startswith("/camera/rgb/image"))
    out, traj = tmp_path / "res", tmp_path / "vo.mcap"
    cfg = sample_copy / "vo-eval.toml"
    args = ["run", str(bag), "--config", str(cfg), "--out", str(out), "--no-figures",
            "--rgb-topic", rgb, "--mcap-out", str(traj)]  # fmt: skip
    res = runner.invoke(main, args)
    assert res.exit_code == 0, res.stderr
    with open(traj, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    topics = {c.topic: summary.statistics.channel_message_counts[i]
              for i, c in summary.channels.items()}  # fmt: skip
    frames = sum(1 for _ in open(out / "trials" / "sample" / "series.csv")) - 1
    for name in ("groundtruth", "unweighted", "error_weighted", "inverse_variance"):
        assert topics[f"/vo_eval/sample_{name}/pose"] == frames
    # The bag's trajectory file is not replaced without --force.
    res = runner.invoke(main, [*args[:5], str(tmp_path / "res2"), *args[6:]])
    assert res.exit_code == 2 and "vo.mcap: exists; pass --force" in res.stderr
    bad = runner.invoke(main, ["run", str(bag), "--out", str(tmp_path / "r3"),
                               "--rgb-topic", "/no/such/topic"])  # fmt: skip
    assert bad.exit_code == 2 and "/no/such/topic" in bad.stderr


def test_trials_whose_names_clean_to_one_topic_both_reach_the_mcap(
    sample_copy: Path, tmp_path: Path
) -> None:
    """"fr1-xyz" and "fr1_xyz" both clean to /vo_eval/fr1_xyz_*: the second overwrote the
    first (half the messages, no warning)."""
    manifest = tmp_path / "m.toml"
    manifest.write_text(f'[[trial]]\npath = "{sample_copy}"\nname = "fr1-xyz"\n'
                        f'[[trial]]\npath = "{sample_copy}"\nname = "fr1_xyz"\n')  # fmt: skip
    traj = tmp_path / "vo.mcap"
    res = CliRunner().invoke(main, ["run", str(manifest), "--out", str(tmp_path / "r"),
                                    "--no-figures", "--mcap-out", str(traj)])  # fmt: skip
    assert res.exit_code == 0, res.stderr
    with open(traj, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    topics = {c.topic for c in summary.channels.values()}
    assert {"/vo_eval/fr1_xyz_groundtruth/pose", "/vo_eval/fr1_xyz_2_groundtruth/pose"} <= topics


def test_mcaps_are_named_mcap_and_convert_says_what_the_bag_lacks(
    sample_copy: Path, tmp_path: Path
) -> None:
    """`convert tum DS x.bag` wrote an MCAP that `run` then took for a ROS 1 bag; the
    folder's vo-eval.toml (vertical, levelling, ...) is in no topic: run reads the bag
    very differently without it (+15 % instead of -34 % on a cut of the sample)."""
    runner = CliRunner()
    for args in (["convert", "tum", str(sample_copy), str(tmp_path / "x.bag")],
                 ["run", str(sample_copy), "--out", str(tmp_path / "r"),
                  "--mcap-out", str(tmp_path / "t.txt")]):  # fmt: skip
        res = runner.invoke(main, args)
        assert res.exit_code == 2, res.output
        assert "must be named *.mcap (readers tell the file by it)" in res.stderr
        assert res.stderr.count("\n") == 1
    assert not (tmp_path / "x.bag").exists() and not (tmp_path / "r").exists()
    res = runner.invoke(main, ["convert", "tum", str(sample_copy), str(tmp_path / "s.mcap")])
    assert res.exit_code == 0, res.output
    own = sample_copy / "vo-eval.toml"
    assert f"is not in the bag: run it with --config {own}" in res.stderr
    assert "rounded to 1 mm; --depth-format 32FC1 keeps them" in res.stderr
    res = runner.invoke(main, ["convert", "tum", str(sample_copy), str(tmp_path / "f.mcap"),
                               "--depth-format", "32FC1"])  # fmt: skip
    assert res.exit_code == 0 and "rounded to 1 mm" not in res.stderr
