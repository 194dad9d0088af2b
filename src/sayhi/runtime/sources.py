"""Where frames come from, who is there, and their features: the input edge of the live loop.

Sources give :class:`Frame` objects on the loop's clock:

- :class:`CameraSource`: a camera through ``sayhi.features.CameraReader``
  (captured on its own thread; the loop always gets the newest frame, a
  frame it was too slow for is dropped, never queued);
- :class:`VideoSource`: a file, either as fast as possible (every frame of the
  10 fps grid, media time as the clock) or in real time (a thread plays the
  file at its own rate, the loop takes the newest frame);
- :class:`ReplaySource`: a dataset's feature rows, interaction after
  interaction with a gap of nobody in between, past the extractor.

Presence detectors (``detect(rgb, t) -> bool``): OpenCV's HOG people
detector (the offline default), MediaPipe's pose landmarker (second choice,
``auto`` uses it when HOG finds nobody: HOG's 64x128 window misses a person
close enough to fill the frame), and ultralytics YOLO (class person) with an
explicit weights file. :class:`Features` is the one adapter onto the feature
extractor, so a change of its API is met here only.
"""

from __future__ import annotations

import os
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sayhi.errors import ConfigError, VideoError
from sayhi.schema import FPS, N_FEATURES, PARTS

__all__ = [
    "PRESENCE_DETECTORS", "CameraSource", "Features", "Frame", "ReplaySource", "VideoSource",
    "open_presence",
]  # fmt: skip


@dataclass(frozen=True)
class Frame:
    """One frame: its time on the loop's clock, and an image or a feature row.

    ``row``/``detected`` are set by a replay (no image, the features are known);
    ``others``: the other cameras' newest frames (``sayhi.runtime._cameras.View``).
    """

    t: float
    rgb: np.ndarray | None = None
    row: np.ndarray | None = None
    detected: np.ndarray | None = None
    others: tuple = ()


class _Paced:
    """Play ``(t, payload)`` items at their own rate on a thread; :meth:`read` gives the newest."""

    def __init__(self, items, name: str):
        self._items = items
        self._cond = threading.Condition()
        self._newest: Frame | None = None
        self._served: Frame | None = None
        self._done = False
        self._error: Exception | None = None
        self._stop = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    def start(self) -> float:
        self._t0 = time.monotonic()
        self._thread.start()
        return self._t0

    def _run(self) -> None:
        try:
            for frame in self._items:
                if self._stop:
                    return
                delay = self._t0 + frame.t - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                with self._cond:
                    self._newest = frame
                    self._cond.notify_all()
        except Exception as exc:  # handed to the loop by read()
            self._error = exc
        finally:
            with self._cond:
                self._done = True
                self._cond.notify_all()

    def read(self, timeout_s: float) -> Frame | None:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while self._newest is self._served:
                if self._error is not None:
                    raise self._error
                if self._done:
                    return None
                left = deadline - time.monotonic()
                if left <= 0:
                    raise VideoError(f"no frame within {timeout_s} s")
                self._cond.wait(left)
            self._served = self._newest
            return self._newest

    def close(self) -> None:
        self._stop = True


class CameraSource:
    """A live camera (``--camera N``, or ``--camera rosbridge://HOST/TOPIC``); always real time.

    Raises
    ------
    VideoError
        If the camera cannot be opened, gives no frame in time, or stops.
    """

    realtime = True

    def __init__(self, index: int | str, *, timeout_s: float = 2.0):
        from sayhi.features.video import CameraReader

        self.name = f"camera {index}"
        self.timeout_s = timeout_s
        from sayhi.runtime._registry import CAMERAS

        if CAMERAS.find(str(index)) is not None:  # rosbridge://, or a kind of another package
            self._reader = CAMERAS.open(str(index), "--camera", timeout_s=timeout_s)
        else:
            self._reader = CameraReader(index)

    def start(self) -> None:
        self._t0 = time.monotonic()

    def read(self) -> Frame | None:
        t, rgb = self._reader.read(self.timeout_s)
        return Frame(max(t - self._t0, 0.0), rgb)

    def close(self) -> None:
        self._reader.close()


