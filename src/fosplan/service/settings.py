"""How the planning service runs: address, token, worker pool, limits.

:class:`ServiceSettings` is validated when it is built, so a service that would be
reachable from the network without a token never starts: binding to anything but a
loopback address requires ``FOSPLAN_TOKEN`` (:data:`TOKEN_ENV`).
"""

from __future__ import annotations

import ipaddress
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from fosplan.errors import ValidationError

__all__ = [
    "DEFAULT_HOST",
    "DEFAULT_MAX_BODY_BYTES",
    "DEFAULT_MAX_PENDING",
    "DEFAULT_PORT",
    "DEFAULT_TIMEOUT_S",
    "MAX_TIMEOUT_S",
    "MIN_TOKEN_LENGTH",
    "POOLS",
    "TOKEN_ENV",
    "ServiceSettings",
    "is_loopback",
    "token_from_env",
]

logger = logging.getLogger(__name__)

#: Default address: the loopback interface only (a cell controller on the same host).
DEFAULT_HOST: Final = "127.0.0.1"
#: Default TCP port.
DEFAULT_PORT: Final = 8750
#: Environment variable holding the bearer token.
TOKEN_ENV: Final = "FOSPLAN_TOKEN"
#: Shortest token accepted, characters: 16 (about 95 bits from ``openssl rand -base64 12``
#: upward; a shorter secret is guessable by brute force over a LAN).
MIN_TOKEN_LENGTH: Final = 16
#: Largest request body, bytes: 16 MiB (a 200 000-point cloud inline as JSON, or a
#: binary PLY of a million points).
DEFAULT_MAX_BODY_BYTES: Final = 16 * 1024 * 1024
#: Wall-time limit of one request's planning, s: 30 (the slowest refinement of Table V
#: takes about 2 s on one core; a controller waits for a plan no longer than this).
DEFAULT_TIMEOUT_S: Final = 30.0
#: Largest configurable timeout, s.
MAX_TIMEOUT_S: Final = 600.0
#: Requests admitted at once per worker (running and queued); beyond, 503 at once.
DEFAULT_MAX_PENDING: Final = 16
#: Kinds of worker pool: separate processes (the default) or threads of this process.
POOLS: Final = ("process", "thread")
_MAX_PORT: Final = 65535
_MAX_WORKERS: Final = 64


def is_loopback(host: str) -> bool:
    """True when ``host`` is a loopback address or ``localhost``.

    Parameters
    ----------
    host : str
        Address or host name the service binds to.

    Returns
    -------
    bool
        False for every other name (``0.0.0.0``, ``::``, a LAN address, a host name).
    """
    if host.strip().lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip().strip("[]")).is_loopback
    except ValueError:
        return False


def token_from_env() -> str | None:
    """The bearer token of :data:`TOKEN_ENV`, or None when unset or empty.

    Returns
    -------
    str or None
    """
    value = os.environ.get(TOKEN_ENV, "")
    return value if value else None


@dataclass(frozen=True)
class ServiceSettings:
    """Settings of ``fosplan serve``.

    Parameters
    ----------
    host : str, default "127.0.0.1"
        Address to bind. Anything but a loopback address needs ``token``.
    port : int, default 8750
        TCP port in [0, 65535] (0: any free port).
    model : Path or None
        Model folder (``fosplan train``); None: the cell config's, else the embedded one.
    config : Path or None
        Cell config (``cell.toml``); None: the shipped iiwa 7 cell.
    workers : int, default 2
        Planning workers per lane, in [1, 64] (:mod:`fosplan.service.pool`).
    token : str or None
        Bearer token required on every route but ``/v1/health``; at least
        :data:`MIN_TOKEN_LENGTH` characters.
    timeout_s : float, default 30
        Wall-time limit of one request's planning, s, in (0, 600].
    max_body_bytes : int, default 16 MiB
        Largest request body, bytes, in [1 KiB, 256 MiB].
    max_pending : int, default 16
        Requests admitted per worker, running or queued, in [1, 1000].
    pool : {"process", "thread"}, default "process"
        Worker processes (each with its own robot, predictor and paths) or threads of
        the service process sharing one set (for tests and debugging: the planner holds
        the GIL for most of its time, ``docs/service.md``).

    Raises
    ------
    ValidationError
        Naming the setting, its value and the bound, in particular a non-loopback
        ``host`` without a token.
    """

    host: str = DEFAULT_HOST
    port: int = DEFAULT_PORT
    model: Path | None = None
    config: Path | None = None
    workers: int = 2
    token: str | None = None
    timeout_s: float = DEFAULT_TIMEOUT_S
    max_body_bytes: int = DEFAULT_MAX_BODY_BYTES
    max_pending: int = DEFAULT_MAX_PENDING
    pool: str = "process"

    def __post_init__(self) -> None:
        if not isinstance(self.host, str) or not self.host.strip():
            raise ValidationError(f"--host {self.host!r} must be an address", field="--host")
        if isinstance(self.port, bool) or not isinstance(self.port, int) or not (
                0 <= self.port <= _MAX_PORT):
            raise ValidationError(f"--port {self.port!r} is outside the valid range "
                                  f"[0, {_MAX_PORT}]", field="--port")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or not (
                1 <= self.workers <= _MAX_WORKERS):
            raise ValidationError(f"--workers {self.workers!r} is outside the valid range "
                                  f"[1, {_MAX_WORKERS}] (processes per lane)",
                                  field="--workers")
        if not (isinstance(self.timeout_s, int | float) and 0 < self.timeout_s <= MAX_TIMEOUT_S):
            raise ValidationError(f"--timeout {self.timeout_s!r} s is outside the valid range "
                                  f"(0, {MAX_TIMEOUT_S:g}] s", field="--timeout")
        if not (isinstance(self.max_body_bytes, int) and 1024 <= self.max_body_bytes <= 1 << 28):
            raise ValidationError(f"--max-body {self.max_body_bytes!r} bytes is outside the "
                                  f"valid range [1024, {1 << 28}] bytes", field="--max-body")
        if not (isinstance(self.max_pending, int) and 1 <= self.max_pending <= 1000):
            raise ValidationError(f"max_pending = {self.max_pending!r} is outside the valid "
                                  "range [1, 1000] requests per worker", field="max_pending")
        if self.pool not in POOLS:
            raise ValidationError(f"--pool {self.pool!r}: choose one of {', '.join(POOLS)}",
                                  field="--pool")
        if self.token is not None and len(self.token) < MIN_TOKEN_LENGTH:
            raise ValidationError(f"{TOKEN_ENV} has {len(self.token)} characters; use at least "
                                  f"{MIN_TOKEN_LENGTH} (e.g. 'openssl rand -hex 32')",
                                  field=TOKEN_ENV)
        if self.token is None and not is_loopback(self.host):
            raise ValidationError(
                f"--host {self.host} is not a loopback address: the service would be "
                f"reachable from the network, so it needs a bearer token; set {TOKEN_ENV} "
                f"(at least {MIN_TOKEN_LENGTH} characters, e.g. "
                f"{TOKEN_ENV}=$(openssl rand -hex 32)) or bind to 127.0.0.1", field="--host")

    @property
    def auth_required(self) -> bool:
        """True when every route but health needs the bearer token."""
        return self.token is not None
