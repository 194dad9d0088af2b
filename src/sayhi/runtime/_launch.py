"""Putting a station together from options: what ``sayhi run`` calls.

:func:`build_loop` opens the source, model, robot, back-end and log and
returns a ready :class:`~sayhi.runtime.LiveLoop`; extra sinks (a live view)
are one ``loop.sinks.append(sink)`` away.
"""

from __future__ import annotations

import datetime as dt
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sayhi._option import option
from sayhi.errors import ConfigError
from sayhi.runtime._greeter import Greeter
from sayhi.runtime._machine import Station, StationOptions
from sayhi.runtime._process import check_threads, ignore_sigprof, limit_threads
from sayhi.runtime._registry import CAMERAS, ROBOTS
from sayhi.runtime._robot import open_robot
from sayhi.runtime._runner import Clock, LiveLoop, RunOptions
from sayhi.schema import N_FEATURES
from sayhi.timing import LIVE_SMOOTHING, Smoothing

__all__ = ["LIVE_SMOOTHING", "LaunchOptions", "build_loop", "warm_up"]


@dataclass(frozen=True)
class LaunchOptions:
    """Everything ``sayhi run`` sets.

    Parameters
    ----------
    camera, video, replay : one of them
        ``camera``: index or stream URL; ``video``: a file; ``replay``: a
        dataset folder. ``camera`` and ``video`` may be several (a tuple,
        ``--camera 0 --camera 1``): the first is the decision camera, the
        others are read on their own threads, for presence and recording.
    interactions : tuple of str
        With ``replay``: only these interactions (default: all).
    split : str, optional
        With ``replay``: only the interactions of this split (``test``).
    model : Path
        A model folder (``load_policy``).
    policy_smoothing : Smoothing, optional
        The paper's pipeline's smoothing, which decides its action (None:
        :data:`LIVE_SMOOTHING`). A window policy's commit rule decides its
        own: a smoothing given for one is ignored, with a notice.
    robot : str
        ``console``, ``console:SCRIPT``, ``furhat-remote://HOST[:PORT]``, ``furhat-realtime://HOST[:PORT]``.
    server, robot_key : str, optional
        The back-end and its robot key.
    realtime : bool
        For files: play at their own rate (False: as fast as possible; a camera is always
        real time).
    log : Path
        The local log folder.
    record_video, blur_faces : bool
        A lab (no ``server``): record each session's media (``camera-K.mp4``,
        ``audio.m4a``); with a ``server`` the back-end's switch decides at
        each session's start. ``blur_faces``: on every camera.
    presence : str
        ``auto``, ``hog``, ``mediapipe``, ``yolo`` (with ``yolo_weights``).
    audio : str, optional
        ``--audio``: a file (any container FFmpeg reads) or a capture device;
        Silero VAD's voice onsets go to the station as the visitor speaking.
    retention_days : float
        Local session folders older than this are deleted at start.
    threads : int
        Threads of torch, OpenMP, BLAS and OpenCV (``--threads``; 1: the
        loop's frame is fastest at the p99 with one).
    station : StationOptions
    run : RunOptions
    """

    model: Path = option(help="Model folder (sayhi train).")
    camera: str | tuple[str, ...] | None = option(
        None,
        lambda: (
            f"Camera index (0), stream URL (OpenCV's), or {CAMERAS.usage()}. "
            "Repeatable: the first decides (features, policy), the others are read on their own "
            "threads for presence (and recording)."
        ),
        many=True,
        cli_type=str,
    )
    video: Path | tuple[Path, ...] | None = option(
        None, "A video file. Repeatable, as --camera: the first decides.", many=True, cli_type=Path
    )
    replay: Path | None = option(None, "A dataset: its feature rows past the extractor.")
    interactions: tuple[str, ...] = option(
        (), "With --replay: only this interaction (repeatable).", flag="--interaction", many=True
    )
    split: str | None = option(None, "With --replay: only this split (test, train or all).")
    policy_smoothing: Smoothing | None = None
    robot: str = option(
        "console", lambda: f"{ROBOTS.usage()}; other packages add kinds (docs/ARCHITECTURE.md)."
    )
    server: str | None = option(None, "Back-end URL (sayhi serve), e.g. http://127.0.0.1:8000.")
    robot_key: str | None = option(
        None, "The back-end's robot key.", envvar="SAYHI_ROBOT_KEY", repr=False
    )
    realtime: bool = option(
        False,
        "Files: play at their own rate, or as fast as possible.",
        flag="--realtime/--as-fast-as-possible",
    )
    log: Path = option(Path("sayhi-run"), "Local log folder (one folder per session).")
    record_video: bool = option(
        False,
        "A lab without --server: record each session (camera-K.mp4 per camera, audio.m4a "
        "with --audio). With --server the back-end's switch for the station decides.",
    )
    blur_faces: bool = option(False, "Blur faces in recorded video, every camera.")
    presence: str = option("auto", "auto (HOG, then MediaPipe pose), hog, mediapipe, yolo.")
    yolo_weights: Path | None = option(None, "With --presence yolo: a local .pt file.")
    audio: str | None = option(
        None,
        "The station's microphone: an audio/video file (any container FFmpeg reads) or a "
        "capture device (PortAudio: a number, a name, default). The visitor's voice (Silero "
        "VAD, the robot's own speech masked out) makes the robot listen, never talk over them.",
    )
    retention_days: float = option(30.0, "Delete local session folders older than this at start.")
    threads: int = option(1, "Threads of torch, OpenMP, BLAS and OpenCV (said at start).")
    station: StationOptions = field(default_factory=StationOptions)
    run: RunOptions = field(default_factory=RunOptions)

    def __post_init__(self):
        for name in ("camera", "video"):  # one or several: kept as a tuple, or None
            value = getattr(self, name)
            if value is not None and not isinstance(value, tuple | list):
                value = (value,)
            object.__setattr__(self, name, tuple(value) if value else None)
        given = [x is not None for x in (self.camera, self.video, self.replay)]
        if sum(given) != 1:
            raise ConfigError(
                "give exactly one input: --camera N, --video FILE or --replay DATASET"
            )
        if (self.interactions or self.split) and self.replay is None:
            raise ConfigError("--interaction and --split only go with --replay")
        if self.interactions and self.split:
            raise ConfigError("give --interaction or --split, not both")
        if self.station.consent == "server" and not self.server:
            raise ConfigError("--consent server needs --server URL (or use --consent always "
                              "in a lab)")  # fmt: skip
        if self.audio is not None and self.replay is not None:
            raise ConfigError("--audio goes with --camera or --video, not --replay")
        if self.blur_faces and not (self.record_video or self.server):
            raise ConfigError("--blur-faces only goes with --record-video (a lab) or --server "
                              "(the back-end switches recording on)")  # fmt: skip
        ROBOTS.check(self.robot, "--robot")  # an unknown kind is told before the models load
        check_threads(self.threads)


