"""The feature schema: the single source of truth for the column layout."""

from sayhi.schema._distance import (
    DISTANCE_COLUMNS,
    DistanceOptions,
    distance_features,
    distance_m,
    focal_lengths,
)
from sayhi.schema._groups import DERIVED_GROUPS, GROUPS, FeatureSelection, parse_groups
from sayhi.schema._layout import (
    BLENDSHAPE_COLUMNS,
    BLENDSHAPE_SLICE,
    BLENDSHAPES,
    DETECTION_COLUMNS,
    FACE_COLUMNS,
    FACE_SLICE,
    FEATURE_COLUMNS,
    FPS,
    HAND_COLUMNS,
    HAND_LANDMARKS,
    LABELS,
    LEFT_HAND_COLUMNS,
    LEFT_HAND_SLICE,
    META_COLUMNS,
    N_FACE_POINTS,
    N_FEATURES,
    PARTS,
    POSE_COLUMNS,
    POSE_LANDMARKS,
    POSE_SLICE,
    RIGHT_HAND_COLUMNS,
    RIGHT_HAND_SLICE,
    SCHEMA_ID,
    VISIBILITY_THRESHOLD,
    blendshape_index,
    pose_index,
)
from sayhi.schema._rules import apply_visibility_rule

__all__ = [
    "BLENDSHAPES", "BLENDSHAPE_COLUMNS", "BLENDSHAPE_SLICE", "DERIVED_GROUPS",
    "DETECTION_COLUMNS", "DISTANCE_COLUMNS", "DistanceOptions", "FACE_COLUMNS",
    "FACE_SLICE", "FEATURE_COLUMNS", "FPS", "FeatureSelection", "GROUPS",
    "HAND_COLUMNS", "HAND_LANDMARKS", "LABELS", "LEFT_HAND_COLUMNS",
    "LEFT_HAND_SLICE", "META_COLUMNS", "N_FACE_POINTS", "N_FEATURES", "PARTS",
    "POSE_COLUMNS", "POSE_LANDMARKS", "POSE_SLICE", "RIGHT_HAND_COLUMNS",
    "RIGHT_HAND_SLICE", "SCHEMA_ID", "VISIBILITY_THRESHOLD",
    "apply_visibility_rule", "blendshape_index", "distance_features",
    "distance_m", "focal_lengths", "parse_groups", "pose_index",
]  # fmt: skip
