"""The robot contract: what every robot adapter does, on a good day and when the robot misbehaves.

One suite, parametrized over the adapters: the console robot, the Furhat
Remote API against :class:`FakeRemoteFurhat` and the Furhat Realtime API
against :class:`FakeRealtimeFurhat` (both on 127.0.0.1, through the real
``furhat-remote-api`` / ``furhat-realtime-api`` clients). A *rig* wraps one
adapter with its fake and speaks for the visitor and the robot's faults; the
tests only use the :class:`~sayhi.runtime.Robot` interface and the rig.

The faults (refused say, hang, drop, unanswered connect) need a link, so the
console has no rig for them.
"""

from __future__ import annotations

import io
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from furhat_fakes import FakeRealtimeFurhat, FakeRemoteFurhat
from rosbridge_fake import FakeRosbridge

import sayhi
from sayhi.errors import ConfigError, RobotError
from sayhi.runtime import ROBOTS, open_robot
from sayhi.runtime._console import ConsoleRobot, ScriptLine
from sayhi.runtime._furhat_common import hex_color

TIMEOUT_S = 0.5  # every adapter's configured timeout here
MARGIN_S = 0.75  # scheduling slack on a loaded 2-core machine
FAST_S = 0.05  # what "returns at once" means
WAIT_S = 10.0  # a deadline that only stops a broken test from hanging

#: A call of each kind of the Robot interface that does not need a listen first.
CALLS = {
    "say": ("Hallo!",),
    "listen": ("de",),
    "attend": (None,),
    "led": ((0, 180, 0),),
    "gesture": ("Nod",),
    "stop_speaking": (),
    "stop_listening": (),
}


class ConsoleRig:
    """The console robot on a clock that advances 0.1 s at each :meth:`tick`."""

    kind = "console"

    def __init__(self):
        self.now = 0.0
        self.robot = ConsoleRobot([], clock=lambda: self.now, out=io.StringIO(),
                                  no_speech_timeout_s=2.0)  # fmt: skip

    def tick(self) -> None:
        self.now += 0.1

    def visitor_says(self, words: str) -> None:
        self.robot.script.append(ScriptLine(self.now, words))

    def silence(self) -> None:
        """Nobody speaks: the listen ends after its ``no_speech_timeout_s`` of ticks."""

    def hold_speech(self) -> None:
        """Console speech lasts its length in ticks anyway."""

    def actions(self) -> list[tuple[str, object]]:
        def arg(what, args):
            if what == "led":
                return hex_color(args[0])
            if what == "attend":
                return "closest" if args[0] == "nearest user" else args[0]
            return args[0] if args else None

        return [(what, arg(what, args)) for _, what, args in self.robot.actions]

    def close(self) -> None:
        self.robot.close()


class FakeRig:
    """A Furhat adapter against its fake; what both Furhat rigs share."""

    def __init__(self, fake, **options):
        self.fake = fake
        self.robot = open_robot(fake.url, timeout_s=TIMEOUT_S, **options)

    def tick(self) -> None:
        pass

    def visitor_says(self, words: str) -> None:
        self.fake.user_says(words)

    def silence(self) -> None:
        self.fake.silence()

    def hold_speech(self) -> None:
        self.fake.hold_speech = True

    def drop(self) -> None:
        self.fake.drop()

    def restart(self) -> None:
        self.fake.restart()

    def close(self) -> None:
        self.robot.close()
        self.fake.close()


