"""Start-up: ``vo-eval`` imports a command's module only when it runs, and the module
imports its library only in the command's body (issue 15, item 1).

Which modules a command loads is read from ``sys.modules`` of a fresh interpreter after
the command ran, so an import anywhere on its path (a command module's top, a library
module it needs) is caught, however indirect.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import click
import pytest
from click.testing import CliRunner
from test_mcap_reader import rgbd_log
from test_report_synthetic import make_results
from test_rosbags_log import small_bag
from vo_eval.cli import COMMANDS, LazyGroup, main

from vo_eval import __version__

# What each kind of command may not load. Numpy is in the --help set because its import
# alone is about 2× `import click` (the target is 4× for `vo-eval --help`).
HEAVY = ("matplotlib", "scipy", "cv2", "mcap", "mcap_ros2", "rosbags", "apsw")
HELP_FORBIDDEN = (*HEAVY, "numpy", "pandas")

_PROBE = """
import json, sys
from vo_eval.cli import main
try:
    main(sys.argv[2:], prog_name="vo-eval")
    code = 0
except SystemExit as exc:
    code = exc.code
with open(sys.argv[1], "w") as fh:
    json.dump({"code": code, "modules": sorted(sys.modules)}, fh)
"""


def _loaded(tmp_path: Path, *args: str, env: dict[str, str] | None = None) -> set[str]:
    """The top-level packages loaded by ``vo-eval ARGS`` in a fresh interpreter; the
    command must exit 0."""
    out = tmp_path / "probe.json"
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, str(out), *args],
        capture_output=True, text=True, timeout=120, env={**os.environ, **(env or {})},
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    probe = json.loads(out.read_text())
    assert probe["code"] == 0, proc.stdout + proc.stderr
    return {m.split(".")[0] for m in probe["modules"]}


@pytest.mark.parametrize("args", [["--help"], ["--version"], ["--help", "check"]])
def test_the_group_loads_no_library(tmp_path: Path, args: list[str]) -> None:
    loaded = _loaded(tmp_path, *args)
    assert "click" in loaded  # the probe sees what was imported
    assert loaded.isdisjoint(HELP_FORBIDDEN), sorted(loaded & set(HELP_FORBIDDEN))


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_a_commands_help_loads_no_library(tmp_path: Path, name: str) -> None:
    loaded = _loaded(tmp_path, name, "--help")
    assert loaded.isdisjoint(HELP_FORBIDDEN), sorted(loaded & set(HELP_FORBIDDEN))


def test_completing_a_command_name_loads_no_command(tmp_path: Path) -> None:
    env = {"_VO_EVAL_COMPLETE": "bash_complete", "COMP_WORDS": "vo-eval c", "COMP_CWORD": "1"}
    loaded = _loaded(tmp_path, env=env)
    assert loaded.isdisjoint(HELP_FORBIDDEN), sorted(loaded & set(HELP_FORBIDDEN))


def test_check_and_compare_load_tables_only(tmp_path: Path) -> None:
    """They read summary.csv with pandas (report.tables); nothing draws or decodes."""
    root = make_results(tmp_path / "res")
    baseline = tmp_path / "baseline.json"
    update = [str(root), "--baseline", str(baseline), "--update-baseline"]
    assert CliRunner().invoke(main, ["check", *update]).exit_code == 0
    for args in (["check", str(root), "--baseline", str(baseline)],
                 ["compare", str(root), str(root)]):  # fmt: skip
        loaded = _loaded(tmp_path, *args)
        assert "pandas" in loaded  # the command did run
        assert loaded.isdisjoint(HEAVY), (args[0], sorted(loaded & set(HEAVY)))


def test_inspect_loads_only_its_logs_reader(tmp_path: Path) -> None:
    """An MCAP's index and topics need mcap, a bag's rosbags; neither decodes an image."""
    logs = {"mcap": rgbd_log(tmp_path / "log.mcap"), "rosbags": small_bag(tmp_path, "ros1")}
    for reader, log in logs.items():
        loaded = _loaded(tmp_path, "inspect", str(log))
        assert reader in loaded
        forbidden = {"matplotlib", "scipy", "cv2", "pandas", *logs} - {reader}
        assert loaded.isdisjoint(forbidden), (reader, sorted(loaded & forbidden))


_FIRST_FRAME_PROBE = """
import json, sys
from pathlib import Path
from vo_eval.app import run as app_run
from vo_eval.config import load_config
from vo_eval.io.tum import TumSource

