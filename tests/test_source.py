"""vo_eval/io/source.py (the reader registry) and vo_eval/io/ros/source.py (a ROS log over
any container): discovery, dispatch, and closing what opening opened."""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import ClassVar

import pytest
from test_mcap_reader import DEPTH, RGB, rgbd_log

from vo_eval.config import Config
from vo_eval.errors import InputError
from vo_eval.io.ros.container import RawMessage, TopicDecoder, TopicStats
from vo_eval.io.ros.mcap_log import McapLog
from vo_eval.io.ros.source import RosLogSource
from vo_eval.io.source import READERS, discover_trials, inspect, is_trial, reader_for
from vo_eval.io.topics import TopicOptions


class _Recording:
    """An MCAP container that records whether it was closed."""

    opened: ClassVar[list[_Recording]] = []

    def __init__(self, path: Path) -> None:
        self._log = McapLog(path)
        self.path, self.notes, self.truncation = path, self._log.notes, self._log.truncation
        self.indexed = self._log.indexed
        self.closed = False
        _Recording.opened.append(self)

    def types(self) -> dict[str, str]:
        return self._log.types()

    def several_types(self) -> dict[str, list[str]]:
        return self._log.several_types()

    def stats(self) -> list[TopicStats]:
        return self._log.stats()

    def decoder(self, topic: str) -> TopicDecoder:
        return self._log.decoder(topic)

    def messages(self, topics: Iterable[str]) -> Iterator[RawMessage]:
        return self._log.messages(topics)

    def close(self) -> None:
        self.closed = True


def test_a_failed_open_closes_the_container(tmp_path: Path) -> None:
    log = rgbd_log(tmp_path / "log.mcap")
    _Recording.opened.clear()
    with pytest.raises(InputError, match="'/nope'"):
        RosLogSource(log, Config(), TopicOptions(rgb_topic="/nope"), _Recording).open()
    with pytest.raises(InputError, match="max_dt_s"):  # a later step: the association
        cfg = Config(association=type(Config().association)(max_dt_s=0.001))
        RosLogSource(log, cfg, None, _Recording).open()
    assert [c.closed for c in _Recording.opened] == [True, True]
    _Recording.opened.clear()
    with RosLogSource(log, Config(), TopicOptions(rgb_topic=RGB), _Recording) as src:
        assert len(list(src.frames())) == 3 and not _Recording.opened[0].closed
    assert _Recording.opened[0].closed


def test_registry_recognises_and_dispatches(sample_copy: Path, tmp_path: Path) -> None:
    log = rgbd_log(tmp_path / "log.mcap")
    assert {r.name for r in READERS} >= {"tum", "mcap"}
    assert reader_for(sample_copy).name == "tum"  # type: ignore[union-attr]
    assert reader_for(log).name == "mcap"  # type: ignore[union-attr]
    assert reader_for(tmp_path / "gone.mcap") is not None  # by name: its reader says why
    assert is_trial(sample_copy) and is_trial(log) and not is_trial(tmp_path / "gone.mcap")
    assert discover_trials(tmp_path) == [log, sample_copy]  # sorted by name
    (tmp_path / "notes.txt").write_text("x")
    with pytest.raises(InputError) as err:
        discover_trials(tmp_path / "notes.txt")
    for reader in READERS:  # the message lists every kind of input there is
        assert reader.what in str(err.value)
    assert {s.topic for s in inspect(log).topics} == {RGB, DEPTH}
    with pytest.raises(InputError, match="not a log vo-eval can inspect"):
        inspect(sample_copy)
    with pytest.raises(InputError, match="no such file"):
        inspect(tmp_path / "missing")


def test_topic_options_given_for_a_tum_folder_are_noted_as_ignored(sample_copy: Path) -> None:
    """A run over logs and folders passes its topic options to every trial; a folder has
    no topics, and its notes say which options it ignored instead of dropping them."""
    tum = next(r for r in READERS if r.name == "tum")
    cfg = Config()
    assert tum.open(sample_copy, cfg, None).notes == []
    assert tum.open(sample_copy, cfg, TopicOptions()).notes == []
    given = TopicOptions(rgb_topic="/camera/rgb", gt_child_frame="cam", use_log_time=True)
    assert tum.open(sample_copy, cfg, given).notes == [
        "--rgb-topic, --gt-child-frame, --use-log-time ignored: a TUM RGB-D folder has no topics"
    ]


def test_a_run_says_in_its_summary_which_options_a_tum_folder_ignored(
    sample_copy: Path, tmp_path: Path
) -> None:
    from click.testing import CliRunner
    from vo_eval.cli import main

    out = tmp_path / "r"
    res = CliRunner().invoke(main, ["run", str(sample_copy), "--out", str(out), "--no-figures",
                                    "--rgb-topic", "/camera/rgb"])
    assert res.exit_code == 0, res.output
    text = (out / "summary.md").read_text(encoding="utf-8")
    assert f"- {sample_copy.name}: --rgb-topic ignored: a TUM RGB-D folder has no topics" in text
    assert "levelled from the accelerometer" in text  # the trial's other notes too
    # and on stderr, where a user sees them beside the table (which stays on stdout)
    name = sample_copy.name
    assert f"vo-eval: warning: trial {name} is not planar: out-of-plane range" in res.stderr
    assert f"vo-eval: note: {name}: --rgb-topic ignored" in res.stderr
    assert "vo-eval:" not in res.stdout


def test_a_run_prints_its_first_notes_and_says_where_the_rest_are(
    sample_copy: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from click.testing import CliRunner
    from vo_eval.cli import main
    from vo_eval.cli.run import MAX_NOTES

    from vo_eval.report import tables

    many = [f"note {k}" for k in range(MAX_NOTES + 3)]
    monkeypatch.setattr(tables, "watch_notes", lambda df, run, failures=True: many)
    out = tmp_path / "r"
    res = CliRunner().invoke(main, ["run", str(sample_copy), "--out", str(out), "--no-figures"])
    assert res.exit_code == 0, res.output
    printed = [ln for ln in res.stderr.splitlines() if ln.startswith("vo-eval: note: ")]
    assert printed == [f"vo-eval: note: note {k}" for k in range(MAX_NOTES)] + [
        f"vo-eval: note: 3 more notes in {out / 'summary.md'}"
    ]