def _index(camera: str) -> int | str:
    return int(camera) if str(camera).isdigit() else camera


def _source(o: LaunchOptions):
    """The decision camera's source (the first ``--camera``/``--video``), or the replay."""
    from sayhi.runtime import sources

    if o.camera is not None:
        return sources.CameraSource(_index(o.camera[0]))
    if o.video is not None:
        return sources.VideoSource(o.video[0], realtime=bool(o.realtime))
    return sources.ReplaySource(o.replay, list(o.interactions) or None, split=o.split,
                                realtime=bool(o.realtime))  # fmt: skip


def _with_others(o: LaunchOptions, decision, clock: Clock, notice):
    """The decision source, with the other cameras (if any) on their own threads."""
    from sayhi.runtime._cameras import MultiSource, OtherCamera, camera_frames, video_frames
    from sayhi.runtime.sources import open_presence

    if o.camera is not None:
        specs = [(f"camera {c}", camera_frames(_index(c), lambda: clock._t0), True)
                 for c in o.camera[1:]]  # fmt: skip
    elif o.video is not None:
        specs = [(str(v), video_frames(v, realtime=bool(o.realtime)), bool(o.realtime))
                 for v in o.video[1:]]  # fmt: skip
    else:
        return decision
    if not specs:
        return decision
    for v in (o.video or ())[1:]:
        if not Path(v).is_file():
            raise ConfigError(f"--video '{v}' does not exist")
    others = [OtherCamera(name, frames, paced=paced, notice=notice,
                          presence=open_presence(o.presence, yolo_weights=o.yolo_weights))
              for name, frames, paced in specs]  # fmt: skip
    return MultiSource(decision, others)


def _live_parts(o: LaunchOptions, source) -> tuple[str, ...]:
    """The feature parts the live rows have: a replay's dataset's, else the extractor's
    (and ``audio`` with ``--audio``)."""
    from sayhi.features import EXTRACTED_PARTS

    if o.replay is not None:
        return source.ds.parts
    return (*EXTRACTED_PARTS, *(("audio",) if o.audio is not None else ()))


def _policy(o: LaunchOptions, notice, parts):
    """The model folder's policy; the smoothing goes into the paper's pipeline (only).

    A model trained with a feature part the live rows lack (``parts``) is refused."""
    from sayhi.timing import check_policy_parts, load_policy

    smoothing = LIVE_SMOOTHING if o.policy_smoothing is None else o.policy_smoothing
    policy = load_policy(o.model, smoothing)
    what = f"--replay '{o.replay}'" if o.replay is not None else (
        "a run without --audio" if "audio" not in parts else "this run")  # fmt: skip
    check_policy_parts(policy, parts, str(o.model), what)
    if o.policy_smoothing is not None and getattr(policy, "smoothing", None) != smoothing:
        notice(f"--min-dwell/--hysteresis ignored: {type(policy).__name__}'s own commit rule "
               "decides (they apply to the paper's pipeline)")  # fmt: skip
    return policy


def warm_up(policy, greeter: Greeter, locale: str) -> None:
    """Run every model once, so that none loads or compiles while a visitor waits.

    The policy steps on a zero row and is reset; the greeter chooses a
    greeting for heard words (the type classifier loads its model then) and
    for none.
    """
    policy.step(np.zeros(N_FEATURES, dtype=np.float32))
    policy.reset()
    now = dt.datetime.now()
    greeter("Hallo", now, locale)
    greeter(None, now, locale)


