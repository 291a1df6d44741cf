"""Optional API key: when ``GNPN_API_KEY`` is set, protected routes need
``Authorization: Bearer <key>``; the comparison takes the same time wherever the keys differ."""

from __future__ import annotations

import secrets
from typing import Annotated

from fastapi import Depends, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from .errors import ApiError

# auto_error=False: a missing header is our 401 problem+json, not FastAPI's own 403.
bearer_scheme = HTTPBearer(
    auto_error=False,
    description="Needed only when the server is configured with an API key (GNPN_API_KEY).",
)


def require_api_key(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> None:
    expected = request.app.state.settings.api_key
    if expected is None:
        return
    given = credentials.credentials if credentials is not None else ""
    if not secrets.compare_digest(given.encode(), expected.get_secret_value().encode()):
        raise ApiError(
            401,
            "unauthorized",
            "missing or wrong API key: send 'Authorization: Bearer <key>'",
            headers={"www-authenticate": "Bearer"},
        )
