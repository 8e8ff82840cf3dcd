"""Simulator configuration: one TOML file, validated into a frozen :class:`SimConfig`.

Every number the simulator uses lives here, with its unit in the name. The file that
a trial writes (``simulation.toml``) is this config fully resolved, with ``trials = 1``
and the trial's own seed, so that simulating it again gives the same bytes.

Frames: the world is z-up (ROS REP 103); the robot base frame is ROS ``base_link``
(x forward, y left, z up, origin on the floor below the axle midpoint).
Relative paths (textures, a TUM trajectory file) are resolved against the config
file's folder first, then the repository root, and written back absolute.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vo_eval.config import PriorKind, _build, check_ranges, config_to_dict, read_toml
from vo_eval.errors import ConfigError

REPO_ROOT = Path(__file__).resolve().parents[2]
# 2: anti-aliased textures (camera.antialias). A version-1 file reads as version 2 with
# antialias = false unless it says otherwise, so it still renders the same images.
FORMAT_VERSION = 2


class TrajectoryKind(enum.StrEnum):
    """Shape of the planned path."""

    OVAL = "oval"  # two straights and two half circles: the paper's trials
    ROTATE_IN_PLACE = "rotate_in_place"
    STRAIGHT = "straight"
    SLALOM = "slalom"
    STATIONARY = "stationary"
    TUM_FILE = "tum_file"  # any planar path, TUM format, world z-up


class ArcModel(enum.StrEnum):
    """How the robot moves between two frames."""

    CIRCULAR = "circular"  # constant wheel speeds per frame interval: the 1-pt model exactly
    VARYING_WHEEL_SPEEDS = "varying_wheel_speeds"  # speeds ripple inside the interval


@dataclass(frozen=True)
class SimulationConfig:
    """Run-level settings."""

    name: str = "sim"
    seed: int = 0
    trials: int = 1
    fps: float = 30.0
    start_time_s: float = 1700000000.0
    max_frames: int = 0  # 0 = all; a positive value truncates (quick runs)
    lead_in_s: float = 0.5  # stationary before the motion starts
    lead_out_s: float = 0.5  # stationary after it ends


@dataclass(frozen=True)
class TrajectoryConfig:
    """Planned path and the robot's dynamic limits."""

    kind: TrajectoryKind = TrajectoryKind.OVAL
    speed_m_s: float = 0.4  # cruise speed
    max_turn_rate_rad_s: float = 1.0
    accel_m_s2: float = 0.4
    angular_accel_rad_s2: float = 1.0
    curvature_ramp_m: float = 0.3  # curvature changes linearly over this distance
    length_m: float = 10.0  # oval perimeter, straight/slalom length
    oval_straight_m: float = 2.0  # length of each straight of the oval
    rotation_rad: float = 6.283185307179586  # rotate in place: total angle (+ = left)
    rotation_rate_rad_s: float = 0.5
    slalom_amplitude_m: float = 0.4
    slalom_wavelength_m: float = 3.0
    duration_s: float = 5.0  # stationary
    file: str = ""  # tum_file: path to a TUM trajectory of the base frame
    center_in_room: bool = True  # shift the path so its bounding box is centred
    start_x_m: float = 0.0  # start pose when not centred (world)
    start_y_m: float = 0.0
    start_heading_rad: float = 0.0
    arc_model: ArcModel = ArcModel.CIRCULAR
    wheel_base_m: float = 0.33
    wheel_speed_ripple_m_s: float = 0.05  # varying_wheel_speeds: amplitude per wheel
    substeps: int = 16  # varying_wheel_speeds: exact arcs per frame interval


@dataclass(frozen=True)
class BoxConfig:
    """An axis-aligned box standing on the floor (world frame)."""

    center_xy_m: tuple[float, float] = (1.0, 1.0)
    size_m: tuple[float, float, float] = (0.6, 0.6, 0.8)


def _default_boxes() -> tuple[BoxConfig, ...]:
    return (
        BoxConfig((1.2, 1.0), (0.8, 0.6, 0.9)),
        BoxConfig((6.7, 1.1), (0.6, 0.9, 1.2)),
        BoxConfig((6.5, 5.0), (1.0, 0.7, 0.7)),
        BoxConfig((1.4, 5.1), (0.7, 0.7, 1.4)),
        BoxConfig((4.0, 5.5), (1.6, 0.5, 0.8)),
    )


