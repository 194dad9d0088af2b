"""The live system: camera or replay -> presence -> consent -> policy -> robot, at 10 fps.

Pure: :class:`Station` (the paper's Figure 2 as a state machine: ticks in,
effects out). Edges: :mod:`sayhi.runtime.sources` (camera, video, replay,
presence detectors, the feature adapter), :mod:`sayhi.runtime.backend` (the
back-end over HTTP, buffered on disk), :mod:`sayhi.runtime.recording`
(session logs, datasets from them, retention), the robots (``open_robot``).
Robots and cameras are kinds by URL scheme in :data:`ROBOTS` and
:data:`CAMERAS`, which other packages extend by entry point (groups
``sayhi.robots``, ``sayhi.cameras``); :class:`Robot`, :class:`Source`,
:class:`FrameReader` and :class:`Presence` are what the loop needs of each.
:class:`LiveLoop` runs them together in real time; :func:`build_loop` puts
one together from :class:`LaunchOptions`.

Names that need rosbags (``sessions_to_rosbag``) are imported on first use.
"""

from sayhi._lazy import lazy_face
from sayhi.runtime._greeter import Greeter, Greeting, constant_greeter, default_greeter
from sayhi.runtime._latency import StageTimes, summarize
from sayhi.runtime._launch import LIVE_SMOOTHING, LaunchOptions, build_loop
from sayhi.runtime._machine import (
    BackendCall,
    Record,
    Reply,
    RobotCall,
    Station,
    StationOptions,
    Tick,
)
from sayhi.runtime._protocols import FrameReader, Presence, Source
from sayhi.runtime._registry import CAMERAS, ROBOTS, Kind, Registry
from sayhi.runtime._robot import Robot, RobotEvent, open_robot
from sayhi.runtime._runner import Clock, LiveLoop, RunOptions, RunSummary
from sayhi.runtime._status import StatusLine
from sayhi.runtime._view import ViewOptions, open_view

_LAZY = {"sessions_to_rosbag": "_rosbag_out", "SileroVad": "_vad", "speech_onsets": "_vad"}

__all__ = [
    "CAMERAS", "LIVE_SMOOTHING", "ROBOTS", "BackendCall", "Clock", "FrameReader", "Greeter",
    "Greeting", "Kind", "LaunchOptions", "LiveLoop", "Presence", "Record", "Registry", "Reply",
    "Robot", "RobotCall", "RobotEvent", "RunOptions", "RunSummary", "SileroVad", "Source",
    "StageTimes", "speech_onsets",
    "Station", "StationOptions", "StatusLine", "Tick",
    "ViewOptions", "build_loop", "constant_greeter", "default_greeter", "open_robot",
    "open_view", "sessions_to_rosbag", "summarize",
]  # fmt: skip

__getattr__, _lazy_dir = lazy_face(__name__, _LAZY)


def __dir__() -> list[str]:
    return sorted(__all__)
