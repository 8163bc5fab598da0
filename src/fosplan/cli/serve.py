"""``fosplan serve``: the planning service under uvicorn (``docs/service.md``).

Needs the ``service`` extra (``pip install 'fosplan[service]'``); without it the command
ends with exit code 2 and a message naming the extra. ``--dry-run`` checks the options
(the token rule included) and prints what would be served, without loading anything:
the Docker image's test runs its command line that way.
"""

from __future__ import annotations

import importlib
import json
import logging
import os
from pathlib import Path
from typing import Annotated, Final

import typer

from fosplan.cli.common import ConfigOption, JsonOption, reports_errors, resolve_workers
from fosplan.errors import ValidationError

__all__ = ["SERVICE_MODULES", "serve"]

logger = logging.getLogger(__name__)

#: Modules of the ``service`` extra, checked before anything starts.
SERVICE_MODULES: Final = ("fastapi", "uvicorn", "python_multipart")


def _check_extra() -> None:
    """Raise a ValidationError naming the extra when one of its modules is missing."""
    for name in SERVICE_MODULES:
        try:
            importlib.import_module(name)
        except ImportError:
            raise ValidationError(
                f"fosplan serve needs the service extra (module {name!r} is missing): "
                "pip install 'fosplan[service]'", field="serve") from None


@reports_errors()
def serve(
    host: Annotated[str, typer.Option(
        help="Address to bind; anything but loopback needs FOSPLAN_TOKEN.")] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="TCP port (0: any free port).", min=0,
                                      max=65535)] = 8750,
    model: Annotated[Path | None, typer.Option(
        help="Model folder ('fosplan train'); default the cell config's, else the "
             "embedded model.")] = None,
    config: ConfigOption = None,
    workers: Annotated[int | None, typer.Option(
        help="Planning processes per lane (a quick lane and a refinement lane); default "
             "the CPU count.")] = None,
    timeout: Annotated[float, typer.Option(
        help="Wall-time limit of one request's planning, s (504 beyond).")] = 30.0,
    max_body_mb: Annotated[float, typer.Option(
        "--max-body-mb", help="Largest request body, MiB (413 beyond).")] = 16.0,
    pool: Annotated[str, typer.Option(
        help="process (default: one robot, predictor and path set per worker) or thread "
             "(workers share this process; for debugging).")] = "process",
    access_log: Annotated[bool, typer.Option(
        "--access-log", help="Log every request (uvicorn's access log).")] = False,
    dry_run: Annotated[bool, typer.Option(
        "--dry-run", help="Check the options and print the settings; start nothing.")
    ] = False,
    as_json: JsonOption = False,
) -> None:
    """Serve planning over HTTP: POST /v1/plan, /v1/fos; GET /v1/paths, /v1/model, /v1/health.

    The robot, the predictor and the shipped paths are loaded once per worker and the
    time-optimal timings are computed at start. Binds to 127.0.0.1 by default; with
    FOSPLAN_TOKEN set, every route but /v1/health needs 'Authorization: Bearer TOKEN',
    and binding to any other address requires it. Exit code 2 for invalid options or a
    missing service extra.
    """
    from fosplan.service.settings import ServiceSettings, token_from_env

    _check_extra()
    if not max_body_mb > 0:
        raise ValidationError(f"--max-body-mb {max_body_mb:g} must be > 0 MiB",
                              field="--max-body-mb")
    settings = ServiceSettings(host=host, port=port, model=model, config=config,
                               workers=resolve_workers(workers), token=token_from_env(),
                               timeout_s=timeout, max_body_bytes=int(max_body_mb * 2**20),
                               pool=pool)
    info = {"host": settings.host, "port": settings.port, "workers": settings.workers,
            "pool": settings.pool, "token": "required" if settings.auth_required else "off",
            "timeout_s": settings.timeout_s, "max_body_bytes": settings.max_body_bytes,
            "model": None if model is None else str(model),
            "config": None if config is None else str(config), "pid": os.getpid()}
    if dry_run:
        typer.echo(json.dumps(info) if as_json else
                   "would serve on http://{host}:{port} with {workers} {pool} workers per lane "
                   "(token {token}, timeout {timeout_s:g} s, body limit {max_body_bytes} bytes)"
                   .format(**info))
        return
    import uvicorn

    from fosplan.service.app import create_app

    service_log = logging.getLogger("fosplan.service")
    if service_log.getEffectiveLevel() > logging.INFO:
        service_log.setLevel(logging.INFO)  # readiness and refusals are the service's output
    uvicorn.run(create_app(settings), host=settings.host, port=settings.port,
                access_log=access_log, log_level="info", timeout_graceful_shutdown=5)
