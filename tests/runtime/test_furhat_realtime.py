"""The Furhat Realtime API robot against a fake Realtime API on 127.0.0.1 (real client)."""

from __future__ import annotations

import threading

import pytest
from furhat_fakes import WAIT_S, FakeRealtimeFurhat, wait_event

from sayhi.errors import ConfigError, RobotError
from sayhi.runtime import open_robot


@pytest.fixture
def fake():
    server = FakeRealtimeFurhat()
    yield server
    server.close()


@pytest.fixture
def robot(fake):
    robot = open_robot(fake.url)
    robot.connect()
    yield robot
    robot.close()


def test_actions_reach_the_realtime_api_as_documented(fake, robot):
    robot.attend(None)
    robot.attend("user-3")
    robot.led((10, 11, 255))
    robot.gesture("Nod")
    robot.say("Good afternoon!")
    robot.stop_speaking()
    robot.stop_listening()
    fake.wait_for("request.listen.stop")
    assert fake.errors == []
    requests = {}
    for request in fake.requests:
        requests.setdefault(request["type"], []).append(request)
    assert [r["user_id"] for r in requests["request.attend.user"]] == ["closest", "user-3"]
    assert [r["color"] for r in requests["request.led.set"]] == ["#0A0BFF"]
    assert requests["request.gesture.start"][0]["name"] == "Nod"
    speak = requests["request.speak.text"][0]
    assert (speak["text"], speak["abort"]) == ("Good afternoon!", False)
    assert "request.speak.stop" in requests
    assert fake.kinds()[:2] == ["request.auth", "request.users.start"]


def test_listening_configures_the_language_once_and_hears_the_visitor(fake, robot):
    robot.listen("de")
    fake.wait_for("request.listen.start")
    fake.user_says("Moin!")
    events = wait_event(robot, "heard")
    assert [e.kind for e in events if e.kind != "connected"] == ["user_speaking", "heard"]
    assert (events[-1].text, events[-1].language) == ("Moin!", "de-DE")
    robot.listen("de")
    fake.wait_for("request.listen.start", 2)
    fake.silence()
    wait_event(robot, "user_silent")
    configs = fake.wait_for("request.listen.config")
    assert [c["languages"] for c in configs] == [["de-DE"]]  # not sent again for the same language
    starts = fake.wait_for("request.listen.start")
    assert starts[0]["stop_user_end"] is True and starts[0]["stop_robot_start"] is True
    assert fake.errors == []


def test_a_say_before_a_listen_reaches_the_robot_first(fake, robot):
    robot.say("Good evening!", "en")  # waits for response.voice.status on the loop
    robot.listen("en")
    fake.wait_for("request.listen.start")
    kinds = [k for k in fake.kinds() if k in ("request.speak.text", "request.listen.start")]
    assert kinds == ["request.speak.text", "request.listen.start"]
    assert fake.wait_for("request.voice.config")[0]["language"] == "en-US"


def test_speech_done_comes_with_response_speak_end():
    fake = FakeRealtimeFurhat(hold_speech=True)
    robot = open_robot(fake.url)
    try:
        robot.connect()
        robot.poll()
        robot.say("Servus!")
        fake.wait_for("request.speak.text")
        assert robot.poll() == []  # still talking
        fake.finish_speech()
        done = [e for e in wait_event(robot, "speech_done") if e.kind == "speech_done"]
        assert [e.text for e in done] == ["Servus!"]
    finally:
        robot.close()
        fake.close()


def test_no_call_waits_for_a_slow_robot(fake, robot):
    # The connection's own users.start first: held, it would hold the answers
    # to every later request (a race seen on a loaded machine).
    fake.wait_for("request.users.start")
    fake.hold()
    finished = threading.Event()

    def calls():
        robot.say("Hallo!", "de")  # request.voice.config awaits an answer the robot holds
        robot.listen("de")
        robot.led((1, 2, 3))
        robot.gesture("Nod")
        robot.stop_speaking()
        robot.stop_listening()
        robot.poll()
        finished.set()

    caller = threading.Thread(target=calls, daemon=True)
    caller.start()
    assert finished.wait(WAIT_S), "a call waited for the robot"
    assert fake.wait_for("request.voice.config") and not fake.released.is_set()
    fake.release()
    fake.wait_for("request.listen.stop")
    assert fake.errors == []


def test_the_users_in_view_come_from_response_users_data(fake, robot):
    fake.wait_for("request.users.start")
    fake.set_users([{"id": "4", "location": {"x": 0.1, "y": 0.0, "z": 1.1}}, {"id": "9"}])
    robot.gesture("Blink")  # any later event proves the users message was handled
    robot.say("x")
    wait_event(robot, "speech_done")
    assert robot.users() == ("4", "9")


def test_an_unreachable_robot_is_a_clear_robot_error(fake):
    port = fake.port
    fake.close()
    robot = open_robot(f"furhat-realtime://127.0.0.1:{port}", timeout_s=1.0)
    with pytest.raises(RobotError, match=rf"ws://127.0.0.1:{port}/v1/events is not reachable"):
        robot.connect()
    with pytest.raises(RobotError, match="not connected"):
        robot.say("Hallo")
    robot.close()


def test_a_refused_key_is_a_robot_error():
    fake = FakeRealtimeFurhat(auth_key="secret")
    try:
        with pytest.raises(RobotError, match="not reachable \\(Authentication failed"):
            open_robot(fake.url, auth_key="wrong").connect()
        good = open_robot(fake.url, auth_key="secret")
        good.connect()
        assert [r.get("key") for r in fake.wait_for("request.auth", 2)] == ["wrong", "secret"]
        good.close()
    finally:
        fake.close()


def test_a_robot_that_never_answers_auth_is_a_robot_error():
    fake = FakeRealtimeFurhat(answer_auth=False)
    try:
        with pytest.raises(RobotError, match="no answer"):
            open_robot(fake.url, timeout_s=0.3).connect()
    finally:
        fake.close()


def test_a_dropped_link_is_reported_and_connect_recovers(fake, robot):
    robot.poll()
    robot.listen()
    fake.wait_for("request.listen.start")
    fake.drop()
    events = wait_event(robot, "disconnected")
    assert [e.kind for e in events] == ["disconnected"]
    with pytest.raises(RobotError, match="call connect\\(\\) to retry"):
        robot.say("Hallo")
    with pytest.raises(RobotError, match="not reachable"):
        robot.connect()
    fake.restart()
    robot.connect()
    assert [e.kind for e in robot.poll()] == ["connected"]
    robot.say("Wieder da")
    assert fake.wait_for("request.speak.text")[-1]["text"] == "Wieder da"
    assert wait_event(robot, "speech_done")[-1].text == "Wieder da"


def test_a_bad_robot_url_or_option_is_a_config_error():
    with pytest.raises(ConfigError, match="furhat-realtime://HOST"):
        open_robot("furhat-realtime://:9000")
    with pytest.raises(ConfigError, match="furhat-realtime robot: .*volume"):
        open_robot("furhat-realtime://localhost", volume=3)
    with pytest.raises(ConfigError, match="timeout_s must be a positive number"):
        open_robot("furhat-realtime://localhost", timeout_s=0)
    with pytest.raises(ConfigError, match="heartbeat_s must be a positive number or None"):
        open_robot("furhat-realtime://localhost", heartbeat_s=0)
