"""The Imu topic can be named like every other topic: ``--imu-topic`` on the commands
that read MCAP logs, ``imu`` in a manifest's ``topics`` table."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner
from test_mcap_reader import T0, imu_msg, rgbd_log
from vo_eval.cli import main

from vo_eval.app.manifest import load_manifest
from vo_eval.io.topics import TopicOptions

IMU = "sensor_msgs/msg/Imu"


def test_inspect_imu_topic_flag_picks_one_of_two(tmp_path: Path) -> None:
    two = [(topic, IMU, T0, imu_msg(T0, (0.0, -9.8, 0.0))) for topic in ("/left/imu", "/right/imu")]
    log = rgbd_log(tmp_path / "log.mcap", extra=two)
    detected = CliRunner().invoke(main, ["inspect", str(log)])
    assert detected.exit_code == 0, detected.output
    assert "imu          ambiguous: /left/imu, /right/imu" in detected.output
    chosen = CliRunner().invoke(main, ["inspect", str(log), "--imu-topic", "/right/imu"])
    assert chosen.exit_code == 0, chosen.output
    assert "imu          /right/imu" in chosen.output


def test_manifest_topics_take_imu(tmp_path: Path) -> None:
    (tmp_path / "log.mcap").write_bytes(b"")
    manifest = tmp_path / "datasets.toml"
    manifest.write_text('[[trial]]\npath = "log.mcap"\ntopics = {imu = "/right/imu"}\n')
    (trial,) = load_manifest(manifest)
    assert trial.topics == TopicOptions(imu_topic="/right/imu")