@dataclass(frozen=True)
class RoomConfig:
    """The room: floor at z = 0 spanning [0, size_x] × [0, size_y], a ceiling, boxes."""

    size_x_m: float = 8.0
    size_y_m: float = 6.5
    height_m: float = 2.6
    boxes: tuple[BoxConfig, ...] = field(default_factory=_default_boxes)
    texture_dir: str = "datasets/tum_fr1_xyz_60/rgb"
    texture_seed: int = 0  # the room's look; the same for every trial of a benchmark
    texel_m: float = 0.008  # size of one texture pixel on a surface
    tile_px: int = 160  # square patches cut from the photographs
    tiles_per_surface_kind: int = 12


@dataclass(frozen=True)
class CameraSimConfig:
    """True pinhole intrinsics and the camera's mounting on the base."""

    width_px: int = 640
    height_px: int = 480
    fx: float = 590.5
    fy: float = 582.8
    cx: float = 324.2
    cy: float = 232.6
    height_m: float = 0.45  # optical centre above the floor
    forward_m: float = 0.10  # ahead of the axle midpoint
    left_m: float = 0.0  # to the left of it
    pitch_rad: float = 0.05  # positive tilts the view down (vo-eval convention)
    roll_rad: float = 0.0  # about the optical axis (vo-eval convention)
    # Each pixel averages the texture over its footprint (mip-mapped, anisotropic): no
    # aliasing of the far floor. False: one bilinear lookup per pixel (format version 1).
    antialias: bool = True


@dataclass(frozen=True)
class DepthNoiseConfig:
    """Kinect-v1-like depth: disparity quantisation (E1), fluctuation, dropouts."""

    quantize: bool = True
    quantization_coeff: float = 1.4e-3  # E1: Qz = c z² (m), 1/c = disparity steps × m
    fluctuation_raw_steps: float = 1.5  # per-pixel uniform offset ± this many steps
    depth_min_m: float = 0.5
    depth_max_m: float = 5.0
    grazing_max_deg: float = 85.0  # no reading beyond this incidence angle (90 = off)
    edge_jump_rel: float = 0.05  # a depth jump > this fraction of z is an edge
    edge_dropout_px: int = 1  # dilation of edge pixels without reading (0 = off)


@dataclass(frozen=True)
class ImageNoiseConfig:
    """Colour image degradation."""

    blur_sigma_px: float = 0.0  # Gaussian blur before noise (0 = off)
    noise_sigma: float = 1.5  # additive Gaussian noise, grey levels (0 = off)


@dataclass(frozen=True)
class GroundTruthConfig:
    """Motion capture of the base frame."""

    rate_hz: float = 100.0
    position_noise_m: float = 0.00093  # Gaussian σ per axis: ±0.28 cm maximum read as 3σ
    heading_noise_rad: float = 0.002  # Gaussian σ on yaw
    time_offset_s: float = 0.0  # mocap clock = camera clock + this
    margin_s: float = 0.5  # samples before the first and after the last frame


@dataclass(frozen=True)
class OdometryConfig:
    """Wheel odometry at the frame times: per-wheel multiplicative slip."""

    slip_noise_frac: float = 0.02  # σ of each wheel's distance, relative, per frame
    scale_error_frac: float = 0.0  # systematic error of both wheel radii
    wheel_base_error_frac: float = 0.0  # systematic error of the wheel base


@dataclass(frozen=True)
class VoConfig:
    """What the written ``vo-eval.toml`` tells the VO about the camera and the prior."""

    prior_kind: PriorKind = PriorKind.WHEEL_ODOMETRY
    d_fx_px: float = 0.0  # calibration error added to the VO's intrinsics (fixed, any sign)
    d_fy_px: float = 0.0
    d_u0_px: float = 0.0
    d_v0_px: float = 0.0
    random_calibration_error: bool = False  # instead draw each uniformly within ±|value|
    pixel_error_px: float = 1.0  # feature localisation bound written to [sensor]
    depth_error_factor: float = 0.0  # E2 factor; 0 = derived from the injected noise


