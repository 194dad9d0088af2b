"""Load and crash runs of ``benchmarks/load_server.py`` against a real uvicorn process.

The default test kills the server with SIGKILL during a small load and checks
that every acknowledged write is there after the restart, with nothing stored
twice; ``-m slow`` runs the full 50 x 20 load, with and without the crash, on
SQLite and PostgreSQL.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "load_server.py"


def _run(*args: str) -> str:
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=600
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "lost: 0; duplicated: 0; stored though refused: 0" in proc.stdout
    assert "PASS" in proc.stdout
    return proc.stdout


def test_every_acknowledged_write_survives_a_kill_9_during_load(tmp_path):
    out = _run("--sessions", "10", "--utterances", "20", "--crash-after", "1.0")
    acked, total = map(int, re.search(r"with (\d+) of (\d+) utterances acknowledged", out).groups())
    assert 0 <= acked < total == 200  # the kill came while the load was running
    assert "rows read back from the database: 400" in out


@pytest.mark.slow
@pytest.mark.parametrize("crash", [False, True])
def test_full_load_loses_and_duplicates_nothing(db_url, crash):
    args = ["--sessions", "50", "--utterances", "20"]
    if db_url.startswith("postgresql"):
        args += ["--database-url", db_url]
    if crash:
        args += ["--crash-after", "3"]
    assert "rows read back from the database: 2000" in _run(*args)
