"""``vo-eval run``: trials in, a complete results folder out (or nothing at all).

The folder is built next to ``--out`` under a hidden temporary name and moved into
place only when every file is written, so a run killed half-way leaves no summary
that looks complete and never touches an earlier result. An existing non-empty
``--out`` is replaced only with ``force``.

Inputs are trial folders, MCAP files, folders of trials and TOML manifests
(:mod:`vo_eval.app.manifest`); ``--set key=v1,v2`` sweeps; the plan is
:mod:`vo_eval.app.plan`.
The trials run in this process, in worker processes or on a dask cluster
(:mod:`vo_eval.app.executors`); the rows are ordered by the plan, not by who finished
first, so ``summary.csv`` is the same whichever ran them.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import gc
import importlib
import json
import platform
import sys
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType, TracebackType
from typing import Any, Self

import cv2
import numpy as np
from numpy.typing import NDArray

from vo_eval import __version__
from vo_eval.app.executors import (
    FIRST_MODULES,
    LATER_MODULES,
    DaskExecutor,
    DecodeTiming,
    InBackground,
    SerialExecutor,
    TrialFailure,
    decoded_frames,
    detecting,
    make_executor,
    running,
)
from vo_eval.app.plan import TrialSpec, plan_trials, split_sweep
from vo_eval.config import (
    CameraConfig,
    Correspondence,
    config_to_dict,
)
from vo_eval.errors import InputError
from vo_eval.eval.estimates import EstimateSpec
from vo_eval.frames import FrameLoader, FrameSource, RGBDFrame
from vo_eval.io.estimates import estimate_topics, load_estimates, read_estimate_file
from vo_eval.io.files import ResultsFolder, atomic_write_bytes, atomic_write_text
from vo_eval.io.mocap_csv import read_mocap_csv
from vo_eval.io.results import frames_columns, series_columns, write_results_mcap, write_trial
from vo_eval.io.source import open_source
from vo_eval.io.topics import TopicOptions
from vo_eval.io.tum import read_tum_trajectory
from vo_eval.paths import Output, check_io
from vo_eval.runner import TrialResult, evaluate_trial
from vo_eval.schema import failed_row
from vo_eval.timing import Laps
from vo_eval.trajectory import Trajectory3D

ProgressFactory = Callable[[str, int], Callable[[int], None]]
TrialCallback = Callable[[str, TrialFailure | None, int, int], None]



@dataclass
class RunOutcome:
    """What a run produced."""

    out: Path
    rows: list[dict[str, Any]] = field(default_factory=list)
    failures: list[tuple[str, str]] = field(default_factory=list)
    tracebacks: list[tuple[str, str]] = field(default_factory=list)  # (trial, traceback) of bugs
    warnings: list[tuple[str, str]] = field(default_factory=list)  # (trial, e.g. a truncated log)
    trials: list[str] = field(default_factory=list)
    executor: str = ""
    timing_s: dict[str, float] = field(default_factory=dict)  # stage → wall time (run.json)
    trial_timing_s: dict[str, dict[str, float]] = field(default_factory=dict)  # per trial


class _ExternalGroundTruth:
    """A frame source whose ground truth comes from ``evaluation.gt_file`` instead."""

    def __init__(self, source: FrameSource, path: Path, body: str) -> None:
        self._source = source
        self.path, self.notes, self.truncation = source.path, source.notes, source.truncation
        suffix = path.suffix.lower()
        self._gt = (
            read_mocap_csv(path, body=body or None)
            if suffix == ".csv"
            else read_tum_trajectory(path)
        )

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        return None  # the source it wraps is closed by its own `with`

    def __len__(self) -> int:
        return len(self._source)

    def __getattr__(self, name: str) -> Any:  # what else the source offers: stamps, topics
        if name.startswith("_"):
            raise AttributeError(name)
        return getattr(self._source, name)

    def frames(self) -> Iterator[RGBDFrame]:
        return self._source.frames()

    def frame_loaders(self) -> Iterator[FrameLoader]:
        return self._source.frame_loaders()

    def ground_truth(self) -> Trajectory3D:
        return self._gt

    def odometry(self) -> Trajectory3D | None:
        return self._source.odometry()

    def accelerometer(self) -> NDArray[np.float64] | None:
        return self._source.accelerometer()

    def camera(self) -> CameraConfig | None:
        return self._source.camera()


def run_trial(
    spec: TrialSpec,
    progress: ProgressFactory | None = None,
    decoding: Callable[[], None] | None = None,
) -> TrialResult:
    """Open, run and evaluate one trial (frames decoded as :func:`decoded_frames` says);
    its ``timing_s``: ``open``, ``prepare``, ``vo`` (the frame loop less ``decode_wait``,
    the time it waited for frames), ``vo_cpu`` (the CPU time of the trial's thread over
    the frame loop), ``decode_cpu`` (CPU time of the decoding and of the
    features' per-frame detection, :func:`detecting`, on whichever threads) and
    ``evaluation``. ``decoding`` is called as soon as the frames are decoding, before
    the ground truth is prepared (:func:`run_and_draw`: the imports)."""
    laps = Laps()
    timing = DecodeTiming()
    topics = spec.topics
    if any(e.topic is not None for e in spec.estimates):
        topics = dataclasses.replace(
            topics or TopicOptions(), estimate_topics=estimate_topics(spec.estimates)
        )
    with open_source(spec.path, spec.cfg, topics) as opened:
        ev = spec.cfg.evaluation
        source: FrameSource = opened
        external = load_estimates(spec.estimates, opened)
        if ev.gt_file:
            source = _ExternalGroundTruth(opened, Path(ev.gt_file), ev.gt_body)
        bar = progress(spec.name, len(source)) if progress is not None else None
        laps.lap("open")
        # The features' per-frame half is detected where each frame is decoded.
        tracked = spec.cfg.matching.correspondence is Correspondence.TRACKED
        detect = detecting(spec.cfg.features, tracked)
        with contextlib.closing(decoded_frames(source, spec.cfg.input, timing, detect)) as frames:
            ahead = running(frames)
            first_wait_s = timing.wait_s  # for the first frame, before the VO's clock
            if decoding is not None:
                decoding()
            res = evaluate_trial(spec.name, source, spec.cfg, bar, ahead, external=external)
    t = res.timing_s
    stages = {
        "open": laps.seconds["open"],
        "prepare": t["prepare"],
        "decode_cpu": timing.decode_cpu_s,
        "decode_wait": timing.wait_s,
        "vo": t["frames"] - (timing.wait_s - first_wait_s),
        "vo_cpu": t["vo_cpu"],
        "evaluation": t["evaluation"],
    }
    return dataclasses.replace(res, timing_s=stages, notes=[*spec.notes, *res.notes])


# matplotlib's style (rcParams) is global: trials that share a process (a dask worker's
# threads) draw one at a time.
_DRAWING = threading.Lock()


@dataclass(frozen=True)
class TrialOutput:
    """What a trial hands back to the run: its result and its figures, drawn where it
    ran from the arrays it holds (file name → PNG bytes), so that workers draw in
    parallel and nothing is read back from the files."""

    result: TrialResult
    figures: dict[str, bytes] = field(default_factory=dict)


@contextlib.contextmanager
def _loading_libraries() -> Iterator[None]:
    """No garbage collection while libraries are imported, and their objects kept out of
    every later one (``gc.freeze``). Their hundreds of thousands of functions, classes and
    constants are never garbage, yet the allocations of importing them set off full
    collections that walk them all, holding the GIL (three in a 200-frame run, 0.2-0.3 s
    together)."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()
        gc.freeze()


# What the run writes its tables with (pandas), needed only once every trial has ended:
# imported beside the VO by a trial that runs in the run's own process (0.15 s at the end
# of a run without figures otherwise).
WRITING_MODULES = ("vo_eval.report.tables",)


def _first_imports() -> None:
    """``FIRST_MODULES`` imported (what a trial's results need first: the rotations)."""
    with _loading_libraries():
        for name in FIRST_MODULES:
            importlib.import_module(name)


def _later_imports(figures: bool, writing: bool = False) -> ModuleType | None:
    """``LATER_MODULES`` imported, then (with ``writing``) ``WRITING_MODULES``, then (with
    ``figures``) ``vo_eval.report.figures``, imported and warmed up (``figures.warm_up``)
    and returned."""
    with _loading_libraries():
        for name in LATER_MODULES + (WRITING_MODULES if writing else ()):
            importlib.import_module(name)
        if not figures:
            return None
        from vo_eval.report import figures as plots

        with _DRAWING, plots.figure_style():
            plots.warm_up()
        return plots


def _imports_for_results(figures: bool) -> None:
    """What the run's own process needs for the results its worker processes send, while
    they run: the trial files' rotations (``FIRST_MODULES``), then
    :func:`_later_imports` with ``writing`` (about a second once every trial has ended
    otherwise, on a 10-trial run with ``--jobs 2``)."""
    _first_imports()
    _later_imports(figures, writing=True)


def run_and_draw(
    spec: TrialSpec,
    progress: ProgressFactory | None = None,
    figures: bool = False,
    writing: bool = False,
) -> TrialOutput:
    """:func:`run_trial`, then (with ``figures``) the trial's figures; ``timing_s`` gains
    ``import`` and ``figures``. ``writing``: the trial runs in the process that writes
    the results folder, which then needs ``WRITING_MODULES`` too.

    Once the trial is decoding, the libraries it needs next are imported: the VO's here
    (``FIRST_MODULES``), the evaluation's and matplotlib (warmed up) on a background
    thread while the VO runs (imports need the GIL; the decoding and OpenCV's work in
    the VO do not), one thread after the other, never two at once. ``import`` is how
    long the figures then waited for them. A failure there is raised here.
    """
    loading: list[InBackground[ModuleType | None]] = []

    def decoding() -> None:
        _first_imports()
        later = functools.partial(_later_imports, figures, writing)
        loading.append(InBackground(later, "vo-eval-imports"))

    res = run_trial(spec, progress, decoding)
    if not figures:  # a failed WRITING_MODULES import is the writing's to raise, not the trial's
        return TrialOutput(res)
    laps = Laps()
    # A trial that never decoded (run_trial replaced in a test) imports them here.
    plots = loading[0].result() if loading else _later_imports(figures, writing)
    assert plots is not None
    import pandas as pd  # imported by the plotting thread's figures module: free here

    laps.lap("import")
    rows = pd.DataFrame([m.row.cells() for m in res.every_method])
    with _DRAWING, plots.figure_style():
        drawn = {
            f"{stem}.png": plots.figure_bytes(fig)
            for stem, fig in plots.trial_figures(
                res.name, pd.DataFrame(series_columns(res)), pd.DataFrame(frames_columns(res)),
                rows,
            )
        }
    laps.lap("figures")
    return TrialOutput(dataclasses.replace(res, timing_s={**res.timing_s, **laps.seconds}), drawn)


def run_info(
    specs: Sequence[TrialSpec],
    info: Mapping[str, tuple[dict[str, Any], list[str]]],
    argv: Sequence[str],
    sweep: Mapping[str, list[str]],
) -> dict[str, Any]:
    """``run.json``: provenance a reviewer needs to reproduce every number.

    ``info`` maps a trial that ran to its result's ``(info, notes)``. Nothing here
    depends on the executor, so ``summary.json`` does not either.
    """
    trials = []
    for s in specs:
        entry: dict[str, Any] = {
            "name": s.name,
            "path": str(s.path),
            "config": config_to_dict(s.cfg),
        }
        if s.run_label:
            entry["run_label"] = s.run_label
        if s.estimates:
            entry["estimates"] = [e.as_dict() for e in s.estimates]
        if s.name in info:
            entry.update({"info": info[s.name][0], "notes": info[s.name][1]})
        trials.append(entry)
    doc: dict[str, Any] = {
        "tool": f"vo-eval {__version__}",
        "command": list(argv),
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "opencv": cv2.__version__,
        },
        "config": config_to_dict(specs[0].cfg),
        "trials": trials,
    }
    if sweep:
        doc["sweep"] = {k: list(v) for k, v in sweep.items()}
    return doc


