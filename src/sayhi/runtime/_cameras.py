"""More cameras than one: the decision camera and the others (``--camera 0 --camera 1``).

The first camera (or ``--video``) is the *decision* camera: its frames go
through presence, the feature extractor and the policy as with one camera.
Each other camera is read on its own thread (:class:`OtherCamera`), which
also runs its own presence detector on the newest frame (at most at the
loop's rate), so the loop only picks up what is ready: one more camera adds
no decoding or detection to the 10 fps loop's frame. Each frame of another
camera carries its time on the loop's clock (a camera: the grab's monotonic
time less the loop's start; a file: its media time).

A camera that fails (cannot be read, stops) is noted once and left out; the
decision camera goes on. A file that ends is simply over.

:class:`MultiSource` is the loop's source: the decision source's frame with
the other cameras' newest :class:`View` attached (``Frame.others``).
"""

from __future__ import annotations

import dataclasses
import queue
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sayhi.schema import FPS

__all__ = ["MultiSource", "OtherCamera", "View"]


@dataclass(frozen=True)
class View:
    """One other camera's newest frame: its name, time on the loop's clock, image, presence."""

    name: str
    t: float
    rgb: np.ndarray
    present: bool


class OtherCamera:
    """A non-decision camera on its own thread (see the module docstring).

    Parameters
    ----------
    name : str
        How the operator's notices name it (``camera 1``, ``b.mp4``).
    frames : callable
        Called on the thread: an iterator of ``(t, rgb)`` with ``t`` on the
        loop's clock (it may block for the next frame; it raises to fail).
    presence : callable, optional
        ``(rgb, t) -> bool``, run on the thread; None: never present.
    paced : bool
        True for a camera or a file played in real time (the newest frame is
        kept); False for a file run as fast as possible: frames queue (a
        few) and :meth:`at` waits for the one of the loop's frame.
    notice : callable
    """

    def __init__(self, name: str, frames: Callable, *, presence=None, paced: bool = True,
                 notice: Callable[[str], None] = print):  # fmt: skip
        self.name, self.notice = name, notice
        self._frames, self._presence, self.paced = frames, presence, paced
        self._queue: queue.Queue = queue.Queue(maxsize=4)
        self._newest: View | None = None
        self._ahead: View | None = None  # a file's frame ahead of the loop
        self._done = threading.Event()
        self._stop = False
        self.failed: str | None = None
        self._said = False
        self._thread = threading.Thread(target=self._run, name=f"other-{name}", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def _run(self) -> None:
        last_detect = -np.inf
        present = False
        try:
            for t, rgb in self._frames():
                if self._stop:
                    return
                if self._presence is not None and (not self.paced or t - last_detect >= 1 / FPS):
                    present, last_detect = bool(self._presence(rgb, t)), t
                view = View(self.name, float(t), rgb, present)
                if self.paced:
                    self._newest = view
                else:
                    self._put(view)
        except Exception as exc:  # noted by the loop's side; the decision camera goes on
            self.failed = f"{type(exc).__name__}: {exc}"
        finally:
            self._done.set()

    def _put(self, view: View) -> None:
        while not self._stop:
            try:
                self._queue.put(view, timeout=0.2)
                return
            except queue.Full:
                continue

    def at(self, t: float, timeout_s: float = 5.0) -> View | None:
        """The newest frame at loop time ``t`` (None: none yet, ended, or failed).

        Paced: whatever is newest now (never waits). As fast as possible: the
        frames up to ``t`` are taken from the queue (waiting for them).
        """
        if self.paced:
            self._say_failure()
            return None if self.failed else self._newest
        deadline = time.monotonic() + timeout_s
        while self._newest is None or self._newest.t < t - 1e-6:
            view, self._ahead = self._ahead, None
            if view is None:
                try:
                    view = self._queue.get(timeout=0.05)
                except queue.Empty:
                    if self._done.is_set() or time.monotonic() > deadline:
                        break
                    continue
            if view.t > t + 1e-6:  # ahead of the loop: served at a later frame
                self._ahead = view
                break
            self._newest = view
        if self.failed and (self._newest is None or self._newest.t < t - 1e-6):
            self._say_failure()  # its frames before the failure were served
            return None
        return self._newest

    def _say_failure(self) -> None:
        if self.failed and not self._said:
            self._said = True
            self.notice(f"{self.name} failed ({self.failed}); left out, the decision camera "
                        "goes on")  # fmt: skip

    def close(self) -> None:
        self._stop = True
        self._thread.join(timeout=2.0)
        if self._presence is not None and hasattr(self._presence, "close"):
            self._presence.close()


class MultiSource:
    """The decision source plus other cameras: its frames carry ``others`` (tuple of View)."""

    def __init__(self, decision, others: list[OtherCamera]):
        self.decision, self.others = decision, list(others)
        self.realtime = decision.realtime
        self.name = " + ".join([decision.name, *(o.name for o in self.others)])
        self.locate = getattr(decision, "locate", None)

    def start(self) -> None:
        self.decision.start()
        for other in self.others:
            other.start()

    def read(self):
        frame = self.decision.read()
        if frame is None:
            return None
        views = tuple(v for v in (o.at(frame.t) for o in self.others) if v is not None)
        return dataclasses.replace(frame, others=views)

    def close(self) -> None:
        for closer in (self.decision.close, *(o.close for o in self.others)):
            try:
                closer()
            except Exception:  # one camera's close must not keep the others open
                pass


def camera_frames(index: int | str, clock_t0: Callable[[], float], timeout_s: float = 2.0):
    """``frames`` for :class:`OtherCamera`: a live camera, stamped on the loop's clock."""
    from sayhi.features.video import CameraReader

    def frames():
        reader = CameraReader(index)
        try:
            while True:
                t, rgb = reader.read(timeout_s)
                yield max(t - clock_t0(), 0.0), rgb
        finally:
            reader.close()

    return frames


def video_frames(path, *, realtime: bool):
    """``frames`` for :class:`OtherCamera`: a file, at its own rate or on the 10 fps grid.

    In real time a frame more than a tenth of a second late is skipped (decoded, not
    handed on): the file keeps to the clock as a camera does, however slow its detector.
    """
    from sayhi.runtime.sources import VideoSource

    def frames():
        source = VideoSource(path, realtime=False)
        try:
            it = source._frames(all_frames=realtime)
            t_start = time.monotonic()
            for frame in it:
                if realtime:
                    delay = t_start + frame.t - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)
                    elif delay < -1.0 / FPS:
                        continue  # behind (a slow detector): on to the frame of now, as a camera
                yield frame.t, frame.rgb
        finally:
            source.close()

    return frames