class _FileSource:
    """A recorded source: frames as fast as possible (``_it``), or paced at their own rate
    on a player thread (``_paced``, ``--realtime``)."""

    _paced: _Paced | None
    _it: object

    def start(self) -> None:
        if self._paced is not None:
            self._paced.start()

    def read(self) -> Frame | None:
        if self._paced is not None:
            return self._paced.read(timeout_s=5.0)
        return next(self._it, None)

    def close(self) -> None:
        if self._paced is not None:
            self._paced.close()


class VideoSource(_FileSource):
    """A video file (``--video FILE``), as fast as possible or in real time.

    Raises
    ------
    VideoError
        If the file cannot be opened or decoding stops early (truncated file).
    """

    def __init__(self, path: str | os.PathLike, *, realtime: bool = False):
        from sayhi.features.video import VideoReader

        self.name = str(path)
        self.realtime = realtime
        self._reader = VideoReader(path)
        self._paced = _Paced(self._frames(all_frames=True), "video") if realtime else None
        self._it = None if realtime else self._frames(all_frames=False)

    def _frames(self, all_frames: bool):
        from sayhi.features import FrameSampler

        t0 = None
        if all_frames:
            for _, t, rgb in self._reader:
                t0 = t if t0 is None else t0
                yield Frame(t - t0, rgb)
            return
        sampler = FrameSampler(FPS)
        for _, t, rgb in self._reader:
            for tick in sampler.push(t, rgb):
                yield Frame(tick.index / FPS, tick.payload)
        for tick in sampler.flush():
            yield Frame(tick.index / FPS, tick.payload)

    def close(self) -> None:
        super().close()
        self._reader.close()


class ReplaySource(_FileSource):
    """A dataset's feature rows at 10 fps (``--replay DATASET [--interaction ID | --split S]``).

    Interactions follow one another, each preceded by ``gap_s`` of nobody, so
    each becomes its own session. :attr:`spans` holds, per interaction, its id,
    the clock time of its first frame and its manifest row (known before the
    first frame: :meth:`locate`, :meth:`visitor_lines`).

    Raises
    ------
    DatasetError
        If the dataset is invalid or has no such interaction.
    """

    def __init__(self, dataset: str | os.PathLike, interaction_ids: list[str] | None = None,
                 *, split: str | None = None, realtime: bool = False,
                 gap_s: float = 4.0):  # fmt: skip
        from sayhi.data import open_dataset

        self.ds = open_dataset(dataset, require_labels=False)
        split = None if split == "all" else split  # as `sayhi evaluate --split all`
        self.ids = list(interaction_ids) if interaction_ids else self.ds.split_ids(split)
        if not self.ids:
            from sayhi.errors import DatasetError

            raise DatasetError(f"dataset '{dataset}' has no interactions in split {split!r}")
        for i in self.ids:
            if i not in self.ds.ids:
                from sayhi.errors import DatasetError

                raise DatasetError(f"dataset '{dataset}' has no interaction {i!r}")
        self.name = f"replay of {dataset}"
        self.realtime = realtime
        self.gap_s = gap_s
        self.spans = self._spans()
        self._paced = _Paced(self._frames(), "replay") if realtime else None
        self._it = None if realtime else self._frames()

    def _spans(self) -> list[tuple[str, float, dict]]:
        rows = self.ds.manifest.set_index("interaction_id")
        gap, k, spans = int(round(self.gap_s * FPS)), 0, []
        for interaction_id in self.ids:
            k += gap
            meta = {"interaction_id": interaction_id, **rows.loc[interaction_id].to_dict()}
            spans.append((interaction_id, k / FPS, meta))
            k += int(meta["n_frames"])
        return spans

    def locate(self, t: float) -> tuple[str, float] | None:
        """``(interaction_id, clock time of its first frame)`` of the interaction
        being replayed at clock time ``t`` (its gap before it included), or None."""
        found = None
        for interaction_id, start, _ in self.spans:
            if t >= start - self.gap_s - 1e-9:
                found = (interaction_id, start)
        return found

    def visitor_lines(self, text: str = "Hallo!") -> list:
        """The recorded visitors' first words as a console script: ``text`` at each
        user-opened interaction's ``utterance_s`` (clock time), what they did."""
        from sayhi.runtime._console import ScriptLine

        lines = []
        for _, start, meta in self.spans:
            at = meta.get("utterance_s")
            if meta.get("opener") == "user" and at is not None and np.isfinite(float(at)):
                lines.append(ScriptLine(round(start + float(at), 3), text))
        return lines

    def _frames(self):
        k = 0
        empty = np.zeros(N_FEATURES, dtype=np.float32)
        nobody = np.zeros(len(PARTS), dtype=bool)
        for interaction_id, start, _ in self.spans:
            while k < round(start * FPS):
                yield Frame(k / FPS, None, empty, nobody)
                k += 1
            inter = self.ds.interaction(interaction_id)
            for row, det in zip(inter.features, inter.detected, strict=True):
                yield Frame(k / FPS, None, row, np.asarray(det, dtype=bool))
                k += 1
        for _ in range(int(round(self.gap_s * FPS))):
            yield Frame(k / FPS, None, empty, nobody)
            k += 1