class TrialBugError(RuntimeError):
    """Every trial failed and one of them with an unexpected exception (a bug): raised with
    the worker's traceback in the message, so it is shown like any other bug."""


def run(
    inputs: Sequence[Path],
    out: Path,
    config_paths: Sequence[Path] = (),
    overrides: Sequence[str] = (),
    sensor: Path | None = None,
    force: bool = False,
    jobs: int = 1,
    topics: TopicOptions | None = None,
    progress: ProgressFactory | None = None,
    figures: bool = True,
    argv: Sequence[str] = (),
    dask_scheduler: str | None = None,
    on_trial: TrialCallback | None = None,
    mcap_out: Path | None = None,
    estimates: Sequence[EstimateSpec] = (),
    started: float | None = None,
) -> RunOutcome:
    """Run every trial (and every sweep combination) and write the results folder
    ``out`` (docs/ARCHITECTURE.md).

    Args:
        jobs: worker processes; 1 runs in this process (with ``progress`` bars).
        dask_scheduler: address of a dask.distributed scheduler; overrides ``jobs``.
        on_trial: called in this process as each trial finishes, with its name, its
            failure (None on success), the number finished so far and the total.
        mcap_out: also write the trajectories as an MCAP for Foxglove (replaced only
            with ``force``).
        estimates: ``--estimate`` trajectories evaluated as methods in every trial
            (:func:`plan_trials`).
        started: ``time.perf_counter()`` when the command started (before it imported
            the library), for the ``import`` stage of ``run.json`` ``timing_s``.

    A trial that fails is a ``failed`` row in the summary and an entry of
    ``RunOutcome.failures``; the run fails only when every trial does.
    """
    laps = Laps(started)
    if started is not None:
        laps.lap("import")
    specs = _checked_plan(inputs, out, config_paths, overrides, sensor, topics, estimates,
                          mcap_out, force)  # fmt: skip
    sweep = {k: v for k, v in (split_sweep(o) for o in overrides) if len(v) > 1}
    # No more workers than trials: one trial runs here, with its decode thread.
    executor = make_executor(min(jobs, len(specs)), dask_scheduler)
    fn, specs_sent = _trial_call(executor, specs, progress, figures)
    outcome = RunOutcome(out=Path(out), trials=[s.name for s in specs])
    with ResultsFolder(Path(out), force) as dest:
        tmp = dest.tmp
        laps.lap("plan")
        with executor:
            outcome.executor = executor.description
            # A trial run here imports them itself (run_and_draw's ``writing``).
            loading = None if isinstance(executor, SerialExecutor) else InBackground(
                functools.partial(_imports_for_results, figures), "vo-eval-imports")
            got = _collect(executor.imap(fn, specs_sent), specs, tmp, outcome, on_trial, laps)
        _settle_failures(got, specs, outcome)  # every trial failed: that, not an import
        if loading is not None:
            loading.result()
        doc = run_info(specs, got.info, argv or sys.argv, sweep)
        # pandas is not needed before the trials end (a trial run here imported it beside
        # its VO: WRITING_MODULES).
        from vo_eval.io.summary import write_summary_csv
        from vo_eval.report.tables import write_derived_tables

        write_summary_csv(tmp / "summary.csv", outcome.rows)
        # As the tables would read it back from run.json (sorted keys, lists), less timing_s.
        write_derived_tables(tmp, json.loads(json.dumps(doc, sort_keys=True)))
        laps.lap("writing")
        if figures:
            _write_run_figures(tmp, outcome.rows, laps)
        if mcap_out is not None:
            write_results_mcap(tmp, Path(mcap_out), overwrite=force)
            laps.lap("mcap")
        outcome.timing_s = {**laps.seconds, "total": sum(laps.seconds.values())}
        outcome.trial_timing_s = got.timing
        doc["timing_s"] = {"run": outcome.timing_s, "trials": got.timing}
        atomic_write_text(tmp / "run.json", json.dumps(doc, indent=2, sort_keys=True) + "\n")
        dest.commit()
    return outcome


