"""The station's recording in real time: three 640x480 cameras and a microphone, against a real
``sayhi serve``, with the back-end's recording switched on and then off.

Inputs (``_station_inputs.py``): three 640x480 files of ``--minutes`` at 10 fps
made from the carphone clip (upscaled, looped; the man comes for 60 s and goes
for 15 s, so sessions end and new ones open) and a 16 kHz wav (room noise, an
espeak-ng visitor in each visit). A real ``sayhi serve`` (SQLite, no LLM) in a
temporary folder. Two runs of the very command of issue 23, one after the
other, each a ``sayhi run`` process at this process's priority (run the
script without ``nice``)::

    sayhi run --video a.mp4 --video b.mp4 --video c.mp4 --audio a.wav --robot console \\
      --server URL --consent always --realtime --model M --log L

- ``off``: ``PUT /admin/recording {video: false, audio: false}`` first (features only);
- ``on``: ``{video: true, audio: true}``: each session's camera-0/1/2.mp4 and
  audio.m4a go to the back-end.

Prints, per run: decision frames taken and dropped (the loop's deadlines
missed: ``sayhi run``'s summary line), the per-frame median / p99, the
sessions; for ``on`` also per session the video frames the recorder kept and
dropped (its ``recording`` record) and the seconds of audio and video the
back-end stored against the session's length; and the machine's load
(``os.getloadavg``) before and after each run. The target of issue 23: the
``on`` run drops no decision frame that the ``off`` run keeps.

    .venv/bin/python benchmarks/station_recording.py --minutes 10
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _station_inputs import camera_videos, small_model, station_audio

ROBOT_KEY, ADMIN_KEY = "bench-robot-key-0123456789", "bench-admin-key-0123456789"
STATION = "station-1"
_SUMMARY = re.compile(r"(\d+) frames, (\d+) session\(s\) (\[.*?\]), (\d+) overrun\(s\), (\d+) "
                      r"dropped; per frame median ([\d.]+) ms, p99 ([\d.]+) ms")  # fmt: skip


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict:
    src = str(Path(__file__).resolve().parents[1] / "src")
    path = os.pathsep.join(p for p in (src, os.environ.get("PYTHONPATH")) if p)
    return {**os.environ, "PYTHONPATH": path, "SAYHI_ROBOT_KEY": ROBOT_KEY,
            "SAYHI_ADMIN_KEY": ADMIN_KEY}  # fmt: skip


def _serve(folder: Path):
    """A real ``sayhi serve`` on 127.0.0.1: ``(process, url)`` once it is ready."""
    import httpx

    folder.mkdir(parents=True, exist_ok=True)
    port = _free_port()
    args = [sys.executable, "-m", "sayhi", "serve", "--port", str(port), "--database-url",
            f"sqlite:///{folder / 'sayhi.db'}", "--data-dir", str(folder), "--no-llm",
            "--log-level", "warning", "--purge-every", "0"]  # fmt: skip
    log = (folder / "server.log").open("ab")
    proc = subprocess.Popen(args, env=_env(), stdout=log, stderr=log)
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise SystemExit((folder / "server.log").read_text()[-2000:])
        try:
            if httpx.get(url + "/ready", timeout=1).status_code == 200:
                return proc, url
        except httpx.HTTPError:
            pass
        time.sleep(0.3)
    proc.terminate()
    raise SystemExit("sayhi serve did not become ready in 120 s")


def _run(name: str, url: str, inputs: dict, log: Path) -> dict:
    """One ``sayhi run`` process; its summary line, parsed."""
    cmd = [sys.executable, "-m", "sayhi", "run", "--model", str(inputs["model"]),
           *[a for v in inputs["videos"] for a in ("--video", str(v))],
           "--audio", str(inputs["audio"]), "--robot", "console", "--server", url,
           "--consent", "always", "--realtime", "--greeting", "Hallo!", "--log", str(log),
           "--station", STATION]  # fmt: skip
    load = os.getloadavg()
    t0 = time.monotonic()
    proc = subprocess.run(cmd, env=_env(), capture_output=True, text=True, stdin=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    (log.parent / f"{name}.stderr").write_text(proc.stderr)
    found = _SUMMARY.search(proc.stderr)
    if proc.returncode != 0 or found is None:
        raise SystemExit(f"{name}: sayhi run exited {proc.returncode}: {proc.stderr[-3000:]}")
    frames, sessions, reasons, overruns, dropped, med, p99 = found.groups()
    return {"frames": int(frames), "sessions": int(sessions), "reasons": reasons,
            "overruns": int(overruns), "dropped": int(dropped), "median": float(med),
            "p99": float(p99), "wall_s": wall, "load_before": load,
            "load_after": os.getloadavg()}  # fmt: skip


def _seconds(data: bytes, suffix: str) -> float:
    """Seconds of a stored recording (its stream's duration), read back with PyAV."""
    import av

    with tempfile.NamedTemporaryFile(suffix=suffix) as f:
        f.write(data)
        f.flush()
        with av.open(f.name) as c:
            s = c.streams[0]
            return float(s.duration * s.time_base) if s.duration else 0.0


def _sessions(log: Path, url: str) -> list[dict]:
    """Per session of the ``on`` run: the recorder's counts and what the back-end stored."""
    import httpx

    client = httpx.Client(base_url=url, headers={"X-API-Key": ADMIN_KEY}, timeout=60)
    out = []
    for folder in sorted(p for p in log.iterdir() if (p / "session.jsonl").is_file()):
        lines = [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]
        said = next((x["data"] for x in lines if x["type"] == "recording"), None)
        end = next((x["data"]["t"] for x in lines if x["type"] == "session_end"), None)
        stored = {}
        for row in client.get(f"/admin/sessions/{folder.name}/media").json():
            body = client.get(f"/admin/sessions/{folder.name}/media/{row['name']}").content
            stored[row["name"]] = round(_seconds(body, Path(row["name"]).suffix), 2)
        out.append({"session": folder.name[:8], "length_s": end, "recorder": said,
                    "stored_s": stored})  # fmt: skip
    return out


def _print(name: str, r: dict) -> None:
    print(f"{name:3s}: {r['frames']} decision frames, {r['dropped']} dropped "
          f"({r['overruns']} overruns), per frame median {r['median']:.1f} / p99 "
          f"{r['p99']:.1f} ms, {r['sessions']} session(s) {r['reasons']}, {r['wall_s']:.0f} s "
          f"wall; load {r['load_before'][0]:.1f} before, {r['load_after'][0]:.1f} after "
          f"(1-min averages)", flush=True)  # fmt: skip


def main() -> None:
    import httpx

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="Length of the inputs.")
    ap.add_argument("--keep", type=Path, help="Keep the inputs, logs and back-end here.")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as t:
        tmp = args.keep or Path(t)
        tmp.mkdir(parents=True, exist_ok=True)
        seconds = args.minutes * 60
        print(f"making {args.minutes:g} min of three 640x480 cameras and audio ...", flush=True)
        inputs = {"model": small_model(tmp), "videos": camera_videos(tmp, seconds),
                  "audio": station_audio(tmp / "a.wav", seconds)}  # fmt: skip
        serve, url = _serve(tmp / "serve")
        admin = httpx.Client(base_url=url, headers={"X-API-Key": ADMIN_KEY}, timeout=30)
        try:
            results = {}
            for name, on in (("off", False), ("on", True)):
                r = admin.put("/admin/recording", json={"station_id": STATION, "video": on,
                                                        "audio": on})  # fmt: skip
                r.raise_for_status()
                results[name] = _run(name, url, inputs, tmp / f"log-{name}")
                _print(name, results[name])
            time.sleep(5)  # the last session's upload
            for s in _sessions(tmp / "log-on", url):
                print(
                    f"  on, session {s['session']}: {s['length_s']} s; recorder "
                    f"{s['recorder']}; stored (s) {s['stored_s']}"
                )
        finally:
            serve.terminate()
            serve.wait(timeout=30)
        extra = results["on"]["dropped"] - results["off"]["dropped"]
        print(
            f"decision frames dropped: off {results['off']['dropped']}, on "
            f"{results['on']['dropped']} ({extra:+d} with recording; target: none more)"
        )


if __name__ == "__main__":
    main()