class RemoteRig(FakeRig):
    """The Remote API robot against a fake Remote API; heartbeat every 0.1 s."""

    kind = "furhat-remote"
    PATHS = {"/furhat/say": "say", "/furhat/listen": "listen", "/furhat/attend": "attend",
             "/furhat/led": "led", "/furhat/gesture": "gesture",
             "/furhat/say/stop": "stop_speaking", "/furhat/listen/stop": "stop_listening"}  # fmt: skip

    def __init__(self):
        super().__init__(FakeRemoteFurhat(), users_interval_s=0.1)

    def actions(self) -> list[tuple[str, object]]:
        return [(self.PATHS[c.path], _remote_arg(c.query)) for c in self.fake.received()
                if c.path in self.PATHS]  # fmt: skip

    def refuse_say(self, refuse: bool = True) -> None:
        if refuse:
            self.fake.refuse("/furhat/say", 500)
        else:
            self.fake.refused.clear()

    def hang(self) -> None:
        self.fake.hold()

    def unhang(self) -> None:
        self.fake.release(cut=True)

    def never_answer_connect(self) -> None:
        self.fake.hold()


def _remote_arg(query: dict) -> object:
    if "red" in query:
        return hex_color(tuple(int(query[c]) for c in ("red", "green", "blue")))
    if "user" in query:
        return query["user"].lower()
    return query.get("text") or query.get("name") or query.get("userid")


class RealtimeRig(FakeRig):
    """The Realtime API robot against a fake Realtime API; heartbeat every 0.1 s."""

    kind = "furhat-realtime"
    TYPES = {"request.speak.text": "say", "request.listen.start": "listen",
             "request.attend.user": "attend", "request.led.set": "led",
             "request.gesture.start": "gesture", "request.speak.stop": "stop_speaking",
             "request.listen.stop": "stop_listening"}  # fmt: skip

    def __init__(self):
        super().__init__(FakeRealtimeFurhat(), heartbeat_s=0.1)

    def actions(self) -> list[tuple[str, object]]:
        return [(self.TYPES[r["type"]], r.get("text") or r.get("color") or r.get("user_id")
                 or r.get("name")) for r in self.fake.received() if r["type"] in self.TYPES]  # fmt: skip

    def refuse_say(self, refuse: bool = True) -> None:
        self.fake.refuse_speech = refuse

    def hang(self) -> None:
        self.fake.answer_auth = False  # a hung robot answers nothing, a new connection neither
        self.fake.hold()

    def unhang(self) -> None:
        self.fake.answer_auth = True
        self.fake.release()

    def never_answer_connect(self) -> None:
        self.fake.answer_auth = False


class RosbridgeRig(FakeRig):
    """A robot on ROS behind a rosbridge server (the protocol's fake); heartbeat every 0.1 s."""

    kind = "rosbridge"
    TOPICS = {"/tts/say": "say", "/tts/stop": "stop_speaking", "/sayhi/attend": "attend",
              "/sayhi/led": "led", "/sayhi/gesture": "gesture"}  # fmt: skip

    def __init__(self):
        super().__init__(FakeRosbridge(), heartbeat_s=0.1, no_speech_timeout_s=2.0)

    def silence(self) -> None:
        """Nobody speaks: the listen ends after the adapter's ``no_speech_timeout_s``."""

    def actions(self) -> list[tuple[str, object]]:
        with self.fake._lock:
            published = list(self.fake.published)
        out = []
        for m in published:
            topic, msg = m["topic"], m["msg"]
            if topic == "/sayhi/listening":
                out.append(("listen" if msg["data"] else "stop_listening", None))
            elif topic == "/sayhi/led":
                out.append(("led", "#{:02X}{:02X}{:02X}".format(
                    *(round(msg[c] * 255) for c in "rgb"))))  # fmt: skip
            elif topic in self.TOPICS:
                out.append((self.TOPICS[topic], msg.get("data")))
        return out

    def refuse_say(self, refuse: bool = True) -> None:
        (self.fake.refused.add if refuse else self.fake.refused.discard)("/tts/say")

    def hang(self) -> None:
        self.fake.hold()

    def unhang(self) -> None:
        self.fake.release()

    def never_answer_connect(self) -> None:
        self.fake.hold()


RIGS = {"console": ConsoleRig, "furhat-remote": RemoteRig, "furhat-realtime": RealtimeRig,
        "rosbridge": RosbridgeRig}  # fmt: skip