def _checked_plan(
    inputs: Sequence[Path],
    out: Path,
    config_paths: Sequence[Path],
    overrides: Sequence[str],
    sensor: Path | None,
    topics: TopicOptions | None,
    estimates: Sequence[EstimateSpec],
    mcap_out: Path | None,
    force: bool,
) -> list[TrialSpec]:
    """The trials to run, with everything that can be checked before the first frame:
    the configs, the paths (``--out`` holds no input), the estimate files, ``--mcap-out``."""
    specs = plan_trials(inputs, config_paths, overrides, sensor, topics, estimates)
    check_io(
        run_inputs(inputs, config_paths, sensor, specs),
        [Output("--out", Path(out), folder=True)]
        + ([Output("--mcap-out", Path(mcap_out), parent_must_exist=True, suffix=".mcap")]
           if mcap_out else []),
    )
    # A bad estimate file is refused before any trial runs.
    for est in dict.fromkeys(e for s in specs for e in s.estimates if e.path is not None):
        read_estimate_file(est)
    if mcap_out is not None and Path(mcap_out).exists() and not force:
        raise InputError(f"{mcap_out}: exists; pass --force to replace it")
    return specs


def _trial_call(
    executor: object, specs: list[TrialSpec], progress: ProgressFactory | None, figures: bool
) -> tuple[Callable[[TrialSpec], TrialOutput], list[TrialSpec]]:
    """The function the executor runs for each trial, and the specs it is sent."""
    if isinstance(executor, SerialExecutor):
        fn = functools.partial(run_and_draw, progress=progress, figures=figures, writing=True)
        return fn, specs
    fn = functools.partial(run_and_draw, figures=figures)
    if not isinstance(executor, DaskExecutor):
        return fn, specs
    # Dask workers may have another working directory: send absolute paths.
    return fn, [
        dataclasses.replace(
            s, path=s.path.absolute(),
            estimates=tuple(
                dataclasses.replace(e, path=e.path.absolute()) if e.path else e
                for e in s.estimates
            ),
        )
        for s in specs
    ]  # fmt: skip


