"""One video → one interaction table: reader, 10 fps sampler, extractor, labels.

This is the glue between the I/O edge (:mod:`sayhi.features.video`) and the
pure parts (sampler, extractor rows, checks). Its output is exactly a
:class:`sayhi.data.Interaction`, written as is by :class:`sayhi.data.DatasetWriter`.

Labels come in through one seam, a :data:`Labeler`: a function that gets the
video's path and the source time of every output frame and returns one label
per frame (``None`` where the annotation has none). The annotation importers
of :mod:`sayhi.data` plug in there.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sayhi.data import MIN_FRAMES, Interaction, interaction_id_from_name, parse_source, source_of
from sayhi.errors import AnnotationError, ConfigError, VideoError
from sayhi.features._extractor import LANDMARKERS, ExtractorOptions, FeatureExtractor
from sayhi.features._resample import FrameSampler
from sayhi.features.video import MIN_SIDE_PX, VideoReader
from sayhi.schema import FPS, LABELS, PARTS

__all__ = [
    "Labeler",
    "VideoOptions",
    "VideoExtraction",
    "extract_video",
    "source_of",
    "parse_source",
    "interaction_id_for",
]

#: ``labeler(video_path, source_times_s) -> one label (or None) per output frame``.
Labeler = Callable[[Path, np.ndarray], Sequence[str | None]]


@dataclass(frozen=True)
class VideoOptions:
    """How one video becomes an interaction.

    Parameters
    ----------
    extractor : ExtractorOptions
    start_s, end_s : float, optional
        Trim: only source times in ``[start_s, end_s]`` are kept.
    trim_to_labels : bool
        Trim to the first..last labelled frame (needs a labeler).
    min_side_px : int
        Smaller videos are refused.
    require_person : bool
        A video in which nobody is ever detected is an error (not an all-zero table).
    """

    extractor: ExtractorOptions = field(default_factory=ExtractorOptions)
    start_s: float | None = None
    end_s: float | None = None
    trim_to_labels: bool = False
    min_side_px: int = MIN_SIDE_PX
    require_person: bool = True

    def __post_init__(self):
        if self.start_s is not None and self.start_s < 0:
            raise ConfigError(f"start must be ≥ 0 s, got {self.start_s}")
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise ConfigError(f"end ({self.end_s} s) must come after start ({self.start_s} s)")


@dataclass(frozen=True)
class VideoExtraction:
    """The result of one video.

    Attributes
    ----------
    path : Path
    interaction : Interaction
        The table to write: features, labels (None where unlabelled),
        timestamps from 0 at 10 fps, detection flags, manifest row.
    n_people : ndarray (N,), int
    offset_s : float
        Source time of output frame 0 (trimming moves it).
    source_fps : float
    n_source_frames : int
    variable_rate : bool
    grayscale : bool
    elapsed_s : float
    ms_per_frame : dict
        Median milliseconds per processed frame, per landmarker and ``"total"``.
    """

    path: Path
    interaction: Interaction
    n_people: np.ndarray
    offset_s: float
    source_fps: float
    n_source_frames: int
    variable_rate: bool
    grayscale: bool
    elapsed_s: float
    ms_per_frame: dict

    @property
    def n_frames(self) -> int:
        return len(self.interaction)

    @property
    def detection_rates(self) -> dict[str, float]:
        """Fraction of output frames in which each part was found."""
        det = self.interaction.detected
        return {part: float(det[:, j].mean()) for j, part in enumerate(PARTS)}


def interaction_id_for(path: Path) -> str:
    """A valid interaction id from a video's file name (its stem; see
    :func:`sayhi.data.interaction_id_from_name`)."""
    return interaction_id_from_name(Path(path).stem)


def _labels(labeler: Labeler | None, path: Path, times: np.ndarray) -> np.ndarray:
    if labeler is None:
        return np.full(len(times), None, dtype=object)
    out = list(labeler(path, times))
    if len(out) != len(times):
        raise AnnotationError(
            f"labels for '{path}': the labeler gave {len(out)} labels for {len(times)} frames"
        )
    cleaned = np.array([None if (v is None or v == "") else str(v) for v in out], dtype=object)
    unknown = sorted({v for v in cleaned if v is not None} - set(LABELS))
    if unknown:
        raise AnnotationError(
            f"labels for '{path}': unknown label(s) {unknown}, expected {list(LABELS)}"
        )
    return cleaned


def extract_video(
    path,
    options: VideoOptions = VideoOptions(),
    *,
    interaction_id: str | None = None,
    labeler: Labeler | None = None,
    meta: dict | None = None,
    on_progress: Callable[[int, int], None] | None = None,
) -> VideoExtraction:
    """Extract one video into an interaction at 10 fps.

    Parameters
    ----------
    path : path-like
    options : VideoOptions
    interaction_id : str, optional
        Default: from the file name.
    labeler : Labeler, optional
        Per-frame labels; without it every label is None (unlabelled).
    meta : dict, optional
        Extra manifest fields (split, gender, opener, utterance_s).
    on_progress : callable, optional
        Called as ``on_progress(frames_done, frames_expected)``.

    Raises
    ------
    VideoError
        Bad file (see :mod:`sayhi.features.video`), fewer than ``MIN_FRAMES``
        frames, or nobody detected (with ``require_person``).
    ConfigError
        Missing or unloadable model file.
    AnnotationError
        The labeler's labels do not fit.
    """
    path = Path(path)
    if options.trim_to_labels and labeler is None:
        raise ConfigError("trim_to_labels needs labels (a labeler)")
    t_start = time.perf_counter()
    sampler = FrameSampler(FPS, options.start_s, options.end_s)
    rows, flags, people, times, timings = [], [], [], [], []
    with VideoReader(path, min_side_px=options.min_side_px) as video:
        duration = video.info.duration_s
        if np.isfinite(duration):
            lo = options.start_s or 0.0
            hi = min(duration, options.end_s) if options.end_s is not None else duration
            expected = max(1, int((hi - lo) * FPS))
        else:
            expected = 0
        with FeatureExtractor(options.extractor, mode="video") as extractor:
            cached: tuple[int, object] | None = None
            for _, t, rgb in video:
                for tick in sampler.push(t, rgb):
                    if cached is not None and cached[0] == tick.source_index:
                        ff = cached[1]  # a slow source: reuse the frame's features
                    else:
                        ff = extractor.process(tick.payload, tick.source_time_s)
                        cached = (tick.source_index, ff)
                        timings.append(ff.timings_ms)
                    rows.append(ff.features)
                    flags.append(ff.detected)
                    people.append(ff.n_people)
                    times.append(tick.time_s)
                    if on_progress is not None:
                        on_progress(len(rows), max(expected, len(rows)))
                if sampler.done:
                    break
        n_source, source_fps = video.n_read, video.info.fps
        variable, grayscale = video.variable_rate, video.grayscale

    if not rows:
        raise VideoError(f"video '{path}' has no frames between the start and end times given")
    features = np.stack(rows).astype(np.float32)
    detected = np.stack(flags)
    n_people = np.asarray(people, dtype=np.int64)
    source_times = np.asarray(times, dtype=np.float64)
    labels = _labels(labeler, path, source_times)
    if options.trim_to_labels:
        have = np.flatnonzero([v is not None for v in labels])
        if not len(have):
            raise AnnotationError(f"labels for '{path}' label no frame; nothing to trim to")
        keep = slice(have[0], have[-1] + 1)
        features, detected, n_people = features[keep], detected[keep], n_people[keep]
        source_times, labels = source_times[keep], labels[keep]
    if len(features) < MIN_FRAMES:
        raise VideoError(
            f"video '{path}' gives {len(features)} frame(s) at {FPS:g} fps; an interaction "
            f"needs at least {MIN_FRAMES} ({MIN_FRAMES / FPS:g} s)"
        )
    if options.require_person and not detected.any():
        raise VideoError(f"video '{path}': no person detected in any of {len(features)} frames")

    offset = float(source_times[0])
    # The source records where frame 0 sits in the video (a media fragment),
    # whenever that is not 0 s, so the renderer and reviewers can line them up.
    end = float(source_times[-1]) if options.trim_to_labels else options.end_s
    source = source_of(path, offset, end)
    row = {"source": source}
    row.update(meta or {})
    interaction = Interaction(
        interaction_id=interaction_id or interaction_id_for(path),
        features=features,
        labels=labels,
        timestamps=np.arange(len(features)) / FPS,
        meta=row,
        detected=detected,
    )
    ms = {k: float(np.median([t[k] for t in timings])) for k in LANDMARKERS} if timings else {}
    if ms:
        ms["total"] = float(np.median([sum(t.values()) for t in timings]))
    return VideoExtraction(
        path=path,
        interaction=interaction,
        n_people=n_people,
        offset_s=offset,
        source_fps=float(source_fps),
        n_source_frames=int(n_source),
        variable_rate=bool(variable),
        grayscale=bool(grayscale),
        elapsed_s=time.perf_counter() - t_start,
        ms_per_frame=ms,
    )
