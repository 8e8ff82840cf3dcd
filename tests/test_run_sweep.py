"""Sweeps: ``--set key=v1,v2`` expands into labelled runs in one summary."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
from test_run_parallel import invoke

from vo_eval.app.plan import plan_trials, split_sweep, sweep_combinations
from vo_eval.errors import ConfigError


def test_no_sweep_is_one_unlabelled_combination() -> None:
    assert sweep_combinations(["matching.k_b=1.4", "x.y=[0,1]"]) == [
        ("", ("matching.k_b=1.4", "x.y=[0,1]"))
    ]


def test_cartesian_product_first_key_slowest() -> None:
    combos = sweep_combinations(["a.b=1,2", "c.d=x", "e.f=p,q"])
    assert [label for label, _ in combos] == [
        "a.b=1,e.f=p", "a.b=1,e.f=q", "a.b=2,e.f=p", "a.b=2,e.f=q",
    ]
    assert combos[1][1] == ("a.b=1", "c.d=x", "e.f=q")


@pytest.mark.parametrize(
    ("text", "values"),
    [
        ("k.v=[0,0.1,0]", ["[0,0.1,0]"]),
        ("k.v=[0,1],[1,0]", ["[0,1]", "[1,0]"]),
        ('k.v="a,b",c', ['"a,b"', "c"]),
        ("k.v={x = 1, y = 2}", ["{x = 1, y = 2}"]),
        ("k.v= 1.0 , 2.0", ["1.0", "2.0"]),
    ],
)
def test_commas_inside_toml_values_do_not_split(text: str, values: list[str]) -> None:
    assert split_sweep(text) == ("k.v", values)


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        (["k.v=1,"], "empty value in a sweep"),
        (["k.v=1,1"], "a sweep value repeats"),
        (["k.v=1,2", "k.v=3"], "a swept key is given more than once"),
        (["=1,2"], "expected section.key=value"),
    ],
)
def test_bad_sweeps_are_config_errors(overrides: list[str], fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        sweep_combinations(overrides)


def test_sweep_writes_labelled_rows_and_folders(sample_copy: Path, tmp_path: Path) -> None:
    out = tmp_path / "sweep"
    code, _, stderr = invoke(
        "run", sample_copy, "--out", out, "--no-figures",
        "--set", "matching.k_b=1.0,2.0", "--prior", "zero", "--set", "prior.seed=3",
    )
    assert code == 0, stderr
    with open(out / "summary.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [(r["trial"], r["run_label"]) for r in rows[::3]] == [
        ("sample@matching.k_b=1.0", "matching.k_b=1.0"),
        ("sample@matching.k_b=2.0", "matching.k_b=2.0"),
    ]
    assert {r["prior"] for r in rows} == {"zero"}
    assert sorted(p.name for p in (out / "trials").iterdir()) == [
        "sample@matching.k_b=1.0", "sample@matching.k_b=2.0",
    ]
    run = json.loads((out / "run.json").read_text())
    assert run["sweep"] == {"matching.k_b": ["1.0", "2.0"]}
    assert [t["config"]["matching"]["k_b"] for t in run["trials"]] == [1.0, 2.0]
    # A wider box admits more matches: the sweep really changed the config.
    assert rows[0]["mean_matches"] != rows[3]["mean_matches"]


def test_summary_notes_give_each_sweep_values_config(sample_copy: Path, tmp_path: Path) -> None:
    """The notes of summary.md come from each trial's config, not the first one's, and
    `report` rewrites them the same from run.json (issue 14 item 7)."""
    out = tmp_path / "sweep"
    code, _, stderr = invoke(
        "run", sample_copy, "--out", out, "--no-figures", "--set", "features.undistort=true,false",
    )
    assert code == 0, stderr
    md = (out / "summary.md").read_text()
    notes = md[md.index("## Notes") :].splitlines()
    detector = "- Feature detector: gftt;"
    assert f"{detector} feature coordinates undistorted (features.undistort=true)." in notes
    assert f"{detector} no undistortion (features.undistort=false)." in notes
    assert "- Motion prior: constant_velocity." in notes  # shared by both: once, unlabelled
    # The handheld sample is not planar: each trial's warning reaches the notes, with the
    # extent its trial measured.
    for value in ("true", "false"):
        warning = f"- Warning: trial sample@features.undistort={value} is not planar: "
        assert sum(n.startswith(warning) and "out-of-plane range" in n for n in notes) == 1
    code, _, stderr = invoke("report", out, "--no-figures", "--quiet")
    assert code == 0, stderr
    assert (out / "summary.md").read_text() == md


def test_a_bad_value_in_a_sweep_fails_before_anything_runs(
    sample_copy: Path, tmp_path: Path
) -> None:
    code, _, stderr = invoke(
        "run", sample_copy, "--out", tmp_path / "o", "--set", "matching.k_b=1.0,-1"
    )
    assert code == 2 and "--set matching.k_b=-1: matching.k_b must be > 0" in stderr
    assert not (tmp_path / "o").exists()


def test_a_huge_sweep_is_checked_value_by_value_before_any_combination_is_built(
    sample_copy: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A 40 000-combination sweep whose very last value is bad is refused having validated
    400 values, not 40 000 configs (it took 159 s before); a good one builds each
    combination once, from files read once."""
    import vo_eval.app.plan as app_run
    import vo_eval.config as config

    built: list[int] = []
    reads: list[Path] = []
    build, read = app_run.config_from_tables, config.read_toml
    monkeypatch.setattr(
        app_run, "config_from_tables", lambda *a, **k: built.append(1) or build(*a, **k)
    )
    monkeypatch.setattr(config, "read_toml", lambda p: reads.append(p) or read(p))
    k_b = ",".join(f"{1 + i / 1000:.3f}" for i in range(199)) + ",-1"
    features = ",".join(str(100 + i) for i in range(200))
    sweep = [f"matching.k_b={k_b}", f"features.max_features={features}"]
    with pytest.raises(ConfigError, match=r"--set matching\.k_b=-1: matching\.k_b must be > 0"):
        plan_trials([sample_copy], (), sweep)
    assert built == [] and len(reads) == 1  # the trial's vo-eval.toml, once
    reads.clear()
    specs = plan_trials(
        [sample_copy], (), [f"matching.k_b={k_b[:-3]}", "features.max_features=1,2"]
    )
    assert len(specs) == len(built) == 199 * 2 and len(reads) == 1
    assert {s.cfg.matching.k_b for s in specs} == {float(f"{1 + i / 1000:.3f}") for i in range(199)}


def test_a_setting_the_others_leave_without_effect_is_noted_not_silent(
    sample_copy: Path,
) -> None:
    """Recentring is for re-detection: set with tracked correspondences it changes
    nothing, and each such trial says so (in a sweep too); with re-detection, or left at
    0, no note."""
    sweep = ["matching.prior_recentre_steps=0,3", "matching.correspondence=tracked,redetect"]
    specs = {s.run_label: s for s in plan_trials([sample_copy], (), sweep)}
    noted = {label for label, s in specs.items()
             if any("changes nothing with tracked correspondences" in n for n in s.notes)}
    assert noted == {"matching.prior_recentre_steps=3,matching.correspondence=tracked"}
