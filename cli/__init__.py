"""The ``vo-eval`` command line: one click command per library entry point.

A command's module is imported only when that command runs (or shows its own help), so
``vo-eval --help``, ``vo-eval check`` and shell completion do not pay for OpenCV, scipy,
matplotlib or the log readers (``python benchmarks/startup.py``). The modules themselves
import the library inside the command body; ``tests/test_cli_startup.py`` guards both.
"""

from __future__ import annotations

import gc
import importlib
import os
import sys
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import click

from vo_eval import __version__

from ._common import DEBUG_ENV, set_debug

if TYPE_CHECKING:
    from click.shell_completion import CompletionItem

# OpenBLAS (numpy's, scipy's and OpenCV's) starts a thread per core when it loads and keeps
# each spinning after a call; the VO's matrices are a few hundred rows by 3 to 36 columns,
# too small to share, so those threads only took CPU from the decode threads (a 200-frame
# run: 8.2 s of CPU against 7.7 s with one, alternated runs in `python
# benchmarks/end_to_end.py`). Set before numpy loads (it is read then, by every library's
# copy, and inherited by worker processes); a value the user set is kept.
BLAS_THREADS_ENV = "OPENBLAS_NUM_THREADS"
os.environ.setdefault(BLAS_THREADS_ENV, "1")


class LazyCommand(NamedTuple):
    """Where a command lives and the one-line help ``vo-eval --help`` shows for it."""

    target: str  # "module:attribute", the module relative to this package
    short_help: str  # the first sentence of the command's help (a test keeps them equal)


# Register a command with one entry here.
COMMANDS: Mapping[str, LazyCommand] = {
    "bounds-map": LazyCommand(
        "bounds_map:bounds_map",
        "Figure 9: the predicted per-match errors over the field of view.",
    ),
    "calibrate-noise": LazyCommand(
        "calibrate:calibrate_noise",
        "Measure the depth and feature noise of CAPTURE, recorded with the camera at rest.",
    ),
    "check": LazyCommand(
        "check:check",
        "Check RESULTS/summary.csv against a baseline; exit 1 when a metric got worse.",
    ),
    "compare": LazyCommand(
        "compare:compare",
        "Compare results folders A and B: each metric's B − A and which run is better.",
    ),
    "convert": LazyCommand("convert:convert", "Convert datasets and logs to ROS 2 bags in MCAP."),
    "inspect": LazyCommand(
        "inspect_cmd:inspect",
        "List the topics of the log LOG (an .mcap file, a ROS 1 .bag or a rosbag2 folder: "
        "types, counts, rates, time span), the topics `vo-eval run` would use with the "
        "same topic options, and the pose topics and TF transforms an --estimate could name.",
    ),
    "report": LazyCommand(
        "report:report", "Rewrite RESULTS_DIR/summary.{md,json,tex} and figures/ from its files."
    ),
    "run": LazyCommand(
        "run:run", "Run the 1-pt VO on INPUTS and evaluate it against motion capture."
    ),
    "simulate": LazyCommand(
        "simulate:simulate",
        "Simulate trials of a differential-drive robot with an RGB-D camera in a room.",
    ),
}


