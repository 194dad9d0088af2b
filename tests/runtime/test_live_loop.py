"""Nothing slow on the 10 fps loop: robot calls and reconnects on the robot's thread,
models warmed before the station goes live, thread counts set, stages without the wait."""

from __future__ import annotations

import io
import json
import re
import time

import numpy as np
import pytest
from runtime_helpers import CARPHONE

from sayhi.errors import RobotError
from sayhi.runtime import Clock, StationOptions, constant_greeter
from sayhi.runtime._console import ConsoleRobot
from sayhi.runtime._launch import LaunchOptions, build_loop
from sayhi.runtime.sources import Frame, ReplaySource
from sayhi.schema import N_FEATURES, PARTS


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


def _replay_loop(dataset, model, log):
    """sim-0000 as fast as possible (console robot, consent always)."""
    o = LaunchOptions(model=model, replay=dataset, interactions=("sim-0000",), log=log,
                      station=StationOptions(consent="always"))  # fmt: skip
    return build_loop(o, constant_greeter("Hallo!"), notice=lambda _: None,
                      robot_options={"out": io.StringIO()})  # fmt: skip


def test_the_models_are_loaded_and_warmed_before_the_station_goes_live(
    sim_dataset, tiny_model, tmp_path, monkeypatch
):
    import sayhi.timing
    from sayhi.models import greeting
    from sayhi.runtime import default_greeter

    calls = []
    load = sayhi.timing.load_policy

    def counted(*args, **kw):
        policy = load(*args, **kw)
        step, reset = policy.step, policy.reset
        policy.step = lambda row: calls.append(("step", np.asarray(row).copy())) or step(row)
        policy.reset = lambda: calls.append(("reset", None)) or reset()
        return policy

    monkeypatch.setattr(sayhi.timing, "load_policy", counted)
    greeting._shipped_classifier.cache_clear()
    o = LaunchOptions(model=tiny_model, replay=sim_dataset, interactions=("sim-0000",),
                      log=tmp_path, station=StationOptions(consent="always"))  # fmt: skip
    loop = build_loop(o, default_greeter(), notice=lambda _: None,
                      robot_options={"out": io.StringIO()})  # fmt: skip
    assert loop.summary.frames == 0
    # the type classifier's model is loaded (the first greeting had loaded it: a 3.2-s freeze)
    assert greeting._shipped_classifier.cache_info().currsize == 1
    # the policy stepped once on a zero row, then was reset
    assert [kind for kind, _ in calls] == ["step", "reset"]
    assert calls[0][1].shape == (N_FEATURES,) and not calls[0][1].any()


class _NextFrameSource:
    """A real-time source whose ``read`` takes 1 s of the (test's) stage clock: the wait."""

    realtime = True

    def __init__(self, timer, n):
        self.timer, self.n, self.k = timer, n, 0

    def start(self):
        pass

    def read(self):
        if self.k == self.n:
            return None
        self.timer.now += 1.0
        self.k += 1
        return Frame(self.k / 10, None, np.zeros(N_FEATURES, np.float32), np.zeros(len(PARTS), bool))

    def close(self):
        pass


class _Timer:
    now = 0.0

    def __call__(self):
        return self.now


def test_the_stage_times_leave_out_the_wait_for_the_next_frame(sim_dataset, tiny_model, tmp_path,
                                                               monkeypatch):  # fmt: skip
    from sayhi.runtime import _runner

    timer = _Timer()
    monkeypatch.setattr(_runner, "_timer", timer)
    loop = _replay_loop(sim_dataset, tiny_model, tmp_path)
    loop.source, loop.clock = _NextFrameSource(timer, 12), Clock(media=False)
    summary = loop.run()
    assert summary.frames == 12
    assert summary.stages["wait"] == {"median_ms": 1000.0, "p99_ms": 1000.0, "n": 12}
    assert summary.stages["total"]["p99_ms"] == 0.0  # the read's wait is not compute
    assert "capture" not in summary.stages


class _Stream(io.StringIO):
    def __init__(self, tty: bool):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


