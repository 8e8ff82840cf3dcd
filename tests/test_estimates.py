"""Other sources as method rows (vo_eval/eval/estimates.py, vo_eval/io/estimates.py): the
``--estimate`` trajectories and the ``wheel_odometry`` row, against exact values.

A small simulated trial with noise-free motion capture: the simulator's exact poses
(``truth.txt``) passed as an estimate must read ~0 % distance and heading error; the same
path scaled by 1.05 about its start +5 % distance and ~0 heading; the exact motion sampled
at other times, every 0.1 s (a third of the frame rate), still ~0 through the
interpolation. Wheel odometry with a 5 % wheel-radius error reads +5 % distance.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import os
from decimal import Decimal
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import simulated_trial
from vo_eval.cli import main

from vo_eval.errors import ConfigError, EvaluationError, InputError
from vo_eval.eval.estimates import interpolate_poses, parse_estimate
from vo_eval.sim.config import sim_config_from_table
from vo_eval.sim.simulate import frame_stamps_ns, simulate, trial_motion
from vo_eval.trajectory import Trajectory3D

SIM = {
    "simulation": {"name": "est", "seed": 5, "lead_in_s": 0.1, "max_frames": 40},
    "trajectory": {"kind": "oval", "oval_straight_m": 0.0, "length_m": 2.5, "speed_m_s": 0.3},
    "camera": {"width_px": 96, "height_px": 72, "fx": 90.0, "fy": 89.0, "cx": 48.2, "cy": 35.7},
    "room": {"texel_m": 0.03, "tile_px": 48},
    "groundtruth": {"position_noise_m": 0.0, "heading_noise_rad": 0.0},
    # Both wheel radii 5 % large, the wheel base 5 % long: distance +5 %, heading exact.
    "odometry": {"slip_noise_frac": 0.0, "scale_error_frac": 0.05, "wheel_base_error_frac": 0.05},
}
# Noise-free mocap needs no smoothing; smoothed, the truncated trial's stop at its last
# frame would move the reference itself by ~0.05 % (the estimates are not in question).
ONE_METHOD = ["--set", 'methods=["unweighted"]', "--set", "evaluation.smoothing=none",
              "--no-figures"]


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return simulated_trial(tmp_path_factory.mktemp("est") / "trial", SIM)


def _run(args: list[str]) -> tuple[int, str]:
    res = CliRunner().invoke(main, args)
    return res.exit_code, res.output


def _rows(out: Path) -> dict[str, dict[str, str]]:
    with open(out / "summary.csv", newline="") as fh:
        return {r["method"]: r for r in csv.DictReader(fh)}


def _write_tum(path: Path, stamps: list[str], xyz: np.ndarray, yaw: np.ndarray) -> None:
    """Poses about +z, stamps as given (text: no float rounding of epoch seconds)."""
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, p, a in zip(stamps, xyz, yaw, strict=True):
        q = (0.0, 0.0, np.sin(a / 2), np.cos(a / 2))
        lines.append(f"{t} " + " ".join(f"{v:.9f}" for v in (*p, *q)))
    path.write_text("\n".join(lines) + "\n")


def _truth(trial: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    rows = [ln.split() for ln in (trial / "truth.txt").read_text().splitlines()
            if ln and not ln.startswith("#")]
    stamps = [r[0] for r in rows]
    values = np.array([[float(v) for v in r[1:]] for r in rows])
    yaw = 2 * np.arctan2(values[:, 5], values[:, 6])
    return stamps, values[:, :3], yaw


def test_exact_truth_scaled_and_resampled_estimates(trial: Path, tmp_path: Path) -> None:
    stamps, xyz, yaw = _truth(trial)
    scaled = xyz[0] + 1.05 * (xyz - xyz[0])  # about the start: every distance × 1.05
    _write_tum(tmp_path / "scaled.txt", stamps, scaled, yaw)
    # The exact motion at other times: every 0.1 s (3 frame periods) from 13 ms before the
    # first frame (at rest), and at the last frame (the truncated motion stops there).
    cfg = sim_config_from_table(SIM, "test")
    motion = trial_motion(cfg)
    frames_ns = frame_stamps_ns(cfg, motion)
    end = motion.frame_t_s[-1]
    t_s = np.append(np.arange(motion.frame_t_s[0] - 0.013, end, 0.1), end)
    pose = motion.pose_at(t_s)
    sample_ns = frames_ns[0] + np.round((t_s - motion.frame_t_s[0]) * 1e9).astype(np.int64)
    sample_stamps = [f"{n // 10**9}.{n % 10**9:09d}" for n in sample_ns.tolist()]
    _write_tum(tmp_path / "resampled.txt", sample_stamps,
               np.column_stack([pose[:, :2], np.zeros(len(t_s))]), pose[:, 2])
    out = tmp_path / "out"
    code, text = _run(["run", str(trial), "--out", str(out), *ONE_METHOD,
                       "--estimate", f"truth={trial / 'truth.txt'}",
                       "--estimate", f"scaled={tmp_path / 'scaled.txt'}",
                       "--estimate", f"resampled={tmp_path / 'resampled.txt'}"])
    assert code == 0, text
    rows = _rows(out)
    assert list(rows) == ["unweighted", "wheel_odometry", "truth", "scaled", "resampled"]
    assert abs(float(rows["truth"]["distance_error_pct"])) < 0.05
    assert abs(float(rows["truth"]["heading_error_pct"])) < 0.05
    # Linear (slerp) between samples 0.1 s apart while the robot speeds up and starts to
    # turn from rest: 0.05 % and 0.08 %, against 1.4 % when the last sample is wrong.
    assert abs(float(rows["resampled"]["distance_error_pct"])) < 0.1
    assert abs(float(rows["resampled"]["heading_error_pct"])) < 0.1
    assert abs(float(rows["scaled"]["distance_error_pct"]) - 5.0) < 0.1
    assert abs(float(rows["scaled"]["heading_error_pct"])) < 0.05
    for name in ("truth", "scaled", "resampled", "wheel_odometry"):
        row = rows[name]  # no bound, none of the VO's own counts
        assert row["distance_bound_pct"] == row["within_distance_bound"] == ""
        assert row["mean_matches"] == row["fallback_frames"] == row["prior"] == ""
        assert row["frames_evaluated"] == rows["unweighted"]["frames_evaluated"]
    assert float(rows["truth"]["ate_rmse_m"]) < 1e-3
    assert "interpolated at the 40 frame stamps (position linear, rotation slerp)" in (
        rows["truth"]["notes"]
    )
    assert "plane normal to up = (0, 0, 1) with forward body axis (1, 0, 0)" in (
        rows["truth"]["notes"]
    )
    # Wheel odometry with 5 % large wheels and a 5 % long wheel base (the simulator's
    # systematic errors): +5 % distance, exact heading changes.
    assert abs(float(rows["wheel_odometry"]["distance_error_pct"]) - 5.0) < 0.1
    assert abs(float(rows["wheel_odometry"]["heading_error_pct"])) < 0.05
    assert (out / "trials" / "trial" / "traj_truth.txt").is_file()
    aggregate = [ln for ln in (out / "summary.md").read_text().splitlines()
                 if ln.startswith("| truth | 1 |")]
    assert len(aggregate) == 1 and aggregate[0].count("| – |") >= 2  # no within verdict
    # compare sees the estimate like any method
    code, text = _run(["compare", str(out), str(out)])
    assert code == 0 and "scaled" in text, text


def test_wheel_odometry_row_is_switchable(trial: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    code, text = _run(["run", str(trial), "--out", str(out), *ONE_METHOD,
                       "--no-wheel-odometry-row"])
    assert code == 0, text
    assert list(_rows(out)) == ["unweighted"]


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _refused(args: list[str], *needles: str) -> None:
    res = CliRunner().invoke(main, args)
    assert res.exit_code == 2, res.output
    lines = [ln for ln in res.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("vo-eval: error:"), res.output
    for needle in needles:
        assert needle in lines[0], lines[0]


def test_hostile_estimates_are_refused_in_one_line(trial: Path, tmp_path: Path) -> None:
    before = _digest(trial / "truth.txt")
    base = ["run", str(trial), *ONE_METHOD]
    out = ["--out", str(tmp_path / "out")]
    missing = tmp_path / "nope.txt"
    _refused([*base, *out, "--estimate", f"x={missing}"], str(missing))
    fifo = tmp_path / "fifo.txt"
    os.mkfifo(fifo)
    _refused([*base, *out, "--estimate", f"x={fifo}"], str(fifo))
    nan = tmp_path / "nan.txt"
    nan.write_text((trial / "truth.txt").read_text().replace(" 0.000000000 ", " nan ", 1))
    _refused([*base, *out, "--estimate", f"x={nan}"], str(nan), "non-finite")
    lines = (trial / "truth.txt").read_text().splitlines()
    unsorted = tmp_path / "unsorted.txt"
    unsorted.write_text("\n".join([*lines[:5], lines[8], *lines[5:8], *lines[9:]]) + "\n")
    _refused([*base, *out, "--estimate", f"x={unsorted}"], str(unsorted), "increasing")
    for bad in ("Orb", "unweighted", "failed", "wheel_odometry", "1x", "a-b"):
        _refused([*base, *out, "--estimate", f"{bad}={trial / 'truth.txt'}"], repr(bad))
    truth = f"x={trial / 'truth.txt'}"
    _refused([*base, *out, "--estimate", truth, "--estimate", truth], "given twice")
    # --out may not hold an input: here the estimate's own folder
    _refused([*base, "--out", str(trial), "--force", "--estimate", truth], str(trial))
    # a topic for a TUM folder
    _refused([*base, *out, "--estimate", "x=/odom"], "/odom", "not a ROS log")
    # an absolute path without a '.' that names nothing is taken for a topic: say so
    _refused([*base, *out, "--estimate", "x=/no/such/orb_traj"], "/no/such/orb_traj",
             "no file or folder of that name exists")
    # too short: the first 20 poses only
    short = tmp_path / "short.txt"
    short.write_text("\n".join(lines[:23]) + "\n")
    _refused([*base, *out, "--estimate", f"x={short}"], str(short), "does not cover")
    assert _digest(trial / "truth.txt") == before
    assert not (tmp_path / "out").exists()


def _write_poses(path: Path, stamps: list[str], rot: np.ndarray, xyz: np.ndarray) -> None:
    from scipy.spatial.transform import Rotation

    quat = Rotation.from_matrix(rot).as_quat()
    path.write_text("".join(f"{t} " + " ".join(f"{v:.12f}" for v in (*p, *q)) + "\n"
                            for t, p, q in zip(stamps, xyz, quat, strict=True)))  # fmt: skip


def test_a_camera_trajectory_reads_like_the_truth_with_its_convention(tmp_path: Path) -> None:
    """A visual SLAM's output: the simulated camera's exact poses (the renderer's own,
    pitched 20° down, 0.1 m ahead of and 0.05 m left of the axle), in its first frame's
    world and in another world turned and moved. With ``:camera`` both read as the exact
    base poses do; read as the ground truth's convention they are far off and noted."""
    from scipy.spatial.transform import Rotation

    from vo_eval.sim.render import camera_in_world

    table = {**SIM, "camera": {**SIM["camera"], "pitch_rad": 0.35, "left_m": 0.05}}
    cfg = sim_config_from_table(table, "test")
    trial = tmp_path / "trial"
    simulate(cfg, trial)
    stamps, xyz, yaw = _truth(trial)
    cams = [camera_in_world(cfg.camera, np.array([x, y, a]))
            for (x, y, _), a in zip(xyz, yaw, strict=True)]  # fmt: skip
    r_wc = np.array([r for r, _ in cams])
    o_w = np.array([o for _, o in cams])
    first = r_wc[0].T  # the first camera frame's world, as ORB-SLAM writes it
    _write_poses(tmp_path / "first.txt", stamps, first @ r_wc, (o_w - o_w[0]) @ first.T)
    turn = Rotation.from_rotvec([0.4, -1.1, 0.7]).as_matrix()
    _write_poses(tmp_path / "other.txt", stamps, turn @ r_wc, o_w @ turn.T + [3.0, -2.0, 1.0])
    out = tmp_path / "out"
    code, text = _run(["run", str(trial), "--out", str(out), *ONE_METHOD,
                       "--estimate", f"truth={trial / 'truth.txt'}",
                       "--estimate", f"first:camera={tmp_path / 'first.txt'}",
                       "--estimate", f"other:camera={tmp_path / 'other.txt'}",
                       "--estimate", f"plain={tmp_path / 'first.txt'}"])  # fmt: skip
    assert code == 0, text
    rows = _rows(out)
    for name in ("first", "other"):
        for metric in ("distance_error_pct", "heading_error_pct"):
            assert abs(float(rows[name][metric]) - float(rows["truth"][metric])) < 0.01, name
        assert "taken to the level base frame" in rows[name]["notes"]
    plain = rows["plain"]
    assert "from the vertical used" in plain["notes"]  # the note that flags another convention
    assert abs(float(plain["heading_error_pct"])) > 10
    import json

    listed = json.loads((out / "run.json").read_text())["trials"][0]["estimates"]
    assert [e["convention"] for e in listed] == ["world", "camera", "camera", "world"]


