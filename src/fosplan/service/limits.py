"""Request-size limit of the planning service, enforced before the body is read.

:class:`BodySizeLimit` is an ASGI middleware: a request whose ``Content-Length`` exceeds
the limit is answered 413 without reading a byte of its body; a body sent without a
length (chunked) is counted as it arrives and cut off with 413 at the first byte past the
limit, so no request ever holds more than the limit in memory.
"""

from __future__ import annotations

import json
import logging
from typing import Any

from starlette.exceptions import HTTPException

__all__ = ["BodySizeLimit", "BodyTooLarge"]

logger = logging.getLogger(__name__)


def _message(limit: int, got: str) -> str:
    return (f"request body of {got} exceeds the limit of {limit} bytes ({limit / 2**20:.3g} "
            "MiB); send a smaller cloud (encoded float32 is 12 bytes a point) or downsample it")


class BodyTooLarge(HTTPException):
    """413, raised from ``receive`` when a body sent without a length passes the limit.

    The route reading the body re-raises it and the service's error handler answers it
    like every other error (a JSON message).
    """

    def __init__(self, limit: int) -> None:
        super().__init__(413, _message(limit, f"more than {limit} bytes"))


class BodySizeLimit:
    """ASGI middleware answering 413 for a request body over ``max_bytes``.

    Parameters
    ----------
    app : ASGI application
    max_bytes : int
        Largest body, bytes.
    """

    def __init__(self, app: Any, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = int(max_bytes)

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        declared = None
        for key, value in scope.get("headers", ()):
            if key == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = None
        if declared is not None and declared > self.max_bytes:
            await self._reject(send, f"{declared} bytes")
            return
        seen = 0

        async def limited_receive() -> dict[str, Any]:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    raise BodyTooLarge(self.max_bytes)
            return message

        await self.app(scope, limited_receive, send)

    async def _reject(self, send: Any, got: str) -> None:
        body = json.dumps({"message": _message(self.max_bytes, got), "field": None,
                           "status": 413}).encode()
        logger.info("refused a request body of %s (limit %d bytes)", got, self.max_bytes)
        await send({"type": "http.response.start", "status": 413,
                    "headers": [(b"content-type", b"application/json"),
                                (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})
