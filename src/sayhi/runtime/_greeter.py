"""What the live loop needs of a greeting chooser, and the constant one of ``--greeting``.

The type classifier (``sayhi.models.greeting.choose_greeting``) has the
signature of :data:`Greeter`; the loop takes any such callable, so tests and
``sayhi run --greeting TEXT`` can inject their own.
"""

from __future__ import annotations

import datetime as dt
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = ["Greeter", "Greeting", "constant_greeter", "default_greeter"]

#: ``greet(heard, now, locale) -> object with .text, .type, .language``.
Greeter = Callable[[str | None, dt.datetime, str], Any]


@dataclass(frozen=True)
class Greeting:
    """A greeting to say: its words, type (``informal``, ``formal``, ...) and language."""

    text: str
    type: str
    language: str


def constant_greeter(text: str, language: str | None = None) -> Greeter:
    """A greeter that always says ``text`` (type ``custom``; language: the locale's)."""

    def greet(heard: str | None, now: dt.datetime, locale: str) -> Greeting:
        return Greeting(text, "custom", language or locale.split("-")[0])

    return greet


def default_greeter() -> Greeter:
    """The type classifier's ``choose_greeting``, imported when needed.

    Raises
    ------
    ConfigError
        If ``sayhi.models.greeting`` is not installed (then pass ``--greeting TEXT``).
    """
    from sayhi.errors import ConfigError

    try:
        from sayhi.models.greeting import choose_greeting
    except ImportError as exc:
        raise ConfigError(
            "the greeting type classifier (sayhi.models.greeting) is not available "
            f"({exc}); give a fixed greeting with --greeting TEXT"
        ) from exc
    return choose_greeting
