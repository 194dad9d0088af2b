"""Policies: what the robot acts on, frames in, ``wait`` / ``speak`` / ``listen`` out.

A policy is one streaming object with ``reset()`` (a new visitor) and
``step(features) -> Decision`` (one frame's feature row at 10 fps). The live
loop (``sayhi run``) and the evaluation only talk to this interface, so the
paper's pipeline (:class:`~sayhi.timing.TimingClassifier` with its smoothing)
and any better policy are interchangeable.

A policy is stored as a model folder whose ``manifest.json`` names its
``kind``; :func:`load_policy` picks the loader registered for that kind.
Loaders are registered with :func:`register_policy_loader` by the module that
defines the kind (the paper's timing model is registered here).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Protocol, runtime_checkable

import numpy as np

from sayhi.errors import ModelError
from sayhi.timing._classifier import Decision, TimingClassifier
from sayhi.timing._smoothing import Smoothing

__all__ = ["Policy", "check_policy_parts", "load_policy", "policy_kinds",
           "register_policy_loader"]  # fmt: skip


@runtime_checkable
class Policy(Protocol):
    """Frames in, the robot's action out (see the module docstring).

    The robot acts on ``Decision.action`` as it is: whatever commit rule or
    smoothing a policy has is inside it, so a live run does what the
    evaluation (``sayhi.evaluate.policy_runs``) scores.

    Attributes
    ----------
    decides_greeting : bool
        True for a policy that decides itself when to greet a visitor it
        listens to (its own deadline: :class:`~sayhi.timing.WindowPolicy`):
        the station then greets only when it says ``speak``. False (the
        paper's pipeline, and any policy without the attribute): after
        committing to listen, the station greets on its own after
        ``StationOptions.listen_timeout_s`` of silence.
    """

    decides_greeting: bool = False

    def reset(self) -> None:
        """Forget the current visitor."""

    def step(self, features: np.ndarray) -> Decision:
        """Take one frame's feature row (N_FEATURES,) and return the action for it."""


def check_policy_parts(policy, available, model: str, data: str) -> None:
    """Refuse to apply ``policy`` (from folder ``model``) to ``data`` lacking one of its parts.

    ``policy.parts``: the feature parts it was trained with (a policy without
    the attribute: none checked); ``available``: the part names the data has.

    Raises
    ------
    ModelError
        Naming the first part missing, the model and the data.
    """
    have = set(available)
    missing = [p for p in getattr(policy, "parts", ()) if p not in have]
    if missing:
        raise ModelError(f"the model '{model}' was trained with the feature part "
                         f"{missing[0]!r}, which {data} lacks; use a model trained without "
                         f"it, or data that has it")  # fmt: skip


PolicyLoader = Callable[[Path, Smoothing | None], Policy]
_LOADERS: dict[str, PolicyLoader] = {}


def register_policy_loader(kind: str, loader: PolicyLoader) -> None:
    """Make :func:`load_policy` load model folders of ``kind`` with ``loader``."""
    _LOADERS[kind] = loader


def policy_kinds() -> list[str]:
    """The model-folder kinds that :func:`load_policy` can load."""
    return sorted(_LOADERS)


def load_policy(folder: str | os.PathLike, smoothing: Smoothing | None = None) -> Policy:
    """Load the policy stored in a model folder of any registered kind.

    Parameters
    ----------
    folder
        A model folder written by ``sayhi train``.
    smoothing
        Overrides the smoothing of a timing model (None: the folder's own, or
        none for the paper's protocol); it decides that policy's action. A
        window policy decides with its folder's commit rule: ignored.

    Raises
    ------
    ModelError
        If the folder is missing, not a model folder, or of a kind no policy
        loader is registered for.
    """
    import json

    folder = Path(folder)
    manifest_path = folder / "manifest.json"
    if not manifest_path.is_file():
        raise ModelError(f"'{folder}' is not a sayhi model folder (no manifest.json); "
                         "train one with `sayhi train`")  # fmt: skip
    try:
        kind = json.loads(manifest_path.read_text()).get("kind")
    except (json.JSONDecodeError, UnicodeDecodeError, AttributeError) as exc:
        raise ModelError(f"'{manifest_path}' is not a valid model manifest ({exc})") from exc
    loader = _LOADERS.get(kind)
    if loader is None:
        raise ModelError(f"'{folder}' holds a {kind!r} model, which is not a policy; "
                         f"policies are of kinds {policy_kinds()}")  # fmt: skip
    return loader(folder, smoothing)


def _load_timing_model(folder: Path, smoothing: Smoothing | None) -> Policy:
    from sayhi.models import ActionScorer, load_bundle

    bundle = load_bundle(folder)
    return TimingClassifier(bundle.forecaster, ActionScorer(bundle.action),
                            smoothing or Smoothing(), parts=bundle.parts)  # fmt: skip


register_policy_loader("sayhi.timing-model", _load_timing_model)


def _load_window_policy(folder: Path, smoothing: Smoothing | None) -> Policy:
    from sayhi.timing._window_policy import load_window_policy

    return load_window_policy(folder, smoothing)


register_policy_loader("sayhi.window-policy", _load_window_policy)
