"""The ``sayhi`` command: thin, it parses options and calls the parts.

Each group of commands lives in its own module and registers itself on
``app``; heavy libraries (darts, torch, mediapipe) are imported inside the
commands, so ``sayhi --help`` stays fast.

:func:`main` is the one entry point (``sayhi``, ``python -m sayhi``,
``python -m sayhi.cli``). It runs the app with ``standalone_mode=False`` and
turns every way a run can end into a message and an exit status: a
:class:`~sayhi.errors.SayhiError` is one ``error: ...`` line (exit 2 for bad
input, 1 for a :class:`~sayhi.errors.RuntimeFailure`: robot, network,
database); a
usage mistake is click's usage line, hint and ``Error: ...`` line (exit 2);
a command group called without a subcommand prints its help (exit 0).
"""

from __future__ import annotations

import sys

import typer

from sayhi.cli._app import app, dataset_app
from sayhi.errors import SayhiError

# Registration by import (order = order in --help).
from sayhi.cli import _pipeline  # noqa: E402,F401  isort: skip
from sayhi.cli import _benchmark  # noqa: E402,F401  isort: skip
from sayhi.cli import _data  # noqa: E402,F401  isort: skip
from sayhi.cli import _features  # noqa: E402,F401  isort: skip
from sayhi.cli import _labels  # noqa: E402,F401  isort: skip
from sayhi.cli import _serve  # noqa: E402,F401  isort: skip
from sayhi.cli import _run  # noqa: E402,F401  isort: skip
from sayhi.cli import _greeting  # noqa: E402,F401  isort: skip
from sayhi.cli import _view  # noqa: E402,F401  isort: skip

__all__ = ["app", "dataset_app", "main", "version_text"]


def version_text() -> str:
    """``sayhi X (python Y, mediapipe Z, ...)``, read from package metadata only."""
    from sayhi import __version__
    from sayhi._versions import MAIN_LIBRARIES, library_versions

    found = library_versions(MAIN_LIBRARIES)
    libs = ", ".join(f"{d} {found.get(d, 'not installed')}" for d in ("python", *MAIN_LIBRARIES))
    return f"sayhi {__version__} ({libs})"


def _version_callback(value: bool) -> None:
    if value:
        print(version_text())
        raise typer.Exit(0)


@app.callback()
def _root(
    version: bool = typer.Option(
        False,
        "--version",
        is_eager=True,
        callback=_version_callback,
        help="Print the versions of sayhi and its main libraries and exit.",
    ),  # fmt: skip
) -> None:
    """Options of ``sayhi`` itself (the help text is the app's)."""


def _click_modules() -> list:
    """The click modules whose exceptions a run can raise.

    typer 0.29 carries its own copy of click (``typer._click``), whose
    exceptions are not subclasses of click's; older typers use click itself.
    Both are handled, whichever the installed typer uses.
    """
    import importlib

    import typer.core

    mods = [getattr(typer.core, name) for name in ("_click", "click") if hasattr(typer.core, name)]
    try:
        mods.append(importlib.import_module("click"))
    except ImportError:
        pass
    return [m for m in dict.fromkeys(mods) if hasattr(m, "exceptions")]


def _exception_types() -> tuple[tuple[type, ...], tuple[type, ...], tuple[type, ...], tuple]:
    """(ClickException, Abort, Exit, NoArgsIsHelpError) classes of every click in use."""
    mods = [m.exceptions for m in _click_modules()]
    found = [tuple({getattr(m, n) for m in mods if hasattr(m, n)}) for n in
             ("ClickException", "Abort", "Exit", "NoArgsIsHelpError")]  # fmt: skip
    found[1] += (typer.Abort,)
    found[2] += (typer.Exit,)
    return tuple(found)  # type: ignore[return-value]


def main(argv: list[str] | None = None) -> int:
    """Run ``sayhi`` with ``argv`` (default: the command line) and return the exit status.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after ``sayhi``.

    Returns
    -------
    int
        0 on success, 2 for a user mistake (a bad file, a usage error), 1
        for a failure at run time (robot, network, database: a
        :class:`~sayhi.errors.RuntimeFailure`), 130 for Ctrl-C, or the
        status a command exits with.
    """
    click_error, abort, exit_, no_args = _exception_types()
    try:
        # Without standalone mode, typer returns the status of a typer.Exit
        # raised by a command (or the command's return value, None here).
        status = app(args=argv, prog_name="sayhi", standalone_mode=False)
    except SayhiError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except SystemExit as exc:
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    except no_args as exc:  # a group without a subcommand: its help, as if asked
        # typer's rich help prints itself when the error is made (the message
        # is then empty); plain click puts the help text in the message.
        if exc.format_message().strip():
            print(exc.format_message())
        return 0
    except click_error as exc:  # usage line, hint, one error line (click's format)
        exc.show()
        return exc.exit_code
    except exit_ as exc:
        return int(getattr(exc, "exit_code", 0) or 0)
    except abort:
        print("aborted", file=sys.stderr)
        return 1
    return status if isinstance(status, int) and not isinstance(status, bool) else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
