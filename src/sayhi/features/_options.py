"""The options of feature extraction, light to import (no pandas: ``sayhi --help`` reads them).

:class:`VideoOptions` (one video) and :class:`BatchOptions` (a batch) live
here, beside the options they hold (:class:`ExtractorOptions`,
:class:`PeopleOptions`, :class:`CheckOptions`); ``sayhi extract``'s options
are their fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from sayhi._option import option
from sayhi.errors import ConfigError
from sayhi.features._checks import CheckOptions
from sayhi.features._extractor import ExtractorOptions
from sayhi.features._people import PeopleOptions
from sayhi.features.video import MIN_SIDE_PX

__all__ = ["VIDEO_PEOPLE", "BatchOptions", "VideoOptions"]

#: Which people of a video become interactions.
VIDEO_PEOPLE = ("chosen", "all")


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
    start_s: float | None = option(None, "Trim: first second kept.", flag="--start")
    end_s: float | None = option(None, "Trim: last second kept.", flag="--end")
    trim_to_labels: bool = False
    min_side_px: int = MIN_SIDE_PX
    require_person: bool = True
    people: str = option(
        "chosen", "'chosen': one interaction per video, the person the paper means (longest in "
        "the interaction area, then closest); 'all': one per tracked person, ids <video>-p1, "
        "-p2, ...")  # fmt: skip
    choice: PeopleOptions = field(default_factory=PeopleOptions)
    topic: str | None = option(
        None, "Rosbags: the camera topic (sensor_msgs/Image or CompressedImage); default: the "
        "bag's only image topic.")  # fmt: skip

    def __post_init__(self):
        if self.people not in VIDEO_PEOPLE:
            raise ConfigError(f"people must be one of {list(VIDEO_PEOPLE)}, got {self.people!r}")
        if self.start_s is not None and self.start_s < 0:
            raise ConfigError(f"start must be ≥ 0 s, got {self.start_s}")
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise ConfigError(f"end ({self.end_s} s) must come after start ({self.start_s} s)")


@dataclass(frozen=True)
class BatchOptions:
    """How a batch runs.

    Parameters
    ----------
    video : VideoOptions
    checks : CheckOptions, optional
        The paper's pre-processing checks; a video failing one is reported
        as rejected and not written. None: no checks.
    workers : int
        Local processes (1: in this process).
    scheduler : str, optional
        Address of a Dask scheduler; then ``workers`` is ignored.
    name : str
        Dataset name in ``info.json`` (for a new dataset).
    """

    video: VideoOptions = field(default_factory=VideoOptions)
    checks: CheckOptions | None = None
    workers: int = option(1, "Videos extracted in parallel locally.", flag=("--workers", "-j"))
    scheduler: str | None = option(
        None, "Dask scheduler address (tcp://host:8786): one task per video."
    )
    name: str = option("extracted", "Dataset name for a new dataset.")

    def __post_init__(self):
        if not (isinstance(self.workers, int) and self.workers >= 1):
            raise ConfigError(f"workers must be a positive integer, got {self.workers!r}")
