"""One person's landmarks as arrays → one feature row of the schema: pure, no MediaPipe.

The extractor finds a person's parts in that person's own crops (see
:mod:`sayhi.features._people`) and hands them here as plain arrays in frame
coordinates; this module only decides what a row looks like: what a missing
part is (zeros, its flag False), which face points are kept, the visibility
rule.

Hand convention
---------------
``left_hand`` is the hand at the pose's ``left_wrist``: the subject's own
left, the pose's anatomical convention. MediaPipe's handedness label is not
used (it guesses from the hand's look and was wrong for whole clips).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sayhi.schema import (
    BLENDSHAPE_SLICE,
    FACE_SLICE,
    LEFT_HAND_SLICE,
    N_FACE_POINTS,
    N_FEATURES,
    PARTS,
    POSE_SLICE,
    RIGHT_HAND_SLICE,
    VISIBILITY_THRESHOLD,
    apply_visibility_rule,
    schema_id,
)

__all__ = ["EXTRACTED_PARTS", "EXTRACTED_SCHEMA_ID", "PersonLandmarks", "build_row"]

#: The parts a video's landmarks fill (``sayhi extract`` reads no audio: that part is absent).
EXTRACTED_PARTS = ("pose", "face", "left_hand", "right_hand", "blendshapes")
#: The schema id of datasets ``sayhi extract`` writes.
EXTRACTED_SCHEMA_ID = schema_id(EXTRACTED_PARTS)

_PART_INDEX = {part: i for i, part in enumerate(PARTS)}


@dataclass(frozen=True)
class PersonLandmarks:
    """What was found of one person in one frame, as arrays in frame coordinates.

    Attributes
    ----------
    pose : ndarray (33, 4) or None
        x, y, z, visibility per landmark.
    face : ndarray (478, 3) or (468, 3), or None
    blendshapes : ndarray (52,) or None
        In ``BLENDSHAPES`` order.
    left_hand, right_hand : ndarray (21, 3) or None
        The hands at the pose's left and right wrist.
    """

    pose: np.ndarray | None = None
    face: np.ndarray | None = None
    blendshapes: np.ndarray | None = None
    left_hand: np.ndarray | None = None
    right_hand: np.ndarray | None = None


def build_row(
    person: PersonLandmarks, *, visibility_threshold: float = VISIBILITY_THRESHOLD
) -> tuple[np.ndarray, np.ndarray]:
    """One schema row and its detection flags from one person's landmarks.

    A part not found stays all 0.0 with its flag False; the visibility rule
    zeroes pose coordinates below ``visibility_threshold``; the face's 10
    iris points (MediaPipe gives 478) are dropped.

    Returns
    -------
    row : ndarray (N_FEATURES,), float32
    detected : ndarray (len(PARTS),), bool, in ``PARTS`` order
    """
    row = np.zeros(N_FEATURES, dtype=np.float32)
    detected = np.zeros(len(PARTS), dtype=bool)
    if person.pose is not None:
        row[POSE_SLICE] = np.asarray(person.pose, dtype=np.float32).reshape(-1)
        detected[_PART_INDEX["pose"]] = True
    if person.face is not None:
        mesh = np.asarray(person.face, dtype=np.float32)[:N_FACE_POINTS]
        row[FACE_SLICE] = mesh.reshape(-1)
        if person.blendshapes is not None:
            row[BLENDSHAPE_SLICE] = np.asarray(person.blendshapes, dtype=np.float32)
        detected[_PART_INDEX["face"]] = True
    for part, sl, points in (
        ("left_hand", LEFT_HAND_SLICE, person.left_hand),
        ("right_hand", RIGHT_HAND_SLICE, person.right_hand),
    ):
        if points is not None:
            row[sl] = np.asarray(points, dtype=np.float32).reshape(-1)
            detected[_PART_INDEX[part]] = True
    apply_visibility_rule(row, visibility_threshold)
    return row, detected
