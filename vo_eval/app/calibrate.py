"""``vo-eval calibrate-noise``: a stationary capture in, the measured sensor model out.

Reads a TUM folder or an MCAP, checks that the camera is at rest (ground truth when the
capture has it, else image differences), tracks features and samples raw depth
(:mod:`vo_eval.calibration`), and writes, into a temporary folder renamed into place
only when complete::

    <out>/
      calibration.csv    one row per tracked feature: mean location, max deviation and
                         std per axis, predicted bounds (configured, calibrated), du/dv
      depth_pixels.csv   raw depth per grid pixel: distinct values, spacing, range
      sensor.toml        the calibrated [sensor] table (`vo-eval run --sensor` reads it)
      summary.md         what was measured, compared with the configured model
      summary.json       the same numbers for programs (the figures read it)
      figures/           Fig. 2-style deviation plots and the raw depth levels

A moving capture is refused with one line unless ``stationary_windows`` is set, in
which case only its stationary windows are used (and listed in the summary).
"""

from __future__ import annotations

import dataclasses
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from vo_eval import __version__
from vo_eval.calibration.fits import Estimate
from vo_eval.calibration.options import CalibrationOptions
from vo_eval.calibration.raw_depth import (
    PixelStats,
    concat_pixel_stats,
    grid_pixels,
    pixel_depth_statistics,
)
from vo_eval.calibration.stationarity import (
    Change,
    StationarySegmenter,
    Window,
    image_signature,
    pose_at,
)
from vo_eval.calibration.summary import NoiseCalibration, summarise
from vo_eval.calibration.tracking import FeatureTracker, track_statistics
from vo_eval.config import (
    Config,
    Correspondence,
    ExtrinsicConfig,
    SensorConfig,
    config_to_dict,
    load_config,
)
from vo_eval.errors import EvaluationError, InputError
from vo_eval.io.files import ResultsFolder, atomic_write_text
from vo_eval.io.results import write_table_csv
from vo_eval.io.source import input_kinds, is_trial, open_source
from vo_eval.paths import Output, check_io
from vo_eval.report.calibration_summary import calibration_markdown
from vo_eval.sim.config import to_toml
from vo_eval.vo.features import FeatureExtractor

Progress = Callable[[str], None]

CALIBRATION_CSV = "calibration.csv"
PIXELS_CSV = "depth_pixels.csv"
SENSOR_TOML = "sensor.toml"
SUMMARY_MD = "summary.md"
SUMMARY_JSON = "summary.json"
MIN_TRACKS = 10  # fewer tracked features make no fit worth writing down


@dataclass
class CalibrationOutcome:
    """What :func:`calibrate_noise` wrote and measured."""

    path: Path
    out: Path
    result: NoiseCalibration
    frames: int
    stationarity_by: str
    windows_dropped: list[Window] = field(default_factory=list)


def _moving_message(path: Path, by: str, index: int, t_s: float, change: Change,
                    opts: CalibrationOptions) -> str:
    limits = (
        f"{opts.max_translation_m * 100:g} cm / {math.degrees(opts.max_rotation_rad):.2f} deg"
        if by == "ground truth" else f"{opts.max_image_change:g} grey levels"
    )
    return (
        f"{path}: not a stationary capture: by {by}, frame {index} (t = {t_s:.2f} s) has "
        f"moved from frame 0 ({change.describe()}; limit {limits}); record the camera at "
        f"rest, or pass --stationary-windows to use only its stationary windows"
    )


@dataclass
class _Scan:
    """What one pass over the frames collected."""

    seg: StationarySegmenter
    tracker: FeatureTracker
    raw_by_window: dict[int, list[NDArray[np.uint16]]]
    grid: tuple[NDArray[np.int64], NDArray[np.int64]]
    frames: int
    by: str
    skipped: list[int]
    detected: int  # features detected, all frames
    kept: int  # ... with a valid depth
    cfg: Config  # with the log's intrinsics when it has them
    notes: list[str]


