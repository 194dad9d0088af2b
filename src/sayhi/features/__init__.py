"""Frames → feature rows with MediaPipe Tasks, for recorded videos and live cameras.

The public face of the part; the I/O edges are :mod:`sayhi.features.video`
(videos, stills, cameras) and :mod:`sayhi.features.model_files` (model files).
"""

from sayhi.features._batch import BatchEvents, BatchOptions, BatchReport, VideoReport, extract_batch
from sayhi.features._checks import CHECKS, CheckOptions, CheckResult, run_checks
from sayhi.features._extractor import (
    ExtractorOptions,
    FeatureExtractor,
    FrameFeatures,
    PersonFeatures,
    as_rgb,
    extract_image,
    native_logs_silenced,
)
from sayhi.features._people import (
    Box,
    PeopleOptions,
    PersonTracker,
    TrackSummary,
    choose_person,
    summarise_tracks,
)
from sayhi.features._pipeline import (
    Labeler,
    VideoExtraction,
    VideoOptions,
    extract_video,
    interaction_id_for,
    parse_source,
    source_of,
)
from sayhi.features._render import RenderResult, draw_overlay, render_video
from sayhi.features._resample import FrameSampler, Tick, select_frames
from sayhi.features._rosbag import bag_topics, choose_topic, image_to_rgb, is_bag
from sayhi.features._row import EXTRACTED_PARTS, EXTRACTED_SCHEMA_ID, PersonLandmarks, build_row
from sayhi.features.model_files import (
    MODEL_SPECS,
    ModelLocation,
    ModelPaths,
    ModelSpec,
    cache_dir,
    download_model,
    find_model,
    list_models,
)

__all__ = [
    "EXTRACTED_PARTS", "EXTRACTED_SCHEMA_ID", "BatchEvents", "BatchOptions", "BatchReport", "RenderResult", "VideoReport",
    "draw_overlay", "extract_batch", "render_video",
    "CHECKS", "CheckOptions", "CheckResult", "ExtractorOptions", "FeatureExtractor",
    "Box", "FrameFeatures", "FrameSampler", "Labeler", "MODEL_SPECS", "PeopleOptions",
    "PersonFeatures", "PersonLandmarks", "PersonTracker", "TrackSummary", "choose_person",
    "summarise_tracks",
    "ModelLocation", "ModelPaths", "ModelSpec", "Tick", "VideoExtraction", "VideoOptions",
    "as_rgb", "build_row", "cache_dir", "download_model", "extract_image", "extract_video",
    "find_model", "interaction_id_for", "list_models", "parse_source",
    "run_checks", "select_frames", "source_of",
    "bag_topics", "choose_topic", "image_to_rgb", "is_bag", "native_logs_silenced",
]  # fmt: skip
