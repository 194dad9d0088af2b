"""The service's errors, which the API turns into 404 and 409."""

from __future__ import annotations

from sayhi.errors import SayhiError

__all__ = ["ConflictError", "NotFoundError"]


class NotFoundError(SayhiError, LookupError):
    """The session (or other object) does not exist."""


class ConflictError(SayhiError, ValueError):
    """The request contradicts the current state (ended session, no consent...)."""
