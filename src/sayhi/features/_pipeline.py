"""One video or rosbag → one interaction table: reader, 10 fps sampler, extractor, labels.

This is the glue between the I/O edge (:mod:`sayhi.features.video`) and the
pure parts (sampler, extractor rows, checks). Every person's row goes to a
temporary file as it is extracted (:class:`~sayhi.features._spool.RowSpool`):
memory stays flat in video length. The result streams the chosen person's
rows to :class:`sayhi.data.DatasetWriter` (:meth:`VideoExtraction.write`), or
gives them as :class:`sayhi.data.Interaction` objects for small videos.

Labels come in through one seam, a :data:`Labeler`: a function that gets the
video's path and the source time of every output frame and returns one label
per frame (``None`` where the annotation has none). The annotation importers
of :mod:`sayhi.data` plug in there.
"""

from __future__ import annotations

import time
from array import array
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sayhi.data import (
    MIN_FRAMES,
    DatasetWriter,
    Interaction,
    interaction_id_from_name,
    parse_source,
    source_of,
)
from sayhi.errors import AnnotationError, ConfigError, VideoError
from sayhi.features._extractor import FeatureExtractor, FrameFeatures
from sayhi.features._options import VideoOptions
from sayhi.features._people import choose_person, summarise_tracks
from sayhi.features._resample import FrameSampler
from sayhi.features._spool import RowSpool
from sayhi.features.video import open_recording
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
class VideoExtraction:
    """The result of one video.

    The rows themselves stay on disk (:class:`~sayhi.features._spool.RowSpool`)
    until they are streamed to a dataset (:meth:`write`) or read
    (:meth:`chunks`, :attr:`interactions`); call :meth:`close` (or let the
    object go) to remove them.

    Attributes
    ----------
    path : Path
    interaction_ids : tuple of str
        The tables to write: the chosen person's (``people="chosen"``) or one
        per person (``"all"``).
    labels : ndarray (N,), object
        One label (None where unlabelled) per output frame.
    meta : dict
        The manifest row of every interaction (source, extra fields).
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
    spool : RowSpool
    span : (int, int)
        The extracted frames kept (trimming): output frame 0 is ``span[0]``.
    notes : tuple of str
        What the file said that the user should know (a header with no frame rate).
    """

    path: Path
    interaction_ids: tuple
    labels: np.ndarray
    meta: dict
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
    spool: RowSpool
    span: tuple
    notes: tuple = ()

    @property
    def n_frames(self) -> int:
        return self.span[1] - self.span[0]

    def chunks(self, k: int = 0) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """Interaction ``k``'s (features, detected), a few hundred frames at a time."""
        return self.spool.chunks(self.person_ids[k], *self.span)

    def detected(self, k: int = 0) -> np.ndarray:
        """Interaction ``k``'s detection flags (N, len(PARTS)) (kept in memory: a bit each)."""
        return self.spool.detected_of(self.person_ids[k], *self.span)

    def write(self, writer: DatasetWriter, k: int = 0) -> None:
        """Stream interaction ``k`` to a dataset (labels required when all are there)."""
        require = all(v is not None for v in self.labels)
        done = 0
        with writer.table(self.interaction_ids[k], self.meta, require_labels=require) as table:
            for feats, det in self.chunks(k):
                n = len(feats)
                table.write(feats, self.labels[done : done + n], det,
                            np.arange(done, done + n) / FPS)  # fmt: skip
                done += n

    @property
    def interactions(self) -> tuple[Interaction, ...]:
        """Every interaction in memory (small videos, tests; :meth:`write` streams)."""
        out = []
        for k, iid in enumerate(self.interaction_ids):
            feats = np.concatenate([f for f, _ in self.chunks(k)])
            out.append(Interaction(
                interaction_id=iid, features=feats, labels=self.labels,
                timestamps=np.arange(self.n_frames) / FPS, meta=self.meta,
                detected=self.detected(k),
            ))  # fmt: skip
        return tuple(out)

    @property
    def interaction(self) -> Interaction:
        """The first interaction (the only one with ``people="chosen"``)."""
        return self.interactions[0]

    @property
    def detection_rates(self) -> dict[str, float]:
        """Fraction of output frames in which each part was found (first interaction)."""
        det = self.detected(0)
        return {part: float(det[:, j].mean()) for j, part in enumerate(PARTS)}

    def multi_person_frames(self) -> np.ndarray:
        """Indices of the output frames in which more than one person is tracked."""
        return np.flatnonzero(self.n_people > 1)

    def close(self) -> None:
        """Remove the rows from disk."""
        self.spool.close()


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
    run = _run_frames(path, options, on_progress)
    try:
        return _finish(path, run, options, interaction_id, labeler, meta, t_start)
    except BaseException:
        run.spool.close()
        raise


