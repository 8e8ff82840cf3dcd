"""Sensor error model: E1, E2, E5–E8 against the paper's numbers and a numeric E4."""

from __future__ import annotations

import math
from decimal import ROUND_HALF_UP, Decimal

import numpy as np
import pytest

from vo_eval.config import CameraConfig, SensorConfig
from vo_eval.vo.sensor import (
    depth_error_m,
    depth_quantization_m,
    e7_e8_coefficients,
    location_errors_m,
)

# The paper's calibration (Section III-A): u0 324.2±3.6, v0 232.6±4.5,
# fx 590.5±4.9, fy 582.8±7.7, du = dv = 1 px; SensorConfig's defaults are these.
PAPER_CAMERA = CameraConfig(fx=590.5, fy=582.8, cx=324.2, cy=232.6)


def test_sensor_defaults_are_the_papers_calibration() -> None:
    s = SensorConfig()
    assert (s.d_u0_px, s.d_v0_px, s.d_fx_px, s.d_fy_px, s.pixel_error_px) == (
        3.6, 4.5, 4.9, 7.7, 1.0
    )


def test_e1_e2_in_metres() -> None:
    s = SensorConfig()
    # E1 in cm: Qz = 1.4e-5 z²; at z = 200 cm that is 0.56 cm = 0.0056 m.
    assert float(depth_quantization_m(2.0, s)) == pytest.approx(0.0056, rel=1e-12)
    # E2: dz = 4 Qz = 5.6e-5 · 200² cm = 2.24 cm.
    assert float(depth_error_m(2.0, s)) == pytest.approx(0.0224, rel=1e-12)
    z = np.array([0.5, 1.0, 4.0])
    assert depth_error_m(z, s) == pytest.approx(5.6e-3 * z**2, rel=1e-12)


def _round_sig(v: float | Decimal, digits: int) -> Decimal:
    """Round half up to ``digits`` significant digits, as a printed table would."""
    d = Decimal(v)
    exp = d.adjusted() - digits + 1
    return d.quantize(Decimal(1).scaleb(exp), rounding=ROUND_HALF_UP)


def test_e7_e8_coefficients_reproduce_the_paper() -> None:
    (ax, bx, cx), (ay, by, cy) = e7_e8_coefficients(
        SensorConfig(), PAPER_CAMERA.fx, PAPER_CAMERA.fy, length_unit_m=0.01
    )
    # E7, E8 as printed (cm): 3.1e-9 z²x² + 6.9e-5 x² + 4.0e-5 z², 3.1e-9, 1.8e-4, 6.3e-5.
    printed_values = [
        (ax, "3.1e-9"), (bx, "6.9e-5"), (cx, "4.0e-5"), (ay, "3.1e-9"), (cy, "6.3e-5")
    ]
    for got, printed in printed_values:
        assert _round_sig(got, 2) == Decimal(printed)
    # (7.7/582.8)² = 1.7456e-4, printed 1.8e-4: the paper evidently rounded via 1.75.
    assert by == pytest.approx((7.7 / 582.8) ** 2, rel=1e-12)
    assert _round_sig(by, 2) == Decimal("1.7e-4")
    assert _round_sig(_round_sig(by, 3), 2) == Decimal("1.8e-4")


def test_e7_coefficients_si_and_cm_are_the_same_bound() -> None:
    rng = np.random.default_rng(7)
    (a_m, b_m, c_m), _ = e7_e8_coefficients(SensorConfig(), 590.5, 582.8)
    (a_cm, b_cm, c_cm), _ = e7_e8_coefficients(SensorConfig(), 590.5, 582.8, length_unit_m=0.01)
    assert a_m == pytest.approx(5.6e-3**2, rel=1e-12)  # 1/m²
    assert (b_cm, c_cm) == (b_m, c_m)
    x, z = rng.uniform(-2.0, 2.0, 50), rng.uniform(0.5, 5.0, 50)
    dx_m = np.sqrt(a_m * z**2 * x**2 + b_m * x**2 + c_m * z**2)
    xc, zc = 100.0 * x, 100.0 * z
    dx_cm = np.sqrt(a_cm * zc**2 * xc**2 + b_cm * xc**2 + c_cm * zc**2)
    assert dx_cm == pytest.approx(100.0 * dx_m, rel=1e-12)


def _numeric_e4(z: float, pix: float, c0: float, f: float, dz: float, s: SensorConfig,
                d_c0: float, d_f: float) -> float:
    """E4 on x = z (u − u0)/fx by central differences in (z, fx, u0, u)."""
    def g(zz: float, ff: float, cc: float, uu: float) -> float:
        return zz * (uu - cc) / ff

    h = 1e-4
    args = [z, f, c0, pix]
    errs = [dz, d_f, d_c0, s.pixel_error_px]
    total = 0.0
    for i, e in enumerate(errs):
        up = list(args)
        dn = list(args)
        up[i] += h
        dn[i] -= h
        total += ((g(*up) - g(*dn)) / (2 * h) * e) ** 2
    return math.sqrt(total)


def test_e5_e6_match_numeric_propagation_of_the_pinhole_model() -> None:
    rng = np.random.default_rng(11)
    s, cam = SensorConfig(), PAPER_CAMERA
    u = rng.uniform(0.0, 640.0, 20)
    v = rng.uniform(0.0, 480.0, 20)
    z = rng.uniform(0.5, 5.0, 20)
    xyz = np.stack([z * (u - cam.cx) / cam.fx, z * (v - cam.cy) / cam.fy, z], axis=1)
    got = location_errors_m(xyz, cam, s)
    for i in range(20):
        dz = 5.6e-3 * z[i] ** 2
        dx = _numeric_e4(z[i], u[i], cam.cx, cam.fx, dz, s, s.d_u0_px, s.d_fx_px)
        dy = _numeric_e4(z[i], v[i], cam.cy, cam.fy, dz, s, s.d_v0_px, s.d_fy_px)
        assert got[i] == pytest.approx([dx, dy, dz], rel=1e-7)


def test_e5_on_the_optical_axis_and_invalid_depth() -> None:
    s = SensorConfig()
    got = location_errors_m([[0.0, 0.0, 2.0], [0.1, 0.1, 0.0], [0.1, 0.1, np.nan]],
                            PAPER_CAMERA, s)
    # x = 0: dx = z sqrt(d_u0² + du²)/fx = 2 m · sqrt(13.96)/590.5.
    assert got[0, 0] == pytest.approx(2.0 * math.sqrt(13.96) / 590.5, rel=1e-12)
    assert got[0, 1] == pytest.approx(2.0 * math.sqrt(4.5**2 + 1.0) / 582.8, rel=1e-12)
    assert got[0, 2] == pytest.approx(0.0224, rel=1e-12)
    assert np.isnan(got[1]).all() and np.isnan(got[2]).all()
