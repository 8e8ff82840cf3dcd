"""Manifests: a TOML list of trials for ``vo-eval run datasets.toml``.

```toml
config = ["configs/tum_fr1.toml"]        # optional, for every trial
set = ["evaluation.rpe_delta_s=0.5"]     # optional, for every trial

[[trial]]
path = "data/fr1_xyz"                    # required: TUM folder, .mcap, .bag or rosbag2 folder
name = "xyz"                             # optional, default: the folder/file name
config = ["configs/extra.toml"]          # optional: a string or a list of strings
set = ["matching.k_b=1.4"]               # optional: --set style overrides
prior = "ground_truth"                   # optional: shorthand for prior.kind
topics = { rgb = "/cam/color", depth = "/cam/depth", gt = "/mocap/pose" }  # logs only
estimates = { orb = "orb_slam.txt", vins = "/vins/odometry" }  # optional: --estimate rows
```

Relative paths are relative to the manifest's folder. Every problem raises
:class:`ConfigError` naming the manifest and the key (``trial[2].path``).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from vo_eval.config import PriorKind, parse_override, read_toml
from vo_eval.errors import ConfigError
from vo_eval.eval.estimates import EstimateSpec, parse_estimate
from vo_eval.io.topics import ROLE_OPTION, TopicOptions
from vo_eval.paths import check_input, file_problem

# Manifest topic keys → TopicOptions fields: the roles' short names, then the other fields.
_TOPIC_KEYS: dict[str, str] = {
    **ROLE_OPTION,
    **{k: k for k in ("gt_child_frame", "gt_parent_frame", "use_log_time", "gt_is_odometry")},
}
_TOPIC_BOOLS = frozenset({"use_log_time", "gt_is_odometry"})
_TRIAL_KEYS = ("path", "name", "config", "set", "prior", "topics", "estimates")
_TOP_KEYS = ("trial", "config", "set")
# A trial name becomes a folder under trials/ and '@' separates a sweep label.
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+=,-]*$")


@dataclass(frozen=True)
class ManifestTrial:
    """One ``[[trial]]`` entry, paths resolved against the manifest's folder."""

    path: Path
    name: str | None = None
    configs: tuple[Path, ...] = ()
    overrides: tuple[str, ...] = ()  # ``section.key=value``, the manifest's own first
    override_origins: tuple[str, ...] = ()  # where each override is, for messages
    topics: TopicOptions | None = None
    estimates: tuple[EstimateSpec, ...] = ()  # in the order the table lists them


def is_manifest(path: Path) -> bool:
    """True for a ``.toml`` file given as a run input."""
    return path.suffix.lower() == ".toml" and path.is_file()


def _strings(value: Any, where: str) -> tuple[str, ...]:
    if isinstance(value, str):
        return (value,)
    if isinstance(value, list) and all(isinstance(v, str) for v in value):
        return tuple(value)
    raise ConfigError(f"{where} must be a string or a list of strings, got {value!r}")


def _config_paths(value: Any, where: str, base: Path) -> tuple[Path, ...]:
    paths = []
    for i, text in enumerate(_strings(value, where)):
        p = base / text
        why = file_problem(p)
        if why:
            raise ConfigError(
                f"{where}[{i}] = {text!r}: config file {p}: "
                + ("not found" if why == "missing" else why)
            )
        paths.append(p)
    return tuple(paths)