LINKED = ["furhat-remote", "furhat-realtime", "rosbridge"]
#: Every registered kind (built in or by entry point): one without a rig fails the suite.
KINDS = list(ROBOTS.kinds())


def _open(kind: str):
    if kind not in RIGS:
        pytest.fail(f"robot kind {kind!r} is registered but the contract suite has no rig "
                    "for it (add one to RIGS)")  # fmt: skip
    rig = RIGS[kind]()
    rig.robot.connect()
    return rig


@pytest.fixture(params=KINDS)
def rig(request):
    rig = _open(request.param)
    yield rig
    rig.close()


@pytest.fixture(params=LINKED)
def linked(request):
    rig = _open(request.param)
    yield rig
    rig.close()


def events_until(rig, kind: str, count: int = 1, seen: tuple = ()) -> list:
    """Poll (ticking the rig) until ``count`` events of ``kind`` came (those in ``seen``
    count); ``seen`` and every event polled after it."""
    seen, deadline = list(seen), time.monotonic() + WAIT_S
    while time.monotonic() < deadline:
        seen += rig.robot.poll()
        if sum(e.kind == kind for e in seen) >= count:
            return seen
        rig.tick()
        time.sleep(0.01)
    raise AssertionError(f"no {count} {kind!r} event(s) within {WAIT_S} s; got {seen}")


def events_for(rig, seconds: float) -> list:
    """Every event polled (ticking the rig) for ``seconds`` of wall time."""
    seen, end = [], time.monotonic() + seconds
    while time.monotonic() < end:
        seen += rig.robot.poll()
        rig.tick()
        time.sleep(0.01)
    return seen + rig.robot.poll()


def actions_until(rig, count: int) -> list:
    deadline = time.monotonic() + WAIT_S
    while len(rig.actions()) < count and time.monotonic() < deadline:
        time.sleep(0.01)
    return rig.actions()


def kinds(events, *wanted) -> list[str]:
    return [e.kind for e in events if not wanted or e.kind in wanted]


def timed(call, *args) -> float:
    t = time.perf_counter()
    call(*args)
    return time.perf_counter() - t


def all_calls_take(robot, polled: list, skip: tuple[str, ...] = ()) -> dict[str, float]:
    """Seconds each call of the interface took (a RobotError counts as returning).

    What its ``poll`` returns is added to ``polled``.
    """
    took = {}
    for name, args in CALLS.items():
        if name in skip:
            continue
        t = time.perf_counter()
        try:
            getattr(robot, name)(*args)
        except RobotError:
            pass
        took[name] = time.perf_counter() - t
    t = time.perf_counter()
    polled += robot.poll()
    took["poll"] = time.perf_counter() - t
    return took


# -- a good day ---------------------------------------------------------------
def test_one_connect_gives_at_most_one_connected_and_connecting_again_none(rig):
    assert kinds(events_for(rig, 0.1), "connected") in ([], ["connected"])
    rig.robot.connect()  # already connected: nothing happens
    assert kinds(events_for(rig, 0.2), "connected") == []


def test_say_ends_in_one_speech_done_with_its_text_and_returns_at_once(rig):
    rig.robot.poll()
    assert timed(rig.robot.say, "Guten Tag!", "de") < FAST_S
    assert timed(rig.robot.say, "Wie geht's?") < FAST_S
    events = events_until(rig, "speech_done", 2)
    assert [e.text for e in events if e.kind == "speech_done"] == ["Guten Tag!", "Wie geht's?"]
    assert kinds(events, "say_failed") == []
    assert [a for a in rig.actions() if a[0] == "say"] == [("say", "Guten Tag!"),
                                                           ("say", "Wie geht's?")]  # fmt: skip


def test_listen_only_listens_and_hears_the_visitor(rig):
    assert timed(rig.robot.listen, "de") < FAST_S
    rig.visitor_says("Moin moin")
    events = events_until(rig, "heard")
    assert [e.text for e in events if e.kind == "heard"] == ["Moin moin"]
    assert [what for what, _ in rig.actions()] == ["listen"]  # no LED, no attend


