"""Golden outputs: ``vo-eval run`` on a cut of the shipped sample and a tiny simulated
trial writes the same ``summary.csv``, ``frames.csv`` and ``series.csv`` as recorded in
``tests/golden/``.

A refactoring must leave every number where it was; this test says so for the whole
path (reader → VO → evaluation → writers). Strings, integers, booleans and empty cells
must match exactly; floats to 1e-9 relative (1e-12 absolute near zero), not bitwise,
since OpenCV's SIMD code paths differ between builds and CPUs in the last bits.

The expectations are outputs of the code itself, so they say nothing about correctness
(the equation tests do that); they only pin what the tool writes. When a change is
*meant* to move a number, re-record them on purpose and review the diff:

    .venv/bin/python tests/test_golden_outputs.py --record
"""

from __future__ import annotations

import csv
import math
import shutil
import sys
from pathlib import Path

import pytest
from conftest import cut_sample, simulated_trial

GOLDEN = Path(__file__).resolve().parent / "golden"
SAMPLE_FRAMES = 15
# A circle at 320 × 240 px (distance and heading both evaluated), 30 frames.
SIM_TRIAL = {
    "simulation": {"name": "golden", "seed": 7, "lead_in_s": 0.1, "max_frames": 30},
    "trajectory": {"kind": "oval", "oval_straight_m": 0.0, "length_m": 2.0, "speed_m_s": 0.3},
    "camera": {"width_px": 320, "height_px": 240, "fx": 295.0, "fy": 291.0, "cx": 160.2,
               "cy": 118.7},
}
# The same trial again with depth cut at 1 m: some frames fall back to the prior, so
# the fallback notes and the unclaimed within-bound flags are pinned too.
MANIFEST = """\
[[trial]]
path = "sample"

[[trial]]
path = "sim"

[[trial]]
path = "sim"
name = "sim_fallback"
set = ["sensor.depth_max_m=1.0"]
"""
FILES = ("summary.csv", "frames.csv", "series.csv")


def produce(root: Path) -> Path:
    """Build the inputs under ``root`` and run them; the results folder."""
    from vo_eval.app.run import run
    cut_sample(root / "sample", SAMPLE_FRAMES)
    simulated_trial(root / "sim", SIM_TRIAL, "golden")
    (root / "trials.toml").write_text(MANIFEST)
    out = root / "results"
    run([root / "trials.toml"], out, figures=False, argv=["golden"])
    return out


def golden_files(results: Path) -> dict[str, Path]:
    """``golden name → file in results``: summary.csv, then <trial>.frames.csv etc."""
    found = {"summary.csv": results / "summary.csv"}
    for trial in sorted(p.name for p in (results / "trials").iterdir()):
        for name in FILES[1:]:
            found[f"{trial}.{name}"] = results / "trials" / trial / name
    return found


def _rows(path: Path) -> list[list[str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.reader(fh))


def _number(text: str) -> float | None:
    try:
        return float(text)
    except ValueError:
        return None


def cell_differs(want: str, got: str) -> bool:
    """Whether two cells differ beyond the test's tolerance (module docstring)."""
    if want == got:
        return False
    a, b = _number(want), _number(got)
    is_float = "." in want or "e" in want.lower()
    if a is None or b is None or not is_float or not math.isfinite(a):
        return True  # strings, integers, booleans, empty cells: exactly
    return not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def differences(want_path: Path, got_path: Path, limit: int = 5) -> list[str]:
    """Up to ``limit`` differences between two CSV files, naming line and column."""
    want, got = _rows(want_path), _rows(got_path)
    if want[:1] != got[:1]:
        return [f"header: {want[:1]} != {got[:1]}"]
    if len(want) != len(got):
        return [f"{len(got) - 1} rows, expected {len(want) - 1}"]
    header = want[0]
    out = []
    for i, (w, g) in enumerate(zip(want[1:], got[1:], strict=True), start=2):
        for col, a, b in zip(header, w, g, strict=True):
            if cell_differs(a, b):
                out.append(f"line {i}, {col}: {b!r}, expected {a!r}")
    return out[:limit]


@pytest.fixture(scope="module")
def results(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return produce(tmp_path_factory.mktemp("golden"))


def test_the_tolerance_is_what_the_docstring_says() -> None:
    assert not cell_differs("1.0000000001", "1.0")  # 1e-10 relative
    assert cell_differs("1.00000001", "1.0")  # 1e-8
    assert cell_differs("15", "16") and cell_differs("true", "false")
    assert cell_differs("", "0.0") and cell_differs("unweighted", "error_weighted")


def test_outputs_match_the_recorded_ones(results: Path) -> None:
    produced = golden_files(results)
    recorded = sorted(p.name for p in GOLDEN.glob("*.csv"))
    assert sorted(produced) == recorded, "trials or files changed: re-record on purpose"
    problems = {
        name: found
        for name, path in produced.items()
        if (found := differences(GOLDEN / name, path))
    }
    assert problems == {}, "outputs moved (module docstring says how to re-record)"


def record() -> None:
    """Write the golden files afresh from this checkout."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        results = produce(Path(tmp))
        for old in GOLDEN.glob("*.csv"):
            old.unlink()
        GOLDEN.mkdir(exist_ok=True)
        for name, path in golden_files(results).items():
            shutil.copyfile(path, GOLDEN / name)
            print(f"recorded {GOLDEN / name} ({path.stat().st_size} bytes)")


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit(f"usage: {sys.argv[0]} --record")
    record()
