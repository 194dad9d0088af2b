"""A day at the museum: a long run of ``sayhi run`` against a robot and a back-end that misbehave.

Replays simulated visitors (``sayhi simulate``; SIMULATED data) through the
station of ``sayhi run`` (``build_loop``: the same loop, station, policy,
log and back-end sender) for ``--hours`` of clock time as fast as possible,
and for ``--realtime-minutes`` in real time twice, once against the
misbehaving robot and once against one that answers at once (same replay,
same run). The robot is the console robot (the loop's clock, the scripted
visitors who speak at their recorded utterance time) made to misbehave at
random, seeded (:class:`ChaosRobot`): listens that end in silence, says it
refuses (``say_failed``), calls that hang (the calling thread sleeps),
drops (every call and poll raise ``RobotError`` for a while; ``connect``
fails meanwhile) and slow speech. The back-end is a real ``sayhi serve``
(SQLite) on 127.0.0.1, stopped and restarted during the run. Prints:

- sessions, collisions (the robot greeted a visitor before their first
  word), deaf sessions (a visitor's words went unheard while the robot was
  up), tracebacks;
- frames, overruns, frames dropped, per-stage median / p99 ms;
- resident memory after warm-up and at the end (growth);
- records lost or doubled at the back-end (each session's local log against
  what the back-end stored, by ``client_ref``);
- the faults that were injected.

Usage::

    .venv/bin/python benchmarks/soak.py --hours 8 --realtime-minutes 20

Without ``--model`` a small model is trained on the simulated training split
(zero-velocity forecaster + 10-tree random forest: the paper's pipeline's
kind); ``--model DIR`` runs any policy folder. Figures are of a simulated
day and of this machine.
"""

from __future__ import annotations

import argparse
import io
import json
import random
import sys
import tempfile
import threading
import time
import traceback
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))  # serve_helpers: a real `sayhi serve` process
sys.path.insert(0, str(ROOT / "tests" / "runtime"))  # runtime_helpers: the tiny model

from runtime_helpers import train_tiny_model  # noqa: E402

from sayhi.errors import RobotError  # noqa: E402
from sayhi.runtime._console import ConsoleRobot  # noqa: E402
from sayhi.runtime._robot import RobotEvent  # noqa: E402
from serve_helpers import ROBOT_KEY, Serve  # noqa: E402


class ChaosRobot(ConsoleRobot):
    """The console robot, misbehaving at random (seeded).

    Parameters
    ----------
    seed : int
    p_refuse : float
        A say is refused (``say_failed``, nothing said).
    p_hang : float, hang_s : float
        A call blocks its caller for ``hang_s`` wall seconds.
    drops_per_hour : float, drop_s : tuple
        Drops begin at this clock rate and last a uniform (min, max) clock
        seconds: calls and polls raise ``RobotError``, ``connect`` fails.
    p_slow : float
        A say takes three times as long.
    chaos : bool
        False: a robot that answers at once (the baseline).
    """

    def __init__(self, *args, seed=0, p_refuse=0.05, p_hang=0.01, hang_s=1.5,
                 drops_per_hour=6.0, drop_s=(3.0, 15.0), p_slow=0.1, chaos=True,
                 **kwargs):  # fmt: skip
        super().__init__(*args, **kwargs)
        self.rng = random.Random(seed)
        self.p_refuse, self.p_hang, self.hang_s = p_refuse, p_hang, hang_s
        self.drops_per_hour, self.drop_s, self.p_slow = drops_per_hour, drop_s, p_slow
        self.chaos = chaos
        self.faults: Counter = Counter()
        self.unheard_up = 0  # visitor lines unheard, the robot up, quiet, answering: deaf
        self.deaf_at: list[float] = []  # the clock times those lines began (to find them)
        self.unheard_over = 0  # unheard while the robot talked or hung (talked over / a fault)
        self._disturbed = False
        self._down_until = -1.0
        self._last_check = None
        self._was_down = False

    # -- faults
    def _dropped(self) -> bool:
        now = self.clock()
        if not self.chaos:
            return False
        if self._last_check is not None and now > self._last_check:
            p = self.drops_per_hour * (now - self._last_check) / 3600.0
            if now >= self._down_until and self.rng.random() < p:
                self._down_until = now + self.rng.uniform(*self.drop_s)
                self.faults["drop"] += 1
        self._last_check = now
        return now < self._down_until

    def _misbehave(self) -> None:
        if self._dropped():
            self._was_down = True
            raise RobotError("link dropped (chaos)")
        if self.chaos and self.rng.random() < self.p_hang:
            self.faults["hang"] += 1
            self._disturbed = True
            time.sleep(self.hang_s)

    def connect(self) -> None:
        if self._dropped():
            raise RobotError("robot unreachable (chaos)")
        super().connect()

    def say(self, text, language=None) -> None:
        self._misbehave()
        if self.chaos and self.rng.random() < self.p_refuse:
            self.faults["refused say"] += 1
            self._events.append(
                (self.clock(), RobotEvent("say_failed", text, reason="HTTP 500 (chaos)"))
            )
            return
        self._disturbed = self._disturbed or self._talk is not None
        super().say(text, language)
        if self.chaos and self.rng.random() < self.p_slow:
            self.faults["slow speech"] += 1
            end, said = self._speech[-1]
            self._speech[-1] = (self.clock() + 3 * (end - self.clock()), said)

    def listen(self, language=None) -> None:
        self._misbehave()
        super().listen(language)

    def poll(self):
        if self._dropped():
            raise RobotError("link dropped (chaos)")
        return super().poll()

    def _poll_visitor(self, now: float) -> None:
        talk = self._talk
        super()._poll_visitor(now)
        if talk is not None and self._talk is None and not talk[1]:  # a line ended unheard
            if self._disturbed or self._was_down:
                self.unheard_over += 1
            else:
                self.unheard_up += 1  # the station did not listen: deaf
                self.deaf_at.append(talk[0].t)
        if talk is None and self._talk is not None:  # a line starts
            line = self._talk[0]
            # late (a hang held the polls) or over the robot's own speech: not the station's doing
            self._disturbed = bool(self._speech) or now - line.t > 0.3
            self._was_down = False

    def attend(self, target=None) -> None:
        self._misbehave()
        super().attend(target)

    def led(self, rgb) -> None:
        self._misbehave()
        super().led(rgb)

    def stop_speaking(self) -> None:
        self._misbehave()
        super().stop_speaking()

    def stop_listening(self) -> None:
        self._misbehave()
        super().stop_listening()


