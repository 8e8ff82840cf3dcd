from __future__ import annotations

import inspect
import tracemalloc
from pathlib import Path

import cv2
import numpy as np
import pytest
from conftest import SAMPLE

from vo_eval.config import load_config
from vo_eval.errors import InputError
from vo_eval.io.tum import (
    NameList,
    TumSource,
    _read_accelerometer_lines,
    associate,
    format_stamp,
    parse_stamp_ns,
    read_accelerometer,
    read_image_list,
    read_tum_trajectory,
    write_tum_trajectory,
)


def test_stamp_parsing_is_exact() -> None:
    assert parse_stamp_ns("1305031102.175304", "x") == 1305031102175304000
    assert parse_stamp_ns("12", "x") == 12_000_000_000
    assert parse_stamp_ns("0.000000001", "x") == 1
    assert format_stamp(1305031102175304000) == "1305031102.175304"
    with pytest.raises(InputError, match=r"bad timestamp '-1\.0'"):
        parse_stamp_ns("-1.0", "f:3")


def test_association_nearest_one_to_one_within_tolerance() -> None:
    ms = 1_000_000
    rgb = np.array([0, 33, 66, 100, 200], dtype=np.int64) * ms
    depth = np.array([-10, 30, 40, 101, 260], dtype=np.int64) * ms
    ri, di = associate(rgb, depth, 20 * ms)
    # 0↔-10, 33↔30 (40 is farther), 66 has nothing within 20 ms (40 is 26 ms), 100↔101.
    assert ri.tolist() == [0, 1, 3]
    assert di.tolist() == [0, 1, 3]


def test_association_contested_depth_goes_to_the_nearer_colour_frame() -> None:
    ms = 1_000_000
    rgb = np.array([0, 12, 50], dtype=np.int64) * ms
    depth = np.array([10, 60], dtype=np.int64) * ms
    ri, di = associate(rgb, depth, 20 * ms)
    # depth 10 is 2 ms from colour 12 and 10 ms from colour 0: colour 12 gets it and
    # colour 0 is left without a partner; 50↔60.
    assert ri.tolist() == [1, 2]
    assert di.tolist() == [0, 1]


def test_image_list_is_sorted_by_time_with_its_names(tmp_path: Path) -> None:
    path = tmp_path / "rgb.txt"
    path.write_text("# rgb\n2.5 rgb/c.png\n1.0 rgb/a.png\n\n2.0 rgb/b.png\n")
    stamps, files = read_image_list(path)
    assert stamps.tolist() == [1_000_000_000, 2_000_000_000, 2_500_000_000]
    assert files == ["rgb/a.png", "rgb/b.png", "rgb/c.png"]
    path.write_text("1.0 rgb/a.png\n1.0 rgb/b.png\n")
    with pytest.raises(InputError, match=r"rgb\.txt: duplicate timestamp 'rgb/a\.png'"):
        read_image_list(path)


def test_sample_reads_lazily_with_depth_in_metres() -> None:
    cfg = load_config(dataset_dir=SAMPLE)
    with TumSource(SAMPLE, cfg) as src:
        # TUM's associate.py (greedy one-to-one over all pairs within 0.02 s) keeps 55 of 60.
        assert len(src) == 55
        frames = src.frames()
        assert inspect.isgenerator(frames)
        first = next(frames)
    assert first.bgr.shape == (480, 640, 3) and first.bgr.dtype == np.uint8
    raw = cv2.imread(str(SAMPLE / "depth" / "1305031102.160407.png"), cv2.IMREAD_UNCHANGED)
    assert first.depth_m.dtype == np.float32
    np.testing.assert_allclose(first.depth_m, raw / 5000.0, rtol=1e-6)
    assert first.stamp_ns == 1305031102175304000


