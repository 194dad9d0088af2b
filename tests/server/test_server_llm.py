"""The real Ollama client against the Ollama-protocol stand-in on 127.0.0.1."""

from __future__ import annotations

import asyncio
import socket
import time

import pytest
from ollama_standin import ANSWER

from sayhi.server import PAPER_PROMPT, LLMUnavailable, OllamaClient, OllamaOptions, chat_messages


def _chat(url, messages, **over) -> str:
    """One call of the real (asynchronous) client, on its own event loop."""

    async def call():
        client = OllamaClient(OllamaOptions(url=url, **{"timeout_s": 1.0, **over}))
        try:
            return await client.chat(messages)
        finally:
            await client.aclose()

    return asyncio.run(call())


HI = [{"role": "user", "content": "hi"}]


@pytest.mark.parametrize("stream", [True, False])
def test_chat_returns_the_whole_answer_streamed_or_not(ollama, stream):
    messages = chat_messages(PAPER_PROMPT, [], "Wer war Konrad Zuse?")
    assert _chat(ollama.url, messages, stream=stream, max_tokens=42, model="llama3:8b") == ANSWER
    sent = ollama.requests[-1]
    assert sent["model"] == "llama3:8b" and sent["stream"] is stream
    assert sent["options"]["num_predict"] == 42
    assert sent["messages"][0] == {"role": "system", "content": PAPER_PROMPT}
    assert sent["messages"][-1] == {"role": "user", "content": "Wer war Konrad Zuse?"}


@pytest.mark.parametrize("mode", ["slow", "trickle"])
@pytest.mark.parametrize("stream", [True, False])
def test_chat_gives_up_at_the_deadline(ollama, mode, stream):
    ollama.mode, ollama.delay_s = mode, 0.4 if mode == "trickle" else 3.0
    start = time.monotonic()
    if mode == "trickle" and not stream:
        # A non-streamed answer arrives whole: trickling only applies to streams.
        assert _chat(ollama.url, HI, timeout_s=0.8, stream=stream) == ANSWER
        return
    with pytest.raises(LLMUnavailable, match="longer than 0.8 s"):
        _chat(ollama.url, HI, timeout_s=0.8, stream=stream)
    assert time.monotonic() - start < 2.5


@pytest.mark.parametrize(
    ("mode", "message"),
    [
        ("malformed", "not JSON"),
        ("no_content", "no message.content"),
        ("http500", "HTTP 500"),
        ("error", r"reported an error \(its message withheld\)"),
        ("empty", "empty answer"),
        ("no_done", "without a final 'done'"),
    ],
)
def test_chat_turns_every_broken_answer_into_llm_unavailable(ollama, mode, message):
    ollama.mode = mode
    stream = mode != "no_content"
    with pytest.raises(LLMUnavailable, match=message):
        _chat(ollama.url, HI, stream=stream)


def test_chat_reports_a_server_that_is_down():
    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(LLMUnavailable, match="unreachable"):
        _chat(f"http://127.0.0.1:{port}", HI)


def test_a_streamed_answer_is_cut_at_the_token_cap_even_if_the_server_ignores_it(ollama):
    ollama.answer = " ".join(f"w{i}" for i in range(50))  # the stand-in ignores num_predict
    try:
        text = _chat(ollama.url, HI, max_tokens=5)
    finally:
        ollama.answer = ANSWER
    assert text == "w0 w1 w2 w3 w4"