def _overrides(value: Any, where: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The ``set`` texts and where each is (``WHERE[i] = 'text'``, for messages)."""
    sets = _strings(value, where)
    origins = tuple(f"{where}[{i}] = {text!r}" for i, text in enumerate(sets))
    for text, origin in zip(sets, origins, strict=True):
        try:
            parse_override(text)
        except ConfigError:  # says the same as this one, without the manifest's place
            raise ConfigError(f"{origin}: expected 'section.key=value'") from None
    return sets, origins


def _topics(value: Any, where: str) -> TopicOptions:
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where} must be a table, got {value!r}")
    kwargs: dict[str, Any] = {}
    for key, v in value.items():
        if key not in _TOPIC_KEYS:
            raise ConfigError(
                f"{where}: unknown key {key!r} (known: {', '.join(sorted(_TOPIC_KEYS))})"
            )
        want = bool if key in _TOPIC_BOOLS else str
        if not isinstance(v, want):
            kind = "true or false" if want is bool else "a string"
            raise ConfigError(f"{where}.{key} must be {kind}, got {v!r}")
        kwargs[_TOPIC_KEYS[key]] = v
    return TopicOptions(**kwargs)


def _estimates(value: Any, where: str, base: Path) -> tuple[EstimateSpec, ...]:
    """``{NAME = "file" | "/topic"}`` → the estimates, files relative to ``base``."""
    if not isinstance(value, Mapping):
        raise ConfigError(f"{where} must be a table of NAME = \"file or /topic\", got {value!r}")
    out = []
    for name, v in value.items():
        if not isinstance(v, str):
            raise ConfigError(f"{where}.{name} must be a string (a file or a /topic), got {v!r}")
        out.append(parse_estimate(f"{name}={v}", where, base))
    return tuple(out)


def _trial(
    entry: Any,
    where: str,
    base: Path,
    common: tuple[tuple[Path, ...], tuple[tuple[str, ...], tuple[str, ...]]],
) -> ManifestTrial:
    if not isinstance(entry, Mapping):
        raise ConfigError(f"{where} must be a table, got {entry!r}")
    unknown = sorted(set(entry) - set(_TRIAL_KEYS))
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r} (known: {', '.join(_TRIAL_KEYS)})")
    if "path" not in entry:
        raise ConfigError(f"{where}: missing key 'path'")
    raw_path = entry["path"]
    if not isinstance(raw_path, str) or not raw_path:
        raise ConfigError(f"{where}.path must be a non-empty string, got {raw_path!r}")
    path = base / raw_path
    try:
        check_input(path, error=ConfigError)
    except ConfigError as exc:  # quoted whole: the cause would repeat it
        raise ConfigError(f"{where}.path = {raw_path!r}: {exc}") from None
    name = entry.get("name")
    if name is not None and (not isinstance(name, str) or not _NAME.match(name)):
        raise ConfigError(
            f"{where}.name = {name!r}: use letters, digits and _ . + = , - "
            "(it names a folder; '@' is reserved for sweep labels)"
        )
    configs = common[0] + _config_paths(entry.get("config", []), f"{where}.config", base)
    own, own_origins = _overrides(entry.get("set", []), f"{where}.set")
    overrides, origins = common[1][0] + own, common[1][1] + own_origins
    if "prior" in entry:
        prior = entry["prior"]
        if prior not in {k.value for k in PriorKind}:
            allowed = ", ".join(repr(k.value) for k in PriorKind)
            raise ConfigError(f"{where}.prior = {prior!r} is not one of {allowed}")
        overrides += (f"prior.kind={prior}",)
        origins += (f"{where}.prior = {prior!r}",)
    topics = _topics(entry["topics"], f"{where}.topics") if "topics" in entry else None
    estimates = _estimates(entry.get("estimates", {}), f"{where}.estimates", base)
    return ManifestTrial(
        path=path, name=name, configs=configs, overrides=overrides, override_origins=origins,
        topics=topics, estimates=estimates,
    )


def load_manifest(path: Path) -> list[ManifestTrial]:
    """Read and validate a manifest (module docstring).

    Raises:
        ConfigError: unreadable TOML, an unknown key, a value of the wrong type, a
            missing trial path, or two trials with the same name.
    """
    path = Path(path)
    doc = read_toml(path)
    base = path.parent
    unknown = sorted(set(doc) - set(_TOP_KEYS))
    if unknown:
        raise ConfigError(
            f"{path}: unknown key {unknown[0]!r} (known: {', '.join(_TOP_KEYS)}; "
            "trials go in [[trial]] tables)"
        )
    entries = doc.get("trial")
    if not isinstance(entries, list) or not entries:
        raise ConfigError(f"{path}: trial: expected at least one [[trial]] table, got {entries!r}")
    common = (
        _config_paths(doc.get("config", []), f"{path}: config", base),
        _overrides(doc.get("set", []), f"{path}: set"),
    )
    trials = [_trial(e, f"{path}: trial[{i}]", base, common) for i, e in enumerate(entries)]
    names: dict[str, int] = {}
    for i, t in enumerate(trials):
        if t.name is None:
            continue
        if t.name in names:
            raise ConfigError(
                f"{path}: trial[{i}].name = {t.name!r} repeats trial[{names[t.name]}].name"
            )
        names[t.name] = i
    return trials
