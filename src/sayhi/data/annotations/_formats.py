"""What each tool's export means, as pure functions on already-parsed data.

``io`` opens the files (pympi for ``.eaf``, ``json``, pandas for tables) and
hands the parsed objects here; these functions only interpret them.
"""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Mapping
from dataclasses import replace
from pathlib import PurePosixPath

import pandas as pd

from sayhi.data.annotations._model import Annotation, Problem, ReadOptions, Segment
from sayhi.errors import AnnotationError

__all__ = [
    "elan_annotations",
    "labelstudio_annotations",
    "boris_annotations",
    "csv_annotations",
    "media_stem",
    "select_media",
]

_VIDEO_SUFFIXES = (".mp4", ".mov", ".avi", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv")
# Label Studio renames uploaded files to "<8 hex>-<original name>"
_LS_UPLOAD_PREFIX = re.compile(r"^[0-9a-f]{8}-")


def media_stem(name: str) -> str:
    """The stem of a media file named by a path or URL (``file:///a/b.mp4`` -> ``b``)."""
    if not name:
        return ""
    base = PurePosixPath(str(name).replace("\\", "/")).name
    return base.rsplit(".", 1)[0] if "." in base else base


def select_media(annotations: list[Annotation], options: ReadOptions, file: str):
    """Keep the annotations of ``options.media`` (by name or stem) if given."""
    if options.media is None:
        return annotations
    want = {options.media, media_stem(options.media)}
    kept = [a for a in annotations if a.media in want or media_stem(a.media) in want]
    if not kept:
        names = sorted({a.media for a in annotations})
        raise AnnotationError(f"{file}: no media file {options.media!r}; it has {names}")
    return kept


def _shift(segments, offset_s: float):
    if not offset_s:
        return tuple(segments)
    return tuple(
        Segment(s.start_s - offset_s, s.end_s - offset_s, s.label, s.where) for s in segments
    )


# ELAN ---------------------------------------------------------------------------------


def _interpolated_slots(eaf, aligned: Mapping, tier: str, file: str) -> dict[str, float]:
    """Times (ms) of a tier's time slots, unaligned ones placed as ELAN shows them.

    ELAN leaves the inner boundaries of a time subdivision without a time
    value and draws them evenly spaced between the aligned slots around them;
    we do the same, in the tier's own slot order (the document's TIME_ORDER).
    """
    position = {ts: k for k, ts in enumerate(eaf.timeslots)}
    slots = sorted({ts for a in aligned.values() for ts in a[:2]}, key=lambda s: position[s])
    values = [eaf.timeslots[s] for s in slots]
    known = [k for k, v in enumerate(values) if v is not None]
    if not known:
        raise AnnotationError(f"{file}: tier {tier!r} has no time-aligned slot at all")
    times = {}
    for k, ts in enumerate(slots):
        if values[k] is not None:
            times[ts] = float(values[k])
            continue
        at = bisect.bisect_left(known, k)  # known[at - 1] < k < known[at]
        if at == 0 or at == len(known):
            raise AnnotationError(
                f"{file}: tier {tier!r}: time slot {ts!r} has no time value and no aligned"
                " slot on both sides to place it between"
            )
        a, b = known[at - 1], known[at]
        times[ts] = values[a] + (values[b] - values[a]) * (k - a) / (b - a)
    return times


def elan_annotations(eaf, file: str, options: ReadOptions) -> list[Annotation]:
    """Segments of one tier of a parsed ELAN document (``pympi.Elan.Eaf``).

    Time-aligned annotations take their slots' times (unaligned slots
    interpolated); reference annotations (symbolic subdivision/association
    tiers) take the span of the annotation they refer to, recursively. Times
    are milliseconds in the file, seconds here.
    """
    names = list(eaf.get_tier_names())
    tier = options.tier
    if tier is None:
        if len(names) != 1:
            raise AnnotationError(f"{file}: has {len(names)} tiers {names}; choose one with --tier")
        tier = names[0]
    if tier not in eaf.tiers:
        raise AnnotationError(f"{file}: no tier {tier!r}; its tiers are {names}")

    spans: dict[str, tuple[float, float]] = {}
    cache: dict[str, dict[str, float]] = {}

    def aligned_span(tier_id: str, aid: str) -> tuple[float, float]:
        if tier_id not in cache:
            cache[tier_id] = _interpolated_slots(eaf, eaf.tiers[tier_id][0], tier_id, file)
        ts1, ts2 = eaf.tiers[tier_id][0][aid][:2]
        return cache[tier_id][ts1], cache[tier_id][ts2]

    owner = {aid: t for t, data in eaf.tiers.items() for aid in (*data[0], *data[1])}

    def span(aid: str, depth: int = 0) -> tuple[float, float]:
        if aid in spans:
            return spans[aid]
        t = owner[aid]
        if aid in eaf.tiers[t][0]:
            out = aligned_span(t, aid)
        else:
            parent = eaf.tiers[t][1][aid][0]
            if parent not in owner or depth > 50:
                raise AnnotationError(
                    f"{file}: annotation {aid!r} refers to a missing annotation {parent!r}"
                )
            out = span(parent, depth + 1)
        spans[aid] = out
        return out

    aligned, refs = eaf.tiers[tier][0], eaf.tiers[tier][1]
    segments = []
    for aid, item in (*aligned.items(), *refs.items()):
        start, end = span(aid)
        segments.append(
            Segment(start / 1000.0, end / 1000.0, str(item[2] if aid in aligned else item[1]), aid)
        )
    segments.sort(key=lambda s: (s.start_s, s.end_s))
    media = ""
    for desc in getattr(eaf, "media_descriptors", []):
        url = desc.get("MEDIA_URL") or desc.get("RELATIVE_MEDIA_URL") or ""
        if url.lower().endswith(_VIDEO_SUFFIXES) or not media:
            media = PurePosixPath(url).name
    return [Annotation(file, media, _shift(segments, options.offset_s))]


# Label Studio -------------------------------------------------------------------------

_FRAME_RATE_KEYS = ("frameRate", "frame_rate", "fps")


def _task_media(data: Mapping) -> str:
    for value in data.values():
        if not isinstance(value, str):
            continue
        # local storage serves "/data/local-files/?d=dir/name.mp4"; cloud URLs carry a query
        path = value.split("?d=", 1)[1] if "?d=" in value else value.split("?", 1)[0]
        if path.lower().endswith(_VIDEO_SUFFIXES):
            return _LS_UPLOAD_PREFIX.sub("", PurePosixPath(path).name)
    return ""


def _frame_rate(data: Mapping, options: ReadOptions, file: str, task) -> float:
    if options.frame_rate is not None:
        return float(options.frame_rate)
    for key in _FRAME_RATE_KEYS:
        value = data.get(key)
        try:
            rate = float(value)
        except (TypeError, ValueError):
            continue
        if rate > 0:
            return rate
    raise AnnotationError(
        f"{file}: task {task} does not carry its frame rate; pass --frame-rate (the frameRate"
        " of the <Video> tag in your labelling config; Label Studio's default is 24)"
    )


def _is_timeline_region(x) -> bool:
    return isinstance(x, Mapping) and "ranges" in x and "timelinelabels" in x


def _ls_segments(regions, rate: float, file: str, where: str) -> list[Segment]:
    # Label Studio's TimelineLabels ranges count frames from 1, end included
    # (one click on frame k gives {start: k, end: k}; see label-studio-ml-backend's
    # timeline_segmenter, which fills frames start-1 .. end-1): so the range covers
    # [(start - 1) / rate, end / rate) seconds.
    out = []
    for n, region in enumerate(regions):
        try:
            labels = list(region["timelinelabels"])
            ranges = list(region["ranges"])
            for r in ranges:
                start, end = float(r["start"]), float(r["end"])
                for label in labels:
                    out.append(
                        Segment(
                            (start - 1) / rate, end / rate, str(label), f"{where} region {n + 1}"
                        )
                    )
        except (KeyError, TypeError, ValueError) as exc:
            raise AnnotationError(
                f"{file}: {where}: region {n + 1} is not a timelinelabels value with ranges"
                f" [{{start, end}}] ({exc})"
            ) from exc
    return out


def labelstudio_annotations(obj, file: str, options: ReadOptions) -> list[Annotation]:
    """Segments from a Label Studio export of ``TimelineLabels`` regions.

    Takes both export shapes: the full JSON (a list of tasks, each with
    ``data`` and ``annotations[].result[]``, results of ``type:
    "timelinelabels"`` with ``value: {ranges: [{start, end}], timelinelabels:
    [label]}``) and JSON-MIN (one record per annotation: the task data at top
    level and the control's name as key, ``{"videoLabels": [{ranges,
    timelinelabels}]}``). One :class:`Annotation` per task (full) or record
    (JSON-MIN).
    """
    tasks = [obj] if isinstance(obj, Mapping) else obj
    if not isinstance(tasks, list) or not all(isinstance(t, Mapping) for t in tasks):
        raise AnnotationError(f"{file}: not a Label Studio export (expected a list of tasks)")
    out = []
    for n, task in enumerate(tasks):
        task_name = task.get("id", n + 1)
        where = f"task {task_name}"
        if "annotations" in task:  # full JSON
            data = task.get("data") or {}
            done = [a for a in task["annotations"] or [] if not a.get("was_cancelled")]
            problems = []
            if not done:
                continue
            if len(done) > 1:
                problems.append(
                    Problem(
                        "choice",
                        file,
                        None,
                        None,
                        f"{where} has {len(done)} annotations; using the first"
                        f" (id {done[0].get('id')})",
                    )
                )
            results = [
                r
                for r in done[0].get("result") or []
                if r.get("type") == "timelinelabels"
                and (options.tier is None or r.get("from_name") == options.tier)
            ]
            controls = sorted({str(r.get("from_name")) for r in results})
            if options.tier is None and len(controls) > 1:
                raise AnnotationError(
                    f"{file}: {where} has {len(controls)} TimelineLabels controls {controls};"
                    " choose one with --tier"
                )
            regions = [r.get("value") or {} for r in results]
        else:  # JSON-MIN
            data = task
            problems = []
            keys = [
                k
                for k, v in task.items()
                if isinstance(v, list) and v and all(_is_timeline_region(x) for x in v)
            ]
            if options.tier is not None:
                keys = [k for k in keys if k == options.tier]
            if len(keys) > 1:
                raise AnnotationError(
                    f"{file}: {where} has {len(keys)} TimelineLabels controls {keys};"
                    " choose one with --tier"
                )
            regions = task[keys[0]] if keys else []
        if not regions:
            continue
        rate = _frame_rate(data, options, file, task_name)
        segments = _ls_segments(regions, rate, file, where)
        out.append(
            Annotation(file, _task_media(data), _shift(segments, options.offset_s), tuple(problems))
        )
    if not out:
        raise AnnotationError(
            f"{file}: no timelinelabels regions found"
            + (f" for control {options.tier!r}" if options.tier else "")
            + " (is this a Label Studio JSON or JSON-MIN export of a TimelineLabels project?)"
        )
    return select_media(out, options, file)


# BORIS --------------------------------------------------------------------------------

BORIS_COLUMNS = ("Behavior", "Start (s)", "Stop (s)")


def _num(value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def boris_annotations(table: pd.DataFrame, file: str, options: ReadOptions) -> list[Annotation]:
    """Segments from a BORIS "aggregated events" table (TSV/CSV, read as strings).

    One :class:`Annotation` per media file. State events give ``[Start,
    Stop)``; point events (``Behavior type`` POINT, start = stop, duration
    NA) cover no frame and are reported and skipped. Events of several
    subjects need ``options.subject``.
    """
    missing = [c for c in BORIS_COLUMNS if c not in table.columns]
    if missing:
        raise AnnotationError(
            f"{file}: lacks BORIS column(s) {missing} (export 'aggregated events' from BORIS)"
        )
    rows = table
    if "Subject" in rows.columns:
        subjects = sorted(set(rows["Subject"].fillna("").astype(str)))
        if options.subject is not None:
            if options.subject not in subjects:
                raise AnnotationError(f"{file}: no subject {options.subject!r}; it has {subjects}")
            rows = rows[rows["Subject"].astype(str) == options.subject]
        elif len(subjects) > 1:
            raise AnnotationError(
                f"{file}: holds events of {len(subjects)} subjects {subjects}; choose one with"
                " --subject"
            )
    if rows.empty:
        raise AnnotationError(f"{file}: no events")
    media_col = "Media file" if "Media file" in rows.columns else None
    groups = (
        rows.groupby(rows[media_col].fillna("").astype(str), sort=False)
        if media_col
        else [("", rows)]
    )
    earlier = _earlier_media(rows, media_col)
    out = []
    for media, part in groups:
        segments, problems = [], []
        for line, row in part.iterrows():
            where = f"line {int(line) + 2}"  # +1 header, +1 from 0-based
            start, stop = _num(row["Start (s)"]), _num(row["Stop (s)"])
            label = str(row["Behavior"])
            kind = str(row.get("Behavior type", "")).upper()
            if kind == "POINT" or (start == stop and math.isfinite(start)):
                problems.append(
                    Problem("point", file, start, None,
                            f"point event {label!r} ({where}) has no duration; skipped")
                )  # fmt: skip
                continue
            segments.append(Segment(start, stop, label, where))
        offset, refused = _media_offset(media, earlier.get(media, ()), segments, options, file)
        problems = [replace(p, start_s=p.start_s - offset) for p in problems]
        out.append(Annotation(file, media, _shift(segments, offset), tuple(problems), refused))
    return select_media(out, options, file)


def _earlier_media(rows: pd.DataFrame, media_col: str | None) -> dict[str, tuple[str, ...]]:
    """Per media file, the media files played before it in its observation (BORIS order)."""
    if media_col is None:
        return {}
    obs = rows["Observation id"] if "Observation id" in rows.columns else pd.Series("", rows.index)
    out: dict[str, tuple[str, ...]] = {}
    for _, part in rows.groupby(obs.fillna("").astype(str), sort=False):
        order = list(dict.fromkeys(part[media_col].fillna("").astype(str)))
        for k, media in enumerate(order):
            out[media] = tuple(order[:k])
    return out


def _media_offset(media: str, before: tuple, segments: list, options: ReadOptions, file: str):
    """The seconds to subtract from one BORIS media file's times, or why it is refused.

    BORIS writes observation time: a media file played after others starts
    at the sum of their durations, which the export does not hold. An offset
    given for it (``media_offsets``, or ``offset_s``) is applied; without one,
    the first media file of an observation needs none and a later one is refused.
    """
    given = options.media_offsets
    for key in (media, media_stem(media)):
        if key in given:
            return given[key], ""
    if options.offset_s or not before:
        return options.offset_s, ""
    first = min((s.start_s for s in segments), default=math.nan)
    return 0.0, (
        f"{file}: media file {media!r} was played after {list(before)} in its BORIS"
        f" observation, so its times are observation time (first event at {first:.3f} s);"
        f" give the earlier file(s)' length with --media-offset {media_stem(media)}=SECONDS"
        " (or --offset with --media)"
    )


# plain CSV ----------------------------------------------------------------------------

CSV_COLUMNS = ("start_s", "end_s", "label")


def csv_annotations(table: pd.DataFrame, file: str, options: ReadOptions) -> list[Annotation]:
    """Segments from a plain ``start_s,end_s,label`` table (read as strings)."""
    missing = [c for c in CSV_COLUMNS if c not in table.columns]
    if missing:
        raise AnnotationError(f"{file}: lacks column(s) {missing}; expected start_s,end_s,label")
    segments, problems = [], []
    for line, row in table.iterrows():
        where = f"line {int(line) + 2}"
        start, end = _num(row["start_s"]), _num(row["end_s"])
        if math.isnan(start) or math.isnan(end):
            raise AnnotationError(
                f"{file} ({where}): start_s/end_s must be numbers, got"
                f" {row['start_s']!r}, {row['end_s']!r}"
            )
        label = "" if pd.isna(row["label"]) else str(row["label"])
        if start == end:
            problems.append(
                Problem(
                    "point",
                    file,
                    start,
                    None,
                    f"segment {label!r} ({where}) has no duration; skipped",
                )
            )
            continue
        segments.append(Segment(start, end, label, where))
    return [Annotation(file, "", _shift(segments, options.offset_s), tuple(problems))]