def _scan(
    path: Path, cfg: Config, opts: CalibrationOptions, stationary_windows: bool,
    progress: Progress,
) -> _Scan:
    """One pass over the frames: stationarity, features, raw depth at the grid."""
    seg = StationarySegmenter(opts)
    tracker = FeatureTracker(opts)
    notes: list[str] = []
    raw_by_window: dict[int, list[NDArray[np.uint16]]] = {}
    grid: tuple[NDArray[np.int64], NDArray[np.int64]] | None = None
    skipped: list[int] = []
    n = detected = kept = 0
    t0_ns: int | None = None
    with open_source(path, cfg) as source:
        logged = source.camera()
        if logged is not None and logged != cfg.camera:
            # As `vo-eval run` does: a log's CameraInfo is the calibration it was taken with.
            notes.append(
                f"intrinsics from the log's CameraInfo override the config: fx {logged.fx:g}, "
                f"fy {logged.fy:g}, cx {logged.cx:g}, cy {logged.cy:g}"
            )
            cfg = dataclasses.replace(cfg, camera=logged)
        # Features in the camera optical frame: E5/E6 are written there.
        # One depth reading per feature: the per-reading noise is what E2 models.
        extractor = FeatureExtractor(
            cfg.features, cfg.camera, cfg.sensor, ExtrinsicConfig(), Correspondence.REDETECT
        )
        scale = cfg.camera.depth_scale
        gt = source.ground_truth()
        use_gt = gt is not None and len(gt) >= 2
        by = "ground truth" if use_gt else "image differences"
        progress(f"{path}: {len(source)} frames; stationarity by {by}")
        for index, frame in enumerate(source.frames()):
            n = index + 1
            t0_ns = frame.stamp_ns if t0_ns is None else t0_ns
            if use_gt:
                assert gt is not None
                pose = pose_at(gt.stamp_ns, gt.position_m, gt.quat_xyzw, frame.stamp_ns,
                               opts.gt_window_s)
                if pose is None:
                    skipped.append(index)
                    continue
                change = seg.push_pose(index, *pose)
            else:
                change = seg.push_image(index, image_signature(frame.bgr))
            if change is not None and not stationary_windows:
                t_s = (frame.stamp_ns - t0_ns) * 1e-9
                raise InputError(_moving_message(path, by, index, t_s, change, opts))
            window = seg.window_index
            feats = extractor(frame.bgr, frame.depth_m)
            detected += feats.n_detected
            kept += len(feats)
            h, w = frame.depth_m.shape
            col = np.clip(np.rint(feats.uv_px[:, 0]).astype(np.intp), 0, w - 1)
            row = np.clip(np.rint(feats.uv_px[:, 1]).astype(np.intp), 0, h - 1)
            raw_f = np.rint(frame.depth_m[row, col].astype(np.float64) * scale).astype(np.int64)
            tracker.push(index, window, feats, raw_f)
            if grid is None:
                grid = grid_pixels(w, h, opts.grid_step_px)
            d = np.nan_to_num(frame.depth_m[grid[0], grid[1]], nan=0.0).astype(np.float64)
            raw_g = np.clip(np.rint(d * scale), 0, 65535).astype(np.uint16)
            raw_by_window.setdefault(window, []).append(raw_g)
            if n % 100 == 0:
                progress(f"  {n} frames")
    if grid is None:
        raise InputError(f"{path}: no frame could be judged (no ground truth near any frame)")
    return _Scan(seg, tracker, raw_by_window, grid, n, by, skipped, detected, kept, cfg, notes)


