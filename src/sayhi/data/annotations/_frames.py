"""Segments to per-frame labels and back: pure computation, no I/O.

The rule
--------
Frames are taken at ``t = i / FPS`` (10 fps: 0.0, 0.1, 0.2, ... s). A frame
gets the label of the segment that contains its time, the start included and
the end excluded: ``start_s <= t < end_s``. Where segments overlap, the one
that starts later wins (ties: the later one in the file), as a new state coded
inside an old one usually means the old one's end was set late. Times are
compared at 1 µs resolution, so ``2000 ms`` and frame 20 (``20 / 10``) meet
exactly. A frame no segment covers is in a gap: it becomes ``wait`` or is
dropped (:class:`LabelOptions`). Zero-length segments (point events) cover no
frame.

Going back, each frame stands for ``[t, t + 1/FPS)``, and runs of equal labels
become one segment, so import -> frames -> segments -> import is lossless on
the frame grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from sayhi.data.annotations._model import (
    Annotation,
    LabelMap,
    LabelOptions,
    Problem,
    Segment,
)
from sayhi.errors import AnnotationError
from sayhi.schema import FPS

__all__ = [
    "FrameLabels",
    "map_segments",
    "find_problems",
    "frame_times",
    "trimmed_frame_times",
    "frame_labels",
    "label_frames",
    "labels_to_segments",
]

_US = 1_000_000  # time resolution of the comparisons: 1 µs


def _us(t) -> np.ndarray:
    return np.round(np.asarray(t, dtype=np.float64) * _US).astype(np.int64)


@dataclass(frozen=True)
class FrameLabels:
    """Per-frame labels of one annotation.

    Attributes
    ----------
    frames : ndarray of int64
        Frame indices (``i`` of ``t = i / FPS``, or the positions in the
        timestamps given); with ``gaps="drop"`` the uncovered ones are absent.
    timestamps : ndarray of float64, seconds
    labels : ndarray of str (object), one of ``LABELS`` each
    problems : tuple of Problem
        Everything reported, in time order within each kind.
    opener : str or None
        ``user``/``robot`` when the mapping's ``opener`` part says so.
    """

    frames: np.ndarray
    timestamps: np.ndarray
    labels: np.ndarray
    problems: tuple[Problem, ...]
    opener: str | None = None

    def __len__(self) -> int:
        return len(self.frames)


def _at(seg: Segment) -> str:
    return f" ({seg.where})" if seg.where else ""


def map_segments(
    annotation: Annotation, label_map: LabelMap
) -> tuple[list[Segment], list[Problem]]:
    """Translate tool labels to sayhi labels.

    Returns the mapped segments (file order) and one ``unmapped`` problem per
    segment whose label the mapping lacks; those segments are left out, so
    their time counts as a gap.
    """
    out, problems = [], []
    for seg in annotation.segments:
        ours = label_map.get(seg.label)
        if ours is None:
            problems.append(
                Problem(
                    "unmapped",
                    annotation.file,
                    seg.start_s,
                    seg.end_s,
                    f"label {seg.label.strip()!r}{_at(seg)} is not in the mapping; its time is"
                    " a gap (add it with --map LABEL=wait|speak|listen)",
                )
            )
        else:
            out.append(Segment(seg.start_s, seg.end_s, ours, seg.where))
    return out, problems


def _check_times(segments: list[Segment], file: str) -> None:
    for seg in segments:
        where = f"{file}" + (f" ({seg.where})" if seg.where else "")
        if not (math.isfinite(seg.start_s) and math.isfinite(seg.end_s)):
            raise AnnotationError(
                f"{where}: segment {seg.label!r} has no valid time ({seg.start_s}, {seg.end_s})"
            )
        if seg.start_s < 0:
            raise AnnotationError(
                f"{where}: segment {seg.label!r} starts at {seg.start_s:.3f} s, before the video"
                " starts (wrong offset?)"
            )
        if seg.end_s < seg.start_s:
            raise AnnotationError(
                f"{where}: segment {seg.label!r} ends ({seg.end_s:.3f} s) before it starts"
                f" ({seg.start_s:.3f} s)"
            )


def find_problems(
    segments: list[Segment], file: str, duration_s: float | None, frame_times_s: np.ndarray
) -> list[Problem]:
    """Overlaps, gaps (that leave a frame uncovered) and segments past the end.

    ``segments`` are mapped segments with valid times; ``frame_times_s`` are
    the frame times the labels are for (gaps without a frame in them change
    nothing and are not reported).
    """
    problems = []
    order = sorted(range(len(segments)), key=lambda k: (segments[k].start_s, k))
    reach, reach_k = -math.inf, None
    for k in order:
        seg = segments[k]
        if reach_k is not None and seg.start_s < reach and seg.end_s > seg.start_s:
            other = segments[reach_k]
            same = (
                "same label"
                if other.label == seg.label
                else (f"{other.label!r} and {seg.label!r}: the later-starting {seg.label!r} wins")
            )
            problems.append(
                Problem(
                    "overlap",
                    file,
                    seg.start_s,
                    min(seg.end_s, reach),
                    (f"segments {other.where} and {seg.where}" if seg.where else "segments")
                    + f" overlap ({same})",
                )
            )
        if seg.end_s > reach:
            reach, reach_k = seg.end_s, k
    if duration_s is not None:
        for seg in segments:
            if seg.end_s > duration_s + 1e-6:
                what = "starts after" if seg.start_s >= duration_s else "runs past"
                problems.append(
                    Problem(
                        "past_end",
                        file,
                        seg.start_s,
                        seg.end_s,
                        f"segment {seg.label!r}{_at(seg)} {what} the end of the video"
                        f" ({duration_s:.3f} s);"
                        " the part after it is ignored",
                    )
                )
    # gaps: the complement of the union of segments, within the frame span
    t = _us(frame_times_s)
    if len(t):
        end = _us(duration_s) if duration_s is not None else t[-1] + 1
        covered = sorted((_us(s.start_s), _us(s.end_s)) for s in segments if s.end_s > s.start_s)
        cursor = 0
        holes = []
        for s, e in covered:
            if s > cursor and cursor < end:
                holes.append((cursor, min(s, end)))
            cursor = max(cursor, e)
        if cursor < end:
            holes.append((cursor, end))
        for s, e in holes:
            lo, hi = np.searchsorted(t, [s, e], side="left")
            if hi > lo:
                problems.append(
                    Problem(
                        "gap",
                        file,
                        s / _US,
                        e / _US,
                        f"no segment covers {hi - lo} frame(s)",
                    )
                )
    return problems


def frame_times(n_frames: int) -> np.ndarray:
    """The times ``i / FPS`` of ``n_frames`` frames, in seconds."""
    return np.arange(n_frames, dtype=np.int64) / FPS


def trimmed_frame_times(
    annotation: Annotation, start_s: float | None, end_s: float | None
) -> np.ndarray:
    """The video times of the frames ``sayhi extract --start/--end`` keeps: ``start + i / FPS``.

    Without ``end_s``, up to the end of the annotation's last segment.
    """
    start = float(start_s or 0.0)
    end = end_s if end_s is not None else max((s.end_s for s in annotation.segments), default=start)
    n = max(0, _n_frames_until(end - start))
    # rounded to the µs grid the frame rule compares on
    return np.round(start + np.arange(n) / FPS, 6)


def _n_frames_until(t_s: float) -> int:
    # the frames i with i / FPS < t; rounding first keeps 0.30000000000000004 s at 3 frames
    return int(math.ceil(round(t_s * FPS, 6)))


def frame_labels(segments: list[Segment], timestamps: np.ndarray) -> np.ndarray:
    """Label each time by the segment containing it (see the module's rule).

    Parameters
    ----------
    segments : list of Segment
        Mapped segments, any order.
    timestamps : ndarray of shape (N,), increasing, seconds

    Returns
    -------
    ndarray of shape (N,), object: the label, or None where no segment covers.
    """
    t = _us(timestamps)
    out = np.full(len(t), None, dtype=object)
    order = sorted(range(len(segments)), key=lambda k: (segments[k].start_s, k))
    for k in order:
        seg = segments[k]
        lo, hi = np.searchsorted(t, [_us(seg.start_s), _us(seg.end_s)], side="left")
        out[lo:hi] = seg.label
    return out


def label_frames(
    annotation: Annotation,
    label_map: LabelMap,
    options: LabelOptions | None = None,
    *,
    timestamps: np.ndarray | None = None,
) -> FrameLabels:
    """Turn one annotation into per-frame sayhi labels, reporting what is wrong.

    Parameters
    ----------
    annotation : Annotation
    label_map : LabelMap
    options : LabelOptions, optional
        Gap policy and video duration.
    timestamps : ndarray, optional
        The times of the frames to label (an extracted video's
        ``timestamp_s``); by default ``i / FPS`` up to the duration, or to the
        end of the last segment when no duration is given. With timestamps
        and no duration, the duration is one frame past the last timestamp.

    Returns
    -------
    FrameLabels

    Raises
    ------
    AnnotationError
        If a time is not a number, negative, or ends before it starts, if
        no mapped segment falls within the video (times that do not fit it),
        or if the annotation was refused when read (``Annotation.refused``).
    """
    options = options or LabelOptions()
    file = annotation.file
    if annotation.refused:
        raise AnnotationError(annotation.refused)
    _check_times(list(annotation.segments), file)
    mapped, problems = map_segments(annotation, label_map)
    duration = options.duration_s
    if timestamps is not None:
        timestamps = np.asarray(timestamps, dtype=np.float64)
        if duration is None and len(timestamps):
            duration = float(timestamps[-1]) + 1.0 / FPS
    _refuse_unusable(annotation, mapped, problems, duration)
    if timestamps is None:
        # to the end of the last segment, mapped or not: unmapped time at the
        # end is a gap (labelled or dropped, and reported), not silently cut
        end = duration if duration is not None else max(s.end_s for s in annotation.segments)
        timestamps = frame_times(_n_frames_until(end))
    problems += find_problems(mapped, file, duration, timestamps)
    labels = frame_labels(mapped, timestamps)
    frames = np.arange(len(timestamps), dtype=np.int64)
    if options.gaps == "wait":
        labels[labels == None] = "wait"  # noqa: E711  (elementwise on an object array)
    else:
        keep = labels != None  # noqa: E711
        frames, timestamps, labels = frames[keep], timestamps[keep], labels[keep]
    opener = _opener(annotation, label_map, problems)
    problems = _in_report_order([*annotation.problems, *problems])
    return FrameLabels(frames, timestamps, labels, tuple(problems), opener)


def _refuse_unusable(
    annotation: Annotation, mapped: list, problems: list[Problem], duration: float | None
) -> None:
    """Raise AnnotationError for an annotation that labels nothing of the video."""
    file = annotation.file
    if duration is not None:
        inside = [s for s in mapped if s.start_s < duration]
        if mapped and not inside:
            first = min(s.start_s for s in mapped)
            raise AnnotationError(
                f"{file}: times do not fit the video: every segment starts at or after"
                f" {first:.3f} s, the video is {duration:.3f} s long (wrong file, or an offset"
                " is needed?)"
            )
    if not annotation.segments:
        raise AnnotationError(f"{file}: holds no segments (an empty tier, or only point events?)")
    if not mapped:
        raise AnnotationError(
            f"{file}: no segment with a mapped label"
            + (
                f" ({len(problems)} unmapped, e.g. {problems[0].message.split(' is ')[0]})"
                if problems
                else ""
            )
            + "; give a mapping with --map TOOL_LABEL=wait|speak|listen"
        )


def _in_report_order(problems: list[Problem]) -> list[Problem]:
    """Problems by kind (choices first), then by time."""
    kinds = ("choice", "point", "unmapped", "overlap", "gap", "past_end")
    problems.sort(
        key=lambda p: (
            kinds.index(p.kind) if p.kind in kinds else 99,
            -1 if p.start_s is None else p.start_s,
        )
    )
    return problems


def _opener(annotation: Annotation, label_map: LabelMap, problems: list[Problem]) -> str | None:
    found = {}
    for seg in annotation.segments:
        who = label_map.opener.get(seg.label.strip())
        if who is not None:
            found.setdefault(who, seg)
    if len(found) > 1:
        problems.append(
            Problem(
                "opener",
                annotation.file,
                None,
                None,
                f"segments say both {sorted(found)} opened; opener left unknown",
            )
        )
        return None
    return next(iter(found), None)


def _missing(x) -> bool:
    # None, NaN, pandas' NA and "" all mean "no label" in tables
    return x is None or x is pd.NA or (isinstance(x, float) and math.isnan(x)) or x == ""


def labels_to_segments(
    labels, timestamps: np.ndarray | None = None, *, fps: float = FPS
) -> list[Segment]:
    """Per-frame labels to segments: runs of one label, each frame ``1/fps`` long.

    Frames with no label (None, NA or ``""``) start no segment, and a jump in
    the timestamps (dropped frames) ends one.

    Parameters
    ----------
    labels : sequence of str or None
    timestamps : ndarray, optional; default ``i / fps``
    fps : float
    """
    labels = [None if _missing(x) else str(x) for x in labels]
    if timestamps is None:
        timestamps = np.arange(len(labels)) / fps
    t = _us(timestamps)
    step = int(round(_US / fps))
    out: list[Segment] = []
    run: tuple[int, int, str] | None = None  # (first frame, last frame, label)
    for k, lab in enumerate(labels):
        if run is not None and lab == run[2] and t[k] - t[run[1]] <= step + 1:
            run = (run[0], k, lab)
            continue
        if run is not None:
            out.append(Segment(float(t[run[0]] / _US), float((t[run[1]] + step) / _US), run[2]))
        run = None if lab is None else (k, k, lab)
    if run is not None:
        out.append(Segment(float(t[run[0]] / _US), float((t[run[1]] + step) / _US), run[2]))
    return out
