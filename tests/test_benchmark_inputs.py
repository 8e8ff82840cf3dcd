"""The synthetic inputs the benchmarks build are ones ``vo-eval run`` accepts: a
tightened check of the inputs once made ``benchmarks/memory.py`` fail at its first
trial (a folder listing one image for two frames is refused)."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[1]


def _benchmark(name: str) -> ModuleType:
    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


def test_memory_benchmarks_synthetic_trial_runs(tmp_path: Path) -> None:
    memory = _benchmark("memory")
    trial = memory.synthetic_trial(tmp_path / "t", 40, 64, 48)
    got = memory.measure(trial, tmp_path / "r", [])
    assert got["peak_rss_mb"] > 0
    summary = json.loads((tmp_path / "r" / "summary.json").read_text())
    assert summary, "no rows"
    frames = (tmp_path / "r" / "trials" / "t" / "frames.csv").read_text().splitlines()
    assert len(frames) == 1 + 40
