"""``summary.md`` of a noise calibration folder (``vo-eval calibrate-noise``).

Rendered from the ``summary.json`` dictionary alone (:func:`vo_eval.app.calibrate.summary_info`),
one function per section: stationarity, depth (E1, E2), raw depth per pixel, pixel
localisation (E5, E6), and the fractions within the predicted bounds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from vo_eval.report.tables import md_row

Info = Mapping[str, Any]


def _pm(e: Mapping[str, Any], scale: float = 1.0, digits: int = 3) -> str:
    """An estimate of ``summary.json`` as ``value ± std (95 % low–high)``."""
    if e["value"] is None:
        return "n/a"
    text = f"{e['value'] * scale:.{digits}g}"
    if e["std"] is not None:
        text += f" ± {e['std'] * scale:.2g}"
    if e["low"] is not None and e["high"] is not None:
        text += f" (95 % {e['low'] * scale:.{digits}g}–{e['high'] * scale:.{digits}g})"
    return text


def _pct(v: float | None) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:.1f} %"


def _opt(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.2f}"


def _intro(info: Info) -> list[str]:
    return [
        f"# Noise calibration: {info['input']}",
        "",
        f"{info['tool']}, Section III-B / Fig. 2 of Fabian & Clayton (2014). Features "
        f"({info['detector']}) back-projected in the camera optical frame and tracked in 3-D "
        f"over {info['frames_used']} of {info['frames']} frames; {info['tracks']} features "
        f"tracked, depths {info['depth_range_m'][0]:.2f}–{info['depth_range_m'][1]:.2f} m.",
    ]


def _stationarity(info: Info) -> list[str]:
    st = info["stationarity"]
    lines = ["## Stationarity", ""]
    if st["by"] == "ground truth":
        lines.append(
            f"Checked by ground truth (averaged over {st['gt_window_s']:g} s): every frame "
            f"of a window within {100 * st['max_translation_m']:g} cm and "
            f"{math.degrees(st['max_rotation_rad']):.2f} deg of the window's first pose."
        )
    else:
        lines.append(
            f"Checked by image differences (no ground truth): mean |Δ| of blurred 1/8-size "
            f"grey thumbnails below {st['max_image_change']:g} grey levels of the window's "
            f"first frame."
        )
    windows = ", ".join(f"frames {a}–{b - 1} ({n})" for a, b, n in st["windows"])
    lines.append(f"Windows used: {windows}.")
    if st["windows_dropped"]:
        lines.append(f"Windows too short to use: {len(st['windows_dropped'])}.")
    if info["frames_without_ground_truth"]:
        lines.append(f"Frames without ground truth near them (left out): "
                     f"{info['frames_without_ground_truth']}.")
    return lines


def _depth(info: Info) -> list[str]:
    fits, conf, cal = info["fits"], info["sensor_configured"], info["sensor_calibrated"]
    dz_conf = conf["depth_error_factor"] * conf["quantization_coeff"]
    rows = [
        ("fitted c, `max dev_z = c z²` at a fixed pixel (robust LSQ, bootstrap)",
         f"{_pm(fits['c_fit'])} /m"),
        (f"bound c holding {100 * info['coverage']:g} % of the features",
         f"{_pm(fits['c_bound'])} /m"),
        (f"configured E2 slope `{conf['depth_error_factor']:g} × {conf['quantization_coeff']:g}`",
         f"{dz_conf:.3g} /m"),
        (f"E1 `Qz = q z²` from the raw steps ({fits['q_steps']['n']} pixels)",
         f"{_pm(fits['q_steps'])} /m (configured {conf['quantization_coeff']:g})"),
        ("calibrated `depth_error_factor` = bound / q", f"{cal['depth_error_factor']:.3g}"),
    ]
    verdict = (
        f"The **{info['tighter']}** model is tighter: " if info["tighter"] != "neither" else
        "Neither model is tighter (the configured slope lies inside the 95 % interval of "
        "the measured bound): "
    )
    return [
        "## Depth (E1, E2)",
        "",
        md_row(("quantity", "value")),
        "|---|---|",
        *(md_row(r) for r in rows),
        "",
        verdict
        + f"E2 slope {info['depth_coeff_calibrated']:.3g} /m calibrated vs "
        f"{info['depth_coeff_configured']:.3g} /m configured "
        f"(at 2 m: {400 * info['depth_coeff_calibrated']:.2f} cm vs "
        f"{400 * info['depth_coeff_configured']:.2f} cm).",
    ]


def _raw_depth(info: Info) -> list[str]:
    raw = info["raw_depth"]
    counts = ", ".join(f"{k}: {v}" for k, v in raw["n_distinct_counts"].items())
    return [
        "## Raw depth per pixel",
        "",
        f"{raw['pixels']} grid pixels with a reading in ≥ 90 % of the frames. Distinct raw "
        f"values per pixel (consecutive disparity levels; the paper saw up to four): "
        f"{counts}; max {raw['n_distinct_max']}, median {raw['n_distinct_median']:g}. Median "
        f"range {raw['range_raw_median']:g} raw units (1/{raw['depth_scale']:g} m) = "
        f"{_opt(raw['range_steps_median'])} quantisation steps Qz of the configured E1.",
    ]


def _pixel(info: Info) -> list[str]:
    fits, conf, cal = info["fits"], info["sensor_configured"], info["sensor_calibrated"]
    return [
        "## Pixel localisation (E5, E6)",
        "",
        f"du = dv from the lateral deviations left after removing the depth part "
        f"(`Δx − x/z·Δz = z/fx·Δu`): {_pct(info['pixel_jitter_fraction'])} of the features "
        f"moved by half a pixel or more; typical (robust) {_pm(fits['du_fit'])} px, "
        f"{100 * info['coverage']:g} % bound {_pm(fits['du_bound'])} px; calibrated "
        f"pixel_error_px = {cal['pixel_error_px']:.3g} "
        f"(configured {conf['pixel_error_px']:g}). The calibration terms d_fx, d_u0, d_fy, "
        f"d_v0 are constant at rest and cannot be measured here; they are kept as configured.",
    ]


def _within(info: Info) -> list[str]:
    lines = [
        "## Within the predicted bounds (E5, E6, E2 at each feature's mean location)",
        "",
        md_row(("model", "x", "y", "z", "all three", "z at a fixed pixel")),
        "|---|---|---|---|---|---|",
    ]
    for name in ("configured", "calibrated"):
        w = info[f"within_{name}"]
        lines.append(md_row((name, *(_pct(w[k]) for k in ("x", "y", "z", "all", "z_fixed")))))
    return [
        *lines,
        "",
        "x, y, z: every observation of a track, as the VO sees it (Fig. 2). The depth "
        "fits use each track's most frequent pixel only: when the detector jumps a pixel "
        "on a slanted surface the depth changes with it, which E5/E6's du covers, not E2.",
    ]


def calibration_markdown(info: Info, sensor_file: str) -> str:
    """``summary.md`` from the ``summary.json`` dictionary; ``sensor_file`` is the name of
    the calibrated ``[sensor]`` file beside it."""
    sections = (_intro, _stationarity, _depth, _raw_depth, _pixel, _within)
    lines: list[str] = []
    for section in sections:
        lines += [*section(info), ""]
    lines.append(
        f"Configured model: {info['sensor_configured']['source']}. Calibrated model written "
        f"to `{sensor_file}` (use `vo-eval run DATA --sensor {sensor_file}`)."
    )
    lines += [f"Note: {n}" for n in info["notes"]]
    return "\n".join(lines) + "\n"
