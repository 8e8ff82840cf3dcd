"""Manifests of trials (vo_eval/app/manifest.py): paths, precedence, and errors naming the key."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from vo_eval.app.manifest import load_manifest
from vo_eval.app.plan import plan_trials
from vo_eval.config import PriorKind
from vo_eval.errors import ConfigError
from vo_eval.io.topics import TopicOptions


@pytest.fixture
def root(tmp_path: Path) -> Path:
    for name in ("a", "b"):
        (tmp_path / "data" / name).mkdir(parents=True)
        (tmp_path / "data" / name / "rgb.txt").write_text("")
    (tmp_path / "cfg.toml").write_text("[matching]\nk_b = 2.0\n")
    return tmp_path


def _write(root: Path, text: str) -> Path:
    path = root / "datasets.toml"
    path.write_text(text)
    return path


def test_paths_are_relative_to_the_manifest_and_keys_are_read(root: Path) -> None:
    path = _write(
        root,
        'config = "cfg.toml"\nset = ["evaluation.rpe_delta_s=0.5"]\n'
        '[[trial]]\npath = "data/a"\nname = "first"\nset = ["matching.k_b=3.0"]\n'
        'prior = "zero"\ntopics = {rgb = "/cam/rgb", gt = "/mocap", use_log_time = true}\n'
        '[[trial]]\npath = "data/b"\n',
    )
    a, b = load_manifest(path)
    assert a.path == root / "data" / "a" and a.name == "first"
    assert a.configs == (root / "cfg.toml",)
    assert a.overrides == ("evaluation.rpe_delta_s=0.5", "matching.k_b=3.0", "prior.kind=zero")
    assert a.topics == TopicOptions(rgb_topic="/cam/rgb", gt_topic="/mocap", use_log_time=True)
    assert b.name is None and b.topics is None


def test_precedence_manifest_over_its_config_and_command_line_over_all(root: Path) -> None:
    path = _write(
        root,
        'config = "cfg.toml"\n[[trial]]\npath = "data/a"\nset = ["matching.delta_max_m=0.01"]\n'
        'prior = "zero"\n[[trial]]\npath = "data/b"\n',
    )
    a, b = plan_trials([path], overrides=["matching.delta_max_m=0.02"])
    assert a.cfg.matching.k_b == 2.0 and b.cfg.matching.k_b == 2.0  # the manifest's config
    assert a.cfg.prior.kind is PriorKind.ZERO and b.cfg.prior.kind is PriorKind.CONSTANT_VELOCITY
    assert a.cfg.matching.delta_max_m == 0.02  # --set beats the manifest's set
    assert [a.name, b.name] == ["a", "b"]


def test_names_do_not_clash_with_folders_of_the_same_name(root: Path) -> None:
    path = _write(root, '[[trial]]\npath = "data/a"\n[[trial]]\npath = "data/b"\nname = "a"\n')
    renamed, named = plan_trials([path])
    assert [renamed.name, named.name] == ["a_2", "a"]
    # ... and the renamed trial says so in its notes (it used to be silent)
    assert renamed.notes == ("named 'a_2': 'a' is another trial's (name it in a manifest)",)
    assert named.notes == ()


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ('[[trial]]\npath = "data/a"\nfoo = 1\n', "trial[0]: unknown key 'foo'"),
        ('[[trial]]\nname = "x"\n', "trial[0]: missing key 'path'"),
        ('[[trial]]\npath = 3\n', "trial[0].path must be a non-empty string, got 3"),
        ('[[trial]]\npath = "data/zz"\n', "trial[0].path = 'data/zz'"),
        ('[[trial]]\npath = "data/a"\nname = "x/y"\n', "trial[0].name = 'x/y'"),
        ('[[trial]]\npath = "data/a"\nname = "a@b"\n', "'@' is reserved"),
        ('[[trial]]\npath = "data/a"\nconfig = [1]\n', "trial[0].config must be a string or"),
        ('[[trial]]\npath = "data/a"\nconfig = "no.toml"\n', "trial[0].config[0] = 'no.toml'"),
        ('[[trial]]\npath = "data/a"\nset = ["k_b"]\n', "trial[0].set[0] = 'k_b'"),
        ('[[trial]]\npath = "data/a"\nprior = "magic"\n', "trial[0].prior = 'magic' is not one of"),
        ('[[trial]]\npath = "data/a"\ntopics = "x"\n', "trial[0].topics must be a table"),
        ('[[trial]]\npath = "data/a"\ntopics = {rgbb = "/x"}\n', "topics: unknown key 'rgbb'"),
        ('[[trial]]\npath = "data/a"\ntopics = {rgb = 1}\n', "trial[0].topics.rgb must be a"),
        ('[[trial]]\npath = "data/a"\nname = "x"\n[[trial]]\npath = "data/b"\nname = "x"\n',
         "trial[1].name = 'x' repeats trial[0].name"),
        ("trial = 3\n", "trial: expected at least one [[trial]] table"),
        ("trial = [3]\n", "trial[0] must be a table, got 3"),
        ('path = "data/a"\n', "unknown key 'path'"),
        ("[[trial]\n", "invalid TOML"),
        ('[[trial]]\npath = "data/a"\nestimates = "x.txt"\n', "trial[0].estimates must be a"),
        ('[[trial]]\npath = "data/a"\nestimates = {orb = 1}\n', "trial[0].estimates.orb must"),
        ('[[trial]]\npath = "data/a"\nestimates = {Orb = "x.txt"}\n', "estimate name 'Orb'"),
        ('[[trial]]\npath = "data/a"\nestimates = {unweighted = "x"}\n', "is taken"),
    ],
)
def test_errors_name_the_manifest_and_the_key(root: Path, text: str, fragment: str) -> None:
    path = _write(root, text)
    with pytest.raises(ConfigError) as info:
        load_manifest(path)
    assert str(path) in str(info.value)
    assert fragment in str(info.value)


@pytest.mark.parametrize(
    ("text", "start"),
    [
        ('[[trial]]\npath = "data/a"\nset = ["matching.k_b=-1"]\n',
         "trial[0].set[0] = 'matching.k_b=-1': matching.k_b must be > 0"),
        ('set = ["matching.k_b=-1"]\n[[trial]]\npath = "data/a"\n',
         "set[0] = 'matching.k_b=-1': matching.k_b must be > 0"),
        ('[[trial]]\npath = "data/a"\nset = ["matching.nokey=1"]\n',
         "trial[0].set[0] = 'matching.nokey=1': unknown key"),
        ('[[trial]]\npath = "data/a"\nset = ["evaluation.estimate_time_offset=true", '
         '"evaluation.apply_time_offset=false"]\n',
         "trial[0].set[0] = 'evaluation.estimate_time_offset=true' and "),
    ],
)
def test_a_bad_value_in_a_manifest_set_names_its_place(root: Path, text: str, start: str) -> None:
    """Not "--set …": the user wrote no --set; the manifest and the entry are named."""
    path = _write(root, text)
    with pytest.raises(ConfigError) as info:
        plan_trials([path])
    assert str(info.value).startswith(f"{path}: {start}"), str(info.value)


def test_a_command_line_set_is_still_named_as_one(root: Path) -> None:
    path = _write(root, '[[trial]]\npath = "data/a"\nset = ["matching.k_b=2"]\n')
    with pytest.raises(ConfigError, match=r"^--set matching.k_b=x: matching.k_b must be"):
        plan_trials([path], overrides=["matching.k_b=x"])


def test_estimates_per_trial_and_from_the_command_line(root: Path) -> None:
    """A trial's ``estimates`` (files relative to the manifest, topics as they are) come
    first, then every ``--estimate``; a name given twice is refused."""
    from vo_eval.eval.estimates import parse_estimate

    path = _write(
        root,
        '[[trial]]\npath = "data/a"\n'
        'estimates = {"orb:camera" = "orb.txt", ekf = "/odometry/filtered"}\n'
        '[[trial]]\npath = "data/b"\n',
    )
    a, b = load_manifest(path)
    assert [(e.name, e.path, e.topic, e.convention) for e in a.estimates] == [
        ("orb", root / "orb.txt", None, "camera"), ("ekf", None, "/odometry/filtered", "world"),
    ]
    assert b.estimates == ()
    specs = plan_trials([path], estimates=[parse_estimate("tf=/tf:odom->base_link")])
    assert [e.name for e in specs[0].estimates] == ["orb", "ekf", "tf"]
    assert [e.name for e in specs[1].estimates] == ["tf"]
    assert root / "orb.txt" in specs[0].reads  # checked by the input guard
    with pytest.raises(ConfigError, match="'orb' is given twice"):
        plan_trials([path], estimates=[parse_estimate("orb=/odom")])
    with pytest.raises(ConfigError, match="a trajectory file is one trial's"):
        plan_trials([path], estimates=[parse_estimate("x=x.txt")])


def test_a_trial_name_too_long_for_a_file_name_is_refused_before_the_run(root: Path) -> None:
    """260 bytes of name failed with an OSError traceback after the whole run."""
    path = _write(root, f'[[trial]]\npath = "data/a"\nname = "{"n" * 260}"\n')
    with pytest.raises(ConfigError, match=r"is 260 bytes: at most 200"):
        plan_trials([path])
    sweep = _write(root, '[[trial]]\npath = "data/a"\n')
    with pytest.raises(ConfigError, match=r"at most 200"):
        plan_trials([sweep], overrides=[f"sensor.source={'x' * 300},y"])


def test_a_config_file_that_cannot_be_read_is_named_with_why(root: Path) -> None:
    os.mkfifo(root / "fifo.toml")
    for name, why in (("nope.toml", "not found"), ("fifo.toml", "not a regular file (a FIFO)"),
                      ("data", "is a folder, not a file")):  # fmt: skip
        path = _write(root, f'config = "{name}"\n[[trial]]\npath = "data/a"\n')
        with pytest.raises(ConfigError) as err:
            load_manifest(path)
        assert str(err.value).endswith(f"config file {root / name}: {why}"), str(err.value)