class Features:
    """Frame -> (feature row (N_FEATURES,), anybody detected): the adapter onto ``sayhi.features``.

    The extractor runs with ``ExtractorOptions(people="nearest")`` unless
    ``options`` says otherwise: only the row's person gets face and hands
    landmarked. The row follows the person of the previous frame while they
    are tracked (``process(..., follow=person_id)``), else the nearest one,
    so a second person walking past does not take the session's row over.
    The MediaPipe landmarkers (video mode: one extractor per stream) are
    created at once with ``open_now`` (so the first frame of a session does
    not wait for them), else on first use; :meth:`close` closes them.
    """

    def __init__(self, options=None, *, open_now: bool = False):
        self.options = options
        self._extractor = None
        self._follow = None
        if open_now:
            self._open()

    def _open(self) -> None:
        from sayhi.features import ExtractorOptions, FeatureExtractor

        self._extractor = FeatureExtractor(self.options or ExtractorOptions(people="nearest"))

    def __call__(self, frame: Frame) -> tuple[np.ndarray, bool]:
        if frame.row is not None:
            return frame.row, bool(np.asarray(frame.detected).any())
        if self._extractor is None:
            self._open()
        result = self._extractor.process(frame.rgb, frame.t, follow=self._follow)
        self._follow = result.person_id
        return result.features, result.any_detected

    def close(self) -> None:
        if self._extractor is not None:
            self._extractor.close()
            self._extractor = None
        self._follow = None


# ------------------------------------------------------------------ presence


class HogPresence:
    """OpenCV's HOG + linear SVM people detector (Dalal & Triggs), no model file needed."""

    name = "hog"

    def __init__(self, max_width: int = 480, min_score: float = 0.5):
        import cv2

        self._cv2 = cv2
        self.max_width, self.min_score = max_width, min_score
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())

    def __call__(self, rgb: np.ndarray, t: float) -> bool:
        img = rgb
        if img.shape[1] > self.max_width:
            s = self.max_width / img.shape[1]
            img = self._cv2.resize(img, None, fx=s, fy=s, interpolation=self._cv2.INTER_AREA)
        if min(img.shape[:2]) < 128:
            return False  # smaller than the detector's window
        rects, weights = self._hog.detectMultiScale(img, winStride=(8, 8), padding=(8, 8),
                                                    scale=1.05)  # fmt: skip
        return bool(len(rects) and np.max(weights) >= self.min_score)

    def close(self) -> None:
        pass


