"""What the commands share: the exit codes, the error mapping, option types and checks.

The exit codes (``docs/cli.md``, "Exit codes and errors"): :data:`OK_EXIT_CODE` 0,
:data:`INFEASIBLE_EXIT_CODE` 1 (``fosplan plan`` found no safe trajectory),
:data:`ERROR_EXIT_CODE` 2 (invalid input), :data:`INTERNAL_EXIT_CODE` 3 (a bug).

Every command is wrapped by :func:`reports_errors`: a library error (any
:class:`~fosplan.errors.FosplanError`) or an operating-system error becomes the line
``error: MESSAGE`` on stderr (with ``--json``: the JSON error document on stdout) and
exit code 2, never a traceback. The argument checks here raise
:class:`~fosplan.errors.ValidationError`, so a bad option takes the same path.
:func:`run_cli`, behind the ``fosplan`` entry point, maps what is left: click's usage
errors (an option of the wrong type or out of its range) to exit code 2, and any
other exception to exit code 3 with a one-line message and the traceback saved to a
file (printed instead with ``--debug`` or ``FOSPLAN_DEBUG=1``).
"""

from __future__ import annotations

import enum
import functools
import json
import logging
import os
import sys
import tempfile
import traceback
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, Final, ParamSpec, TypeVar

import typer

from fosplan.cli.paths import check_folder_path, check_output_file, check_output_folder
from fosplan.core.choices import Decision, FosModel, Strategy
from fosplan.errors import FileFormatError, FosplanError, ValidationError

if TYPE_CHECKING:
    from rich.console import Console

__all__ = [
    "DEBUG_ENV",
    "DECISIONS",
    "ERROR_EXIT_CODE",
    "INFEASIBLE_EXIT_CODE",
    "INTERNAL_EXIT_CODE",
    "INTERRUPTED_EXIT_CODE",
    "MAX_REPEATS",
    "MAX_SEED",
    "OK_EXIT_CODE",
    "USER_ERRORS",
    "WORKERS_PER_CPU",
    "Campaign",
    "ConfigOption",
    "Decision",
    "FosModel",
    "JsonOption",
    "Prior",
    "PriorOption",
    "Strategy",
    "check_folder_path",
    "check_fos_model",
    "check_output_file",
    "check_output_folder",
    "check_prior",
    "check_repeats",
    "check_seed",
    "decision_z",
    "echo_error",
    "load_cell",
    "max_workers",
    "reports_errors",
    "resolve_workers",
    "run_cli",
    "seed_option",
    "stage_spinner",
    "stderr_console",
]

logger = logging.getLogger(__name__)

P = ParamSpec("P")
R = TypeVar("R")

#: Exit code of success.
OK_EXIT_CODE: Final = 0

#: Exit code of ``fosplan plan`` when no trajectory keeps the FOS above the threshold
#: (a result, not an error: the reason is printed and nothing is written).
INFEASIBLE_EXIT_CODE: Final = 1

#: Exit code of invalid input: a bad option value, a missing or malformed file (as
#: click uses for a usage error).
ERROR_EXIT_CODE: Final = 2

#: Exit code of an internal error: an exception fosplan did not expect, a bug.
INTERNAL_EXIT_CODE: Final = 3

#: Exit code of an interrupted run (Ctrl-C): 128 + SIGINT, as a shell reports it.
INTERRUPTED_EXIT_CODE: Final = 130

#: Environment variable that, set to 1, prints the traceback of an internal error
#: (as the root option ``--debug`` does).
DEBUG_ENV: Final = "FOSPLAN_DEBUG"

#: Largest ``--seed``: seeds are non-negative integers below 2**32, the range every
#: numpy seeding interface accepts unchanged.
MAX_SEED: Final = 2**32 - 1

#: Largest ``--repeats`` (executions per trajectory or pickups per package and path).
#: One execution on the virtual cell takes a few milliseconds, so 1000 of them take
#: seconds for ``execute``; for ``evaluate`` and ``testbed-check`` (default 10) the
#: executions grow 100-fold, hours on one machine: the most worth waiting for.
MAX_REPEATS: Final = 1000

