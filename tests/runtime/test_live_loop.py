"""Nothing slow on the 10 fps loop: robot calls and reconnects on the robot's thread,
models warmed before the station goes live, thread counts set, stages without the wait."""

from __future__ import annotations

import io
import time

from sayhi.errors import RobotError
from sayhi.runtime import Clock, StationOptions, constant_greeter
from sayhi.runtime._console import ConsoleRobot
from sayhi.runtime._launch import LaunchOptions, build_loop
from sayhi.runtime.sources import ReplaySource


class _SlowRobot:
    """Wraps a robot: the named calls sleep ``seconds`` first, and note the loop's frame
    count when they start and when they end (a robot that takes seconds to answer)."""

    def __init__(self, inner, seconds: float, slow=("connect", "say", "listen", "attend", "led"),
                 fail_connects: int = 0):  # fmt: skip
        self.inner, self.seconds, self.slow = inner, seconds, set(slow)
        self.fail_connects = fail_connects
        self.loop = None
        self.spans: list[tuple[str, int, int]] = []

    def _frames(self) -> int:
        return self.loop.summary.frames if self.loop is not None else 0

    def __getattr__(self, name):
        attr = getattr(self.inner, name)
        if name not in self.slow:
            return attr

        def call(*args):
            before = self._frames()
            time.sleep(self.seconds)
            self.spans.append((name, before, self._frames()))
            if name == "connect" and self.fail_connects > 0:
                self.fail_connects -= 1
                raise RobotError("robot not answering (test)")
            return attr(*args)

        return call


def _realtime_loop(dataset, model, log, robot, frames=90, **run):
    """sim-0002 in real time after 0.5 s of nobody: the robot is first called (attend, say,
    listen) about 7 s in."""
    o = LaunchOptions(model=model, replay=dataset, interactions=("sim-0002",), realtime=True,
                      log=log, station=StationOptions(consent="always"))  # fmt: skip
    notices: list[str] = []
    loop = build_loop(o, constant_greeter("Hallo!"), notice=notices.append, robot=robot)
    loop.source = ReplaySource(dataset, ["sim-0002"], realtime=True, gap_s=0.5)
    loop.options = type(loop.options)(max_frames=frames, **run)
    return loop, notices


def _console() -> ConsoleRobot:
    return ConsoleRobot([], clock=Clock(media=False), out=io.StringIO())


def test_a_robot_that_takes_seconds_to_answer_holds_up_no_frame(sim_dataset, tiny_model,
                                                                tmp_path):  # fmt: skip
    instant, _ = _realtime_loop(sim_dataset, tiny_model, tmp_path / "a", _console())
    fast = instant.run()
    robot = _SlowRobot(_console(), seconds=1.0)
    loop, _ = _realtime_loop(sim_dataset, tiny_model, tmp_path / "b", robot)
    robot.loop = loop
    slow = loop.run()
    assert slow.frames == fast.frames == 90
    # the loop went on while the robot was busy: frames were done during each slow call
    # (on the loop, a call held the frame count still: 10 deadlines missed per second)
    made = [name for name, _, _ in robot.spans]
    assert made[0] == "connect" and "say" in made
    live = [(before, after) for _, before, after in robot.spans if before < 90]  # not the end's
    assert len(live) >= 3 and all(after > before for before, after in live), robot.spans
    # 1 s per call held on the loop dropped ~10 frames each; the same replay with an
    # instant robot is the yardstick (a loaded test machine drops a frame now and then)
    assert slow.dropped <= fast.dropped + 2, (slow.dropped, fast.dropped)


def test_a_failed_connect_and_the_reconnect_run_off_the_loop(sim_dataset, tiny_model, tmp_path):
    robot = _SlowRobot(_console(), seconds=0.8, slow=("connect",), fail_connects=1)
    loop, notices = _realtime_loop(sim_dataset, tiny_model, tmp_path / "log", robot, frames=40,
                                   robot_retry_s=0.5)  # fmt: skip
    robot.loop = loop
    summary = loop.run()
    assert summary.frames == 40
    assert [name for name, _, _ in robot.spans] == ["connect", "connect"]
    (_, a0, a1), (_, b0, b1) = robot.spans
    assert a1 > a0 and b1 > b0  # frames went on during the failed connect and the retry
    assert b0 >= a1  # the retry came after the failure, on the robot's thread
    down = [n for n in notices if "robot unreachable" in n]
    assert len(down) == 1 and "retrying every 0.5 s" in down[0]
    assert any("robot reachable again" in n for n in notices)
    assert loop.robot_up