def test_groundtruth_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    q = rng.normal(size=(5, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    p = rng.normal(size=(5, 3))
    t = np.arange(5, dtype=np.int64) * 10_000_000 + 1_700_000_000_000_000_000
    write_tum_trajectory(tmp_path / "gt.txt", t, p, q, header="test")
    traj = read_tum_trajectory(tmp_path / "gt.txt")
    np.testing.assert_array_equal(traj.stamp_ns, t)
    np.testing.assert_allclose(traj.position_m, p, atol=1e-9)
    np.testing.assert_allclose(traj.quat_xyzw, q, atol=1e-8)


@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        ("", "no poses"),
        ("# only a comment\n", "no poses"),
        ("1.0 0 0 0 0 0 0\n", "expected 8 values"),
        ("1.0 0 0 0 0 0 0 x\n", "non-numeric"),
        ("1.0 0 0 nan 0 0 0 1\n", "non-finite"),
        ("1.0 0 0 0 0 0 0 2\n", "quaternion norm 2"),
        ("2.0 0 0 0 0 0 0 1\n1.0 0 0 0 0 0 0 1\n", "not strictly increasing"),
    ],
)
def test_bad_groundtruth_is_one_clear_error(tmp_path: Path, content: str, fragment: str) -> None:
    path = tmp_path / "groundtruth.txt"
    path.write_text(content)
    with pytest.raises(InputError, match=fragment) as err:
        read_tum_trajectory(path)
    assert str(path) in str(err.value)


def test_missing_image_is_found_on_open(sample_copy: Path) -> None:
    (sample_copy / "rgb" / "1305031102.211214.png").unlink()
    with pytest.raises(
        InputError, match=r"rgb\.txt: listed image .*1305031102\.211214\.png.* is missing"
    ):
        TumSource(sample_copy, load_config()).open()


def test_corrupt_png_names_the_file(sample_copy: Path) -> None:
    bad = sample_copy / "rgb" / "1305031102.211214.png"
    bad.write_bytes(bad.read_bytes()[:200])
    with TumSource(sample_copy, load_config()) as src:
        with pytest.raises(
            InputError, match=r"1305031102\.211214\.png: corrupt or unsupported image"
        ):
            list(src.frames())


def test_colour_depth_image_must_be_16_bit(sample_copy: Path) -> None:
    depth = sample_copy / "depth" / "1305031102.160407.png"
    cv2.imwrite(str(depth), np.zeros((480, 640, 3), np.uint8))
    with TumSource(sample_copy, load_config()) as src:
        with pytest.raises(InputError, match="depth image must be 16-bit single-channel"):
            next(src.frames())


def test_no_association_within_tolerance(sample_copy: Path) -> None:
    cfg = load_config(overrides=["association.max_dt_s=0.000001"])
    with pytest.raises(InputError, match="no colour frame has a depth frame within"):
        TumSource(sample_copy, cfg).open()


def test_accelerometer_in_optical_frame_agrees_with_ground_truth() -> None:
    """Independent check of the axis map and of TUM's z-up world: the specific force,
    rotated into the world by the ground-truth orientation, points along world +z."""
    from conftest import shared_dataset
    from scipy.spatial.transform import Rotation

    src = TumSource(shared_dataset("tum_fr1_rpy"), load_config())
    acc = src.accelerometer()
    gt = src.ground_truth()
    assert acc is not None and gt is not None
    stamps = np.round(acc[:, 0] * 1e9).astype(np.int64)
    near = np.clip(np.searchsorted(gt.stamp_ns, stamps), 0, len(gt) - 1)
    world = Rotation.from_quat(gt.quat_xyzw[near]).apply(acc[:, 1:4])
    mean = world.mean(axis=0)
    assert np.degrees(np.arccos(mean[2] / np.linalg.norm(mean))) < 5.0
    assert 9.0 < np.linalg.norm(mean) < 10.6


def test_a_5000_digit_stamp_is_out_of_range_not_a_crash() -> None:
    # int() refuses more than 4300 digits with a ValueError; the digits are counted first.
    with pytest.raises(InputError, match=r"f:3: timestamp .* out of range"):
        parse_stamp_ns("1" * 5000 + ".5", "f:3")
    assert parse_stamp_ns("0" * 5000 + "9223372036.854775807", "x") == 2**63 - 1


