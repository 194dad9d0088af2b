"""`sayhi run --robot rosbridge://...`: decisions, engagement and greetings over rosbridge."""

import json
import time

import pytest
from rosbridge_fake import FakeRosbridge

from sayhi.cli import main
from sayhi.runtime._rosbridge import ENGAGEMENT, engagement_level, person_id


@pytest.fixture
def bridge():
    fake = FakeRosbridge()
    yield fake
    fake.close()


def _log(log):
    out = []
    for path in sorted(log.glob("*/session.jsonl")):
        out += [(path.parent.name, json.loads(x)) for x in path.read_text().splitlines()]
    return out


def test_a_replayed_run_publishes_decisions_and_engagement_and_greets(sim_dataset, tiny_model,
                                                                       bridge, tmp_path, capsys):  # fmt: skip
    log = tmp_path / "log"
    code = main(["run", "--replay", str(sim_dataset), "--split", "test", "--model",
                 str(tiny_model), "--robot", bridge.url, "--greeting", "Hallo!",
                 "--log", str(log), "--listen-timeout", "1"])  # fmt: skip
    assert code == 0, capsys.readouterr().err[-2000:]
    records = _log(log)
    sessions = sorted({sid for sid, _ in records})
    assert len(sessions) == 4
    decided = [(sid, r["data"]) for sid, r in records if r["type"] == "timing_decision"]
    published = bridge.messages("/sayhi/decision")
    assert bridge.advertised["/sayhi/decision"] == "sayhi_msgs/msg/Decision"
    assert sorted((m["session_id"], m["frame"], m["action"]) for m in published) == sorted(
        (sid, d["frame"], d["action"]) for sid, d in decided)  # fmt: skip
    first = next(m for m in published if m["session_id"] == decided[0][0])
    assert first["score_wait"] == pytest.approx(decided[0][1]["scores"]["wait"])
    # ROS4HRI: each session's visitor is tracked while the session lasts, with an engagement
    tracked = [m["ids"] for m in bridge.messages("/humans/persons/tracked")]
    assert {i for ids in tracked for i in ids} == {person_id(s) for s in sessions}
    assert tracked[-1] == []
    for sid in sessions:
        topic = f"/humans/persons/{person_id(sid)}/engagement_status"
        assert bridge.advertised[topic] == "hri_msgs/msg/EngagementLevel"
        levels = [m["level"] for m in bridge.messages(topic)]
        assert levels[-1] == ENGAGEMENT["DISENGAGED"]
        assert set(levels) <= {ENGAGEMENT[k] for k in ("ENGAGING", "ENGAGED", "DISENGAGED")}
    said = [m["data"] for m in bridge.messages("/tts/say")]
    greeted = [r["data"]["text"] for _, r in records if r["type"] == "greeting"]
    assert greeted and said[: len(greeted)] == greeted == ["Hallo!"] * len(greeted)


def test_engagement_follows_the_decisions_and_the_session():
    assert engagement_level("timing_decision", {"action": "wait"}) == ENGAGEMENT["ENGAGING"]
    assert engagement_level("timing_decision", {"action": "listen"}) == ENGAGEMENT["ENGAGED"]
    assert engagement_level("commit", {"action": "greet"}) == ENGAGEMENT["ENGAGED"]
    assert engagement_level("session_end", {}) == ENGAGEMENT["DISENGAGED"]
    assert engagement_level("latency", {}) is None
    assert person_id("3d882420-c8f8-4687") == "s3d882420"


def _compressed(rgb):
    import base64

    import cv2

    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    assert ok
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "camera"},
            "format": "png", "data": base64.b64encode(buf.tobytes()).decode()}  # fmt: skip


def _raw(rgb):
    import base64

    h, w = rgb.shape[:2]
    return {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "camera"}, "height": h,
            "width": w, "encoding": "rgb8", "is_bigendian": 0, "step": 3 * w,
            "data": base64.b64encode(rgb.tobytes()).decode()}  # fmt: skip


@pytest.mark.parametrize(("topic", "encode"), [("/camera/image_raw/compressed", _compressed),
                                                ("/camera/image_raw", _raw)])  # fmt: skip
def test_a_ros_camera_topic_is_a_camera_in_fragments(bridge, topic, encode):
    from runtime_helpers import CARPHONE

    from sayhi.errors import VideoError
    from sayhi.features.video import VideoReader
    from sayhi.runtime.sources import CameraSource

    with VideoReader(CARPHONE) as video:
        frames = [rgb for k, _, rgb in video if k < 3]
    bridge.fragment_size = 4000  # a frame is tens of kB: the bridge sends it in fragments
    camera = CameraSource(f"{bridge.url}/{topic.lstrip('/')}")
    camera.start()
    deadline = time.monotonic() + 5
    while topic not in bridge.subscribed() and time.monotonic() < deadline:
        time.sleep(0.01)
    try:
        for rgb in frames:
            bridge.publish(topic, encode(rgb))
            frame = camera.read()
            assert (frame.rgb == rgb).all()
        with pytest.raises(VideoError, match="gave no frame within"):
            camera.read()
    finally:
        camera.close()


def test_a_camera_without_a_bridge_is_one_clear_error():
    from sayhi.errors import VideoError
    from sayhi.runtime.sources import CameraSource

    with pytest.raises(VideoError, match=r"could not be opened \(no rosbridge within 0.5 s\)"):
        CameraSource("rosbridge://127.0.0.1:9/camera/image_raw", timeout_s=0.5)
