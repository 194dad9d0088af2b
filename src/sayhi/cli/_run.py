"""The live system: ``sayhi run``, ``sayhi dataset from-sessions``, ``sayhi prune-sessions``."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from sayhi.cli._app import app, dataset_app
from sayhi.runtime import (
    CAMERAS,
    LIVE_SMOOTHING,
    ROBOTS,
    LaunchOptions,
    StationOptions,
    ViewOptions,
)
from sayhi.runtime.recording import LabelRule

_S = StationOptions()
_V = ViewOptions()
_L = LaunchOptions.__dataclass_fields__


def _default(name: str):
    return _L[name].default


def _notice(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@app.command("run")
def run(
    model: Path = typer.Option(..., "--model", help="Model folder (sayhi train)."),
    camera: list[str] = typer.Option(
        None,
        help=f"Camera index (0), stream URL (OpenCV's), or {CAMERAS.usage()}. "
        "Repeatable: the first decides (features, policy), the others are read on their own "
        "threads for presence (and recording).",
    ),
    video: list[Path] = typer.Option(
        None, help="A video file. Repeatable, as --camera: the first decides."
    ),  # fmt: skip
    replay: Path = typer.Option(None, help="A dataset: its feature rows past the extractor."),
    interaction: list[str] = typer.Option(
        None, help="With --replay: only this interaction (repeatable)."
    ),  # fmt: skip
    split: str = typer.Option(None, help="With --replay: only this split (test, train or all)."),
    robot: str = typer.Option(
        _default("robot"),
        help=f"{ROBOTS.usage()}; other packages add kinds (docs/ARCHITECTURE.md).",
    ),
    server: str = typer.Option(
        None, help="Back-end URL (sayhi serve), e.g. http://127.0.0.1:8000."
    ),
    robot_key: str = typer.Option(None, envvar="SAYHI_ROBOT_KEY", help="The back-end's robot key."),
    station: str = typer.Option(_S.station_id, help="Station id at the back-end."),
    consent: str = typer.Option(
        None,
        help="server (buzzer, via the back-end) or always (a lab); "
        "default: server with --server, else always.",
    ),
    realtime: bool = typer.Option(
        False,
        "--realtime/--as-fast-as-possible",
        help="Files: play at their own rate, or as fast as possible.",
    ),
    log: Path = typer.Option(_default("log"), help="Local log folder (one folder per session)."),
    greeting: str = typer.Option(
        None, help="Always say this greeting (default: the type classifier's choice)."
    ),  # fmt: skip
    locale: str = typer.Option(_S.locale, help="Language the robot opens in (de, en)."),
    min_dwell: int = typer.Option(
        None,
        help=f"Paper's pipeline only: frames a new action must win in a row (default "
        f"{LIVE_SMOOTHING.min_dwell}). A window policy's own commit rule decides: ignored there.",
    ),  # fmt: skip
    hysteresis: float = typer.Option(
        None,
        help=f"Paper's pipeline only: score margin to switch action (default "
        f"{LIVE_SMOOTHING.hysteresis}). Ignored for a window policy.",
    ),  # fmt: skip
    presence: str = typer.Option(
        _default("presence"), help="auto (HOG, then MediaPipe pose), hog, mediapipe, yolo."
    ),  # fmt: skip
    yolo_weights: Path = typer.Option(None, help="With --presence yolo: a local .pt file."),
    audio: str = typer.Option(
        None,
        help="The station's microphone: an audio/video file (any container FFmpeg reads) or a "
        "capture device (PortAudio: a number, a name, default). The visitor's voice (Silero "
        "VAD, the robot's own speech masked out) makes the robot listen, never talk over them.",
    ),
    record_video: bool = typer.Option(
        False,
        help="A lab without --server: record each session (camera-K.mp4 per camera, audio.m4a "
        "with --audio). With --server the back-end's switch for the station decides.",
    ),
    blur_faces: bool = typer.Option(False, help="Blur faces in recorded video, every camera."),
    reminder: str = typer.Option(_S.reminder_text, help="Said to a person without consent."),
    reminder_interval: float = typer.Option(
        _S.reminder_interval_s, help="Seconds between reminders."
    ),  # fmt: skip
    lost_after: float = typer.Option(
        _S.lost_after_s, help="Seconds without a person that end a session."
    ),  # fmt: skip
    listen_timeout: float = typer.Option(
        _S.listen_timeout_s,
        help="Paper's pipeline: greet after listening this long in silence "
        "(a window policy's commit rule holds its own deadline).",
    ),  # fmt: skip
    session_timeout: float = typer.Option(_S.session_timeout_s, help="Longest session, seconds."),
    retention_days: float = typer.Option(
        _default("retention_days"), help="Delete local session folders older than this at start."
    ),
    view: bool = typer.Option(
        False, help="Serve the live view (a robot without --server; the back-end has its own)."
    ),  # fmt: skip
    view_host: str = typer.Option(_V.host, help="With --view: address to listen on."),
    view_port: int = typer.Option(_V.port, help="With --view: port (0: a free one)."),
    viewer_key: str = typer.Option(
        None, envvar="SAYHI_VIEWER_KEY", help="With --view: the page's key (default: generated)."
    ),  # fmt: skip
    threads: int = typer.Option(
        _default("threads"), help="Threads of torch, OpenMP, BLAS and OpenCV (said at start)."
    ),  # fmt: skip
) -> None:
    """Run the robot: camera or file -> presence -> consent -> timing -> greeting -> dialogue."""
    from sayhi.runtime import StatusLine, build_loop, constant_greeter, default_greeter
    from sayhi.timing import Smoothing

    consent = consent or ("server" if server else "always")
    if consent == "always":
        _notice("consent: always (every person present is taken as consenting: a lab setting)")
    st = StationOptions(station_id=station, consent=consent, locale=locale,
                        reminder_text=reminder, reminder_interval_s=reminder_interval,
                        lost_after_s=lost_after, listen_timeout_s=listen_timeout,
                        session_timeout_s=session_timeout)  # fmt: skip
    smoothing = None
    if min_dwell is not None or hysteresis is not None:
        smoothing = Smoothing(
            LIVE_SMOOTHING.min_dwell if min_dwell is None else min_dwell,
            LIVE_SMOOTHING.hysteresis if hysteresis is None else hysteresis,
        )
    opts = LaunchOptions(model=model, camera=tuple(camera or ()) or None,
                         video=tuple(video or ()) or None, replay=replay,
                         interactions=tuple(interaction or ()), split=split,
                         policy_smoothing=smoothing, robot=robot, server=server,
                         robot_key=robot_key, realtime=realtime, log=log,
                         presence=presence,
                         yolo_weights=yolo_weights, audio=audio, record_video=record_video,
                         blur_faces=blur_faces, retention_days=retention_days,
                         threads=threads, station=st)  # fmt: skip
    greeter = constant_greeter(greeting) if greeting else default_greeter()
    if view and server:
        from sayhi.errors import ConfigError

        raise ConfigError(f"--view is for a robot without a back-end: with --server the page is "
                          f"{server.rstrip('/')}/view (sayhi serve)")  # fmt: skip
    view_server = sink = None
    if view:  # first: a bad key or a busy port is said before anything is opened
        from sayhi.runtime import open_view

        view_server, sink = open_view(st.station_id, ViewOptions(view_host, view_port, viewer_key),
                                      notice=_notice)  # fmt: skip
    status = StatusLine(sys.stderr)  # on a terminal only
    try:
        loop = build_loop(opts, greeter, notice=status.notice)
        loop.status = status
        if sink is not None:
            loop.sinks.append(sink)
        summary = loop.run()
    finally:
        if view_server is not None:
            view_server.stop()
    total = summary.stages.get("total", {})
    _notice(f"{summary.frames} frames, {len(summary.sessions)} session(s) "
            f"{[r for _, r in summary.sessions]}, {summary.overruns} overrun(s), "
            f"{summary.dropped} dropped; per frame median {total.get('median_ms', 0):.1f} ms, "
            f"p99 {total.get('p99_ms', 0):.1f} ms; log in '{log}'")  # fmt: skip


@dataset_app.command("from-sessions")
def from_sessions(
    logdir: Path = typer.Argument(..., help="The log folder of sayhi run."),
    out: Path = typer.Option(..., "--out", "-o", help="Dataset folder to write (new)."),
    n_test: int = typer.Option(0, help="Hold out this many sessions as the test split."),
    close_m: float = typer.Option(
        LabelRule.close_m,
        help="Distance proxy (m) under which a visitor counts as close (farther: wait).",
    ),  # fmt: skip
    server: str = typer.Option(None, help="Back-end: leave out (and delete) erased sessions."),
    robot_key: str = typer.Option(None, envvar="SAYHI_ROBOT_KEY"),
    seed: int = typer.Option(0),
) -> None:
    """Turn recorded sessions into a labelled dataset that `sayhi train` reads."""
    from sayhi.errors import DatasetError
    from sayhi.runtime.recording import sessions_to_dataset

    if not logdir.is_dir():
        raise DatasetError(f"log folder '{logdir}' does not exist")
    if server:
        _prune(logdir, server, robot_key, None)
    written, skipped = sessions_to_dataset(logdir, out, rule=LabelRule(close_m=close_m),
                                           n_test=n_test, seed=seed)  # fmt: skip
    print(f"'{out}': {written} interaction(s) from sessions; {skipped} session(s) without an "
          "opening left out")  # fmt: skip


def _prune(logdir: Path, server: str | None, robot_key: str | None, retention: float | None):
    from sayhi.runtime.backend import HttpBackend
    from sayhi.runtime.recording import prune_sessions

    backend = HttpBackend(server, robot_key or "", "prune", logdir, notice=_notice) \
        if server else None  # fmt: skip
    try:
        return prune_sessions(logdir, retention_days=retention,
                              exists=backend.session_exists if backend else None)  # fmt: skip
    finally:
        if backend is not None:
            backend.close(timeout_s=0)


@app.command("prune-sessions")
def prune(
    logdir: Path = typer.Argument(..., help="The log folder of sayhi run."),
    server: str = typer.Option(None, help="Back-end: delete sessions it no longer has (erased)."),
    robot_key: str = typer.Option(None, envvar="SAYHI_ROBOT_KEY"),
    retention_days: float = typer.Option(None, help="Delete sessions older than this."),
) -> None:
    """Apply the back-end's erasure and a retention to local session recordings."""
    removed = _prune(logdir, server, robot_key, retention_days)
    print(f"'{logdir}': {len(removed)} session folder(s) deleted")
