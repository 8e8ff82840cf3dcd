"""``vo_eval.sim.config.to_toml``: the one TOML writer (simulator configs, sensor files)."""

from __future__ import annotations

import tomllib

import pytest

from vo_eval.errors import ConfigError
from vo_eval.sim.config import to_toml


@pytest.mark.parametrize(
    "text",
    ["plain", "a\nb", 'quote " and \\ backslash', "\x00\x07\x1f\x7f", "tab\tcr\rff\fbs\b", "é θ"],
)
def test_strings_read_back_exactly(text: str) -> None:
    doc = to_toml({"sensor": {"source": text}}, header="written by a test")
    assert tomllib.loads(doc) == {"sensor": {"source": text}}


def test_nested_tables_arrays_and_numbers_read_back() -> None:
    data = {
        "a": {"x": 0.1, "n": -3, "flag": True, "v": [1.5, 2.0]},
        "trial": [{"path": "t0"}, {"path": "t1"}],
    }
    assert tomllib.loads(to_toml(data)) == data


def test_non_finite_number_is_refused_naming_the_key() -> None:
    with pytest.raises(ConfigError, match="coeff"):
        to_toml({"sensor": {"coeff": float("inf")}})


@pytest.mark.parametrize(("table", "said"), [
    ({"simulation": {"start_time_s": 1e10}}, "simulation.start_time_s"),  # int64 ns wrapped
    ({"simulation": {"fps": 1e-12}}, "simulation.fps"),  # a 728 TiB MemoryError
    ({"groundtruth": {"rate_hz": 1e9}}, "groundtruth.rate_hz"),  # a 10 GiB MemoryError
    ({"groundtruth": {"time_offset_s": 1e300}}, "groundtruth.time_offset_s"),
    ({"depth_noise": {"depth_max_m": 1e300}}, "depth_noise.depth_max_m"),
    ({"vo": {"d_fx_px": -600.0}}, "leaves the VO a focal length of"),
    # hung, filled the machine's memory (24 GB, then the OOM killer) or wrote zero depth
    ({"image_noise": {"blur_sigma_px": 1e12}}, "image_noise.blur_sigma_px"),
    ({"trajectory": {"duration_s": 1e12}}, "trajectory.duration_s"),  # 218 TiB MemoryError
    ({"simulation": {"lead_in_s": 1e12}}, "simulation.lead_in_s"),
    ({"simulation": {"trials": 100_000_000}}, "simulation.trials"),
    ({"room": {"size_x_m": 1e12}}, "room.size_x_m"),
    ({"room": {"texel_m": 1e-12}}, "room.texel_m"),
    ({"room": {"texel_m": 1e-4}}, "makes a 8 m surface 80000 texels wide"),
    ({"room": {"tiles_per_surface_kind": 1_000_000_000}}, "room.tiles_per_surface_kind"),
    ({"depth_noise": {"fluctuation_raw_steps": 1e300}}, "depth_noise.fluctuation_raw_steps"),
])  # fmt: skip
def test_values_no_device_has_are_refused_before_anything_is_made(
    table: dict[str, dict[str, float]], said: str
) -> None:
    """Each of these crashed the simulator (int64 overflow, MemoryError) or wrote a
    dataset `run` then refused."""
    from vo_eval.sim.config import sim_config_from_table

    with pytest.raises(ConfigError, match=said):
        sim_config_from_table(table, "cfg.toml")
    sim_config_from_table({"simulation": {"fps": 15.0}, "groundtruth": {"rate_hz": 120.0}},
                          "cfg.toml")  # fmt: skip