def _rss_mb() -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _dataset(folder: Path, n: int, seed: int) -> Path:
    from sayhi.data import DatasetInfo, write_dataset
    from sayhi.simulate import SimulationOptions, simulate

    root = folder / f"sim-{n}-seed{seed}"
    write_dataset(root, simulate(SimulationOptions(n_interactions=n, n_test=max(2, n // 10),
                                                   seed=seed)),
                  DatasetInfo(name=root.name, simulated=True))  # fmt: skip
    return root


class _Gated:
    """A source whose ``read`` waits while the gate is closed (the back-end restarting)."""

    def __init__(self, source, gate: threading.Event, deadline: float):
        self._source, self._gate, self._deadline = source, gate, deadline

    def read(self):
        self._gate.wait()
        if time.monotonic() > self._deadline:
            return None  # --max-wall-s: the run ends here, its figures are of what ran
        return self._source.read()

    def __getattr__(self, name):
        return getattr(self._source, name)


class _Outages:
    """Stops the back-end every ``every_s`` seconds of the loop's clock for ``down_s`` of it.

    The loop's clock is media time for a run as fast as possible: the loop is
    held (:class:`_Gated`, ``hold``) while the back-end stops and starts again,
    so an outage lasts ``down_s`` of the visitors' time, not the seconds a
    restart takes; in real time the visitors go on meanwhile.
    """

    def __init__(self, serve: Serve, clock, every_s: float, down_s: float, gate, hold: bool):
        self.serve, self.clock, self.every_s, self.down_s = serve, clock, every_s, down_s
        self.gate, self.hold, self.outages = gate, hold, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self):
        self._thread.start()
        return self

    def _run(self):
        next_at = self.every_s
        while not self._stop.wait(0.02):
            if self.clock() < next_at:
                continue
            self._held(self.serve.stop)  # held: the outage starts at next_at, not later
            self.outages += 1
            while not self._stop.wait(0.02) and self.clock() < next_at + self.down_s:
                pass
            self._held(self.serve.start)
            next_at += self.every_s

    def _held(self, fn):
        """``fn`` with the loop held (as fast as possible: the clock stops meanwhile)."""
        if self.hold:
            self.gate.clear()
        try:
            fn()
        finally:
            self.gate.set()

    def stop(self):
        self._stop.set()
        self._thread.join()
        if self.serve.proc is None:
            self.serve.start()


