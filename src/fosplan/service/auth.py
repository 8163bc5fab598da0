"""Bearer-token authentication of the planning service.

Whenever a token is configured (``FOSPLAN_TOKEN``), every route but ``/v1/health``
requires ``Authorization: Bearer <token>``; the comparison takes the same time whatever
the guess (:func:`hmac.compare_digest`), so the token cannot be found byte by byte from
response times.
"""

from __future__ import annotations

import hmac
import logging
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

__all__ = ["BEARER", "TokenCheck", "token_matches"]

logger = logging.getLogger(__name__)

#: The security scheme (in the OpenAPI schema); a missing header is checked by
#: :class:`TokenCheck`, which answers 401 with a message.
BEARER = HTTPBearer(auto_error=False, description="FOSPLAN_TOKEN of the service")


def token_matches(given: str, expected: str) -> bool:
    """Compare a presented token with the configured one in constant time.

    Parameters
    ----------
    given, expected : str
        The presented and the configured token.

    Returns
    -------
    bool
    """
    return hmac.compare_digest(given.encode("utf-8"), expected.encode("utf-8"))


class TokenCheck:
    """FastAPI dependency: 401 unless the request carries the configured bearer token.

    Parameters
    ----------
    token : str or None
        The configured token; None: no authentication (loopback only, see
        :class:`~fosplan.service.settings.ServiceSettings`).
    """

    def __init__(self, token: str | None) -> None:
        self._token = token

    def __call__(self, request: Request,
                 credentials: Annotated[HTTPAuthorizationCredentials | None,
                                        Depends(BEARER)] = None) -> None:
        if self._token is None:
            return
        if credentials is None or credentials.scheme.lower() != "bearer":
            raise HTTPException(status.HTTP_401_UNAUTHORIZED,
                                "missing bearer token: send 'Authorization: Bearer <token>' "
                                "(the FOSPLAN_TOKEN the service was started with)",
                                headers={"WWW-Authenticate": "Bearer"})
        if not token_matches(credentials.credentials, self._token):
            logger.warning("rejected a wrong bearer token from %s",
                           request.client.host if request.client else "?")
            raise HTTPException(status.HTTP_401_UNAUTHORIZED, "wrong bearer token",
                                headers={"WWW-Authenticate": 'Bearer error="invalid_token"'})
