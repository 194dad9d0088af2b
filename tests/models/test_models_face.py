"""``sayhi.models`` and ``sayhi.evaluate`` import their names on first use, each from its home."""

from __future__ import annotations

import importlib
import subprocess
import sys

import pytest

FACES = ("sayhi.models", "sayhi.evaluate")


def test_importing_the_faces_loads_no_heavy_library():
    code = ("import sys, sayhi.models, sayhi.evaluate; "
            "print(sorted(m for m in ('torch', 'darts', 'sklearn') if m in sys.modules))")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("face", FACES)
def test_every_public_name_resolves_to_the_object_of_its_home(face):
    pkg = importlib.import_module(face)
    assert pkg.__all__ == sorted(pkg._HOMES) == dir(pkg)
    for name, home in pkg._HOMES.items():
        assert getattr(pkg, name) is getattr(importlib.import_module(f"{face}.{home}"), name)
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        pkg.nope  # noqa: B018
    with pytest.raises(ImportError):
        exec(f"from {face} import nope")


def test_options_are_still_importable_where_they_were():
    from sayhi.evaluate import PolicyOptions
    from sayhi.evaluate._policy_training import PolicyOptions as P
    from sayhi.models import SearchOptions, TrainOptions
    from sayhi.models._bundle import TrainOptions as T
    from sayhi.models.action import SearchOptions as S

    assert (P, T, S) == (PolicyOptions, TrainOptions, SearchOptions)
    assert TrainOptions().search == SearchOptions() and PolicyOptions().folds == 5
