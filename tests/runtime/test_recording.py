"""Recorded sessions -> a dataset that ``sayhi train`` accepts; the label rule; retention."""

from __future__ import annotations

import datetime as dt
import json

import numpy as np
import pytest

from sayhi.cli import main
from sayhi.data import open_dataset
from sayhi.errors import DatasetError
from sayhi.runtime import Record
from sayhi.runtime.recording import LabelRule, SessionLog, prune_sessions, session_interaction
from sayhi.schema import (
    AUDIO_SLICE,
    BASE_PARTS,
    LAYOUT,
    N_FEATURES,
    POSE_SLICE,
    SCHEMA_ID,
    SLICES,
)


def _row(shoulder_px: float) -> np.ndarray:
    """A frame whose only content is two shoulders ``shoulder_px`` (normalised x) apart."""
    row = np.zeros(N_FEATURES, dtype=np.float32)
    pose = np.zeros((33, 4), dtype=np.float32)
    pose[11] = [0.5 - shoulder_px / 2, 0.5, 0, 1]
    pose[12] = [0.5 + shoulder_px / 2, 0.5, 0, 1]
    row[POSE_SLICE] = pose.reshape(-1)
    return row


def _write_session(root, sid, widths, events):
    log = SessionLog(root, {"station_id": "s"})
    log(Record("session_start", {"t": 0.0}, sid))
    for k, w in enumerate(widths):
        log(Record("timing_decision", {"frame": k, "t": round(0.1 * (k + 1), 3), "action": "wait"},
                   sid))  # fmt: skip
        log.frame(sid, _row(w))
    for type_, data in events:
        log(Record(type_, data, sid))
    log(Record("session_end", {"reason": "user_left", "t": 9.9}, sid))
    log.close()
    return root / sid


def test_the_label_rule_waits_while_far_then_labels_by_who_spoke_first(tmp_path):
    # shoulders 0.05 wide -> far (about 5.7 m by the proxy); 0.2 wide -> about 1.4 m
    widths = [0.05] * 8 + [0.2] * 12 + [0.2] * 10
    folder = _write_session(tmp_path, "a", widths, [
        ("user_speech", {"speaking": True, "t": 2.05}),
        ("heard", {"t": 2.8}),
        ("greeting", {"opener": "user", "t": 2.8, "text": "Hallo!"}),
    ])  # fmt: skip
    inter = session_interaction(folder)
    assert inter.meta["opener"] == "user"
    assert inter.meta["utterance_s"] == 1.95  # rounded to the ms (it was 1.9499999999999997)
    # frames up to the speech onset only (t <= 2.05: 20 frames), wait while far
    assert list(inter.labels) == ["wait"] * 8 + ["listen"] * 12
    robot = _write_session(
        tmp_path, "b", widths, [("greeting", {"opener": "robot", "t": 1.5, "text": "Hi"})]
    )
    assert list(session_interaction(robot).labels) == ["wait"] * 8 + ["speak"] * 7
    assert session_interaction(robot, LabelRule(close_m=1.0)).labels.tolist() == ["wait"] * 15


def test_a_session_without_an_opening_is_left_out_and_a_broken_one_is_named(tmp_path):
    assert session_interaction(_write_session(tmp_path, "c", [0.2] * 30, [])) is None
    broken = _write_session(
        tmp_path, "d", [0.2] * 30, [("greeting", {"opener": "robot", "t": 2.0})]
    )
    with (broken / "features.f32").open("ab") as f:
        f.write(b"\0\0")
    with pytest.raises(DatasetError, match=f"not a multiple of {N_FEATURES} float32 rows"):
        session_interaction(broken)


def test_a_session_recorded_before_the_audio_part_reads_with_it_absent(tmp_path):
    widths = [0.05] * 8 + [0.2] * 12
    events = [("greeting", {"opener": "robot", "t": 1.5, "text": "Hi"})]
    new = session_interaction(_write_session(tmp_path / "new", "a", widths, events))
    old = _write_session(tmp_path / "old", "a", widths, events)
    meta = json.loads((old / "meta.json").read_text())
    assert meta.pop("schema_id") == SCHEMA_ID  # what a session records now
    (old / "meta.json").write_text(json.dumps(meta))  # as an older sayhi wrote it
    rows = np.fromfile(old / "features.f32", np.float32).reshape(-1, N_FEATURES)
    base = [p for p in LAYOUT if p.name in BASE_PARTS]
    np.concatenate([rows[:, SLICES[p.name]] for p in base], axis=1).tofile(old / "features.f32")
    assert (old / "features.f32").stat().st_size == 4 * len(rows) * sum(p.count for p in base)
    back = session_interaction(old)
    assert np.array_equal(back.features, new.features) and not back.features[:, AUDIO_SLICE].any()
    assert list(back.labels) == list(new.labels)
    (old / "meta.json").write_text(json.dumps({**meta, "schema_id": SCHEMA_ID}))  # the control
    with pytest.raises(DatasetError, match=f"not a multiple of {N_FEATURES} float32 rows"):
        session_interaction(old)


def test_recorded_replays_become_a_dataset_that_sayhi_train_accepts(replayed, tmp_path, capsys):
    import shutil

    shutil.copytree(replayed.log, tmp_path / "log")
    code = main(["dataset", "from-sessions", str(tmp_path / "log"), "--out", str(tmp_path / "ds"),
                 "--n-test", "2"])  # fmt: skip
    out = capsys.readouterr().out
    assert code == 0, out
    ds = open_dataset(tmp_path / "ds")
    assert 5 <= len(ds) <= 10 and sorted(ds.manifest["split"].value_counts()) == [2, len(ds) - 2]
    labels = set(np.concatenate([i.labels for i in ds.interactions()]))
    assert labels <= {"wait", "listen", "speak"} and "wait" in labels
    for inter in ds.interactions():  # the opener recorded is the one the labels say
        close = set(inter.labels) - {"wait"}
        assert close <= {"listen" if inter.meta["opener"] == "user" else "speak"}
    code = main(["train", str(tmp_path / "ds"), "--out", str(tmp_path / "m"), "--forecaster",
                 "zero", "--action", "rf"])  # fmt: skip
    assert code == 0, capsys.readouterr()
    from sayhi.timing import load_policy

    policy = load_policy(tmp_path / "m")
    assert policy.step(ds.interaction(ds.ids[0]).features[0]).action in ("wait", "listen", "speak")


def test_retention_and_erasure_remove_session_folders(tmp_path):
    for sid in ("old", "new", "erased"):
        _write_session(tmp_path, sid, [0.2] * 12, [])
    meta = tmp_path / "old" / "meta.json"
    m = json.loads(meta.read_text())
    m["started_at"] = (dt.datetime.now(dt.UTC) - dt.timedelta(days=40)).isoformat()
    meta.write_text(json.dumps(m))
    removed = prune_sessions(
        tmp_path,
        retention_days=30,
        exists=lambda sid: {"erased": False, "new": None}.get(sid, True),
    )
    assert sorted(removed) == ["erased", "old"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new"]
