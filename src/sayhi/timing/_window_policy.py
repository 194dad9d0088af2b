"""sayhi's timing policy: the window classifier plus a commit rule.

Frames in, the robot's action out. The window classifier
(:class:`sayhi.models.WindowClassifier`) scores each frame from the past
only; the :class:`CommitRule` turns the scores into what a robot can do:

- ``wait`` while the visitor is not (yet) close: the mean ``wait`` score of
  the last 3 frames is 0.5 or more;
- ``listen`` once close: the robot is ready for a visitor who opens;
- ``speak`` (greet) once the visitor has been close for ``min_close_s`` and
  the share of ``speak`` in the ``speak`` + ``listen`` scores, averaged over
  the last ``evidence_frames`` frames, reaches ``threshold``, or once the
  visitor has been close for ``max_wait_s`` without opening. A greeting is
  not taken back: ``speak`` stays until :meth:`reset`.

The ``max_wait_s`` deadline moves with the evidence: with the *lean*
``2 x share - 1`` (-1 all listen, +1 all speak, averaged like the evidence),
the robot greets once the visitor has been close
``max_wait_s - speak_lead_s x max(lean, 0) + listen_delay_s x max(-lean, 0)``
seconds (never before ``min_close_s``). Listening costs a visitor nothing,
greeting over one does: the robot listens as soon as the visitor is close
and greets those who wait after a timeout that speak evidence brings
forward and listen evidence pushes back. With both at 0 (the default, and
what older model folders hold) the deadline is fixed.

The rule's knobs are cheap: they are tuned on scores the classifier gave to
interactions it was not trained on (``sayhi.evaluate.train_policy``), never
on the test interactions. :func:`commit_actions` computes the same actions
for a whole interaction at once (tests check that they agree frame for frame).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from sayhi.errors import ConfigError, SchemaError
from sayhi.schema import FPS, LABELS, N_FEATURES, PART, absent_columns, with_absent
from sayhi.timing._classifier import Decision, TimingRun

__all__ = ["CommitRule", "WindowPolicy", "commit_actions"]

_LISTEN, _SPEAK, _WAIT = (LABELS.index(k) for k in ("listen", "speak", "wait"))
_CLOSE_FRAMES = 3


@dataclass(frozen=True)
class CommitRule:
    """When to greet (see the module docstring).

    Parameters
    ----------
    min_close_s : float
        Seconds the visitor must have been close before the robot may greet.
    evidence_frames : int
        Frames the speak evidence is averaged over.
    threshold : float
        Mean speak share (0..1) at which the robot greets.
    max_wait_s : float or None
        Greet anyway after the visitor has been close this long (None: never).
    speak_lead_s : float
        Seconds the ``max_wait_s`` deadline comes forward at full speak lean.
    listen_delay_s : float
        Seconds it is pushed back at full listen lean.
    """

    min_close_s: float = 1.0
    evidence_frames: int = 10
    threshold: float = 0.6
    max_wait_s: float | None = None
    speak_lead_s: float = 0.0
    listen_delay_s: float = 0.0

    def __post_init__(self):
        if self.min_close_s < 0:
            raise ConfigError(f"min_close_s must be 0 or more seconds, got {self.min_close_s}")
        if int(self.evidence_frames) < 1:
            raise ConfigError(f"evidence_frames must be at least 1, got {self.evidence_frames}")
        if not 0.0 <= self.threshold <= 1.0:
            raise ConfigError(f"threshold must be in [0, 1], got {self.threshold}")
        if self.max_wait_s is not None and self.max_wait_s < self.min_close_s:
            raise ConfigError(f"max_wait_s ({self.max_wait_s}) must be at least min_close_s "
                              f"({self.min_close_s})")  # fmt: skip
        if self.speak_lead_s < 0 or self.listen_delay_s < 0:
            raise ConfigError(f"speak_lead_s and listen_delay_s must be 0 or more seconds, got "
                              f"{self.speak_lead_s} and {self.listen_delay_s}")  # fmt: skip

    def deadline_frames(self, evidence):
        """Frames since close after which the robot greets, given the mean speak share."""
        lean = 2.0 * np.asarray(evidence, dtype=float) - 1.0
        s = (self.max_wait_s - self.speak_lead_s * np.maximum(lean, 0.0)
             + self.listen_delay_s * np.maximum(-lean, 0.0))  # fmt: skip
        return np.round(np.maximum(s, self.min_close_s) * FPS)


def _share(scores: np.ndarray) -> np.ndarray:
    s, li = scores[..., _SPEAK], scores[..., _LISTEN]
    return s / np.maximum(s + li, 1e-12)


def _causal_mean(x: np.ndarray, k: int) -> np.ndarray:
    """Mean of the last ``k`` values at each index (fewer at the start)."""
    c = np.concatenate([[0.0], np.cumsum(x)])
    i = np.arange(1, len(x) + 1)
    lo = np.maximum(0, i - k)
    return (c[i] - c[lo]) / (i - lo)


def commit_actions(scores: np.ndarray, rule: CommitRule) -> np.ndarray:
    """Action indices (N,) of the commit rule over one interaction's scores (N, 3)."""
    n = len(scores)
    t = np.arange(n)
    near = _causal_mean(scores[:, _WAIT], _CLOSE_FRAMES) < 0.5
    actions = np.where(near, _LISTEN, _WAIT)
    if not near.any():
        return actions
    first = int(np.argmax(near))
    since = t - first
    evidence = _causal_mean(_share(scores), int(rule.evidence_frames))
    ok = (since >= round(rule.min_close_s * FPS)) & (evidence >= rule.threshold)
    if rule.max_wait_s is not None:
        ok |= since >= rule.deadline_frames(evidence)
    ok &= since >= 0
    if ok.any():
        actions[int(np.argmax(ok)) :] = _SPEAK
    return actions