def calibrate_noise(
    path: Path,
    out: Path,
    config_paths: Sequence[Path] = (),
    overrides: Sequence[str] = (),
    sensor: Path | None = None,
    stationary_windows: bool = False,
    force: bool = False,
    options: CalibrationOptions | None = None,
    figures: bool = True,
    progress: Progress | None = None,
    argv: Sequence[str] = (),
) -> CalibrationOutcome:
    """Measure the sensor noise of the stationary capture ``path`` and write ``out``.

    Args:
        path: a TUM RGB-D folder or a log (:data:`vo_eval.io.source.READERS`), recorded
            with the camera at rest.
        out: results folder; refused when it exists and is not empty, unless ``force``.
        config_paths, overrides, sensor: the configured model, as ``vo-eval run`` takes
            it (the capture's own ``vo-eval.toml`` lies below them).
        stationary_windows: use the stationary windows of a moving capture instead of
            refusing it.
        options: thresholds and fit settings.

    Raises:
        InputError: the capture is moving (and ``stationary_windows`` is off), has no
            stationary window long enough, or cannot be read.
        EvaluationError: too few features could be tracked.
    """
    opts = options or CalibrationOptions()
    say = progress or (lambda _m: None)
    path = Path(path)
    check_io(
        [("CAPTURE", path), *(("--config", p) for p in config_paths),
         *([("--sensor", sensor)] if sensor is not None else [])],
        [Output("--out", Path(out), folder=True)],
    )
    if not is_trial(path):
        raise InputError(f"{path}: not {input_kinds()}")
    cfg = load_config(config_paths, overrides, dataset_dir=path if path.is_dir() else None,
                      sensor=sensor)
    with ResultsFolder(Path(out), force) as dest:
        tmp = dest.tmp
        scan = _scan(path, cfg, opts, stationary_windows, say)
        cfg, by, skipped, grid = scan.cfg, scan.by, scan.skipped, scan.grid
        all_windows = scan.seg.windows()
        used = tuple(w for w in all_windows if len(w) >= opts.min_window_frames)
        dropped = [w for w in all_windows if len(w) < opts.min_window_frames]
        if not used:
            longest = max((len(w) for w in all_windows), default=0)
            raise InputError(
                f"{path}: no stationary window of at least {opts.min_window_frames} frames "
                f"(longest {longest}) by {by}"
            )
        index_of = {w.start: i for i, w in enumerate(all_windows)}
        frames_of = {index_of[w.start]: len(w) for w in used}
        tracks = track_statistics(scan.tracker.observations(), frames_of, cfg.camera,
                                  opts.min_track_fraction)
        if len(tracks) < MIN_TRACKS:
            sensor_cfg, judged = cfg.sensor, max(sum(len(w) for w in all_windows), 1)
            raise EvaluationError(
                f"{path}: only {len(tracks)} features were tracked through their stationary "
                f"window (need {MIN_TRACKS}); per frame {scan.detected / judged:.0f} were "
                f"detected and {scan.kept / judged:.0f} had a depth in "
                f"[{sensor_cfg.depth_min_m:g}, {sensor_cfg.depth_max_m:g}] m "
                f"(camera.depth_scale = {cfg.camera.depth_scale:g} raw units per m)"
            )
        pixels = concat_pixel_stats([
            pixel_depth_statistics(np.stack(scan.raw_by_window[i]), grid[0], grid[1], i,
                                   cfg.camera.depth_scale, cfg.sensor)
            for i in sorted(frames_of)
        ])
        if len(pixels.n_distinct) and np.all(pixels.n_distinct <= 1):
            raise EvaluationError(
                f"{path}: each of the {len(pixels.n_distinct)} pixels sampled kept one raw "
                "depth through its stationary window: the frames are copies of each other (a "
                "frozen or duplicated stream?), and a calibration from them would claim a "
                "sensor without noise"
            )
        result = summarise(tracks, pixels, used, cfg.camera, cfg.sensor, opts,
                           source=f"calibrate-noise: {path}", min_tracks=MIN_TRACKS)
        outcome = CalibrationOutcome(path=path, out=Path(out), result=result, frames=scan.frames,
                                     stationarity_by=by, windows_dropped=dropped)
        info = summary_info(outcome, cfg, opts, skipped, argv or sys.argv)
        info["notes"] = scan.notes + info["notes"]
        write_table_csv(tmp / CALIBRATION_CSV, tracks_columns(result))
        write_table_csv(tmp / PIXELS_CSV, pixels_columns(pixels))
        atomic_write_text(tmp / SENSOR_TOML, sensor_toml(result.calibrated, info))
        atomic_write_text(tmp / SUMMARY_JSON, json.dumps(info, indent=2, sort_keys=True) + "\n")
        atomic_write_text(tmp / SUMMARY_MD, calibration_markdown(info, SENSOR_TOML))
        if figures:
            from vo_eval.report.calibration_figures import write_calibration_figures

            write_calibration_figures(tmp)
        dest.commit()
    return outcome


# --------------------------------------------------------------------------- files


def tracks_columns(result: NoiseCalibration) -> dict[str, NDArray[Any]]:
    """``calibration.csv``: one row per tracked feature (lengths in m, pixels in px)."""
    t = result.tracks
    bc, bk = result.bound_configured, result.bound_calibrated
    cols: dict[str, NDArray[Any]] = {
        "track": t.track, "window": t.window, "n_obs": t.n_obs,
        "u_px": t.uv_px[:, 0], "v_px": t.uv_px[:, 1],
        "x_m": t.xyz_m[:, 0], "y_m": t.xyz_m[:, 1], "z_m": t.xyz_m[:, 2],
    }  # fmt: skip
    for i, a in enumerate("xyz"):
        dev = t.max_dev_m[:, i]
        cols |= {f"dev_{a}_m": dev, f"std_{a}_m": t.std_m[:, i],
                 f"bound_{a}_m": bc[:, i], f"within_{a}": dev <= bc[:, i],
                 f"bound_cal_{a}_m": bk[:, i], f"within_cal_{a}": dev <= bk[:, i]}
    return cols | {
        "within": np.all(t.max_dev_m <= bc, axis=1),
        "within_cal": np.all(t.max_dev_m <= bk, axis=1),
        "n_fixed": t.n_fixed, "dev_z_fixed_m": t.dev_z_fixed_m, "std_z_fixed_m": t.std_z_fixed_m,
        "du_px": t.pixel_dev_px[:, 0], "dv_px": t.pixel_dev_px[:, 1],
        "n_raw_values": t.n_raw_values,
    }  # fmt: skip


def pixels_columns(p: PixelStats) -> dict[str, NDArray[Any]]:
    """``depth_pixels.csv``: raw depth statistics per grid pixel and window."""
    return {f.name: getattr(p, f.name) for f in dataclasses.fields(PixelStats)}


