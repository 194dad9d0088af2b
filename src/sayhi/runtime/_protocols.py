"""What the live loop needs of a frame source, a camera and a presence detector.

:class:`~sayhi.runtime.Robot` (in ``_robot``) is the fourth such face. A new
kind only has to have these methods; it need not subclass anything.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol, runtime_checkable

if TYPE_CHECKING:
    import numpy as np

    from sayhi.runtime.sources import Frame

__all__ = ["FrameReader", "Presence", "Source"]


@runtime_checkable
class Source(Protocol):
    """Frames for the loop (:class:`~sayhi.runtime.sources.CameraSource`, ``VideoSource``,
    ``ReplaySource``).

    ``realtime``: frames come at their own pace (a camera) and the loop
    waits for them; otherwise the loop reads as fast as it can on a media
    clock. ``name`` is shown in notices.
    """

    realtime: bool
    name: str

    def start(self) -> None: ...

    def read(self) -> Frame | None:
        """The next frame; ``None`` at the end of a file."""

    def close(self) -> None: ...


@runtime_checkable
class FrameReader(Protocol):
    """A live camera of some URL scheme (``sayhi.cameras``), wrapped by ``CameraSource``.

    Opened as ``open_url(url, timeout_s=...)``; :meth:`read` raises
    :class:`~sayhi.errors.VideoError` when no new frame comes in time.
    """

    def read(self, timeout_s: float) -> tuple[float, np.ndarray]:
        """``(time.monotonic() of the frame, RGB image)``, the newest not yet served."""

    def close(self) -> None: ...


@runtime_checkable
class Presence(Protocol):
    """Is somebody in the image? (``open_presence``: hog, mediapipe, yolo, auto)."""

    def __call__(self, rgb: np.ndarray, t: float) -> bool: ...
