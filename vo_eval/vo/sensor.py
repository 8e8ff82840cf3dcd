"""Sensor error model of Section III: depth (E1, E2) and 3-D location errors (E4–E8).

Everything is SI: depths and coordinates in metres, focal lengths and principal
point in pixels. The paper prints its coefficients in centimetres; they are
converted once in :class:`~vo_eval.config.SensorConfig` (``1.4e-5 /cm = 1.4e-3 /m``).
All errors are the paper's maximum (≈3σ) bounds, not standard deviations.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from vo_eval.config import CameraConfig, SensorConfig

FloatArray = NDArray[np.float64]

Coefficients = tuple[float, float, float]


def depth_quantization_m(z_m: ArrayLike, sensor: SensorConfig) -> FloatArray:
    """Depth quantization step ``Qz = q z²`` (E1).

    Args:
        z_m: depth along the optical axis, any shape, m.
        sensor: supplies ``q = quantization_coeff`` in 1/m.

    Returns:
        ``Qz`` with the shape of ``z_m``, m.
    """
    z = np.asarray(z_m, dtype=np.float64)
    return sensor.quantization_coeff * z**2  # E1


def depth_error_m(z_m: ArrayLike, sensor: SensorConfig) -> FloatArray:
    """Depth error bound ``dz = factor · Qz`` (E2); the defaults give 5.6e-3 z² (2 m → 2.24 cm).

    Args:
        z_m: depth along the optical axis, any shape, m.
        sensor: supplies ``depth_error_factor`` and ``quantization_coeff``.

    Returns:
        ``dz`` with the shape of ``z_m``, m.
    """
    return sensor.depth_error_factor * depth_quantization_m(z_m, sensor)  # E2


def inverse_depth_error(z_m: ArrayLike, sensor: SensorConfig, step_m: float) -> FloatArray:
    """Largest error of one depth reading in inverse depth ``w = 1/z`` (1/m).

    E2 in inverse depth is a constant, ``dz / z² = factor · quantization_coeff``: the
    sensor quantises disparity, which is affine in ``1/z``. Added to it: half a step of
    the stored depth image (``step_m``, e.g. 1/5000 m for TUM's PNGs), i.e.
    ``0.5 step_m / z²``, which is what is left when E2 is set to (almost) exact, as for
    noise-free renders.

    Args:
        z_m: depth, any shape, m.
        sensor: the depth model.
        step_m: the resolution of the stored depth, m (0 for exact values).

    Returns:
        The bound with the shape of ``z_m``, 1/m.
    """
    z = np.asarray(z_m, dtype=np.float64)
    return sensor.depth_error_factor * sensor.quantization_coeff + 0.5 * step_m / z**2


def slope_depth_error_m(
    dz_du: ArrayLike, dz_dv: ArrayLike, sensor: SensorConfig
) -> FloatArray:
    """Depth moved by the feature-localisation error on a sloped surface (SPEC, "Slope
    term"): ``|∂z/∂u| du + |∂z/∂v| dv`` with ``du = dv = pixel_error_px``; 0 when the
    sensor's ``slope_term`` is off (the paper's E2).

    Args:
        dz_du, dz_dv: (N,) local image gradient of depth, m/px.
        sensor: ``pixel_error_px`` and ``slope_term``.

    Returns:
        (N,) m.
    """
    gu: FloatArray = np.abs(np.asarray(dz_du, dtype=np.float64))
    gv: FloatArray = np.abs(np.asarray(dz_dv, dtype=np.float64))
    if not sensor.slope_term:
        return np.zeros(np.broadcast(gu, gv).shape)
    slope: FloatArray = sensor.pixel_error_px * (gu + gv)
    return slope


def location_errors_m(
    xyz_m: ArrayLike,
    camera: CameraConfig,
    sensor: SensorConfig,
    slope_dz_m: ArrayLike = 0.0,
) -> FloatArray:
    """Location error bounds ``[dx, dy, dz]`` of back-projected features (E2, E5, E6).

    E4 applied to the pinhole model E3 ``x = z (u - u0)/fx`` with independent
    errors in z, fx, u0 and u (and y, fy, v0, v likewise), written in x, y, z:
    ``dx² = x² dz²/z² + x² d_fx²/fx² + z² (d_u0² + du²)/fx²``. With the slope term
    ``dz`` is E2's plus ``slope_dz_m`` (:func:`slope_depth_error_m`), in E5/E6 too.

    Args:
        xyz_m: (N, 3) ``[x, y, z]`` in the camera optical frame, m.
        camera: focal lengths ``fx, fy`` in px.
        sensor: calibration uncertainties in px and the depth model.
        slope_dz_m: (N,) or scalar depth error from the surface slope, m (0: the paper).

    Returns:
        (N, 3) ``[dx, dy, dz]`` in m; NaN rows where z is not a positive finite depth.
    """
    p = np.asarray(xyz_m, dtype=np.float64).reshape(-1, 3)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    # Non-positive depth has no back-projection: mark it NaN rather than divide by it.
    z = np.where(z > 0.0, z, np.nan)
    dz = depth_error_m(z, sensor) + np.asarray(slope_dz_m, dtype=np.float64)  # E2 (+ slope)
    du2 = sensor.pixel_error_px**2
    dx = np.sqrt(  # E5
        (x * dz / z) ** 2
        + (x * sensor.d_fx_px / camera.fx) ** 2
        + z**2 * (sensor.d_u0_px**2 + du2) / camera.fx**2
    )
    dy = np.sqrt(  # E6
        (y * dz / z) ** 2
        + (y * sensor.d_fy_px / camera.fy) ** 2
        + z**2 * (sensor.d_v0_px**2 + du2) / camera.fy**2
    )
    return np.stack([dx, dy, dz], axis=1)


def e7_e8_coefficients(
    sensor: SensorConfig, fx: float, fy: float, *, length_unit_m: float = 1.0
) -> tuple[Coefficients, Coefficients]:
    """The coefficients of E7/E8: ``dx² = a z²x² + b x² + c z²`` (and ``dy`` with y, fy).

    E5 with ``dz = k z²`` (``k = factor · quantization_coeff``) becomes
    ``a = k²``, ``b = (d_fx/fx)²``, ``c = (d_u0² + du²)/fx²``. ``b`` and ``c`` are
    dimensionless; ``a`` has units 1/length², so in a length unit of
    ``length_unit_m`` metres it is ``k² · length_unit_m²``. Pass
    ``length_unit_m=0.01`` for the paper's centimetres (its 3.1e-9 is 3.1e-5 /m²).

    Args:
        sensor: depth model and calibration uncertainties (px).
        fx: horizontal focal length, px.
        fy: vertical focal length, px.
        length_unit_m: the length unit of ``a``, in metres.

    Returns:
        ``((a, b, c) for dx, (a, b, c) for dy)``.
    """
    k = sensor.depth_error_factor * sensor.quantization_coeff  # E2 slope, 1/m
    a = k**2 * length_unit_m**2
    du2 = sensor.pixel_error_px**2
    ex = (a, (sensor.d_fx_px / fx) ** 2, (sensor.d_u0_px**2 + du2) / fx**2)  # E7
    ey = (a, (sensor.d_fy_px / fy) ** 2, (sensor.d_v0_px**2 + du2) / fy**2)  # E8
    return ex, ey
