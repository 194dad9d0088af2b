import numpy as np
import pytest

from sayhi import schema
from sayhi.errors import SchemaError


def test_layout_counts_1714_features_with_the_papers_face_only_count():
    assert schema.N_FEATURES == 1714
    assert len(schema.POSE_COLUMNS) == 132
    assert len(schema.FACE_COLUMNS) == 1404  # the paper's "only facial" (sum = 1404)
    assert len(schema.HAND_COLUMNS) == 126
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
    assert face.n_columns == 1404 and face.columns[0] == "face_000_x"
    combo = schema.parse_groups("blendshapes+pose")
    assert combo.n_columns == 52 + 132
    assert combo.columns[0] == "pose_nose_x"  # schema order, not spec order
    rows = np.arange(2 * 1714, dtype=np.float32).reshape(2, 1714)
    assert np.array_equal(schema.parse_groups("all").transform(rows), rows)
    assert schema.parse_groups("all+distance").transform(rows).shape == (2, 1718)


def test_unknown_group_names_the_known_ones():
    with pytest.raises(SchemaError, match="unknown feature group 'mouth'.*face"):
        schema.parse_groups("face+mouth")


def test_visibility_rule_zeroes_low_visibility_coordinates_and_keeps_visibility():
    row = np.ones((1, 1714), dtype=np.float32)
    row[0, 3] = 0.4  # nose visibility
    row[0, 7] = 0.5  # left_eye_inner visibility: at the threshold, kept
    schema.apply_visibility_rule(row)
    assert row[0, :4].tolist() == [0, 0, 0, pytest.approx(0.4)]
    assert row[0, 4:8].tolist() == [1, 1, 1, 0.5]
    assert np.all(row[0, 132:] == 1)


def test_distance_proxy_falls_with_body_size_and_is_far_when_nobody_is_seen():
    rows = np.zeros((3, 1714), dtype=np.float32)
    for r, width in ((0, 0.1), (1, 0.2)):
        p = rows[r, :132].reshape(33, 4)
        p[11, :2] = (0.5 - width / 2, 0.4)
        p[12, :2] = (0.5 + width / 2, 0.4)
        rows[r, :132] = p.ravel()
    d = schema.distance_features(rows, schema.DistanceOptions(hfov_deg=90.0))
    # fx = 0.5 at 90 degrees: d = 0.5 * 0.40 / width
    assert d[0, 0] == pytest.approx(2.0, rel=1e-5)
    assert d[1, 0] == pytest.approx(1.0, rel=1e-5)
    assert d[0, 3] == pytest.approx(2.0, rel=1e-5)  # median over the one part present
    assert d[2].tolist() == [8.0, 8.0, 8.0, 8.0]


def test_distance_proxy_is_the_median_of_the_parts_present_row_by_row():
    rng = np.random.default_rng(0)
    rows = np.zeros((400, 1714), dtype=np.float32)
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
