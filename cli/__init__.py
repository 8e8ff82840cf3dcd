"""The ``vo-eval`` command line: one click command per library entry point."""

from __future__ import annotations

import click

from vo_eval import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vo-eval")
def main() -> None:
    """Evaluate planar 1-point RGB-D visual odometry (Fabian & Clayton 2014) against mocap."""


# Each command module registers itself below, one line each.
from .run import run  # noqa: E402

main.add_command(run)
from .inspect_cmd import inspect  # noqa: E402

main.add_command(inspect)
from .convert import convert  # noqa: E402

main.add_command(convert)
from .report import report  # noqa: E402

main.add_command(report)
from .compare import compare  # noqa: E402

main.add_command(compare)
from .check import check  # noqa: E402

main.add_command(check)
from .bounds_map import bounds_map  # noqa: E402

main.add_command(bounds_map)
from .simulate import simulate  # noqa: E402

main.add_command(simulate)
from .calibrate import calibrate_noise  # noqa: E402

main.add_command(calibrate_noise)
