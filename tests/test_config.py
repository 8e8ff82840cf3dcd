from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

import vo_eval.config as config_module
from vo_eval.config import (
    RENAMED_KEYS,
    Config,
    Detector,
    PriorKind,
    Weighting,
    config_to_dict,
    load_config,
    parse_override,
)
from vo_eval.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def test_defaults_are_the_papers_sensor_model() -> None:
    cfg = load_config()
    assert cfg.sensor.quantization_coeff == pytest.approx(1.4e-3)
    assert cfg.sensor.depth_error_factor == 4.0
    assert cfg.methods == (
        Weighting.UNWEIGHTED,
        Weighting.ERROR_WEIGHTED,
        Weighting.INVERSE_VARIANCE,
    )
    assert cfg.prior.kind is PriorKind.CONSTANT_VELOCITY


@pytest.mark.parametrize("name", sorted(p.name for p in (ROOT / "configs").glob("*.toml")))
def test_shipped_configs_load(name: str) -> None:
    load_config([ROOT / "configs" / name])


def test_kinect_config_has_paper_calibration() -> None:
    cfg = load_config([ROOT / "configs" / "kinect_v1.toml"])
    assert (cfg.camera.fx, cfg.camera.fy, cfg.camera.cx, cfg.camera.cy) == (
        590.5,
        582.8,
        324.2,
        232.6,
    )


