"""``vo-eval run``: trials in, a complete results folder out (or nothing at all).

The folder is built next to ``--out`` under a hidden temporary name and moved into
place only when every file is written, so a run killed half-way leaves no summary
that looks complete and never touches an earlier result. An existing non-empty
``--out`` is replaced only with ``force``.
"""

from __future__ import annotations

import json
import os
import platform
import shutil
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from vo_eval import __version__
from vo_eval.config import Config, config_to_dict, load_config
from vo_eval.errors import InputError, VoEvalError
from vo_eval.io.results import write_trial
from vo_eval.io.source import discover_trials, open_source
from vo_eval.report._files import atomic_write_text
from vo_eval.report.tables import write_derived_tables, write_summary_csv
from vo_eval.runner import TrialResult, evaluate_trial

ProgressFactory = Callable[[str, int], Callable[[int], None]]


@dataclass(frozen=True)
class TrialSpec:
    """One trial to run: where it is, what it is called, and its resolved config."""

    name: str
    path: Path
    cfg: Config
    topics: Any = None


@dataclass
class RunOutcome:
    """What a run produced."""

    out: Path
    rows: list[dict[str, Any]] = field(default_factory=list)
    failures: list[tuple[str, str]] = field(default_factory=list)
    trials: list[str] = field(default_factory=list)


def plan_trials(
    inputs: Sequence[Path],
    config_paths: Sequence[Path] = (),
    overrides: Sequence[str] = (),
    sensor: Path | None = None,
    topics: Any = None,
) -> list[TrialSpec]:
    """Discover the trials and resolve each one's config (a trial folder's own
    ``vo-eval.toml`` sits below ``--config``, ``--sensor`` and ``--set``)."""
    specs: list[TrialSpec] = []
    seen: dict[str, int] = {}
    for inp in inputs:
        for path in discover_trials(Path(inp)):
            base = path.stem if path.is_file() else path.name
            seen[base] = seen.get(base, 0) + 1
            name = base if seen[base] == 1 else f"{base}_{seen[base]}"
            cfg = load_config(
                config_paths,
                overrides,
                dataset_dir=path if path.is_dir() else None,
                sensor=sensor,
            )
            specs.append(TrialSpec(name=name, path=path, cfg=cfg, topics=topics))
    if not specs:
        raise InputError("no trials given")
    return specs


def run_trial(spec: TrialSpec, progress: ProgressFactory | None = None) -> TrialResult:
    """Open, run and evaluate one trial."""
    with open_source(spec.path, spec.cfg, spec.topics) as source:
        bar = progress(spec.name, len(source)) if progress is not None else None
        return evaluate_trial(spec.name, source, spec.cfg, bar)


def _trial_in_worker(spec: TrialSpec) -> TrialResult | str:
    try:
        return run_trial(spec)
    except VoEvalError as exc:
        return " ".join(str(exc).split())


def prepare_out(out: Path, force: bool) -> Path:
    """Check ``out`` may be written and return the temporary folder to build it in."""
    if out.exists():
        if not out.is_dir():
            raise InputError(f"{out}: exists and is not a folder")
        if any(out.iterdir()) and not force:
            raise InputError(f"{out}: results folder exists and is not empty; pass --force to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.parent / f".{out.name}.partial-{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    return tmp


def commit_out(tmp: Path, out: Path) -> None:
    """Move the finished folder into place, replacing an old one only now."""
    old = out.parent / f".{out.name}.old-{os.getpid()}"
    if out.exists():
        os.replace(out, old)
    os.replace(tmp, out)
    if old.exists():
        shutil.rmtree(old, ignore_errors=True)


def run_info(specs: Sequence[TrialSpec], results: Sequence[TrialResult], argv: Sequence[str]) -> dict[str, Any]:
    """``run.json``: provenance a reviewer needs to reproduce every number."""
    by_name = {r.name: r for r in results}
    trials = []
    for s in specs:
        entry: dict[str, Any] = {"name": s.name, "path": str(s.path), "config": config_to_dict(s.cfg)}
        if s.name in by_name:
            r = by_name[s.name]
            entry.update({"info": r.info, "notes": r.notes})
        trials.append(entry)
    first = specs[0].cfg
    return {
        "tool": f"vo-eval {__version__}",
        "command": list(argv),
        "versions": {
            "python": platform.python_version(),
            "numpy": np.__version__,
            "opencv": cv2.__version__,
        },
        "config": config_to_dict(first),
        "trials": trials,
    }


def run(
    inputs: Sequence[Path],
    out: Path,
    config_paths: Sequence[Path] = (),
    overrides: Sequence[str] = (),
    sensor: Path | None = None,
    force: bool = False,
    jobs: int = 1,
    topics: Any = None,
    progress: ProgressFactory | None = None,
    figures: bool = True,
    argv: Sequence[str] = (),
) -> RunOutcome:
    """Run every trial and write the results folder ``out`` (docs/ARCHITECTURE.md)."""
    specs = plan_trials(inputs, config_paths, overrides, sensor, topics)
    tmp = prepare_out(Path(out), force)
    outcome = RunOutcome(out=Path(out), trials=[s.name for s in specs])
    try:
        results: list[TrialResult] = []
        if jobs > 1 and len(specs) > 1:
            with ProcessPoolExecutor(max_workers=jobs) as pool:
                got = list(pool.map(_trial_in_worker, specs))
        else:
            got = []
            for spec in specs:
                try:
                    got.append(run_trial(spec, progress))
                except VoEvalError as exc:
                    got.append(" ".join(str(exc).split()))
        for spec, res in zip(specs, got, strict=True):
            if isinstance(res, str):
                outcome.failures.append((spec.name, res))
                outcome.rows.append({"trial": spec.name, "method": "failed", "notes": f"error: {res}"})
                continue
            results.append(res)
            write_trial(res, tmp / "trials" / spec.name)
            outcome.rows.extend(m.row for m in res.methods)
        if not results:
            name, message = outcome.failures[0]
            raise InputError(message if len(specs) == 1 else f"every trial failed; first: {name}: {message}")
        atomic_write_text(
            tmp / "run.json",
            json.dumps(run_info(specs, results, argv or sys.argv), indent=2, sort_keys=True) + "\n",
        )
        write_summary_csv(tmp / "summary.csv", outcome.rows)
        write_derived_tables(tmp)
        if figures:
            from vo_eval.report.figures import write_figures

            write_figures(tmp)
        commit_out(tmp, Path(out))
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    return outcome

