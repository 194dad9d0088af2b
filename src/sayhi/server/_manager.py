"""The dialogue manager: intent answer, else the LLM, else the polite fixed answer."""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import anyio.to_thread

from sayhi.errors import SayhiError
from sayhi.server._dialogue import Turn, chat_messages, clean_text, limit_sentences
from sayhi.server._kb import KnowledgeBase, KnowledgeBaseError, parse_knowledge_base
from sayhi.server._llm import LLMUnavailable, OllamaClient
from sayhi.server._nlu import IntentMatch, IntentMatcher

__all__ = [
    "MATCH_CHARS",
    "Answer",
    "DialogueManager",
    "LLMBusy",
    "LLMGate",
    "Plan",
    "load_knowledge_base",
    "shipped_knowledge_base",
]

log = logging.getLogger("sayhi.server")

#: Characters of an utterance that intent matching reads (its cost grows with the
#: length: a 2,000-character question took 26-33 ms). A knowledge-base question is
#: short; a longer utterance is matched on its start and then goes to the LLM whole.
MATCH_CHARS = 300


def shipped_knowledge_base() -> Path:
    """Path of the starter knowledge base shipped with sayhi (Deutsches Museum Bonn)."""
    return Path(str(resources.files("sayhi.server") / "knowledge_base.yaml"))


