"""A deadline on request headers: uvicorn's h11 protocol that closes slowloris connections.

uvicorn (0.56) has no timeout on reading a request line and headers. Its
keep-alive timer runs only between requests, and the first byte received
cancels it; on a fresh connection nothing runs at all. A client that connects
and sends ``GET / HTTP/1.1\\r\\nHost: x\\r\\n`` and nothing more (or nothing at
all) keeps the connection, one file descriptor, for ever: enough of them
exhaust the server's descriptors (slowloris).

:func:`header_timeout_protocol` returns uvicorn's :class:`H11Protocol` with a
deadline: a connection whose request line and headers are not complete
``timeout_s`` after it opened, or after the previous response on a keep-alive
connection, is closed without an answer. A request whose headers arrived is
not affected however long its body (the body timeout of :mod:`._edge`) or its
response takes. ``sayhi serve`` passes this class to uvicorn, so h11 serves
even where httptools is installed (uvicorn's "auto" would pick httptools, which
has the same gap).
"""

from __future__ import annotations

import asyncio

import h11
from uvicorn.protocols.http.h11_impl import H11Protocol

__all__ = ["header_timeout_protocol"]


class _HeaderDeadlineProtocol(H11Protocol):
    header_timeout_s: float = 10.0
    _header_timer: asyncio.TimerHandle | None = None

    def connection_made(self, transport) -> None:
        super().connection_made(transport)
        self._arm_header_timer()

    def on_response_complete(self) -> None:
        super().on_response_complete()
        self._arm_header_timer()  # the next request's headers have the same time

    def connection_lost(self, exc) -> None:
        self._cancel_header_timer()
        super().connection_lost(exc)

    def _arm_header_timer(self) -> None:
        self._cancel_header_timer()
        if not self.transport.is_closing():
            self._header_timer = self.loop.call_later(self.header_timeout_s, self._header_deadline)

    def _cancel_header_timer(self) -> None:
        if self._header_timer is not None:
            self._header_timer.cancel()
            self._header_timer = None

    def _header_deadline(self) -> None:
        self._header_timer = None
        # IDLE: h11 has not yet parsed a whole request line and headers of the next request.
        if self.conn.their_state is h11.IDLE and not self.transport.is_closing():
            self.transport.close()


def header_timeout_protocol(timeout_s: float) -> type[H11Protocol]:
    """uvicorn's h11 protocol closing connections without complete headers after ``timeout_s``.

    For ``uvicorn.run(app, http=header_timeout_protocol(10.0))``.
    """
    return type(
        "HeaderTimeoutH11Protocol", (_HeaderDeadlineProtocol,), {"header_timeout_s": timeout_s}
    )