def test_attend_led_and_gesture_reach_the_robot_in_order(rig):
    for name in ("attend", "led", "gesture"):
        assert timed(getattr(rig.robot, name), *CALLS[name]) < FAST_S
    rig.robot.attend("7")
    assert actions_until(rig, 4) == [("attend", "closest"), ("led", "#00B400"),
                                     ("gesture", "Nod"), ("attend", "7")]  # fmt: skip


def test_stop_speaking_ends_the_say_at_once_with_speech_done(rig):
    rig.hold_speech()
    rig.robot.poll()
    rig.robot.say("Das ist ein sehr langer Satz, den niemand zu Ende hören will.")
    actions_until(rig, 1)
    assert timed(rig.robot.stop_speaking) < FAST_S
    events = events_until(rig, "speech_done")
    assert kinds(events, "speech_done", "say_failed") == ["speech_done"]
    assert ("stop_speaking", None) in actions_until(rig, 2)


def test_stop_listening_ends_the_listen_without_an_event(rig):
    rig.robot.listen()
    actions_until(rig, 1)
    assert timed(rig.robot.stop_listening) < FAST_S
    actions_until(rig, 2)
    rig.robot.say("Hallo")  # its speech_done comes after whatever the stopped listen gave
    events = events_until(rig, "speech_done")
    assert kinds(events, "heard", "user_silent") == []
    assert [a[0] for a in rig.actions()] == ["listen", "stop_listening", "say"]


def test_silence_ends_a_listen_with_user_silent_and_the_next_listen_hears(rig):
    rig.robot.listen("de")
    rig.silence()
    events = events_until(rig, "user_silent")
    assert kinds(events, "heard", "user_silent") == ["user_silent"]
    rig.robot.listen("de")  # the station listens again
    rig.visitor_says("Hallo, wo ist der Ausgang?")
    events = events_until(rig, "heard")
    assert [e.text for e in events if e.kind == "heard"] == ["Hallo, wo ist der Ausgang?"]


# -- faults -------------------------------------------------------------------
def test_a_refused_say_is_say_failed_and_the_next_say_is_said(linked):
    robot = linked.robot
    linked.refuse_say()
    robot.poll()
    robot.say("Hallo!")
    events = events_until(linked, "say_failed")
    failed = [e for e in events if e.kind == "say_failed"]
    assert [e.text for e in failed] == ["Hallo!"] and failed[0].reason
    assert kinds(events + events_for(linked, 0.2), "speech_done", "disconnected") == []
    linked.refuse_say(False)
    robot.say("Nochmal")
    assert [e.text for e in events_until(linked, "speech_done") if e.kind == "speech_done"] == [
        "Nochmal"
    ]


def test_a_hung_robot_is_given_up_after_the_timeout_as_one_disconnected(linked):
    robot = linked.robot
    robot.poll()
    linked.hang()
    t0 = time.monotonic()
    assert timed(robot.say, "Hallo!") < FAST_S
    actions_until(linked, 1)  # the say reached the hung robot
    events = []
    took = all_calls_take(robot, events, skip=("say",))  # these reach it too, or queue behind
    assert max(took.values()) < FAST_S, took
    events = events_until(linked, "disconnected", seen=events)
    noticed = time.monotonic() - t0
    assert TIMEOUT_S * 0.9 <= noticed <= TIMEOUT_S + MARGIN_S
    events += events_for(linked, 0.3)
    assert sorted(kinds(events, "disconnected", "say_failed", "speech_done")) == [
        "disconnected",
        "say_failed",
    ]
    assert [e.text for e in events if e.kind == "say_failed"] == ["Hallo!"]
    took = all_calls_take(robot, events)  # down now: each raises RobotError at once
    assert max(took.values()) < FAST_S, took
    with pytest.raises(RobotError, match="call connect\\(\\) to retry"):
        robot.attend(None)
    t0 = time.monotonic()
    with pytest.raises(RobotError, match="not reachable"):
        robot.connect()  # still hung
    assert time.monotonic() - t0 <= TIMEOUT_S + MARGIN_S
    linked.unhang()
    robot.connect()
    assert kinds(events_for(linked, 0.3), "connected", "disconnected") == ["connected"]
    robot.say("Wieder da")
    assert events_until(linked, "speech_done")[-1].text == "Wieder da"


