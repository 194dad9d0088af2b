"""One person's landmark arrays → schema rows: placement, missing parts, visibility rule."""

import numpy as np
import pytest

from sayhi.features import PersonLandmarks, build_row
from sayhi.schema import (
    BLENDSHAPE_SLICE,
    FACE_SLICE,
    LEFT_HAND_SLICE,
    N_FEATURES,
    PARTS,
    POSE_SLICE,
    RIGHT_HAND_SLICE,
)


def _pose(offset=0.0, size=0.2, vis=0.9):
    rng = np.random.default_rng(0)
    xy = offset + size * rng.random((33, 2))
    return np.column_stack([xy, rng.normal(0, 0.1, 33), np.full(33, vis)]).astype(np.float32)


def _hand(x):
    return np.column_stack([np.full(21, x), np.linspace(0.2, 0.4, 21), np.zeros(21)])


def _flags(det) -> set:
    """The detection flags set (the extractor never sets ``audio``: it reads no sound)."""
    assert det.shape == (len(PARTS),)
    return {flag for flag, on in zip(PARTS, det.tolist(), strict=True) if on}


def test_nothing_found_gives_zero_row_and_no_flags():
    row, det = build_row(PersonLandmarks())
    assert row.shape == (N_FEATURES,) and row.dtype == np.float32
    assert not row.any() and not det.any() and det.shape == (len(PARTS),)


def test_face_keeps_the_first_468_points_and_blendshapes():
    face = np.random.default_rng(1).random((478, 3)).astype(np.float32)
    bs = np.linspace(0, 1, 52, dtype=np.float32)
    row, det = build_row(PersonLandmarks(face=face, blendshapes=bs))
    np.testing.assert_array_equal(row[FACE_SLICE], face[:468].reshape(-1))
    np.testing.assert_array_equal(row[BLENDSHAPE_SLICE], bs)
    assert _flags(det) == {"face"}
    assert not row[POSE_SLICE].any() and not row[LEFT_HAND_SLICE].any()


def test_visibility_rule_zeroes_low_visibility_pose_coordinates():
    pose = _pose()
    pose[5, 3] = 0.3
    row, det = build_row(PersonLandmarks(pose=pose))
    p = row[POSE_SLICE].reshape(33, 4)
    assert det[0]
    assert p[5, :3].tolist() == [0.0, 0.0, 0.0] and p[5, 3] == pytest.approx(0.3)
    np.testing.assert_allclose(p[6], pose[6])


def test_hands_go_to_the_slot_of_the_wrist_they_were_found_at():
    left, right = _hand(0.7), _hand(0.3)
    row, det = build_row(PersonLandmarks(left_hand=left, right_hand=right))
    np.testing.assert_array_equal(row[LEFT_HAND_SLICE], left.reshape(-1).astype(np.float32))
    np.testing.assert_array_equal(row[RIGHT_HAND_SLICE], right.reshape(-1).astype(np.float32))
    assert _flags(det) == {"left_hand", "right_hand"}


def test_one_hand_leaves_the_other_slot_zero():
    row, det = build_row(PersonLandmarks(right_hand=_hand(0.5)))
    assert _flags(det) == {"right_hand"}
    assert not row[LEFT_HAND_SLICE].any()
