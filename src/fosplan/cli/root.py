"""The ``fosplan`` application: its root options and its commands, in help order.

:func:`main` is the console script: it runs :data:`app` through
:func:`fosplan.cli.common.run_cli`, which maps every way a command can end to the exit
codes of ``docs/cli.md`` (0 ok, 1 infeasible, 2 invalid input, 3 internal error).
"""

from __future__ import annotations

import gc
import logging
import sys
import warnings
from collections.abc import Sequence
from typing import Annotated, NoReturn

import typer

from fosplan import __version__
from fosplan.cli import campaign, cell, imports, kernels, realdata, reporting, serve
from fosplan.cli.common import DEBUG_ENV, run_cli

__all__ = ["app", "main"]

logger = logging.getLogger(__name__)

app = typer.Typer(
    name="fosplan",
    help=(
        "Plan fast and safe suction transport of deformable packages: a trajectory is as "
        "fast as the robot allows while the predicted Factor of Safety (FOS) stays above a "
        "threshold on every package edge."
    ),
    no_args_is_help=True,
    add_completion=True,
    pretty_exceptions_enable=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"fosplan {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_version, is_eager=True, help="Print the version."),
    ] = False,
    verbose: Annotated[
        int, typer.Option("--verbose", "-v", count=True, help="More log output (-vv: debug).")
    ] = 0,
    debug: Annotated[bool, typer.Option(
        "--debug", help=f"On an internal error (exit code 3) print its traceback instead of "
                        f"saving it to a file (also: {DEBUG_ENV}=1).")] = False,
) -> None:
    del debug  # read by run_cli, which maps the errors
    level = logging.WARNING - 10 * min(verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s")
    warnings.showwarning = _log_warning


def _log_warning(message: Warning | str, category: type[Warning], filename: str,
                 lineno: int, file: object = None, line: str | None = None) -> None:
    """A Python warning as one log line (``WARNING fosplan.cli: ...``), without the
    source file, line number and code line that the default display adds."""
    logging.getLogger("fosplan.cli").warning("%s", message)


#: The commands in the order ``fosplan --help`` lists them: (name, function).
COMMANDS = (
    ("robot", cell.robot),
    ("curvature", realdata.curvature),
    ("model1", realdata.model1),
    ("amplitude", realdata.amplitude),
    ("calibrate", realdata.calibrate),
    ("simulate", campaign.simulate),
    ("train", campaign.train),
    ("evaluate", reporting.evaluate),
    ("pickup", cell.pickup),
    ("plan", cell.plan),
    ("execute", cell.execute),
    ("demo", reporting.demo),
    ("testbed-check", reporting.testbed_check),
    ("compile-kernels", kernels.compile_kernels),
    ("serve", serve.serve),
)

for _name, _command in COMMANDS:
    app.command(_name)(_command)
app.add_typer(imports.app, name="import")


def main(argv: Sequence[str] | None = None) -> NoReturn:
    """Entry point of the ``fosplan`` console script: run a command and exit.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program name; default ``sys.argv[1:]``.

    Raises
    ------
    SystemExit
        Always, with the exit code of :func:`fosplan.cli.common.run_cli`.
    """
    code = run_cli(typer.main.get_command(app), argv, prog_name="fosplan")
    # The process ends here: move every live object out of the collector's reach, so that
    # the interpreter's last collection does not walk a campaign's recordings or a
    # model's arrays (0.15 s after `fosplan simulate --campaign training`). Files are
    # closed and exit handlers still run.
    gc.freeze()
    sys.exit(code)
