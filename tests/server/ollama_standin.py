"""A small Ollama-protocol server on 127.0.0.1 for tests (the stand-in for the model).

It answers ``POST /api/chat`` like Ollama does (one JSON object, or NDJSON
chunks ending with ``"done": true``) and can be slow, broken or malformed on
demand. The client under test is the real one, over a real socket.
"""

from __future__ import annotations

import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

ANSWER = "Mira here. The first sentence. The second one? A third that must go! And a fourth."


class _QuietServer(ThreadingHTTPServer):
    request_queue_size = 256  # hundreds of clients at once in the load runs

    def handle_error(self, request, client_address):
        # A client that gave up (timeout, token cap) closes the socket early: expected.
        import sys

        if not isinstance(sys.exc_info()[1], (BrokenPipeError, ConnectionResetError)):
            super().handle_error(request, client_address)


class OllamaStandIn:
    """Run with ``with OllamaStandIn() as o: o.url``; set ``o.mode`` per test.

    Modes: ``ok`` (answer as asked, streamed or not), ``slow`` (wait
    ``delay_s`` before answering; a hanging model with a long delay),
    ``trickle`` (stream one chunk every ``delay_s``), ``drip`` (the answer,
    streamed or not, one byte every ``delay_s``), ``malformed`` (not JSON),
    ``no_content`` (JSON without message.content), ``no_done`` (stream that
    stops before done), ``http500``, ``error`` (Ollama's ``{"error": ...}``),
    ``empty`` (blank answer), ``error_echo`` / ``http500_echo`` (an error
    quoting the prompt, with 200 / 500, as a failing model does),
    ``non_string`` (``message.content`` a number). ``answer`` is the text
    answered (any length; lone surrogates and NUL go out as JSON escapes).
    """

    def __init__(self):
        self.mode = "ok"
        self.answer = ANSWER
        self.delay_s = 3.0
        self.requests: list[dict] = []
        standin = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):  # keep test output clean
                pass

            def do_POST(self):
                length = int(self.headers.get("Content-Length", 0))
                body = json.loads(self.rfile.read(length))
                standin.requests.append(body)
                if self.path != "/api/chat":
                    return self._send(404, b'{"error":"not found"}')
                standin._respond(self, body)

            def _send(self, code, payload, ctype="application/json"):
                self.send_response(code)
                self.send_header("Content-Type", ctype)
                self.send_header("Content-Length", str(len(payload)))
                self.end_headers()
                self.wfile.write(payload)

        self._server = _QuietServer(("127.0.0.1", 0), Handler)
        self._server.daemon_threads = True
        self.url = f"http://127.0.0.1:{self._server.server_address[1]}"
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)

    def _respond(self, h, body):
        mode, model = self.mode, body.get("model", "llama3")
        stream = body.get("stream", True)

        def msg(content, done):
            return {
                "model": model,
                "created_at": "2026-12-13T00:00:00Z",
                "message": {"role": "assistant", "content": content},
                "done": done,
            }

        if mode in ("error_echo", "http500_echo"):
            said = body["messages"][-1]["content"]
            error = json.dumps({"error": f"model failed on input: {said}"}).encode()
            return h._send(200 if mode == "error_echo" else 500, error)
        if mode == "non_string":
            return h._send(200, json.dumps({**msg("", True), "message": {"content": 42}}).encode())
        if mode == "http500":
            return h._send(500, b'{"error":"model crashed"}')
        if mode == "error":
            return h._send(200, b'{"error":"model \'llama3\' not found, try pulling it first"}')
        if mode == "malformed":
            return h._send(200, b"<html>this is not json</html>")
        if mode == "no_content":
            return h._send(200, json.dumps({"model": model, "done": True}).encode())
        text = "   " if mode == "empty" else self.answer
        if mode == "slow":
            time.sleep(self.delay_s)
        if mode == "drip":
            return self._drip(h, text, stream, msg)
        if not stream:
            return h._send(200, json.dumps(msg(text, True)).encode())
        # NDJSON, chunked, word by word as Ollama streams tokens.
        h.send_response(200)
        h.send_header("Content-Type", "application/x-ndjson")
        h.send_header("Transfer-Encoding", "chunked")
        h.end_headers()
        words = text.split(" ")
        try:
            for k, word in enumerate(words):
                piece = word if k == 0 else " " + word
                self._chunk(h, json.dumps(msg(piece, False)).encode() + b"\n")
                if mode == "trickle":
                    time.sleep(self.delay_s)
            if mode != "no_done":
                final = {**msg("", True), "done_reason": "stop", "eval_count": len(words)}
                self._chunk(h, json.dumps(final).encode() + b"\n")
            h.wfile.write(b"0\r\n\r\n")
        except (BrokenPipeError, ConnectionResetError):  # the client gave up (timeout)
            pass

    def _drip(self, h, text, stream, msg):
        # A server that is alive but sends one byte at a time: only an overall
        # deadline on the client side ends the call.
        if stream:
            lines = [msg(text, False), {**msg("", True), "done_reason": "stop"}]
            payload = b"".join(json.dumps(m).encode() + b"\n" for m in lines)
        else:
            payload = json.dumps(msg(text, True)).encode()
        h.send_response(200)
        h.send_header("Content-Type", "application/x-ndjson" if stream else "application/json")
        h.send_header("Content-Length", str(len(payload)))
        h.end_headers()
        try:
            for k in range(len(payload)):
                h.wfile.write(payload[k : k + 1])
                h.wfile.flush()
                time.sleep(self.delay_s)
        except (BrokenPipeError, ConnectionResetError):
            pass

    @staticmethod
    def _chunk(h, data: bytes):
        h.wfile.write(f"{len(data):x}\r\n".encode() + data + b"\r\n")
        h.wfile.flush()

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._server.shutdown()
        self._server.server_close()


def main() -> None:
    """Run the stand-in alone (for benchmarks/load_server.py): prints its URL, serves until killed."""
    import argparse

    parser = argparse.ArgumentParser(description="Ollama-protocol stand-in on 127.0.0.1")
    parser.add_argument("--mode", default="ok")
    parser.add_argument("--delay", type=float, default=3.0)
    args = parser.parse_args()
    standin = OllamaStandIn()
    standin.mode, standin.delay_s = args.mode, args.delay
    print(standin.url, flush=True)
    standin._server.serve_forever()


if __name__ == "__main__":
    main()
