"""The schema as a list of parts: ids from the parts, older layouts, the audio part."""

import numpy as np
import pytest

from sayhi import schema
from sayhi.errors import SchemaError

#: The id every dataset and model had before the schema was made of parts
#: (and before the audio part): older datasets carry it.
MEDIAPIPE_1714 = "mediapipe-1714-26acdc295e15"


def test_the_layout_before_the_audio_part_keeps_its_id():
    older = [p for p in schema.LAYOUT if not p.optional]
    assert schema.schema_id(older) == MEDIAPIPE_1714
    assert schema.parts_of(MEDIAPIPE_1714) == tuple(older)
    assert schema.SCHEMA_ID != MEDIAPIPE_1714  # the audio part changes the full id
    assert schema.SCHEMA_ID == f"mediapipe-{schema.N_FEATURES}-" + schema.SCHEMA_ID[-12:]
    assert set(schema.KNOWN_SCHEMAS) == {schema.SCHEMA_ID, MEDIAPIPE_1714}


def test_an_id_depends_on_the_parts_not_on_their_order_and_an_unknown_part_is_refused():
    names = [p.name for p in schema.LAYOUT]
    assert schema.schema_id(reversed(names)) == schema.schema_id(names) == schema.SCHEMA_ID
    with pytest.raises(SchemaError, match="unknown feature part.*'voice'"):
        schema.schema_id([*names, "voice"])
    with pytest.raises(SchemaError, match="unknown feature schema 'mediapipe-1682-x'"):
        schema.parts_of("mediapipe-1682-x")


def test_slices_flags_and_indices_come_from_the_parts():
    at = 0
    for p in schema.LAYOUT:
        assert schema.SLICES[p.name] == slice(at, at + p.count)
        assert schema.FEATURE_COLUMNS[schema.SLICES[p.name]] == p.columns
        at += p.count
    assert at == schema.N_FEATURES
    assert schema.PARTS["face"] == schema.FACE_COLUMNS + schema.BLENDSHAPE_COLUMNS  # one flag
    assert schema.DETECTION_COLUMNS[-1] == "audio_detected"
    idx = schema.part_columns(["audio"])
    assert [schema.FEATURE_COLUMNS[i] for i in idx] == list(schema.AUDIO_COLUMNS)


def test_detection_flags_and_parts_with_values():
    flags = schema.detection_flags(3, pose=[True, False, True], audio=True)
    assert flags.shape == (3, len(schema.PARTS))
    assert flags[:, 0].tolist() == [True, False, True] and flags[:, -1].all()
    assert not flags[:, 1:-1].any()
    with pytest.raises(SchemaError, match="unknown detection flag"):
        schema.detection_flags(1, blendshapes=True)
    rows = np.zeros((2, schema.N_FEATURES), np.float32)
    assert schema.parts_with_values(rows) == ()
    rows[1, schema.AUDIO_SLICE.start] = 0.2
    rows[0, schema.BLENDSHAPE_SLICE.start] = 0.1
    assert schema.parts_with_values(rows) == ("blendshapes", "audio")


def test_audio_columns_are_the_newest_probability_and_max_mean_over_1_and_3_s():
    ends = np.arange(1, 201) * 0.032  # 200 chunks of 32 ms: 6.4 s
    probs = np.zeros(200)
    probs[(ends > 4.0) & (ends <= 4.5)] = 0.9  # speech from 4.0 to 4.5 s
    probs[-1] = 0.3
    now = 6.4 + 1e-6
    got = schema.audio_features(ends, probs, now)
    assert got.dtype == np.float32 and got.shape == (len(schema.AUDIO_COLUMNS),)
    in_1s = probs[ends > now - 1.0]
    in_3s = probs[ends > now - 3.0]
    assert got[0] == pytest.approx(0.3)
    assert got[1:3].tolist() == pytest.approx([in_1s.max(), in_1s.mean()])
    assert got[1] == pytest.approx(0.3)  # the speech is older than 1 s
    assert got[3:5].tolist() == pytest.approx([0.9, in_3s.mean()])
    # chunks after `now` are not seen; before any chunk everything is 0
    assert schema.audio_features(ends, probs, 4.2)[0] == pytest.approx(0.9)
    assert schema.audio_features(ends, probs, 0.01).tolist() == [0.0] * 5