@dataclass(frozen=True)
class SimConfig:
    """Everything one simulation needs, validated."""

    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)
    room: RoomConfig = field(default_factory=RoomConfig)
    camera: CameraSimConfig = field(default_factory=CameraSimConfig)
    depth_noise: DepthNoiseConfig = field(default_factory=DepthNoiseConfig)
    image_noise: ImageNoiseConfig = field(default_factory=ImageNoiseConfig)
    groundtruth: GroundTruthConfig = field(default_factory=GroundTruthConfig)
    odometry: OdometryConfig = field(default_factory=OdometryConfig)
    vo: VoConfig = field(default_factory=VoConfig)
    version: int = FORMAT_VERSION  # simulator output format, checked on load
    vo_eval_version: str = ""  # informational: the version that wrote a simulation.toml


_POSITIVE = {
    "simulation.trials",
    "simulation.fps",
    "trajectory.speed_m_s",
    "trajectory.max_turn_rate_rad_s",
    "trajectory.accel_m_s2",
    "trajectory.angular_accel_rad_s2",
    "trajectory.length_m",
    "trajectory.rotation_rate_rad_s",
    "trajectory.slalom_wavelength_m",
    "trajectory.wheel_base_m",
    "trajectory.substeps",
    "room.size_x_m",
    "room.size_y_m",
    "room.height_m",
    "room.texel_m",
    "room.tile_px",
    "room.tiles_per_surface_kind",
    "camera.width_px",
    "camera.height_px",
    "camera.fx",
    "camera.fy",
    "camera.height_m",
    "depth_noise.quantization_coeff",
    "depth_noise.depth_max_m",
    "depth_noise.edge_jump_rel",
    "groundtruth.rate_hz",
}
_NON_NEGATIVE = {
    "simulation.max_frames",
    "simulation.lead_in_s",
    "simulation.lead_out_s",
    "simulation.start_time_s",
    "trajectory.curvature_ramp_m",
    "trajectory.oval_straight_m",
    "trajectory.slalom_amplitude_m",
    "trajectory.duration_s",
    "trajectory.wheel_speed_ripple_m_s",
    "room.texture_seed",
    "simulation.seed",
    "depth_noise.fluctuation_raw_steps",
    "depth_noise.depth_min_m",
    "depth_noise.edge_dropout_px",
    "image_noise.blur_sigma_px",
    "image_noise.noise_sigma",
    "groundtruth.position_noise_m",
    "groundtruth.heading_noise_rad",
    "groundtruth.margin_s",
    "odometry.slip_noise_frac",
    "vo.pixel_error_px",
    "vo.depth_error_factor",
}


# Rendered image size: each frame allocates a few float buffers of width x height
# (a 16000 x 16000 camera needed 7.2 GB), so the simulated camera is capped at 4096 x 4096.
_MAX_IMAGE_PX = 4096
_RANGES: dict[str, tuple[float, float, bool]] = {
    **{key: (0.0, math.inf, True) for key in _POSITIVE},
    **{key: (0.0, math.inf, False) for key in _NON_NEGATIVE},
    "camera.width_px": (0, _MAX_IMAGE_PX, True),
    "camera.height_px": (0, _MAX_IMAGE_PX, True),
    # Physical limits, so that no stamp leaves int64 ns and no buffer is sized by a
    # rate no device has (fps 1e-12 asked for 728 TiB, a 1 GHz mocap for 10 GiB), and
    # what is written is what `run` accepts (its own ranges, vo_eval.config).
    "simulation.start_time_s": (0.0, 4e9, False),  # to 2096: int64 ns reach 2262
    "simulation.fps": (0.1, 1000.0, False),
    "groundtruth.rate_hz": (1.0, 10_000.0, False),
    "groundtruth.time_offset_s": (-86_400.0, 86_400.0, False),
    "depth_noise.depth_max_m": (0.0, 1000.0, True),
    # Sizes no room, trial or noise has, which hung the simulator, filled the machine's
    # memory or overflowed to all-zero depth without a word (2026-12-25).
    "simulation.trials": (0, 10_000, True),
    "simulation.lead_in_s": (0.0, 3_600.0, False),
    "simulation.lead_out_s": (0.0, 3_600.0, False),
    "trajectory.duration_s": (0.0, 86_400.0, False),
    "trajectory.length_m": (0.0, 100_000.0, True),
    "trajectory.substeps": (0, 1_000, True),
    "room.size_x_m": (0.0, 1_000.0, True),
    "room.size_y_m": (0.0, 1_000.0, True),
    "room.height_m": (0.0, 100.0, True),
    "room.texel_m": (1e-4, 1.0, False),
    "room.tile_px": (0, 4_096, True),
    "room.tiles_per_surface_kind": (0, 1_000, True),
    "depth_noise.fluctuation_raw_steps": (0.0, 1_000.0, False),
    "image_noise.blur_sigma_px": (0.0, 100.0, False),
}
# A surface's texture is (its size / room.texel_m) texels on a side, at most this many.
_MAX_TEXELS = 16_384