def test_an_estimate_on_another_clock_is_moved_onto_the_cameras(
    trial: Path, tmp_path: Path
) -> None:
    """The exact poses stamped 50 ms late read as the exact poses with ``@-0.05``; without
    it they are evaluated 50 ms off and read otherwise."""
    late = tmp_path / "late.txt"
    lines = [ln.split(" ", 1) for ln in (trial / "truth.txt").read_text().splitlines()
             if ln and ln[0] != "#"]  # fmt: skip
    late.write_text("".join(
        f"{(n := int(Decimal(t) * 10**9) + 50_000_000) // 10**9}.{n % 10**9:09d} {rest}\n"
        for t, rest in lines
    ))  # fmt: skip
    out = tmp_path / "out"
    code, text = _run(["run", str(trial), "--out", str(out), *ONE_METHOD,
                       "--estimate", f"truth={trial / 'truth.txt'}",
                       "--estimate", f"moved@-0.05={late}"])  # fmt: skip
    assert code == 0, text
    rows = _rows(out)
    for metric in ("distance_error_pct", "heading_error_pct"):
        assert float(rows["moved"][metric]) == float(rows["truth"][metric])
    assert "moved: its stamps moved by -0.05 s onto the camera's clock" in rows["moved"]["notes"]
    import json

    listed = json.loads((out / "run.json").read_text())["trials"][0]["estimates"]
    assert [e["offset_s"] for e in listed] == [0.0, -0.05]
    # not moved, its first frames fall before it
    _refused(["run", str(trial), "--out", str(tmp_path / "o2"), *ONE_METHOD, "--estimate",
              f"late={late}"], "does not cover 2 of the frames")  # fmt: skip