@pytest.mark.parametrize("tty", [True, False])
def test_the_status_line_is_rewritten_in_place_twice_a_second_on_a_terminal_only(
    tty, sim_dataset, tiny_model, tmp_path
):
    from sayhi.runtime._status import StatusLine

    t = [0.0]

    def clock():  # each frame takes 0.3 s: the line is due every second frame
        t[0] += 0.3
        return t[0]

    stream = _Stream(tty)
    loop = _replay_loop(sim_dataset, tiny_model, tmp_path)
    loop.status = StatusLine(stream, clock=clock)
    summary = loop.run()
    out = stream.getvalue()
    if not tty:
        assert out == ""
        return
    assert "\n" not in out and out.endswith("\r")  # cleared at the end for the summary
    shown = [p.strip() for p in out.split("\r") if p.strip()]
    assert len(shown) == (summary.frames + 1) // 2
    frames = [int(re.search(r"frames (\d+) ", s).group(1)) for s in shown]
    assert frames == list(range(1, summary.frames + 1, 2))
    assert all(re.fullmatch(r"\w+  sessions \d  frames \d+ \(0 dropped\)  p99 \d+\.\d ms  "
                            r"robot up  at \d+\.\d s", s) for s in shown)  # fmt: skip
    assert {s.split()[0] for s in shown} >= {"idle", "in_session"}
    assert "sessions 1" in shown[-1]


