"""The Ollama client for the LLM fallback (the only network I/O to the model).

It speaks Ollama's ``POST /api/chat`` with ``stream`` on or off, asynchronously
(a hanging model holds no worker thread). One overall deadline covers the whole
call, connecting, waiting and reading, however slowly the bytes trickle in.
Every answer is capped: tokens (``options.num_predict``, and by counting
streamed chunks), characters (``max_chars``: cut at a word, ending in "…")
and the bytes read. Every failure
(down, slow, HTTP error, malformed or oversized body) becomes
:class:`LLMUnavailable`, so the dialogue manager can answer politely and the
session goes on. No failure's message quotes what the model server sent
(an error body can echo the prompt, that is the visitor's words): the
messages reach the log.
"""

from __future__ import annotations

import asyncio
import json
from dataclasses import dataclass

import httpx

from sayhi._option import option
from sayhi.errors import RuntimeFailure
from sayhi.server._dialogue import limit_chars

__all__ = ["LLMUnavailable", "OllamaClient", "OllamaOptions"]

#: Most bytes read of one answer (a non-streamed body, or one NDJSON line).
MAX_READ_BYTES = 64 * 1024


class LLMUnavailable(RuntimeFailure, RuntimeError):
    """The LLM did not give a usable answer in time."""


@dataclass(frozen=True)
class OllamaOptions:
    """Where the model runs, how long to wait for it, how much of its answer to take.

    Parameters
    ----------
    url, model : str
        The Ollama server and the model name.
    timeout_s : float
        Overall deadline of one call, reading included.
    max_tokens : int
        Token cap (``num_predict``; a stream is also cut after so many chunks).
    max_chars : int
        Longest answer in characters, streamed or not.
    stream : bool
        Ask for NDJSON chunks instead of one JSON body.
    temperature : float
        Sampling temperature.
    """

    url: str = option("http://127.0.0.1:11434", "Ollama server address.", flag="--llm-url")
    model: str = option("llama3", "Ollama model name.", flag="--llm-model")
    timeout_s: float = option(
        8.0,
        "Overall deadline of an LLM call in seconds (then the fixed answer).",
        flag="--llm-timeout",
        min=0.1,
    )
    max_tokens: int = option(96, "Token cap of an LLM answer.", flag="--llm-max-tokens", min=1)
    max_chars: int = option(600, "Character cap of an LLM answer.", flag="--llm-max-chars", min=1)
    stream: bool = option(
        True, "Stream the LLM answer (NDJSON).", flag="--llm-stream/--no-llm-stream"
    )
    temperature: float = 0.3


class OllamaClient:
    """An asynchronous client of one Ollama server.

    Parameters
    ----------
    options : OllamaOptions
    transport : httpx.AsyncBaseTransport, optional
        For tests only; by default the real network.
    """

    def __init__(self, options: OllamaOptions, transport: httpx.AsyncBaseTransport | None = None):
        self.options = options
        self._client = httpx.AsyncClient(
            base_url=options.url.rstrip("/"),
            timeout=httpx.Timeout(options.timeout_s, connect=min(2.0, options.timeout_s)),
            transport=transport,
        )

    async def aclose(self) -> None:
        """Close the connection pool."""
        await self._client.aclose()

    async def chat(self, messages: list[dict]) -> str:
        """Send ``messages`` to ``/api/chat`` and return the assistant's text.

        Raises
        ------
        LLMUnavailable
            If the server is down, answers with an error, sends a malformed or
            oversized body or an empty answer, or the whole call does not finish
            within ``timeout_s``.
        """
        opts = self.options
        try:
            async with asyncio.timeout(opts.timeout_s):
                text = await self._chat(messages)
        except (TimeoutError, httpx.TimeoutException) as exc:
            raise LLMUnavailable(f"LLM took longer than {opts.timeout_s:g} s") from exc
        except httpx.HTTPError as exc:
            raise LLMUnavailable(
                f"LLM server unreachable at {opts.url} ({type(exc).__name__})"
            ) from exc
        if not text.strip():
            raise LLMUnavailable("LLM gave an empty answer")
        return text

    async def _chat(self, messages: list[dict]) -> str:
        opts = self.options
        body = {
            "model": opts.model,
            "messages": messages,
            "stream": opts.stream,
            "options": {"num_predict": opts.max_tokens, "temperature": opts.temperature},
        }
        async with self._client.stream("POST", "/api/chat", json=body) as response:
            if response.status_code != 200:
                raise LLMUnavailable(f"LLM server answered HTTP {response.status_code}")
            if opts.stream:
                return await self._read_stream(response)
            raw = bytearray()
            async for piece in response.aiter_bytes():
                raw += piece
                if len(raw) > MAX_READ_BYTES:
                    raise LLMUnavailable(f"LLM answer is larger than {MAX_READ_BYTES} bytes")
            return limit_chars(_content(_json(bytes(raw))), opts.max_chars)

    async def _read_stream(self, response: httpx.Response) -> str:
        # NDJSON: one JSON object a line (about one token each), the last with
        # "done": true. The caps are also enforced here, in case the server
        # ignores num_predict: after max_tokens chunks or max_chars the answer is cut.
        opts = self.options
        parts: list[str] = []
        pending = b""
        async for piece in response.aiter_bytes():
            pending += piece
            *lines, pending = pending.split(b"\n")
            if len(pending) > MAX_READ_BYTES:
                raise LLMUnavailable(f"LLM sent a line longer than {MAX_READ_BYTES} bytes")
            for line in lines:
                if _take(line, parts, opts):
                    return limit_chars("".join(parts), opts.max_chars)
        if _take(pending, parts, opts):  # a last line without its newline
            return limit_chars("".join(parts), opts.max_chars)
        raise LLMUnavailable("LLM stream ended without a final 'done' message")


def _take(line: bytes, parts: list[str], opts: OllamaOptions) -> bool:
    """Add one NDJSON line's text to ``parts``; True when the answer is complete or capped."""
    if not line.strip():
        return False
    chunk = _json(line)
    parts.append(_content(chunk))
    done = chunk.get("done") is True
    # One character beyond the cap: then limit_chars knows the answer was longer.
    return done or len(parts) >= opts.max_tokens or sum(map(len, parts)) > opts.max_chars


def _json(raw: bytes | str) -> dict:
    try:
        data = json.loads(raw)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise LLMUnavailable("LLM server sent a body that is not JSON") from exc
    if not isinstance(data, dict):
        raise LLMUnavailable("LLM server sent JSON that is not an object")
    if "error" in data:
        # Its text is not kept: Ollama's errors can quote the prompt (the visitor's words).
        raise LLMUnavailable("LLM server reported an error (its message withheld)")
    return data


def _content(chunk: dict) -> str:
    message = chunk.get("message")
    content = message.get("content") if isinstance(message, dict) else None
    if not isinstance(content, str):
        raise LLMUnavailable("LLM answer has no message.content text")
    return content
