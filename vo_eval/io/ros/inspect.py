"""What is in a ROS log, and which topics ``vo-eval run`` would use (``vo-eval inspect``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from vo_eval.errors import InputError
from vo_eval.io import topics as tp
from vo_eval.io.ros.container import LogContainer, TopicStats
from vo_eval.io.ros.poses import TF_STATIC, TfTree, frame_name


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
        gt_chain: the TF chain the ground truth composes, with each transform's kind
            ("" when the ground truth is not a TF frame; "not usable: ..." why not).
        read_back: with ``check``, the messages read back, every one (None: the counts
            are the index's, the message data unread).
    """

    path: Path
    topics: tuple[TopicStats, ...]
    start_ns: int
    end_ns: int
    indexed: bool
    selection: tp.TopicSelection
    notes: tuple[str, ...]
    tf: tuple[tuple[int, str, str, str, int], ...] = ()
    gt_chain: str = ""
    read_back: int | None = None


def _tf_tree(
    log: LogContainer, selection: tp.TopicSelection, options: tp.TopicOptions, path: Path,
    notes: list[str],
) -> tuple[tuple[tuple[int, str, str, str, int], ...], str]:
    """The transforms of the log's TF topics (decoded: the only payloads inspect reads), and
    the chain the ground truth would take (``""`` when it is not a TF child frame)."""
    types = selection.types
    topics = [t for t, v in sorted(types.items()) if v == tp.TF_MESSAGE]
    if not topics:
        return (), ""
    gt = selection.get("gt")
    child = options.gt_child_frame or selection.gt_frames[1]
    parent = options.gt_parent_frame or selection.gt_frames[0]
    tree, gt_tree = TfTree(), TfTree()  # the ground truth's: its topic and /tf_static
    try:
        decoders = {t: log.decoder(t) for t in topics}
        for topic, _, data in log.messages(topics):
            where = f"{path}: topic {topic!r}"
            msg = decoders[topic].decode(data)
            tree.add_message(msg, tp.TF_MESSAGE, where, topic == TF_STATIC)
            if topic in (gt, TF_STATIC):
                gt_tree.add_message(msg, tp.TF_MESSAGE, where, topic == TF_STATIC)
    except InputError as exc:
        notes.append(f"TF tree not read: {exc}")
        return (), ""
    chain = ""
    if gt in topics and child:
        try:
            edges = gt_tree.chain(frame_name(child), frame_name(parent) if parent else None,
                                  f"{path}: topic {gt!r}")  # fmt: skip
            chain = " -> ".join([edges[0].parent, *(e.child for e in edges)])
            chain += f" ({', '.join(e.kind for e in edges)})"
        except InputError as exc:
            chain = f"not usable: {exc}"
    rows = tuple((depth, e.parent, e.child, e.kind, len(e.stamps)) for depth, e in tree.ordered())
    return rows, chain


def _read_back(log: LogContainer, stats: tuple[TopicStats, ...], path: Path) -> int:
    """Every message of the log read (each chunk decompressed and, where the log has
    CRCs, checked, as ``run`` reads them): how many, which must be what the counts say.

    Raises:
        InputError: a damaged chunk or record (the reader's message), a log cut short
            (read by scanning up to the cut: its note), or fewer or more messages than the
            index counts.
    """
    if log.truncation:  # what scanning read is all there is, but the log is not whole
        raise InputError(log.truncation)
    claimed = sum(s.count for s in stats)
    read = sum(1 for _ in log.messages([s.topic for s in stats if s.count]))
    if read != claimed:
        raise InputError(
            f"{path}: {read} messages read back, its index counts {claimed}: the log is "
            "damaged or its index does not describe it"
        )
    return read


def inspect_log(
    container: Callable[[Path], LogContainer],
    path: Path,
    topics: tp.TopicOptions | None = None,
    check: bool = False,
) -> LogInspection:
    """Summarise a log, decoding only its TF messages (for the tree); never fails on
    ambiguous topics or an unreadable TF topic (a note says so). With ``check``, every
    message is read back first (:func:`_read_back`), and damage is an error."""
    log = container(Path(path))
    try:
        stats = tuple(log.stats())
        used = [s for s in stats if s.count]
        read_back = _read_back(log, stats, Path(path)) if check else None
        options = topics or tp.TopicOptions()
        selection = tp.select_topics(log.types(), options, str(path))
        notes = list(log.notes)
        tf, gt_chain = _tf_tree(log, selection, options, Path(path), notes)
        return LogInspection(
            path=Path(path),
            topics=stats,
            start_ns=min((s.first_ns for s in used), default=0),
            end_ns=max((s.last_ns for s in used), default=0),
            indexed=log.indexed,
            selection=selection,
            notes=tuple(notes),
            tf=tf,
            gt_chain=gt_chain,
            read_back=read_back,
        )
    finally:
        log.close()
