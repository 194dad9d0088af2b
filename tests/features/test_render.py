"""The overlay drawing itself (pure, no video)."""

import numpy as np

from sayhi.features import draw_overlay
from sayhi.schema import FACE_SLICE, N_FEATURES, PARTS, POSE_SLICE


def _row():
    row = np.zeros(N_FEATURES, dtype=np.float32)
    pose = np.zeros((33, 4), dtype=np.float32)
    pose[11] = (0.3, 0.6, 0, 0.9)  # shoulders
    pose[12] = (0.7, 0.6, 0, 0.9)
    row[POSE_SLICE] = pose.reshape(-1)
    face = np.column_stack([np.linspace(0.4, 0.6, 468), np.linspace(0.2, 0.4, 468), np.zeros(468)])
    row[FACE_SLICE] = face.reshape(-1)
    return row


def test_nothing_detected_draws_nothing():
    frame = np.full((240, 320, 3), 40, np.uint8)
    out = draw_overlay(frame, _row(), np.zeros(len(PARTS), bool))
    np.testing.assert_array_equal(out, frame)


def test_skeleton_face_and_label_are_drawn_where_they_belong():
    frame = np.full((240, 320, 3), 40, np.uint8)
    out = draw_overlay(frame, _row(), np.array([True, True, False, False]), label="listen")
    changed = np.any(out != frame, axis=2)
    assert changed[144, 160]  # on the shoulder line (y = 0.6 * 240)
    assert changed[72, 160]  # on the face points (x 0.5, y 0.3)
    assert changed[:30, :120].any()  # the label text, top left
    assert not changed[200:, :].any()  # below the body: untouched
    assert np.all(frame == 40)  # the input is not modified