@dataclass
class _Collected:
    """What the trials handed back, by trial index (``rows``, ``errors``) or name."""

    rows: list[list[dict[str, Any]]]
    info: dict[str, tuple[dict[str, Any], list[str]]] = field(default_factory=dict)
    timing: dict[str, dict[str, float]] = field(default_factory=dict)
    errors: dict[int, TrialFailure] = field(default_factory=dict)


def _collect(
    results: Iterable[tuple[int, TrialOutput | TrialFailure]],
    specs: list[TrialSpec],
    tmp: Path,
    outcome: RunOutcome,
    on_trial: TrialCallback | None,
    laps: Laps,
) -> _Collected:
    """Each trial's files written as it arrives (a long sweep never holds every result
    at once), its rows, notes and timing kept; a failure becomes a ``failed`` row."""
    got = _Collected(rows=[[] for _ in specs])
    for done, (i, output) in enumerate(results, start=1):
        laps.lap("trials")
        spec = specs[i]
        if isinstance(output, TrialFailure):
            got.errors[i] = output
            got.rows[i] = [failed_row(spec.name, output.message, spec.run_label)]
        else:
            res = output.result
            write_trial(res, tmp / "trials" / spec.name)
            for file_name, data in output.figures.items():
                atomic_write_bytes(tmp / "figures" / file_name, data)
            got.info[spec.name] = (res.info, res.notes)
            got.timing[spec.name] = res.timing_s
            if res.info.get("truncation"):
                outcome.warnings.append((spec.name, str(res.info["truncation"])))
            got.rows[i] = [
                dataclasses.replace(m.row, run_label=spec.run_label).cells()
                for m in res.every_method
            ]
            laps.lap("writing")
        if on_trial is not None:
            on_trial(spec.name, got.errors.get(i), done, len(specs))
    return got