def test_a_drop_mid_session_is_one_disconnected_and_a_reconnect_works(linked):
    robot = linked.robot
    linked.hold_speech()
    robot.listen()
    robot.say("Ich erzähle gerade etwas.")
    actions_until(linked, 2)
    robot.poll()
    linked.drop()
    events = events_until(linked, "disconnected") + events_for(linked, 0.3)
    assert kinds(events, "disconnected", "say_failed", "speech_done", "heard") == [
        "disconnected",
        "say_failed",
    ]
    for name, args in CALLS.items():
        with pytest.raises(RobotError, match="call connect\\(\\) to retry"):
            getattr(robot, name)(*args)
    with pytest.raises(RobotError, match="not reachable"):
        robot.connect()  # still down
    linked.restart()
    linked.fake.hold_speech = False
    robot.connect()
    robot.connect()  # connected already: no second event
    assert kinds(events_for(linked, 0.3), "connected", "disconnected") == ["connected"]
    robot.say("Wieder da")
    robot.listen()
    linked.visitor_says("Hallo")
    events = events_until(linked, "heard")
    events += events_until(linked, "speech_done") if "speech_done" not in kinds(events) else []
    assert sorted(kinds(events, "speech_done", "heard", "say_failed")) == ["heard", "speech_done"]


def test_a_robot_that_never_answers_connect_is_a_robot_error_within_the_timeout(linked):
    linked.robot.close()
    linked.never_answer_connect()
    robot = open_robot(linked.fake.url, timeout_s=TIMEOUT_S)
    t0 = time.monotonic()
    with pytest.raises(RobotError, match="not reachable"):
        robot.connect()
    assert TIMEOUT_S * 0.9 <= time.monotonic() - t0 <= TIMEOUT_S + MARGIN_S
    with pytest.raises(RobotError, match="not connected"):
        robot.say("Hallo")
    robot.close()


# -- each adapter on its own in a fresh interpreter ---------------------------
FRESH = """
import sys, time
from sayhi.runtime import ROBOTS, open_robot
robot = open_robot(sys.argv[1])
robot.connect()
robot.say("Hallo")
deadline, kinds = time.monotonic() + 10, []
while "speech_done" not in kinds and time.monotonic() < deadline:
    kinds += [e.kind for e in robot.poll()]
    time.sleep(0.01)
robot.close()
print(" ".join(kinds))
"""


@pytest.mark.parametrize("kind", list(RIGS))
def test_each_adapter_works_imported_alone_in_a_fresh_interpreter(kind, tmp_path):
    fake = {"console": None, "furhat-remote": FakeRemoteFurhat,
            "furhat-realtime": FakeRealtimeFurhat, "rosbridge": FakeRosbridge}[kind]  # fmt: skip
    server = fake() if fake else None
    url = server.url if server else f"console:{tmp_path / 'nobody.txt'}"
    (tmp_path / "nobody.txt").write_text("# nobody speaks\n")
    src = str(Path(sayhi.__file__).parents[1])  # this checkout's sayhi, not an installed one
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    try:
        done = subprocess.run([sys.executable, "-c", FRESH, url], env=env, capture_output=True,
                              text=True, timeout=60)  # fmt: skip
    finally:
        if server:
            server.close()
    assert done.returncode == 0, done.stderr[-2000:]
    assert "speech_done" in done.stdout.split()


def test_a_bad_console_silence_limit_is_a_config_error():
    with pytest.raises(ConfigError, match="no_speech_timeout_s must be a positive number or None"):
        open_robot("console", no_speech_timeout_s=0)
