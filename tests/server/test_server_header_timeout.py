"""``sayhi serve --header-timeout``: connections that never finish their headers are closed (slowloris).

A real ``sayhi serve`` process with a 1 s header timeout and raw sockets: a
client sending part of a request line or headers (or nothing) loses its
connection after about 1 s, while normal requests, keep-alive clients and
requests with slow bodies go on as before.
"""

from __future__ import annotations

import json
import socket
import time

import pytest

from serve_helpers import ROBOT_KEY, Serve

TIMEOUT_S = 1.0
SLACK_S = 3.0  # a busy machine; without the deadline the connection stays open for ever


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    serve = Serve(tmp_path_factory.mktemp("serve"), extra=("--header-timeout", str(TIMEOUT_S)))
    yield serve.start()
    serve.stop()


def _connect(server: Serve, sent: bytes = b"") -> socket.socket:
    sock = socket.create_connection(("127.0.0.1", server.port), timeout=TIMEOUT_S + SLACK_S + 5)
    sock.sendall(sent)
    return sock


def _seconds_until_closed(sock: socket.socket, start: float) -> float:
    """Wait for the server to close ``sock`` (b"" or a reset); the seconds since ``start``."""
    try:
        while sock.recv(4096):
            pass
    except ConnectionResetError:
        pass
    return time.monotonic() - start


def _exchange(sock: socket.socket, request: bytes) -> tuple[bytes, bytes]:
    """Send one request on a kept-alive connection; its status line and body."""
    sock.sendall(request)
    data = b""
    while b"\r\n\r\n" not in data:
        data += sock.recv(4096) or pytest.fail(f"connection closed after {data!r}")
    head, body = data.split(b"\r\n\r\n", 1)
    length = next(
        int(line.split(b":")[1])
        for line in head.lower().split(b"\r\n")
        if line.startswith(b"content-length:")
    )
    while len(body) < length:
        body += sock.recv(4096) or pytest.fail("connection closed in the body")
    return head.split(b"\r\n")[0], body


GET_HEALTH = b"GET /health HTTP/1.1\r\nHost: x\r\n\r\n"


@pytest.mark.parametrize(
    "sent",
    [b"GET /health HTTP/1.1\r\nHost: x\r\n", b"GET /hea", b""],
    ids=["headers", "line", "nothing"],
)
def test_a_connection_without_complete_headers_is_closed_after_the_timeout(server, sent):
    start = time.monotonic()
    attackers = [_connect(server, sent) for _ in range(20)]
    with _connect(server) as normal:  # meanwhile another client is served
        assert _exchange(normal, GET_HEALTH)[0] == b"HTTP/1.1 200 OK"
    for sock in attackers:
        with sock:
            assert TIMEOUT_S - 0.2 < _seconds_until_closed(sock, start) < TIMEOUT_S + SLACK_S


def test_a_keep_alive_client_is_served_and_then_held_to_the_same_deadline(server):
    with _connect(server) as sock:
        for _ in range(5):  # 2.5 s on one connection, longer than the header timeout
            assert _exchange(sock, GET_HEALTH)[0] == b"HTTP/1.1 200 OK"
            answered = time.monotonic()
            time.sleep(TIMEOUT_S / 2)
        sock.sendall(b"GET /health HTTP/1.1\r\nHost: x\r\n")  # then the next headers stall
        # the deadline runs from the last response
        assert TIMEOUT_S - 0.2 < _seconds_until_closed(sock, answered) < TIMEOUT_S + SLACK_S


def test_complete_headers_end_the_deadline_a_slow_body_has_the_body_timeout(server):
    body = json.dumps({"station_id": "slow-body"}).encode()
    head = (
        f"POST /consent HTTP/1.1\r\nHost: x\r\nX-API-Key: {ROBOT_KEY}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n"
    ).encode()
    with _connect(server, head) as sock:
        time.sleep(TIMEOUT_S * 2)  # within the 10 s body timeout
        status, answer = _exchange(sock, body)
    assert status == b"HTTP/1.1 201 Created", answer
