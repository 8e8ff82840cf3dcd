"""Mutation testing of the evaluation's equations: would the tests catch a wrong formula?

Each mutation is a plausible mistake in one equation (a sign, a missing ``abs``, the
paper's misprint, a unit, an index shifted by one frame) or a check of the input left
out (one that would let a wrong number through), written as a text patch
``old → new`` that must match exactly once. For each, the package and its tests are
copied to a temporary folder, the patch is applied to the copy (the working tree is
never touched), and the test files named for it run against the copy (``PYTHONPATH``
puts the copy first; the script checks that ``vo_eval`` and ``vo_eval.cli`` import from
it). A mutation is *caught* when a test fails, *survived* when all pass; the first
failing test is reported.

    python benchmarks/mutations.py [--only E26] [--list] [--jobs 2] [--every-failure]

Exit status 1 when a mutation survives or does not apply (the source moved on: update
its ``old`` text).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Mutation:
    """One wrong formula: ``old`` (exactly once in ``path``) becomes ``new``."""

    name: str
    path: str
    old: str
    new: str
    tests: tuple[str, ...]


EV, BO, KI, SE, CO = (
    "vo_eval/eval/evaluation.py", "vo_eval/vo/bounds.py", "vo_eval/vo/kinematics.py",
    "vo_eval/vo/sensor.py", "vo_eval/vo/combine.py",
)
T_EV, T_BO, T_KI, T_SE, T_CO = (
    "tests/test_evaluation.py", "tests/test_bounds.py", "tests/test_kinematics.py",
    "tests/test_sensor.py", "tests/test_combine.py",
)
T_GT, T_MA = "tests/test_groundtruth.py", "tests/test_matching.py"
T_DAMAGE = "tests/test_mcap_reader_damage.py"
T_SAMPLE = "tests/test_cli_run.py::test_shipped_sample_end_to_end"
T_STAMPS = "tests/test_cli_run.py::test_stamps_agree_exactly_in_frames_series_and_mcap"

MUTATIONS: tuple[Mutation, ...] = (
    # --- the list: pass the relevant test files on main
    Mutation("heading fit and bound against signed Θ_gt, not Ψ_gt = Σ|Δψ|", EV,
             "heading_note, series.Psi_gt_rad, series.e_h_rad,",
             "heading_note, series.Theta_gt_rad, series.e_h_rad,", (T_EV,)),
    Mutation("heading bound divided by Θ_gt(n)", EV,
             "series.Psi_gt_rad, series.e_h_rad, d_theta12_final_rad\n    )",
             "series.Psi_gt_rad, series.e_h_rad,\n"
             "        d_theta12_final_rad * psi_n / float(series.Theta_gt_rad[-1])\n    )",
             (T_EV,)),
    Mutation("within-bound test without abs", EV,
             "return abs(error_pct) <= bound_pct", "return error_pct <= bound_pct", (T_EV,)),
    Mutation("the CI gate blind to failed trials", "vo_eval/report/check.py",
             "    rows, failed = got.rows, got.failed\n    cases: list[Case] = []",
             "    rows, failed = got.rows, {}\n    cases: list[Case] = []",
             ("tests/test_check.py",)),
    Mutation("a baseline without rows passes everything", "vo_eval/report/check.py",
             "    if not rows:\n        raise ReportError(\n            f\"{path}: 'rows' is empty",
             "    if not rows and False:\n        raise ReportError(\n"
             "            f\"{path}: 'rows' is empty", ("tests/test_check.py",)),
    Mutation("a lost lock still claims within-bound", EV,
             "doubtful > DOUBTFUL_STEP_SHARE * steps", "doubtful > steps",
             (T_EV, "tests/test_prior_turn_onset.py")),
    Mutation("fallback frames' bound share not squared", EV,
             "d2 = np.where(np.isfinite(d_k), d_k, 0.0) ** 2",
             "d2 = np.where(np.isfinite(d_k), d_k, 0.0)", (T_EV,)),
    Mutation("distance % as the final-point ratio, not the slope", EV,
             "distance_error_pct=100.0 * dist.slope,",
             "distance_error_pct=100.0 * dist.final_ratio,", (T_EV,)),
    Mutation("heading % as the final-point ratio, not the slope", EV,
             "heading_error_pct=100.0 * head.slope,",
             "heading_error_pct=100.0 * head.final_ratio,", (T_EV,)),
    Mutation("E26/E27 step window one frame late", EV,
             "return accumulate_bounds(d[idx[0] : idx[-1]])",
             "return accumulate_bounds(d[idx[0] + 1 : idx[-1] + 1])", (T_EV, T_SAMPLE)),
    Mutation("E26/E27 step window one frame early", EV,
             "return accumulate_bounds(d[idx[0] : idx[-1]])",
             "return accumulate_bounds(d[max(idx[0] - 1, 0) : idx[-1] - 1])", (T_EV, T_SAMPLE)),
    Mutation("E26 fed the heading bounds (evaluate_method wiring)", EV,
             "else evaluated_bound(est.d_L_m, valid)",
             "else evaluated_bound(est.d_theta12_rad, valid)", (T_SAMPLE,)),
    Mutation("E34 without abs on θ12", BO,
             "e_l34 = 2.0 * (np.abs(t12) * ex + ez)", "e_l34 = 2.0 * (t12 * ex + ez)", (T_BO,)),
    Mutation("E32 without abs on sin θ12", BO,
             "(np.abs(np.sin(t12)) * ex", "(np.sin(t12) * ex", (T_BO,)),
    Mutation("E42 divided by z_{k−1}, not z_k", BO,
             "2.0 * ex / np.abs(z1)", "2.0 * ex / np.abs(z0)", (T_BO,)),
    # --- E12–E15: the 1-pt solution and the pose
    Mutation("E12 θ12 = θ1 − π/2", KI,
             "theta12 = 2.0 * theta1 - np.pi  # E12", "theta12 = theta1 - np.pi / 2.0  # E12",
             (T_KI,)),
    Mutation("E12 L with + sin θ12 x_k", KI,
             "l_e12 = (z0 - s12 * x1 - c12 * z1) / s1", "l_e12 = (z0 + s12 * x1 - c12 * z1) / s1",
             (T_KI,)),
    Mutation("E13 arctan of the ratio (wrong branch)", KI,
             "np.arctan2(num, x0 - x1)", "np.arctan(num / (x0 - x1))", (T_KI,)),
    Mutation("E13 with x_k − x_{k−1}", KI,
             "np.arctan2(num, x0 - x1)", "np.arctan2(num, x1 - x0)", (T_KI,)),
    Mutation("E14 with − sin θ12 z_k", KI,
             "l_e14 = (x0 + s12 * z1 - c12 * x1) / c1", "l_e14 = (x0 - s12 * z1 - c12 * x1) / c1",
             (T_KI,)),
    Mutation("E15 chord along the end heading", KI,
             "mid = heading[:-1] + dth / 2.0", "mid = heading[1:]", (T_KI,)),
    Mutation("E15 chord along the start heading", KI,
             "mid = heading[:-1] + dth / 2.0", "mid = heading[:-1]", (T_KI,)),
    Mutation("E15 X with + L sin", KI,
             "np.cumsum(-dl * np.sin(mid))", "np.cumsum(dl * np.sin(mid))", (T_KI,)),
    Mutation("E18 x with − L̂ sin(θ̂/2)", KI,
             "xs = prev[:, 0] + L * np.sin(t / 2.0)", "xs = prev[:, 0] - L * np.sin(t / 2.0)",
             (T_KI,)),
    # --- E23–E27: correct-match bounds and their accumulation
    Mutation("E23 as printed (tan θ1, not tan² θ1)", BO,
             "+ b**2 * (e0[:, 0] ** 2 + e1[:, 0] ** 2)",
             "+ np.abs(a * b) * (e0[:, 0] ** 2 + e1[:, 0] ** 2)", (T_BO,)),
    Mutation("E23 with dz and dx swapped", BO,
             "a**2 * (e0[:, 1] ** 2 + e1[:, 1] ** 2) + b**2 * (e0[:, 0] ** 2 + e1[:, 0] ** 2)",
             "b**2 * (e0[:, 1] ** 2 + e1[:, 1] ** 2) + a**2 * (e0[:, 0] ** 2 + e1[:, 0] ** 2)",
             (T_BO,)),
    Mutation("E24 ∂L/∂x_{k−1} without the θ1 term (printed E24)", BO,
             "return c1 - h * s1 / rho, s1", "return c1, s1", (T_BO,)),
    Mutation("E24 ∂L/∂z_k with − H cos θ1 / ρ", BO,
             "-s1 + h * c1 / rho", "-s1 - h * c1 / rho", (T_BO,)),
    Mutation("E25 dθ12 = dθ1", BO,
             "d_theta12=2.0 * d_theta1", "d_theta12=d_theta1", (T_BO,)),
    Mutation("E26 linear sum, not root-sum-square", BO,
             "return float(np.sqrt(np.sum(d**2)))", "return float(np.sum(np.abs(d)))", (T_BO,)),
    Mutation("E26 RMS (mean), not root-sum-square", BO,
             "return float(np.sqrt(np.sum(d**2)))", "return float(np.sqrt(np.mean(d**2)))",
             (T_BO,)),
    Mutation("E26 fill ignored for frames without a bound", BO,
             "d = np.where(finite, d, 0.0 if fill is None else fill)",
             "d = np.where(finite, d, 0.0)", (T_BO,)),
    # --- E28–E42: incorrect matches
    Mutation("E28 signed, not |L_ii − L_ij|", BO,
             "e_l = np.abs(ii.L_m - ij.L_m)", "e_l = ii.L_m - ij.L_m", (T_BO,)),
    Mutation("E29 signed, not |θ12,ii − θ12,ij|", BO,
             "e_theta = np.abs(ii.theta12 - ij.theta12)", "e_theta = ii.theta12 - ij.theta12",
             (T_BO,)),
    Mutation("E35 over an ε box, not the 2ε of E31", BO,
             "[1.0], [1.0]]) * 2.0 * ex\n    dzj = np.array([[-1.0], [1.0], [-1.0], [1.0]]) * 2.0",
             "[1.0], [1.0]]) * ex\n    dzj = np.array([[-1.0], [1.0], [-1.0], [1.0]]) * 1.0",
             (T_BO,)),
    Mutation("E35 with the printed denominator u1u2 + v1v2", BO,
             "dot = b * (b + dzj) + a * (a - dxj)", "dot = b * a + (b + dzj) * (a - dxj)",
             (T_BO,)),
    Mutation("E35 numerator with + a Δz", BO,
             "cross = -b * dxj - a * dzj", "cross = -b * dxj + a * dzj", (T_BO,)),
    Mutation("E39 with 2 for 4", BO,
             "4.0 * (ex * s + ez * xs) / den", "2.0 * (ex * s + ez * xs) / den", (T_BO,)),
    # --- E44/E45 and the other weightings
    Mutation("E44/E45 reversed (worst match weight 1)", CO,
             "return (inv - inv.min()) / span, False", "return (inv.max() - inv) / span, False",
             (T_CO,)),
    Mutation("E44/E45 linear in d, not in 1/d", CO,
             "inv = 1.0 / d_arr", "inv = -d_arr", (T_CO,)),
    Mutation("inverse variance with 1/d, not 1/d²", CO,
             "return (d.min() / d) ** 2, False", "return d.min() / d, False", (T_CO,)),
    Mutation("frame bound dL_k as the weighted mean, not the mean", CO,
             "d_L_m=float(np.mean(dln))", "d_L_m=float(np.sum(w_ln * dln) / np.sum(w_ln))",
             (T_CO,)),
    # --- units
    Mutation("E1 coefficient left in cm (1.4e-5 /cm used as /m)", "vo_eval/config.py",
             "quantization_coeff: float = 1.4e-3", "quantization_coeff: float = 1.4e-5", (T_SE,)),
    Mutation("E1 Qz = q z, not q z²", SE,
             "return sensor.quantization_coeff * z**2  # E1",
             "return sensor.quantization_coeff * z  # E1", (T_SE,)),
    Mutation("E2 without its factor 4", SE,
             "return sensor.depth_error_factor * depth_quantization_m(z_m, sensor)",
             "return depth_quantization_m(z_m, sensor)", (T_SE,)),
    Mutation("E5 without the pixel error", SE,
             "z**2 * (sensor.d_u0_px**2 + du2) / camera.fx**2",
             "z**2 * sensor.d_u0_px**2 / camera.fx**2", (T_SE,)),
    Mutation("E6 divided by fx, not fy", SE,
             "z**2 * (sensor.d_v0_px**2 + du2) / camera.fy**2",
             "z**2 * (sensor.d_v0_px**2 + du2) / camera.fx**2", (T_SE,)),
    Mutation("E3 x about v0, not u0", "vo_eval/vo/features.py",
             "x = z_m * (uv_px[:, 0] - camera.cx) / camera.fx",
             "x = z_m * (uv_px[:, 0] - camera.cy) / camera.fx", ("tests/test_features.py",)),
    Mutation("E7/E8 a converted with the unit, not its square", SE,
             "a = k**2 * length_unit_m**2", "a = k**2 * length_unit_m", (T_SE,)),
    Mutation("bounds not in percent", EV,
             "100.0 * final_bound / float(truth[-1])", "final_bound / float(truth[-1])",
             (T_EV,)),
    Mutation("RPE span in µs, not ns", "vo_eval/eval/standard_metrics.py",
             "span_s = (t[j] - t[i]).astype(np.float64) * 1e-9",
             "span_s = (t[j] - t[i]).astype(np.float64) * 1e-6", (T_EV,)),
    Mutation("series stamps as float64 (item 6)", "vo_eval/runner.py",
             '{"stamp_ns": track.stamp_ns,',
             '{"stamp_ns": track.stamp_ns.astype(np.float64),',
             (T_STAMPS,)),
    # --- E19–E22: prior box and region
    Mutation("E19 α = θ̂ − θ12", "vo_eval/vo/matching.py",
             "alpha = np.asarray(theta12_rad, dtype=np.float64) - np.asarray(theta_hat, "
             "dtype=np.float64)",
             "alpha = np.asarray(theta_hat, dtype=np.float64) - np.asarray(theta12_rad, "
             "dtype=np.float64)", (T_MA,)),
    Mutation("E20/E21 read as α − θ̂/2", "vo_eval/vo/matching.py",
             "half = (a - t) / 2.0", "half = a - t / 2.0", (T_MA,)),
    Mutation("E22 K_B applied to dx only", "vo_eval/vo/matching.py",
             "eps_x = k_b * (err[:, 0] + disp[:, 0])", "eps_x = k_b * err[:, 0] + disp[:, 0]",
             (T_MA,)),
    # --- evaluation series and ground-truth noise (item 5)
    Mutation("Ψ_gt = Σ Δψ, not Σ |Δψ|", EV,
             "Psi_gt_rad=cum(np.abs(d_psi))", "Psi_gt_rad=cum(d_psi)", (T_EV,)),
    Mutation("zero-intercept slope Σxy/Σy² (x and y swapped)", EV,
             "slope = float(xv @ yv) / sxx", "slope = float(xv @ yv) / float(yv @ yv)", (T_EV,)),
    Mutation("noise check without its factor", EV,
             "if factor > 0.0 and total < factor * noise:", "if factor > 0.0 and total < noise:",
             (T_EV,)),
    Mutation("noise path with the half-normal mean for 2-D steps", "vo_eval/eval/groundtruth.py",
             "np.sqrt(np.pi / 2.0) * sigma_xy", "np.sqrt(2.0 / np.pi) * sigma_xy", (T_GT,)),
    Mutation("noise σ² as mean r², not Σ r² / Σ E[r²]/σ²", "vo_eval/eval/groundtruth.py",
             "return float(np.sqrt(np.sum(r2[keep]) / np.sum(expected[keep])))",
             "return float(np.sqrt(np.mean(r2[keep])))", (T_GT,)),
    Mutation("Savitzky–Golay edges fitted one sample in", "vo_eval/eval/filters.py",
             "ends = (columns[:window],", "ends = (columns[1 : window + 1],",
             ("tests/test_filters.py",)),
    Mutation("the smoothing's edge fits read the grid one sample in", "vo_eval/eval/groundtruth.py",
             "first, last = grid[:window],", "first, last = grid[1 : window + 1],",
             ("tests/test_groundtruth.py", "tests/test_evaluation.py")),
    Mutation("cross-correlation read one lag late", "vo_eval/eval/filters.py",
             "nfft)[n - 1 : size]", "nfft)[n : size + 1]", ("tests/test_filters.py",)),
    Mutation("a PNG's zlib stream left to libpng (a wrong checksum only warns)",
             "vo_eval/io/images.py", "stored = checked_png(data, layout)",
             "stored = bytearray(data)", ("tests/test_png.py",)),
    Mutation("a PNG's image data inflated without a bound (a zlib bomb)", "vo_eval/io/png.py",
             "inflater.decompress(stream, need + 1)", "inflater.decompress(stream)",
             ("tests/test_png.py",)),
    Mutation("inspect --check reads nothing back", "vo_eval/io/ros/inspect.py",
             "read_back = _read_back(log, stats, Path(path)) if check else None",
             "read_back = sum(s.count for s in stats) if check else None",
             ("tests/test_inspect_check.py",)),
    Mutation("a PNG row's undefined filter type left to libpng", "vo_eval/io/png.py",
             "if types.size and int(types.max()) > 4:", "if types.size and int(types.max()) > 255:",
             ("tests/test_png.py",)),
    Mutation("IDAT chunks apart taken as one stream", "vo_eval/io/png.py",
             'if kind == "IDAT" and "IDAT" in seen and last != "IDAT":',
             'if kind == "IDAT" and "IDAT" in seen and last == "XXXX":',
             ("tests/test_png.py",)),
    Mutation("the box never recentred on its matches' median", "vo_eval/vo/odometry.py",
             "for _ in range(cfg.matching.prior_recentre_steps):", "for _ in range(0):",
             ("tests/test_odometry.py", "tests/test_prior_speed_change.py")),
    Mutation("tracked matches recentred too", "vo_eval/vo/odometry.py",
             "if cfg.matching.correspondence is not Correspondence.REDETECT:\n        return tried",
             "if False:\n        return tried", ("tests/test_prior_speed_change.py",)),
    Mutation("the box recentred on a lost lock's chance matches", "vo_eval/vo/odometry.py",
             "if tried.usable < max(cfg.prior.min_matches, 1):", "if not tried.usable:",
             ("tests/test_odometry.py",)),
    Mutation("a tRNS longer than the palette handed on to libpng", "vo_eval/io/png.py",
             'return "PLTE" in seen and 0 < length <= colours',
             'return "PLTE" in seen and 0 < length', ("tests/test_png.py",)),
    Mutation("every ancillary chunk handed on to libpng", "vo_eval/io/png.py",
             "elif kind in _HANDED_ON and _read_by_libpng(kind, length, ihdr, seen, colours):",
             "elif kind != \"IHDR\":", ("tests/test_png.py",)),
    Mutation("an interlaced PNG's size taken as one pass", "vo_eval/io/png.py",
             "for x0, y0, dx, dy in _ADAM7 if interlace else",
             "for x0, y0, dx, dy in () if interlace else",
             ("tests/test_png.py",)),
    Mutation("a failed row beside its trial's own rows passes the gate", "vo_eval/report/check.py",
             "if not in_base or any(t == trial for t, _ in rows):", "if not in_base:",
             ("tests/test_check.py",)),
    Mutation("a baseline's repeated key read as its last value", "vo_eval/report/check.py",
             "doc = json.load(fh, object_pairs_hook=_unique_keys)", "doc = json.load(fh)",
             ("tests/test_check.py",)),
    Mutation("rows of a log cut short pass the gate", "vo_eval/io/summary.py",
             "truncated.add(key)", "pass", ("tests/test_check.py",)),
    Mutation("report draws a trial's cut series.csv", "vo_eval/report/trial_tables.py",
             "if len(paper) and len(table) != int(paper.iloc[0]):", "if False:",
             ("tests/test_hostile_inputs.py",)),
    Mutation("a bound claimed on a ground truth faster than any robot", EV,
             "    if ref.implausible and (", "    if False and (",
             ("tests/test_hostile_inputs.py",)),
    # --- what a log holds, checked as a folder's is (a silently wrong number otherwise)
    Mutation("MCAP chunk CRC not checked", "vo_eval/io/ros/mcap_log.py",
             "crc = zlib.crc32(data) if chunk.uncompressed_crc else 0",
             "crc = chunk.uncompressed_crc", (T_DAMAGE,)),
    Mutation("a frame of another size run with the first frame's intrinsics", "vo_eval/runner.py",
             "if frame.bgr.shape[:2] != size:", "if False:",
             ("tests/test_tum.py::test_a_frame_of_another_size_stops_the_trial_by_name",)),
    Mutation("two images with one stamp in a log accepted", "vo_eval/io/ros/source.py",
             "if same.size:  # a TUM folder's", "if False:  # a TUM folder's", (T_DAMAGE,)),
    Mutation("a header nanosec of 10^9 or more read as a time", "vo_eval/io/ros/fields.py",
             "if not 0 <= nanosec < 1_000_000_000:", "if False:", (T_DAMAGE,)),
    Mutation("a CameraInfo of other intrinsics mid-log accepted", "vo_eval/io/ros/images.py",
             "        if changed:", "        if False:", ("tests/test_mcap_reader.py",)),
    Mutation("a CameraInfo whose header alone differs is not decoded: compared whole",
             "vo_eval/io/ros/images.py", "    return data[end:] if end <= len(data) else None",
             "    return data", ("tests/test_mcap_reader.py",)),
    Mutation("a usage error printed in click's four lines", "cli/__init__.py",
             "            code = super().main(args, prog_name, complete_var, False, **extra)",
             "            code = super().main(args, prog_name, complete_var, True, **extra)",
             ("tests/test_cli_startup.py",)),
    Mutation("a log cut before any message asks for a topic", "vo_eval/io/ros/source.py",
             "            if log.truncation and not log.types():", "            if False:",
             ("tests/test_hostile_inputs.py::test_a_cut_bag_is_marked_and_noted_in_the_summary",)),
    Mutation("repeated pose stamps of other poses noted as plain repeats",
             "vo_eval/io/ros/poses.py", "    if not other.any():", "    if True:",
             ("tests/test_tf_chain.py",)),
    Mutation("a JPEG decoded leniently: damaged scan data filled grey", "vo_eval/io/images.py",
             'img = simplejpeg.decode_jpeg(data, "GRAY" if grey else "BGR", strict=strict)',
             'img = simplejpeg.decode_jpeg(data, "GRAY" if grey else "BGR", strict=False)',
             ("tests/test_images.py",)),
    Mutation("a folder both TUM and rosbag2 read as the TUM folder", "vo_eval/io/source.py",
             "    if len(found) > 1:", "    if False:", ("tests/test_rosbags_log.py",)),
    Mutation("convert tum on a folder both TUM and rosbag2 refused", "vo_eval/io/convert.py",
             "    with open_source(Path(src), cfg, topics, kinds) as source:",
             "    with open_source(Path(src), cfg, topics) as source:",
             ("tests/test_rosbags_log.py",)),
    Mutation("a folder of both kinds among trials stops the run instead of failing its row",
             "vo_eval/io/source.py",
             "        return reader_for(path) is not None\n"
             "    except InputError:\n        return True",
             "        return reader_for(path) is not None\n    except InputError:\n        raise",
             ("tests/test_rosbags_log.py",)),
    Mutation("a JPEG of a sampling TurboJPEG cannot name refused", "vo_eval/io/images.py",
             "        if not strict or _UNKNOWN_SAMPLING in str(exc):", "        if not strict:",
             ("tests/test_images.py",)),
    Mutation("an EXIF orientation applied where OpenCV decodes the file as it came",
             "vo_eval/io/images.py",
             "        flags |= cv2.IMREAD_IGNORE_ORIENTATION", "        pass",
             ("tests/test_images.py",)),
    Mutation("0xFF padding after a JPEG's end marker read as a cut file", "vo_eval/io/images.py",
             '    if not data.rstrip(b"\\x00\\xff").endswith(_JPEG_EOI):',
             '    if not data.rstrip(b"\\x00").endswith(_JPEG_EOI):', ("tests/test_images.py",)),
    Mutation("a manifest's set named as --set", "vo_eval/config.py",
             "        override_layer(text, origins[i] if i < len(origins) else None)",
             "        override_layer(text, None)", ("tests/test_manifest.py",)),
    Mutation("a trial run in the run's process leaves pandas to the end of the run",
             "vo_eval/app/run.py",
             "        later = functools.partial(_later_imports, figures, writing)",
             "        later = functools.partial(_later_imports, figures, False)",
             ("tests/test_cli_startup.py",)),
    Mutation("the run's process imports nothing while its workers run", "vo_eval/app/run.py",
             "            loading = None if isinstance(executor, SerialExecutor) else",
             "            loading = None if True else", ("tests/test_run_parallel.py",)),
    Mutation("the derived tables replaced one by one", "vo_eval/io/files.py",
             "                fh.write(data)\n"
             "        for (path, _), tmp in zip(files, temps, strict=True):\n"
             "            os.replace(tmp, path)",
             "                fh.write(data)\n"
             "            os.replace(tmp, path)", ("tests/test_report_tables.py",)),
    Mutation("a chunk's size claim left unchecked", "vo_eval/io/ros/mcap_log.py",
             "    if len(data) != chunk.uncompressed_size:",
             "    if len(data) != len(data):", ("tests/test_mcap_reader_damage.py",)),
    Mutation("an lz4 chunk decompressed into a buffer of the limit", "vo_eval/io/ros/mcap_log.py",
             "        data = lz4_frame.decompress(chunk.data, max_length=claimed)",
             "        data = lz4_frame.decompress(chunk.data, max_length=_RECORD_LIMIT)",
             ("tests/test_mcap_reader_damage.py",)),
    Mutation("recentring set with tracked correspondences says nothing", "vo_eval/app/plan.py",
             "    if steps and cfg.matching.correspondence is Correspondence.TRACKED:",
             "    if steps and cfg.matching.correspondence is not Correspondence.TRACKED:",
             ("tests/test_run_sweep.py",)),
    Mutation("pandas' missing values looked up in sys.modules", "vo_eval/io/files.py",
             "    kind = type(value)\n",
             "    pd = sys.modules.get(\"pandas\")\n"
             "    if pd is not None and (value is pd.NA or value is pd.NaT):\n"
             "        return True\n"
             "    kind = type(value)\n", ("tests/test_report_tables.py",)),
    Mutation("the noise probes' last fit kept alive into the next", "vo_eval/eval/groundtruth.py",
             "        del fitted, col  #", "        del fitted  #", ("tests/test_groundtruth.py",)),
    Mutation("the noise probes' frames kept through the next smoothing",
             "vo_eval/eval/groundtruth.py", "        del at  #", "        pass  #",
             ("tests/test_groundtruth.py",)),
    Mutation("ATE of the estimate before its alignment", "vo_eval/eval/evaluation.py",
             "rms_distance_m(aligned, gt.xy_m)", "rms_distance_m(est_xy, gt.xy_m)",
             ("tests/test_evaluation.py",)),
    Mutation("RPE's later chunks paired from frame 0", "vo_eval/eval/standard_metrics.py",
             "return i + start, j[i]", "return i, j[i]", ("tests/test_evaluation.py",)),
    Mutation("RPE's mean over the last chunk's pairs", "vo_eval/eval/standard_metrics.py",
             "pairs += i.shape[0]", "pairs = i.shape[0]", ("tests/test_evaluation.py",)),
    Mutation("RPE's pairs all at once", "vo_eval/eval/standard_metrics.py",
             "_RPE_CHUNK = 8192\n", "_RPE_CHUNK = 1 << 40\n", ("tests/test_evaluation.py",)),
)


def _copy(dst: Path) -> Path:
    """The package (with ``cli`` as ``vo_eval/cli``) and its tests under ``dst/repo``;
    ``datasets`` and ``../shared`` are linked, as the tests reach them from the root."""
    repo = dst / "repo"
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    shutil.copytree(ROOT / "vo_eval", repo / "vo_eval", ignore=ignore)
    shutil.copytree(ROOT / "cli", repo / "vo_eval" / "cli", ignore=ignore)
    shutil.copytree(ROOT / "tests", repo / "tests", ignore=ignore)
    shutil.copytree(ROOT / "configs", repo / "configs")
    shutil.copy(ROOT / "pyproject.toml", repo / "pyproject.toml")
    (repo / "datasets").symlink_to(ROOT / "datasets")
    if (ROOT.parent / "shared").exists():
        (dst / "shared").symlink_to(ROOT.parent / "shared")
    return repo


def _env(repo: Path) -> dict[str, str]:
    env = dict(os.environ, PYTHONPATH=str(repo), MPLBACKEND="Agg", PYTHONDONTWRITEBYTECODE="1")
    env.pop("VO_EVAL_REQUIRE_SHARED", None)
    return env


def run(m: Mutation, every_failure: bool = False) -> tuple[str, str]:
    """("caught" | "survived" | "does not apply" | "error", detail): the first failing
    test, or with ``every_failure`` all of them (the files run to the end)."""
    source = (ROOT / m.path).read_text(encoding="utf-8")
    if source.count(m.old) != 1:
        return "does not apply", f"{m.path}: {m.old!r} occurs {source.count(m.old)} times"
    with tempfile.TemporaryDirectory(prefix="vo-eval-mutant-") as tmp:
        repo = _copy(Path(tmp))
        # ``cli`` is copied as ``vo_eval/cli`` (what the installed package imports)
        target = repo / ("vo_eval/" + m.path if m.path.startswith("cli/") else m.path)
        target.write_text(source.replace(m.old, m.new), encoding="utf-8")
        env = _env(repo)
        where = subprocess.run(
            [sys.executable, "-c", "import vo_eval, vo_eval.cli; "
             "print(vo_eval.__file__); print(vo_eval.cli.__file__)"],
            cwd=repo, env=env, capture_output=True, text=True, check=False,
        )
        if where.returncode or any(
            not line.startswith(str(repo)) for line in where.stdout.split()
        ):
            return "error", f"the copy is not what imports: {where.stdout} {where.stderr}"
        proc = subprocess.run(
            [sys.executable, "-m", "pytest", *([] if every_failure else ["-x"]), "-q",
             "-p", "no:cacheprovider", "-rf", *m.tests],
            cwd=repo, env=env, capture_output=True, text=True, check=False,
        )
    if proc.returncode == 0:
        return "survived", ""
    failed = re.findall(r"^FAILED (\S+)", proc.stdout, flags=re.M)
    if proc.returncode == 1 and failed:
        return "caught", ", ".join(failed) if every_failure else failed[0]
    tail = " | ".join(proc.stdout.strip().splitlines()[-3:])
    return "error", f"pytest exit {proc.returncode}: {tail}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--only", default="", help="run the mutations whose name contains this")
    parser.add_argument("--list", action="store_true", help="list the mutations and exit")
    parser.add_argument("--jobs", type=int, default=1, help="mutations run at a time")
    parser.add_argument("--every-failure", action="store_true",
                        help="run each test file to the end and list every failing test")
    args = parser.parse_args()
    chosen = [m for m in MUTATIONS if args.only in m.name]
    if args.list:
        for m in chosen:
            print(f"{m.name}  [{m.path}: {m.old!r} → {m.new!r}]  tests: {', '.join(m.tests)}")
        return
    with ThreadPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        outcomes = list(pool.map(lambda m: run(m, args.every_failure), chosen))
    which = "failing tests" if args.every_failure else "first failing test"
    print(f"| mutation | file | result | {which} |")
    print("|---|---|---|---|")
    for m, (result, detail) in zip(chosen, outcomes, strict=True):
        print(f"| {m.name} | {m.path} | {result} | {detail} |")
    bad = [m.name for m, (result, _) in zip(chosen, outcomes, strict=True) if result != "caught"]
    print(f"\n{len(chosen) - len(bad)}/{len(chosen)} caught")
    if bad:
        print("not caught: " + "; ".join(bad))
        sys.exit(1)


if __name__ == "__main__":
    main()