def _relist(folder: Path, line: int, entry: str) -> None:
    lines = (folder / "rgb.txt").read_text().splitlines()
    lines[line] = f"{lines[line].split()[0]} {entry}"
    (folder / "rgb.txt").write_text("\n".join(lines) + "\n")


@pytest.mark.parametrize("entry", ["/etc/passwd", "../elsewhere/x.png", "rgb/../../x.png"])
def test_image_paths_leaving_the_dataset_are_refused_with_their_line(
    sample_copy: Path, entry: str
) -> None:
    _relist(sample_copy, 3, entry)
    with pytest.raises(InputError, match=rf"rgb\.txt:4: image path '{entry}' is outside"):
        TumSource(sample_copy, load_config()).open()


def test_leaving_the_dataset_needs_the_opt_in_and_symlinks_inside_need_none(
    sample_copy: Path, tmp_path: Path
) -> None:
    name = (sample_copy / "rgb.txt").read_text().splitlines()[3].split()[1]
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (sample_copy / name).rename(elsewhere / "x.png")
    (sample_copy / name).symlink_to(elsewhere / "x.png")  # linked from elsewhere: fine
    with TumSource(sample_copy, load_config()) as src:
        frames = list(src.frames())
    _relist(sample_copy, 3, "../elsewhere/x.png")
    cfg = load_config(overrides=["input.allow_paths_outside=true"])
    with TumSource(sample_copy, cfg) as src:
        again = list(src.frames())
    assert [f.stamp_ns for f in again] == [f.stamp_ns for f in frames]
    assert np.array_equal(again[3].bgr, frames[3].bgr)


def test_special_files_in_the_dataset_are_named_for_what_they_are(sample_copy: Path) -> None:
    import os

    name = (sample_copy / "rgb.txt").read_text().splitlines()[1].split()[1]
    (sample_copy / name).unlink()
    os.mkfifo(sample_copy / name)
    with pytest.raises(InputError, match=r"listed image .* not a regular file \(a FIFO\)"):
        TumSource(sample_copy, load_config()).open()
    (sample_copy / name).unlink()
    (sample_copy / name).mkdir()
    with pytest.raises(InputError, match=r"listed image .* is a folder, not a file"):
        TumSource(sample_copy, load_config()).open()


def test_name_list_gives_back_every_name_and_packs_them() -> None:
    names = ["rgb/1305031102.175304.png", "ü/ß.png", "x", "rgb/1305031102.211214.png"]
    packed = NameList(names)
    assert len(packed) == 4 and list(packed) == names
    assert list(NameList([])) == [] and len(NameList([])) == 0
    # 10k 25-character names: their characters and an 8-byte end each, where a list of
    # str objects holds ~82 B a name.
    many = [f"rgb/{1305031102.175304 + k:.6f}.png" for k in range(10_000)]
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        packed = NameList(many)
        per_name = (tracemalloc.get_traced_memory()[0] - before) / len(many)
    finally:
        tracemalloc.stop()
    assert list(packed) == many
    assert per_name < 40, per_name


def test_a_bom_is_no_data_and_underscored_numbers_are_refused(tmp_path: Path) -> None:
    """A UTF-8 BOM (a Windows editor's) before the header or the first stamp is not part
    of the data; Python's ``1_0`` (10 to ``float``) is no number any other tool reads."""
    from vo_eval.io.tum import read_tum_trajectory

    body = "1.0 0 0 0 0 0 0 1\n2.0 1 0 0 0 0 0 1\n"
    for text in ("\ufeff# timestamp tx ty tz qx qy qz qw\n" + body, "\ufeff" + body):
        (tmp_path / "t.txt").write_text(text, encoding="utf-8")
        traj = read_tum_trajectory(tmp_path / "t.txt")
        assert traj.stamp_ns.tolist() == [1_000_000_000, 2_000_000_000]
    (tmp_path / "t.txt").write_text(body.replace("2.0 1 0", "2.0 1_0 0"))
    with pytest.raises(InputError, match=r"t.txt:2: non-numeric pose value in '2.0 1_0 0"):
        read_tum_trajectory(tmp_path / "t.txt")


