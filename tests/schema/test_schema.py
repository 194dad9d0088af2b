import numpy as np
import pytest

from sayhi import schema
from sayhi.errors import SchemaError


def test_layout_is_its_parts_in_order_with_the_papers_face_only_count():
    assert schema.N_FEATURES == sum(p.count for p in schema.LAYOUT)
    assert schema.FEATURE_COLUMNS == tuple(c for p in schema.LAYOUT for c in p.columns)
    assert len(schema.POSE_COLUMNS) == 33 * 4
    assert len(schema.FACE_COLUMNS) == 468 * 3 == 1404  # the paper's "only facial"
    assert len(schema.HAND_COLUMNS) == 2 * 21 * 3
    # the MediaPipe parts are the layout before the audio part: 1714 columns
    mediapipe = [p for p in schema.LAYOUT if p.name != "audio"]
    assert sum(p.count for p in mediapipe) == 1714
    assert schema.PART["audio"].count == len(schema.AUDIO_COLUMNS) and schema.PART["audio"].optional
    assert schema.BLENDSHAPES[0] == "_neutral" and schema.BLENDSHAPES[-1] == "noseSneerRight"
    assert schema.FEATURE_COLUMNS[:5] == (
        "pose_nose_x",
        "pose_nose_y",
        "pose_nose_z",
        "pose_nose_v",
        "pose_left_eye_inner_x",
    )


def test_groups_select_their_columns_in_schema_order():
    face = schema.parse_groups("face")
    assert face.n_columns == len(schema.FACE_COLUMNS) and face.columns[0] == "face_000_x"
    combo = schema.parse_groups("blendshapes+pose")
    assert combo.n_columns == len(schema.BLENDSHAPES) + len(schema.POSE_COLUMNS)
    assert combo.columns[0] == "pose_nose_x"  # schema order, not spec order
    n = schema.N_FEATURES
    rows = np.arange(2 * n, dtype=np.float32).reshape(2, n)
    assert np.array_equal(schema.parse_groups("all").transform(rows), rows)
    with_distance = schema.parse_groups("all+distance").transform(rows)
    assert with_distance.shape == (2, n + len(schema.DISTANCE_COLUMNS))
    audio = schema.parse_groups("audio").transform(rows)
    assert np.array_equal(audio, rows[:, schema.AUDIO_SLICE])


def test_unknown_group_names_the_known_ones():
    with pytest.raises(SchemaError, match="unknown feature group 'mouth'.*face"):
        schema.parse_groups("face+mouth")


def test_visibility_rule_zeroes_low_visibility_coordinates_and_keeps_visibility():
    row = np.ones((1, schema.N_FEATURES), dtype=np.float32)
    row[0, 3] = 0.4  # nose visibility
    row[0, 7] = 0.5  # left_eye_inner visibility: at the threshold, kept
    schema.apply_visibility_rule(row)
    assert row[0, :4].tolist() == [0, 0, 0, pytest.approx(0.4)]
    assert row[0, 4:8].tolist() == [1, 1, 1, 0.5]
    assert np.all(row[0, schema.POSE_SLICE.stop :] == 1)


def test_distance_proxy_falls_with_body_size_and_is_far_when_nobody_is_seen():
    rows = np.zeros((3, schema.N_FEATURES), dtype=np.float32)
    for r, width in ((0, 0.1), (1, 0.2)):
        p = rows[r, schema.POSE_SLICE].reshape(33, 4)
        p[11, :2] = (0.5 - width / 2, 0.4)
        p[12, :2] = (0.5 + width / 2, 0.4)
        rows[r, schema.POSE_SLICE] = p.ravel()
    d = schema.distance_features(rows, schema.DistanceOptions(hfov_deg=90.0))
    # fx = 0.5 at 90 degrees: d = 0.5 * 0.40 / width
    assert d[0, 0] == pytest.approx(2.0, rel=1e-5)
    assert d[1, 0] == pytest.approx(1.0, rel=1e-5)
    assert d[0, 3] == pytest.approx(2.0, rel=1e-5)  # median over the one part present
    assert d[2].tolist() == [8.0, 8.0, 8.0, 8.0]


def test_distance_proxy_is_the_median_of_the_parts_present_row_by_row():
    rng = np.random.default_rng(0)
    rows = np.zeros((400, schema.N_FEATURES), dtype=np.float32)
    pose = rows[:, schema.POSE_SLICE].reshape(400, 33, 4)
    face = rows[:, schema.FACE_SLICE].reshape(400, 468, 3)
    spots = {11: (0.35, 0.4), 12: (0.65, 0.4), 23: (0.4, 0.8), 24: (0.6, 0.8)}
    for i, xy in spots.items():  # shoulders and hips (none clipped), each missing in some rows
        pose[:, i, :2] = (xy + rng.uniform(-0.05, 0.05, (400, 2))) * (rng.random((400, 1)) > 0.3)
    face[:, 234, :2], face[:, 454, :2] = (0.45, 0.3), (0.55, 0.3)
    face[rng.random(400) < 0.3] = 0
    rows[:, schema.POSE_SLICE] = pose.reshape(400, -1)
    rows[:, schema.FACE_SLICE] = face.reshape(400, -1)
    opts = schema.DistanceOptions()
    parts = schema.distance_features(rows, opts)[:, :3]
    absent = parts == opts.max_m
    expect = [np.median(p[~a]) if (~a).any() else opts.max_m
              for p, a in zip(parts, absent, strict=True)]  # fmt: skip
    assert np.allclose(schema.distance_m(rows, opts), expect, atol=1e-6)
    one_by_one = np.concatenate([schema.distance_m(r[None], opts) for r in rows])
    assert np.array_equal(one_by_one, schema.distance_m(rows, opts))