def test_poses_whose_turned_up_keeps_no_direction_are_not_camera_poses() -> None:
    """A z-up body turning a full circle about z, read as camera poses: the camera's up
    (−y) turned by its poses sweeps the horizontal and averages to nothing."""
    from vo_eval.config import ExtrinsicConfig
    from vo_eval.eval.estimates import camera_to_base

    yaw = np.linspace(0, 2 * np.pi, 73)[:-1]
    quat = np.column_stack([np.zeros((72, 2)), np.sin(yaw / 2), np.cos(yaw / 2)])
    stamps = np.arange(72, dtype=np.int64) * 10**8
    circle = Trajectory3D(stamps, np.zeros((72, 3)), quat, "circle.txt")
    with pytest.raises(EvaluationError, match=r"circle\.txt: the level base frame's up.*"
                       r"keeps no one direction"):  # fmt: skip
        camera_to_base(circle, ExtrinsicConfig())
    _, up, _ = camera_to_base(Trajectory3D(stamps[:1], np.zeros((1, 3)), quat[:1], "one"),
                              ExtrinsicConfig())  # fmt: skip
    np.testing.assert_allclose(up, [0.0, -1.0, 0.0], atol=1e-12)  # one pose: its own −y


def test_parse_estimate_tells_topics_from_paths(tmp_path: Path) -> None:
    assert parse_estimate("a=/odometry/filtered").topic == "/odometry/filtered"
    tf = parse_estimate("a=/tf:odom->base_link")
    assert (tf.topic, tf.tf_parent, tf.tf_child) == ("/tf", "odom", "base_link")
    assert parse_estimate("a=/tmp/x.txt").path == Path("/tmp/x.txt")  # '.': not a ROS name
    (tmp_path / "traj").write_text("")
    assert parse_estimate(f"a={tmp_path / 'traj'}").path == tmp_path / "traj"  # on disk
    assert parse_estimate("a=x.txt", base=tmp_path).path == tmp_path / "x.txt"
    assert parse_estimate("a:camera=/tmp/x.txt").convention == "camera"
    assert parse_estimate("a=/tmp/x.txt").convention == "world"
    assert parse_estimate("a:world=/odom").topic == "/odom"
    assert parse_estimate("a:camera@+0.02=/tmp/x.txt").offset_s == 0.02
    assert parse_estimate("a@-1.5e-3=/odom").offset_s == -0.0015
    for bad in ("a", "a=", "=x.txt", "a=/tf:odom", "a:optical=x.txt", "a:=x.txt", ":camera=x",
                "a@=x.txt", "a@inf=x.txt", "a@nan=x.txt", "a@1e6=x.txt", "a@0.1s=x.txt",
                "a@1_0=x.txt"):
        with pytest.raises(ConfigError):
            parse_estimate(bad)
    # The convention comes before the offset; the message gives the order.
    with pytest.raises(ConfigError, match=r"got '1:camera' \(the form is NAME\[:CONVENTION\]"
                       r"\[@SECONDS\]=PATH"):
        parse_estimate("a@1:camera=x.txt")


