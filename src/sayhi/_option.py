"""Option fields: a dataclass field that is also a command-line option, declared once.

A field made with :func:`option` carries its help (and, where the command
line spells it differently, its flag, environment variable, bounds or unit)
in its metadata; its default is the field's. The CLI (``sayhi.cli``) turns
every such field of an options dataclass into an option of the commands
built from that dataclass, and builds the dataclass back from the parsed
values: a new option is one new field. Light: the option dataclasses are
read at import by ``sayhi --help``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import MISSING, field
from typing import Any

__all__ = ["CLI", "option"]

#: The metadata key of an option field.
CLI = "sayhi.cli"


def option(
    default: Any = MISSING,
    help: str | Callable[[], str] = "",  # noqa: A002  (click's name)
    *,
    default_factory: Any = MISSING,
    flag: str | tuple[str, ...] | None = None,
    envvar: str | None = None,
    min: float | None = None,  # noqa: A002
    max: float | None = None,  # noqa: A002
    scale: int = 1,
    many: bool = False,
    show_default: bool | str | None = None,
    cli_type: Any = None,
    repr: bool = True,  # noqa: A002
) -> Any:
    """A dataclass field that is also an option of the commands built from its class.

    Parameters
    ----------
    default, default_factory
        The field's default (as :func:`dataclasses.field`); the option's too.
    help : str or callable
        The option's help text (a callable returning it: read when the CLI
        is built, e.g. from a registry that packages extend).
    flag : str or tuple of str, optional
        Its spelling (default: ``--field-name``), e.g. ``"--kb"``,
        ``("--out", "-o")``, ``"--realtime/--as-fast-as-possible"``.
    envvar : str, optional
        An environment variable the option is read from when not given
        (a command may give its options ``SAYHI_<FLAG>`` by default).
    min, max : float, optional
        Bounds click checks (as the option's help says).
    scale : int
        The field holds the option's value times this (the option in KiB,
        the field in bytes: 1024); the default shown is divided by it.
    many : bool
        A repeatable option (a tuple field).
    show_default : bool or str, optional
        As click's (a string shown instead of a long default).
    cli_type : type, optional
        The option's type where the field's annotation is none that click
        reads (e.g. ``str`` for a field of ``str | tuple[str, ...]``).
    repr : bool
        As :func:`dataclasses.field` (False for secrets).
    """
    spec = {"help": help, "flag": flag, "envvar": envvar, "min": min, "max": max,
            "scale": scale, "many": many, "show_default": show_default, "cli_type": cli_type}  # fmt: skip
    return field(default=default, default_factory=default_factory, repr=repr,
                 metadata={CLI: {k: v for k, v in spec.items() if v is not None}})  # fmt: skip