def _resolve_path(text: str, base: Path | None, key: str, origin: str, is_dir: bool) -> str:
    path = Path(text).expanduser()
    # Relative: the config's folder, the working folder (the shipped configs name
    # paths from the repository root, where their commands run), then the repository
    # this package lives in (an editable install).
    candidates = (
        [path]
        if path.is_absolute()
        else [*([base / path] if base is not None else []), Path.cwd() / path, REPO_ROOT / path]
    )
    for cand in candidates:
        if cand.is_dir() if is_dir else cand.is_file():
            return str(cand.resolve())
    kind = "folder" if is_dir else "file"
    places = [*(["beside the config"] if base is not None else []), "in the working folder"]
    where = "" if path.is_absolute() else f" (looked {', '.join(places)} and in {REPO_ROOT})"
    raise ConfigError(f"{origin}: {key} = {text!r}: {kind} not found{where}")


def sim_config_from_table(
    table: Mapping[str, Any], origin: str, base_dir: Path | None = None
) -> SimConfig:
    """Validate a parsed TOML table; relative paths resolve against ``base_dir``, the working
    folder, then the repo."""
    camera = table.get("camera", {})
    if table.get("version") == 1 and isinstance(camera, Mapping):
        table = {**table, "version": FORMAT_VERSION, "camera": {"antialias": False, **camera}}
    cfg: SimConfig = _build(SimConfig, table, "", origin)
    if cfg.version != FORMAT_VERSION:
        raise ConfigError(
            f"{origin}: version = {cfg.version!r}, this simulator writes {FORMAT_VERSION}"
        )
    check_ranges(cfg, _RANGES, origin)
    dn, tr, cam, room = cfg.depth_noise, cfg.trajectory, cfg.camera, cfg.room
    if dn.depth_min_m >= dn.depth_max_m:
        raise ConfigError(
            f"{origin}: depth_noise.depth_min_m = {dn.depth_min_m!r} must be below "
            f"depth_max_m = {dn.depth_max_m!r}"
        )
    if not 0 < dn.grazing_max_deg <= 90:
        raise ConfigError(
            f"{origin}: depth_noise.grazing_max_deg must be in (0, 90], got {dn.grazing_max_deg!r}"
        )
    if not abs(cam.pitch_rad) < math.pi / 2:
        raise ConfigError(f"{origin}: camera.pitch_rad must be within ±π/2, got {cam.pitch_rad!r}")
    for axis in ("x", "y"):  # the VO's intrinsics, which `run` needs at least 1 px
        focal, error = getattr(cam, f"f{axis}"), getattr(cfg.vo, f"d_f{axis}_px")
        if not focal + error >= 1.0:
            raise ConfigError(
                f"{origin}: vo.d_f{axis}_px = {error!r} leaves the VO a focal length of "
                f"{focal + error:g} px (camera.f{axis} = {focal:g}): it must stay >= 1 px"
            )
    span = max(room.size_x_m, room.size_y_m, room.height_m)
    if span / room.texel_m > _MAX_TEXELS:
        raise ConfigError(
            f"{origin}: room.texel_m = {room.texel_m!r} makes a {span:g} m surface "
            f"{span / room.texel_m:.0f} texels wide (at most {_MAX_TEXELS}): use a coarser texel"
        )
    if cam.height_m >= room.height_m:
        raise ConfigError(f"{origin}: camera.height_m = {cam.height_m!r} is not below the ceiling")
    if tr.kind is TrajectoryKind.OVAL and 2 * tr.oval_straight_m >= tr.length_m:
        raise ConfigError(
            f"{origin}: trajectory.oval_straight_m = {tr.oval_straight_m!r} leaves no room "
            f"for the turns of a {tr.length_m!r} m oval"
        )
    for i, box in enumerate(room.boxes):
        if min(box.size_m) <= 0:
            raise ConfigError(
                f"{origin}: room.boxes[{i}].size_m must be positive, got {box.size_m!r}"
            )
    texture_dir = _resolve_path(room.texture_dir, base_dir, "room.texture_dir", origin, True)
    traj_file = tr.file
    if tr.kind is TrajectoryKind.TUM_FILE:
        if not tr.file:
            raise ConfigError(f"{origin}: trajectory.kind = 'tum_file' needs trajectory.file")
        traj_file = _resolve_path(tr.file, base_dir, "trajectory.file", origin, False)
    return dataclasses.replace(
        cfg,
        room=dataclasses.replace(room, texture_dir=texture_dir),
        trajectory=dataclasses.replace(tr, file=traj_file),
    )