def _finish(path, run: _Run, options: VideoOptions, interaction_id, labeler, meta, t_start):
    """Labels, trimming, the people to write: the VideoExtraction of a finished run."""
    source_times = np.asarray(run.times, dtype=np.float64)
    labels = _labels(labeler, path, source_times)
    lo, hi = 0, len(source_times)
    if options.trim_to_labels:
        have = np.flatnonzero([v is not None for v in labels])
        if not len(have):
            raise AnnotationError(f"labels for '{path}' label no frame; nothing to trim to")
        lo, hi = int(have[0]), int(have[-1] + 1)
    if hi - lo < MIN_FRAMES:
        raise VideoError(
            f"video '{path}' gives {hi - lo} frame(s) at {FPS:g} fps; an interaction "
            f"needs at least {MIN_FRAMES} ({MIN_FRAMES / FPS:g} s)"
        )
    tracks, chosen = _people_of(run.spool, lo, hi, options)
    if options.require_person and not tracks:
        raise VideoError(f"video '{path}': no person detected in any of {hi - lo} frames")
    if not chosen:
        raise VideoError(
            f"video '{path}': nobody tracked in at least {options.choice.min_frames} frames"
            f" ({len(tracks)} people seen more briefly); no interaction per person to write"
        )
    offset = float(source_times[lo])
    # The source records where frame 0 sits in the video (a media fragment),
    # whenever that is not 0 s, so the renderer and reviewers can line them up.
    end = float(source_times[hi - 1]) if options.trim_to_labels else options.end_s
    row = {"source": source_of(path, offset, end)}
    row.update(meta or {})
    base = interaction_id or interaction_id_for(path)
    ids = [base] if options.people == "chosen" else [f"{base}-p{k + 1}" for k in range(len(chosen))]
    return VideoExtraction(
        path=path, interaction_ids=tuple(ids), labels=labels[lo:hi], meta=row,
        n_people=np.frombuffer(run.n_people, dtype=np.int32)[lo:hi].astype(np.int64),
        n_seen=np.frombuffer(run.n_seen, dtype=np.int32)[lo:hi].astype(np.int64),
        people=tuple(tracks), person_ids=tuple(chosen), offset_s=offset,
        source_fps=float(run.fps), n_source_frames=int(run.n_source),
        variable_rate=bool(run.variable), grayscale=bool(run.grayscale),
        elapsed_s=time.perf_counter() - t_start, ms_per_frame=run.timings.medians(),
        spool=run.spool, span=(lo, hi), notes=run.notes,
    )  # fmt: skip


class _Timings:
    """Milliseconds per stage of each processed frame, compactly (4 bytes a value)."""

    def __init__(self) -> None:
        self.n = 0
        self.stages: dict[str, array] = {}

    def add(self, ms: dict) -> None:
        for k in ms:
            self.stages.setdefault(k, array("f", bytes(4 * self.n)))
        for k, col in self.stages.items():
            col.append(float(ms.get(k, 0.0)))
        self.n += 1

    def medians(self) -> dict[str, float]:
        """Median per stage (0 where a stage did not run), and of the per-frame total."""
        if not self.n:
            return {}
        cols = {k: np.frombuffer(v, dtype=np.float32) for k, v in sorted(self.stages.items())}
        out = {k: float(np.median(v)) for k, v in cols.items()}
        out["total"] = float(np.median(np.sum(list(cols.values()), axis=0)))
        return out


@dataclass
class _Run:
    """What a pass over a video keeps: a few numbers per frame, the rows on disk."""

    spool: RowSpool = field(default_factory=RowSpool)
    times: array = field(default_factory=lambda: array("d"))
    n_people: array = field(default_factory=lambda: array("i"))
    n_seen: array = field(default_factory=lambda: array("i"))
    timings: _Timings = field(default_factory=_Timings)
    fps: float = 0.0
    n_source: int = 0
    variable: bool = False
    grayscale: bool = False
    notes: tuple = ()

    def add(self, ff: FrameFeatures, time_s: float) -> None:
        k = len(self.times)
        for p in ff.people:
            self.spool.add(k, p.person_id, p.features, p.detected, p.distance_m)
        self.times.append(time_s)
        self.n_people.append(ff.n_people)
        self.n_seen.append(ff.n_seen)


def _run_frames(path: Path, options: VideoOptions, on_progress) -> _Run:
    """Read, resample to 10 fps and extract: each output frame's rows into a spool."""
    sampler = FrameSampler(FPS, options.start_s, options.end_s)
    run = _Run()
    try:
        with open_recording(path, topic=options.topic, min_side_px=options.min_side_px) as video:
            _extract_all(video, sampler, options, run, on_progress)
            run.n_source, run.fps = video.n_read, video.info.fps
            run.variable, run.grayscale = video.variable_rate, video.grayscale
            note = getattr(video.info, "rate_note", "")
            run.notes = (note,) if note else ()
        if not len(run.times):
            raise VideoError(f"video '{path}' has no frames between the start and end times given")
        run.spool.seal()
    except BaseException:
        run.spool.close()
        raise
    return run


def _extract_all(video, sampler: FrameSampler, options: VideoOptions, run: _Run, on_progress):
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
                    run.timings.add(ff.timings_ms)
                run.add(ff, tick.time_s)
                if on_progress is not None:
                    done = len(run.times)
                    on_progress(done, max(expected, done))
            if sampler.done:
                break


def _people_of(spool: RowSpool, lo: int, hi: int, options: VideoOptions) -> tuple[list, list]:
    """Every tracked person's summary (frames [lo, hi)), and the ids of the people to write."""
    frame = np.frombuffer(spool.frame, dtype=np.int32)
    a, b = np.searchsorted(frame, [lo, hi])
    if a == b:  # nobody: one all-zero table (when allowed), or none per person
        return [], [None] if options.people == "chosen" else []
    idx = frame[a:b].astype(np.int64) - lo
    ids = np.frombuffer(spool.person, dtype=np.int32)[a:b].astype(np.int64)
    dist = np.frombuffer(spool.distance, dtype=np.float32)[a:b].astype(np.float64)
    tracks = summarise_tracks(idx, ids, dist, options.choice)
    if options.people == "chosen":
        real = [t for t in tracks if t.n_frames >= options.choice.min_frames] or tracks
        return tracks, [choose_person(real)]
    real = [t for t in tracks if t.n_frames >= options.choice.min_frames]
    return tracks, [t.person_id for t in sorted(real, key=lambda t: (t.first_frame, t.person_id))]
