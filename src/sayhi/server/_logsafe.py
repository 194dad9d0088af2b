"""Log records without personal text: a filter on the server's loggers.

An exception's message can carry what a visitor said: a database error
quotes SQL parameters or PostgreSQL's ``DETAIL: Failing row contains (...)``,
a serialisation error quotes the value. The filter keeps the exception's
type and where it was raised (file, line, function) and drops every
message, on the loggers that see the server's exceptions.
"""

from __future__ import annotations

import logging
import traceback

__all__ = ["LOGGERS", "RedactExceptions", "install"]

#: Loggers whose records may carry an exception from a request.
LOGGERS = ("sayhi.server", "uvicorn.error", "uvicorn", "asyncio")


def _summary(exc: BaseException) -> str:
    lines, seen = [], set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        kind = type(exc)
        lines.append(f"{kind.__module__}.{kind.__qualname__} (message withheld: may be personal)")
        lines += [
            f'  File "{f.filename}", line {f.lineno}, in {f.name}'
            for f in traceback.extract_tb(exc.__traceback__)
        ]
        exc = exc.__cause__ or exc.__context__
    return "\n".join(lines)


class RedactExceptions(logging.Filter):
    """Replace a record's exception by its type chain and frames, without messages."""

    def filter(self, record: logging.LogRecord) -> bool:
        if record.exc_info and record.exc_info[1] is not None:
            record.msg = f"{record.getMessage()}\n{_summary(record.exc_info[1])}"
            record.args = None
            record.exc_info = None
            record.exc_text = None
        return True


def install() -> None:
    """Put the filter on every logger in :data:`LOGGERS` (once)."""
    for name in LOGGERS:
        logger = logging.getLogger(name)
        if not any(isinstance(f, RedactExceptions) for f in logger.filters):
            logger.addFilter(RedactExceptions())
