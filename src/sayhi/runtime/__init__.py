"""The live system: camera or replay -> presence -> consent -> policy -> robot, at 10 fps.

Pure: :class:`Station` (the paper's Figure 2 as a state machine: ticks in,
effects out). Edges: :mod:`sayhi.runtime.sources` (camera, video, replay,
presence detectors, the feature adapter), :mod:`sayhi.runtime.backend` (the
back-end over HTTP, buffered on disk), :mod:`sayhi.runtime.recording`
(session logs, datasets from them, retention), the robots (``open_robot``).
:class:`LiveLoop` runs them together in real time.
"""

from sayhi.runtime._greeter import Greeter, Greeting, constant_greeter, default_greeter
from sayhi.runtime._latency import StageTimes, summarize
from sayhi.runtime._machine import (
    BackendCall,
    Record,
    Reply,
    RobotCall,
    Station,
    StationOptions,
    Tick,
)
from sayhi.runtime._robot import ROBOT_KINDS, Robot, RobotEvent, open_robot
from sayhi.runtime._runner import Clock, LiveLoop, RunOptions, RunSummary

__all__ = [
    "ROBOT_KINDS", "BackendCall", "Clock", "Greeter", "Greeting", "LiveLoop", "Record", "Reply",
    "Robot", "RobotCall", "RobotEvent", "RunOptions", "RunSummary", "StageTimes", "Station",
    "StationOptions", "Tick", "constant_greeter", "default_greeter", "open_robot", "summarize",
]  # fmt: skip