class WindowPolicy:
    """The streaming policy: ``reset()``, ``step(row) -> Decision``.

    Parameters
    ----------
    classifier : sayhi.models.WindowClassifier
    rule : CommitRule
    """

    #: its commit rule holds the greeting deadline: the station greets only on its ``speak``
    decides_greeting = True

    def __init__(self, classifier, rule: CommitRule = CommitRule()):
        self.classifier = classifier
        self.rule = rule
        self.parts = tuple(getattr(classifier, "parts", PART))  # the others read as absent
        self._absent = absent_columns(self.parts)
        self.reset()

    def reset(self) -> None:
        """Forget the current visitor."""
        self._state = self.classifier.state()
        self._wait: deque = deque(maxlen=_CLOSE_FRAMES)
        self._evidence: deque = deque(maxlen=int(self.rule.evidence_frames))
        self._frame = 0
        self._close_at: int | None = None
        self._greeted = False

    def _decide(self, scores: np.ndarray) -> int:
        self._wait.append(scores[_WAIT])
        self._evidence.append(float(_share(scores)))
        near = float(np.mean(self._wait)) < 0.5
        if self._close_at is None and near:
            self._close_at = self._frame
        if not self._greeted and self._close_at is not None:
            since = self._frame - self._close_at
            ready = since >= round(self.rule.min_close_s * FPS)
            evidence = float(np.mean(self._evidence))
            self._greeted = (ready and evidence >= self.rule.threshold) or (
                self.rule.max_wait_s is not None and since >= self.rule.deadline_frames(evidence)
            )
        if self._greeted:
            return _SPEAK
        return _LISTEN if near else _WAIT

    def step(self, features: np.ndarray) -> Decision:
        """Take one frame's feature row (N_FEATURES,) and return the action for it."""
        row = np.asarray(features, dtype=np.float32).reshape(-1)
        if row.shape[0] != N_FEATURES:
            raise SchemaError(f"a frame must have {N_FEATURES} features, got {row.shape[0]}")
        row = with_absent(row, self._absent)
        feats = self._state.update(self.classifier.base(row))
        scores = self.classifier.trees.predict_proba(feats[None])[0]
        action = self._decide(scores)
        decision = Decision(LABELS[action], scores, self._frame, False)
        self._frame += 1
        return decision

    def run(self, features: np.ndarray) -> TimingRun:
        """Actions and scores of a whole recorded interaction (the same as calling ``step``)."""
        scores = self.classifier.scores(with_absent(np.asarray(features), self._absent))
        return TimingRun(commit_actions(scores, self.rule), scores, np.zeros(len(scores), bool))


KIND = "sayhi.window-policy"


def save_window_policy(policy: WindowPolicy, folder, training: dict | None = None,
                       metrics: dict | None = None):  # fmt: skip
    """Write the policy as a model folder of kind ``sayhi.window-policy`` (atomically).

    The folder holds ``manifest.json`` (kind, schema, labels, the window and
    commit-rule settings, the training record) and ``window.safetensors``
    (PCA and tree arrays): JSON and safetensors only.
    """
    from dataclasses import asdict
    from pathlib import Path

    from sayhi.models import save_window_arrays, staged_folder, write_manifest

    folder = Path(folder)
    with staged_folder(folder) as tmp:
        fields = save_window_arrays(policy.classifier, tmp)
        write_manifest(tmp, KIND, **fields, commit_rule=asdict(policy.rule),
                       training=training or {}, metrics=metrics or {})  # fmt: skip
    return folder


def load_window_policy(folder, smoothing=None) -> WindowPolicy:
    """Load a ``sayhi.window-policy`` folder (``smoothing`` does not apply: it has a commit rule).

    Raises
    ------
    ModelError
        If the folder is not such a model, of another schema, or damaged.
    """
    from sayhi.errors import ModelError
    from sayhi.models import load_window_arrays, read_manifest

    manifest = read_manifest(folder, KIND)
    try:
        rule = CommitRule(**manifest["commit_rule"])
    except (KeyError, TypeError, ConfigError) as exc:
        raise ModelError(
            f"'{folder}': the commit rule in the manifest is not valid ({exc})"
        ) from exc
    return WindowPolicy(load_window_arrays(folder, manifest), rule)
