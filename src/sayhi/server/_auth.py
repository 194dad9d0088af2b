"""API keys and roles, and the dependency aliases the routes use.

A key is sent in the ``X-API-Key`` header and compared with the key of every
role in constant time (``hmac.compare_digest``, no early exit). The roles are
those of :meth:`ServerConfig.api_keys`; a route admits some of them through
one of the aliases below, e.g. ``_: RobotKey``. No key or an unknown one is
401; a known key of a role the route does not admit is 403.

To add a role (e.g. a read-only ``viewer``): give ``ServerConfig`` its key and
``api_keys()`` its entry, then define ``ViewerKey = Annotated[str,
Depends(require("viewer"))]`` here (or admit it in an existing alias).
"""

from __future__ import annotations

import hmac
from collections.abc import Callable
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import APIKeyHeader

from sayhi.server._service import Service

__all__ = ["AdminKey", "AnyKey", "RobotKey", "ServiceDep", "get_service", "require"]

_key_header = APIKeyHeader(name="X-API-Key", auto_error=False, description="an API key")


async def get_service(request: Request) -> Service:
    """The app's :class:`Service` (set by ``create_app``).

    Dependencies that do not block are ``async``: FastAPI runs them on the
    event loop instead of sending each one to a worker thread.
    """
    return request.app.state.service


def require(*roles: str) -> Callable[..., str]:
    """A dependency admitting the keys of ``roles``; it returns the caller's role."""

    async def check(request: Request, key: Annotated[str | None, Depends(_key_header)]) -> str:
        given = (key or "").encode()
        keys = request.app.state.service.config.api_keys()
        matched = {role: hmac.compare_digest(given, k.encode()) for role, k in keys.items()}
        for role in roles:
            if matched.get(role):
                return role
        if any(matched.values()):
            raise HTTPException(status.HTTP_403_FORBIDDEN, "this key may not use this endpoint")
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "missing or wrong API key (send it in the X-API-Key header)",
            headers={"WWW-Authenticate": "ApiKey"},
        )

    check.__name__ = f"require_{'_or_'.join(roles)}"
    return check


RobotKey = Annotated[str, Depends(require("robot"))]
AdminKey = Annotated[str, Depends(require("admin"))]
AnyKey = Annotated[str, Depends(require("robot", "admin"))]
ServiceDep = Annotated[Service, Depends(get_service)]