def _run(args, dataset, model, log, serve, ids, *, realtime, chaos, seed):
    from sayhi.runtime import StationOptions, constant_greeter
    from sayhi.runtime._launch import LaunchOptions, build_loop

    o = LaunchOptions(model=model, replay=dataset, interactions=tuple(ids), log=log,
                      robot="console", realtime=realtime, server=serve.url, robot_key=ROBOT_KEY,
                      station=StationOptions(station_id="soak-1", consent="always"))  # fmt: skip
    notices: list[str] = []
    clock = {}
    robot = ChaosRobot(seed=seed, chaos=chaos, clock=lambda: clock["loop"](), out=io.StringIO())
    loop = build_loop(o, constant_greeter("Hallo!"), notice=notices.append, robot=robot)
    clock["loop"] = loop.clock
    gate = threading.Event()
    gate.set()
    loop.source = _Gated(loop.source, gate, time.monotonic() + args.max_wall_s)
    memory = {"warm": None, "end": None}
    t0 = time.monotonic()

    def sample(stop):
        k = 0
        while not stop.wait(5.0):
            k += 1
            if memory["warm"] is None and time.monotonic() - t0 >= args.warmup_s:
                memory["warm"] = _rss_mb()
            if k % 12 == 0:  # progress once a minute
                done = loop.clock() / 3600.0
                print(f"  {time.monotonic() - t0:6.0f} s wall: {done:.2f} clock h, "
                      f"{loop.summary.frames} frames, {len(loop.summary.sessions)} sessions, "
                      f"{_rss_mb():.0f} MB", flush=True)  # fmt: skip

    sampler_stop = threading.Event()
    sampler = threading.Thread(target=sample, args=(sampler_stop,), daemon=True)
    sampler.start()
    outage = _Outages(
        serve, loop.clock, args.outage_every_s, args.outage_s, gate, hold=not realtime
    ).start()  # real time: the visitors go on meanwhile
    tracebacks = []
    try:
        summary = loop.run()
    except Exception:  # the soak counts tracebacks instead of dying of the first
        tracebacks.append(traceback.format_exc())
        summary = loop.summary
    outage.stop()
    sampler_stop.set()
    memory["end"] = _rss_mb()
    if memory["warm"] is None:
        memory["warm"] = memory["end"]
    robot.faults["back-end outage"] = outage.outages
    return summary, robot, notices, tracebacks, memory, time.monotonic() - t0


def _drain(log: Path, url: str, timeout_s: float) -> int:
    """What a restart does: send every record left on disk; returns the sessions still left."""
    from sayhi.runtime.backend import HttpBackend

    backend = HttpBackend(url, ROBOT_KEY, "soak-1", log, notice=lambda _: None)
    backend.resume()
    deadline = time.monotonic() + timeout_s
    while backend.backlog and time.monotonic() < deadline:
        time.sleep(0.5)
    left = backend.backlog
    backend.close(timeout_s=1.0)
    return left


def _sessions(log: Path, dataset: Path) -> dict:
    from sayhi.data import open_dataset

    ds = open_dataset(dataset)
    out = Counter()
    for folder in (p for p in log.iterdir() if (p / "session.jsonl").is_file()):
        meta = json.loads((folder / "meta.json").read_text())
        lines = [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]
        out["sessions"] += 1
        inter = ds.interaction(meta["interaction_id"]) if "interaction_id" in meta else None
        greet = [x["data"].get("interaction_t") for x in lines
                 if x["type"] == "greeting" and x["data"]["opener"] == "robot"]  # fmt: skip
        if inter is not None and inter.opener == "user" and greet:
            out["collisions"] += greet[0] < float(inter.meta["utterance_s"])
        out["visitor-opened"] += inter is not None and inter.opener == "user"
    return out


def _backend_check(log: Path, url: str) -> dict:
    """Each session's log lines against what the back-end stored (by client_ref)."""
    import httpx

    from sayhi.runtime.backend import record_request

    lost = doubled = expected = 0
    with httpx.Client(base_url=url, headers={"X-API-Key": ROBOT_KEY}, timeout=30) as client:
        for folder in (p for p in log.iterdir() if (p / "session.jsonl").is_file()):
            sid = folder.name
            want = Counter()
            for raw in (folder / "session.jsonl").read_text().splitlines():
                for _path, body in record_request(sid, json.loads(raw)):
                    ref = body.get("client_ref") or body.get("data", {}).get("client_ref")
                    if ref:
                        want[ref] += 1
            got = Counter(_refs(client, f"/sessions/{sid}/events")
                          + _refs(client, f"/sessions/{sid}/utterances"))  # fmt: skip
            expected += len(want)
            lost += sum(1 for r in want if r not in got)
            doubled += sum(n - 1 for n in got.values() if n > 1)
    return {"records": expected, "lost": lost, "doubled": doubled}


def _refs(client, path: str) -> list[str]:
    refs, cursor = [], None
    while True:
        r = client.get(path, params={"limit": 1000, **({"cursor": cursor} if cursor else {})})
        r.raise_for_status()
        refs += [row.get("client_ref") or (row.get("data") or {}).get("client_ref")
                 for row in r.json()]  # fmt: skip
        cursor = r.headers.get("X-Next-Cursor")
        if not cursor:
            return [x for x in refs if x]


def _ids_for(dataset: Path, seconds: float) -> list[str]:
    from sayhi.data import open_dataset

    m = open_dataset(dataset).manifest
    per = list(zip(m["interaction_id"], m["n_frames"] / 10.0 + 4.0, strict=True))
    ids, total = [], 0.0
    while total < seconds:
        for iid, s in per:
            ids.append(iid)
            total += s
            if total >= seconds:
                break
    return ids