#: Largest ``--workers`` per CPU of the machine: local processes beyond the CPU count
#: only add memory (a few hundred MB each) and contention; a cluster goes through
#: ``--scheduler``.
WORKERS_PER_CPU: Final = 4

#: Exceptions every command reports as a message: fosplan's own family and the
#: operating system's (a missing, unreadable or unwritable file).
USER_ERRORS: Final[tuple[type[Exception], ...]] = (FosplanError, OSError)

#: ``--decision`` values: the GPR mean, or its lower confidence bound.
DECISIONS: Final = tuple(d.value for d in Decision)

#: ``--json`` of the commands whose JSON is their ordinary output, machine-readable.
JsonOption = Annotated[bool, typer.Option("--json", help="Machine-readable output.")]

# The closed choices of the options, as enums so that --help lists them and the shell
# completes them: Strategy, FosModel and Decision are fosplan.core.choices' (the
# library's own); the testbed's mirror its constants (kept lazy here: the CLI imports
# no heavy module before a command runs), and a test checks they are the same.


class Prior(enum.StrEnum):
    """``--prior`` (:data:`fosplan.testbed.CELL_PRIORS`)."""

    paper = "paper"
    stress = "stress"


class Campaign(enum.StrEnum):
    """``--campaign`` of ``fosplan simulate`` (:data:`fosplan.testbed.campaign.CAMPAIGNS`)."""

    training = "training"
    evaluation = "evaluation"


#: ``--prior``: the cell prior of the virtual cell.
PriorOption = Annotated[Prior, typer.Option(
    help="Cell prior of the virtual cell: paper (the paper-faithful default) or stress "
         "(harsher; docs/testbed.md, 'Cell priors').")]

#: ``--config``: the robot cell (``cell.toml``, :mod:`fosplan.data.cell_config`).
ConfigOption = Annotated[Path | None, typer.Option(
    "--config", help="Cell config (cell.toml): URDF, TCP offset, joint limits (jerk "
                     "included), joint names, gripper, threshold, model, camera; default "
                     "the shipped iiwa 7 cell (docs/robot.md, 'Cell config').")]


def load_cell(config: Path | None) -> Any:
    """The :class:`~fosplan.data.cell_config.CellConfig` of ``--config`` (None: shipped).

    Raises
    ------
    FileFormatError
        An unreadable or invalid cell file (naming the key).
    """
    from fosplan.data.cell_config import read_cell_config

    return read_cell_config(config)


def _error_document(message: str, *, field: str | None, exit_code: int,
                    **extra: Any) -> dict[str, Any]:
    """The JSON form of an error: ``{"error", "field", "exit_code", ...}``."""
    return {"error": message, "field": field, "exit_code": exit_code} | extra


def echo_error(message: str, *, as_json: bool, exit_code: int = ERROR_EXIT_CODE,
               field: str | None = None, **extra: Any) -> None:
    """Print an error the one way every command does.

    Parameters
    ----------
    message : str
        The message, one line.
    as_json : bool
        The command was given ``--json``: print the JSON error document
        ``{"error": message, "field": field, "exit_code": exit_code, **extra}`` on
        stdout; otherwise the line ``error: message`` in red on stderr.
    exit_code : int, default :data:`ERROR_EXIT_CODE`
        The exit code that follows, recorded in the JSON document.
    field : str or None, optional
        The option or field at fault, when known.
    **extra
        Further keys of the JSON document (``path``, ``traceback``).
    """
    if as_json:
        typer.echo(json.dumps(_error_document(message, field=field, exit_code=exit_code,
                                              **extra)))
    else:
        typer.secho(f"error: {message}", err=True, fg=typer.colors.RED)


