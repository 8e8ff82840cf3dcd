"""What is in a ROS log, and which topics ``vo-eval run`` would use (``vo-eval inspect``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from vo_eval.errors import InputError
from vo_eval.io import topics as tp
from vo_eval.io.ros.container import LogContainer, TopicStats
from vo_eval.io.ros.poses import TF_STATIC, TfTree


@dataclass(frozen=True)
class LogInspection:
    """What ``vo-eval inspect`` shows.

    Attributes:
        path: the log.
        topics: per-topic statistics, sorted by topic.
        start_ns, end_ns: log-time span of all messages, int ns (end inclusive).
        indexed: the log was read through its index (else by scanning).
        selection: the topics ``run`` would use and why.
        notes: truncation and similar.
        tf: the TF tree of ``/tf`` and ``/tf_static`` (the TF topics), in tree order:
            (depth, parent, child, kind — static, constant or moving —, count).
    """

    path: Path
    topics: tuple[TopicStats, ...]
    start_ns: int
    end_ns: int
    indexed: bool
    selection: tp.TopicSelection
    notes: tuple[str, ...]
    tf: tuple[tuple[int, str, str, str, int], ...] = ()


def _tf_tree(
    log: LogContainer, types: dict[str, str], path: Path, notes: list[str]
) -> tuple[tuple[int, str, str, str, int], ...]:
    """The transforms of the log's TF topics (decoded: the only payloads inspect reads)."""
    topics = [t for t, v in sorted(types.items()) if tp.message_kind(v) == tp.TF_MESSAGE]
    if not topics:
        return ()
    tree = TfTree()
    try:
        decoders = {t: log.decoder(t) for t in topics}
        for topic, _, data in log.messages(topics):
            where = f"{path}: topic {topic!r}"
            msg = decoders[topic].decode(data)
            tree.add_message(msg, tp.TF_MESSAGE, where, topic == TF_STATIC)
    except InputError as exc:
        notes.append(f"TF tree not read: {exc}")
        return ()
    return tuple(
        (depth, e.parent, e.child, e.kind, len(e.stamps)) for depth, e in tree.ordered()
    )


def inspect_log(
    container: Callable[[Path], LogContainer], path: Path, topics: tp.TopicOptions | None = None
) -> LogInspection:
    """Summarise a log, decoding only its TF messages (for the tree); never fails on
    ambiguous topics or an unreadable TF topic (a note says so)."""
    log = container(Path(path))
    try:
        stats = tuple(log.stats())
        used = [s for s in stats if s.count]
        types = log.types()
        selection = tp.select_topics(types, topics or tp.TopicOptions(), str(path))
        notes = list(log.notes)
        tf = _tf_tree(log, types, Path(path), notes)
        return LogInspection(
            path=Path(path),
            topics=stats,
            start_ns=min((s.first_ns for s in used), default=0),
            end_ns=max((s.last_ns for s in used), default=0),
            indexed=log.indexed,
            selection=selection,
            notes=tuple(notes),
            tf=tf,
        )
    finally:
        log.close()