def test_interpolation_is_linear_and_slerp_and_marks_coverage() -> None:
    """Against hand values: halfway between two poses 0.2 s apart, a third of the way
    between poses turned by 0 and 90° about z (slerp: 30°), a gap too long, the ends."""
    stamps = np.array([0, 200_000_000, 400_000_000, 2_400_000_000], dtype=np.int64)
    position = np.array([[0.0, 0, 0], [1.0, 2, 0], [1.0, 2, 0], [3.0, 2, 0]])
    half = np.sqrt(0.5)
    quat = np.array([[0, 0, 0, 1.0], [0, 0, 0, 1.0], [0, 0, half, half], [0, 0, half, half]])
    traj = Trajectory3D(stamps, position, quat, "hand")
    query = np.array([-2_000_000, 100_000_000, 266_666_667, 1_000_000_000, 2_400_500_000])
    at, covered = interpolate_poses(traj, query, max_gap_s=0.5)
    assert covered.tolist() == [False, True, True, False, True]
    np.testing.assert_allclose(at.position_m[1], [0.5, 1.0, 0.0])
    yaw = 2 * np.arctan2(at.quat_xyzw[:, 2], at.quat_xyzw[:, 3])
    np.testing.assert_allclose(np.degrees(yaw[2]), 30.0, atol=1e-5)
    np.testing.assert_allclose(at.position_m[0], [0.0, 0.0, 0.0])  # held before the start
    np.testing.assert_allclose(at.position_m[4], [3.0, 2.0, 0.0])  # 0.5 ms past: the end


