"""``vo-eval inspect --check``: every message read back, as ``run`` reads them.

Without it, ``inspect`` of an indexed log shows the index's counts and says that it has
not read every message: a chunk damaged after it was written lists as a good log. With
it, the damage is the one-line error ``run`` gives (exit 2), and the file is unchanged.
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest
from click.testing import CliRunner
from mcap.reader import make_reader
from test_mcap_reader import rgbd_log
from test_rosbags_log import KINDS, small_bag
from vo_eval.cli import main

from vo_eval.errors import InputError
from vo_eval.io.ros.container import TopicStats
from vo_eval.io.ros.inspect import _read_back
from vo_eval.io.ros.mcap_log import inspect_mcap


def _digest(path: Path) -> str:
    if path.is_dir():
        return "".join(_digest(p) for p in sorted(path.rglob("*")) if p.is_file())
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_inspect_check_reads_every_message_back_and_refuses_a_damaged_chunk(
    tmp_path: Path,
) -> None:
    log = rgbd_log(tmp_path / "log.mcap", n=8, chunk_size=2048)
    total = sum(s.count for s in inspect_mcap(log).topics)
    plain = CliRunner().invoke(main, ["inspect", str(log)])
    assert plain.exit_code == 0, plain.output
    assert "counts from the index, not every message read (--check reads them all)" in plain.output
    checked = CliRunner().invoke(main, ["inspect", "--check", str(log)])
    assert checked.exit_code == 0, checked.output
    assert f"checked: all {total} messages read back, undamaged" in checked.output
    assert "counts from the index" not in checked.output

    with log.open("rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None and len(summary.chunk_indexes) >= 2
    chunk = summary.chunk_indexes[0]
    data = bytearray(log.read_bytes())
    at = chunk.chunk_start_offset + chunk.chunk_length // 2  # inside its compressed data
    data[at] ^= 0xFF
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    before = _digest(bad)
    # the index is intact: a plain inspect cannot see the damage, and says what it read
    plain = CliRunner().invoke(main, ["inspect", str(bad)])
    assert plain.exit_code == 0 and "not every message read" in plain.output
    out = CliRunner().invoke(main, ["inspect", "--check", str(bad)])
    assert out.exit_code == 2, out.output
    lines = out.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"vo-eval: error: {bad}: damaged chunk at byte")
    assert "Traceback" not in out.output
    assert _digest(bad) == before


def test_inspect_check_refuses_a_log_cut_short_that_plain_inspect_lists_with_a_note(
    tmp_path: Path,
) -> None:
    """A cut MCAP is read by scanning up to the cut: every message there reads back, but
    the log is not whole, so --check does not call it undamaged."""
    log = rgbd_log(tmp_path / "log.mcap", n=8, chunk_size=2048)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(log.read_bytes()[: log.stat().st_size // 2])
    plain = CliRunner().invoke(main, ["inspect", str(cut)])
    assert plain.exit_code == 0 and "no index: scanned" in plain.output and "note:" in plain.output
    out = CliRunner().invoke(main, ["inspect", "--check", str(cut)])
    assert out.exit_code == 2, out.output
    lines = out.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"vo-eval: error: {cut}: ")
    assert "truncated" in lines[0] and "undamaged" not in out.output


@pytest.mark.parametrize("kind", KINDS)
def test_inspect_check_reads_a_bag_back(tmp_path: Path, kind: str) -> None:
    bag = small_bag(tmp_path, kind)
    before = _digest(bag)
    out = CliRunner().invoke(main, ["inspect", "--check", str(bag)])
    assert out.exit_code == 0, out.output
    assert "checked: all 15 messages read back, undamaged" in out.output  # 5 topics x 3
    assert _digest(bag) == before


class _Log:
    """A log whose index counts more messages than its data hold."""

    truncation = ""

    def __init__(self, held: int) -> None:
        self.held = held

    def messages(self, topics: Iterable[str]) -> Iterator[tuple[str, int, bytes]]:
        assert list(topics) == ["/a"]
        for k in range(self.held):
            yield "/a", k, b""


def test_read_back_refuses_fewer_messages_than_the_index_counts() -> None:
    stats = (TopicStats("/a", "t", "ros2msg", "cdr", 4, 0, 3),
             TopicStats("/b", "t", "ros2msg", "cdr", 0, 0, 0))  # fmt: skip
    assert _read_back(_Log(4), stats, Path("x.mcap")) == 4  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"^x\.mcap: 3 messages read back, its index counts 4"):
        _read_back(_Log(3), stats, Path("x.mcap"))  # type: ignore[arg-type]
