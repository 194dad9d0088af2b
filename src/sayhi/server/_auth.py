"""API keys and roles, and the dependency aliases the routes use; the live view's keys.

A key is sent in the ``X-API-Key`` header and compared with the key of every
role in constant time (``hmac.compare_digest``, no early exit). The roles are
those of :meth:`ServerConfig.api_keys`; a route admits some of them through
one of the aliases below, e.g. ``_: RobotKey``. No key or an unknown one is
401; a known key of a role the route does not admit is 403.

The live view (``/view``, also served by the robot without a back-end) has
keys of its own (:class:`ViewKeys`: admin and viewer open it, the robot's
key is refused) and a login cookie; its routes admit a viewer through
:func:`view_key`.

To add a role (e.g. a read-only ``viewer``): give ``ServerConfig`` its key and
``api_keys()`` its entry, then define ``ViewerKey = Annotated[str,
Depends(require("viewer"))]`` here (or admit it in an existing alias).
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
import threading
import time
from collections.abc import Callable
from typing import Annotated

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import APIKeyHeader

from sayhi.errors import ConfigError
from sayhi.server._service import Service

__all__ = [
    "COOKIE",
    "AdminKey",
    "AnyKey",
    "RobotKey",
    "ServiceDep",
    "ViewKeys",
    "backend_keys",
    "get_service",
    "require",
    "view_key",
    "view_role",
]

COOKIE = "sayhi_view"  # the live view's login cookie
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


# --- the live view ------------------------------------------------------------------


class ViewKeys:
    """Which keys open the view (admin, viewer), which are refused (robot), and the logins.

    A login (:meth:`login`) gets a random token, the cookie's value: kept
    here only as its SHA-256, valid ``login_ttl_s`` seconds, revoked by
    :meth:`logout`. Nobody can compute it from a key, and an old cookie dies
    with its logout or its time (the cookie was an HMAC of the key before: the
    same at every login, never expired). Logins live in this process's memory:
    a restart logs everyone out.

    Parameters
    ----------
    allowed : dict
        Role -> key, e.g. ``{"admin": ..., "viewer": ...}``; None values are left out.
    refused : dict
        Role -> key of keys that are valid elsewhere but may not view (403).
    login_ttl_s : float
        How long a login lasts.
    max_logins : int
        Logins kept at once; beyond, the oldest ends (a flood of logins stays bounded).
    clock : callable
        Seconds, monotonic (for tests).
    """

    def __init__(
        self,
        allowed: dict[str, str | None],
        refused: dict[str, str] | None = None,
        login_ttl_s: float = 12 * 3600,
        max_logins: int = 1000,
        clock=time.monotonic,
    ):
        self.allowed = {r: k for r, k in allowed.items() if k}
        self.refused = dict(refused or {})
        if not self.allowed:
            raise ConfigError("the live view needs at least one key (admin or viewer)")
        for role, key in self.allowed.items():
            if len(key) < 16:
                raise ConfigError(f"{role} key must be at least 16 characters long")
        self.login_ttl_s = login_ttl_s
        self.max_logins = max_logins
        self._clock = clock
        self._logins: dict[str, tuple[str, float]] = {}  # sha256(token) -> (role, expiry)
        self._lock = threading.Lock()

    def login(self, role: str) -> str:
        """A new random login token for ``role`` (the cookie's value)."""
        token = secrets.token_urlsafe(32)
        now = self._clock()
        with self._lock:
            for digest, (_, until) in list(self._logins.items()):
                if until <= now:
                    del self._logins[digest]
            while len(self._logins) >= self.max_logins:
                del self._logins[next(iter(self._logins))]  # the oldest
            self._logins[_digest(token)] = (role, now + self.login_ttl_s)
        return token

    def logout(self, token: str | None) -> None:
        """End the login of ``token`` (nothing if it is unknown)."""
        with self._lock:
            self._logins.pop(_digest(token or ""), None)

    def _login_role(self, token: str | None) -> str | None:
        if not token:
            return None
        with self._lock:
            role, until = self._logins.get(_digest(token), (None, 0.0))
        return role if until > self._clock() else None

    def role(self, key: str | None = None, cookie: str | None = None) -> str | None:
        """The role of a key or a login cookie; None when neither is valid.

        Raises
        ------
        HTTPException
            403 for a key of a refused role.
        """
        given = (key or "").encode()
        found = None
        # compare against every key (no early exit), so timing says nothing.
        for role, k in self.allowed.items():
            found = found or (role if hmac.compare_digest(given, k.encode()) else None)
        refused = [hmac.compare_digest(given, k.encode()) for k in self.refused.values()]
        if found is None and any(refused):
            raise HTTPException(status.HTTP_403_FORBIDDEN, "this key may not open the live view")
        return found or self._login_role(cookie)


def _digest(token: str) -> str:
    return hashlib.sha256(token.encode("utf-8", "replace")).hexdigest()


def backend_keys(config) -> ViewKeys:
    """The view keys of a back-end: admin and viewer allowed, robot refused."""
    return ViewKeys(
        {"admin": config.admin_key, "viewer": getattr(config, "viewer_key", None)},
        {"robot": config.robot_key},
    )


def view_role(keys: ViewKeys, request: Request) -> str | None:
    """The role of a request to the live view: its ``X-API-Key`` header or its login cookie."""
    return keys.role(request.headers.get("x-api-key"), request.cookies.get(COOKIE))


def view_key(keys: ViewKeys) -> Callable[..., str]:
    """A dependency admitting a viewer of the live view; it returns the caller's role.

    No valid key or login is 401; the key of a refused role is 403.
    """

    def viewer(request: Request) -> str:
        role = view_role(keys, request)
        if role is None:
            raise HTTPException(
                status.HTTP_401_UNAUTHORIZED,
                "missing or wrong key: log in at /view or send the admin or viewer key "
                "in the X-API-Key header",
                headers={"WWW-Authenticate": "ApiKey"},
            )
        return role

    return viewer