def test_an_uncovered_evaluated_frame_is_an_error() -> None:
    from vo_eval.eval.estimates import trajectory_estimate

    stamps = np.array([0, 100, 200], dtype=np.int64) * 10**7
    traj = Trajectory3D(stamps[:2], np.zeros((2, 3)), np.tile([0, 0, 0, 1.0], (2, 1)), "f.txt")
    with pytest.raises(EvaluationError, match=r"f\.txt.*does not cover 1 of the frames"):
        trajectory_estimate("x", traj, stamps, np.ones(3, bool), (0, 0, 1), (1, 0, 0), 0.5)


def test_an_estimate_beside_the_ground_truths_span_is_refused_before_the_vo() -> None:
    from vo_eval.eval.estimates import NamedTrajectory, check_estimates_reach

    gt = np.array([10, 20], dtype=np.int64) * 10**9  # the ground truth: 10 s to 20 s

    def est(t0_s: float, t1_s: float) -> list[NamedTrajectory]:
        stamps = np.array([round(t0_s * 1e9), round(t1_s * 1e9)], dtype=np.int64)
        still = np.tile([0, 0, 0, 1.0], (2, 1))
        return [NamedTrajectory("x", Trajectory3D(stamps, np.zeros((2, 3)), still, "e.txt"))]

    check_estimates_reach(est(15, 30), gt, 0.0)  # overlaps: checked frame by frame later
    check_estimates_reach(est(20.0005, 30), gt, 0.0)  # within END_TOLERANCE_NS (1 ms)
    for t0 in (20.002, 20.4):
        check_estimates_reach(est(t0, 30), gt, 0.5)  # a clock offset may still bring it in
        with pytest.raises(EvaluationError, match=r"e\.txt: estimate 'x' spans .* outside the "
                           r"ground truth's 10\.000 s to 20\.000 s.*covers no frame"):  # fmt: skip
            check_estimates_reach(est(t0, 30), gt, 0.0)
    with pytest.raises(EvaluationError, match=r"±0\.5 s of clock offset still to be estimated"):
        check_estimates_reach(est(0, 9.4), gt, 0.5)
    # An estimate moved by @S says so: its span is the moved one, not the file's.
    moved = [dataclasses.replace(est(120, 130)[0], offset_s=100.0)]
    with pytest.raises(EvaluationError, match=r"spans 120\.000 s to 130\.000 s with its stamps "
                       r"moved by \+100 s, outside"):  # fmt: skip
        check_estimates_reach(moved, gt, 0.0)
    # With the frames' stamps (12 s to 18 s): an estimate that meets the ground truth only
    # before the first frame covers no frame either.
    frames = np.arange(12, 19, dtype=np.int64) * 10**9
    with pytest.raises(EvaluationError, match=r"spans 10\.000 s to 11\.500 s, outside the "
                       r"frames' with ground truth 12\.000 s to 18\.000 s"):  # fmt: skip
        check_estimates_reach(est(10, 11.5), gt, 0.0, frames)
    check_estimates_reach(est(10, 12.0), gt, 0.0, frames)  # reaches the first frame
    check_estimates_reach(est(10, 11.6), gt, 0.5, frames)  # an offset may still bring it in
    check_estimates_reach(est(10, 11.5), gt, 0.0, frames[:0])  # no stamps: the GT's span


