"""The Furhat Remote API robot against a fake Remote API on 127.0.0.1 (real client)."""

from __future__ import annotations

import threading

import pytest
from furhat_fakes import WAIT_S, FakeRemoteFurhat, wait_event

from sayhi.errors import ConfigError, RobotError
from sayhi.runtime import open_robot


@pytest.fixture
def fake():
    server = FakeRemoteFurhat()
    yield server
    server.close()


@pytest.fixture
def robot(fake):
    robot = open_robot(fake.url, users_interval_s=None)
    robot.connect()
    yield robot
    robot.close()


def test_actions_reach_the_remote_api_as_documented(fake, robot):
    robot.attend(None)
    robot.attend("user-7")
    robot.led((255, 16, 0))
    robot.gesture("BigSmile")
    robot.say("Guten Tag!")
    fake.wait_for("/furhat/say")
    robot.stop_speaking()
    robot.stop_listening()
    calls = fake.wait_for("/furhat/listen/stop")
    assert fake.errors == []
    by_path = {}
    for call in fake.calls:
        by_path.setdefault(call.path, []).append(call.query)
    assert by_path["/furhat/attend"] == [{"user": "CLOSEST"}, {"userid": "user-7"}]
    assert by_path["/furhat/led"] == [{"red": "255", "green": "16", "blue": "0"}]
    assert by_path["/furhat/gesture"] == [{"name": "BigSmile", "blocking": "False"}]
    assert by_path["/furhat/say"] == [{"text": "Guten Tag!", "blocking": "True"}]
    assert "/furhat/say/stop" in by_path and calls


def test_heard_words_come_back_as_a_heard_event_in_the_asked_language(fake, robot):
    robot.listen("de")
    fake.wait_for("/furhat/listen")
    fake.user_says("moin moin")
    events = wait_event(robot, "heard")
    heard = [e for e in events if e.kind == "heard"]
    assert [(e.text, e.language) for e in heard] == [("moin moin", "de-DE")]
    assert fake.wait_for("/furhat/listen")[0].query == {"language": "de-DE"}
    # listen only listens: the LED and the attention are the station's (one of each per listen)
    assert fake.paths() == ["/furhat", "/furhat/listen"]
    assert fake.errors == []


def test_silence_is_user_silent_and_a_stopped_listen_hears_nothing(fake, robot):
    robot.listen()
    fake.wait_for("/furhat/listen")
    fake.user_says("SILENCE")
    events = wait_event(robot, "user_silent")
    assert not [e for e in events if e.kind == "heard"]
    robot.listen()
    fake.wait_for("/furhat/listen", 2)
    robot.stop_listening()
    fake.wait_for("/furhat/listen/stop")
    robot.say("Hallo")  # speech_done marks that the INTERRUPTED listen has been handled too
    fake.wait_for("/furhat/say")
    events = wait_event(robot, "speech_done")
    assert not [e for e in events if e.kind in ("heard", "user_silent")]


def test_a_say_stopped_before_it_was_sent_is_never_said():
    fake = FakeRemoteFurhat()
    robot = open_robot(fake.url, users_interval_s=None)
    try:
        robot.connect()
        fake.hold()  # the first say is stuck in the robot; the second waits behind it
        robot.say("eins")
        fake.wait_for("/furhat/say")
        robot.say("zwei")
        robot.stop_speaking()
        fake.release()
        fake.wait_for("/furhat/say/stop")
        robot.say("drei")
        fake.wait_for("/furhat/say", 2)
        assert [c.query["text"] for c in fake.calls if c.path == "/furhat/say"] == ["eins", "drei"]
        events = []
        while [e.text for e in events if e.kind == "speech_done"][-1:] != ["drei"]:
            events += wait_event(robot, "speech_done")
        # every say ends in one speech_done, the one never sent too (the loop waits for it)
        assert [e.text for e in events if e.kind == "speech_done"] == ["eins", "zwei", "drei"]
    finally:
        robot.close()
        fake.close()


def test_speech_done_comes_when_the_blocking_say_returns():
    fake = FakeRemoteFurhat(hold_speech=True)
    robot = open_robot(fake.url, users_interval_s=None)
    try:
        robot.connect()
        robot.poll()
        robot.say("Guten Morgen!")
        fake.wait_for("/furhat/say")
        assert [e.kind for e in robot.poll()] == []  # still talking
        fake.finish_speech()
        done = [e for e in wait_event(robot, "speech_done") if e.kind == "speech_done"]
        assert [e.text for e in done] == ["Guten Morgen!"]
    finally:
        robot.close()
        fake.close()


def test_no_call_waits_for_a_slow_robot(fake, robot):
    fake.hold()  # every request now waits until the test releases it
    finished = threading.Event()

    def calls():
        robot.say("Hallo!")
        robot.listen("de")
        robot.attend(None)
        robot.led((1, 2, 3))
        robot.gesture("Nod")
        robot.stop_speaking()
        robot.stop_listening()
        robot.poll()
        finished.set()

    caller = threading.Thread(target=calls, daemon=True)
    caller.start()
    assert finished.wait(WAIT_S), "a call waited for the robot"
    held = fake.wait_for("/furhat/listen")  # the robot is still holding requests
    assert held and not fake.released.is_set()
    fake.release()
    fake.wait_for("/furhat/listen/stop")
    assert fake.errors == []


