"""The ``audio`` part: the visitor's voice activity as feature columns (pure).

Per frame, from the speech probabilities Silero VAD gives per 32-ms chunk of
the station's microphone (``sayhi run --audio``): the newest chunk's
probability and, over the chunks that ended in the last 1 s and 3 s, their
maximum and mean. A frame with no audio has the part absent: every column
0.0 and the ``audio_detected`` flag False (all datasets without audio, the
simulator's).
"""

from __future__ import annotations

import numpy as np

__all__ = ["AUDIO_COLUMNS", "AUDIO_WINDOWS_S", "audio_features"]

#: Seconds of voice history summarised (max and mean each).
AUDIO_WINDOWS_S: tuple[float, ...] = (1.0, 3.0)

AUDIO_COLUMNS: tuple[str, ...] = ("audio_voice_p", *(
    f"audio_voice_{stat}_{w:g}s" for w in AUDIO_WINDOWS_S for stat in ("max", "mean")))  # fmt: skip


def audio_features(ends: np.ndarray, probs: np.ndarray, now: float) -> np.ndarray:
    """The audio part's columns at loop time ``now``.

    Parameters
    ----------
    ends, probs : array-like (K,)
        Each chunk's end time (seconds, the loop's clock) and speech
        probability, in time order; chunks ending after ``now`` are left out.
    now : float

    Returns
    -------
    ndarray (len(AUDIO_COLUMNS),), float32
        The newest chunk's probability, then max and mean per window; 0.0
        where no chunk falls in (the audio has just started).
    """
    ends = np.asarray(ends, dtype=np.float64)
    probs = np.asarray(probs, dtype=np.float64)
    upto = int(np.searchsorted(ends, now + 1e-9, side="right"))
    ends, probs = ends[:upto], probs[:upto]
    out = [probs[-1] if upto else 0.0]
    for w in AUDIO_WINDOWS_S:
        p = probs[ends > now - w + 1e-9]
        out += [p.max(), p.mean()] if len(p) else [0.0, 0.0]
    return np.asarray(out, dtype=np.float32)
