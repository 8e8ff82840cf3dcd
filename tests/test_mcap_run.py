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
