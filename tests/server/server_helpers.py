"""Constants and helpers of the server tests.

A module of its own (not conftest): other parts' conftest modules share that name.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from fastapi.testclient import TestClient

from sayhi.server import OllamaOptions, ServerConfig

ROBOT_KEY = "robot-key-0123456789"
ADMIN_KEY = "admin-key-0123456789"
ROBOT = {"X-API-Key": ROBOT_KEY}
ADMIN = {"X-API-Key": ADMIN_KEY}
DATA = Path(__file__).parent / "data"
#: Debian's Chromium, which the browser tests drive through Playwright.
CHROMIUM = os.environ.get("SAYHI_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip


def start_session(client: TestClient, station: str = "st-1") -> str:
    """Consent, then start a session; return its id."""
    assert client.post("/consent", json={"station_id": station}, headers=ROBOT).status_code == 201
    response = client.post("/sessions", json={"station_id": station}, headers=ROBOT)
    assert response.status_code == 201, response.text
    return response.json()["session_id"]


def make_config(db_url: str, llm_url: str | None = "http://127.0.0.1:9", **over) -> ServerConfig:
    over.setdefault("purge_every_h", 0)  # tests that want the scheduled purge ask for it
    llm = over.pop("llm", None)
    if llm is None and llm_url is not None:
        llm = OllamaOptions(
            url=llm_url, timeout_s=over.pop("llm_timeout_s", 1.0), stream=over.pop("stream", True)
        )
    return ServerConfig(
        database_url=db_url, robot_key=ROBOT_KEY, admin_key=ADMIN_KEY, llm=llm, **over
    )


def count_rows(db_url: str, model, **where) -> int:
    """Rows of ``model`` in the database at ``db_url`` with the given column values."""
    from sqlalchemy import create_engine, func, select

    engine = create_engine(db_url)
    try:
        with engine.connect() as conn:
            stmt = select(func.count()).select_from(model)
            for name, value in where.items():
                stmt = stmt.where(getattr(model, name) == value)
            return conn.scalar(stmt)
    finally:
        engine.dispose()


def playwright_or_skip():
    """Playwright's sync API, or the test module is skipped (no Playwright, no Chromium)."""
    import pytest

    sync_api = pytest.importorskip(
        "playwright.sync_api", reason="Playwright is not installed (pip install playwright)"
    )
    if not Path(CHROMIUM).is_file():
        pytest.skip(
            f"Chromium not found at {CHROMIUM}: install Debian's package "
            "(apt-get install -y chromium; .ci/run does) or set SAYHI_CHROMIUM",
            allow_module_level=True,
        )
    return sync_api