def _one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines included) made one space."""
    return " ".join(text.split())


def reports_errors(
    *extra: type[Exception],
) -> Callable[[Callable[P, R]], Callable[P, R]]:
    """Decorate a command so that user errors end it with a message and exit code 2.

    Parameters
    ----------
    *extra : type of Exception
        Exceptions reported like :data:`USER_ERRORS` by this command as well (e.g.
        ``ValueError`` where a numerical library rejects the data).

    Returns
    -------
    callable
        A decorator. The wrapped command keeps its name, docstring and signature (so
        typer builds the same options); a caught exception ``exc`` is printed by
        :func:`echo_error` (``error: {exc}`` on stderr, or the JSON error document on
        stdout when the command's ``as_json`` argument is true, with the error's
        ``field`` and, for a file error, its ``path``) and the command exits with
        :data:`ERROR_EXIT_CODE`. ``typer.Exit`` and other exceptions pass through.
    """
    caught = (*USER_ERRORS, *extra)

    def decorate(command: Callable[P, R]) -> Callable[P, R]:
        @functools.wraps(command)
        def run(*args: P.args, **kwargs: P.kwargs) -> R:
            try:
                return command(*args, **kwargs)
            except caught as exc:
                more = {"path": str(exc.path)} if isinstance(exc, FileFormatError) else {}
                echo_error(_one_line(str(exc)), as_json=bool(kwargs.get("as_json")),
                           field=getattr(exc, "field", None), **more)
                raise typer.Exit(code=ERROR_EXIT_CODE) from None

        run.reports_errors = caught  # type: ignore[attr-defined]
        return run

    return decorate


def _click_exception() -> type[Exception]:
    """Click's ``ClickException``, the base of its usage errors.

    Typer re-exports click's ``BadParameter`` (or, in the typer releases that vendor
    click, that of their copy); its base named ``ClickException`` is the class to catch
    either way.
    """
    return next(c for c in typer.BadParameter.__mro__ if c.__name__ == "ClickException")


def _usage_field(exc: Exception) -> str | None:
    """The option or argument a click usage error is about, if it names one."""
    name = getattr(exc, "option_name", None)  # NoSuchOption
    if isinstance(name, str):
        return name
    param = getattr(exc, "param", None)  # BadParameter, MissingParameter
    if param is None:
        return None
    opts = getattr(param, "opts", None)
    if getattr(param, "param_type_name", "") == "option" and opts:
        return str(opts[0])
    return getattr(param, "human_readable_name", None)


def _write_traceback(args: Sequence[str]) -> Path | None:
    """Save the traceback being handled to a new file in the temporary folder.

    Returns
    -------
    Path or None
        The file, or None if it could not be written.
    """
    from fosplan import __version__

    try:
        with tempfile.NamedTemporaryFile("w", prefix="fosplan-traceback-", suffix=".txt",
                                         delete=False, encoding="utf-8") as fh:
            fh.write(f"fosplan {__version__}, python {sys.version.split()[0]}\n")
            fh.write(f"command: fosplan {' '.join(args)}\n\n")
            fh.write(traceback.format_exc())
    except OSError:
        return None
    return Path(fh.name)


def _split_root(command: Any, args: Sequence[str]) -> tuple[list[str], list[str]]:
    """Split ``args`` into the root options and the command with its own arguments."""
    names = set(getattr(command, "commands", {}))
    for i, a in enumerate(args):
        if a in names:
            return list(args[:i]), list(args[i:])
    return list(args), []


def run_cli(command: Any, args: Sequence[str] | None = None, *,
            prog_name: str = "fosplan") -> int:
    """Run the application and map every way it can end to an exit code.

    Parameters
    ----------
    command : click.Command
        The application's click command (``typer.main.get_command(app)``).
    args : sequence of str, optional
        The arguments; default ``sys.argv[1:]``.
    prog_name : str, default "fosplan"
        Name shown in usage messages.

    Returns
    -------
    int
        The exit code: what the command returned or exited with (0, or 1 for an
        infeasible plan, 2 for a user error reported by :func:`reports_errors`);
        :data:`ERROR_EXIT_CODE` for a click usage error (printed as one line, or as
        the JSON error document when ``--json`` was given); :data:`INTERRUPTED_EXIT_CODE`
        after Ctrl-C; :data:`INTERNAL_EXIT_CODE` for any other exception, reported as
        one line naming the file its traceback was saved to, or with the traceback on
        stderr when the root option ``--debug`` was given or :data:`DEBUG_ENV` is 1.
    """
    args = list(sys.argv[1:] if args is None else args)
    root, rest = _split_root(command, args)
    as_json = "--json" in rest
    debug = "--debug" in root or os.environ.get(DEBUG_ENV, "").strip().lower() in (
        "1", "true", "yes")
    try:
        rv = command.main(args, prog_name=prog_name, standalone_mode=False)
    except _click_exception() as exc:
        if type(exc).__name__ == "NoArgsIsHelpError":  # the help, shown for no arguments
            exc.show()  # type: ignore[attr-defined]
            return ERROR_EXIT_CODE
        ctx = getattr(exc, "ctx", None)
        hint = f" (see '{ctx.command_path} --help')" if ctx is not None else ""
        echo_error(_one_line(exc.format_message()) + ("" if as_json else hint),  # type: ignore[attr-defined]
                   as_json=as_json, field=_usage_field(exc))
        return ERROR_EXIT_CODE
    except typer.Abort:
        typer.echo("aborted", err=True)
        return INTERRUPTED_EXIT_CODE
    except Exception as exc:
        what = _one_line(f"{type(exc).__name__}: {exc}")
        if len(what) > 300:
            what = what[:297] + "..."
        message = f"internal error (a bug in fosplan, please report it): {what}"
        if debug:
            traceback.print_exc(file=sys.stderr)
            echo_error(f"{message}; traceback printed on stderr", as_json=as_json,
                       exit_code=INTERNAL_EXIT_CODE, traceback=None)
            return INTERNAL_EXIT_CODE
        saved = _write_traceback(args)
        where = (f"traceback written to {saved}" if saved is not None
                 else "the traceback could not be saved")
        echo_error(f"{message}; {where} (--debug or {DEBUG_ENV}=1 prints it)",
                   as_json=as_json, exit_code=INTERNAL_EXIT_CODE,
                   traceback=None if saved is None else str(saved))
        return INTERNAL_EXIT_CODE
    return rv if isinstance(rv, int) else OK_EXIT_CODE


def stderr_console() -> Console:
    """A rich console on stderr, for progress bars that keep stdout clean.

    Returns
    -------
    rich.console.Console
    """
    from rich.console import Console

    return Console(stderr=True)


@contextmanager
def stage_spinner(first: str) -> Iterator[Callable[[str], None]]:
    """A transient spinner on stderr naming the running stage, with the elapsed time.

    Parameters
    ----------
    first : str
        The first stage's name, shown at once.

    Yields
    ------
    callable
        ``stage(name)``: show ``name`` as the running stage.
    """
    from rich.progress import Progress, SpinnerColumn, TextColumn, TimeElapsedColumn

    with Progress(SpinnerColumn(), TextColumn("{task.description}"), TimeElapsedColumn(),
                  transient=True, console=stderr_console()) as bar:
        task = bar.add_task(first, total=None)
        yield lambda name: bar.update(task, description=name)


def check_fos_model(name: str) -> None:
    """Check ``--fos-model`` against the predictor's FOS models.

    Parameters
    ----------
    name : str
        The option's value.

    Raises
    ------
    ValidationError
        If ``name`` is not one of :data:`fosplan.models.predictor.FOS_MODELS`.
    """
    from fosplan.models.predictor import FOS_MODELS

    if name not in FOS_MODELS:
        raise ValidationError(f"--fos-model {name!r}: choose one of {', '.join(FOS_MODELS)}",
                              field="--fos-model")


def check_seed(seed: int, option: str = "--seed") -> None:
    """Check a seed: an integer in ``[0, MAX_SEED]``.

    Parameters
    ----------
    seed : int
        The option's value.
    option : str, default "--seed"
        The option's name in the message.

    Raises
    ------
    ValidationError
        If ``seed`` is negative or above :data:`MAX_SEED`.
    """
    if not 0 <= seed <= MAX_SEED:
        raise ValidationError(f"{option} {seed} is outside the valid range [0, {MAX_SEED}] "
                              "(seeds are non-negative 32-bit integers)", field=option)


def seed_option(help_text: str) -> Any:
    """A ``--seed`` option that accepts only ``[0, MAX_SEED]``.

    Use as ``seed: Annotated[int, seed_option("Seeds ...")] = 0``. Click checks the
    range while parsing, so ``--seed -1`` ends with exit code 2 and a usage error
    naming ``--seed`` and the bound before the command runs (:func:`run_cli`).

    Parameters
    ----------
    help_text : str
        The option's help text.

    Returns
    -------
    typer.models.OptionInfo
    """
    return typer.Option(help=help_text, min=0, max=MAX_SEED)


def check_prior(prior: str) -> None:
    """Check ``--prior`` against the virtual cell's priors.

    Parameters
    ----------
    prior : str
        The option's value.

    Raises
    ------
    ValidationError
        If ``prior`` is not one of :data:`fosplan.testbed.CELL_PRIORS`.
    """
    from fosplan.testbed import CELL_PRIORS

    if prior not in CELL_PRIORS:
        raise ValidationError(f"--prior {prior!r}: choose one of {', '.join(CELL_PRIORS)}",
                              field="--prior")


def check_repeats(repeats: int, option: str = "--repeats") -> None:
    """Check ``--repeats``, a number of executions or pickups.

    Parameters
    ----------
    repeats : int
        The option's value.
    option : str, default "--repeats"
        The option's name in the message.

    Raises
    ------
    ValidationError
        If ``repeats`` is outside ``[1, MAX_REPEATS]``.
    """
    if not 1 <= repeats <= MAX_REPEATS:
        raise ValidationError(f"{option} {repeats} is outside the valid range "
                              f"[1, {MAX_REPEATS}] (runs per case)", field=option)


def decision_z(decision: str) -> float | None:
    """The z of ``--decision``.

    Parameters
    ----------
    decision : str
        One of :data:`DECISIONS`.

    Returns
    -------
    float or None
        None for ``mean``; :data:`fosplan.models.fos.LOWER_BOUND_Z` (dimensionless,
        standard deviations below the mean) for ``lower-bound``.

    Raises
    ------
    ValidationError
        If ``decision`` is not one of :data:`DECISIONS`.
    """
    if decision not in DECISIONS:
        raise ValidationError(f"--decision {decision!r}: choose one of "
                              f"{', '.join(DECISIONS)}", field="--decision")
    from fosplan.models.fos import LOWER_BOUND_Z

    return None if decision == "mean" else LOWER_BOUND_Z


def max_workers() -> int:
    """The largest ``--workers`` on this machine: :data:`WORKERS_PER_CPU` per CPU.

    Returns
    -------
    int
    """
    return WORKERS_PER_CPU * max(1, os.cpu_count() or 1)


def resolve_workers(workers: int | None) -> int:
    """``--workers``: validated, or the CPU count when omitted.

    Parameters
    ----------
    workers : int or None
        The option's value.

    Returns
    -------
    int
        Number of worker processes, in ``[1, max_workers()]``.

    Raises
    ------
    ValidationError
        If ``workers`` is outside ``[1, max_workers()]``.
    """
    if workers is None:
        return max(1, os.cpu_count() or 1)
    top = max_workers()
    if not 1 <= workers <= top:
        raise ValidationError(
            f"--workers {workers} is outside the valid range [1, {top}] (local processes: "
            f"{WORKERS_PER_CPU} per CPU, {os.cpu_count() or 1} CPUs)", field="--workers")
    return workers
