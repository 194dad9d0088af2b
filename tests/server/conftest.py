"""Fixtures of the server tests: databases (SQLite and PostgreSQL), the Ollama stand-in, clients.

PostgreSQL tests need ``SAYHI_TEST_POSTGRES_URL`` (e.g.
``postgresql+psycopg://postgres@127.0.0.1:5432/test``); each test gets a fresh
schema, dropped afterwards. Without the variable they are skipped, unless
``SAYHI_REQUIRE_POSTGRES=1`` (CI), where a missing or unreachable server fails.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator

import pytest
from fastapi.testclient import TestClient
from ollama_standin import ANSWER, OllamaStandIn
from server_helpers import make_config
from sqlalchemy import create_engine, text
from sqlalchemy.engine import make_url

from sayhi.server import create_app

HOW_TO = (
    "PostgreSQL tests skipped: set SAYHI_TEST_POSTGRES_URL, e.g. "
    "SAYHI_TEST_POSTGRES_URL=postgresql+psycopg://postgres@127.0.0.1:5432/test pytest tests/server "
    "(or run .ci/run, which starts PostgreSQL)"
)


def _postgres_or_skip() -> str:
    url = os.environ.get("SAYHI_TEST_POSTGRES_URL")
    required = os.environ.get("SAYHI_REQUIRE_POSTGRES") == "1"
    if not url:
        if required:
            pytest.fail("SAYHI_REQUIRE_POSTGRES=1 but SAYHI_TEST_POSTGRES_URL is not set")
        pytest.skip(HOW_TO)
    try:
        engine = create_engine(url, connect_args={"connect_timeout": 5})
        with engine.connect() as conn:
            conn.execute(text("SELECT 1"))
        engine.dispose()
    except Exception as exc:  # any failure to connect
        if required:
            pytest.fail(f"SAYHI_REQUIRE_POSTGRES=1 but PostgreSQL at {url} is unreachable: {exc}")
        pytest.skip(f"PostgreSQL at {url} is unreachable ({exc.__class__.__name__}); {HOW_TO}")
    return url


@pytest.fixture
def postgres_url() -> Iterator[str]:
    """A URL on a fresh PostgreSQL schema (dropped after the test)."""
    base = _postgres_or_skip()
    schema = f"t_{uuid.uuid4().hex[:12]}"
    admin = create_engine(base, isolation_level="AUTOCOMMIT")
    with admin.connect() as conn:
        conn.execute(text(f'CREATE SCHEMA "{schema}"'))
    url = make_url(base).update_query_dict({"options": f"-csearch_path={schema}"})
    try:
        yield url.render_as_string(hide_password=False)
    finally:
        with admin.connect() as conn:
            conn.execute(text(f'DROP SCHEMA "{schema}" CASCADE'))
        admin.dispose()


@pytest.fixture(params=["sqlite", "postgres"])
def db_url(request, tmp_path) -> str:
    """The same test on an SQLite file and on PostgreSQL."""
    if request.param == "sqlite":
        return f"sqlite:///{tmp_path / 'sayhi.db'}"
    return request.getfixturevalue("postgres_url")


@pytest.fixture(scope="session")
def ollama() -> Iterator[OllamaStandIn]:
    with OllamaStandIn() as standin:
        yield standin


@pytest.fixture(autouse=True)
def _reset_ollama(request):
    if "ollama" in request.fixturenames:
        standin = request.getfixturevalue("ollama")
        standin.mode, standin.delay_s, standin.answer = "ok", 3.0, ANSWER
        standin.requests.clear()
    yield


@pytest.fixture
def make_client(db_url, ollama, tmp_path) -> Iterator[Callable[..., TestClient]]:
    """Build a TestClient on ``db_url`` with config overrides; closed after the test.

    Recordings go to ``tmp_path / "media"`` (never the user's data folder).
    """
    clients = []

    def make(**over) -> TestClient:
        over.setdefault("llm_url", ollama.url)
        over.setdefault("media_dir", tmp_path / "media")
        client = TestClient(create_app(make_config(db_url, **over)), raise_server_exceptions=False)
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for client in clients:
        client.__exit__(None, None, None)


@pytest.fixture
def client(make_client) -> TestClient:
    return make_client()


@pytest.fixture
def live_server(db_url, ollama, tmp_path) -> Iterator[Callable[..., str]]:
    """Run the app under a real uvicorn on 127.0.0.1 (a thread); returns its base URL.

    For what TestClient cannot show: raw sockets, concurrency against the
    event loop, uvicorn's connection handling.
    """
    import threading
    import time

    import uvicorn

    servers = []

    def start(setup=None, **over) -> str:
        over.setdefault("llm_url", ollama.url)
        over.setdefault("media_dir", tmp_path / "media")
        app = create_app(make_config(db_url, **over))
        if setup is not None:
            setup(app)  # e.g. a service method that fails
        config = uvicorn.Config(app, host="127.0.0.1", port=0, log_level="warning")
        server = uvicorn.Server(config)
        thread = threading.Thread(target=server.run, daemon=True)
        thread.start()
        servers.append((server, thread))
        for _ in range(200):
            if server.started:
                break
            time.sleep(0.05)
        port = server.servers[0].sockets[0].getsockname()[1]
        return f"http://127.0.0.1:{port}"

    yield start
    for server, thread in servers:
        server.should_exit = True
        thread.join(timeout=30)
