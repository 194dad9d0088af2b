"""Frames → feature rows with MediaPipe Tasks, for recorded videos and live cameras.

The public face of the part; the I/O edges are :mod:`sayhi.features.video`
(videos, stills, cameras) and :mod:`sayhi.features.model_files` (model files).

The names below are imported on first use, so ``sayhi --help`` and the
CLI's option defaults (read from the options dataclasses, :mod:`._options`)
do not load pandas, OpenCV or MediaPipe.
"""

from __future__ import annotations

from sayhi._lazy import lazy_face

_HOMES = {
    "BatchEvents": "_batch",
    "BatchReport": "_batch",
    "VideoReport": "_batch",
    "extract_batch": "_batch",
    "CHECKS": "_checks",
    "CheckOptions": "_checks",
    "CheckResult": "_checks",
    "run_checks": "_checks",
    "ExtractorOptions": "_extractor",
    "FeatureExtractor": "_extractor",
    "FrameFeatures": "_extractor",
    "PersonFeatures": "_extractor",
    "as_rgb": "_extractor",
    "extract_image": "_extractor",
    "native_logs_silenced": "_extractor",
    "BatchOptions": "_options",
    "VideoOptions": "_options",
    "Box": "_people",
    "PeopleOptions": "_people",
    "PersonTracker": "_people",
    "TrackSummary": "_people",
    "choose_person": "_people",
    "summarise_tracks": "_people",
    "Labeler": "_pipeline",
    "VideoExtraction": "_pipeline",
    "extract_video": "_pipeline",
    "interaction_id_for": "_pipeline",
    "parse_source": "_pipeline",
    "source_of": "_pipeline",
    "RenderResult": "_render",
    "draw_overlay": "_render",
    "render_video": "_render",
    "FrameSampler": "_resample",
    "Tick": "_resample",
    "select_frames": "_resample",
    "bag_topics": "_rosbag",
    "choose_topic": "_rosbag",
    "image_to_rgb": "_rosbag",
    "is_bag": "_rosbag",
    "EXTRACTED_PARTS": "_row",
    "EXTRACTED_SCHEMA_ID": "_row",
    "PersonLandmarks": "_row",
    "build_row": "_row",
    "MODEL_SPECS": "model_files",
    "ModelLocation": "model_files",
    "ModelPaths": "model_files",
    "ModelSpec": "model_files",
    "cache_dir": "model_files",
    "download_model": "model_files",
    "find_model": "model_files",
    "list_models": "model_files",
}

__all__ = sorted(_HOMES)

__getattr__, __dir__ = lazy_face(__name__, _HOMES)