def _print(title: str, summary, robot, notices, tracebacks, memory, wall, sessions, records):
    stages = summary.stages or {}
    print(f"\n## {title} (simulated visitors)")
    print(f"clock {summary.frames / 36000:.2f} h of visitors; wall {wall:.0f} s; "
          f"frames {summary.frames}; overruns {summary.overruns}; "
          f"frames dropped {summary.dropped}")  # fmt: skip
    print(f"sessions {sessions['sessions']}; visitor-opened {sessions['visitor-opened']}; "
          f"collisions {sessions['collisions']}; deaf sessions {robot.unheard_up} "
          f"(unheard over the robot's speech, a hang or a drop: {robot.unheard_over}); "
          f"tracebacks {len(tracebacks)}")  # fmt: skip
    if robot.deaf_at:
        print("deaf lines began at clock s: " + ", ".join(f"{t:.1f}" for t in robot.deaf_at[:20]))
    print("stage      median ms   p99 ms")
    for name, st in stages.items():
        print(
            f"{name:<10} {st.get('median_ms', float('nan')):9.2f} {st.get('p99_ms', float('nan')):8.2f}"
        )
    print(f"resident memory: {memory['warm']:.1f} MB after warm-up, {memory['end']:.1f} MB at "
          f"the end: {memory['end'] - memory['warm']:+.1f} MB")  # fmt: skip
    if records is not None:
        print(f"records: {records['records']} logged, {records['lost']} lost, "
              f"{records['doubled']} doubled at the back-end (after resending what was left "
              f"on disk, as the next start does; sessions still unsent: {records['left']})")  # fmt: skip
    print("faults injected: " + (", ".join(f"{k} {v}" for k, v in sorted(robot.faults.items()))
                                 or "none"))  # fmt: skip
    for tb in tracebacks:
        print(tb)
    shown = [n for n in notices if "unreachable" in n or "reachable again" in n][:6]
    print("notices (first): " + " | ".join(shown))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hours", type=float, default=8.0, help="clock hours as fast as possible")
    p.add_argument(
        "--realtime-minutes",
        type=float,
        default=20.0,
        help="minutes in real time, against the chaos robot and a calm one (0: skip)",
    )
    p.add_argument("--model", type=Path, help="policy folder (default: a small one trained here)")
    p.add_argument("--interactions", type=int, default=60, help="simulated visitors to cycle")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument(
        "--warmup-s",
        type=float,
        default=600.0,
        help="wall seconds of warm-up before the memory baseline",
    )
    p.add_argument(
        "--outage-every-s",
        type=float,
        default=3600.0,
        help="the back-end is stopped every this many seconds of the loop's clock",
    )
    p.add_argument(
        "--outage-s", type=float, default=60.0, help="seconds of the loop's clock it stays down"
    )
    p.add_argument("--keep", type=Path, help="keep the run's folders here")
    p.add_argument(
        "--max-wall-s",
        type=float,
        default=float("inf"),
        help="end each run after this many wall seconds (its figures are of what ran)",
    )
    args = p.parse_args()
    tmp = Path(args.keep or tempfile.mkdtemp(prefix="sayhi-soak-"))
    tmp.mkdir(parents=True, exist_ok=True)
    dataset = _dataset(tmp, args.interactions, args.seed)
    model = args.model or train_tiny_model(dataset, tmp / "model")
    serve = Serve(tmp / "serve").start()
    runs = [("as fast as possible", False, True, args.hours * 3600.0)] if args.hours > 0 else []
    if args.realtime_minutes > 0:
        runs += [("real time, misbehaving robot", True, True, args.realtime_minutes * 60.0),
                 ("real time, robot that answers at once", True, False,
                  args.realtime_minutes * 60.0)]  # fmt: skip
    try:
        for k, (title, realtime, chaos, seconds) in enumerate(runs):
            log = tmp / f"log-{k}"
            ids = _ids_for(dataset, seconds)
            print(f"{title}: {len(ids)} visitors, {seconds / 3600:.2f} clock hours ...",
                  flush=True)  # fmt: skip
            summary, robot, notices, tbs, memory, wall = _run(
                args, dataset, model, log, serve, ids, realtime=realtime, chaos=chaos,
                seed=args.seed + k)  # fmt: skip
            (tmp / f"notices-{k}.txt").write_text("\n".join(notices) + "\n")
            left = _drain(log, serve.url, 600.0)
            records = {**_backend_check(log, serve.url), "left": left}
            _print(title, summary, robot, notices, tbs, memory, wall,
                   _sessions(log, dataset), records)  # fmt: skip
    finally:
        serve.stop()
    print(f"\nfolders in {tmp}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
