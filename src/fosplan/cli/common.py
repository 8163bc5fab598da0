"""What the commands share: the error mapping, option types and argument checks.

Every command is wrapped by :func:`reports_errors`: a library error (any
:class:`~fosplan.errors.FosplanError`) or an operating-system error becomes the line
``error: MESSAGE`` on stderr and exit code :data:`ERROR_EXIT_CODE`, never a traceback.
The argument checks here raise :class:`~fosplan.errors.ValidationError`, so a bad
option takes the same path.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Final, ParamSpec, TypeVar

import typer

from fosplan.errors import FosplanError, ValidationError

if TYPE_CHECKING:
    from rich.console import Console

__all__ = [
    "DECISIONS",
    "ERROR_EXIT_CODE",
    "USER_ERRORS",
    "JsonOption",
    "PriorOption",
    "check_fos_model",
    "check_output_folder",
    "check_prior",
    "check_repeats",
    "decision_z",
    "reports_errors",
    "resolve_workers",
    "stage_spinner",
    "stderr_console",
]

logger = logging.getLogger(__name__)

P = ParamSpec("P")
R = TypeVar("R")

#: Exit code of invalid input (as click uses for a usage error); 1 is left to
#: ``fosplan plan`` for an infeasible transport.
ERROR_EXIT_CODE: Final = 2

#: Exceptions every command reports as a message: fosplan's own family and the
#: operating system's (a missing, unreadable or unwritable file).
USER_ERRORS: Final[tuple[type[Exception], ...]] = (FosplanError, OSError)

#: ``--decision`` values: the GPR mean, or its lower confidence bound.
DECISIONS: Final = ("mean", "lower-bound")

#: ``--json`` of the commands whose JSON is their ordinary output, machine-readable.
JsonOption = Annotated[bool, typer.Option("--json", help="Machine-readable output.")]

#: ``--prior``: the cell prior of the virtual cell.
PriorOption = Annotated[str, typer.Option(
    help="Cell prior of the virtual cell: paper (the paper-faithful default) or stress "
         "(harsher; docs/testbed.md, 'Cell priors').")]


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
        typer builds the same options); a caught exception ``exc`` is printed as
        ``error: {exc}`` in red on stderr and the command exits with
        :data:`ERROR_EXIT_CODE`. ``typer.Exit`` and other exceptions pass through.
    """
    caught = (*USER_ERRORS, *extra)

    def decorate(command: Callable[P, R]) -> Callable[P, R]:
        @functools.wraps(command)
        def run(*args: P.args, **kwargs: P.kwargs) -> R:
            try:
                return command(*args, **kwargs)
            except caught as exc:
                typer.secho(f"error: {exc}", err=True, fg=typer.colors.RED)
                raise typer.Exit(code=ERROR_EXIT_CODE) from None

        run.reports_errors = caught  # type: ignore[attr-defined]
        return run

    return decorate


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
        raise ValidationError(f"--fos-model {name!r}: choose one of {', '.join(FOS_MODELS)}")


def check_output_folder(out: Path, overwrite: bool) -> None:
    """Refuse to write into a non-empty folder unless ``--overwrite`` was given.

    Parameters
    ----------
    out : Path
        The output folder.
    overwrite : bool
        ``--overwrite``.

    Raises
    ------
    ValidationError
        If ``out`` is a file, or a non-empty folder and ``overwrite`` is False.
    """
    if out.exists() and (not out.is_dir() or any(out.iterdir())) and not overwrite:
        what = "is not a folder" if not out.is_dir() else "exists and is not empty"
        raise ValidationError(f"{out} {what}; pass --overwrite to replace it")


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
        raise ValidationError(f"--prior {prior!r}: choose one of {', '.join(CELL_PRIORS)}")


def check_repeats(repeats: int) -> None:
    """Check ``--repeats``, a number of executions or pickups.

    Parameters
    ----------
    repeats : int
        The option's value.

    Raises
    ------
    ValidationError
        If ``repeats < 1``.
    """
    if repeats < 1:
        raise ValidationError(f"--repeats {repeats} must be >= 1")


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
                              f"{', '.join(DECISIONS)}")
    from fosplan.models.fos import LOWER_BOUND_Z

    return None if decision == "mean" else LOWER_BOUND_Z


def resolve_workers(workers: int | None) -> int:
    """``--workers``: validated, or the CPU count when omitted.

    Parameters
    ----------
    workers : int or None
        The option's value.

    Returns
    -------
    int
        Number of worker processes, >= 1.

    Raises
    ------
    ValidationError
        If ``workers < 1``.
    """
    if workers is None:
        return max(1, os.cpu_count() or 1)
    if workers < 1:
        raise ValidationError(f"--workers {workers} must be >= 1")
    return workers
