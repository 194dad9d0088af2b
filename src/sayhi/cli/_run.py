"""The live system: ``sayhi run``, ``sayhi dataset from-sessions``, ``sayhi prune-sessions``."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import typer

from sayhi._option import option
from sayhi.cli._app import app, dataset_app
from sayhi.cli._options import Parsed, with_options
from sayhi.runtime import LIVE_SMOOTHING, LaunchOptions, StationOptions, ViewOptions
from sayhi.runtime.recording import LabelRule


def _notice(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass(frozen=True)
class RunCommandOptions:
    """The options of ``sayhi run`` that are not the station's or the launch's."""

    consent: str | None = option(
        None, "server (buzzer, via the back-end) or always (a lab); default: server with "
        "--server, else always.")  # fmt: skip
    greeting: str | None = option(
        None, "Always say this greeting (default: the type classifier's choice)."
    )
    min_dwell: int | None = option(
        None,
        f"Paper's pipeline only: frames a new action must win in a row (default "
        f"{LIVE_SMOOTHING.min_dwell}). A window policy's own commit rule decides: ignored there.",
    )
    hysteresis: float | None = option(
        None, f"Paper's pipeline only: score margin to switch action (default "
        f"{LIVE_SMOOTHING.hysteresis}). Ignored for a window policy.")  # fmt: skip
    view: bool = option(
        False, "Serve the live view (a robot without --server; the back-end has its own)."
    )


def _smoothing(o: RunCommandOptions):
    """The paper's pipeline's smoothing: None (the live default) unless one knob is given."""
    from sayhi.timing import Smoothing

    if o.min_dwell is None and o.hysteresis is None:
        return None
    return Smoothing(LIVE_SMOOTHING.min_dwell if o.min_dwell is None else o.min_dwell,
                     LIVE_SMOOTHING.hysteresis if o.hysteresis is None else o.hysteresis)  # fmt: skip


def _open_view(o: RunCommandOptions, args: Parsed, opts: LaunchOptions):
    """(the view server, its sink) with --view, else (None, None); said before anything opens."""
    if not o.view:
        return None, None
    if opts.server:
        from sayhi.errors import ConfigError

        raise ConfigError(f"--view is for a robot without a back-end: with --server the page is "
                          f"{opts.server.rstrip('/')}/view (sayhi serve)")  # fmt: skip
    from sayhi.runtime import open_view

    return open_view(opts.station.station_id, args.build(ViewOptions), notice=_notice)


@app.command("run")
@with_options(LaunchOptions, StationOptions, RunCommandOptions, ViewOptions)
def run(args: Parsed) -> None:
    """Run the robot: camera or file -> presence -> consent -> timing -> greeting -> dialogue."""
    from sayhi.runtime import StatusLine, build_loop, constant_greeter, default_greeter

    o = args.build(RunCommandOptions)
    consent = o.consent or ("server" if args.get(LaunchOptions, "server") else "always")
    if consent == "always":
        _notice("consent: always (every person present is taken as consenting: a lab setting)")
    station = args.build(StationOptions, consent=consent)
    opts = args.build(LaunchOptions, station=station, policy_smoothing=_smoothing(o))
    greeter = constant_greeter(o.greeting) if o.greeting else default_greeter()
    view_server, sink = _open_view(o, args, opts)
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
            f"p99 {total.get('p99_ms', 0):.1f} ms; log in '{opts.log}'")  # fmt: skip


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
