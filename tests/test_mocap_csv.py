"""vo_eval/io/mocap_csv.py: generic pose CSV and the OptiTrack Motive export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from vo_eval.errors import InputError
from vo_eval.io.mocap_csv import read_mocap_csv, read_motive_csv, read_pose_csv

META = (
    "Format Version,1.23,Take Name,Take 2024-01-01,Capture Frame Rate,120.000000,"
    "Export Frame Rate,120.000000,Capture Start Time,2024-01-01 10.00.00.000 AM,"
    "Total Frames in Take,4,Total Exported Frames,4,Rotation Type,Quaternion,"
    "Length Units,Millimeters,Coordinate Space,Global"
)
BODY = ["Rotation"] * 4 + ["Position"] * 3 + ["Mean Marker Error"]
MOTIVE = (
    "\n".join(
        [
            META,
            "",
            ",Type," + ",".join(["Rigid Body"] * 16),
            ",Name," + ",".join(["robot"] * 8 + ["cart"] * 8),
            ",ID," + ",".join(["1"] * 8 + ["2"] * 8),
            ",," + ",".join(BODY * 2),
            "Frame,Time (Seconds),X,Y,Z,W,X,Y,Z,,X,Y,Z,W,X,Y,Z,",
            "0,0.000000,0,0,0,1,100.0,200.0,300.0,0.1,0,0,0.7071068,0.7071068,1,2,3,0.1",
            "1,0.008333,0,0,0.0087265,0.9999619,110.0,200.0,300.0,0.1,0,0,0.7071068,0.7071068,1,2,3,0.1",
            "2,0.016667,,,,,,,,,0,0,0.7071068,0.7071068,1,2,3,0.1",
            "3,0.025000,0,0,0.0174524,0.9998477,130.0,200.0,300.0,0.1,0,0,0.7071068,0.7071068,1,2,3,0.1",
        ]
    )
    + "\n"
)


def test_generic_csv_with_column_map(tmp_path: Path) -> None:
    path = tmp_path / "mocap.csv"
    path.write_text(
        "stamp,px,py,pz,qx,qy,qz,qw\n"
        "1305031102.175304,1,2,3,0,0,0,1\n"
        "1305031102.185304,1.5,2,3,0,0,0.7071068,0.7071068\n"
    )
    traj = read_pose_csv(path, {"time": "stamp", "x": "px", "y": "py", "z": "pz"})
    np.testing.assert_array_equal(traj.stamp_ns, [1305031102175304000, 1305031102185304000])
    np.testing.assert_allclose(traj.position_m[1], [1.5, 2, 3])
    np.testing.assert_allclose(np.linalg.norm(traj.quat_xyzw, axis=1), 1.0)
    ms = tmp_path / "ms.csv"
    ms.write_text("time,x,y,z,qx,qy,qz,qw\n1500,100,0,0,0,0,0,1\n1510,200,0,0,0,0,0,1\n")
    traj = read_mocap_csv(ms, time_unit="ms", length_unit="mm", time_offset_ns=7)
    np.testing.assert_array_equal(traj.stamp_ns, [1_500_000_007, 1_510_000_007])
    np.testing.assert_allclose(traj.position_m[:, 0], [0.1, 0.2])


HEAD = "time,x,y,z,qx,qy,qz,qw\n"


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("time,x,y,z,qx,qy,qz\n", r"mocap\.csv:1: columns \['qw'\]"),
        (
            "time,x,y,z,qx,qy,qz,qw\n1,0,0,0,0,0,0,1\n2,0,0,zero,0,0,0,1\n",
            r"mocap\.csv:3: non-numeric",
        ),
        (
            "time,x,y,z,qx,qy,qz,qw\n2,0,0,0,0,0,0,1\n1,0,0,0,0,0,0,1\n",
            r"mocap\.csv:3: time .* does not increase",
        ),
        ("time,x,y,z,qx,qy,qz,qw\n1,0,0,0,0,0,0,3\n", r"mocap\.csv:2: quaternion norm 3"),
        ("time,x,y,z,qx,qy,qz,qw\n", "no poses"),
        ("time,x,y,z,qx,qy,qz,qw\nabc,0,0,0,0,0,0,1\n", r"mocap\.csv:2: bad time 'abc'"),
        # refused from the digits and exponent, before 10**99999999 is computed
        ("time,x,y,z,qx,qy,qz,qw\n-1e99999999,0,0,0,0,0,0,1\n", r":2: time .* out of range"),
        ("time,x,y,z,qx,qy,qz,qw\n1e30,0,0,0,0,0,0,1\n", r":2: time '1e30' is out of range"),
        ("time,x,y,z,qx,qy,qz,qw\n9223372036.854775808,0,0,0,0,0,0,1\n", "out of range"),
        ("time,x,y,z,qx,qy,qz,qw\n" + "9" * 5000 + ",0,0,0,0,0,0,1\n", "out of range"),
        ("time,x,y,z,qx,qy,qz,qw\n1,1e300,0,0,0,0,0,1\n", "is beyond 1e\\+08 m"),
        # which 'time' is the pose's? (the first was read; summary.csv refuses the same)
        ("time,x,y,z,qx,qy,qz,qw,time\n1,0,0,0,0,0,0,1,0\n",
         r"mocap\.csv:1: columns \['time'\] appear twice in the header"),
    ],
)
def test_generic_csv_errors_name_file_and_line(tmp_path: Path, text: str, match: str) -> None:
    # (the exponent cases took unbounded CPU, 1e30 raised OverflowError, before the fix)
    path = tmp_path / "mocap.csv"
    path.write_text(text)
    with pytest.raises(InputError, match=match):
        read_pose_csv(path)


def test_motive_export(tmp_path: Path) -> None:
    path = tmp_path / "take.csv"
    path.write_text(MOTIVE)
    traj = read_mocap_csv(path, body="robot", time_offset_ns=10**9)
    assert len(traj) == 3  # frame 2: robot not tracked
    np.testing.assert_array_equal(traj.stamp_ns, [10**9, 10**9 + 8_333_000, 10**9 + 25_000_000])
    np.testing.assert_allclose(traj.position_m[:, 0], [0.10, 0.11, 0.13])  # mm → m
    np.testing.assert_allclose(traj.quat_xyzw[1], [0, 0, 0.0087265, 0.9999619], atol=1e-7)
    cart = read_motive_csv(path, "cart")
    assert len(cart) == 4 and cart.position_m[0, 2] == pytest.approx(0.003)
    with pytest.raises(InputError, match=r"choose a rigid body.*\['cart', 'robot'\]"):
        read_motive_csv(path)
    with pytest.raises(InputError, match="'nobody'"):
        read_motive_csv(path, "nobody")
    euler = tmp_path / "euler.csv"
    euler.write_text(MOTIVE.replace("Rotation Type,Quaternion", "Rotation Type,XYZ"))
    with pytest.raises(InputError, match=r"euler\.csv:1: Rotation Type 'XYZ'"):
        read_motive_csv(euler, "robot")
    bad = tmp_path / "bad.csv"
    bad.write_text(MOTIVE.replace("110.0,200.0", "11o.0,200.0"))
    with pytest.raises(InputError, match=r"bad\.csv:9: non-numeric"):
        read_motive_csv(bad, "robot")


def test_times_stay_exact_at_the_int64_edges(tmp_path: Path) -> None:
    path = tmp_path / "mocap.csv"
    path.write_text(
        "time,x,y,z,qx,qy,qz,qw\n-1e-40,0,0,0,0,0,0,1\n1.5e-9,0,0,0,0,0,0,1\n"
        "9223372036.854775807,0,0,0,0,0,0,1\n"
    )
    assert read_pose_csv(path).stamp_ns.tolist() == [0, 2, 2**63 - 1]