def test_the_users_in_view_are_polled():
    fake = FakeRemoteFurhat()
    fake.users = [
        {
            "id": "u2",
            "rotation": {"x": 0, "y": 0, "z": 0},
            "location": {"x": 0.1, "y": 0, "z": 1.2},
        },
        {
            "id": "u5",
            "rotation": {"x": 0, "y": 0, "z": 0},
            "location": {"x": 0.5, "y": 0, "z": 2.0},
        },
    ]
    robot = open_robot(fake.url, users_interval_s=0.05)
    try:
        robot.connect()
        fake.wait_for("/furhat/users", 2)
        assert robot.users() == ("u2", "u5")
    finally:
        robot.close()
        fake.close()


def test_a_voice_is_chosen_per_language_when_configured():
    fake = FakeRemoteFurhat()
    robot = open_robot(fake.url, users_interval_s=None, voices={"en": "Matthew", "de": "Vicki"})
    try:
        robot.connect()
        robot.say("Good evening!", "en")
        robot.say("Guten Abend!", "de")
        robot.say("Wie geht's?", "de")
        fake.wait_for("/furhat/say", 3)
        assert fake.paths()[1:] == [
            "/furhat/voice",
            "/furhat/say",
            "/furhat/voice",
            "/furhat/say",
            "/furhat/say",
        ]
        assert [c.query for c in fake.calls if c.path == "/furhat/voice"] == [
            {"name": "Matthew"},
            {"name": "Vicki"},
        ]
    finally:
        robot.close()
        fake.close()


def test_close_stops_the_speech_and_the_listening(fake):
    robot = open_robot(fake.url, users_interval_s=None)
    robot.connect()
    robot.close()
    assert fake.paths() == ["/furhat", "/furhat/say/stop", "/furhat/listen/stop"]
    with pytest.raises(RobotError, match="not connected \\(closed\\)"):
        robot.say("Hallo")


def test_an_unreachable_robot_is_a_clear_robot_error(fake):
    port = fake.port
    fake.close()
    robot = open_robot(f"furhat-remote://127.0.0.1:{port}", timeout_s=1.0)
    with pytest.raises(
        RobotError, match=rf"Remote API at http://127.0.0.1:{port} is not reachable"
    ):
        robot.connect()
    with pytest.raises(RobotError, match="not connected"):
        robot.say("Hallo")


def test_a_dropped_link_is_reported_and_connect_recovers(fake, robot):
    robot.poll()
    robot.listen()
    fake.wait_for("/furhat/listen")
    fake.drop()  # the pending listen dies without an answer
    events = wait_event(robot, "disconnected")
    assert [e.kind for e in events if e.kind == "disconnected"] == ["disconnected"]
    with pytest.raises(RobotError, match="call connect\\(\\) to retry"):
        robot.say("Hallo")
    with pytest.raises(RobotError, match="not reachable"):
        robot.connect()  # still down
    fake.restart()
    robot.connect()
    assert [e.kind for e in robot.poll()] == ["connected"]
    robot.say("Wieder da")
    assert fake.wait_for("/furhat/say")[-1].query["text"] == "Wieder da"


@pytest.mark.parametrize(
    "url", ["furhat-remote://", "furhat-remote://host:99999", "furhat-remote://host/path"]
)
def test_a_bad_robot_url_is_a_config_error(url):
    with pytest.raises(ConfigError, match="furhat-remote://HOST"):
        open_robot(url)


def test_an_unknown_option_is_a_config_error():
    with pytest.raises(ConfigError, match="furhat-remote robot: .*volume"):
        open_robot("furhat-remote://localhost", volume=3)


def test_a_bad_users_interval_is_a_config_error():
    with pytest.raises(ConfigError, match="users_interval_s must be a positive number or None"):
        open_robot("furhat-remote://localhost", users_interval_s=-1)


def test_a_refused_listen_is_user_silent_and_the_next_listen_hears(fake, robot):
    fake.refuse("/furhat/listen", 503)
    robot.listen("de")
    silent = [e for e in wait_event(robot, "user_silent") if e.kind == "user_silent"]
    assert [e.text for e in silent] == ["FAILED (HTTP 503 Service Unavailable)"]
    fake.refused.clear()
    robot.listen("de")
    fake.user_says("Hallo")
    assert [e.text for e in wait_event(robot, "heard") if e.kind == "heard"] == ["Hallo"]
    assert robot.poll() == []  # no disconnected: the robot answered, it only refused


def test_every_request_has_a_timeout_the_client_honours(fake, robot):
    """The swagger client drops a float ``_request_timeout``; a (connect, read) tuple it keeps."""
    seen = []
    rest = robot._api.api_client.rest_client
    request = rest.pool_manager.request

    def spy(method, url, **kwargs):
        seen.append((url.split("?")[0].rsplit(":", 1)[-1], kwargs.get("timeout")))
        return request(method, url, **kwargs)

    rest.pool_manager.request = spy
    robot.say("Hallo")
    wait_event(robot, "speech_done")
    robot.attend(None)
    robot.listen()
    fake.user_says("Moin")
    wait_event(robot, "heard")
    fake.wait_for("/furhat/attend")
    paths = sorted(path.split("/", 1)[1] for path, _ in seen)
    assert paths == ["furhat/attend", "furhat/listen", "furhat/say"]
    assert all(t is not None and t.connect_timeout == 3.0 and t.read_timeout for _, t in seen)


def test_a_bad_led_colour_is_a_config_error(robot):
    with pytest.raises(ConfigError, match="LED colour"):
        robot.led((0, 300, 0))