class MediaPipePresence:
    """MediaPipe's pose landmarker: someone is there when a pose is found (video mode)."""

    name = "mediapipe"

    def __init__(self):
        import mediapipe as mp
        from mediapipe.tasks.python import BaseOptions, vision

        from sayhi.features import find_model, native_logs_silenced

        self._mp, self._quiet = mp, native_logs_silenced
        path = find_model("pose").path
        with self._quiet():
            self._task = vision.PoseLandmarker.create_from_options(vision.PoseLandmarkerOptions(
                base_options=BaseOptions(model_asset_path=str(path)),
                running_mode=vision.RunningMode.VIDEO, num_poses=1))  # fmt: skip
        self._last_ms = -1
        self._first = True

    def __call__(self, rgb: np.ndarray, t: float) -> bool:
        ms = max(int(round(t * 1000)), self._last_ms + 1)
        self._last_ms = ms
        image = self._mp.Image(image_format=self._mp.ImageFormat.SRGB,
                               data=np.ascontiguousarray(rgb))  # fmt: skip
        if self._first:  # the graph starts on the first frame, logging to fd 2
            self._first = False
            with self._quiet():
                return bool(self._task.detect_for_video(image, ms).pose_landmarks)
        return bool(self._task.detect_for_video(image, ms).pose_landmarks)

    def close(self) -> None:
        with self._quiet():
            self._task.close()


class YoloPresence:
    """ultralytics YOLO, class 0 (person), from an explicit weights file (never downloaded).

    Raises
    ------
    ConfigError
        If ultralytics is not installed or the weights file does not exist.
    """

    name = "yolo"

    def __init__(self, weights: str | os.PathLike, min_confidence: float = 0.5):
        weights = Path(weights)
        if not weights.is_file():
            raise ConfigError(f"YOLO weights '{weights}' do not exist (sayhi never downloads "
                              "them: pass the path of a local .pt file)")  # fmt: skip
        try:
            from ultralytics import YOLO
        except ImportError as exc:
            raise ConfigError("--presence yolo needs the ultralytics package "
                              "(pip install ultralytics)") from exc  # fmt: skip
        self._model = YOLO(str(weights))
        self.min_confidence = min_confidence

    def __call__(self, rgb: np.ndarray, t: float) -> bool:
        result = self._model.predict(rgb, classes=[0], conf=self.min_confidence, verbose=False)
        return bool(len(result[0].boxes))

    def close(self) -> None:
        pass


class AutoPresence:
    """HOG first; MediaPipe pose when HOG finds nobody (close-ups, partial bodies)."""

    name = "auto"

    def __init__(self):
        self._hog = HogPresence()
        self._pose = MediaPipePresence()
        self.last = "hog"

    def __call__(self, rgb: np.ndarray, t: float) -> bool:
        self.last = "hog"
        if self._hog(rgb, t):
            return True
        self.last = "mediapipe"
        return self._pose(rgb, t)

    def close(self) -> None:
        self._pose.close()


PRESENCE_DETECTORS = ("auto", "hog", "mediapipe", "yolo")


def open_presence(kind: str = "auto", *, yolo_weights: str | None = None):
    """A presence detector by name (see :data:`PRESENCE_DETECTORS`).

    Raises
    ------
    ConfigError
        For an unknown name, or ``yolo`` without ``yolo_weights``.
    """
    if kind == "yolo":
        if not yolo_weights:
            raise ConfigError("--presence yolo needs --yolo-weights PATH (a local .pt file)")
        return YoloPresence(yolo_weights)
    makers = {"auto": AutoPresence, "hog": HogPresence, "mediapipe": MediaPipePresence}
    if kind not in makers:
        raise ConfigError(f"unknown presence detector {kind!r}; use one of {PRESENCE_DETECTORS}")
    return makers[kind]()
