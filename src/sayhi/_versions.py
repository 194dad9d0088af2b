"""Installed versions of sayhi and the libraries it depends on, read from metadata.

Nothing here imports the libraries themselves (``import torch`` takes
seconds): versions come from ``importlib.metadata``.
"""

from __future__ import annotations

import contextlib
import importlib.metadata as md
import platform

__all__ = ["MAIN_LIBRARIES", "library_versions"]

#: The libraries ``sayhi --version`` reports.
MAIN_LIBRARIES = ("mediapipe", "darts", "scikit-learn", "torch")


def library_versions(dists: tuple[str, ...]) -> dict[str, str]:
    """``{"python": ..., dist: version}`` for each installed distribution in ``dists``.

    Distributions that are not installed are left out.
    """
    out = {"python": platform.python_version()}
    for dist in dists:
        with contextlib.suppress(md.PackageNotFoundError):
            out[dist] = md.version(dist)
    return out
