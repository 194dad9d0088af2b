"""Labels proposed from a recording's audio (``sayhi labels from-audio``): pure, no I/O.

From the visitor's speech spans (the VAD's) and the robot's (a session's
log), :func:`propose_labels` proposes who opened and the ``wait`` /
``listen`` / ``speak`` spans before the opening, for a person to check in
ELAN:

- the opening is the first of the visitor's speech onset (outside the
  robot's speech) and the robot's first speech;
- the opener is ``user`` when the visitor's voice comes first, else ``robot``;
- the last ``lead_s`` seconds before the opening are ``listen`` (the visitor
  opens) or ``speak`` (the robot does), everything earlier ``wait``.
"""

from __future__ import annotations

from dataclasses import dataclass

from sayhi.data.annotations._model import Segment

__all__ = ["AudioProposal", "propose_labels"]


@dataclass(frozen=True)
class AudioProposal:
    """What the audio says: the opener (None: nobody spoke), its time, the spans."""

    opener: str | None
    opening_s: float | None
    segments: tuple[Segment, ...]


def _outside(t: float, spans) -> bool:
    return not any(a <= t <= b for a, b in spans)


def propose_labels(voice: list[tuple[float, float | None]], robot: list[tuple[float, float]],
                   *, lead_s: float = 2.0) -> AudioProposal:  # fmt: skip
    """The proposal for one recording (see the module docstring).

    Parameters
    ----------
    voice : list of (start, end or None)
        Speech spans of the recording's audio (seconds of the recording).
    robot : list of (start, end)
        The robot's speech, same clock: speech starting inside it is its own.
    lead_s : float
        Seconds before the opening labelled ``listen``/``speak``.
    """
    visitor = next((a for a, _ in voice if _outside(a, robot)), None)
    robot_first = min((a for a, _ in robot), default=None)
    if visitor is None and robot_first is None:
        return AudioProposal(None, None, ())
    if robot_first is None or (visitor is not None and visitor < robot_first):
        opener, at = "user", visitor
    else:
        opener, at = "robot", robot_first
    turn = max(0.0, at - lead_s)
    segments = [Segment(0.0, turn, "wait", "from audio")] if turn > 0 else []
    segments.append(Segment(turn, at, "listen" if opener == "user" else "speak", "from audio"))
    return AudioProposal(opener, round(at, 3), tuple(s for s in segments if s.end_s > s.start_s))
