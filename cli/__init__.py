"""The ``vo-eval`` command line: one click command per library entry point."""

from __future__ import annotations

import click

from vo_eval import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="vo-eval")
def main() -> None:
    """Evaluate planar 1-point RGB-D visual odometry (Fabian & Clayton 2014) against mocap."""


# Each command module registers itself below, one line each.
from vo_eval.cli.run import run  # noqa: E402

main.add_command(run)
from vo_eval.cli.inspect_cmd import inspect  # noqa: E402

main.add_command(inspect)
from vo_eval.cli.convert import convert  # noqa: E402

main.add_command(convert)
from vo_eval.cli.report import report  # noqa: E402

main.add_command(report)
from vo_eval.cli.compare import compare  # noqa: E402

main.add_command(compare)
from vo_eval.cli.check import check  # noqa: E402

main.add_command(check)
from vo_eval.cli.bounds_map import bounds_map  # noqa: E402

main.add_command(bounds_map)
from vo_eval.cli.simulate import simulate  # noqa: E402

main.add_command(simulate)
from vo_eval.cli.calibrate import calibrate_noise  # noqa: E402

main.add_command(calibrate_noise)
