"""One front end over the readers: a path becomes a frame source.

The readers are registered in :data:`READERS`, one entry per container (after rosbags'
``AnyReader`` over its storage plug-ins): how to recognise a path, how to open it as a
:class:`~vo_eval.frames.FrameSource`, and how to inspect it. Trial discovery
(:func:`discover_trials`, :func:`is_trial`), :func:`open_source`, :func:`inspect`,
``vo-eval convert`` and manifests all go through it, so adding a container is one
module and one line here. A log's reader is imported when the first such log is opened
or inspected, so reading one kind of input does not load every other kind's library.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from vo_eval.config import Config
from vo_eval.errors import InputError
from vo_eval.frames import FrameSource
from vo_eval.io.ros.container import is_mcap, is_ros1_bag, is_rosbag2
from vo_eval.io.ros.inspect import LogInspection
from vo_eval.io.topics import TopicOptions
from vo_eval.io.tum import TumSource, is_tum_folder
from vo_eval.paths import check_input

__all__ = [
    "READERS",
    "FrameSource",
    "Reader",
    "discover_trials",
    "input_kinds",
    "inspect",
    "is_trial",
    "open_source",
    "reader_for",
]


@dataclass(frozen=True)
class Reader:
    """One kind of input.

    Attributes:
        name: short name (``tum``, ``mcap``).
        what: the input as messages name it (``an .mcap file``).
        recognises: is ``path`` of this kind? Looks at names and file kinds only, reads
            nothing (what the input holds is checked when it is opened).
        open: ``(path, cfg, topics)`` → the frame source, not yet opened (a context
            manager that validates the input on entry).
        inspect: ``(path, topics, check)`` → what ``vo-eval inspect`` shows (``check``:
            every message read back too); None for an input that has no topics.
    """

    name: str
    what: str
    recognises: Callable[[Path], bool]
    open: Callable[[Path, Config, TopicOptions | None], FrameSource]
    inspect: Callable[[Path, TopicOptions | None, bool], LogInspection] | None = None


def _open_mcap(path: Path, cfg: Config, topics: TopicOptions | None) -> FrameSource:
    from vo_eval.io.ros.mcap_log import McapSource

    return McapSource(path, cfg, topics)


def _inspect_mcap(path: Path, topics: TopicOptions | None, check: bool) -> LogInspection:
    from vo_eval.io.ros.mcap_log import inspect_mcap

    return inspect_mcap(path, topics, check)


def _open_bag(path: Path, cfg: Config, topics: TopicOptions | None) -> FrameSource:
    from vo_eval.io.ros.rosbags_log import BagSource

    return BagSource(path, cfg, topics)


def _inspect_bag(path: Path, topics: TopicOptions | None, check: bool) -> LogInspection:
    from vo_eval.io.ros.rosbags_log import inspect_bag

    return inspect_bag(path, topics, check)


def _open_tum(path: Path, cfg: Config, topics: TopicOptions | None) -> FrameSource:
    """A TUM folder; topic options given for it (a run over logs and folders) are noted
    as ignored in its trial's notes (``run.json``, the notes of ``summary.md``) rather
    than dropped without a word."""
    source = TumSource(path, cfg)
    # Every option off its default (`--estimate NAME=/topic` fails on its own, by name).
    given = [] if topics is None else [
        "--" + f.name.replace("_", "-")
        for f in dataclasses.fields(topics)
        if f.name != "estimate_topics" and getattr(topics, f.name) != f.default
    ]
    if given:
        source.notes.append(f"{', '.join(given)} ignored: a TUM RGB-D folder has no topics")
    return source


READERS: tuple[Reader, ...] = (
    Reader("tum", "a TUM RGB-D folder (rgb.txt)", is_tum_folder, _open_tum),
    Reader("mcap", "an .mcap file", is_mcap, _open_mcap, _inspect_mcap),
    Reader("bag", "a ROS 1 .bag file", is_ros1_bag, _open_bag, _inspect_bag),
    Reader("rosbag2", "a rosbag2 folder (metadata.yaml)", is_rosbag2, _open_bag, _inspect_bag),
)


def _either(kinds: list[str]) -> str:
    return kinds[0] if len(kinds) == 1 else ", ".join(kinds[:-1]) + " or " + kinds[-1]


def input_kinds() -> str:
    """Every kind of input, for messages: "a TUM RGB-D folder (rgb.txt), ... or ..."."""
    return _either([r.what for r in READERS])


def reader_for(path: Path, kinds: Sequence[str] = ()) -> Reader | None:
    """The reader that recognises ``path``, or None; ``kinds``: only these readers (by
    :attr:`Reader.name`), as ``vo-eval convert tum`` or ``convert bag`` names them.

    Raises:
        InputError: more than one does (a folder with both an ``rgb.txt`` and a
            ``metadata.yaml``): which recording the numbers would come from is not clear.
    """
    found = [r for r in READERS if (not kinds or r.name in kinds) and r.recognises(Path(path))]
    if len(found) > 1:
        raise InputError(
            f"{path}: both {' and '.join(r.what for r in found)}: which one to read is not "
            "clear (move one of them to a folder of its own, or convert the one you mean: "
            "`vo-eval convert tum` or `vo-eval convert bag`)"
        )
    return found[0] if found else None


def is_trial(path: Path) -> bool:
    """True for an existing file or folder that a reader recognises, or several do (it is
    a trial; opening it says which kinds it is)."""
    if not (path.is_file() or path.is_dir()):
        return False
    try:
        return reader_for(path) is not None
    except InputError:
        return True


def discover_trials(path: Path) -> list[Path]:
    """The trials under ``path``: itself if it is one, else its immediate children that are
    (sorted by name), so a folder of simulated trials runs as a benchmark."""
    check_input(path)  # exists; a regular file or a folder (a FIFO would block)
    if is_trial(path):
        return [path]
    kinds = input_kinds()
    if path.is_dir():
        found = sorted(p for p in path.iterdir() if not p.name.startswith(".") and is_trial(p))
        if found:
            return found
        raise InputError(f"{path}: not {kinds}, and holds no trials")
    raise InputError(f"{path}: unsupported input (expected {kinds})")


def open_source(
    path: Path, cfg: Config, topics: TopicOptions | None = None, kinds: Sequence[str] = ()
) -> FrameSource:
    """A context-managed frame source for ``path`` (not yet opened), read by the reader
    :func:`reader_for` gives. A path no reader recognises goes to the TUM reader, whose
    errors say what a folder lacks, unless ``kinds`` leaves it out."""
    reader = reader_for(path, kinds)
    if reader is None and kinds and READERS[0].name not in kinds:
        check_input(path)
        expected = _either([r.what for r in READERS if r.name in kinds])
        raise InputError(f"{path}: not {expected}")
    reader = reader or READERS[0]
    return reader.open(Path(path), cfg, topics)


def inspect(path: Path, topics: TopicOptions | None = None, check: bool = False) -> LogInspection:
    """What is in the log ``path`` and which topics ``run`` would use (``check``: with
    every message read back, as ``run`` reads them).

    Raises:
        InputError: ``path`` is missing, is not a log, or cannot be read (with ``check``:
            any of its messages).
    """
    reader = reader_for(path)
    if reader is None or reader.inspect is None:
        check_input(path)
        logs = _either([r.what for r in READERS if r.inspect is not None])
        raise InputError(f"{path}: not a log vo-eval can inspect (expected {logs})")
    return reader.inspect(Path(path), topics, check)
