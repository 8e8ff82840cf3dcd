r"""The plan of a ``vo-eval run``: every trial to run, with its config, before any runs.

Inputs are trial folders, logs, folders of trials and TOML manifests
(:mod:`vo_eval.app.manifest`); ``--set key=v1,v2`` sweeps (:func:`sweep_combinations`):
:func:`plan_trials` turns them into :class:`TrialSpec`\ s, each config validated, so a bad
value anywhere is refused before the first frame is read.
"""

from __future__ import annotations

import dataclasses
import itertools
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from vo_eval.app.manifest import is_manifest, load_manifest
from vo_eval.config import (
    Config,
    Correspondence,
    check_layer,
    check_renamed_overrides,
    config_from_tables,
    config_layers,
    override_layer,
)
from vo_eval.errors import ConfigError, InputError
from vo_eval.eval.estimates import EstimateSpec, check_estimate_specs
from vo_eval.io.source import discover_trials
from vo_eval.io.topics import TopicOptions

# Characters of a sweep label kept in a folder name; the rest become '_'.
_UNSAFE_LABEL = re.compile(r"[^A-Za-z0-9_.+=,-]")


# A trial's name names its folder under trials/ and its figures (``<trial>_cumulative.png``):
# file systems allow 255 bytes.
MAX_TRIAL_NAME_BYTES = 200


@dataclass(frozen=True)
class TrialSpec:
    """One trial to run: where it is, what it is called, and its resolved config.

    ``name`` is also the folder under ``trials/``: ``<trial>@<run_label>`` in a sweep.
    """

    name: str
    path: Path
    cfg: Config
    topics: TopicOptions | None = None
    run_label: str = ""
    reads: tuple[Path, ...] = ()  # every file and folder the trial reads, path first
    estimates: tuple[EstimateSpec, ...] = ()  # --estimate rows, in order (the manifest's first)
    notes: tuple[str, ...] = ()  # how it was planned, for its notes (a name made unique)


def setting_notes(cfg: Config) -> tuple[str, ...]:
    """Notes on settings the trial's other settings leave without effect, so that a value
    the user set and the run ignored is never silent."""
    steps = cfg.matching.prior_recentre_steps
    if steps and cfg.matching.correspondence is Correspondence.TRACKED:
        return (
            f"matching.prior_recentre_steps = {steps} changes nothing with tracked "
            "correspondences (matching.correspondence = tracked): it recentres re-detection's "
            "box only",
        )
    return ()