def sensor_toml(sensor: SensorConfig, info: dict[str, Any]) -> str:
    """The ``[sensor]`` table of the calibrated model, every key of :class:`SensorConfig`,
    under a comment saying where it came from."""
    fits = info["fits"]
    comment = [
        f"vo-eval {__version__} calibrate-noise: {info['input']}",
        f"{info['tracks']} features tracked over {info['frames_used']} stationary frames.",
        f"E2 slope depth_error_factor * quantization_coeff = {fits['c_bound']['value']:.4g} /m:"
        f" the {100 * info['coverage']:g} % bound of the features' maximum depth deviation",
        f"(robust fit of the typical maximum: c = {fits['c_fit']['value']:.4g}"
        f" ± {fits['c_fit']['std']:.2g} /m). Use: vo-eval run DATA --sensor sensor.toml",
    ]
    # The comment right above the table (to_toml's header would leave a blank line).
    return "".join(f"# {line}\n" for line in comment) + to_toml({"sensor": config_to_dict(sensor)})


def _est(e: Estimate) -> dict[str, Any]:
    return {"value": _num(e.value), "std": _num(e.std), "low": _num(e.low), "high": _num(e.high),
            "n": e.n}


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def summary_info(outcome: CalibrationOutcome, cfg: Config, opts: CalibrationOptions,
                 skipped: list[int], argv: Sequence[str]) -> dict[str, Any]:
    """``summary.json``: every number of the summary, the configs and the provenance."""
    r = outcome.result
    px = r.pixels
    counts: list[int] = np.bincount(np.minimum(px.n_distinct, 6), minlength=7)[1:].tolist()
    has_px = len(px) > 0
    conf_c, cal_c = r.configured_depth_coeff, r.calibrated_depth_coeff
    return {
        "tool": f"vo-eval {__version__}",
        "command": list(argv),
        "input": str(outcome.path),
        "frames": outcome.frames,
        "frames_used": int(sum(len(w) for w in r.windows)),
        "frames_without_ground_truth": len(skipped),
        "stationarity": {
            "by": outcome.stationarity_by,
            "max_translation_m": opts.max_translation_m,
            "max_rotation_rad": opts.max_rotation_rad,
            "max_image_change": opts.max_image_change,
            "gt_window_s": opts.gt_window_s,
            "windows": [[w.start, w.stop, len(w)] for w in r.windows],
            "windows_dropped": [[w.start, w.stop, len(w)] for w in outcome.windows_dropped],
        },
        "tracks": len(r.tracks),
        "pixel_jitter_fraction": float(np.mean(np.any(r.tracks.pixel_dev_px >= 0.5, axis=1))),
        "coverage": r.coverage,
        "fits": {
            "c_fit": _est(r.c_fit), "c_bound": _est(r.c_bound), "q_steps": _est(r.q_steps),
            "du_fit": _est(r.du_fit), "du_bound": _est(r.du_bound),
        },
        "depth_coeff_configured": conf_c,
        "depth_coeff_calibrated": cal_c,
        "tighter": _tighter(conf_c, cal_c, r.c_bound),
        "within_configured": vars(r.within_configured),
        "within_calibrated": vars(r.within_calibrated),
        "raw_depth": {
            "pixels": len(px),
            "n_distinct_counts": {
                ("6+" if i == 5 else str(i + 1)): int(c) for i, c in enumerate(counts)
            },
            "n_distinct_max": int(px.n_distinct.max()) if has_px else 0,
            "n_distinct_median": float(np.median(px.n_distinct)) if has_px else None,
            "range_raw_median": _num(float(np.median(px.raw_max - px.raw_min))) if has_px else None,
            "range_steps_median": _num(float(np.nanmedian(px.range_steps))) if has_px else None,
            "depth_scale": cfg.camera.depth_scale,
        },
        "depth_range_m": [_num(float(r.tracks.xyz_m[:, 2].min())),
                          _num(float(r.tracks.xyz_m[:, 2].max()))],
        "sensor_configured": config_to_dict(r.configured),
        "sensor_calibrated": config_to_dict(r.calibrated),
        "camera": config_to_dict(cfg.camera),
        "detector": cfg.features.detector.value,
        "options": {k: v for k, v in vars(opts).items()},
        "notes": list(r.notes),
    }


def _tighter(configured: float, calibrated: float, bound: Estimate) -> str:
    """Which E2 slope is smaller, or "neither" when the configured one lies inside the
    bootstrap 95 % interval of the measured bound (the difference is not measured)."""
    if math.isfinite(bound.low) and bound.low <= configured <= bound.high:
        return "neither"
    return "calibrated" if calibrated < configured else "configured"
