"""A real ``sayhi serve`` process for the tests of any part (runtime, server).

A module of its own at the top of tests/ (on the path for every part), not conftest.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

ROBOT_KEY = "live-robot-key-0123456789"
ADMIN_KEY = "live-admin-key-0123456789"


def free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Serve:
    """A real ``sayhi serve`` process on 127.0.0.1 (SQLite, no LLM) that can be stopped and restarted.

    ``extra``: more ``sayhi serve`` options, e.g. ``("--header-timeout", "1")``.
    """

    def __init__(self, folder: Path, port: int | None = None, extra: Sequence[str] = ()):
        import sys

        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.port = port or free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.args = [
            sys.executable,
            "-c",
            "import sys; from sayhi.cli import main; sys.exit(main())",
            "serve",
            "--port",
            str(self.port),
            "--database-url",
            f"sqlite:///{self.folder / 'sayhi.db'}",
            "--data-dir",
            str(self.folder),
            "--no-llm",
            "--log-level",
            "warning",
            "--purge-every",
            "0",
            *extra,
        ]
        self.proc = None

    def start(self, timeout: float = 60.0) -> Serve:
        import os
        import subprocess
        import time

        import httpx

        env = {**os.environ, "SAYHI_ROBOT_KEY": ROBOT_KEY, "SAYHI_ADMIN_KEY": ADMIN_KEY}
        with (self.folder / "server.log").open("ab") as log:
            self.proc = subprocess.Popen(self.args, env=env, stdout=log, stderr=log)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError((self.folder / "server.log").read_text()[-2000:])
            try:
                if httpx.get(self.url + "/ready", timeout=1).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.2)
        raise RuntimeError("sayhi serve did not become ready")

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.terminate()
            self.proc.wait(timeout=20)
        self.proc = None

    def client(self, key: str = ROBOT_KEY):
        import httpx

        return httpx.Client(base_url=self.url, headers={"X-API-Key": key}, timeout=10)
