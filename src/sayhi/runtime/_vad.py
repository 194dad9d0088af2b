"""Voice activity of the station's microphone: Silero VAD on its own thread.

Per 32-ms chunk (512 samples at 16 kHz) Silero VAD (``silero-vad`` on PyPI,
MIT, its TorchScript weights shipped in the wheel) gives a speech
probability; :class:`Onsets` (pure) turns the probabilities into onsets and
offsets with a hysteresis (pyannote's "binarize": on above ``threshold``
for ``min_speech_s``, off below ``neg_threshold`` for ``min_silence_s``),
and dates an onset back to the first chunk of the run.

:class:`VoiceActivity` runs the model on a thread of its own (off the 10 fps
loop). The robot's own speech is masked out: the loop says when the robot
speaks (``mask``: from the say to its ``speech_done``, plus ``mask_tail_s``
for the room's echo); a masked chunk counts as silence. A file run as fast
as possible is kept in step with the loop: the thread takes a chunk only
once the loop's frame has reached its end, and the loop's frame waits for
the chunks up to its time (the same file gives the same run).

The probabilities also fill the schema's ``audio`` part of each frame's
feature row (:meth:`Microphone.with_voice`; the newest chunk's, and the max
and mean over the last 1 s and 3 s: :func:`sayhi.schema.audio_features`), so
a policy trained on rows with audio reads the voice; masked chunks count 0.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from sayhi.runtime.audio import CHUNK, RATE
from sayhi.schema import AUDIO_SLICE, AUDIO_WINDOWS_S, audio_features

__all__ = ["Microphone", "Onsets", "SileroVad", "VadOptions", "VoiceActivity", "speech_onsets"]

CHUNK_S = CHUNK / RATE


@dataclass(frozen=True)
class VadOptions:
    """The VAD's cheap knobs (tunable on labelled audio without touching the model).

    Parameters
    ----------
    threshold, neg_threshold : float
        Speech starts above ``threshold``, ends below ``neg_threshold``.
    min_speech_s : float
        Seconds above ``threshold`` in a row before an onset is said.
    min_silence_s : float
        Seconds below ``neg_threshold`` in a row that end the speech.
    mask_tail_s : float
        Seconds after the robot's speech ends that are still masked (echo).
    """

    threshold: float = 0.5
    neg_threshold: float = 0.35
    min_speech_s: float = 0.064
    min_silence_s: float = 0.3
    mask_tail_s: float = 0.3


class Onsets:
    """Speech probabilities per chunk -> ``("start" | "end", t)`` (pure, no model)."""

    def __init__(self, options: VadOptions = VadOptions()):
        self.o = options
        self.speaking = False
        self._run_start: float | None = None  # first chunk of the current run
        self._run = 0

    def push(self, t: float, prob: float) -> tuple[str, float] | None:
        o = self.o
        if not self.speaking:
            if prob < o.threshold:
                self._run, self._run_start = 0, None
                return None
            self._run += 1
            self._run_start = t if self._run_start is None else self._run_start
            if self._run * CHUNK_S >= o.min_speech_s - 1e-9:
                self.speaking, self._run = True, 0
                return ("start", self._run_start)
            return None
        if prob >= o.neg_threshold:
            self._run, self._run_start = 0, None
            return None
        self._run += 1
        self._run_start = t if self._run_start is None else self._run_start
        if self._run * CHUNK_S >= o.min_silence_s - 1e-9:
            self.speaking, self._run = False, 0
            end, self._run_start = self._run_start, None
            return ("end", end)
        return None


class SileroVad:
    """Silero VAD (TorchScript, from the wheel): ``vad(chunk) -> speech probability``.

    Loaded and run once on silence at construction, so the first visitor's
    chunk does not wait for it.
    """

    def __init__(self):
        import torch
        from silero_vad import load_silero_vad

        self._torch = torch
        self.model = load_silero_vad()
        self(np.zeros(CHUNK, dtype=np.float32))
        self.reset()

    def __call__(self, chunk: np.ndarray) -> float:
        with self._torch.no_grad():
            return float(self.model(self._torch.from_numpy(np.ascontiguousarray(chunk)), RATE))

    def reset(self) -> None:
        self.model.reset_states()


def speech_onsets(samples: np.ndarray, vad: SileroVad | None = None,
                  options: VadOptions = VadOptions(),
                  masked=lambda t: False) -> list[tuple[float, float | None]]:  # fmt: skip
    """Offline: the ``(start, end)`` spans of speech in 16 kHz mono ``samples``.

    ``masked(t) -> bool``: chunks starting at ``t`` taken as silence (the robot's speech).
    """
    vad = vad or SileroVad()
    vad.reset()
    onsets, spans = Onsets(options), []
    for k in range(0, len(samples) - CHUNK + 1, CHUNK):
        t = k / RATE
        prob = 0.0 if masked(t) else vad(samples[k : k + CHUNK])
        event = onsets.push(t, prob)
        if event and event[0] == "start":
            spans.append([event[1], None])
        elif event:
            spans[-1][1] = event[1]
    return [tuple(s) for s in spans]


class VoiceActivity:
    """The VAD's thread (see the module docstring).

    Parameters
    ----------
    vad : SileroVad
    options : VadOptions
    in_step : bool
        A file run as fast as possible: kept in step with the loop's frames.
    queue_chunks : int
        Bound of the chunks waiting for the model (a device's are dropped past
        it, a file's reader waits).

    Attributes
    ----------
    history : deque of (t, probability)
        The chunks of the longest window of the audio part (3 s), by start time.
    n_onsets, n_masked : int
    """

    def __init__(self, vad: SileroVad, options: VadOptions = VadOptions(), *,
                 in_step: bool = False, queue_chunks: int = 64):  # fmt: skip
        self.vad, self.o, self.in_step = vad, options, in_step
        self._onsets = Onsets(options)
        self._chunks: queue.Queue = queue.Queue(maxsize=queue_chunks)
        self._cond = threading.Condition()
        self._horizon = np.inf if not in_step else 0.0
        self._done_until = 0.0  # end of the last chunk processed
        self._events: list[tuple[str, float]] = []
        self._masks: list[list[float]] = []  # [start, end] of the robot's speech (end inf: now)
        self._ended = False
        self._stop = False
        self.history: deque = deque(maxlen=int(max(AUDIO_WINDOWS_S) / CHUNK_S) + 2)
        self.n_onsets = self.n_masked = self.n_dropped = 0
        self._thread = threading.Thread(target=self._run, name="vad", daemon=True)

    def start(self) -> None:
        self._thread.start()

    # ----------------------------------------------------- the reader's side
    def feed(self, t: float, chunk: np.ndarray) -> None:
        """A chunk from the reader's thread (blocks while the queue is full, if in step)."""
        if self.in_step:
            while not self._stop:
                try:
                    self._chunks.put((t, chunk), timeout=0.2)
                    return
                except queue.Full:
                    continue
        else:
            try:
                self._chunks.put_nowait((t, chunk))
            except queue.Full:
                self.n_dropped += 1

    def end_of_audio(self) -> None:
        self._chunks.put(None)

    # ------------------------------------------------------- the loop's side
    def events(self, t: float, timeout_s: float = 5.0) -> list[tuple[str, float]]:
        """``("start" | "end", t)`` since the last call; in step: those up to the loop's ``t``."""
        with self._cond:
            if self.in_step:
                self._horizon = t
                self._cond.notify_all()
                deadline = time.monotonic() + timeout_s
                while not self._ended and self._done_until + CHUNK_S <= t + 1e-9:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    self._cond.wait(left)
            out, self._events = self._events, []
        return out

    def audio_part(self, t: float) -> np.ndarray:
        """The feature row's ``audio`` columns at loop time ``t`` (from the chunks done)."""
        with self._cond:
            chunks = np.array(self.history, dtype=np.float64).reshape(-1, 2)
        return audio_features(chunks[:, 0] + CHUNK_S, chunks[:, 1], t)

    def mask(self, t: float, robot_speaking: bool) -> None:
        """The robot is speaking (or not) at loop time ``t``."""
        with self._cond:
            open_ = bool(self._masks) and self._masks[-1][1] == np.inf
            if robot_speaking and not open_:
                self._masks.append([t, np.inf])
            elif not robot_speaking and open_:
                self._masks[-1][1] = t + self.o.mask_tail_s
            self._masks = self._masks[-8:]

    def _masked(self, t: float) -> bool:
        return any(a <= t + CHUNK_S and t <= b for a, b in self._masks)

    # ------------------------------------------------------------ the thread
    def _run(self) -> None:
        while not self._stop:
            try:
                item = self._chunks.get(timeout=0.2)
            except queue.Empty:
                continue
            if item is None:
                break
            t, chunk = item
            with self._cond:
                while self.in_step and not self._stop and t + CHUNK_S > self._horizon + 1e-9:
                    self._cond.wait(0.2)  # the loop has not reached the chunk's end yet
                masked = self._masked(t)
            prob = 0.0 if masked else self.vad(chunk)
            self._step(t, prob, masked)
        with self._cond:
            self._ended = True
            self._cond.notify_all()

    def _step(self, t: float, prob: float, masked: bool) -> None:
        event = self._onsets.push(t, prob)
        with self._cond:
            self.n_masked += masked
            self.history.append((t, prob))
            if event is not None:
                self.n_onsets += event[0] == "start"
                self._events.append(event)
            self._done_until = t + CHUNK_S
            self._cond.notify_all()

    def close(self) -> None:
        self._stop = True
        with self._cond:
            self._cond.notify_all()
        self._thread.join(timeout=2.0)


class Microphone:
    """``--audio``: the reader's thread feeding the VAD's thread; the loop's one handle on both.

    :meth:`events` gives the visitor's voice as robot events (``user_speaking``,
    ``user_silent`` with text :data:`~sayhi.runtime._machine.VOICE_ACTIVITY`),
    which the station takes as it takes the robot's own; ``taps`` get every
    chunk too (``tap(t, chunk)``, on the reader's thread: the recorder).
    """

    def __init__(self, source: str, vad: SileroVad, options: VadOptions = VadOptions(), *,
                 realtime: bool, notice=print):  # fmt: skip
        from sayhi.runtime.audio import AudioReader

        self.taps: list = []
        self.reader = AudioReader(source, self._feed, realtime=realtime, notice=notice,
                                  on_end=self._ended)  # fmt: skip
        self.voice = VoiceActivity(vad, options, in_step=not self.reader.realtime)

    def _feed(self, t: float, chunk: np.ndarray) -> None:
        self.voice.feed(t, chunk)
        for tap in self.taps:
            tap(t, chunk)

    def _ended(self) -> None:
        self.voice.end_of_audio()

    def start(self) -> None:
        self.voice.start()
        self.reader.start()

    def events(self, t: float) -> list:
        from sayhi.runtime._machine import VOICE_ACTIVITY
        from sayhi.runtime._robot import RobotEvent

        kinds = {"start": "user_speaking", "end": "user_silent"}
        return [RobotEvent(kinds[kind], VOICE_ACTIVITY) for kind, _ in self.voice.events(t)]

    def with_voice(self, row: np.ndarray | None, t: float) -> np.ndarray | None:
        """``row`` (a copy) with its ``audio`` part filled for loop time ``t`` (None: None).

        Call after :meth:`events` for the same ``t``: in step, the chunks up to
        ``t`` are done then.
        """
        if row is None:
            return None
        out = np.array(row, dtype=np.float32)
        out[AUDIO_SLICE] = self.voice.audio_part(t)
        return out

    def mask(self, t: float, robot_speaking: bool) -> None:
        self.voice.mask(t, robot_speaking)

    def close(self) -> None:
        self.voice.close()  # first: a reader waiting to hand a chunk on is let go
        self.reader.close()
