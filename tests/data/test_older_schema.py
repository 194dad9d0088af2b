"""Datasets of an older schema (without a part added since) load with the part absent."""

import dataclasses
import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from sayhi.data import DatasetInfo, open_dataset, write_dataset
from sayhi.errors import DatasetError
from sayhi.schema import (
    AUDIO_COLUMNS,
    AUDIO_SLICE,
    FEATURE_COLUMNS,
    KNOWN_SCHEMAS,
    LAYOUT,
    PARTS,
    SCHEMA_ID,
    schema_id,
)

OLDER = schema_id([p for p in LAYOUT if p.name != "audio"])  # the layout before audio


def _without_audio(inters):
    out = []
    for inter in inters:
        x = inter.features.copy()
        x[:, AUDIO_SLICE] = 0.0
        out.append(dataclasses.replace(inter, features=x, detected=None))
    return out


def test_an_older_dataset_is_written_and_read_without_the_part_and_says_so(tmp_path, interactions):
    inters = _without_audio(interactions)
    root = write_dataset(tmp_path / "old", inters, DatasetInfo(schema_id=OLDER))
    names = pq.ParquetFile(root / "interactions" / "int-003.parquet").schema_arrow.names
    # on disk exactly the layout of before: its 4 flags and its 1714 feature columns
    assert len(names) == 3 + 4 + 1714 and not set(names) & {*AUDIO_COLUMNS, "audio_detected"}
    notes = []
    ds = open_dataset(root, notice=notes.append)
    assert ds.parts == tuple(p.name for p in KNOWN_SCHEMAS[OLDER])
    assert len(notes) == 1 and "\n" not in notes[0]
    assert "without the part(s) audio" in notes[0] and str(root) in notes[0]
    back = ds.interaction("int-003")
    assert back.features.shape == (40, len(FEATURE_COLUMNS))
    assert np.array_equal(back.features, inters[3].features)
    assert not back.features[:, AUDIO_SLICE].any()
    assert not back.detected[:, list(PARTS).index("audio")].any()
    assert np.array_equal(back.detected[:, :-1], inters[3].detected[:, :-1])


def test_a_full_schema_dataset_keeps_its_audio_and_gives_no_note(tmp_path, interactions):
    root = write_dataset(tmp_path / "new", interactions, DatasetInfo())
    notes = []
    ds = open_dataset(root, notice=notes.append)
    assert notes == [] and ds.info.schema_id == SCHEMA_ID
    back = ds.interaction("int-003")
    assert np.array_equal(back.features, interactions[3].features)
    assert back.features[:, AUDIO_SLICE].any()  # positive control: the part is read
    assert back.detected[:, list(PARTS).index("audio")].all()


def test_values_in_a_part_the_schema_lacks_are_refused_when_written(tmp_path, interactions):
    with pytest.raises(DatasetError, match="values in feature part.s. audio, which this dataset"):
        write_dataset(tmp_path / "old", interactions, DatasetInfo(schema_id=OLDER))
    assert not (tmp_path / "old").exists()


def _rewrite(path, table):
    pq.write_table(table, path)


def test_inconsistent_columns_and_unknown_parts_are_refused_naming_the_file(tmp_path, interactions):
    old = write_dataset(tmp_path / "old", _without_audio(interactions),
                        DatasetInfo(schema_id=OLDER))  # fmt: skip
    new = write_dataset(tmp_path / "new", interactions, DatasetInfo())
    # an older dataset whose table has the audio columns: not the schema it claims
    with_audio = pq.read_table(new / "interactions" / "int-001.parquet")
    _rewrite(old / "interactions" / "int-001.parquet", with_audio)
    with pytest.raises(DatasetError) as err:
        open_dataset(old)
    msg = str(err.value)
    assert "\n" not in msg and "int-001.parquet': unexpected column(s) audio_detected" in msg
    # a full-schema dataset whose table lacks the audio part
    table = pq.read_table(new / "interactions" / "int-002.parquet")
    _rewrite(new / "interactions" / "int-002.parquet",
             table.drop_columns([*AUDIO_COLUMNS, "audio_detected"]))  # fmt: skip
    # and one with a column of a part this sayhi does not know
    table = pq.read_table(new / "interactions" / "int-004.parquet")
    _rewrite(new / "interactions" / "int-004.parquet",
             table.append_column("voice_energy", table.column("audio_voice_p")))  # fmt: skip
    with pytest.raises(DatasetError) as err:
        open_dataset(new)
    msg = str(err.value)
    assert "2 problem(s)" in msg
    assert "int-002.parquet': missing column(s) audio_detected, audio_voice_p" in msg
    assert "int-004.parquet': unexpected column(s) voice_energy" in msg


def test_an_unknown_schema_id_is_refused_with_the_known_ones(tmp_path, interactions):
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    info = json.loads((root / "info.json").read_text())
    info["schema_id"] = "mediapipe-1720-0123456789ab"
    (root / "info.json").write_text(json.dumps(info))
    with pytest.raises(DatasetError, match="schema_id is 'mediapipe-1720-0123456789ab', not a "
                                           "feature schema this sayhi reads"):  # fmt: skip
        open_dataset(root)


def test_adding_to_an_older_dataset_keeps_its_layout(tmp_path, interactions):
    from sayhi.data import DatasetWriter

    inters = _without_audio(interactions)
    root = write_dataset(tmp_path / "old", inters[:4], DatasetInfo(schema_id=OLDER))
    writer = DatasetWriter(root, DatasetInfo())  # e.g. `sayhi extract` resuming into it
    assert writer.info.schema_id == OLDER
    writer.add(inters[4])
    with pytest.raises(DatasetError, match="values in feature part.s. audio"):
        writer.add(interactions[5])  # the control: a row with audio values
    ds = open_dataset(root, notice=None)
    assert ds.info.schema_id == OLDER and len(ds) == 5
    assert np.array_equal(ds.interaction("int-004").features, inters[4].features)
