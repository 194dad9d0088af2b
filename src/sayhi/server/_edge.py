"""The edge of the API: every request body is read whole, within limits, before any route.

:class:`RequestGuard` is plain ASGI middleware. A body larger than the limit
is 413, one not received within the time limit is 408 (a client trickling
its body does not keep a connection), bytes that are not UTF-8 are 400, and
JSON nested deeper than the limit is 422: all before a route runs, so nothing
is stored. Refusals that leave unread bytes on the connection close it.

An exception a route does not handle becomes a 500 here (:func:`internal_error`),
not in Starlette's outermost middleware: that one re-raises after answering,
and uvicorn then reset the keep-alive connection under the client's next request.
"""

from __future__ import annotations

import asyncio
import logging
import re
import uuid

from fastapi.responses import JSONResponse

__all__ = ["RequestGuard", "internal_error", "json_depth"]

log = logging.getLogger("sayhi.server")

# A string, or an unterminated one up to the end (a lone final backslash too).
# Possessive (*+) and always matching from a quote, so no input makes the scan
# quadratic: escaped quotes without a closing one took 40 s with "(...)*".
_STRING = re.compile(rb'"(?:[^"\\]|\\.)*+(?:"|\\?\Z)', re.DOTALL)
_BRACKET = re.compile(rb"[\[\]{}]")


def json_depth(body: bytes, stop_above: int | None = None) -> int:
    """How deeply arrays and objects nest in the JSON text ``body`` (0 for a scalar).

    Brackets inside strings do not count. Counting stops once the depth
    exceeds ``stop_above`` (the answer is then ``stop_above + 1``). Malformed
    JSON gets a number too; the parser refuses it afterwards.
    """
    depth = deepest = 0
    for mark in _BRACKET.finditer(_STRING.sub(b'""', body)):
        if mark.group() in (b"[", b"{"):
            depth += 1
            deepest = max(deepest, depth)
            if stop_above is not None and deepest > stop_above:
                return deepest
        else:
            depth -= 1
    return deepest


def internal_error(exc: BaseException) -> JSONResponse:
    """Log ``exc`` under a fresh reference (redacted by ``_logsafe``); the 500 naming it."""
    ref = uuid.uuid4().hex[:12]
    log.error("internal error %s", ref, exc_info=exc)
    return JSONResponse({"detail": f"internal server error (logged as {ref})"}, 500)


class _Refused(Exception):
    def __init__(self, code: int, detail, close: bool):
        self.code, self.detail, self.close = code, detail, close


class RequestGuard:
    """ASGI middleware: size, time, encoding and nesting limits on request bodies.

    Parameters
    ----------
    app : ASGI application
    max_bytes : int
        Largest body (413 beyond).
    max_depth : int
        Deepest JSON nesting (422 beyond, in FastAPI's validation-error shape).
    timeout_s : float
        Time for the whole body to arrive (408 beyond, connection closed).
    streamed : callable, optional
        ``streamed(method, path)``: true for a request whose route reads its
        own body as a stream, within its own limits (a recording upload);
        its body passes unread.
    """

    def __init__(self, app, max_bytes: int, max_depth: int, timeout_s: float, streamed=None):
        self.app = app
        self.max_bytes = max_bytes
        self.max_depth = max_depth
        self.timeout_s = timeout_s
        self.streamed = streamed

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        if self.streamed is not None and self.streamed(scope["method"], scope["path"]):
            return await self._answer(scope, receive, receive, send)
        try:
            body = await self._body(scope, receive)
            if body is None:
                return None  # the client went away
            self._check(body)
        except _Refused as refused:
            headers = {"Connection": "close"} if refused.close else None
            response = JSONResponse(
                {"detail": refused.detail}, status_code=refused.code, headers=headers
            )
            return await response(scope, receive, send)
        sent = False

        async def replay():
            nonlocal sent
            if sent:
                return await receive()
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}

        return await self._answer(scope, replay, receive, send)

    async def _answer(self, scope, app_receive, receive, send):
        # The app answers; an exception before its answer began becomes a 500 here.
        answering = False

        async def watched(message):
            nonlocal answering
            answering = answering or message["type"] == "http.response.start"
            await send(message)

        try:
            return await self.app(scope, app_receive, watched)
        except Exception as exc:
            if answering:  # too late for a 500: the answer has begun
                log.error("error after the answer began", exc_info=exc)
                return None
            return await internal_error(exc)(scope, receive, send)

    async def _body(self, scope, receive) -> bytes | None:
        declared = dict(scope.get("headers", [])).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > self.max_bytes):
            raise _Refused(413, f"request body larger than {self.max_bytes} bytes", close=True)
        chunks, size, more = [], 0, True
        try:
            async with asyncio.timeout(self.timeout_s):
                while more:
                    message = await receive()
                    if message["type"] != "http.request":
                        return None
                    chunks.append(message.get("body", b""))
                    size += len(chunks[-1])
                    more = message.get("more_body", False)
                    if size > self.max_bytes:
                        raise _Refused(
                            413, f"request body larger than {self.max_bytes} bytes", close=True
                        )
        except TimeoutError:
            raise _Refused(
                408, f"request body not received within {self.timeout_s:g} s", close=True
            ) from None
        return b"".join(chunks)

    def _check(self, body: bytes) -> None:
        if not body:
            return
        try:
            body.decode("utf-8")
        except UnicodeDecodeError as exc:
            raise _Refused(
                400,
                f"request body is not valid UTF-8 (byte {exc.start}); send UTF-8 JSON",
                close=False,
            ) from None
        if json_depth(body, stop_above=self.max_depth) > self.max_depth:
            problem = {
                "loc": ["body"],
                "msg": f"JSON nested deeper than {self.max_depth} levels",
                "type": "json_too_deep",
            }
            raise _Refused(422, [problem], close=False)
