"""One video or rosbag → one interaction table: reader, 10 fps sampler, extractor, labels.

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
from sayhi.features._extractor import ExtractorOptions, FeatureExtractor, FrameFeatures
from sayhi.features._people import PeopleOptions, choose_person, summarise_tracks
from sayhi.features._resample import FrameSampler
from sayhi.features.video import MIN_SIDE_PX, open_recording
from sayhi.schema import FPS, LABELS, N_FEATURES, PARTS

__all__ = [
    "Labeler",
    "VideoOptions",
    "VideoExtraction",
    "extract_video",
    "source_of",
    "parse_source",
    "interaction_id_for",
]

#: Which people of a video become interactions.
VIDEO_PEOPLE = ("chosen", "all")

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
    people : {"chosen", "all"}
        ``"chosen"``: one interaction, the person the paper means
        (:func:`sayhi.features.choose_person`: longest in the interaction
        area, then closest), id ``<video>``. ``"all"``: one interaction per
        tracked person seen in at least ``choice.min_frames`` frames, ids
        ``<video>-p1``, ``-p2``, ... in order of first appearance.
    choice : PeopleOptions
        The interaction area and the least frames of a person.
    topic : str, optional
        For a rosbag: the camera topic (default: the bag's only image topic);
        not used for videos.
    """

    extractor: ExtractorOptions = field(default_factory=ExtractorOptions)
    start_s: float | None = None
    end_s: float | None = None
    trim_to_labels: bool = False
    min_side_px: int = MIN_SIDE_PX
    require_person: bool = True
    people: str = "chosen"
    choice: PeopleOptions = field(default_factory=PeopleOptions)
    topic: str | None = None

    def __post_init__(self):
        if self.people not in VIDEO_PEOPLE:
            raise ConfigError(f"people must be one of {list(VIDEO_PEOPLE)}, got {self.people!r}")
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
    interactions : tuple of Interaction
        The tables to write: the chosen person's (``people="chosen"``) or one
        per person (``"all"``); features, labels (None where unlabelled),
        timestamps from 0 at 10 fps, detection flags, manifest row.
    n_people : ndarray (N,), int
        People tracked in each output frame.
    n_seen : ndarray (N,), int
        People seen in each output frame by any detector (pose, faces on
        tiles, the person detector; ``FrameFeatures.n_seen``): what
        ``--check``'s single_user counts.
    people : tuple of TrackSummary
        Every tracked person of the video (frames seen, in the area, closest).
    person_ids : tuple of int
        The tracked person of each interaction (same order).
    offset_s : float
        Source time of output frame 0 (trimming moves it).
    source_fps : float
    n_source_frames : int
    variable_rate : bool
    grayscale : bool
    elapsed_s : float
    ms_per_frame : dict
        Median milliseconds per processed frame, per stage and ``"total"``.
    """

    path: Path
    interactions: tuple
    n_people: np.ndarray
    n_seen: np.ndarray
    people: tuple
    person_ids: tuple
    offset_s: float
    source_fps: float
    n_source_frames: int
    variable_rate: bool
    grayscale: bool
    elapsed_s: float
    ms_per_frame: dict

    @property
    def interaction(self) -> Interaction:
        """The first interaction (the only one with ``people="chosen"``)."""
        return self.interactions[0]

    @property
    def n_frames(self) -> int:
        return len(self.interaction)

    @property
    def detection_rates(self) -> dict[str, float]:
        """Fraction of output frames in which each part was found (first interaction)."""
        det = self.interaction.detected
        return {part: float(det[:, j].mean()) for j, part in enumerate(PARTS)}

    def multi_person_frames(self) -> np.ndarray:
        """Indices of the output frames in which more than one person is tracked."""
        return np.flatnonzero(self.n_people > 1)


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
    frames, info = _run_frames(path, options, on_progress)
    n_people = np.array([ff.n_people for ff in frames], dtype=np.int64)
    n_seen = np.array([ff.n_seen for ff in frames], dtype=np.int64)
    source_times = np.asarray(info["times"], dtype=np.float64)
    labels = _labels(labeler, path, source_times)
    keep = slice(0, len(frames))
    if options.trim_to_labels:
        have = np.flatnonzero([v is not None for v in labels])
        if not len(have):
            raise AnnotationError(f"labels for '{path}' label no frame; nothing to trim to")
        keep = slice(have[0], have[-1] + 1)
    frames, n_people, n_seen = frames[keep], n_people[keep], n_seen[keep]
    source_times, labels = source_times[keep], labels[keep]
    if len(frames) < MIN_FRAMES:
        raise VideoError(
            f"video '{path}' gives {len(frames)} frame(s) at {FPS:g} fps; an interaction "
            f"needs at least {MIN_FRAMES} ({MIN_FRAMES / FPS:g} s)"
        )
    tracks, chosen = _people_of(frames, options)
    if options.require_person and not tracks:
        raise VideoError(f"video '{path}': no person detected in any of {len(frames)} frames")
    if not chosen:
        raise VideoError(
            f"video '{path}': nobody tracked in at least {options.choice.min_frames} frames"
            f" ({len(tracks)} people seen more briefly); no interaction per person to write"
        )

    offset = float(source_times[0])
    # The source records where frame 0 sits in the video (a media fragment),
    # whenever that is not 0 s, so the renderer and reviewers can line them up.
    end = float(source_times[-1]) if options.trim_to_labels else options.end_s
    row = {"source": source_of(path, offset, end)}
    row.update(meta or {})
    base = interaction_id or interaction_id_for(path)
    ids = [base] if options.people == "chosen" else [f"{base}-p{k + 1}" for k in range(len(chosen))]
    interactions = tuple(
        Interaction(
            interaction_id=iid,
            features=feats,
            labels=labels,
            timestamps=np.arange(len(frames)) / FPS,
            meta=row,
            detected=det,
        )
        for iid, (feats, det) in zip(
            ids, (_person_table(frames, pid) for pid in chosen), strict=True
        )  # fmt: skip
    )
    timings = info["timings"]
    keys = sorted({k for t in timings for k in t})
    ms = {k: float(np.median([t.get(k, 0.0) for t in timings])) for k in keys}
    if ms:
        ms["total"] = float(np.median([sum(t.values()) for t in timings]))
    return VideoExtraction(
        path=path,
        interactions=interactions,
        n_people=n_people,
        n_seen=n_seen,
        people=tuple(tracks),
        person_ids=tuple(chosen),
        offset_s=offset,
        source_fps=float(info["fps"]),
        n_source_frames=int(info["n_source"]),
        variable_rate=bool(info["variable"]),
        grayscale=bool(info["grayscale"]),
        elapsed_s=time.perf_counter() - t_start,
        ms_per_frame=ms,
    )


def _run_frames(path: Path, options: VideoOptions, on_progress) -> tuple[list, dict]:
    """Read, resample to 10 fps and extract: one FrameFeatures per output frame."""
    sampler = FrameSampler(FPS, options.start_s, options.end_s)
    frames, times, timings = [], [], []
    with open_recording(path, topic=options.topic, min_side_px=options.min_side_px) as video:
        duration = video.info.duration_s
        expected = 0
        if np.isfinite(duration):
            lo = options.start_s or 0.0
            hi = min(duration, options.end_s) if options.end_s is not None else duration
            expected = max(1, int((hi - lo) * FPS))
        with FeatureExtractor(options.extractor, mode="video") as extractor:
            cached: tuple[int, FrameFeatures] | None = None
            for _, t, rgb in video:
                for tick in sampler.push(t, rgb):
                    if cached is not None and cached[0] == tick.source_index:
                        ff = cached[1]  # a slow source: reuse the frame's features
                    else:
                        ff = extractor.process(tick.payload, tick.source_time_s)
                        cached = (tick.source_index, ff)
                        timings.append(ff.timings_ms)
                    frames.append(ff)
                    times.append(tick.time_s)
                    if on_progress is not None:
                        on_progress(len(frames), max(expected, len(frames)))
                if sampler.done:
                    break
        info = dict(
            times=times, timings=timings, n_source=video.n_read, fps=video.info.fps,
            variable=video.variable_rate, grayscale=video.grayscale,
        )  # fmt: skip
    if not frames:
        raise VideoError(f"video '{path}' has no frames between the start and end times given")
    return frames, info


def _people_of(frames: list, options: VideoOptions) -> tuple[list, list]:
    """Every tracked person's summary, and the ids of the people to write."""
    obs = [(i, p.person_id, p.distance_m) for i, ff in enumerate(frames) for p in ff.people]
    if not obs:  # nobody: one all-zero table (when allowed), or none per person
        return [], [None] if options.people == "chosen" else []
    idx, ids, dist = (np.array(c) for c in zip(*obs, strict=True))
    tracks = summarise_tracks(idx, ids, dist, options.choice)
    if options.people == "chosen":
        real = [t for t in tracks if t.n_frames >= options.choice.min_frames] or tracks
        return tracks, [choose_person(real)]
    real = [t for t in tracks if t.n_frames >= options.choice.min_frames]
    return tracks, [t.person_id for t in sorted(real, key=lambda t: (t.first_frame, t.person_id))]


def _person_table(frames: list, person_id: int | None) -> tuple[np.ndarray, np.ndarray]:
    """One person's rows over the video: zeros and no flags where they are not seen."""
    feats = np.zeros((len(frames), N_FEATURES), dtype=np.float32)
    det = np.zeros((len(frames), len(PARTS)), dtype=bool)
    for i, ff in enumerate(frames):
        p = ff.person(person_id)
        if p is not None:
            feats[i], det[i] = p.features, p.detected
    return feats, det