def load_knowledge_base(path: Path) -> KnowledgeBase:
    """Read and parse a knowledge-base file.

    Raises
    ------
    KnowledgeBaseError
        If the file cannot be read or breaks the format (with the line).
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise KnowledgeBaseError(f"knowledge base '{path}' cannot be read: {exc}") from exc
    return parse_knowledge_base(text, source=str(path))


@dataclass(frozen=True)
class Answer:
    """The robot's answer and where it came from.

    ``source`` is ``intent`` (knowledge base), ``llm`` or ``fallback`` (the
    fixed answer, because the LLM was off, slow, down or gave nothing usable).
    """

    text: str
    source: str
    intent: str | None
    score: float
    language: str
    latency_ms: float
    llm_error: str | None = None


class LLMBusy(SayhiError, RuntimeError):
    """Every LLM slot is taken; ``retry_after_s`` says when one frees at the latest."""

    def __init__(self, message: str, retry_after_s: int):
        super().__init__(message)
        self.retry_after_s = retry_after_s


class LLMGate:
    """At most ``limit`` calls at once; one more is refused at once, not queued.

    Used from the event loop only (no lock needed). Each reservation counts
    ``hold_s`` (the LLM deadline) from its start, which tells a refused caller
    when the oldest call will have ended. The same gate bounds intent
    matching (``what`` names the work in the refusal).
    """

    def __init__(self, limit: int, hold_s: float, what: str = "the LLM is busy with {n} questions"):
        self.limit = limit
        self.hold_s = hold_s
        self.what = what
        self._until: dict[object, float] = {}

    @property
    def in_flight(self) -> int:
        """Reservations held now."""
        return len(self._until)

    @contextmanager
    def reserve(self) -> Iterator[None]:
        """Hold one slot for the block.

        Raises
        ------
        LLMBusy
            If all ``limit`` slots are held.
        """
        now = time.monotonic()
        if len(self._until) >= self.limit:
            wait = max(1, math.ceil(min(self._until.values(), default=now) - now))
            raise LLMBusy(
                f"{self.what.format(n=len(self._until))}; retry in {wait} s (nothing was stored)",
                wait,
            )
        token = object()
        self._until[token] = now + self.hold_s + 1.0  # + the two transactions around it
        try:
            yield
        finally:
            del self._until[token]


@dataclass(frozen=True)
class Plan:
    """What an utterance will get: the intent match, on the knowledge base in force."""

    kb: KnowledgeBase
    match: IntentMatch
    needs_llm: bool
    started: float


class DialogueManager:
    """Answers user utterances; the knowledge base can be swapped while running.

    Parameters
    ----------
    kb_path : Path
        Knowledge-base file (read now and on :meth:`reload`).
    llm : OllamaClient or None
        The fallback model; None: uncovered questions get the fixed answer.
    prompt : str
        The LLM's system prompt.
    max_sentences : int
        Longest LLM answer in sentences.
    history_turns : int
        Earlier utterances passed to the LLM.
    llm_max_concurrent : int
        LLM calls in flight at once (see :class:`LLMGate`).
    match_max_concurrent : int
        Intent matches running at once (in worker threads); the others wait.
    match_max_pending : int
        Intent matches running or waiting; one more is refused (LLMBusy) before any work.
    """

    def __init__(
        self,
        kb_path: Path,
        llm: OllamaClient | None,
        prompt: str,
        max_sentences: int = 2,
        history_turns: int = 10,
        llm_max_concurrent: int = 16,
        match_max_concurrent: int = 1,
        match_max_pending: int = 64,
    ):
        self.kb_path = Path(kb_path)
        self.llm = llm
        self.prompt = prompt
        self.max_sentences = max_sentences
        self.history_turns = history_turns
        hold = llm.options.timeout_s if llm is not None else 0.0
        self.gate = LLMGate(llm_max_concurrent, hold)
        self.match_gate = LLMGate(
            match_max_pending, 0.0, "intent matching is busy with {n} utterances"
        )
        self.match_threads = match_max_concurrent
        self._match_limiter: anyio.CapacityLimiter | None = None  # made on the event loop
        self._lock = threading.Lock()
        self._matcher = IntentMatcher(load_knowledge_base(self.kb_path))

    @property
    def kb(self) -> KnowledgeBase:
        """The knowledge base in force."""
        return self._matcher.kb

    def reload(self) -> KnowledgeBase:
        """Re-read the knowledge base; on error the old one stays in force.

        Raises
        ------
        KnowledgeBaseError
            If the file is broken (the message names the line).
        """
        with self._lock:
            matcher = IntentMatcher(load_knowledge_base(self.kb_path))
            self._matcher = matcher  # one reference swap: requests see old or new, whole
        return matcher.kb

    async def plan_off_loop(self, text: str, language: str | None) -> Plan:
        """:meth:`plan` in a worker thread, at most ``match_max_concurrent`` at once.

        Raises
        ------
        LLMBusy
            Before any work, if ``match_max_pending`` matches already run or wait.
        """
        with self.match_gate.reserve():
            if self._match_limiter is None:
                self._match_limiter = anyio.CapacityLimiter(self.match_threads)
            return await anyio.to_thread.run_sync(
                self.plan, text, language, limiter=self._match_limiter
            )

    def plan(self, text: str, language: str | None) -> Plan:
        """Match ``text`` (its first :data:`MATCH_CHARS` characters): will it need the LLM?

        Blocking CPU work: on the server, :meth:`plan_off_loop` runs it.
        """
        started = time.perf_counter()
        matcher = self._matcher
        match = matcher.match(text[:MATCH_CHARS], language)
        needs_llm = match.intent is None and self.llm is not None
        return Plan(matcher.kb, match, needs_llm, started)

    def reserve(self, plan: Plan | None):
        """A context holding an LLM slot if ``plan`` needs one (LLMBusy if none is free)."""
        return self.gate.reserve() if plan is not None and plan.needs_llm else nullcontext()

    async def answer(self, text: str, plan: Plan, history: Sequence[Turn]) -> Answer:
        """Answer ``text`` (matched as ``plan``) given the session's earlier utterances."""
        match, kb = plan.match, plan.kb

        def done(reply: str, source: str, error: str | None = None) -> Answer:
            return Answer(
                text=reply,
                source=source,
                intent=match.intent if source == "intent" else None,
                score=match.score,
                language=match.language,
                latency_ms=round((time.perf_counter() - plan.started) * 1000, 2),
                llm_error=error,
            )

        if match.intent is not None:
            return done(kb.intent(match.intent).answer[match.language], "intent")
        if self.llm is None:
            return done(kb.fallback[match.language], "fallback", "LLM disabled")
        messages = chat_messages(self.prompt, history, text, self.history_turns)
        try:
            raw = await self.llm.chat(messages)
        except LLMUnavailable as exc:
            # The visitor gets the fixed answer; the operator sees why in the log.
            log.warning("LLM fallback failed, fixed answer given: %s", exc)
            return done(kb.fallback[match.language], "fallback", str(exc))
        # The client cut it to max_chars; what no database stores goes before it is stored.
        reply = limit_sentences(clean_text(raw), self.max_sentences)
        if not reply:
            return done(kb.fallback[match.language], "fallback", "LLM answer was blank")
        return done(reply, "llm")
