"""What a long session costs an utterance: the dialogue context is the last N turns only.

Usage::

    python benchmarks/dialogue_history.py                 # SQLite file, 6,000 earlier rows
    python benchmarks/dialogue_history.py --rows 20000 \
        --database-url postgresql+psycopg://postgres@127.0.0.1:5432/test

In process (FastAPI TestClient, no LLM): one session gets ``--rows`` robot
utterances, written straight into the database; then user utterances that
the knowledge base answers are timed (store, read the context, answer,
store the answer). Baseline, same process: the same utterances in a fresh
session. Before the fix each utterance read the whole earlier dialogue
(issue 10: 6.6 ms -> 29 ms median at 6,000 rows).
"""

from __future__ import annotations

import argparse
import datetime as dt
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fastapi.testclient import TestClient
from load_server import _drop_schema, _fresh_schema  # a fresh PostgreSQL schema per run

from sayhi.server import ServerConfig, create_app
from sayhi.server._db import Utterance

ROBOT = {"X-API-Key": "bench-robot-key-0123456789"}


def _session(client: TestClient, station: str) -> str:
    client.post("/consent", json={"station_id": station}, headers=ROBOT).raise_for_status()
    r = client.post("/sessions", json={"station_id": station}, headers=ROBOT)
    r.raise_for_status()
    return r.json()["session_id"]


def _fill(client: TestClient, sid: str, rows: int) -> None:
    now = dt.datetime.now(dt.UTC)
    service = client.app.state.service
    with service.engine.begin() as conn:
        conn.execute(
            Utterance.__table__.insert(),
            [
                {"session_id": sid, "seq": k + 1, "speaker": "robot", "text": f"earlier turn {k}",
                 "spoken_at": now, "received_at": now, "source": "robot"}
                for k in range(rows)
            ],
        )  # fmt: skip


def _time(client: TestClient, sid: str, n: int) -> np.ndarray:
    body = {"speaker": "user", "text": "Wann habt ihr geöffnet?", "language": "de"}
    out = []
    for _ in range(n):
        start = time.perf_counter()
        client.post(f"/sessions/{sid}/utterances", json=body, headers=ROBOT).raise_for_status()
        out.append(time.perf_counter() - start)
    return np.array(out) * 1000


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=6000)
    parser.add_argument("--utterances", type=int, default=100)
    parser.add_argument("--database-url", default=None, help="default: a fresh SQLite file")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="sayhi-history-") as tmp:
        url, schema = args.database_url or f"sqlite:///{Path(tmp) / 'h.db'}", None
        if url.startswith("postgresql"):
            url, schema = _fresh_schema(args.database_url)
        config = ServerConfig(
            database_url=url, robot_key=ROBOT["X-API-Key"], admin_key="bench-admin-key-0123456789",
            llm=None, purge_every_h=0,
        )  # fmt: skip
        with TestClient(create_app(config)) as client:
            short, long = _session(client, "short"), _session(client, "long")
            _fill(client, long, args.rows)
            _time(client, short, 10)  # warm up
            base = _time(client, short, args.utterances)
            loaded = _time(client, long, args.utterances)
        if schema is not None:
            _drop_schema(args.database_url, schema)
    db = "PostgreSQL" if url.startswith("postgresql") else "SQLite (WAL)"
    print(f"answered utterance (intent), {db}, in process, {args.utterances} each:")
    for name, ms in (("fresh session (baseline)", base), (f"after {args.rows:,} rows", loaded)):
        print(f"  {name}: median {np.median(ms):.1f} ms, p99 {np.percentile(ms, 99):.1f} ms")
    print(f"  ratio of the medians: {np.median(loaded) / np.median(base):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
