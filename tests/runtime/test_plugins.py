"""Kinds of robots and cameras that another package adds, by entry point, with no edit to sayhi.

The other package is written to ``tmp_path`` as an installed distribution
would be (a module and a ``.dist-info`` with ``entry_points.txt``) and put
on the path of a fresh ``sayhi`` process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import sayhi
from sayhi.errors import ConfigError
from sayhi.runtime import ROBOTS, Kind, Registry, Robot

SRC = str(Path(sayhi.__file__).parents[1])  # this checkout's sayhi

DUMMY = '''
import json, os
from sayhi.runtime import RobotEvent


class DummyRobot:
    """Says everything at once; nobody ever speaks to it."""

    def __init__(self, url):
        self.url, self.events, self.said = url, [], []

    def connect(self): self.events.append(RobotEvent("connected"))
    def close(self):
        with open(os.environ["DUMMY_OUT"], "w") as f:
            json.dump({"url": self.url, "said": self.said}, f)
    def say(self, text, language=None):
        self.said.append(text)
        self.events.append(RobotEvent("speech_done", text))
    def stop_speaking(self): pass
    def listen(self, language=None): self.events.append(RobotEvent("user_silent", "nobody"))
    def stop_listening(self): pass
    def attend(self, target=None): pass
    def led(self, rgb): pass
    def gesture(self, name): pass
    def poll(self):
        events, self.events = self.events, []
        return events


def open_url(url, **options):
    return DummyRobot(url)
'''


def _plugin(root: Path) -> Path:
    """A distribution ``sayhi-dummy`` whose entry point adds the robot kind ``dummy``."""
    root.mkdir()
    (root / "sayhi_dummy.py").write_text(textwrap.dedent(DUMMY), encoding="utf-8")
    info = root / "sayhi_dummy-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: sayhi-dummy\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[sayhi.robots]\ndummy = sayhi_dummy:open_url\n")
    return root


def _sayhi(args: list[str], plugin: Path | None, tmp_path: Path) -> subprocess.CompletedProcess:
    path = [SRC, *([str(plugin)] if plugin else []), os.environ.get("PYTHONPATH", "")]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path), "DUMMY_OUT": str(tmp_path / "o"),
           "COLUMNS": "200"}  # fmt: skip
    return subprocess.run([sys.executable, "-m", "sayhi", *args], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=300)  # fmt: skip


def test_a_robot_of_another_package_runs_the_loop(tiny_model, sim_dataset, tmp_path):
    plugin = _plugin(tmp_path / "site")
    args = ["run", "--model", str(tiny_model), "--replay", str(sim_dataset), "--split", "test",
            "--robot", "dummy://x", "--consent", "always", "--greeting", "Hallo dummy",
            "--log", str(tmp_path / "log")]  # fmt: skip
    done = _sayhi(args, plugin, tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads((tmp_path / "o").read_text())
    assert out["url"] == "dummy://x"
    assert "Hallo dummy" in out["said"]


def test_without_the_package_the_same_robot_is_unknown_and_the_kinds_are_listed(
    tiny_model, sim_dataset, tmp_path
):
    args = ["run", "--model", str(tiny_model), "--replay", str(sim_dataset), "--robot",
            "dummy://x", "--log", str(tmp_path / "log")]  # fmt: skip
    done = _sayhi(args, None, tmp_path)
    assert done.returncode == 2
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("error: --robot: unknown robot 'dummy://x'; use console")
    assert "furhat-remote://HOST[:PORT]" in last and "rosbridge://" in last
    assert "Traceback" not in done.stderr


def test_the_robot_help_is_made_from_the_registry(tmp_path):
    help_with = _sayhi(["run", "--help"], _plugin(tmp_path / "site"), tmp_path).stdout
    help_without = _sayhi(["run", "--help"], None, tmp_path).stdout
    assert "dummy://..." in " ".join(help_with.split())
    assert "dummy" not in help_without
    assert "furhat-realtime://HOST[:PORT]" in "".join(help_without.split())


def test_a_registry_lists_builtins_then_entry_points_and_keeps_builtin_schemes(monkeypatch):
    from importlib.metadata import EntryPoint

    eps = [EntryPoint("extra", "pkg:open_url", "g"), EntryPoint("a", "other:open_url", "g")]
    monkeypatch.setattr("sayhi.runtime._registry.entry_points", lambda group: eps)
    reg = Registry("thing", "g", [Kind("a", "sayhi.runtime._console:open_url", "a://X")])
    assert list(reg.kinds()) == ["a", "extra"]
    assert reg.kinds()["a"].target == "sayhi.runtime._console:open_url"  # not replaced
    assert reg.usage() == "a://X or extra://..."
    try:
        reg.open("b://y", "--thing")
    except ConfigError as exc:
        assert str(exc) == "--thing: unknown thing 'b://y'; use a://X or extra://..."
    else:  # pragma: no cover
        raise AssertionError("an unknown scheme was opened")


def test_the_clock_goes_only_to_a_kind_that_names_it(tmp_path):
    script = tmp_path / "s.txt"
    script.write_text("# nobody\n")
    robot = ROBOTS.open(f"console:{script}", "--robot", offered={"clock": lambda: 42.0})
    assert isinstance(robot, Robot)
    assert robot.clock() == 42.0
