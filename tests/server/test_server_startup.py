"""Start-up: migrations, an unreachable database, a broken knowledge base, the CLI."""

from __future__ import annotations

import socket

import pytest
from alembic.autogenerate import compare_metadata
from alembic.migration import MigrationContext
from server_helpers import ADMIN_KEY, ROBOT_KEY

from sayhi.cli import main
from sayhi.errors import ConfigError, DatabaseError
from sayhi.server import create_app, create_db_engine, migrate
from sayhi.server._db import Base


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_migrations_create_exactly_the_tables_of_the_models(db_url):
    engine = create_db_engine(db_url)
    assert migrate(engine) == "0003"
    assert migrate(engine) == "0003"  # idempotent
    with engine.connect() as conn:
        assert compare_metadata(MigrationContext.configure(conn), Base.metadata) == []
    engine.dispose()


def test_sqlite_runs_in_wal_mode_with_full_sync(tmp_path):
    engine = create_db_engine(f"sqlite:///{tmp_path / 'x.db'}")
    with engine.connect() as conn:
        assert conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal"
        assert conn.exec_driver_sql("PRAGMA synchronous").scalar() == 2  # FULL
        assert conn.exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
    engine.dispose()


def test_an_unreachable_database_is_a_clear_start_up_error():
    from sayhi.server import ServerConfig

    url = f"postgresql+psycopg://sayhi:secret@127.0.0.1:{_free_port()}/museum"
    config = ServerConfig(database_url=url, robot_key=ROBOT_KEY, admin_key=ADMIN_KEY, llm=None)
    with pytest.raises(DatabaseError, match="cannot reach database") as err:
        create_app(config)
    assert "secret" not in str(err.value) and "***" in str(err.value)


def test_a_database_from_a_newer_version_is_refused(tmp_path):
    url = f"sqlite:///{tmp_path / 'x.db'}"
    engine = create_db_engine(url)
    migrate(engine)
    with engine.begin() as conn:
        conn.exec_driver_sql("UPDATE alembic_version SET version_num = '9999'")
    with pytest.raises(ConfigError, match="written by a newer sayhi"):
        migrate(engine)
    engine.dispose()


@pytest.mark.parametrize(
    ("args", "message", "status"),
    [
        (  # the URL is right, the server is not there: a failure at run time
            ["--database-url", "postgresql+psycopg://u:pw@127.0.0.1:{port}/db"],
            "cannot reach database",
            1,
        ),
        (["--database-url", "nosuchdb://x"], "cannot use database", 2),
        (
            ["--kb", "{tmp}/broken.yaml"],
            "broken.yaml', line 3: invalid YAML: expected ',' or ']', but got '<stream end>' "
            "(while parsing a flow sequence opened on line 2)",
            2,
        ),
        (["--kb", "{tmp}/missing.yaml"], "missing.yaml' cannot be read", 2),
        (["--robot-key", "short"], "robot_key must be at least 16 characters", 2),
    ],
)
def test_sayhi_serve_start_up_errors_are_one_line(tmp_path, capsys, args, message, status):
    (tmp_path / "broken.yaml").write_text("name: x\nintents: [unclosed\n", encoding="utf-8")
    args = [a.format(port=_free_port(), tmp=tmp_path) for a in args]
    code = main(["serve", "--data-dir", str(tmp_path), "--no-llm", *args])
    err = capsys.readouterr().err
    assert code == status
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and message in lines[0], err
    assert "Traceback" not in err


def test_sayhi_serve_creates_keys_once_with_owner_only_permissions(tmp_path):
    from sayhi.server import load_or_create_keys

    path = tmp_path / "keys.json"
    robot, admin = load_or_create_keys(path)
    assert len(robot) >= 16 and robot != admin
    assert path.stat().st_mode & 0o777 == 0o600
    assert load_or_create_keys(path) == (robot, admin)
    path.write_text("{not json", encoding="utf-8")
    with pytest.raises(ConfigError, match="keys.json' is not valid"):
        load_or_create_keys(path)


def test_sayhi_serve_starts_with_no_set_up_and_with_a_database_url(tmp_path, db_url):
    import json
    import os
    import subprocess
    import sys
    import time
    from pathlib import Path

    import httpx

    port = _free_port()
    args = ["serve", "--port", str(port), "--data-dir", str(tmp_path / "data"), "--no-llm"]
    if db_url.startswith("postgresql"):
        args += ["--database-url", db_url]
    src = str(Path(__file__).resolve().parents[2] / "src")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([src, os.environ.get("PYTHONPATH", "")])}
    for name in ("SAYHI_ROBOT_KEY", "SAYHI_ADMIN_KEY", "SAYHI_DATABASE_URL", "SAYHI_DATA_DIR"):
        env.pop(name, None)
    code = "import sys; from sayhi.cli import main; sys.exit(main())"
    proc = subprocess.Popen(
        [sys.executable, "-c", code, *args], env=env, stderr=subprocess.PIPE, text=True
    )
    url = f"http://127.0.0.1:{port}"
    try:
        for _ in range(300):
            try:
                if httpx.get(url + "/ready", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.1)
        else:
            raise AssertionError("sayhi serve did not become ready")
        keys = json.loads((tmp_path / "data" / "keys.json").read_text(encoding="utf-8"))
        headers = {"X-API-Key": keys["robot_key"]}
        assert httpx.post(url + "/consent", json={"station_id": "a"}, headers=headers).is_success
        session = httpx.post(url + "/sessions", json={"station_id": "a"}, headers=headers)
        assert session.status_code == 201
        assert (tmp_path / "data" / "sayhi.db").exists() != db_url.startswith("postgresql")
        assert (tmp_path / "data").stat().st_mode & 0o777 == 0o700  # keys and database inside
        assert (tmp_path / "data" / "keys.json").stat().st_mode & 0o777 == 0o600
    finally:
        proc.terminate()
        _, err = proc.communicate(timeout=30)
    assert "API docs: http://127.0.0.1:" in err and "Traceback" not in err
