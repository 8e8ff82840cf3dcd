"""Hostile configuration: random TOML documents and ``--set`` overrides either load into a
valid Config or raise ConfigError; a config that loads never crashes a (tiny) run."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import typing
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_fuzz_tum import time_limit
from test_run_parallel import cut_sample

from vo_eval.app.plan import TrialSpec
from vo_eval.app.run import run_trial
from vo_eval.config import Config, config_to_dict, load_config, read_toml
from vo_eval.errors import ConfigError, VoEvalError

FUZZ = settings(
    max_examples=200, deadline=None, derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _keys(cls: type[Any], prefix: str = "") -> list[str]:
    out = []
    for f in dataclasses.fields(cls):
        tp = typing.get_type_hints(cls)[f.name]
        key = f"{prefix}{f.name}"
        if dataclasses.is_dataclass(tp):
            out += _keys(tp, key + ".")  # type: ignore[arg-type]
        else:
            out.append(key)
    return out


KEYS = _keys(Config)
scalar_literals = st.one_of(
    st.integers(min_value=-(2**63), max_value=2**63 - 1).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(
        lambda x: "nan" if math.isnan(x) else repr(x)  # repr gives TOML inf, -inf
    ),
    st.booleans().map(lambda b: "true" if b else "false"),
    st.text(max_size=12).map(json.dumps),
    st.sampled_from(["1979-05-27T07:32:00Z", "07:32:00", "1979-05-27", '"gftt"', '"orb"',
                     '"ground_truth"', '"z"', '"none"', "0", "1", "-1", "1e-300", "1e300",
                     '"unweighted"', "[]", "{}"]),
)
literals = st.recursive(
    scalar_literals,
    lambda inner: st.one_of(
        st.lists(inner, max_size=6).map(lambda xs: "[" + ", ".join(xs) + "]"),
        st.dictionaries(st.sampled_from(["a", "fx", "k_b", "x"]), inner, max_size=3).map(
            lambda d: "{" + ", ".join(f"{k} = {v}" for k, v in d.items()) + "}"
        ),
    ),
    max_leaves=8,
)
odd_keys = ["camera", "nope.x", "matching", "methods", "camera.extrinsic", "a..b", "sensor.x.y"]
keys = st.one_of(st.sampled_from(KEYS), st.sampled_from(odd_keys))


@st.composite
def toml_documents(draw: st.DrawFn) -> str:
    pairs = draw(st.lists(st.tuples(keys, literals), max_size=6, unique_by=lambda p: p[0]))
    return "".join(f"{k} = {v}\n" for k, v in pairs)


def _check_loaded(cfg: Config) -> None:
    assert isinstance(cfg, Config)
    for key in ("fx", "fy", "depth_scale"):
        assert getattr(cfg.camera, key) > 0
    json.dumps(config_to_dict(cfg), allow_nan=False)  # finite numbers only


@FUZZ
@given(doc=toml_documents())
def test_random_toml_documents(tmp_path: Path, doc: str) -> None:
    path = tmp_path / "c.toml"
    path.write_text(doc)
    with contextlib.suppress(ConfigError):
        _check_loaded(load_config([path]))


@FUZZ
@given(data=st.binary(max_size=120))
def test_random_bytes_as_a_config_file(tmp_path: Path, data: bytes) -> None:
    path = tmp_path / "c.toml"
    path.write_bytes(data)
    with contextlib.suppress(ConfigError):
        read_toml(path)
        _check_loaded(load_config([path]))


@FUZZ
@given(key=keys, raw=st.one_of(literals, st.text(max_size=10)))
def test_random_overrides(key: str, raw: str) -> None:
    with contextlib.suppress(ConfigError):
        _check_loaded(load_config(overrides=[f"{key}={raw}"]))


@pytest.fixture(scope="module")
def trial(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return cut_sample(tmp_path_factory.mktemp("fuzz") / "t", 4)


# A config that loads must run: the numbers reach OpenCV and the numeric core.
numbers = st.sampled_from(["1e-300", "1e-9", "0.5", "1", "3", "1e9", "1e300", "0"])
RUNNABLE = ["camera.fx", "camera.cx", "camera.depth_scale", "camera.distortion",
            "sensor.quantization_coeff", "sensor.depth_min_m", "sensor.depth_max_m",
            "features.max_features", "features.quality_level", "features.min_distance_px",
            "features.fast_threshold", "features.detector", "matching.k_b",
            "matching.delta_max_m", "matching.alpha_max_rad", "evaluation.smoothing_window_s",
            "evaluation.rpe_delta_s", "evaluation.max_gap_s", "camera.extrinsic.pitch_rad"]
run_values = st.one_of(
    numbers, st.integers(0, 2**40).map(str),
    st.sampled_from(['"fast"', '"orb"', '"sift"', "[0.1, 0.2, 0, 0]", "[0.1]", "[]",
                     "[1e300, 0, 0, 0, 0]", "[0, 0, 0]", "[0, 0, 0, 0, 0, 0, 0, 0]"]),
)


@settings(FUZZ, max_examples=40)
@given(
    detector=st.sampled_from(["gftt", "fast", "orb", "sift"]),
    sets=st.lists(st.tuples(st.sampled_from(RUNNABLE), run_values), min_size=1, max_size=3,
                  unique_by=lambda p: p[0]),
)
def test_a_config_that_loads_runs_or_fails_cleanly(
    trial: Path, detector: str, sets: list[tuple[str, str]]
) -> None:
    overrides = [f"features.detector={detector}", *(f"{k}={v}" for k, v in sets)]
    try:
        cfg = load_config(overrides=overrides, dataset_dir=trial)
    except ConfigError:
        return
    with time_limit(30), contextlib.suppress(VoEvalError):
        run_trial(TrialSpec(name="t", path=trial, cfg=cfg))


@pytest.mark.parametrize(
    ("override", "fragment"),
    [
        ("camera.distortion=[0.1]", "must have 0, 4, 5, 8, 12 or 14 coefficients"),
        ("features.fast_threshold=1099511627776", "out of range"),
        ("features.max_features=-99999999999", "out of range"),
        ("prior.seed=-1", "prior.seed must be >= 0"),
    ],
)
def test_values_the_pipeline_cannot_take_are_refused_on_load(override: str, fragment: str) -> None:
    with pytest.raises(ConfigError, match=fragment):
        load_config(overrides=[override])