def build_loop(o: LaunchOptions, greeter: Greeter, *, notice=print, robot=None,
               robot_options: dict | None = None) -> LiveLoop:  # fmt: skip
    """A :class:`LiveLoop` for ``o`` (robot: an already built one, e.g. in tests).

    Raises
    ------
    SayhiError
        A model of another kind or schema, an input that cannot be opened, an
        unknown robot, a back-end URL without a key.
    """
    from sayhi.runtime.backend import HttpBackend, LocalBackend
    from sayhi.runtime.recording import SessionLog, finish_orphans, prune_sessions
    from sayhi.runtime.sources import Features, open_presence

    source = _source(o)  # first: a bad --replay/--split is told before the models load
    if o.audio is not None:  # so is a bad --audio
        from sayhi.runtime.audio import check_source

        check_source(o.audio)
    ignore_sigprof()
    limit_threads(o.threads)  # the variables for OpenMP / BLAS loaded with the models
    policy = _policy(o, notice, _live_parts(o, source))
    clock = Clock(media=not source.realtime)
    source = _with_others(o, source, clock, notice)
    if robot is None:
        robot = open_robot(o.robot, clock=clock, **(robot_options or {}))
    log_root = Path(o.log)
    log_root.mkdir(parents=True, exist_ok=True)
    for sid in finish_orphans(log_root):
        notice(f"session {sid} was left open by an earlier run; ended (person_lost)")
    if o.server:
        backend = HttpBackend(o.server, o.robot_key or os.environ.get("SAYHI_ROBOT_KEY", ""),
                              o.station.station_id, log_root, notice=notice)  # fmt: skip
        prune_sessions(log_root, retention_days=o.retention_days, exists=backend.session_exists)
        backend.resume()
    else:  # a lab: --record-video records every session (and the microphone, with --audio)
        backend = LocalBackend({"video": o.record_video, "audio": o.record_video})
        prune_sessions(log_root, retention_days=o.retention_days)
    meta = {"station_id": o.station.station_id, "source": " + ".join(map(str, o.camera or o.video or (o.replay,))),
            "model": str(o.model), "robot": o.robot.split("://")[0],
            "record_video": o.record_video, "blur_faces": o.blur_faces}  # fmt: skip
    log = SessionLog(log_root, meta, locate=getattr(source, "locate", None))
    needs_detector = o.replay is None
    presence = open_presence(o.presence, yolo_weights=o.yolo_weights) if needs_detector else None
    station = Station(policy, greeter, o.station)
    features = Features(open_now=o.replay is None)
    threads = limit_threads(o.threads)  # what the models loaded
    microphone = _microphone(o, notice)  # the VAD loaded and warmed before going live
    warm_up(policy, greeter, o.station.locale)
    notice(threads.notice())
    loop = LiveLoop(source, station, robot, backend, features=features, presence=presence,
                    log=log, clock=clock, options=o.run, notice=notice,
                    microphone=microphone, media=_media(o, log_root, backend, notice))  # fmt: skip
    _script_the_visitors(loop, o)
    if hasattr(robot, "on_record"):  # a robot that publishes the station's records (rosbridge)
        loop.sinks.append(robot.on_record)
    return loop


def _media(o: LaunchOptions, log_root: Path, backend, notice):
    """``(session_id, recording, t0) -> SessionMedia | None``: a consented session's recording."""
    from sayhi.runtime._media import SessionMedia

    if o.replay is not None:
        return None  # a replay has no images or sound

    def open_media(session_id: str, recording: dict | None, t0: float):
        allowed = recording or {}
        video, audio = bool(allowed.get("video")), bool(allowed.get("audio")) and bool(o.audio)
        if not (video or audio):
            return None  # features only: the default
        return SessionMedia(log_root / session_id, session_id, video=video, audio=audio, t0=t0,
                            blur=o.blur_faces, on_done=backend.upload, notice=notice)  # fmt: skip

    return open_media


def _microphone(o: LaunchOptions, notice):
    """``--audio``: the reader and Silero VAD (loaded and run once now), or None."""
    if o.audio is None:
        return None
    from sayhi.runtime._vad import Microphone, SileroVad

    mic = Microphone(o.audio, SileroVad(), realtime=bool(o.realtime) or o.camera is not None,
                     notice=notice)  # fmt: skip
    kind = "file" if mic.reader.is_file else "capture device"
    notice(f"audio: {o.audio} ({kind}, 16 kHz mono), voice activity by Silero VAD")
    return mic


def _script_the_visitors(loop: LiveLoop, o: LaunchOptions) -> None:
    """A console robot's visitor: in a replay the recorded visitors by default; a
    ``# times: session`` script from each session's start."""
    robot = loop.robot
    if not hasattr(robot, "session_started"):
        return
    if o.replay is not None and robot.script is None:
        robot.script = loop.source.visitor_lines()
    if robot.per_session:
        loop.sinks.append(lambda rec: rec.type == "session_start"
                          and robot.session_started(rec.data["clock_t"]))  # fmt: skip
