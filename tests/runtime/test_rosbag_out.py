"""`sayhi dataset to-rosbag`: recorded sessions out as a ROS 2 bag that rosbags reads back."""

import json
import shutil

import pytest

from sayhi.cli import main


def _read_back(bag):
    """Every message of a bag as (topic, msgtype, message), with the types the bag carries."""
    from rosbags.highlevel import AnyReader

    with AnyReader([bag]) as reader:  # no sayhi type store: the bag must describe itself
        return [(c.topic, c.msgtype, reader.deserialize(raw, c.msgtype))
                for c, _, raw in reader.messages()]  # fmt: skip


def _records(log):
    out = []
    for path in sorted(log.glob("*/session.jsonl")):
        out += [(path.parent.name, json.loads(line)) for line in path.read_text().splitlines()]
    return out


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_the_sessions_decisions_greetings_and_utterances_read_back(replayed, tmp_path, capsys,
                                                                   storage):  # fmt: skip
    bag = tmp_path / "sessions_bag"
    assert main(["dataset", "to-rosbag", str(replayed.log), "--out", str(bag),
                 "--storage", storage]) == 0  # fmt: skip
    assert capsys.readouterr().out.startswith(f"wrote '{bag}': ")
    got = _read_back(bag)
    records = _records(replayed.log)
    assert len(got) == len(records)
    kinds = {k: [(s, r["data"]) for s, r in records if r["type"] == k]
             for k in ("timing_decision", "greeting", "utterance", "commit")}  # fmt: skip
    decisions = [m for t, _, m in got if t == "/sayhi/decision"]
    assert len(decisions) == len(kinds["timing_decision"]) > 100
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in decisions]
    assert stamps == sorted(stamps)
    by_frame = {(m.session_id, m.frame, m.t): m for m in decisions}
    for session, data in kinds["timing_decision"]:
        m = by_frame[(session, data["frame"], data["t"])]
        assert (m.action, m.policy_action) == (data["action"], data["policy_action"])
        assert m.score_speak == pytest.approx(data["scores"]["speak"], rel=1e-6)
        assert m.__msgtype__ == "sayhi_msgs/msg/Decision"
    greetings = [(m.session_id, m.text, m.opener) for t, _, m in got if t == "/sayhi/greeting"]
    assert sorted(greetings) == sorted((s, d["text"], d["opener"]) for s, d in kinds["greeting"])
    assert greetings and all(text == "Hallo!" for _, text, _ in greetings)
    said = sorted((m.session_id, m.speaker, m.text) for t, _, m in got if t == "/sayhi/utterance")
    assert said == sorted((s, d["speaker"], d["text"]) for s, d in kinds["utterance"])
    assert any(speaker != "robot" for _, speaker, _ in said)
    events = [json.loads(m.data) for t, typ, m in got if t == "/sayhi/events"]
    assert {"session_start", "session_end"} <= {e["type"] for e in events}


def test_bad_input_is_one_line_and_writes_nothing(replayed, tmp_path, capsys):
    assert main(["dataset", "to-rosbag", str(tmp_path / "nope"), "--out", str(tmp_path / "b")]) == 2
    assert capsys.readouterr().err == f"error: log folder '{tmp_path / 'nope'}' does not exist\n"
    (tmp_path / "empty").mkdir()
    assert (
        main(["dataset", "to-rosbag", str(tmp_path / "empty"), "--out", str(tmp_path / "b")]) == 2
    )
    assert "holds no recorded session" in capsys.readouterr().err
    log = tmp_path / "log"
    shutil.copytree(replayed.log, log)
    first = sorted(log.glob("*/session.jsonl"))[0]
    first.write_text(first.read_text() + '{"n": 99, "data": {}}\n')
    assert main(["dataset", "to-rosbag", str(log), "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"'{first}', record " in err and "not a sayhi record" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty", "log"]
    (tmp_path / "b").mkdir()
    assert main(["dataset", "to-rosbag", str(replayed.log), "--out", str(tmp_path / "b")]) == 2
    assert "already exists; to-rosbag writes a new bag" in capsys.readouterr().err


def test_docs_ros_shows_the_message_definitions_the_bags_carry():
    from pathlib import Path

    from sayhi.runtime._ros_msgs import MSG_DEFS

    doc = (Path(__file__).parents[2] / "docs" / "ros.md").read_text(encoding="utf-8")
    for name, text in MSG_DEFS.items():
        assert f"`msg/{name.split('/')[-1]}.msg`:\n\n```\n{text}```" in doc
