"""The data of annotation import, as plain frozen values: no I/O here."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from sayhi.data._format import OPENERS
from sayhi.errors import ConfigError
from sayhi.schema import LABELS

__all__ = [
    "FORMATS",
    "GAP_POLICIES",
    "Segment",
    "Annotation",
    "Problem",
    "LabelMap",
    "ReadOptions",
    "LabelOptions",
]

#: The annotation formats sayhi reads (``auto`` picks one from the file).
FORMATS = ("auto", "elan", "labelstudio", "boris", "csv")

#: What becomes of frames that no segment covers: labelled ``wait``, or dropped.
GAP_POLICIES = ("wait", "drop")


@dataclass(frozen=True)
class Segment:
    """One labelled time span of an annotation, ``[start_s, end_s)`` in seconds.

    ``label`` is the tool's label (before mapping) or a sayhi label (after);
    ``where`` says where it came from in its file (a line, an annotation id),
    for messages.
    """

    start_s: float
    end_s: float
    label: str
    where: str = ""


@dataclass(frozen=True)
class Problem:
    """Something wrong in an annotation that was handled, not fatal.

    ``kind`` is one of ``overlap``, ``gap``, ``unmapped``, ``past_end``,
    ``point``, ``choice`` (one of several annotations was picked),
    ``opener`` (segments disagree on who opened) and ``unmatched`` (an
    annotation that fits no interaction).
    """

    kind: str
    file: str
    start_s: float | None
    end_s: float | None
    message: str

    def __str__(self) -> str:
        if self.start_s is None:
            at = ""
        elif self.end_s is None or self.end_s == self.start_s:
            at = f" at {self.start_s:.3f} s"
        else:
            at = f" at {self.start_s:.3f}-{self.end_s:.3f} s"
        return f"{self.file}{at}: {self.message}"


@dataclass(frozen=True)
class Annotation:
    """The segments one annotation file holds for one video.

    Attributes
    ----------
    file : str
        The annotation file, for messages.
    media : str
        The video it annotates as the file names it (ELAN's linked media,
        BORIS's media file, the video of a Label Studio task), ``""`` when
        the file does not say.
    segments : tuple of Segment
        In file order, times in seconds from the start of the video.
    problems : tuple of Problem
        What reading already found (point events, a choice among annotators).
    refused : str
        Why these segments cannot be used as they are (e.g. a BORIS media
        file after the first of its observation, whose times are observation
        time and no offset was given); ``""`` when they can. Turning a
        refused annotation into frames raises this message.
    """

    file: str
    media: str
    segments: tuple[Segment, ...]
    problems: tuple[Problem, ...] = ()
    refused: str = ""


@dataclass(frozen=True)
class ReadOptions:
    """How to read an annotation file.

    Attributes
    ----------
    format : str
        One of ``FORMATS``.
    tier : str, optional
        The ELAN tier, or the Label Studio control (``TimelineLabels`` name),
        to read; needed when the file has more than one.
    frame_rate : float, optional
        Label Studio: the ``frameRate`` of the labelling config's ``<Video>``
        (ranges are frame numbers at this rate). When not given it is read
        from the task data (``frameRate``, ``frame_rate`` or ``fps``).
    media : str, optional
        The video to keep when a file covers several (BORIS media files,
        Label Studio tasks), by file name or stem.
    subject : str, optional
        BORIS: the subject to keep when events of several were coded.
    offset_s : float
        Seconds subtracted from every time (BORIS times are observation
        times: with several media files played one after the other, the
        second file starts at the first one's duration).
    media_offsets : mapping of str to float
        BORIS: seconds subtracted from the times of one media file (by file
        name or stem), e.g. ``{"visit-b.mp4": 180.0}`` when ``visit-a.mp4``
        (180 s) was played first. A media file after the first of its
        observation needs an entry here (or ``offset_s``), else it is refused.
    """

    format: str = "auto"
    tier: str | None = None
    frame_rate: float | None = None
    media: str | None = None
    subject: str | None = None
    offset_s: float = 0.0
    media_offsets: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self):
        bad = {k: v for k, v in self.media_offsets.items() if not (v >= 0 and math.isfinite(v))}
        if bad:
            raise ConfigError(f"media offsets must be seconds ≥ 0, got {bad}")
        object.__setattr__(self, "media_offsets", _frozen_offsets(self.media_offsets))
        if self.format not in FORMATS:
            raise ConfigError(f"format must be one of {list(FORMATS)}, got {self.format!r}")
        if self.frame_rate is not None and not self.frame_rate > 0:
            raise ConfigError(f"frame rate must be a positive number, got {self.frame_rate}")


@dataclass(frozen=True)
class LabelOptions:
    """How segments become per-frame labels.

    Attributes
    ----------
    gaps : str
        ``"wait"``: frames no segment covers are labelled ``wait``;
        ``"drop"``: they are left out (removed from the result).
    duration_s : float, optional
        The video's duration; frames run from 0 to it, segments past it are
        reported and cut. Without it, frames run to the end of the last
        segment, mapped or not (time after the last mapped segment is then a
        reported gap, not silently cut off).
    """

    gaps: str = "wait"
    duration_s: float | None = None

    def __post_init__(self):
        if self.gaps not in GAP_POLICIES:
            raise ConfigError(f"gaps must be one of {list(GAP_POLICIES)}, got {self.gaps!r}")
        if self.duration_s is not None and not self.duration_s > 0:
            raise ConfigError(
                f"duration must be a positive number of seconds, got {self.duration_s}"
            )


def _frozen_offsets(d: Mapping[str, float]) -> Mapping[str, float]:
    return MappingProxyType({str(k): float(v) for k, v in d.items()})


def _frozen(d: Mapping[str, str]) -> Mapping[str, str]:
    return MappingProxyType(dict(d))


@dataclass(frozen=True)
class LabelMap:
    """Tool labels to sayhi labels, and optionally to who opened.

    The sayhi labels themselves (``wait``, ``speak``, ``listen``) always map
    to themselves unless the mapping says otherwise, so an annotation made
    with sayhi's names needs no mapping. Tool labels are compared after
    stripping surrounding white space, case-sensitively.

    Attributes
    ----------
    labels : mapping of str to str
        Tool label -> one of ``LABELS``.
    opener : mapping of str to str
        Tool label -> ``user`` or ``robot``: an interaction holding a segment
        with this label was opened by them (sets the manifest's ``opener``).
    """

    labels: Mapping[str, str] = field(default_factory=dict)
    opener: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self):
        labels = {str(k).strip(): str(v).strip() for k, v in self.labels.items()}
        opener = {str(k).strip(): str(v).strip() for k, v in self.opener.items()}
        bad = sorted({v for v in labels.values() if v not in LABELS})
        if bad:
            raise ConfigError(
                f"label mapping targets {bad} are not sayhi labels; map to one of {list(LABELS)}"
            )
        allowed = [o for o in OPENERS if o != "unknown"]
        bad = sorted({v for v in opener.values() if v not in allowed})
        if bad:
            raise ConfigError(f"opener mapping values {bad} must be one of {allowed}")
        object.__setattr__(self, "labels", _frozen({**{x: x for x in LABELS}, **labels}))
        object.__setattr__(self, "opener", _frozen(opener))

    @classmethod
    def from_pairs(cls, pairs: Iterable[str]) -> LabelMap:
        """Build a mapping from ``tool=ours`` strings (the ``--map`` options).

        Raises
        ------
        ConfigError
            If a pair has no ``=`` or an empty side.
        """
        labels = {}
        for pair in pairs:
            tool, sep, ours = str(pair).partition("=")
            if not sep or not tool.strip() or not ours.strip():
                raise ConfigError(f"label mapping {pair!r} must look like tool_label=wait")
            labels[tool.strip()] = ours.strip()
        return cls(labels)

    @classmethod
    def from_dict(cls, data, where: str = "label mapping") -> LabelMap:
        """Build a mapping from parsed YAML/JSON.

        Either a flat ``{tool: ours}`` object, or ``{"labels": {tool: ours},
        "opener": {tool: "user"|"robot"}}``.
        """
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where} must be an object of tool_label: sayhi_label")
        if "labels" in data or "opener" in data:
            unknown = sorted(set(data) - {"labels", "opener"})
            labels, opener = data.get("labels") or {}, data.get("opener") or {}
            if unknown or not isinstance(labels, Mapping) or not isinstance(opener, Mapping):
                raise ConfigError(
                    f"{where} must hold 'labels' and optionally 'opener' objects"
                    + (f", not {unknown}" if unknown else "")
                )
            return cls(labels, opener)
        return cls(data)

    def merged(self, other: LabelMap) -> LabelMap:
        """This mapping with ``other``'s entries added (``other`` wins)."""
        return LabelMap({**self.labels, **other.labels}, {**self.opener, **other.opener})

    def get(self, tool_label: str) -> str | None:
        """The sayhi label of a tool label, None when it is not mapped."""
        return self.labels.get(str(tool_label).strip())
