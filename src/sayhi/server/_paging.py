"""Cursor paging of the list endpoints.

A list answers a JSON array (as before paging existed: a client that sends
no cursor gets the first page) and, when more rows follow, the header
``X-Next-Cursor``: an opaque token to send back as ``?cursor=`` for the next
page. The token is the key of the page's last row (its ``seq``, or a
session's start time and id), so pages stay stable while rows are added.
"""

from __future__ import annotations

import base64
import datetime as dt
import json
import uuid
from typing import Annotated

from fastapi import Query, Response
from fastapi.exceptions import RequestValidationError

from sayhi.server._service import Page

__all__ = ["NEXT_HEADER", "Cursor", "decode_cursor", "encode_cursor", "send_page"]

NEXT_HEADER = "X-Next-Cursor"
#: Largest ``seq`` a cursor may hold: the INTEGER column's (PostgreSQL: 4 bytes). A
#: crafted [2**63] was a 500 on SQLite and a 503 on PostgreSQL.
MAX_SEQ = 2**31 - 1
_EARLIEST = dt.datetime(2000, 1, 1, tzinfo=dt.UTC)
_LATEST = dt.datetime(2200, 1, 1, tzinfo=dt.UTC)

Cursor = Annotated[
    str | None,
    Query(
        max_length=256,
        pattern=r"^[A-Za-z0-9_-]+$",
        description=f"The {NEXT_HEADER} header of the previous page; none: the first page.",
    ),
]


def encode_cursor(key: tuple) -> str:
    """The opaque token of a row key (ints, strings, aware datetimes)."""
    plain = [v.isoformat() if isinstance(v, dt.datetime) else v for v in key]
    raw = json.dumps(plain, separators=(",", ":")).encode()
    return base64.urlsafe_b64encode(raw).decode().rstrip("=")


def decode_cursor(token: str | None, *kinds: type) -> tuple | None:
    """The row key in ``token``, its parts of the types ``kinds``.

    ``int``: a ``seq`` (0 to :data:`MAX_SEQ`); ``datetime``: an aware time
    between 2000 and 2200; ``uuid.UUID``: a session id (given back as its
    string); ``str``: text. Anything else in a token is refused before it
    reaches SQL (a lone surrogate or a NUL in it was a 5xx).

    Raises
    ------
    RequestValidationError
        If the token was not made by :func:`encode_cursor` for such a key (422).
    """
    if token is None:
        return None
    try:
        values = json.loads(base64.urlsafe_b64decode(token + "=" * (-len(token) % 4)))
        if not isinstance(values, list) or len(values) != len(kinds):
            raise ValueError("wrong length")
        key = [_part(kind, value) for kind, value in zip(kinds, values, strict=True)]
    except (ValueError, TypeError, UnicodeDecodeError, OverflowError):
        problem = {
            "loc": ("query", "cursor"),
            "msg": f"not a cursor of this list (send back the {NEXT_HEADER} header)",
            "type": "value_error",
        }
        raise RequestValidationError([problem]) from None
    return tuple(key)


def _part(kind: type, value):
    if kind is dt.datetime:
        value = dt.datetime.fromisoformat(value)
        if value.tzinfo is None or not (_EARLIEST <= value <= _LATEST):
            raise ValueError("no time zone, or out of range")
    elif kind is int and (type(value) is not int or not 0 <= value <= MAX_SEQ):
        raise ValueError("not a count")
    elif kind is uuid.UUID:
        if not isinstance(value, str):
            raise ValueError("not a session id")
        value = str(uuid.UUID(value))
    elif kind is str and not isinstance(value, str):
        raise ValueError("not text")
    return value


def send_page(response: Response, page: Page) -> list:
    """Set the next-page header on ``response``; return the page's rows."""
    if page.next_key is not None:
        response.headers[NEXT_HEADER] = encode_cursor(page.next_key)
    return page.rows