def _settle_failures(got: _Collected, specs: list[TrialSpec], outcome: RunOutcome) -> None:
    """The failures and the rows into ``outcome``; raise when no trial ran.

    Raises:
        TrialBugError: every trial failed and one of them with an unexpected error.
        InputError: every trial failed on its input.
    """
    for i in sorted(got.errors):
        outcome.failures.append((specs[i].name, got.errors[i].message))
        if got.errors[i].traceback:
            outcome.tracebacks.append((specs[i].name, got.errors[i].traceback or ""))
    outcome.rows = [r for trial_rows in got.rows for r in trial_rows]
    if got.info:
        return
    if outcome.tracebacks:
        name, text = outcome.tracebacks[0]
        raise TrialBugError(f"trial {name} failed with an unexpected error:\n{text}")
    name, message = outcome.failures[0]
    raise InputError(
        message if len(specs) == 1 else f"every trial failed; first: {name}: {message}"
    )


def _write_run_figures(tmp: Path, rows: list[dict[str, Any]], laps: Laps) -> None:
    """The run's figures (those over every trial), from its summary rows."""
    import pandas as pd

    from vo_eval.report import figures as plots

    laps.lap("import")
    with plots.figure_style():
        for stem, fig in plots.run_figures(pd.DataFrame(rows)):
            plots.save_figure(fig, tmp / "figures" / f"{stem}.png", "png")
    laps.lap("figures")


def timing_lines(outcome: RunOutcome) -> list[str]:
    """``run --timing``: the run's stages, then each trial's (wall s; ``decode_cpu`` is
    CPU s on the decode threads, ``decode_wait`` the part of it the VO waited for,
    ``vo_cpu`` CPU s of the trial's thread over its frames)."""

    def stages(timing: Mapping[str, float]) -> str:
        return ", ".join(f"{k} {v:.2f}" for k, v in timing.items())

    lines = [f"timing (s): {stages(outcome.timing_s)}"]
    lines += [f"  trial {name}: {stages(t)}" for name, t in outcome.trial_timing_s.items()]
    return lines


def run_inputs(
    inputs: Sequence[Path],
    config_paths: Sequence[Path],
    sensor: Path | None,
    specs: Sequence[TrialSpec],
) -> list[tuple[str, Path]]:
    """Everything a run reads, as ``(role, path)`` for :func:`vo_eval.paths.check_io`:
    the inputs as given (manifests, folders of trials), the config and sensor files, and
    each trial's own (its folder or log, manifest configs, ``evaluation.gt_file``)."""
    found: dict[Path, str] = {Path(p): "INPUT" for p in inputs}
    found.update((Path(p), "--config") for p in config_paths if Path(p) not in found)
    if sensor is not None:
        found.setdefault(Path(sensor), "--sensor")
    for s in specs:
        for p in s.reads:
            found.setdefault(p, f"read by trial {s.name}")
    return [(role, path) for path, role in found.items()]