def test_the_accelerometer_reads_as_line_by_line_and_refuses_the_same_lines(
    tmp_path: Path,
) -> None:
    """The whole-file reading of ``accelerometer.txt`` gives the line-by-line reading's
    values, bit for bit, and every file that reading refuses is refused with its line."""
    path = tmp_path / "accelerometer.txt"
    rng = np.random.default_rng(5)
    rows = [f"{1305031102.0 + k / 100:.6f} {a:.6f} {b:.6f} {c:.6f}"
            for k, (a, b, c) in enumerate(rng.normal(size=(50, 3)))]
    text = "# accelerometer data\n# timestamp ax ay az\n" + "\n".join(rows) + " 7\n"
    path.write_text(text)  # a fifth column on the last line is not read
    got = read_accelerometer(path)
    assert got.shape == (50, 4)
    np.testing.assert_array_equal(got, _read_accelerometer_lines(path))
    assert got[1, 0] == float(rows[1].split()[0])
    for bad, why in (
        ("1.5 1_0 0 9.8", "4: non-numeric accelerometer value"),
        ("1.5 ١ 0 9.8", "4: non-numeric accelerometer value"),
        ("1.5 x 0 9.8", "4: non-numeric accelerometer value"),
        ("1.5 0 9.8", "4: expected 't ax ay az'"),
        ("1.5 nan 0 9.8", "4: expected 't ax ay az'"),
        ("1.5 0 0 inf", "4: expected 't ax ay az'"),
    ):
        path.write_text(f"# a\n1.0 0 0 9.8\n1.1 0 0 9.8\n{bad}\n1.6 0 0 9.8\n",
                        encoding="utf-8")
        with pytest.raises(InputError, match=f"accelerometer.txt:{why}"):
            read_accelerometer(path)
    path.write_text("# nothing\n")
    with pytest.raises(InputError, match=r"accelerometer\.txt: no samples"):
        read_accelerometer(path)


def test_a_frame_of_another_size_stops_the_trial_by_name(sample_copy: Path) -> None:
    """Half-size frames in the middle of a trial (the review's MCAP read 0.019 -> 0.007 m
    ATE with no word): the camera's intrinsics hold for one size, so the run stops there,
    naming the frame, and writes no results."""
    from click.testing import CliRunner
    from vo_eval.cli import main

    names = sorted((sample_copy / "rgb").iterdir())
    for folder, name in (("rgb", names[6].name), ("depth", None)):
        paths = [sample_copy / folder / name] if name else sorted(
            (sample_copy / "depth").iterdir())[6:7]
        for path in paths:
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            cv2.imwrite(str(path), image[::2, ::2])
    out = sample_copy.parent / "out"
    result = CliRunner().invoke(main, ["run", str(sample_copy), "--out", str(out),
                                       "--no-figures"])
    assert result.exit_code == 2, result.output
    assert f"{names[6].name}: frame at " in result.stderr
    assert "is 320x240, the first frame (" in result.stderr and ") 640x480" in result.stderr
    assert not out.exists()


def test_a_list_splits_its_fields_at_ascii_spaces_only(tmp_path: Path) -> None:
    """An image name may hold a Unicode space (a no-break space, a thin space): it is
    one field, not a name cut at it (str.split() cut "rgb/a\\u00a0b.png" to "rgb/a")."""
    path = tmp_path / "rgb.txt"
    path.write_text("# timestamp filename\n1.0 rgb/a\u00a0b.png\n2.0\trgb/c\u2009d.png \n",
                    encoding="utf-8")  # fmt: skip
    stamps, files = read_image_list(path)
    assert files == ["rgb/a\u00a0b.png", "rgb/c\u2009d.png"]
    assert stamps.tolist() == [1_000_000_000, 2_000_000_000]
