"""Property-based run over the OpenAPI schema (schemathesis): no 5xx for any input.

Each operation of the served schema is a test case; hypothesis draws requests
from schemathesis' strategies (valid and invalid bodies, paths, queries) and
every answer must not be a server error and must match its documented schema.
The default run is short; ``-m slow`` draws many more examples, on SQLite and
on PostgreSQL. (schemathesis' own pytest plugin does not work with pytest 9
yet, hence the explicit strategies.)
"""

from __future__ import annotations

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import response_schema_conformance
from server_helpers import ADMIN, ROBOT, make_config, start_session

from sayhi.server import create_app
from sayhi.server._media import CONTENT_TYPES

CHECKS = [not_a_server_error, response_schema_conformance]
for _type in CONTENT_TYPES:  # recordings are raw bytes: any, small
    schemathesis.openapi.media_type(_type, st.binary(max_size=4096))
OPERATIONS = [
    "GET /health", "GET /ready", "GET /version", "POST /consent", "POST /presence",
    "POST /sessions", "GET /sessions", "GET /sessions/{session_id}",
    "POST /sessions/{session_id}/end", "POST /sessions/{session_id}/utterances",
    "GET /sessions/{session_id}/utterances", "POST /sessions/{session_id}/events",
    "GET /sessions/{session_id}/events", "POST /sessions/{session_id}/events/batch",
    "GET /admin/stats", "POST /admin/kb/reload",
    "POST /admin/purge", "POST /admin/erase", "GET /admin/audit",
    "GET /view/api/config", "GET /view/api/sessions", "GET /view/api/sessions/{session_id}/replay",
    "PUT /sessions/{session_id}/media/{name}", "GET /admin/sessions/{session_id}/media",
    "GET /admin/sessions/{session_id}/media/{name}", "PUT /admin/recording",
    "GET /admin/recording", "GET /stations/{station_id}/recording",
    "POST /admin/stations/{station_id}/tablet-token", "GET /tablet/{station_id}/dialogue",
]  # fmt: skip


def _operations(db_url: str, media_dir):
    app = create_app(make_config(db_url, llm_url=None, media_dir=media_dir))
    schema = schemathesis.openapi.from_asgi("/openapi.json", app)
    ops = {op.ok().label: op.ok() for op in schema.get_all_operations()}
    assert sorted(ops) == sorted(OPERATIONS)  # a new endpoint must be added here
    return app, ops


def _run(op, examples: int) -> None:
    admin = op.path.startswith(("/admin", "/view")) or (op.method.upper(), op.path) == (
        "GET",
        "/sessions",
    )
    headers = ADMIN if admin else ROBOT

    @given(case=op.as_strategy())
    @settings(max_examples=examples, deadline=None, suppress_health_check=list(HealthCheck))
    def check(case):
        case.call_and_validate(headers=headers, checks=CHECKS)

    check()


@pytest.fixture(scope="module")
def sqlite_ops(tmp_path_factory):
    folder = tmp_path_factory.mktemp("st")
    return _operations(f"sqlite:///{folder / 'st.db'}", folder / "media")[1]


@pytest.mark.parametrize("label", OPERATIONS)
def test_no_server_error_for_generated_requests(sqlite_ops, label):
    _run(sqlite_ops[label], examples=15)


@pytest.mark.slow
@pytest.mark.parametrize("label", OPERATIONS)
def test_no_server_error_for_many_generated_requests(db_url, label, tmp_path):
    from fastapi.testclient import TestClient

    app, ops = _operations(db_url, tmp_path / "media")
    with TestClient(app) as client:  # some real state: an open session, a consent
        start_session(client)
        client.post("/consent", json={"station_id": "st-2"}, headers=ROBOT)
    _run(ops[label], examples=300)
