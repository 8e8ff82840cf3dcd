"""Shared fixtures: the shipped sample, the real recordings in ../shared, tiny TUM folders."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "datasets" / "tum_fr1_xyz_60"
SHARED = ROOT.parent / "shared" / "datasets"


def shared_dataset(name: str) -> Path:
    """A real recording from ../shared/datasets.

    A developer's fresh clone may lack ../shared and the test skips; CI sets
    VO_EVAL_REQUIRE_SHARED=1, which turns that skip into a failure.
    """
    path = SHARED / name
    if not path.is_dir():
        if os.environ.get("VO_EVAL_REQUIRE_SHARED") == "1":
            pytest.fail(f"{path} is required (VO_EVAL_REQUIRE_SHARED=1) but missing")
        pytest.skip(f"{path} not present")
    return path


def cut_sample(dst: Path, frames: int) -> Path:
    """A TUM folder at ``dst`` with the first ``frames`` colour frames of the shipped sample
    (their depth frames, ground truth, accelerometer and vo-eval.toml)."""
    dst.mkdir(parents=True)
    lines = (SAMPLE / "rgb.txt").read_text().splitlines()
    rgb = [ln for ln in lines if not ln.startswith("#")][:frames]
    t_last = float(rgb[-1].split()[0])
    depth = [
        ln
        for ln in (SAMPLE / "depth.txt").read_text().splitlines()
        if not ln.startswith("#") and float(ln.split()[0]) <= t_last + 0.02
    ]
    (dst / "rgb").mkdir()
    (dst / "depth").mkdir()
    for line in rgb + depth:
        rel = line.split()[1]
        shutil.copy(SAMPLE / rel, dst / rel)
    (dst / "rgb.txt").write_text("\n".join(rgb) + "\n")
    (dst / "depth.txt").write_text("\n".join(depth) + "\n")
    for name in ("groundtruth.txt", "accelerometer.txt", "vo-eval.toml"):
        shutil.copy(SAMPLE / name, dst / name)
    return dst


def simulated_trial(dst: Path, table: dict[str, object], origin: str = "test") -> Path:
    """A trial simulated at ``dst`` from a config ``table`` (``[simulation]``, ...); the
    simulator is imported here, so test modules that need it only here stay light."""
    from vo_eval.sim.config import sim_config_from_table
    from vo_eval.sim.simulate import simulate

    simulate(sim_config_from_table(table, origin), dst)
    return dst


@pytest.fixture
def sample_copy(tmp_path: Path) -> Path:
    """A writable copy of the first 12 frames of the shipped sample."""
    return cut_sample(tmp_path / "sample", 12)