def test_a_run_refuses_an_estimate_of_another_clock_before_its_vo(
    trial: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import vo_eval.runner

    def no_vo(*args: object, **kwargs: object) -> None:
        raise AssertionError("the VO ran")

    monkeypatch.setattr(vo_eval.runner, "run_vo", no_vo)
    later = tmp_path / "later.txt"  # the exact truth, an hour late
    later.write_text("".join(
        f"{float(ln.split()[0]) + 3600:.9f} {ln.split(' ', 1)[1]}\n"
        for ln in (trial / "truth.txt").read_text().splitlines() if ln and ln[0] != "#"
    ))  # fmt: skip
    _refused(["run", str(trial), *ONE_METHOD, "--out", str(tmp_path / "out"), "--estimate",
              f"x={later}"], str(later), "covers no frame")  # fmt: skip
    assert not (tmp_path / "out").exists()


def test_a_wheel_prior_without_wheel_odometry_says_where_it_looks(tmp_path: Path) -> None:
    """The shipped sample has no odometry.txt: the wheel prior is refused in one line that
    says what counts as wheel odometry and how to name a topic."""
    sample = Path(__file__).resolve().parents[1] / "datasets" / "tum_fr1_xyz_60"
    res = CliRunner().invoke(main, ["run", str(sample), "--out", str(tmp_path / "r"),
                                    "--no-figures", "--prior", "wheel_odometry"])  # fmt: skip
    assert res.exit_code == 2
    lines = [line for line in res.output.splitlines() if line.strip()]
    assert any("no wheel odometry (odometry.txt, or an Odometry topic" in ln for ln in lines)
    assert "--odom-topic" in res.output and "Traceback" not in res.output
    assert not (tmp_path / "r").exists()


def test_an_estimates_steps_are_signed_as_the_vos() -> None:
    """An estimate's L is the VO's: signed along the mid-heading (E15 inverted), so the same
    distance convention holds in every row. Facing +x and driving 1 m forward, 0.5 m back,
    then a quarter circle of radius 1 m forward: ΣL = 1 − 0.5 + √2 (the arc's chord),
    not the 1 + 0.5 + √2 a chord length would give; the heading steps are the yaw's."""
    from vo_eval.eval.estimates import estimate_from_track
    from vo_eval.eval.groundtruth import PlanarTrack

    xy = np.array([[0.0, 0.0], [1.0, 0.0], [0.5, 0.0], [1.5, 1.0]])
    yaw = np.array([0.0, 0.0, 0.0, np.pi / 2])
    track = PlanarTrack(np.arange(4, dtype=np.int64), xy, yaw, np.zeros(4))
    est = estimate_from_track("e", track)
    assert est.L_m == pytest.approx([1.0, -0.5, np.sqrt(2.0)], abs=1e-12)
    assert est.theta12_rad == pytest.approx([0.0, 0.0, np.pi / 2], abs=1e-12)
    assert est.poses[:, 1:] == pytest.approx(xy)


def test_a_shift_past_int64_ns_is_refused_not_wrapped() -> None:
    """Stamps near int64's end (year 2262) shifted by a day would wrap round to 1677."""
    top = np.iinfo(np.int64).max - 10**12
    traj = Trajectory3D(np.array([top - 10**9, top], dtype=np.int64), np.zeros((2, 3)),
                        np.tile([0.0, 0.0, 0.0, 1.0], (2, 1)), "far.txt")  # fmt: skip
    assert traj.shifted(-86_400).stamp_ns[1] == top - 86_400 * 10**9
    with pytest.raises(InputError, match=r"far.txt: shifted by \+86400 s its stamps would "
                       r"leave the int64 ns range"):  # fmt: skip
        traj.shifted(86_400)


def test_an_estimate_in_another_plane_is_noted_only_on_a_planar_trial() -> None:
    """A circle in the x-z plane against the vertical z: on a planar trial that says the
    estimate may be in another frame convention; on a handheld (non-planar) trial, whose
    ground truth is tilted from the vertical too, it says nothing and is not made."""
    from vo_eval.eval.estimates import trajectory_estimate

    t = np.linspace(0.0, 2.0 * np.pi, 40)
    stamps = (np.arange(40) * 100_000_000).astype(np.int64)
    circle = Trajectory3D(stamps, np.column_stack([np.cos(t), np.zeros(40), np.sin(t)]),
                          np.tile([0.0, 0.0, 0.0, 1.0], (40, 1)), "xz.txt")  # fmt: skip
    args = ("e", circle, stamps, np.ones(40, dtype=bool), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), 0.5)
    _, said = trajectory_estimate(*args, True)
    assert any("e: its own plane of motion is 90° from the vertical used" in n for n in said)
    _, said = trajectory_estimate(*args, False)
    assert not any("own plane of motion" in n for n in said)


def test_an_estimate_that_stands_still_is_noted() -> None:
    """A fixed transform named as an estimate (a camera driver's /tf frame) reads −100 %:
    the note says why."""
    from vo_eval.eval.estimates import trajectory_estimate

    stamps = (np.arange(10) * 100_000_000).astype(np.int64)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (10, 1))
    args = (stamps, np.ones(10, dtype=bool), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0), 0.5)
    fixed = Trajectory3D(stamps, np.tile([0.1, 0.2, 0.3], (10, 1)), quat, "tf")
    _, said = trajectory_estimate("k", fixed, *args)
    assert "k: does not move over the evaluated frames (under 1 mm and 0.1°): a fixed " \
        "transform or a stalled estimate?" in said
    moving = Trajectory3D(stamps, np.column_stack([np.arange(10) * 0.01, np.zeros((10, 2))]),
                          quat, "e")  # fmt: skip
    assert not any("does not move" in n for n in trajectory_estimate("e", moving, *args)[1])
