"""`vo-eval run` as a user runs it: the shipped sample, the real recordings, bad input."""

from __future__ import annotations

import csv
import hashlib
import math
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import SAMPLE, shared_dataset
from vo_eval.cli import main

from vo_eval.schema import REQUIRED_COLUMNS


def _invoke(*args: str | Path) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, [str(a) for a in args])
    if result.exception and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.stdout, result.stderr


def _rows(out: Path) -> list[dict[str, str]]:
    with open(out / "summary.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def _frames(out: Path, trial: str) -> list[dict[str, str]]:
    with open(out / "trials" / trial / "frames.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def test_shipped_sample_end_to_end(tmp_path: Path) -> None:
    out = tmp_path / "res"
    code, stdout, stderr = _invoke("run", SAMPLE, "--out", out, "--no-figures")
    assert code == 0, stderr
    rows = _rows(out)
    assert [r["method"] for r in rows] == ["unweighted", "error_weighted", "inverse_variance"]
    assert list(rows[0])[: len(REQUIRED_COLUMNS)] == list(REQUIRED_COLUMNS)
    for r in rows:
        assert r["prior"] == "constant_velocity"
        assert r["planar_warning"] == "true"  # handheld: the table says so
        assert float(r["gt_distance_m"]) > 0.3
        assert r["distance_error_pct"] != "" and r["ate_rmse_m"] != ""
        # TUM's mocap: ~0.1 mm (a handheld camera's tremor adds to the yaw); its noise
        # path is ~1 % of the distance, far from the noise check.
        assert 2e-5 < float(r["gt_position_sigma_m"]) < 5e-4
        assert 0.0 < float(r["gt_distance_noise_m"]) < 0.02 * float(r["gt_distance_m"])
        assert 0.0 < float(r["gt_heading_noise_rad"]) < 0.1 * float(r["gt_heading_rad"])
        # Handheld, back and forth: the only note is the reversing ground truth's.
        assert r["notes"].startswith("the ground truth moves backward over ")
        assert ";" not in r["notes"]
    # The bounds accumulate (E26/E27) the per-frame bounds frames.csv lists, over the steps
    # into the second to the last evaluated frame (frames with a blank bound left out).
    frames = _frames(out, "tum_fr1_xyz_60")
    evaluated = [i for i, f in enumerate(frames) if f["evaluated"] == "true"]
    span = frames[evaluated[0] + 1 : evaluated[-1] + 1]
    assert len(span) >= 50
    for r in rows:
        for column, per_frame, total in (
            ("distance_bound_pct", "dL_m", "gt_distance_m"),
            ("heading_bound_pct", "dtheta12_rad", "gt_heading_rad"),
        ):
            values = [f[f"{per_frame}_{r['method']}"] for f in span]
            rss = math.sqrt(sum(float(v) ** 2 for v in values if v and math.isfinite(float(v))))
            assert float(r[column]) == pytest.approx(100 * rss / float(r[total]), rel=1e-12)
    trial = out / "trials" / "tum_fr1_xyz_60"
    for name in (
        "frames.csv",
        "series.csv",
        "traj_unweighted.txt",
        "traj_error_weighted.txt",
        "traj_inverse_variance.txt",
        "groundtruth_planar.txt",
    ):
        assert (trial / name).stat().st_size > 0
    for name in ("summary.md", "summary.json", "run.json"):
        assert (out / name).stat().st_size > 0
    assert "tum_fr1_xyz_60" in stdout and "error_weighted" in stdout
    assert "levelled from the accelerometer" in (out / "run.json").read_text()


_REAL_RUNS: dict[str, Path] = {}


def _real_run(name: str, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """`vo-eval run` on a real recording with configs/tum_fr1.toml, once per module."""
    if name not in _REAL_RUNS:
        data = shared_dataset(name)
        root = Path(__file__).resolve().parents[1]
        out = tmp_path_factory.mktemp("real") / name
        code, _, stderr = _invoke(
            "run", data, "--config", root / "configs" / "tum_fr1.toml", "--out", out,
            "--no-figures",
        )  # fmt: skip
        assert code == 0, stderr
        _REAL_RUNS[name] = out
    return _REAL_RUNS[name]


@pytest.mark.parametrize("name", ["tum_fr1_xyz", "tum_fr1_rpy"])
def test_real_recordings_complete_match_and_are_flagged(
    tmp_path_factory: pytest.TempPathFactory, name: str
) -> None:
    out = _real_run(name, tmp_path_factory)
    frames = _frames(out, name)[1:]
    with_match = sum(int(f["n_matches"]) >= 1 for f in frames)
    assert with_match >= 0.9 * len(frames)
    assert all(r["planar_warning"] == "true" for r in _rows(out))


def test_same_input_gives_byte_identical_results(sample_copy: Path, tmp_path: Path) -> None:
    digests = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        assert _invoke("run", sample_copy, "--out", out, "--no-figures")[0] == 0
        digests.append(hashlib.sha256((out / "summary.csv").read_bytes()).hexdigest())
    assert digests[0] == digests[1]


def test_stamps_agree_exactly_in_frames_series_and_mcap(sample_copy: Path, tmp_path: Path) -> None:
    """TUM's epoch stamps (≈1.3e18 ns) are not representable in float64 (spacing 256 ns):
    frames.csv, series.csv and --mcap-out must carry the same int64 ns (issue 11)."""
    from mcap.reader import make_reader

    out, bag = tmp_path / "res", tmp_path / "vo.mcap"
    assert _invoke("run", sample_copy, "--out", out, "--no-figures", "--mcap-out", bag)[0] == 0
    trial = sample_copy.name
    # The frame stamps as rgb.txt has them (µs), converted to ns without floating point.
    rgb = [ln.split()[0] for ln in (sample_copy / "rgb.txt").read_text().splitlines()
           if not ln.startswith("#")]
    expected = [int(s.replace(".", "")) * 1000 for s in rgb]  # six decimals in TUM files
    assert all(len(s.split(".")[1]) == 6 for s in rgb) and expected[0] > 1.3e18
    assert any(e != int(float(e)) for e in expected)  # float64 would move these
    frames = [int(r["stamp_ns"]) for r in _frames(out, trial)]
    assert len(frames) >= 10 and set(frames) <= set(expected)  # colour frames with depth
    with open(out / "trials" / trial / "series.csv", newline="") as fh:
        series_rows = list(csv.DictReader(fh))
    evaluated = [f for f, r in zip(frames, _frames(out, trial), strict=True)
                 if r["evaluated"] == "true"]
    assert [int(r["stamp_ns"]) for r in series_rows] == evaluated
    with open(bag, "rb") as fh:
        logged = {(c.topic, m.log_time) for _, c, m in make_reader(fh).iter_messages()}
    for method in ("groundtruth", "unweighted", "error_weighted", "inverse_variance"):
        topic = f"/vo_eval/{trial}_{method}/pose"
        assert sorted(t for name, t in logged if name == topic) == evaluated


def test_existing_results_are_not_overwritten_without_force(
    sample_copy: Path, tmp_path: Path
) -> None:
    out = tmp_path / "res"
    out.mkdir()
    (out / "mine.txt").write_text("keep me")
    code, _, stderr = _invoke("run", sample_copy, "--out", out, "--no-figures")
    assert code == 2 and "pass --force" in stderr
    assert (out / "mine.txt").read_text() == "keep me"
    assert _invoke("run", sample_copy, "--out", out, "--no-figures", "--force")[0] == 0
    assert (out / "summary.csv").exists() and not (out / "mine.txt").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".res.")]


def _break_missing_image(d: Path) -> str:
    (d / "rgb" / "1305031102.211214.png").unlink()
    return "1305031102.211214.png"


def _break_corrupt_png(d: Path) -> str:
    p = d / "depth" / "1305031102.226738.png"
    p.write_bytes(p.read_bytes()[:100])
    return "1305031102.226738.png: corrupt"


def _break_empty_groundtruth(d: Path) -> str:
    (d / "groundtruth.txt").write_text("")
    return "groundtruth.txt: no poses"


def _break_no_overlap(d: Path) -> str:
    (d / "groundtruth.txt").write_text("100.0 0 0 0 0 0 0 1\n100.01 0 0 0 0 0 0 1\n")
    return "overlaps only 0"


def _break_missing_depth_list(d: Path) -> str:
    (d / "depth.txt").unlink()
    return "depth.txt: file not found"


@pytest.mark.parametrize(
    "breaker",
    [
        _break_missing_image,
        _break_corrupt_png,
        _break_empty_groundtruth,
        _break_no_overlap,
        _break_missing_depth_list,
    ],
)
def test_bad_input_is_one_line_and_nonzero(sample_copy: Path, tmp_path: Path, breaker) -> None:  # type: ignore[no-untyped-def]
    fragment = breaker(sample_copy)
    out = tmp_path / "res"
    code, _, stderr = _invoke("run", sample_copy, "--out", out, "--no-figures")
    assert code == 2
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("vo-eval: error:"), stderr
    assert fragment in lines[0]
    assert "Traceback" not in stderr
    assert not out.exists()  # nothing half-written presented as a result


def test_missing_folder(tmp_path: Path) -> None:
    code, _, stderr = _invoke("run", tmp_path / "nope", "--out", tmp_path / "o")
    assert code == 2 and "nope: no such file or folder" in stderr


def test_bad_config_value_names_the_key(sample_copy: Path, tmp_path: Path) -> None:
    code, _, stderr = _invoke(
        "run", sample_copy, "--out", tmp_path / "o", "--set", "matching.k_b=-2"
    )
    assert code == 2 and "matching.k_b must be > 0" in stderr


def test_heading_sign_matches_ground_truth_on_real_rotation(
    tmp_path_factory: pytest.TempPathFactory,
) -> None:
    """fr1_rpy turns the camera about all axes; its yaw about the vertical must come out
    with the ground truth's sign, frame by frame (SPEC: pin the sign on real data)."""
    import numpy as np
    import pandas as pd

    out = _real_run("tum_fr1_rpy", tmp_path_factory)
    s = pd.read_csv(out / "trials" / "tum_fr1_rpy" / "series.csv")
    gt = np.diff(s["Theta_gt_rad"].to_numpy())
    vo = np.diff(s["Theta_vo_rad_error_weighted"].to_numpy())
    assert np.abs(gt).sum() > 2.0  # the trial really turns (about 4 rad in total)
    assert np.corrcoef(gt, vo)[0, 1] > 0.9
    assert 0.7 < float(np.sum(gt * vo) / np.sum(gt * gt)) < 1.3


def test_ground_truth_from_a_mocap_csv_gives_the_same_result(
    sample_copy: Path, tmp_path: Path
) -> None:
    gt_txt = sample_copy / "groundtruth.txt"
    rows = [ln.split() for ln in gt_txt.read_text().splitlines() if not ln.startswith("#")]
    csv_path = tmp_path / "mocap.csv"
    csv_path.write_text("time,x,y,z,qx,qy,qz,qw\n" + "".join(",".join(r) + "\n" for r in rows))
    assert _invoke("run", sample_copy, "--out", tmp_path / "a", "--no-figures")[0] == 0
    gt_txt.unlink()  # the folder's own ground truth is gone: only the CSV can serve
    code, _, stderr = _invoke(
        "run", sample_copy, "--out", tmp_path / "b", "--no-figures", "--gt-file", csv_path
    )
    assert code == 0, stderr
    a, b = _rows(tmp_path / "a"), _rows(tmp_path / "b")
    assert [r["distance_error_pct"] for r in a] == [r["distance_error_pct"] for r in b]
    assert [r["ate_rmse_m"] for r in a] == [r["ate_rmse_m"] for r in b]
    code, _, stderr = _invoke(
        "run", sample_copy, "--out", tmp_path / "c", "--gt-file", tmp_path / "none.csv"
    )
    assert code == 2 and "none.csv: no such file or folder" in stderr
    # The frames' stamps reach the estimates' check through the --gt-file wrapper too: an
    # estimate that meets the ground truth only before the first frame is refused at once.
    early = tmp_path / "early.txt"
    early.write_text("".join(" ".join(r) + "\n" for r in rows[:5]))
    code, _, stderr = _invoke("run", sample_copy, "--out", tmp_path / "d", "--no-figures",
                              "--gt-file", csv_path, "--estimate", f"e={early}")  # fmt: skip
    assert code == 2 and "outside the frames' with ground truth" in stderr, stderr


@pytest.mark.parametrize("spelling", ["x/..", "."])
def test_trials_are_named_from_where_the_path_leads(
    sample_copy: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, spelling: str
) -> None:
    """`sample/rgb/..` and `.` inside the folder are the trial `sample`, with its files and
    figures under trials/sample/ (they were named `..` and `` before)."""
    monkeypatch.chdir(sample_copy / "rgb" if spelling == "x/.." else sample_copy)
    arg = "../rgb/.." if spelling == "x/.." else "."
    code, _, stderr = _invoke("run", arg, "--out", tmp_path / "R")
    assert code == 0, stderr
    assert {r["trial"] for r in _rows(tmp_path / "R")} == {"sample"}
    assert sorted(p.name for p in (tmp_path / "R").iterdir()) == [
        "figures", "run.json", "summary.csv", "summary.json", "summary.md", "summary.tex", "trials"
    ]
    assert (tmp_path / "R" / "trials" / "sample" / "traj_unweighted.txt").is_file()
    assert (tmp_path / "R" / "figures" / "sample_trajectory.png").is_file()
