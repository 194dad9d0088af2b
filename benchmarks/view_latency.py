"""Benchmark the live view: how often the page is updated, and how late a decision shows.

A real back-end (SQLite, on a thread) and a real headless Chromium page
logged in at /view; a replayed visit (simulated visitor, the demo's small
timing policy) posts its events at the loop's 10 fps, as ``sayhi run`` will.
The page records the wall-clock arrival of every server-sent batch and of
every decision frame in it (same machine, same clock as the poster).

Run from the repository root::

    PYTHONPATH=src python benchmarks/view_latency.py [--visits 2] [--speed 1]

Prints, median and p99:

- the interval between pushed batches holding decisions at the page, against the baseline of
  the interval between the decisions the loop posted (same run): the ratio
  says whether the page keeps up with the loop (1.0) or batches (> 1);
- the delay from a decision's acknowledged POST to its arrival in the page
  (the stream pushes every 100 ms, so up to ~100 ms is by design).
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from sayhi.server import ServerConfig, create_app  # noqa: E402
from sayhi.server._view import ViewServer  # noqa: E402
from sayhi.server._viewdemo import DemoVisit, demo_policy, replay_visit  # noqa: E402

KEYS = {name: f"{name}-key-for-the-view-benchmark" for name in ("robot", "admin", "viewer")}
RESET = "() => { window.__arrivals = []; window.__frames = {}; }"
RECORD = """() => {
  window.sayhiView.source.addEventListener('items', (e) => {
    const now = Date.now(), items = JSON.parse(e.data);
    if (items.some((i) => i.type === 'timing_decision')) window.__arrivals.push(now);
    for (const i of items) if (i.type === 'timing_decision') window.__frames[i.data.frame] = now;
  });
}"""


def _stats(values: list[float]) -> tuple[float, float]:
    values = sorted(values)
    return statistics.median(values), values[min(len(values) - 1, int(0.99 * len(values)))]


class _TimedClient(httpx.Client):
    """The robot's client, noting when each timing decision's POST was acknowledged."""

    acked: dict[int, float]

    def post(self, url, *args, **kwargs):
        response = super().post(url, *args, **kwargs)
        body = kwargs.get("json") or {}
        if body.get("type") == "timing_decision":
            self.acked[body["data"]["frame"]] = time.time() * 1000
        return response


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--visits", type=int, default=2)
    parser.add_argument("--speed", type=float, default=1.0)
    parser.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    policy, interactions = demo_policy(0)
    tmp = Path(tempfile.mkdtemp(prefix="sayhi-view-bench-"))
    config = ServerConfig(database_url=f"sqlite:///{tmp / 'b.db'}", robot_key=KEYS["robot"],
                          admin_key=KEYS["admin"], viewer_key=KEYS["viewer"], llm=None,
                          purge_every_h=0)  # fmt: skip
    gaps, posted, delays = [], [], []
    with ViewServer(create_app(config)) as server, sync_playwright() as p:
        browser = p.chromium.launch(executable_path=args.chromium,
                                    args=["--no-sandbox", "--disable-gpu"])  # fmt: skip
        page = browser.new_page()
        page.goto(server.url)
        page.fill("#key", KEYS["viewer"])
        page.click("#login")
        page.wait_for_selector("#connection.live")
        page.evaluate(RECORD)
        for k in range(args.visits):
            page.evaluate(RESET)
            robot = _TimedClient(base_url=server.base, headers={"X-API-Key": KEYS["robot"]})
            robot.acked = {}
            visitor = interactions[k % len(interactions)]
            worker = threading.Thread(target=replay_visit, args=(
                robot, visitor, policy, DemoVisit(station_id=f"bench-{k}", speed=args.speed)))  # fmt: skip
            worker.start()
            worker.join()
            time.sleep(0.5)
            arrivals = page.evaluate("window.__arrivals")
            frames = {int(f): t for f, t in page.evaluate("window.__frames").items()}
            gaps += [b - a for a, b in zip(arrivals, arrivals[1:], strict=False)]
            acks = [robot.acked[f] for f in sorted(robot.acked)]
            posted += [b - a for a, b in zip(acks, acks[1:], strict=False)]
            delays += [frames[f] - robot.acked[f] for f in robot.acked if f in frames]
            missing = len(robot.acked) - sum(f in frames for f in robot.acked)
            print(f"visit {k + 1}: {len(robot.acked)} decisions posted, {missing} not shown")
            robot.close()
        browser.close()
    shutil.rmtree(tmp, ignore_errors=True)
    (g50, g99), (p50, p99), (d50, d99) = _stats(gaps), _stats(posted), _stats(delays)
    print(f"decisions posted (baseline): interval median {p50:.0f} ms, p99 {p99:.0f} ms "
          f"({1000 / p50:.1f} per s)")  # fmt: skip
    print(f"batches pushed to the page:  interval median {g50:.0f} ms, p99 {g99:.0f} ms "
          f"({1000 / g50:.1f} per s); ratio to the baseline {g50 / p50:.2f} (median)")  # fmt: skip
    print(f"POST acknowledged -> in the page: median {d50:.0f} ms, p99 {d99:.0f} ms "
          f"over {len(delays)} decisions")  # fmt: skip


if __name__ == "__main__":
    main()