def load_sim_config(path: Path) -> SimConfig:
    """Read and validate a simulator TOML file."""
    return sim_config_from_table(read_toml(path), str(path), path.resolve().parent)


_TOML_SHORT_ESCAPES = {"\\": "\\\\", '"': '\\"', "\b": "\\b", "\t": "\\t", "\n": "\\n",
                       "\f": "\\f", "\r": "\\r"}


def _toml_string(text: str) -> str:
    """A TOML basic string: backslash, quote and every control character escaped (TOML
    forbids raw U+0000–U+001F and U+007F there, so a path with a newline stays valid)."""

    def escape(ch: str) -> str:
        if ch in _TOML_SHORT_ESCAPES:
            return _TOML_SHORT_ESCAPES[ch]
        code = ord(ch)
        return f"\\u{code:04X}" if code < 0x20 or code == 0x7F else ch

    return '"' + "".join(escape(ch) for ch in text) + '"'


def _toml_value(value: Any, key: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigError(f"cannot write non-finite {key} = {value!r} to TOML")
        return repr(value)  # shortest text that reads back to the same float
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v, key) for v in value) + "]"
    raise ConfigError(f"cannot write {key} = {value!r} to TOML")


def to_toml(data: Mapping[str, Any], header: str = "") -> str:
    """Serialise nested tables of scalars, arrays and arrays of tables (deterministic)."""
    lines = [f"# {line}" for line in header.splitlines()]

    def emit(table: Mapping[str, Any], name: str) -> None:
        scalars = {k: v for k, v in table.items() if not _is_table(v) and not _is_table_array(v)}
        if name and (scalars or not table):
            lines.extend(["", f"[{name}]"])
        for key, value in scalars.items():
            lines.append(f"{key} = {_toml_value(value, key)}")
        for key, value in table.items():
            child = f"{name}.{key}" if name else key
            if _is_table(value):
                emit(value, child)
            elif _is_table_array(value):
                for item in value:
                    lines.extend(["", f"[[{child}]]"])
                    lines.extend(f"{k} = {_toml_value(v, k)}" for k, v in item.items())

    emit(data, "")
    return "\n".join(lines).lstrip("\n") + "\n"


def _is_table(value: Any) -> bool:
    return isinstance(value, Mapping)


def _is_table_array(value: Any) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, Mapping) for v in value)


def sim_config_to_dict(cfg: SimConfig) -> dict[str, Any]:
    """TOML-ready view; key order follows the dataclasses."""
    out: dict[str, Any] = config_to_dict(cfg)
    return out


def replace_in(cfg: SimConfig, section: str, **changes: Any) -> SimConfig:
    """``cfg`` with ``changes`` applied to one section (a typed ``dataclasses.replace``)."""
    sub = getattr(cfg, section)
    return dataclasses.replace(cfg, **{section: dataclasses.replace(sub, **changes)})


__all__ = [
    "ArcModel",
    "BoxConfig",
    "SimConfig",
    "TrajectoryKind",
    "load_sim_config",
    "replace_in",
    "sim_config_from_table",
    "sim_config_to_dict",
    "to_toml",
]
