"""The hostile-input corpus: every command, fed what a careless or hostile user would give
it, ends with the documented exit code and one line (no traceback, no hang), leaves its
inputs byte for byte as they were, and leaves nothing beside ``--out``.

Each case gets a fresh copy of a small world (``ds/``: a 12-frame TUM folder, ``R/``: its
results with ``R.json`` as baseline, ``log.mcap``: the folder as a bag, ``log.bag`` and
``log_ros2/``: the folder as a ROS 1 and a ROS 2 sqlite3 bag in TUM's layout) in its own folder,
which is snapshotted (every file's hash, every link's target, every special file's type)
before and after the command; only ``out/`` may appear, and only when the command succeeds.
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import json
import os
import shutil
import signal
import stat
import struct
import subprocess
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner
from conftest import cut_sample
from test_rosbags_log import tum_folder_bag
from test_sim_mcap import TINY
from vo_eval.cli import main


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Fail instead of hanging: SIGALRM after ``seconds``, then every second (a handler
    that swallows one TimeoutError, an OSError, cannot hang the test)."""

    def fire(signum: int, frame: object) -> None:
        raise TimeoutError(f"took longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, fire)
    signal.setitimer(signal.ITIMER_REAL, seconds, 1.0)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _cli(*args: str | Path) -> tuple[int, str]:
    result = CliRunner().invoke(main, [str(a) for a in args])
    assert result.exception is None or isinstance(result.exception, SystemExit), result.output
    return result.exit_code, result.stderr


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("world")
    cut_sample(root / "ds", 12)
    code, err = _cli("run", root / "ds", "--out", root / "R", "--no-figures")
    assert code == 0, err
    code, err = _cli("check", root / "R", "--baseline", root / "R.json", "--update-baseline")
    assert code == 0, err
    code, err = _cli("convert", "tum", root / "ds", root / "log.mcap")
    assert code == 0, err
    tum_folder_bag(root / "ds", root / "log.bag", "ros1")
    tum_folder_bag(root / "ds", root / "log_ros2", "ros2")
    return root


def snapshot(root: Path, skip: Path | None = None) -> dict[str, str]:
    """Every entry under ``root``: sha256 of a file, target of a link, else its type.
    Special files are never opened (a FIFO would block)."""
    found: dict[str, str] = {}
    for folder, dirs, files in os.walk(root):
        for name in dirs + files:
            path = Path(folder) / name
            if skip is not None and (path == skip or path.is_relative_to(skip)):
                continue
            mode = path.lstat().st_mode
            rel = str(path.relative_to(root))
            if stat.S_ISLNK(mode):
                found[rel] = "link:" + os.readlink(path)
            elif stat.S_ISREG(mode):
                found[rel] = hashlib.sha256(path.read_bytes()).hexdigest()
            else:
                found[rel] = "dir" if stat.S_ISDIR(mode) else f"special:{stat.S_IFMT(mode)}"
    return found


# --- ways to spoil the world -------------------------------------------------------------


def _lines(path: Path) -> list[str]:
    return [ln for ln in path.read_text().splitlines() if not ln.startswith("#")]


def _first_image(c: Path) -> Path:
    """The second colour frame (every colour frame of the sample has its depth)."""
    return c / "ds" / _lines(c / "ds" / "rgb.txt")[1].split()[1]


def _fifo(path: Path) -> None:
    path.unlink(missing_ok=True)
    os.mkfifo(path)


def _write(rel: str, text: str) -> Callable[[Path], None]:
    def setup(c: Path) -> None:
        (c / rel).parent.mkdir(parents=True, exist_ok=True)
        (c / rel).write_text(text)

    return setup


def _link(rel: str, target: str) -> Callable[[Path], None]:
    """``rel`` replaced by a symbolic link to ``target`` (``{c}`` for the case folder)."""

    def setup(c: Path) -> None:
        (c / rel).unlink(missing_ok=True)
        (c / rel).symlink_to(target.format(c=c))

    return setup


def _list_one_image_twice(c: Path, listing: str) -> None:
    lines = (c / "ds" / listing).read_text().splitlines()
    data = [i for i, ln in enumerate(lines) if ln and ln[0] != "#"]
    stamp = lines[data[4]].split()[0]
    lines[data[4]] = f"{stamp} ./{lines[data[3]].split()[1]}"  # the same file, spelt otherwise
    (c / "ds" / listing).write_text("\n".join(lines) + "\n")


def _depth_as_colour(c: Path) -> None:
    colour = _first_image(c)
    depth = next(ln.split()[1] for ln in (c / "ds/depth.txt").read_text().splitlines()
                 if ln and ln[0] != "#")  # fmt: skip
    shutil.copy(c / "ds" / depth, colour)


def _ground_truth_in_mm(c: Path) -> None:
    rows = [ln.split() for ln in _lines(c / "ds/groundtruth.txt")]
    (c / "mm.csv").write_text("time,x,y,z,qx,qy,qz,qw\n" + "".join(
        ",".join([r[0], *(str(float(x) * 1000) for x in r[1:4]), *r[4:8]]) + "\n" for r in rows))


def _edit_series(c: Path, edit: Callable[[list[str]], list[str]]) -> None:
    """``R``'s one trial's ``series.csv`` with its lines (header first) edited."""
    (path,) = (c / "R" / "trials").glob("*/series.csv")
    path.write_text("\n".join(edit(path.read_text().splitlines())) + "\n")


def _set_cell(rows: list[str], column: int, text: str) -> list[str]:
    """The second data row's cell ``column`` set to ``text``."""
    cells = rows[2].split(",")
    cells[column] = text
    return [*rows[:2], ",".join(cells), *rows[3:]]


def _nul_in_image_list(c: Path) -> None:
    lines = (c / "ds/rgb.txt").read_text().splitlines()
    lines = [ln + "\0" if ln and ln[0] != "#" else ln for ln in lines]
    (c / "ds/rgb.txt").write_text("\n".join(lines) + "\n")


def _copy(src: str, dst: str) -> Callable[[Path], None]:
    def setup(c: Path) -> None:
        (c / dst).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(c / src, c / dst)

    return setup


def _deep(c: Path, rel: str) -> None:
    (c / rel).write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")


def _jpeg_bomb() -> bytes:
    data = bytearray(cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes())
    pos = 2
    while data[pos + 1] != 0xC0:
        pos += 2 + struct.unpack_from(">H", data, pos + 2)[0]
    struct.pack_into(">HH", data, pos + 5, 30000, 30000)
    return bytes(data)


def _bomb_frame(c: Path) -> None:
    _first_image(c).write_bytes(_jpeg_bomb())


def _stamp_line(c: Path) -> None:
    lines = (c / "ds" / "rgb.txt").read_text().splitlines()
    lines[4] = "1" * 5000 + " " + lines[4].split()[1]
    (c / "ds" / "rgb.txt").write_text("\n".join(lines) + "\n")


def _list_entry(entry: str) -> Callable[[Path], None]:
    def setup(c: Path) -> None:
        lines = (c / "ds" / "rgb.txt").read_text().splitlines()
        lines[5] = lines[5].split()[0] + " " + entry
        (c / "ds" / "rgb.txt").write_text("\n".join(lines) + "\n")

    return setup


def _gt_values(values: str) -> Callable[[Path], None]:
    def setup(c: Path) -> None:
        path = c / "ds" / "groundtruth.txt"
        rows = [" ".join([ln.split()[0], values]) for ln in _lines(path)]
        path.write_text("\n".join(rows) + "\n")

    return setup


def _accelerometer_zero(c: Path) -> None:
    path = c / "ds" / "accelerometer.txt"
    path.write_text("\n".join(f"{ln.split()[0]} 0 0 0" for ln in _lines(path)) + "\n")


def _edit_summary(column: str, value: str) -> Callable[[Path], None]:
    def setup(c: Path) -> None:
        path = c / "R" / "summary.csv"
        rows = path.read_text().splitlines()
        j = rows[0].split(",").index(column)
        cells = rows[1].split(",")
        cells[j] = value
        rows[1] = ",".join(cells)
        path.write_text("\n".join(rows) + "\n")

    return setup


def _edit_baseline(text: str) -> Callable[[Path], None]:
    def setup(c: Path) -> None:
        doc = (c / "R.json").read_text()
        row = json.loads(doc)["rows"][0]
        old = f'"ate_rmse_m": {json.dumps(row["ate_rmse_m"])}'
        assert old in doc
        (c / "R.json").write_text(doc.replace(old, f'"ate_rmse_m": {text}', 1))

    return setup


def _duplicate_row(c: Path) -> None:
    path = c / "R" / "summary.csv"
    rows = path.read_text().splitlines()
    path.write_text("\n".join([*rows, rows[1]]) + "\n")


def _cut(fraction: float, name: str = "log.mcap") -> Callable[[Path], None]:
    def setup(c: Path) -> None:
        data = (c / name).read_bytes()
        (c / name).write_bytes(data[: int(len(data) * fraction)])

    return setup


def _manifest(c: Path) -> None:
    (c / "M").mkdir()
    (c / "M" / "trials.toml").write_text('[[trial]]\npath = "../ds"\nname = "xyz"\n')


def _corrupt_png(c: Path) -> None:
    path = _first_image(c)
    data = bytearray(path.read_bytes())
    data[200:700] = bytes(500)
    path.write_bytes(bytes(data))


@dataclass(frozen=True)
class Case:
    """``args`` with ``{c}`` for the case folder; ``fragment`` must be in stderr."""

    id: str
    args: str
    code: int
    fragment: str
    setup: Callable[[Path], None] | None = None
    subprocess: bool = False  # stderr at the file-descriptor level (C libraries)


SIM = TINY.format(trials=1, frames=3)
OVERLAP = "refusing to write over what the command reads"
CASES = [
    # 1. outputs that are, hold or lie inside an input (--force would delete it)
    Case("run-out-is-the-dataset", "run {c}/ds --out {c}/ds --force", 2, OVERLAP),
    Case("run-out-holds-the-dataset", "run {c}/ds --out {c} --force", 2, "contains the input"),
    Case("run-out-inside-the-dataset", "run {c}/ds --out {c}/ds/res", 2, "is inside the input"),
    Case("run-out-links-to-the-dataset", "run {c}/ds --out {c}/link --force", 2, "resolves to",
         lambda c: (c / "link").symlink_to(c / "ds")),
    Case("run-out-holds-gt-file", "run {c}/ds --gt-file {c}/G/gt.txt --out {c}/G --force", 2,
         OVERLAP, _copy("ds/groundtruth.txt", "G/gt.txt")),
    Case("run-out-holds-config", "run {c}/ds -c {c}/C/x.toml --out {c}/C --force", 2, OVERLAP,
         _write("C/x.toml", "")),
    Case("run-out-holds-sensor", "run {c}/ds --sensor {c}/S/s.toml --out {c}/S --force", 2,
         OVERLAP, _write("S/s.toml", "[sensor]\n")),
    Case("run-out-holds-manifest", "run {c}/M/trials.toml --out {c}/M --force", 2, OVERLAP,
         _manifest),
    Case("run-out-is-a-manifest-trial", "run {c}/M/trials.toml --out {c}/ds --force", 2,
         "(read by trial xyz)", _manifest),
    Case("run-mcap-out-is-the-log", "run {c}/log.mcap --out {c}/out --mcap-out {c}/log.mcap "
         "--force", 2, OVERLAP),
    Case("convert-dst-is-the-image-list", "convert tum {c}/ds {c}/ds/rgb.txt --force", 2,
         OVERLAP),
    Case("convert-dst-is-the-config", "convert tum {c}/ds {c}/x.toml -c {c}/x.toml --force", 2,
         OVERLAP, _write("x.toml", "")),
    Case("calibrate-out-is-the-capture", "calibrate-noise {c}/ds --out {c}/ds --force", 2,
         OVERLAP),
    Case("simulate-out-holds-its-config", "simulate {c}/Q/sim.toml --out {c}/Q --force", 2,
         OVERLAP, _write("Q/sim.toml", SIM)),
    Case("check-junit-is-the-summary", "check {c}/R --baseline {c}/R.json --junit "
         "{c}/R/summary.csv", 2, OVERLAP),
    Case("check-update-baseline-onto-summary", "check {c}/R --baseline {c}/R/summary.csv "
         "--update-baseline", 2, OVERLAP),
    Case("compare-out-is-a-summary", "compare {c}/R {c}/R --out {c}/R/summary.csv", 2, OVERLAP),
    Case("bounds-map-out-is-its-config", "bounds-map -c {c}/f.png --out {c}/f.png", 2, OVERLAP,
         _write("f.png", "")),
    # files already there, replaced only with --force (bounds-map, compare and check
    # overwrote them: a frame of the dataset, notes, a file that was not a baseline)
    Case("bounds-map-out-exists", "bounds-map --out {c}/ds/rgb/a.png", 2,
         "a.png: exists; pass --force", _write("ds/rgb/a.png", "frame")),
    Case("bounds-map-out-is-a-link", "bounds-map --out {c}/link.png", 2, "exists; pass --force",
         lambda c: (c / "link.png").symlink_to(c / "ds/groundtruth.txt")),
    Case("compare-out-exists", "compare {c}/R {c}/R --out {c}/keep.csv", 2,
         "keep.csv: exists; pass --force", _write("keep.csv", "keep")),
    Case("check-junit-exists", "check {c}/R --baseline {c}/R.json --junit {c}/keep.xml", 2,
         "keep.xml: exists; pass --force", _write("keep.xml", "keep")),
    Case("check-summary-exists", "check {c}/R --baseline {c}/R.json --summary {c}/keep.md", 2,
         "keep.md: exists; pass --force", _write("keep.md", "keep")),
    Case("check-update-baseline-onto-notes", "check {c}/R --baseline {c}/notes.txt "
         "--update-baseline", 2, "notes.txt: exists and is not a baseline to update "
         "(baseline is not valid JSON", _write("notes.txt", "my notes")),
    # an optional file of the folder behind a broken link: refused, not skipped (the run
    # went on with the built-in config, or without the wheel-odometry row)
    Case("dangling-dataset-config", "run {c}/ds --out {c}/out", 2,
         "vo-eval.toml: dangling symbolic link to '/nonexistent/cfg.toml'",
         _link("ds/vo-eval.toml", "/nonexistent/cfg.toml")),
    Case("looping-dataset-config", "run {c}/ds --out {c}/out", 2,
         "vo-eval.toml: cannot be read: Too many levels of symbolic links",
         _link("ds/vo-eval.toml", "vo-eval.toml")),
    Case("dangling-odometry", "run {c}/ds --out {c}/out --no-figures", 0,
         "odometry.txt: dangling symbolic link",
         _link("ds/odometry.txt", "{c}/nowhere.txt")),
    Case("looping-groundtruth", "run {c}/ds --out {c}/out", 2,
         "groundtruth.txt: cannot be read: Too many levels of symbolic links",
         _link("ds/groundtruth.txt", "groundtruth.txt")),
    # one image listed for two frames: no motion between them, and a silently wrong number
    Case("image-listed-twice", "run {c}/ds --out {c}/out", 2, "is listed twice (also line",
         lambda c: _list_one_image_twice(c, "rgb.txt")),
    Case("depth-listed-twice", "run {c}/ds --out {c}/out", 2, "is listed twice (also line",
         lambda c: _list_one_image_twice(c, "depth.txt")),
    # a depth image listed as colour: OpenCV scaled it to 8 bits and the run went on
    Case("depth-png-as-colour", "run {c}/ds --out {c}/out", 2,
         "a 16-bit PNG where a colour image is expected", _depth_as_colour),
    # a ground truth in millimetres read as metres: percentages of nothing, said in a note
    Case("gt-file-in-millimetres", "run {c}/ds --gt-file {c}/mm.csv --out {c}/out "
         "--no-figures", 0, "m/s between two samples", _ground_truth_in_mm),
    Case("gt-file-in-millimetres-claims-no-bound", "run {c}/ds --gt-file {c}/mm.csv --out "
         "{c}/out --no-figures", 0, "moves faster than 10 m/s: within-bound not claimed",
         _ground_truth_in_mm),
    Case("gt-file-column-twice", "run {c}/ds --gt-file {c}/t.csv --out {c}/out", 2,
         "columns ['time'] appear twice in the header",
         _write("t.csv", "time,x,y,z,qx,qy,qz,qw,time\n1,0,0,0,0,0,0,1,0\n")),
    # a trial's table cut or edited: the figures were drawn from it without a word
    Case("report-series-cut", "report {c}/R", 2, "series.csv: 3 rows, but summary.csv counts",
         lambda c: _edit_series(c, lambda rows: rows[:4])),
    Case("report-series-text-cell", "report {c}/R", 2, "column 't_s': not a number ('abc')",
         lambda c: _edit_series(c, lambda rows: _set_cell(rows, 1, "abc"))),
    Case("report-series-inf-cell", "report {c}/R", 2, "not finite ('inf')",
         lambda c: _edit_series(c, lambda rows: _set_cell(rows, -1, "inf"))),
    Case("report-summary-without-rows", "report {c}/R", 2, "summary.csv: no rows",
         lambda c: (c / "R/summary.csv").write_text(
             (c / "R/summary.csv").read_text().splitlines()[0] + "\n")),
    # 10^8 trials from the command line hung before the first frame (the config's own
    # simulation.trials is bounded the same)
    Case("simulate-trials-1e8", "simulate {c}/Q/sim.toml --out {c}/out --trials 100000000", 2,
         "100000000 is not in the range 1<=x<=10000", _write("Q/sim.toml", SIM)),
    # a NUL byte in a listed name or a manifest's path (a traceback from os.stat)
    Case("nul-in-listed-image", "run {c}/ds --out {c}/out", 2,
         "holds a NUL byte in its name", _nul_in_image_list),
    Case("nul-in-manifest-path", "run {c}/m.toml --out {c}/out", 2,
         "trial[0].path = 'ds\\x00x'", _write("m.toml", '[[trial]]\npath = "ds\\u0000x"\n')),
    # 12. outputs that cannot be written, found before the first frame
    Case("run-out-root", "run {c}/ds --out / --force", 2, "is the root folder"),
    Case("run-out-dangling-link", "run {c}/ds --out {c}/gone", 2, "dangling symbolic link",
         lambda c: (c / "gone").symlink_to(c / "nowhere" / "res")),
    # (a damaged frame too: refused before the first frame is read, the frame is never seen)
    Case("run-mcap-out-without-folder", "run {c}/ds --out {c}/out --mcap-out {c}/no/vo.mcap", 2,
         "--mcap-out", _corrupt_png),
    # 7, 16. inputs that are not regular files
    Case("fifo-groundtruth", "run {c}/ds --out {c}/out", 2, "groundtruth.txt: not a regular "
         "file (a FIFO)", lambda c: _fifo(c / "ds/groundtruth.txt")),
    Case("fifo-config", "run {c}/ds -c {c}/f.toml --out {c}/out", 2, "a FIFO",
         lambda c: _fifo(c / "f.toml")),
    Case("fifo-dataset-config", "run {c}/ds --out {c}/out", 2, "vo-eval.toml: not a regular",
         lambda c: _fifo(c / "ds/vo-eval.toml")),
    Case("fifo-inspect", "inspect {c}/f.mcap", 2, "a FIFO", lambda c: _fifo(c / "f.mcap")),
    Case("fifo-gt-file", "run {c}/ds --gt-file {c}/gt.csv --out {c}/out", 2, "a FIFO",
         lambda c: _fifo(c / "gt.csv")),
    Case("fifo-baseline", "check {c}/R --baseline {c}/f.json", 2, "a FIFO",
         lambda c: _fifo(c / "f.json")),
    Case("fifo-listed-image", "run {c}/ds --out {c}/out", 2, "not a regular file (a FIFO)",
         lambda c: _fifo(_first_image(c))),
    Case("dev-zero-image-list", "run {c}/ds --out {c}/out", 2, "rgb.txt: not a regular file "
         "(a character device)",
         lambda c: (c / "ds/rgb.txt").unlink() or (c / "ds/rgb.txt").symlink_to("/dev/zero")),
    Case("folder-groundtruth", "run {c}/ds --out {c}/out", 2, "is a folder, not a file",
         lambda c: (c / "ds/groundtruth.txt").unlink() or (c / "ds/groundtruth.txt").mkdir()),
    # 6. a header claiming a huge image
    Case("jpeg-bomb-frame", "run {c}/ds --out {c}/out", 2, "refused before decoding",
         _bomb_frame),
    # 16. damaged PNG: our one line, no "libpng error" from C
    Case("corrupt-png", "run {c}/ds --out {c}/out", 2, "fails its CRC", _corrupt_png,
         subprocess=True),
    # 8, 11. numbers out of any sensible range
    Case("gt-csv-time-1e-99999999", "run {c}/ds --gt-file {c}/gt.csv --out {c}/out", 2,
         "out of range (int64 ns)", _write("gt.csv", "time,x,y,z,qx,qy,qz,qw\n"
                                           "-1e99999999,0,0,0,0,0,0,1\n")),
    Case("gt-csv-time-1e30", "run {c}/ds --gt-file {c}/gt.csv --out {c}/out", 2,
         "out of range (int64 ns)", _write("gt.csv", "time,x,y,z,qx,qy,qz,qw\n"
                                           "1e30,0,0,0,0,0,0,1\n1e31,0,0,0,0,0,0,1\n")),
    Case("stamp-5000-digits", "run {c}/ds --out {c}/out", 2, "out of range (int64 ns)",
         _stamp_line),
    Case("time-offset-1e10", "run {c}/ds --out {c}/out --set evaluation.time_offset_s=1e10", 2,
         "evaluation.time_offset_s must be <= 86400"),
    Case("time-offset-1e300", "run {c}/ds --out {c}/out --set evaluation.time_offset_s=-1e300",
         2, "evaluation.time_offset_s must be >= -86400"),
    Case("max-dt-1e300", "run {c}/ds --out {c}/out --set association.max_dt_s=1e300", 2,
         "association.max_dt_s must be <= 10"),
    Case("quality-level-0", "run {c}/ds --out {c}/out --set features.quality_level=0", 2,
         "features.quality_level must be > 0"),
    Case("methods-empty", "run {c}/ds --out {c}/out --set methods=[]", 2,
         "methods must name at least one method"),
    Case("methods-twice", "run {c}/ds --out {c}/out --set methods=[\"unweighted\",\"unweighted\"]",
         2, "lists a method twice"),
    Case("positions-1e300", "run {c}/ds --out {c}/out", 2, "is beyond 1e+08 m",
         _gt_values("1e300 0 0 0 0 0 1")),
    Case("accelerometer-zero", "run {c}/ds --out {c}/out", 2, "do not average to gravity",
         _accelerometer_zero),
    Case("deep-toml-config", "run {c}/ds -c {c}/deep.toml --out {c}/out", 2,
         "nested too deeply", lambda c: _deep(c, "deep.toml")),
    Case("deep-dataset-toml", "run {c}/ds --out {c}/out", 2, "nested too deeply",
         lambda c: _deep(c, "ds/vo-eval.toml")),
    Case("deep-baseline-json", "check {c}/R --baseline {c}/deep.json", 2, "nested too deeply",
         _write("deep.json", "[" * 100_000 + "]" * 100_000)),
    # 10.
    Case("simulate-16000-camera", "simulate {c}/sim.toml --out {c}/out", 2,
         "camera.width_px must be <= 4096",
         _write("sim.toml", SIM + "\n[camera]\nwidth_px = 16000\nheight_px = 16000\n")),
    # 15. image paths out of the dataset
    Case("image-path-absolute", "run {c}/ds --out {c}/out", 2, "rgb.txt:6: image path "
         "'/etc/passwd' is outside the dataset folder", _list_entry("/etc/passwd")),
    Case("image-path-climbs-out", "run {c}/ds --out {c}/out", 2, "is outside the dataset",
         _list_entry("../ds/rgb/x.png")),
    # 4, 5. summaries and baselines that would fool the gate
    Case("check-summary-minus-inf", "check {c}/R --baseline {c}/R.json", 2,
         "summary.csv: line 2, column 'ate_rmse_m': expected a finite number",
         _edit_summary("ate_rmse_m", "-inf")),
    Case("check-summary-negative-ate", "check {c}/R --baseline {c}/R.json", 2,
         "expected a number >= 0", _edit_summary("ate_rmse_m", "-1.5")),
    Case("check-summary-missing-ate", "check {c}/R --baseline {c}/R.json", 2,
         "column 'ate_rmse_m': a value is required", _edit_summary("ate_rmse_m", "")),
    Case("check-baseline-nan", "check {c}/R --baseline {c}/R.json", 2,
         "rows[0].ate_rmse_m must be a finite number, got nan", _edit_baseline("NaN")),
    Case("check-baseline-infinity", "check {c}/R --baseline {c}/R.json", 2,
         "must be a finite number, got inf", _edit_baseline("Infinity")),
    Case("check-baseline-null-where-required", "check {c}/R --baseline {c}/R.json", 2,
         "null, but ate_rmse_m is never n/a", _edit_baseline("null")),
    Case("update-baseline-from-inf", "check {c}/R --baseline {c}/new.json --update-baseline", 2,
         "expected a finite number", _edit_summary("rpe_rot_deg_s", "inf")),
    Case("report-duplicated-row", "report {c}/R --no-figures", 2,
         "trial 'ds' method 'unweighted' already on line 2", _duplicate_row),
    Case("compare-duplicated-row", "compare {c}/R {c}/R", 2, "already on line 2",
         _duplicate_row),
    # 3. a cut bag runs on what it holds, says so, and marks the trial
    Case("mcap-cut-at-60-percent", "run {c}/log.mcap --out {c}/out --no-figures", 0,
         "vo-eval: warning: trial log: ", _cut(0.6)),
    # ROS 1 bags and rosbag2 folders: read in place (no sqlite journal beside the bag)
    Case("bags-run", "run {c}/log.bag {c}/log_ros2 --out {c}/out --no-figures", 0, ""),
    Case("bag-cut-at-60-percent", "run {c}/log.bag --out {c}/out", 2,
         "log.bag: cut short: its index should start at byte", _cut(0.6, "log.bag")),
    Case("rosbag2-db3-cut-at-60-percent", "run {c}/log_ros2 --out {c}/out", 2,
         "database disk image is malformed", _cut(0.6, "log_ros2/log_ros2.db3")),
    Case("rosbag2-db3-missing", "inspect {c}/log_ros2", 2, "database files are missing",
         lambda c: (c / "log_ros2/log_ros2.db3").unlink()),
    Case("rosbag2-metadata-not-yaml", "run {c}/log_ros2 --out {c}/out", 2,
         "Could not load YAML", _write("log_ros2/metadata.yaml", "a: [")),
    Case("bag-missing-topic", "run {c}/log.bag --out {c}/out --rgb-topic /nope", 2,
         "rgb topic '/nope' is not in the log"),
    Case("bag-not-a-bag", "inspect {c}/x.bag", 2, "x.bag: not a ROS 1 bag",
         _write("x.bag", "hello\n")),
    Case("fifo-bag", "run {c}/f.bag --out {c}/out", 2, "a FIFO", lambda c: _fifo(c / "f.bag")),
    Case("convert-bag-dst-is-the-bag", "convert bag {c}/log.bag {c}/log.bag --force", 2,
         OVERLAP),
    Case("convert-bag-dst-inside-rosbag2", "convert bag {c}/log_ros2 {c}/log_ros2/x.mcap", 2,
         "is inside the input"),
]


@pytest.mark.filterwarnings("error::RuntimeWarning")  # numpy noise would be a traceback
@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_hostile_input(world: Path, tmp_path: Path, case: Case) -> None:
    c = tmp_path / "case"
    c.mkdir()
    for name in ("ds", "R", "log_ros2"):
        shutil.copytree(world / name, c / name, symlinks=True)
    for name in ("R.json", "log.mcap", "log.bag"):
        shutil.copy(world / name, c / name)
    if case.setup is not None:
        case.setup(c)
    before = snapshot(c)
    root_before = set(os.listdir("/"))
    args = case.args.format(c=c).split()
    if case.subprocess:
        exe = Path(sys.executable).parent / "vo-eval"
        proc = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=300)
        code, stderr = proc.returncode, proc.stderr
    else:
        with time_limit(60):
            code, stderr = _cli(*args)
    assert code == case.code, stderr
    assert case.fragment in stderr, stderr
    assert "Traceback" not in stderr and "Warning:" not in stderr and "libpng" not in stderr
    if code == 2:
        assert stderr.count("\n") == 1 and stderr.startswith("vo-eval: error: "), stderr
    out = c / "out"
    assert snapshot(c, skip=out if code == 0 else None) == before  # nothing read was changed
    assert set(os.listdir("/")) == root_before
    if code == 0:
        assert out.is_dir()