def test_precedence_dataset_then_config_then_set(tmp_path: Path) -> None:
    (tmp_path / "vo-eval.toml").write_text("[matching]\nk_b = 2.0\n[features]\nmax_features = 50\n")
    extra = tmp_path / "extra.toml"
    extra.write_text("[matching]\nk_b = 3.0\n")
    cfg = load_config([extra], ["features.detector=orb"], dataset_dir=tmp_path)
    assert cfg.matching.k_b == 3.0
    assert cfg.features.max_features == 50
    assert cfg.features.detector is Detector.ORB


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ("[matching]\nk_b = -1.0\n", "matching.k_b must be > 0"),
        ("[matching]\nk_b = 'wide'\n", "matching.k_b must be a number"),
        ("[features]\ndetector = 'surf'\n", "features.detector = 'surf' is not one of"),
        ("[camera]\ndistortion = 'none'\n", "camera.distortion must be an array"),
        (
            "[camera.extrinsic]\noffset_m = [0.0, 1.0]\n",
            "camera.extrinsic.offset_m must have 3 elements",
        ),
        ("[bogus]\nx = 1\n", "unknown key 'bogus'"),
        ("[matching]\nkb = 1\n", "unknown key matching.'kb'"),
        ("[matching\n", "invalid TOML"),
        ("[matching]\ncorrespondence = 'lk'\n", "matching.correspondence = 'lk' is not one of"),
        ("[features]\ntrack_window_px = 14\n", "features.track_window_px must be an odd"),
        ("[features]\nplane_window_px = 1\n", "features.plane_window_px must be >= 3"),
        ("[features]\nplane_window_px = 1001\n", "features.plane_window_px must be <= 101"),
        ("[features]\ntrack_levels = 9\n", "features.track_levels must be <= 8"),
        ("[features]\ntrack_smoothing_px = -1.0\n", "features.track_smoothing_px must be >= 0"),
        ("[features]\ntrack_smoothing_px = nan\n", "features.track_smoothing_px must be finite"),
        ("[prior]\nwindow_frames = 0\n", "prior.window_frames must be >= 1"),
        ("[camera]\nfx = 1e-300\n", "camera.fx must be >= 1"),  # fx² would underflow to 0
        ("[prior]\nmin_matches = -1\n", "prior.min_matches must be >= 0"),
        ("[sensor]\nslope_term = 1\n", "sensor.slope_term must be true or false"),
        # No depth lies in an empty range: every frame would fall back to the prior.
        ("[sensor]\ndepth_min_m = 6.0\n", "sensor.depth_min_m (6) must be below"),
        ("[sensor]\ndepth_max_m = 0.5\n", "sensor.depth_max_m (0.5)"),
    ],
)
def test_invalid_values_name_the_key_and_file(tmp_path: Path, text: str, fragment: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_config([path])
    assert fragment in str(err.value)
    assert str(path) in str(err.value)


def test_override_parsing() -> None:
    assert parse_override("matching.k_b=1.4") == ("matching.k_b", 1.4)
    assert parse_override("prior.kind=zero") == ("prior.kind", "zero")
    # A second line was parsed as more TOML and dropped: k_b set, prior.kind silently not.
    for text in ('matching.k_b=1\nprior.kind="zero"', "matching.k_b=1\r\n[x]\ny=1"):
        with pytest.raises(ConfigError, match="holds a line break: one value per --set"):
            parse_override(text)
    assert parse_override("camera.distortion=[0,0,0,0,0]") == ("camera.distortion", [0, 0, 0, 0, 0])
    with pytest.raises(ConfigError, match=r"expected section\.key=value"):
        parse_override("k_b")


def test_set_error_names_the_override() -> None:
    with pytest.raises(ConfigError, match=r"--set matching\.k_b=0"):
        load_config(overrides=["matching.k_b=0"])


def test_default_toml_matches_the_builtin_defaults() -> None:
    from vo_eval.config import Config, config_to_dict, read_toml

    assert load_config([ROOT / "configs" / "default.toml"]) == Config()

    def keys(table: dict[str, object], prefix: str = "") -> set[str]:
        out = set()
        for k, v in table.items():
            out |= keys(v, f"{prefix}{k}.") if isinstance(v, dict) else {prefix + k}
        return out

    # Every default is written out, none missing.
    assert keys(read_toml(ROOT / "configs" / "default.toml")) == keys(config_to_dict(Config()))


# --------------------------------------------------------------------------- renamed keys


@pytest.fixture
def fresh_warnings(monkeypatch: pytest.MonkeyPatch) -> None:
    """Forget which renamed keys were already warned about in this process."""
    monkeypatch.setattr(config_module, "_warned", set())


def test_renamed_keys_point_from_no_field_to_a_field() -> None:
    flat = _flat_keys(config_to_dict(Config()))
    for old, new in RENAMED_KEYS.items():
        assert old not in flat and new in flat, (old, new)


def _flat_keys(table: dict[str, object], prefix: str = "") -> set[str]:
    out: set[str] = set()
    for key, value in table.items():
        out |= _flat_keys(value, f"{prefix}{key}.") if isinstance(value, dict) else {prefix + key}
    return out


@pytest.mark.usefixtures("fresh_warnings")
def test_old_time_offset_key_in_a_file_is_read_with_one_warning(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    old = tmp_path / "old.toml"
    old.write_text("[evaluation]\nestimate_time_offset = true\nmax_gap_s = 0.07\n")
    cfg = load_config([old])
    assert cfg.evaluation.apply_time_offset is True
    assert cfg.evaluation.max_gap_s == 0.07  # the rest of the table is kept
    err = capsys.readouterr().err
    assert err == (
        f"vo-eval: warning: {old}: evaluation.estimate_time_offset is deprecated, "
        "use evaluation.apply_time_offset\n"
    )
    load_config([old])  # a run loads the config once per trial: warned once
    assert capsys.readouterr().err == ""
    assert old.read_text().startswith("[evaluation]\nestimate_time_offset")  # file untouched


@pytest.mark.usefixtures("fresh_warnings")
def test_old_time_offset_key_in_a_set_is_read_with_one_warning(
    capsys: pytest.CaptureFixture[str],
) -> None:
    cfg = load_config(overrides=["evaluation.estimate_time_offset=true"])
    assert cfg.evaluation.apply_time_offset is True
    assert capsys.readouterr().err == (
        "vo-eval: warning: --set evaluation.estimate_time_offset=true: "
        "evaluation.estimate_time_offset is deprecated, use evaluation.apply_time_offset\n"
    )
    assert load_config(overrides=["evaluation.apply_time_offset=true"]) == cfg
    assert capsys.readouterr().err == ""  # the new name: no warning


@pytest.mark.usefixtures("fresh_warnings")
def test_old_and_new_key_together_is_an_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    both = tmp_path / "both.toml"
    both.write_text("[evaluation]\nestimate_time_offset = true\napply_time_offset = false\n")
    with pytest.raises(ConfigError, match=rf"^{re.escape(str(both))}: both "
                       r"evaluation.estimate_time_offset and evaluation.apply_time_offset"):
        load_config([both])
    sets = ["evaluation.apply_time_offset=false", "evaluation.estimate_time_offset=true"]
    with pytest.raises(ConfigError, match=r"^--set evaluation.estimate_time_offset=true and "
                       r"--set evaluation.apply_time_offset=false: "):
        load_config(overrides=sets)
    assert capsys.readouterr().err == ""  # refused before any warning


@pytest.mark.usefixtures("fresh_warnings")
def test_old_key_in_one_layer_and_new_key_in_another_follow_precedence(tmp_path: Path) -> None:
    old = tmp_path / "old.toml"
    old.write_text("[evaluation]\nestimate_time_offset = true\n")
    new = tmp_path / "new.toml"
    new.write_text("[evaluation]\napply_time_offset = false\n")
    assert load_config([old, new]).evaluation.apply_time_offset is False
    assert load_config([new, old]).evaluation.apply_time_offset is True
    flag = "evaluation.estimate_time_offset=false"
    assert load_config([ROOT / "configs" / "default.toml", old], [flag]) == Config()


@pytest.mark.usefixtures("fresh_warnings")
def test_the_rename_table_is_general(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Any renamed key, in any section, goes through the same path (a made-up rename)."""
    monkeypatch.setattr(config_module, "RENAMED_KEYS", {"matching.kb": "matching.k_b"})
    path = tmp_path / "m.toml"
    path.write_text("[matching]\nkb = 2.5\n")
    assert load_config([path]).matching.k_b == 2.5
    assert "matching.kb is deprecated, use matching.k_b" in capsys.readouterr().err
    path.write_text("[matching]\nkb = -1.0\n")  # still validated under the new name
    with pytest.raises(ConfigError, match=r"matching\.k_b must be > 0"):
        load_config([path])


@pytest.mark.usefixtures("fresh_warnings")
@pytest.mark.parametrize("key", [None, "apply_time_offset", "estimate_time_offset"])
def test_run_applies_the_estimate_under_either_name(
    key: str | None, sample_copy: Path, tmp_path: Path
) -> None:
    """The runner applies the clock-offset estimate only when asked, by either name (the
    12-frame sample gives a reliable one), and run.json dumps the new name."""
    from click.testing import CliRunner
    from vo_eval.cli import main

    out = tmp_path / "res"
    args = ["run", str(sample_copy), "--out", str(out), "--no-figures"]
    if key is not None:
        args += ["--set", f"evaluation.{key}=true"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.stderr
    trial = json.loads((out / "run.json").read_text())["trials"][0]
    sync = trial["info"]["clock_offset"]
    assert sync["reliable"] and sync["applied"] is (key is not None)
    assert sync["total_offset_s"] == (sync["estimate_s"] if key else 0.0)
    assert (sync["text"] in trial["notes"]) is (key is not None)
    assert trial["config"]["evaluation"]["apply_time_offset"] is (key is not None)
    assert "estimate_time_offset" not in trial["config"]["evaluation"]
    deprecated = "evaluation.estimate_time_offset is deprecated" in result.stderr
    assert deprecated == (key == "estimate_time_offset")


def _numeric_keys(cls: type, prefix: str = "") -> list[str]:
    """Dotted keys of every int, float or numeric-array field of a config class."""
    import dataclasses
    import typing

    keys = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}" if prefix else f.name
        tp = hints[f.name]
        if dataclasses.is_dataclass(tp):
            keys += _numeric_keys(tp, key)  # type: ignore[arg-type]
        elif tp in (int, float) or (
            typing.get_origin(tp) is tuple and float in typing.get_args(tp)
        ):
            keys.append(key)
    return keys


def test_every_numeric_key_has_a_physical_range() -> None:
    from vo_eval.config import _RANGES, Config

    keys = _numeric_keys(Config)
    assert len(keys) > 30
    assert sorted(set(keys) - set(_RANGES)) == []
    assert sorted(set(_RANGES) - set(keys)) == []  # no stale entries


@pytest.mark.parametrize("key", sorted(__import__("vo_eval.config").config._RANGES))
def test_range_ends_are_enforced(key: str) -> None:
    from vo_eval.config import _RANGES, Config

    low, high, above = _RANGES[key]
    default = Config()
    for part in key.split("."):
        default = getattr(default, part)
    is_int = isinstance(default, int)

    def value(x: float) -> str:
        v = str(int(x)) if is_int else repr(float(x))
        return f"[{v}, {v}, {v}]" if isinstance(default, tuple) else v

    def fails(x: float) -> bool:
        text = value(x)
        if key == "camera.distortion":
            text = f"[{', '.join([text.strip('[]').split(',')[0]] * 5)}]"
        try:
            load_config(overrides=[f"{key}={text}"])
        except ConfigError as exc:
            assert key in str(exc)
            # In its range but not below the default maximum depth: not this test's.
            return "must be below sensor.depth_max_m" not in str(exc)
        return False

    step = 1 if is_int else max(abs(high), 1.0) * 1e-9
    assert not fails(high) and fails(high + step)
    assert fails(low) if above else not fails(low)
    assert fails(low - step) or (is_int and low - step < -(2**31))


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("methods=[]", "methods must name at least one method"),
        ('methods=["unweighted", "error_weighted", "unweighted"]', "lists a method twice"),
        ("evaluation.time_offset_s=1e300", "evaluation.time_offset_s must be <= 86400"),
        ("matching.k_b=" + "[" * 10_000 + "]" * 10_000, "nested too deeply"),
    ],
)
def test_overrides_that_crashed_are_config_errors(override: str, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        load_config(overrides=[override])


def test_a_toml_nested_100000_deep_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "deep.toml"
    path.write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    with pytest.raises(ConfigError, match=r"deep\.toml: invalid TOML: .*nested too deeply"):
        load_config([path])
    (tmp_path / "ds").mkdir()
    path.rename(tmp_path / "ds" / "vo-eval.toml")
    with pytest.raises(ConfigError, match=r"vo-eval\.toml: invalid TOML"):
        load_config(dataset_dir=tmp_path / "ds")
