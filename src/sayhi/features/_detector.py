"""People too small for the pose model: OpenCV's HOG people detector (no model file).

Dalal & Triggs' HOG + linear SVM, the default people detector OpenCV ships
(``cv2.HOGDescriptor_getDefaultPeopleDetector``; ``sayhi run --presence``
uses the same). Its window is 64x128 pixels: a walker 100 px tall in a
768x576 frame is found only on the frame upscaled (1.5 by default). It costs
far more than a pose frame (about 0.9 s a 768x576 frame at 1.5x on one core),
so the extractor runs it on a stride of frames (``detect_people_every``),
never on every frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sayhi.errors import ConfigError
from sayhi.features._people import Box, non_max_suppression

__all__ = ["DetectorOptions", "PersonDetector"]


@dataclass(frozen=True)
class DetectorOptions:
    """Settings of the HOG people detector.

    Parameters
    ----------
    upscale : float
        The frame is resized by this before detection (1.5: walkers about
        85 px tall reach the 128 px window).
    scale_step : float
        Step between the detector's pyramid levels (1.1: about 40 % faster
        than OpenCV's 1.05, one walker fewer on ``vtest.avi``).
    min_score : float
        Least SVM score of a box kept.
    overlap : float
        Boxes overlapping more than this (IoU) are one person.
    """

    upscale: float = 1.5
    scale_step: float = 1.1
    min_score: float = 0.5
    overlap: float = 0.3

    def __post_init__(self):
        if not self.upscale > 0:
            raise ConfigError(f"upscale must be positive, got {self.upscale!r}")
        if not self.scale_step > 1:
            raise ConfigError(f"scale_step must be above 1, got {self.scale_step!r}")


class PersonDetector:
    """Whole-body boxes of the people in a frame (normalised image coordinates)."""

    def __init__(self, options: DetectorOptions = DetectorOptions()):
        import cv2

        self.options = options
        self._cv2 = cv2
        self._hog = cv2.HOGDescriptor()
        self._hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())

    def detect(self, rgb: np.ndarray) -> list[tuple[Box, float]]:
        """(box, score) of each person found, best first, one box a person."""
        o, cv2 = self.options, self._cv2
        h, w = rgb.shape[:2]
        img = rgb
        if o.upscale != 1.0:
            img = cv2.resize(rgb, None, fx=o.upscale, fy=o.upscale, interpolation=cv2.INTER_LINEAR)
        if img.shape[0] < 128 or img.shape[1] < 64:
            return []  # smaller than the detector's window
        rects, weights = self._hog.detectMultiScale(
            img, winStride=(8, 8), padding=(8, 8), scale=o.scale_step
        )
        sx, sy = img.shape[1] / w, img.shape[0] / h
        found = [
            (Box(x / sx / w, y / sy / h, (x + bw) / sx / w, (y + bh) / sy / h), float(s))
            for (x, y, bw, bh), s in zip(rects, np.ravel(weights), strict=True)
            if s >= o.min_score
        ]
        return non_max_suppression(found, o.overlap)
