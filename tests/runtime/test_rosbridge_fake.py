"""The tests' rosbridge server keeps the protocol (ROSBRIDGE_PROTOCOL.md), spoken to raw.

The messages are the specification's own shapes (sections 3.1.1 fragment,
3.2.1 advertise, 3.2.3 publish, 3.2.4 subscribe with fragment_size, 3.2.8
call_service, 3.2.9 service_response, and the status message), sent over a
plain WebSocket, so the stand-in the adapter is tested against is itself
checked against the specification.
"""

import json

import pytest
from rosbridge_fake import FakeRosbridge
from websockets.sync.client import connect


@pytest.fixture
def bridge():
    fake = FakeRosbridge()
    yield fake
    fake.close()


def _ws(bridge):
    return connect(f"ws://127.0.0.1:{bridge.port}", open_timeout=5)


def test_a_publish_sent_in_fragments_is_reassembled(bridge):
    publish = json.dumps({"op": "publish", "id": "p1", "topic": "/chatter",
                          "msg": {"data": "Hallo, wie geht es Ihnen heute?"}})  # fmt: skip
    parts = [publish[i : i + 16] for i in range(0, len(publish), 16)]
    with _ws(bridge) as ws:
        ws.send(json.dumps({"op": "advertise", "topic": "/chatter", "type": "std_msgs/String"}))
        for k, part in enumerate(parts):
            ws.send(json.dumps({"op": "fragment", "id": "f1", "data": part, "num": k,
                                "total": len(parts)}))  # fmt: skip
        ws.send(json.dumps({"op": "call_service", "id": "t", "service": "/rosapi/get_time"}))
        answer = json.loads(ws.recv(timeout=5))
    assert answer["op"] == "service_response" and answer["id"] == "t" and answer["result"]
    assert bridge.messages("/chatter") == [{"data": "Hallo, wie geht es Ihnen heute?"}]


def test_errors_are_status_messages_naming_the_request(bridge):
    with _ws(bridge) as ws:
        ws.send(json.dumps({"op": "publish", "id": "p9", "topic": "/nowhere", "msg": {}}))
        status = json.loads(ws.recv(timeout=5))
        assert (status["op"], status["level"], status["id"]) == ("status", "error", "p9")
        ws.send(json.dumps({"op": "advertise", "topic": "/a", "type": "std_msgs/String"}))
        ws.send(json.dumps({"op": "advertise", "id": "a2", "topic": "/a", "type": "std_msgs/Bool"}))
        status = json.loads(ws.recv(timeout=5))
        assert status["id"] == "a2" and "already has type std_msgs/String" in status["msg"]
        ws.send(json.dumps({"op": "call_service", "id": "s", "service": "/no/such"}))
        assert json.loads(ws.recv(timeout=5))["result"] is False


def test_a_subscription_with_fragment_size_gets_fragments_that_join_into_the_message(bridge):
    with _ws(bridge) as ws:
        ws.send(json.dumps({"op": "subscribe", "id": "s1", "topic": "/camera/image_raw/compressed",
                            "fragment_size": 50}))  # fmt: skip
        ws.send(json.dumps({"op": "call_service", "id": "t", "service": "/rosapi/get_time"}))
        ws.recv(timeout=5)  # subscribed by now: the server handles a connection in order
        msg = {"format": "jpeg", "data": "A" * 400}
        bridge.publish("/camera/image_raw/compressed", msg)
        first = json.loads(ws.recv(timeout=5))
        parts = [first] + [json.loads(ws.recv(timeout=5)) for _ in range(first["total"] - 1)]
    assert first["op"] == "fragment" and first["total"] > 1
    assert [p["num"] for p in parts] == list(range(first["total"]))
    whole = json.loads("".join(p["data"] for p in parts))
    assert whole == {"op": "publish", "topic": "/camera/image_raw/compressed", "msg": msg}
