"""Kinds of robots and cameras by URL scheme: the built-in ones and those other packages add.

A kind is a scheme (``furhat-remote`` in ``furhat-remote://HOST``) and the
``module:function`` that opens such a URL. Another package adds one without
an edit here, by an entry point in its own metadata::

    [project.entry-points."sayhi.robots"]
    dummy = "sayhi_dummy:open_url"

``open_url(url, **options)`` returns a :class:`~sayhi.runtime.Robot` (group
``sayhi.robots``) or a :class:`~sayhi.runtime.FrameReader` (group
``sayhi.cameras``). Entry points are read from metadata only; a kind's module
is imported when a URL of it is opened, so ``sayhi --help`` stays fast.
"""

from __future__ import annotations

import importlib
import inspect
from dataclasses import dataclass
from importlib.metadata import entry_points

from sayhi.errors import ConfigError

__all__ = ["CAMERAS", "ROBOTS", "Kind", "Registry", "scheme_of"]


@dataclass(frozen=True)
class Kind:
    """One kind of URL.

    Attributes
    ----------
    scheme : str
    target : str
        ``"module:function"``, the function that opens a URL of this scheme.
    usage : str
        How its URLs look, for ``--help`` and errors (``furhat-remote://HOST[:PORT]``).
    origin : str
        ``"sayhi"``, or the distribution whose entry point added it.
    extra : str, optional
        The optional group of sayhi's whose packages it needs (``furhat``).
    """

    scheme: str
    target: str
    usage: str
    origin: str = "sayhi"
    extra: str | None = None

    def opener(self, option: str):
        """The opening function; a :class:`ConfigError` if a package it needs is missing."""
        module, _, name = self.target.partition(":")
        try:
            return getattr(importlib.import_module(module), name or "open_url")
        except ModuleNotFoundError as exc:
            how = f"pip install 'sayhi[{self.extra}]'" if self.extra else "install it"
            raise ConfigError(f"{option} {self.scheme}: needs the package {exc.name!r}, which "
                              f"is not installed ({how})") from exc  # fmt: skip


def scheme_of(url: str) -> str:
    """``console`` for ``console`` and ``console:FILE``, ``rosbridge`` for ``rosbridge://...``."""
    return url.split(":", 1)[0]


class Registry:
    """The kinds of one group: built-ins first, then the entry points of ``group``."""

    def __init__(self, what: str, group: str, builtins: list[Kind]):
        self.what, self.group = what, group
        self._builtins = {k.scheme: k for k in builtins}

    def kinds(self) -> dict[str, Kind]:
        """Scheme -> kind; a built-in scheme is not replaced by an entry point."""
        found = dict(self._builtins)
        for ep in entry_points(group=self.group):
            dist = getattr(ep.dist, "name", None) or "an entry point"
            found.setdefault(ep.name, Kind(ep.name, ep.value, f"{ep.name}://...", dist))
        return found

    def usage(self) -> str:
        """``a, b or c``: every kind's usage, for ``--help``."""
        shown = [k.usage for k in self.kinds().values()]
        return ", ".join(shown[:-1]) + f" or {shown[-1]}" if len(shown) > 1 else "".join(shown)

    def find(self, url: str) -> Kind | None:
        return self.kinds().get(scheme_of(url))

    def check(self, url: str, option: str) -> Kind:
        """The kind of ``url``; a :class:`ConfigError` naming ``option`` and the kinds if none."""
        kind = self.find(url)
        if kind is None:
            raise ConfigError(f"{option}: unknown {self.what} {url!r}; use {self.usage()}")
        return kind

    def open(self, url: str, option: str, *, offered: dict | None = None, **options):
        """Open ``url`` with its kind's function and ``options``.

        ``offered`` (the live loop's ``clock``) goes only to a function that
        names the parameter; ``options`` go to every one.

        Raises
        ------
        ConfigError
            If no kind has the URL's scheme (the message lists the kinds).
        """
        opener = self.check(url, option).opener(option)
        return opener(url, **_named(opener, offered or {}), **options)


def _named(function, offered: dict) -> dict:
    """The ``offered`` values whose names ``function`` has as parameters."""
    names = inspect.signature(function).parameters
    return {k: v for k, v in offered.items() if k in names and k not in ("url", "options")}


ROBOTS = Registry("robot", "sayhi.robots", [
    Kind("console", "sayhi.runtime._console:open_url", "console, console:SCRIPT"),
    Kind("furhat-remote", "sayhi.runtime._furhat_remote:open_url", "furhat-remote://HOST[:PORT]",
         extra="furhat"),
    Kind("furhat-realtime", "sayhi.runtime._furhat_realtime:open_url",
         "furhat-realtime://HOST[:PORT]", extra="furhat"),
    Kind("rosbridge", "sayhi.runtime._rosbridge:open_url",
         "rosbridge://HOST[:PORT][?say=TOPIC&speech=TOPIC...] (docs/ros.md)"),
])  # fmt: skip

#: Cameras by scheme; a ``--camera`` whose scheme is not here (an index, a
#: file, ``rtsp://``, ``http://``) is OpenCV's.
CAMERAS = Registry("camera", "sayhi.cameras", [
    Kind("rosbridge", "sayhi.runtime._rosbridge:RosbridgeCamera", "rosbridge://HOST[:PORT]/TOPIC"),
])  # fmt: skip