def split_sweep(text: str) -> tuple[str, list[str]]:
    """``key=v1,v2`` → ``(key, ["v1", "v2"])``; commas inside ``[]``, ``{}`` or quotes
    belong to one TOML value (``--set camera.extrinsic.offset_m=[0,0.1,0]`` is no sweep)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"--set {text!r}: expected section.key=value")
    parts: list[str] = []
    cur: list[str] = []
    depth = 0
    quote = ""
    for ch in raw:
        if quote:
            quote = "" if ch == quote else quote
        elif ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            parts.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    parts.append("".join(cur).strip())
    if len(parts) > 1:
        if any(not p for p in parts):
            raise ConfigError(f"--set {text!r}: empty value in a sweep")
        if len(set(parts)) != len(parts):
            raise ConfigError(f"--set {text!r}: a sweep value repeats")
    return key.strip(), parts


def sweep_combinations(overrides: Sequence[str]) -> list[tuple[str, tuple[str, ...]]]:
    """Expand ``--set key=v1,v2`` sweeps into ``(run_label, overrides)`` combinations.

    The cartesian product over the swept keys in the order given (the first key varies
    slowest); the label lists the swept keys only, ``k1=v1,k2=v2``. Without a sweep the
    result is ``[("", overrides)]``.
    """
    axes: list[list[tuple[str, str]]] = []  # per --set: its (label, override) choices
    swept: set[str] = set()
    keys: list[str] = []
    for text in overrides:
        key, values = split_sweep(text)
        keys.append(key)
        if len(values) > 1:
            swept.add(key)
            axes.append([(f"{key}={v}", f"{key}={v}") for v in values])
        else:
            axes.append([("", text)])
    again = sorted(k for k in swept if keys.count(k) > 1)
    if again:
        raise ConfigError(f"--set {again[0]}: a swept key is given more than once")
    combos = []
    for choice in itertools.product(*axes):
        label = ",".join(lab for lab, _ in choice if lab)
        combos.append((label, tuple(o for _, o in choice)))
    return combos


@dataclass(frozen=True)
class _BaseTrial:
    name: str
    path: Path
    configs: tuple[Path, ...]
    overrides: tuple[str, ...]
    topics: TopicOptions | None
    estimates: tuple[EstimateSpec, ...] = ()
    notes: tuple[str, ...] = ()
    override_origins: tuple[str, ...] = ()  # a manifest's place of each override


def _base_trials(inputs: Sequence[Path], topics: TopicOptions | None) -> list[_BaseTrial]:
    """Manifests expanded, folders discovered; names unique (``_2``, ``_3`` … on clashes)."""
    found: list[
        tuple[
            str | None, Path, tuple[Path, ...], tuple[str, ...], TopicOptions | None,
            tuple[EstimateSpec, ...], tuple[str, ...],
        ]
    ]  # fmt: skip
    found = []
    for inp in inputs:
        inp = Path(inp)
        if is_manifest(inp):
            for t in load_manifest(inp):
                found.append(
                    (t.name, t.path, t.configs, t.overrides, t.topics or topics, t.estimates,
                     t.override_origins)
                )
        else:
            found.extend((None, p, (), (), topics, (), ()) for p in discover_trials(inp))
    explicit = [name for name, *_ in found if name is not None]
    if len(set(explicit)) != len(explicit):
        dup = next(n for n in explicit if explicit.count(n) > 1)
        raise ConfigError(f"trial name {dup!r} is given by two manifests")
    taken = set(explicit)
    out: list[_BaseTrial] = []
    for name, path, configs, overrides, tops, estimates, origins in found:
        said: tuple[str, ...] = ()
        if name is None:
            # `x/..` and `.` have no name of their own: name them from where they lead
            named = path if path.name not in ("", "..") else Path(os.path.realpath(path))
            base = named.stem if path.is_file() else named.name
            name, k = base, 1
            while name in taken:
                k += 1
                name = f"{base}_{k}"
            taken.add(name)
            if k > 1:
                said = (f"named {name!r}: {base!r} is another trial's (name it in a manifest)",)
        out.append(_BaseTrial(name, path, configs, overrides, tops, estimates, said, origins))
    return out


def plan_trials(
    inputs: Sequence[Path],
    config_paths: Sequence[Path] = (),
    overrides: Sequence[str] = (),
    sensor: Path | None = None,
    topics: TopicOptions | None = None,
    estimates: Sequence[EstimateSpec] = (),
) -> list[TrialSpec]:
    """Discover the trials, expand the sweeps and resolve each one's config.

    Precedence, lowest first: a trial folder's ``vo-eval.toml``, the manifest's
    ``config`` files, ``--config``, ``--sensor``, the manifest's ``set`` and ``prior``,
    then ``--set`` (the command line beats the manifest). Sweep combinations come in
    the outer loop, trials in the inner one. ``estimates`` (``--estimate``) apply to
    every trial, after a manifest trial's own; a file estimate names one trial's
    trajectory, so it needs the run to have one trial path.
    """
    bases = _base_trials(inputs, topics)
    if not bases:
        raise InputError("no trials given")
    files = [e for e in estimates if e.path is not None]
    if files and len({os.path.realpath(b.path) for b in bases}) > 1:
        raise ConfigError(
            f"--estimate {files[0].name}={files[0].path}: a trajectory file is one trial's; "
            f"this run has {len(bases)} trials (name estimates per trial in a manifest)"
        )
    bases = [dataclasses.replace(b, estimates=(*b.estimates, *estimates)) for b in bases]
    for b in bases:
        check_estimate_specs(b.estimates, f"trial {b.name}")
    combos = sweep_combinations(overrides)
    # Each file is read and each layer validated once, before any combination is built:
    # a bad value at the end of a 40k-combination sweep is refused at once.
    base_layers = [
        config_layers(
            [*b.configs, *config_paths],
            b.overrides,
            dataset_dir=b.path if b.path.is_dir() else None,
            sensor=sensor,
            origins=b.override_origins,
        )
        for b in bases
    ]
    layers = {text: override_layer(text) for _, combo in combos for text in combo}
    for b in bases:  # any two --set texts of different keys meet in some combination
        check_renamed_overrides([*b.overrides, *layers], b.override_origins)
    for layer in itertools.chain(*base_layers, layers.values()):
        check_layer(layer)
    specs: list[TrialSpec] = []
    for label, combo in combos:
        folder = _UNSAFE_LABEL.sub("_", label)
        for b, base in zip(bases, base_layers, strict=True):
            cfg = config_from_tables([*base, *(layers[t] for t in combo)], checked=True)
            name = f"{b.name}@{folder}" if label else b.name
            gt_file = cfg.evaluation.gt_file
            est_files = [e.path for e in b.estimates if e.path is not None]
            reads = (b.path, *b.configs, *([Path(gt_file)] if gt_file else []), *est_files)
            specs.append(
                TrialSpec(name=name, path=b.path, cfg=cfg, topics=b.topics, run_label=label,
                          reads=reads, estimates=b.estimates,
                          notes=(*b.notes, *setting_notes(cfg)))
            )
    names = [s.name for s in specs]
    long = next((n for n in names if len(n.encode()) > MAX_TRIAL_NAME_BYTES), None)
    if long is not None:  # a folder under trials/, and figures named after it
        raise ConfigError(
            f"trial name {long[:40]!r}… is {len(long.encode())} bytes: at most "
            f"{MAX_TRIAL_NAME_BYTES} (it names a folder and files; shorten the name or the "
            "sweep's values)"
        )
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise ConfigError(f"two sweep combinations give the same trial folder {dup!r}")
    return specs
