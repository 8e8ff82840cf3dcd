"""Errors keep their cause (``raise ... from exc``) and ``vo-eval --debug`` shows it: the
user's one line is unchanged, the developer gets the traceback down to the library
exception that started it (issue 14, item 8)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner
from conftest import SAMPLE
from vo_eval.cli import main

from vo_eval.config import read_toml
from vo_eval.errors import ConfigError, InputError
from vo_eval.io.tum import read_tum_trajectory


def _bad_config(tmp_path: Path) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text("matching = = 1\n")
    return path


def _run(args: list[str], env: dict[str, str] | None = None) -> tuple[int, str]:
    result = CliRunner().invoke(main, args, env=env)
    assert isinstance(result.exception, SystemExit), result.exception
    return result.exit_code, result.stderr


def test_a_bad_input_is_one_line_without_debug(tmp_path: Path) -> None:
    config = _bad_config(tmp_path)
    code, stderr = _run(["run", str(SAMPLE), "-o", str(tmp_path / "o"), "-c", str(config)])
    assert code == 2
    assert stderr.splitlines() == [stderr.strip()], stderr  # exactly one line
    assert stderr.startswith(f"vo-eval: error: {config}: invalid TOML")
    assert "Traceback" not in stderr


@pytest.mark.parametrize(
    ("flag", "env"), [(["--debug"], None), ([], {"VO_EVAL_DEBUG": "1"})], ids=["flag", "env"]
)
def test_debug_adds_the_traceback_with_its_cause(
    tmp_path: Path, flag: list[str], env: dict[str, str] | None
) -> None:
    config = _bad_config(tmp_path)
    args = [*flag, "run", str(SAMPLE), "-o", str(tmp_path / "o"), "-c", str(config)]
    code, stderr = _run(args, env)
    assert code == 2  # the exit code does not change
    lines = stderr.splitlines()
    assert lines[0].startswith(f"vo-eval: error: {config}: invalid TOML")
    # the underlying library exception, then the one it caused, as Python chains them
    assert "tomllib.TOMLDecodeError" in stderr
    assert "The above exception was the direct cause of the following exception" in stderr
    assert lines[-1].startswith("vo_eval.errors.ConfigError: ")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("value", "on"), [("0", False), ("off", False), ("", False), ("x", True)])
def test_the_environment_variable(tmp_path: Path, value: str, on: bool) -> None:
    """Off by 0/off/empty; any other value turns it on rather than failing every command."""
    config = _bad_config(tmp_path)
    args = ["run", str(SAMPLE), "-o", str(tmp_path / "o"), "-c", str(config)]
    code, stderr = _run(args, {"VO_EVAL_DEBUG": value})
    assert code == 2 and stderr.startswith("vo-eval: error: ")
    assert ("Traceback" in stderr) == on


def test_readers_chain_the_library_error(tmp_path: Path) -> None:
    bad = _bad_config(tmp_path)
    with pytest.raises(ConfigError) as toml_err:
        read_toml(bad)
    assert isinstance(toml_err.value.__cause__, tomllib.TOMLDecodeError)

    binary = tmp_path / "groundtruth.txt"
    binary.write_bytes(b"\xff\xfe\x00 not text")
    with pytest.raises(InputError) as text_err:
        read_tum_trajectory(binary)
    assert isinstance(text_err.value.__cause__, UnicodeDecodeError)

    letters = tmp_path / "letters.txt"
    letters.write_text("1.0 a b c d e f g\n")
    with pytest.raises(InputError) as value_err:
        read_tum_trajectory(letters)
    assert isinstance(value_err.value.__cause__, ValueError)


def test_debug_shows_where_a_bad_estimate_file_was_refused(tmp_path: Path) -> None:
    """``--estimate`` names the estimate in its one line; under --debug the TUM reader's
    own error is still there as the cause."""
    est = tmp_path / "est.txt"
    est.write_text("1.0 nan 0 0 0 0 0 1\n")
    args = ["--debug", "run", str(SAMPLE), "-o", str(tmp_path / "o"), "--estimate", f"e={est}"]
    code, stderr = _run(args)
    assert code == 2
    assert stderr.splitlines()[0] == f"vo-eval: error: estimate 'e': {est}:1: non-finite pose " \
        "value in '1.0 nan 0 0 0 0 0 1'"
    assert "The above exception was the direct cause of the following exception" in stderr
    assert not (tmp_path / "o").exists()