def test_the_run_says_its_thread_counts_and_refuses_a_bad_one(sim_dataset, tiny_model, tmp_path,
                                                              capsys):  # fmt: skip
    from sayhi.cli import main

    script = tmp_path / "silent.txt"
    script.write_text("\n")
    args = ["run", "--replay", str(sim_dataset), "--interaction", "sim-0003", "--model",
            str(tiny_model), "--greeting", "Hallo!", "--robot", f"console:{script}",
            "--log", str(tmp_path / "log")]  # fmt: skip
    assert main([*args, "--threads", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1] == "error: --threads must be a positive integer, got 0"
    assert main(args) == 0
    err = capsys.readouterr().err
    (line,) = [x for x in err.splitlines() if x.startswith("threads: ")]
    assert line.startswith("threads: 1 (") and line.endswith("change with --threads N")
    assert "\r" not in err  # not a terminal: no status line


_THREADS = """
import json, os, sys
from pathlib import Path
import torch, threadpoolctl
from sayhi.runtime import StationOptions, constant_greeter
from sayhi.runtime._launch import LaunchOptions, build_loop
notices = []
o = LaunchOptions(model=Path(sys.argv[1]), replay=Path(sys.argv[2]), log=Path(sys.argv[3]),
                  threads=3, station=StationOptions(consent="always"))
build_loop(o, constant_greeter("Hallo!"), notice=notices.append)
print(json.dumps({"torch": torch.get_num_threads(), "interop": torch.get_num_interop_threads(),
                  "pools": [p["num_threads"] for p in threadpoolctl.threadpool_info()],
                  "omp": os.environ["OMP_NUM_THREADS"], "notices": notices}))
"""


def test_the_station_runs_torch_openmp_and_blas_with_the_threads_it_was_given(
    sim_dataset, tiny_model, tmp_path
):
    # a process of its own: torch's inter-op threads can be set once per process;
    # 3 is neither torch's default on this machine's cores nor the station's default
    out = _python(_THREADS, tiny_model, sim_dataset, tmp_path)
    got = json.loads(out.strip().splitlines()[-1])
    assert got["torch"] == got["interop"] == 3 and got["omp"] == "3"
    assert got["pools"] and set(got["pools"]) == {3}
    (line,) = [n for n in got["notices"] if n.startswith("threads: ")]
    assert line.startswith("threads: 3 (torch 3 (inter-op 3), ")


_SIGPROF = """
import signal, sys
from pathlib import Path
from sayhi.features import ExtractorOptions, FeatureExtractor
from sayhi.features.video import VideoReader
from sayhi.runtime import StationOptions, constant_greeter
from sayhi.runtime._launch import LaunchOptions, build_loop

def mediapipe():
    with FeatureExtractor(ExtractorOptions()) as fx, VideoReader(Path(sys.argv[2])) as video:
        for k, (t, _, rgb) in zip(range(15), video):
            fx.process(rgb, t)

o = LaunchOptions(model=Path(sys.argv[1]), video=Path(sys.argv[2]), log=Path(sys.argv[3]),
                  station=StationOptions(consent="always"))
build_loop(o, constant_greeter("Hallo!"), notice=lambda _: None)
mediapipe()
# what PyTorch Lightning's trainer does at the end of every fit and predict
# (_SignalConnector.teardown): each signal's handler set back to what getsignal said
for signum in signal.valid_signals() - {signal.SIGKILL, signal.SIGSTOP}:
    handler = signal.getsignal(signum)
    if handler is not None:
        signal.signal(signum, handler)
mediapipe()
print("survived")
"""


def test_mediapipe_then_a_lightning_style_signal_restore_does_not_kill_a_station(
    tiny_model, tmp_path
):
    # MediaPipe's per-thread CPU timers raise SIGPROF; before, the restore set it back to
    # its default action and the process died of it (exit -27) in the second extraction
    out = _python(_SIGPROF, tiny_model, CARPHONE, tmp_path)
    assert out.strip().splitlines()[-1] == "survived"


def _python(code: str, *args) -> str:
    import subprocess
    import sys

    proc = subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, (proc.returncode, proc.stderr[-3000:])
    return proc.stdout


def test_the_run_s_stage_figures_hold_in_constant_memory_for_any_length_of_run():
    import tracemalloc

    from sayhi.runtime import StageTimes

    rng = np.random.default_rng(0)
    values = np.concatenate([[0.0] * 50, rng.lognormal(1.0, 1.0, 100_000)])  # ms
    times = StageTimes()
    times.add("total", 1.0)
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for v in values:
        times.add("total", float(v))
        if len(times.window["total"]) == 10:  # the loop takes the window once a second
            times.take_window()
    grown = sum(s.size_diff for s in tracemalloc.take_snapshot().compare_to(before, "filename"))
    tracemalloc.stop()
    # 100,000 frames (2.8 h at 10 fps) kept as a list: 3.2 MB; now a few KB of bins
    assert grown < 100_000, grown
    got = times.totals()["total"]
    exact = np.concatenate([[1.0], values])
    assert got["n"] == 100_051
    assert abs(got["median_ms"] / np.median(exact) - 1) < 0.01
    assert abs(got["p99_ms"] / np.percentile(exact, 99) - 1) < 0.01


class _Recorder:
    """A robot that records its calls; ``say`` raises what ``fail`` holds (then clears it)."""

    def __init__(self):
        self.calls, self.fail, self.polled = [], None, []

    def connect(self):
        self.calls.append("connect")

    def close(self):
        self.calls.append("close")

    def poll(self):
        out, self.polled = self.polled, []
        return out

    def say(self, text, language=None):
        if self.fail is not None:
            exc, self.fail = self.fail, None
            raise exc
        self.calls.append(f"say {text}")

    def led(self, rgb):
        self.calls.append(f"led {rgb}")


def test_the_robot_worker_turns_a_failed_call_into_disconnected_then_connected():
    from sayhi.runtime._dispatch import RobotWorker
    from sayhi.runtime._robot import RobotEvent

    robot, notices = _Recorder(), []
    worker = RobotWorker(robot, retry_s=0.0, notice=notices.append)
    worker.start()
    robot.polled = [RobotEvent("heard", "Hallo")]
    worker.tick()
    worker.call("say", ("eins",))
    assert worker.drain(10.0)
    robot.fail = RobotError("HTTP 500 (test)")
    worker.call("say", ("zwei",))
    worker.call("led", ((0, 0, 0),))  # the robot is down: dropped
    assert worker.drain(10.0)
    assert [(e.kind, e.text) for e in worker.events()] == [
        ("heard", "Hallo"), ("disconnected", "HTTP 500 (test)")]  # fmt: skip
    assert not worker.up and worker.dropped == 1
    worker.tick()  # the retry is due at once: reconnected on the worker
    assert worker.drain(10.0)
    robot.polled = [RobotEvent("connected")]  # a Furhat adapter reports its own as well
    worker.tick()
    assert worker.drain(10.0)
    assert [e.kind for e in worker.events()] == ["connected"] and worker.up  # one, not two
    worker.call("led", ((0, 0, 0),))
    worker.close(10.0)
    assert robot.calls == ["connect", "say eins", "connect", "led (0, 0, 0)", "close"]
    assert notices[0].startswith("robot unreachable (HTTP 500 (test))")
    assert notices[1] == "robot reachable again"


def test_a_robot_s_bug_is_raised_on_the_loop_not_lost_on_its_thread():
    from sayhi.runtime._dispatch import RobotWorker

    robot = _Recorder()
    worker = RobotWorker(robot, retry_s=1.0, notice=lambda _: None)
    worker.start()
    robot.fail = KeyError("a bug")
    worker.call("say", ("eins",))
    assert worker.drain(10.0)
    with pytest.raises(KeyError, match="a bug"):
        worker.events()
    worker.call("say", ("zwei",))  # the worker goes on
    worker.close(10.0)
    assert robot.calls == ["connect", "say zwei", "close"]
