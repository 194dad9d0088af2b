"""The feature layout: every column of a frame, in order, as a list of parts.

A row is the columns of the parts of :data:`LAYOUT` in order; the count,
slices, detection flags, groups and the schema id are computed from the
parts. A part added later is ``optional``: datasets written before it lack
it and are read with it absent (0.0, flag False). The first five parts are
MediaPipe's; ``audio`` (:mod:`sayhi.schema._audio`) is the station's voice.

MediaPipe gives per frame 33 pose landmarks with (x, y, z, visibility), a face
mesh of 478 points of which the first 468 are the paper's mesh (the last 10
are the irises), 21 landmarks per hand and 52 face blendshapes. That makes

    33 * 4 + 468 * 3 + 2 * 21 * 3 + 52 = 132 + 1404 + 126 + 52 = 1714

MediaPipe feature columns. The paper reports 1,682 features (and 1,404 for "only
facial", which is exactly the 468 * 3 mesh coordinates). The difference of 32
is most simply explained as the 33 pose visibilities not being counted (the
paper says visibility was used "primarily as an indication of presence" and
zeroes coordinates below 0.5) and one extra column, the label, being counted:
1714 - 33 + 1 = 1682. The paper does not say; we keep the visibilities,
since the visibility rule is only reproducible with them.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import numpy as np

from sayhi.errors import SchemaError
from sayhi.schema._audio import AUDIO_COLUMNS

__all__ = [
    "LABELS",
    "POSE_LANDMARKS",
    "HAND_LANDMARKS",
    "N_FACE_POINTS",
    "BLENDSHAPES",
    "POSE_COLUMNS",
    "FACE_COLUMNS",
    "LEFT_HAND_COLUMNS",
    "RIGHT_HAND_COLUMNS",
    "HAND_COLUMNS",
    "BLENDSHAPE_COLUMNS",
    "FEATURE_COLUMNS",
    "N_FEATURES",
    "META_COLUMNS",
    "DETECTION_COLUMNS",
    "PARTS",
    "SCHEMA_ID",
    "VISIBILITY_THRESHOLD",
    "FPS",
    "AUDIO_COLUMNS",
    "AUDIO_SLICE",
    "BASE_PARTS",
    "KNOWN_SCHEMAS",
    "LAYOUT",
    "PART",
    "Part",
    "SLICES",
    "absent_columns",
    "detection_flags",
    "part_columns",
    "with_absent",
    "parts_of",
    "parts_with_values",
    "schema_id",
]

#: Robot actions, in the order of the paper's confusion matrices
#: (listen, speak, wait). It is also the sorted order scikit-learn uses.
LABELS: tuple[str, ...] = ("listen", "speak", "wait")

#: Frame rate of every sayhi dataset and of the live loop.
FPS = 10.0

#: Body landmarks with a visibility below this get zero coordinates (paper).
VISIBILITY_THRESHOLD = 0.5

#: MediaPipe PoseLandmarker's 33 landmarks, in its index order.
POSE_LANDMARKS: tuple[str, ...] = (
    "nose", "left_eye_inner", "left_eye", "left_eye_outer", "right_eye_inner",
    "right_eye", "right_eye_outer", "left_ear", "right_ear", "mouth_left",
    "mouth_right", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_pinky", "right_pinky", "left_index",
    "right_index", "left_thumb", "right_thumb", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle", "left_heel",
    "right_heel", "left_foot_index", "right_foot_index",
)  # fmt: skip

#: MediaPipe HandLandmarker's 21 landmarks, in its index order.
HAND_LANDMARKS: tuple[str, ...] = (
    "wrist", "thumb_cmc", "thumb_mcp", "thumb_ip", "thumb_tip",
    "index_finger_mcp", "index_finger_pip", "index_finger_dip", "index_finger_tip",
    "middle_finger_mcp", "middle_finger_pip", "middle_finger_dip", "middle_finger_tip",
    "ring_finger_mcp", "ring_finger_pip", "ring_finger_dip", "ring_finger_tip",
    "pinky_mcp", "pinky_pip", "pinky_dip", "pinky_tip",
)  # fmt: skip

#: Face mesh points kept (FaceLandmarker returns 478: 468 mesh + 10 iris).
N_FACE_POINTS = 468

#: The 52 face blendshapes of FaceLandmarker, by their official names and order.
BLENDSHAPES: tuple[str, ...] = (
    "_neutral", "browDownLeft", "browDownRight", "browInnerUp", "browOuterUpLeft",
    "browOuterUpRight", "cheekPuff", "cheekSquintLeft", "cheekSquintRight",
    "eyeBlinkLeft", "eyeBlinkRight", "eyeLookDownLeft", "eyeLookDownRight",
    "eyeLookInLeft", "eyeLookInRight", "eyeLookOutLeft", "eyeLookOutRight",
    "eyeLookUpLeft", "eyeLookUpRight", "eyeSquintLeft", "eyeSquintRight",
    "eyeWideLeft", "eyeWideRight", "jawForward", "jawLeft", "jawOpen", "jawRight",
    "mouthClose", "mouthDimpleLeft", "mouthDimpleRight", "mouthFrownLeft",
    "mouthFrownRight", "mouthFunnel", "mouthLeft", "mouthLowerDownLeft",
    "mouthLowerDownRight", "mouthPressLeft", "mouthPressRight", "mouthPucker",
    "mouthRight", "mouthRollLower", "mouthRollUpper", "mouthShrugLower",
    "mouthShrugUpper", "mouthSmileLeft", "mouthSmileRight", "mouthStretchLeft",
    "mouthStretchRight", "mouthUpperUpLeft", "mouthUpperUpRight", "noseSneerLeft",
    "noseSneerRight",
)  # fmt: skip


@dataclass(frozen=True)
class Part:
    """One block of stored feature columns, in the order of a feature row.

    Parameters
    ----------
    name : str
        The part's name (also a feature group: ``--features pose+audio``).
    columns : tuple of str
        Its columns, in row order; ``count`` is their number.
    flag : str
        The detection flag that says whether the part was measured in a
        frame (column ``<flag>_detected``); several parts may share one
        (the face mesh and its blendshapes come from one landmarker).
    optional : bool
        A part added after the first schema (``audio``): a dataset may lack
        it and is then read with the part absent.

    An absent part (not detected, or not in the dataset) has every column
    0.0 and its flag False: one encoding of "absent" for every part (zero is
    the paper's own convention for a body landmark below the visibility
    threshold).
    """

    name: str
    columns: tuple[str, ...]
    flag: str
    optional: bool = False

    @property
    def count(self) -> int:
        return len(self.columns)


def _xyz(prefix: str, names, coords: str = "xyz") -> tuple[str, ...]:
    return tuple(f"{prefix}_{name}_{c}" for name in names for c in coords)


#: The schema, as a list of parts: a feature row is their columns in this order.
LAYOUT: tuple[Part, ...] = (
    Part("pose", _xyz("pose", POSE_LANDMARKS, "xyzv"), "pose"),
    Part("face", _xyz("face", [f"{i:03d}" for i in range(N_FACE_POINTS)]), "face"),
    Part("left_hand", _xyz("left_hand", HAND_LANDMARKS), "left_hand"),
    Part("right_hand", _xyz("right_hand", HAND_LANDMARKS), "right_hand"),
    Part("blendshapes", tuple(f"bs_{name}" for name in BLENDSHAPES), "face"),
    Part("audio", AUDIO_COLUMNS, "audio", optional=True),
)
PART = {p.name: p for p in LAYOUT}
#: The parts every dataset has (the others are optional: added since).
BASE_PARTS: tuple[str, ...] = tuple(p.name for p in LAYOUT if not p.optional)

POSE_COLUMNS = PART["pose"].columns
FACE_COLUMNS = PART["face"].columns
LEFT_HAND_COLUMNS = PART["left_hand"].columns
RIGHT_HAND_COLUMNS = PART["right_hand"].columns
HAND_COLUMNS = LEFT_HAND_COLUMNS + RIGHT_HAND_COLUMNS
BLENDSHAPE_COLUMNS = PART["blendshapes"].columns

#: Every feature column, in the order of a feature vector.
FEATURE_COLUMNS: tuple[str, ...] = tuple(c for p in LAYOUT for c in p.columns)
N_FEATURES = len(FEATURE_COLUMNS)

#: Each part's columns in a full row.
SLICES: dict[str, slice] = {}
_at = 0
for _p in LAYOUT:
    SLICES[_p.name] = slice(_at, _at + _p.count)
    _at += _p.count
del _at, _p

#: The detection flags and the columns each covers (a flag not detected: all
#: its columns 0.0), in the order of a ``detected`` array.
PARTS: dict[str, tuple[str, ...]] = {}
for _p in LAYOUT:
    PARTS[_p.flag] = PARTS.get(_p.flag, ()) + _p.columns
del _p
DETECTION_COLUMNS: tuple[str, ...] = tuple(f"{flag}_detected" for flag in PARTS)

#: Non-feature columns of a per-interaction table, with their dtypes.
META_COLUMNS: dict[str, str] = {
    "frame": "int64",
    "timestamp_s": "float64",
    "label": "string",
    **{c: "bool" for c in DETECTION_COLUMNS},
}


def schema_id(parts=LAYOUT) -> str:
    """The id of a layout of ``parts`` (Part objects or names, in any order).

    Derived from the parts' columns, so the layout before the ``audio`` part
    keeps the id it had (``mediapipe-1714-...``).
    """
    names = {p if isinstance(p, str) else p.name for p in parts}
    unknown = sorted(names - set(PART))
    if unknown:
        raise SchemaError(f"unknown feature part(s) {unknown}; known: {', '.join(PART)}")
    columns = [c for p in LAYOUT if p.name in names for c in p.columns]
    digest = hashlib.sha256("\n".join(columns).encode()).hexdigest()[:12]
    return f"mediapipe-{len(columns)}-{digest}"


def _known_layouts() -> dict[str, tuple[Part, ...]]:
    """Every layout a dataset may have: all required parts, any of the optional ones."""
    optional = [p for p in LAYOUT if p.optional]
    out = {}
    for mask in range(1 << len(optional)):
        left_out = {p.name for k, p in enumerate(optional) if mask >> k & 1}
        parts = tuple(p for p in LAYOUT if p.name not in left_out)
        out[schema_id(parts)] = parts
    return out


#: Identifies this layout; stored in every dataset and model manifest.
SCHEMA_ID = schema_id(LAYOUT)
#: Schema id -> its parts, for every layout this sayhi reads.
KNOWN_SCHEMAS: dict[str, tuple[Part, ...]] = _known_layouts()


def parts_of(schema: str) -> tuple[Part, ...]:
    """The parts of a schema id this sayhi reads; SchemaError naming the known ones otherwise."""
    if schema not in KNOWN_SCHEMAS:
        raise SchemaError(f"unknown feature schema {schema!r}; this sayhi reads "
                          f"{', '.join(KNOWN_SCHEMAS)}")  # fmt: skip
    return KNOWN_SCHEMAS[schema]


def part_columns(names) -> np.ndarray:
    """Indices (in a full row) of the columns of the parts named."""
    return np.array([i for n in names for i in range(SLICES[n].start, SLICES[n].stop)], dtype=int)


def absent_columns(parts) -> np.ndarray:
    """Indices of the columns of every part *not* named in ``parts``."""
    return part_columns([p.name for p in LAYOUT if p.name not in set(parts)])


def with_absent(rows: np.ndarray, absent: np.ndarray) -> np.ndarray:
    """``rows`` with the columns ``absent`` set to 0.0 (a copy; ``rows`` itself if none)."""
    if not len(absent):
        return rows
    out = np.array(rows, dtype=np.float32)
    out[..., absent] = 0.0
    return out


def parts_with_values(rows: np.ndarray) -> tuple[str, ...]:
    """The parts with any non-zero value in full rows (N, N_FEATURES): those measured."""
    rows = np.asarray(rows).reshape(-1, N_FEATURES)
    return tuple(p.name for p in LAYOUT if np.any(rows[:, SLICES[p.name]] != 0))


def detection_flags(n: int, **flags) -> np.ndarray:
    """A ``detected`` array (n, len(PARTS)) from the flags given by name; the rest False."""
    unknown = sorted(set(flags) - set(PARTS))
    if unknown:
        raise SchemaError(f"unknown detection flag(s) {unknown}; known: {', '.join(PARTS)}")
    out = np.zeros((n, len(PARTS)), dtype=bool)
    for j, flag in enumerate(PARTS):
        if flag in flags:
            out[:, j] = flags[flag]
    return out


# Sanity of the layout itself, checked once at import.
assert len(set(FEATURE_COLUMNS)) == N_FEATURES
assert len(BLENDSHAPES) == 52 and len(POSE_LANDMARKS) == 33 and len(HAND_LANDMARKS) == 21

# Index helpers used by pure code (simulator, distance proxy, visibility rule).
POSE_SLICE = SLICES["pose"]
FACE_SLICE = SLICES["face"]
LEFT_HAND_SLICE = SLICES["left_hand"]
RIGHT_HAND_SLICE = SLICES["right_hand"]
BLENDSHAPE_SLICE = SLICES["blendshapes"]
AUDIO_SLICE = SLICES["audio"]


def pose_index(name: str) -> int:
    """Index of a pose landmark by its MediaPipe name (``"left_shoulder"`` → 11)."""
    return POSE_LANDMARKS.index(name)


def blendshape_index(name: str) -> int:
    """Column index of a blendshape in the feature vector."""
    return BLENDSHAPE_SLICE.start + BLENDSHAPES.index(name)


def as_float32(values: np.ndarray) -> np.ndarray:
    """Feature arrays are float32 everywhere (on disk, in models, live)."""
    return np.asarray(values, dtype=np.float32)