LIBS = ("scipy", "pandas", "matplotlib")
seen = {}
loaders = TumSource.frame_loaders

def recording(self):
    for k, load in enumerate(loaders(self)):
        if k == 0:
            seen["first_frame"] = [m for m in LIBS if m in sys.modules]
        yield load

TumSource.frame_loaders = recording
seen["imported"] = [m for m in LIBS if m in sys.modules]
trial = Path(sys.argv[2])
spec = app_run.TrialSpec("t", trial, load_config([], dataset_dir=trial))
app_run.run_and_draw(spec, figures=sys.argv[3] == "1", writing=sys.argv[4] == "1")
import threading
for t in threading.enumerate():  # without figures the trial does not wait for them
    if t.name == "vo-eval-imports":
        t.join()
seen["after"] = [m for m in LIBS if m in sys.modules]
seen["tables"] = "vo_eval.report.tables" in sys.modules
seen["unused"] = [m for m in ("scipy.signal", "scipy.stats") if m in sys.modules]
Path(sys.argv[1]).write_text(json.dumps(seen))
"""


@pytest.mark.parametrize(("figures", "writing"), [(False, False), (True, False), (False, True)])
def test_a_trial_decodes_before_it_imports_scipy_pandas_or_matplotlib(
    tmp_path: Path, figures: bool, writing: bool
) -> None:
    """The libraries a trial needs after its frames are read load once the decoding has
    started, so that their import overlaps it (app.executors.HEAVY_MODULES); a trial run
    in the process that writes the results also imports what writes them
    (app.run.WRITING_MODULES: pandas), and only then."""
    from conftest import cut_sample

    trial = cut_sample(tmp_path / "t", 6)
    out = tmp_path / "probe.json"
    proc = subprocess.run(
        [sys.executable, "-c", _FIRST_FRAME_PROBE, str(out), str(trial), str(int(figures)),
         str(int(writing))],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    seen = json.loads(out.read_text())
    assert seen["imported"] == [] and seen["first_frame"] == []
    assert seen["after"] == ["scipy", *(["pandas"] if figures or writing else []),
                             *(["matplotlib"] if figures else [])]
    assert seen["tables"] == writing
    assert seen["unused"] == []  # 0.7 s of imports for two filters (vo_eval.eval.filters)


# ------------------------------------------------------------------ the table of commands


def _command(name: str) -> click.Command:
    command = main.get_command(click.Context(main), name)
    assert command is not None
    return command


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_table_help_is_the_commands_own(name: str) -> None:
    command = _command(name)
    assert command.name == name
    assert COMMANDS[name].short_help == command.get_short_help_str(limit=10**6)


def _listing(group: click.Group, width: int) -> tuple[str, list[tuple[str, str | None]]]:
    ctx = click.Context(group, terminal_width=width, max_content_width=width)
    formatter = ctx.make_formatter()
    group.format_commands(ctx, formatter)
    completions = [(c.value, c.help) for c in group.shell_complete(ctx, "c")]
    return formatter.getvalue(), completions


@pytest.mark.parametrize("width", [40, 80, 200])
def test_listing_is_what_the_loaded_commands_show(width: int) -> None:
    """``--help`` and completion from the table read exactly as click shows the commands
    themselves, at any terminal width (the table's help is cut where click cuts it)."""
    eager = click.Group("vo-eval", commands={name: _command(name) for name in COMMANDS})
    lazy = LazyGroup("vo-eval", lazy=COMMANDS)
    assert _listing(lazy, width) == _listing(eager, width)
    text, completions = _listing(lazy, width)
    assert all(f"  {name} " in text for name in COMMANDS)
    assert [c for c, _ in completions] == sorted(n for n in COMMANDS if n.startswith("c"))


def test_unknown_command_is_clicks_usage_error() -> None:
    result = CliRunner().invoke(main, ["chek"])
    assert result.exit_code == 2
    assert "No such command 'chek'. Did you mean 'check'?" in result.output


@pytest.mark.parametrize(
    ("args", "message", "command"),
    [
        (["run", "--bogus"], "No such option '--bogus'.", "vo-eval run"),
        (["chek"], "No such command 'chek'. Did you mean 'check'?", "vo-eval"),
        (["run"], "Missing argument 'INPUTS...'.", "vo-eval run"),
        (["run", "x", "--out", "o", "--jobs", "abc"], "Invalid value for '--jobs'",
         "vo-eval run"),
        # click raises this one without its command (it prints no usage for it either)
        (["check", "--baseline"], "Option '--baseline' requires an argument.", None),
        (["--bogus"], "No such option '--bogus'.", "vo-eval"),
    ],
)
def test_a_usage_error_is_one_line_like_every_other_error(
    args: list[str], message: str, command: str | None
) -> None:
    """click prints a usage error in four lines (usage, hint, blank, error): here it is
    one, with the usage and where the help is, exit 2."""
    result = CliRunner().invoke(main, args, prog_name="vo-eval")
    assert result.exit_code == 2
    assert result.stdout == ""
    lines = result.stderr.splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(f"vo-eval: error: {message}"), lines[0]
    if command is None:
        assert lines[0] == f"vo-eval: error: {message}"
        return
    assert lines[0].endswith(f"; see '{command} --help')"), lines[0]
    assert f"(usage: {command} [OPTIONS]" in lines[0]


def test_no_command_shows_the_help() -> None:
    result = CliRunner().invoke(main, [], prog_name="vo-eval")
    assert result.exit_code == 2
    assert result.output.startswith("Usage: vo-eval [OPTIONS] COMMAND [ARGS]...")
    assert "Commands:" in result.output and "vo-eval: error" not in result.output


def test_help_and_a_finished_command_exit_0() -> None:
    assert CliRunner().invoke(main, ["run", "--help"], prog_name="vo-eval").exit_code == 0
    assert CliRunner().invoke(main, ["--help"], prog_name="vo-eval").exit_code == 0


def test_version() -> None:
    result = CliRunner().invoke(main, ["--version"])
    assert result.exit_code == 0
    assert result.output == f"vo-eval, version {__version__}\n"


def test_a_finished_command_leaves_its_objects_to_the_exit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # The interpreter's final collections would walk every object a run leaves (~0.2 s
    # after a run): frozen, they are skipped.
    import gc

    frozen: list[bool] = []
    monkeypatch.setattr(gc, "freeze", lambda: frozen.append(True))
    result = CliRunner().invoke(main, ["check", "--help"])
    assert result.exit_code == 0
    assert frozen == [True]


_BLAS_PROBE = """
import os, sys
import vo_eval.cli
import numpy, scipy.spatial, cv2  # each loads its own OpenBLAS
print(os.environ["OPENBLAS_NUM_THREADS"], len(os.listdir("/proc/self/task")))
"""


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="counts threads in /proc")
def test_the_command_line_keeps_openblas_to_one_thread_unless_the_user_set_it() -> None:
    """Loading the command line before numpy sets ``OPENBLAS_NUM_THREADS=1``: numpy's,
    scipy's and OpenCV's OpenBLAS then start no threads (one a core otherwise, each
    spinning beside the decode threads). A value the user set stays."""
    from vo_eval.cli import BLAS_THREADS_ENV

    clean = {k: v for k, v in os.environ.items() if k != BLAS_THREADS_ENV}

    def probe(**extra: str) -> list[str]:
        proc = subprocess.run([sys.executable, "-c", _BLAS_PROBE], capture_output=True,
                              text=True, timeout=120, env={**clean, **extra}, check=True)
        return proc.stdout.split()

    assert probe() == ["1", "1"]  # the main thread alone
    assert probe(**{BLAS_THREADS_ENV: "2"})[0] == "2"
