"""``sayhi run --view``: the loop's records reach the view's hub and its page, nothing before consent."""

from __future__ import annotations

import io
import json
import os
import subprocess
import sys
import time
from collections import Counter

import httpx
from runtime_helpers import free_port, visitor_script

from sayhi.runtime import StationOptions, constant_greeter
from sayhi.runtime._launch import LaunchOptions, build_loop
from sayhi.runtime._view import ViewSink
from sayhi.runtime.sources import ReplaySource
from sayhi.server import ViewHub


def _first_user_opened(dataset):
    from sayhi.data import open_dataset

    ds = open_dataset(dataset)
    return [r["interaction_id"] for _, r in ds.manifest.iterrows() if r["opener"] == "user"][:1]


def test_every_record_of_a_session_reaches_the_hub_and_only_the_state_before(
    sim_dataset, tiny_model, tmp_path
):
    ids = _first_user_opened(sim_dataset)
    src = ReplaySource(sim_dataset, ids)
    for _ in iter(src.read, None):
        pass
    script = visitor_script(src.spans, tmp_path / "v.txt")
    o = LaunchOptions(model=tiny_model, replay=sim_dataset, interactions=tuple(ids),
                      robot=f"console:{script}", log=tmp_path / "log",
                      station=StationOptions(station_id="bonn-1", consent="always"))  # fmt: skip
    notices: list[str] = []
    loop = build_loop(o, constant_greeter("Hallo!"), notice=notices.append,
                      robot_options={"out": io.StringIO()})  # fmt: skip
    from sayhi.server import ViewHubOptions

    hub = ViewHub(ViewHubOptions(backlog=100_000))
    loop.sinks.append(ViewSink(hub, "bonn-1", notice=notices.append))
    summary = loop.run()
    assert len(summary.sessions) == 1 and not [n for n in notices if "live view" in n]
    (folder,) = [p for p in (tmp_path / "log").iterdir() if (p / "session.jsonl").is_file()]
    local = [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]
    items = hub.since(0)
    # before the session (nobody, then someone waiting for consent) only station states
    first = next(k for k, i in enumerate(items) if i["type"] != "state")
    assert all(i["session_id"] is None for i in items[:first])
    assert [i["data"]["state"] for i in items[:first]][:1] == ["waiting_consent"]
    shown = Counter(i["type"] for i in items if i["type"] != "state")
    assert shown == Counter(x["type"] for x in local if x["type"] != "state")
    assert {i["session_id"] for i in items if i["type"] != "state"} == {folder.name}
    decisions = [i["data"] for i in items if i["type"] == "timing_decision"]
    assert decisions == [x["data"] for x in local if x["type"] == "timing_decision"]
    said = [(i["data"]["seq"], i["data"]["speaker"]) for i in items if i["type"] == "utterance"]
    assert [s for s, _ in said] == list(range(1, len(said) + 1)) and (
        "robot" in dict(said).values()
    )
    assert hub.stations()["bonn-1"]["state"] == "idle"  # the session ended


def test_sayhi_run_view_serves_the_page_and_streams_the_session(sim_dataset, tiny_model,
                                                                 tmp_path):  # fmt: skip
    from sayhi.data import open_dataset

    manifest = open_dataset(sim_dataset).manifest
    ids = [manifest.sort_values("n_frames").iloc[0]["interaction_id"]]  # the shortest: real time
    port, key = free_port(), "k" * 24
    cmd = [sys.executable, "-m", "sayhi", "run", "--model", str(tiny_model), "--replay",
           str(sim_dataset), "--interaction", ids[0], "--realtime", "--log", str(tmp_path / "log"),
           "--consent", "always", "--greeting", "Hallo!", "--view", "--view-port", str(port)]  # fmt: skip
    env = {**os.environ, "SAYHI_VIEWER_KEY": key}
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)  # fmt: skip
    try:
        base = f"http://127.0.0.1:{port}"
        deadline = time.monotonic() + 60
        while True:
            try:
                if httpx.get(f"{base}/view/api/config", headers={"X-API-Key": key}).status_code:
                    break
            except httpx.TransportError:
                assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
                time.sleep(0.2)
        assert httpx.get(f"{base}/view/api/config").status_code == 401  # no key, no page
        seen: set[str] = set()
        with httpx.stream("GET", f"{base}/view/stream", headers={"X-API-Key": key},
                          timeout=30) as r:  # fmt: skip
            for line in r.iter_lines():
                if line.startswith("data:"):
                    seen |= {i["type"] for i in json.loads(line[5:])}
                if {"session_start", "timing_decision"} <= seen:
                    break
        assert {"session_start", "timing_decision"} <= seen
    finally:
        _, err = proc.communicate(timeout=120)
    assert proc.returncode == 0, err
    assert f"live view: {base}/view (viewer key {key})" in err
