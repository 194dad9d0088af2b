"""The paper's pre-processing checks on synthetic frames (pure)."""

import numpy as np
import pytest

from sayhi.errors import ConfigError
from sayhi.features import CheckOptions, run_checks
from sayhi.schema import FACE_SLICE, N_FEATURES, PARTS, POSE_SLICE, distance_m


def _frames(n=30, *, shoulder_width=0.1, vis=0.9):
    rows = np.zeros((n, N_FEATURES), dtype=np.float32)
    pose = np.zeros((33, 4), dtype=np.float32)
    pose[:, :2] = 0.5
    pose[:, 3] = vis
    pose[11, 0], pose[12, 0] = 0.5 - shoulder_width / 2, 0.5 + shoulder_width / 2
    pose[23, :2], pose[24, :2] = (0.47, 0.7), (0.53, 0.7)
    rows[:, POSE_SLICE] = pose.reshape(-1)
    rows[:, FACE_SLICE] = 0.5
    det = np.zeros((n, len(PARTS)), dtype=bool)
    det[:, :2] = True
    return rows, det


def _by_name(results):
    return {r.name: r for r in results}


def test_a_far_single_fully_visible_user_passes():
    rows, det = _frames(shoulder_width=0.08)  # ~3.5 m with a 70° camera
    res = _by_name(run_checks(rows, det, np.ones(len(rows), int), CheckOptions()))
    assert all(r.passed for r in res.values()), res


def test_two_people_fail_single_user_with_the_fraction():
    rows, det = _frames()
    people = np.ones(len(rows), int)
    people[:6] = 2
    res = _by_name(run_checks(rows, det, people, CheckOptions()))
    assert not res["single_user"].passed and "20%" in res["single_user"].reason


def test_hidden_hips_fail_fully_visible_and_name_the_landmark():
    rows, det = _frames()
    pose = rows[:, POSE_SLICE].reshape(len(rows), 33, 4)
    pose[:, 23, 3] = 0.1
    rows[:, POSE_SLICE] = pose.reshape(len(rows), -1)
    res = _by_name(run_checks(rows, det, np.ones(len(rows), int), CheckOptions()))
    assert not res["fully_visible"].passed and "left_hip" in res["fully_visible"].reason
    relaxed = CheckOptions(visible_landmarks=("nose", "left_shoulder", "right_shoulder"))
    assert _by_name(run_checks(rows, det, np.ones(len(rows), int), relaxed))["fully_visible"].passed


def test_user_close_at_the_start_fails_entrance_check():
    rows, det = _frames(shoulder_width=0.5)  # shoulders fill half the image: near
    opts = CheckOptions()
    res = _by_name(run_checks(rows, det, np.ones(len(rows), int), opts))
    # the reason gives the median distance proxy of the opening window against the limit
    n = round(opts.start_window_s * 10)
    near = float(np.median(distance_m(rows[:n][det[:n].any(axis=1)])))
    assert near < opts.entrance_min_m
    assert not res["entrance_at_start"].passed
    assert res["entrance_at_start"].reason == (
        f"user at about {near:.1f} m in the first {opts.start_window_s:g} s "
        f"(< {opts.entrance_min_m:g} m entrance distance)"
    )
    lax = CheckOptions(entrance_min_m=0.1, enabled=("entrance_at_start",))
    assert run_checks(rows, det, np.ones(len(rows), int), lax)[0].passed


def test_nobody_at_the_start_counts_as_entering():
    rows, det = _frames()
    det[:10] = False
    rows[:10] = 0
    res = _by_name(run_checks(rows, det, np.ones(len(rows), int), CheckOptions()))
    assert res["entrance_at_start"].passed


def test_bad_check_options():
    with pytest.raises(ConfigError, match="unknown check"):
        CheckOptions(enabled=("alone",))
    with pytest.raises(ConfigError, match="unknown pose landmark"):
        CheckOptions(visible_landmarks=("tail",))
    with pytest.raises(ConfigError, match="must be in"):
        CheckOptions(max_multi_person_fraction=2)