class LazyGroup(click.Group):
    """A group whose commands are imported on first use (click's "lazily loading
    subcommands"); listing them (``--help``, shell completion) uses the help kept in
    :data:`COMMANDS` and imports nothing."""

    def __init__(self, *args: Any, lazy: Mapping[str, LazyCommand], **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.lazy = lazy

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted({*super().list_commands(ctx), *self.lazy})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        if cmd_name not in self.lazy:
            return super().get_command(ctx, cmd_name)
        module, attr = self.lazy[cmd_name].target.split(":")
        command = getattr(importlib.import_module(f"{__name__}.{module}"), attr)
        if not isinstance(command, click.Command):
            raise TypeError(f"{self.lazy[cmd_name].target} is not a click command")
        return command

    def _listed(self, ctx: click.Context) -> list[tuple[str, click.Command]]:
        """Every command, the lazy ones as stand-ins that carry only their help."""
        return [
            (name, click.Command(name, help=self.lazy[name].short_help))
            if name in self.lazy
            else (name, self.commands[name])
            for name in self.list_commands(ctx)
        ]

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        listed = [(name, cmd) for name, cmd in self._listed(ctx) if not cmd.hidden]
        if listed:  # as click.Group.format_commands does it, without importing a command
            limit = formatter.width - 6 - max(len(name) for name, _ in listed)
            with formatter.section("Commands"):
                formatter.write_dl([(name, cmd.get_short_help_str(limit)) for name, cmd in listed])

    def shell_complete(self, ctx: click.Context, incomplete: str) -> list[CompletionItem]:
        from click.shell_completion import CompletionItem

        results = [
            CompletionItem(name, help=cmd.get_short_help_str())
            for name, cmd in self._listed(ctx)
            if name.startswith(incomplete) and not cmd.hidden
        ]
        # The options' completions: click.Command's, not click.Group's (that one lists the
        # commands through get_command, which would import every one).
        results.extend(click.Command.shell_complete(self, ctx, incomplete))
        return results

    def main(
        self,
        args: Sequence[str] | None = None,
        prog_name: str | None = None,
        complete_var: str | None = None,
        standalone_mode: bool = True,
        **extra: Any,
    ) -> Any:
        """As click's, but a usage error (an unknown option or command, a missing argument, a
        value click cannot convert) is one line on stderr like every other error, with the
        usage and where the help is, exit 2 (click prints it in four)."""
        if not standalone_mode:
            return super().main(args, prog_name, complete_var, standalone_mode, **extra)
        try:
            code = super().main(args, prog_name, complete_var, False, **extra)
        except click.exceptions.NoArgsIsHelpError as exc:  # `vo-eval` alone: the help
            exc.show()
            sys.exit(exc.exit_code)
        except click.exceptions.ClickException as exc:
            click.echo(usage_error_line(exc), err=True)
            sys.exit(exc.exit_code)
        except click.exceptions.Abort:
            click.echo("Aborted!", err=True)
            sys.exit(1)
        # A command that finished returns its value (click exits 0 on it); --help,
        # --version and ctx.exit(n) return their exit code.
        sys.exit(code if isinstance(code, int) and not isinstance(code, bool) else 0)

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        try:
            return super().resolve_command(ctx, args)
        except click.exceptions.NoSuchCommand as exc:  # "Did you mean" over the lazy names too
            raise click.exceptions.NoSuchCommand(
                exc.command_name, possibilities=self.list_commands(ctx), ctx=ctx
            ) from None


def usage_error_line(exc: click.exceptions.ClickException) -> str:
    """``vo-eval: error: MESSAGE (usage: ...; see 'vo-eval CMD --help')`` for a usage error,
    ``vo-eval: error: MESSAGE`` for another of click's errors: one line either way."""
    line = f"vo-eval: error: {' '.join(exc.format_message().split())}"
    ctx = exc.ctx if isinstance(exc, click.exceptions.UsageError) else None
    if ctx is None:
        return line
    usage = " ".join(ctx.get_usage().split()).removeprefix("Usage: ")
    return f"{line} (usage: {usage}; see '{ctx.command_path} --help')"


@click.group(
    cls=LazyGroup, lazy=COMMANDS, context_settings={"help_option_names": ["-h", "--help"]}
)
@click.version_option(__version__, prog_name="vo-eval")
@click.option(
    "--debug",
    is_flag=True,
    help=f"After an error's one line, print its traceback and its cause (also {DEBUG_ENV}=1).",
)
@click.pass_context
def main(ctx: click.Context, debug: bool) -> None:
    """Evaluate planar 1-point RGB-D visual odometry (Fabian & Clayton 2014) against mocap."""
    set_debug(ctx, debug)
    # When the command is done, the objects it leaves are left to the process's exit:
    # the interpreter's final collections would walk every one of them (after a run,
    # numpy, scipy, pandas and matplotlib: ~0.2 s, 10 % of decoding its frames).
    ctx.call_on_close(gc.freeze)