def test_a_cut_bag_is_marked_and_noted_in_the_summary(world: Path, tmp_path: Path) -> None:
    """Item 3: cuts at 10 %, 50 %, 90 % of the bag and inside its summary section run on the
    frames before the cut, say so on stderr and in summary.md, and mark the trial."""
    data = (world / "log.mcap").read_bytes()
    footer_start = len(data) - 8 - 29  # magic, footer record (opcode, length, 2 offsets, crc)
    summary_start = struct.unpack_from("<Q", data, footer_start + 9)[0]
    assert 0 < summary_start < footer_start
    code, _ = _cli("run", world / "log.mcap", "--out", tmp_path / "whole", "--no-figures")
    whole = _rows(tmp_path / "whole")
    assert code == 0 and {r["truncated"] for r in whole} == {"false"}
    assert {r["truncated"] for r in _rows(world / "R")} == {"false"}  # a TUM trial neither
    cuts = {"10": len(data) // 10, "50": len(data) // 2, "90": len(data) * 9 // 10,
            "summary": (summary_start + footer_start) // 2}
    for name, size in cuts.items():
        bag = tmp_path / f"cut{name}.mcap"
        bag.write_bytes(data[:size])
        code, stderr = _cli("run", bag, "--out", tmp_path / name, "--no-figures")
        if name == "10":  # inside the bag's first chunk: nothing to run, and it says why
            assert code == 2 and "(truncated?)" in stderr and stderr.count("\n") == 1, stderr
            # ... as the cut, not as a topic to name ("no rgb topic found …; use --rgb-topic")
            assert stderr.startswith(f"vo-eval: error: {bag}: no message can be read before "
                                     "the cut: "), stderr
            assert "--rgb-topic" not in stderr
            assert not (tmp_path / name).exists()
            continue
        assert code == 0, stderr
        assert f"vo-eval: warning: trial cut{name}: " in stderr and "truncated" in stderr
        rows = _rows(tmp_path / name)
        assert {r["truncated"] for r in rows} == {"true"}
        assert all("(truncated?)" in r["notes"] for r in rows)
        assert "(truncated?)" in (tmp_path / name / "summary.md").read_text()
        frames, all_frames = int(rows[0]["frames"]), int(whole[0]["frames"])
        # a cut in the summary section loses no message, one in the data loses frames
        assert frames == all_frames if name == "summary" else frames < all_frames


def _rows(results: Path) -> list[dict[str, str]]:
    with open(results / "summary.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize(("cwd", "out", "said"), [
    ("work", ".", "is the current folder"),
    ("work/sub", "..", "holds the current folder"),
    ("work", "", "is the current folder"),  # the folder by its absolute name
])  # fmt: skip
def test_an_output_folder_that_holds_the_current_folder_is_refused(
    world: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cwd: str, out: str, said: str
) -> None:
    """Results are built beside their folder and moved onto it whole: into the current
    folder, the run would replace the folder it (and the user's shell) stands in, then read
    its summary back from the replaced one. Refused before anything is written, even with
    --force; the folder's own files stay."""
    (tmp_path / "work" / "sub").mkdir(parents=True)
    (tmp_path / "work" / "notes.txt").write_text("mine\n")
    monkeypatch.chdir(tmp_path / cwd)
    target = out or str(tmp_path / "work")
    (tmp_path / "sim.toml").write_text(SIM)
    before = snapshot(tmp_path / "work")
    for command in (["run", str(world / "ds"), "--no-figures"],
                    ["simulate", str(tmp_path / "sim.toml")]):  # fmt: skip
        code, stderr = _cli(*command, "--out", target, "--force")
        assert code == 2 and said in stderr and stderr.count("\n") == 1, stderr
    assert snapshot(tmp_path / "work") == before
    # a folder below the current one is fine
    code, stderr = _cli("run", world / "ds", "--no-figures", "--out", tmp_path / cwd / "res")
    assert code == 0, stderr
