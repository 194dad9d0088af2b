"""Dialogue rules shared by the service (pure): the prompt, the history, the answer limits."""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = [
    "PAPER_PROMPT",
    "Turn",
    "chat_messages",
    "clean_text",
    "limit_chars",
    "limit_sentences",
]

#: The system prompt of the paper's Llama 3 fallback, verbatim.
PAPER_PROMPT = (
    "This is a conversation between a visitor of the german museum in bonn and a robot "
    "named mira. Mira is programmed to respond briefly and precisely, in no more than "
    "two sentences."
)

# A full stop after these does not end a sentence (German and English).
_ABBREVIATIONS = {
    "z.b", "d.h", "u.a", "bzw", "ca", "dr", "prof", "nr", "str", "st", "usw", "etc",
    "e.g", "i.e", "mr", "mrs", "ms", "vs", "no", "inkl", "evtl", "ggf", "min", "std",
}  # fmt: skip
_END = re.compile(r"[.!?…]+[\"'»«”)]*(?=\s|$)")


@dataclass(frozen=True)
class Turn:
    """One utterance of the conversation so far."""

    speaker: str  # "user" or "robot"
    text: str


def chat_messages(prompt: str, history: Sequence[Turn], text: str, max_turns: int = 10) -> list:
    """Build the Ollama ``/api/chat`` messages: prompt, recent history, the new utterance.

    Parameters
    ----------
    prompt : str
        The system prompt.
    history : sequence of Turn
        Earlier utterances of the session, oldest first (the new one excluded).
    text : str
        The user's new utterance.
    max_turns : int
        Keep at most this many of the latest history turns (bounds the prompt).

    Returns
    -------
    list of dict
        ``[{"role": ..., "content": ...}, ...]``.
    """
    messages = [{"role": "system", "content": prompt}]
    for turn in list(history)[-max_turns:] if max_turns > 0 else []:
        role = "user" if turn.speaker == "user" else "assistant"
        messages.append({"role": role, "content": turn.text})
    messages.append({"role": "user", "content": text})
    return messages


def limit_sentences(text: str, max_sentences: int = 2) -> str:
    """Keep the first ``max_sentences`` sentences of ``text``, whitespace collapsed.

    A sentence ends at ``.``, ``!``, ``?`` or ``…`` followed by a space or the
    end, except after a common abbreviation ("z.B.", "Dr.", "e.g.") or between
    digits ("10.30"). Text without an end mark counts as one sentence.

    Parameters
    ----------
    text : str
        The model's answer.
    max_sentences : int
        How many sentences to keep (the paper's prompt asks for two).

    Returns
    -------
    str
        The shortened answer ("" when ``text`` is blank).
    """
    text = " ".join(text.split())
    count = 0
    for mark in _END.finditer(text):
        before = text[: mark.start()].rsplit(" ", 1)[-1].lower().rstrip(".")
        if mark.group().startswith(".") and (before in _ABBREVIATIONS or len(before) == 1):
            continue
        count += 1
        if count == max_sentences:
            return text[: mark.end()].strip()
    return text.strip()


def limit_chars(text: str, max_chars: int) -> str:
    """Cut ``text`` to at most ``max_chars`` characters, at a word boundary where there is one.

    A cut answer ends with "…" (counted in ``max_chars``).

    Parameters
    ----------
    text : str
        The model's answer.
    max_chars : int
        Longest answer kept (at least 1).

    Returns
    -------
    str
        ``text`` itself when it is short enough.
    """
    if len(text) <= max_chars:
        return text
    cut = text[: max_chars - 1]
    if not (cut[-1:].isspace() or text[max_chars - 1].isspace()):  # inside a word: drop it
        parts = cut.rsplit(None, 1)
        cut = parts[0] if len(parts) > 1 else cut
    return cut.rstrip() + "…"


# Control characters (tab and newline excepted), NUL among them, and lone surrogates:
# an LLM's JSON may carry "\u0000" or "\ud800", which no database stores.
_UNSTORABLE = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\x7f\ud800-\udfff]")


def clean_text(text: str) -> str:
    """``text`` without NUL, other control characters (tab, newline kept) and lone surrogates.

    Parameters
    ----------
    text : str
        An answer from the LLM (bounded by its character cap).

    Returns
    -------
    str
        Text every database stores and every JSON encoder writes.
    """
    return _UNSTORABLE.sub("", text)
