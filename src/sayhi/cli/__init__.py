"""The ``sayhi`` command: thin, it parses options and calls the parts.

Each group of commands lives in its own module and registers itself on
``app``; heavy libraries (darts, torch, mediapipe) are imported inside the
commands, so ``sayhi --help`` stays fast.
"""

from __future__ import annotations

import sys

from sayhi.cli._app import app, dataset_app
from sayhi.errors import SayhiError

# Registration by import (order = order in --help).
from sayhi.cli import _pipeline  # noqa: E402,F401  isort: skip
from sayhi.cli import _data  # noqa: E402,F401  isort: skip
from sayhi.cli import _features  # noqa: E402,F401  isort: skip
from sayhi.cli import _labels  # noqa: E402,F401  isort: skip
from sayhi.cli import _serve  # noqa: E402,F401  isort: skip
from sayhi.cli import _run  # noqa: E402,F401  isort: skip

__all__ = ["app", "dataset_app", "main"]


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app, turning a SayhiError into one line and exit 2."""
    try:
        app(args=argv, standalone_mode=False)
    except SayhiError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except SystemExit as exc:  # typer/click exits (e.g. --help) pass through
        return int(exc.code or 0)
    except Exception as exc:  # click usage errors
        import click

        if isinstance(exc, click.exceptions.ClickException):
            exc.show()
            return exc.exit_code
        if isinstance(exc, click.exceptions.Abort):
            print("aborted", file=sys.stderr)
            return 1
        raise
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
