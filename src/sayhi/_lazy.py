"""Package faces that import their public names on first use (PEP 562).

``sayhi --help`` and the CLI's option defaults must not load torch, darts,
scikit-learn, MediaPipe or FastAPI; a package whose ``__init__`` imported
every module eagerly would. A package face declares where each public name
lives and gets ``__getattr__`` / ``__dir__`` from :func:`lazy_face`.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable

__all__ = ["lazy_face"]


def lazy_face(package: str, homes: dict[str, str]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for ``package`` whose names live in ``homes``.

    Parameters
    ----------
    package : str
        The package's ``__name__``.
    homes : dict
        Public name -> the submodule (relative to ``package``) defining it.
    """
    names = sorted(homes)

    def __getattr__(name: str):
        home = homes.get(name)
        if home is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{home}"), name)
        setattr(sys.modules[package], name, value)  # looked up once
        return value

    def __dir__() -> list[str]:
        return names

    return __getattr__, __dir__
