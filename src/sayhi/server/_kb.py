"""The knowledge base: intents with example phrases and answers (pure parsing).

A knowledge base is a YAML document::

    name: Deutsches Museum Bonn (starter)
    languages: [de, en]
    threshold: 0.45          # optional: least NLU score for an intent answer
    fallback:                # the polite fixed answer when nothing else works
      de: ...
      en: ...
    intents:
      - id: opening_hours
        examples:
          de: [Wann habt ihr geöffnet?, ...]
          en: [When are you open?, ...]
        answer:
          de: ...
          en: ...

Every problem is reported with the line it is on, so a broken file on reload
says where to look; the caller keeps the old knowledge base in force.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import yaml

from sayhi.errors import ConfigError

__all__ = ["Intent", "KnowledgeBase", "KnowledgeBaseError", "parse_knowledge_base"]

_LINE = "__line__"


class KnowledgeBaseError(ConfigError):
    """A knowledge-base file cannot be parsed or breaks the format."""


@dataclass(frozen=True)
class Intent:
    """One intent: example phrases and the answer, per language."""

    id: str
    examples: dict[str, tuple[str, ...]]
    answer: dict[str, str]


@dataclass(frozen=True)
class KnowledgeBase:
    """A parsed, validated knowledge base."""

    name: str
    languages: tuple[str, ...]
    intents: tuple[Intent, ...]
    fallback: dict[str, str]
    threshold: float | None = None

    def intent(self, intent_id: str) -> Intent:
        """Return the intent called ``intent_id`` (KeyError if there is none)."""
        for intent in self.intents:
            if intent.id == intent_id:
                return intent
        raise KeyError(intent_id)


class _LineLoader(yaml.SafeLoader):
    """A safe loader that remembers the line of every mapping (for messages)."""

    def construct_mapping(self, node, deep=False):  # noqa: D102
        mapping = super().construct_mapping(node, deep=deep)
        mapping[_LINE] = node.start_mark.line + 1
        return mapping


def parse_knowledge_base(text: str, source: str = "<knowledge base>") -> KnowledgeBase:
    """Parse and validate a knowledge base from YAML text.

    Parameters
    ----------
    text : str
        The YAML document.
    source : str
        Name of the file, used in error messages.

    Returns
    -------
    KnowledgeBase

    Raises
    ------
    KnowledgeBaseError
        If the YAML is malformed or the document breaks the format; the message
        names the file and the line.
    """
    doc = _load(text, source)
    if not isinstance(doc, dict):
        raise KnowledgeBaseError(f"knowledge base '{source}': the top level must be a mapping")
    languages = doc.get("languages", ["de", "en"])
    if not (isinstance(languages, list) and languages and all(_is_code(x) for x in languages)):
        raise _fail(
            source, doc, "'languages' must be a non-empty list of language codes such as [de, en]"
        )
    languages = tuple(languages)
    fallback = _per_language(source, languages, doc.get("fallback"), doc, "'fallback'", many=False)
    threshold = doc.get("threshold")
    if threshold is not None and not (
        isinstance(threshold, int | float) and not isinstance(threshold, bool) and 0 < threshold < 1
    ):
        raise _fail(source, doc, f"'threshold' must be a number between 0 and 1, got {threshold!r}")
    intents = _intents(source, languages, doc)
    name = doc.get("name", source)
    return KnowledgeBase(
        name=str(name),
        languages=languages,
        intents=tuple(intents),
        fallback=fallback,
        threshold=None if threshold is None else float(threshold),
    )


def _load(text: str, source: str) -> Any:
    """The YAML document, each mapping with its line; invalid YAML is refused with its line."""
    try:
        return yaml.load(text, Loader=_LineLoader)  # noqa: S506  (a SafeLoader subclass)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f", line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        context, start = getattr(exc, "context", None), getattr(exc, "context_mark", None)
        if context and start is not None and mark is not None and start.line != mark.line:
            # e.g. an unclosed list: say where it was opened, too.
            problem += f" ({context} opened on line {start.line + 1})"
        raise KnowledgeBaseError(
            f"knowledge base '{source}'{where}: invalid YAML: {problem}"
        ) from exc


def _fail(source: str, node: Any, what: str) -> KnowledgeBaseError:
    """The error for ``node`` of ``source``, naming its line where it has one."""
    line = node.get(_LINE) if isinstance(node, dict) else None
    where = f", line {line}" if line else ""
    return KnowledgeBaseError(f"knowledge base '{source}'{where}: {what}")


def _per_language(
    source: str, languages: tuple[str, ...], node: Any, owner: Any, what: str, many: bool
) -> dict:
    """A text (or, ``many``, a list of phrases) for each declared language, and no other."""
    if not isinstance(node, dict):
        raise _fail(
            source, owner, f"{what} must map each language ({', '.join(languages)}) to text"
        )
    out = {}
    for lang in languages:
        value = node.get(lang)
        if many:
            ok = isinstance(value, list) and value and all(_is_text(v) for v in value)
            if not ok:
                raise _fail(source, node, f"{what} needs a non-empty list of phrases for '{lang}'")
            out[lang] = tuple(v.strip() for v in value)
        else:
            if not _is_text(value):
                raise _fail(source, node, f"{what} needs a non-empty text for '{lang}'")
            out[lang] = value.strip()
    extra = sorted(k for k in node if k != _LINE and k not in languages)
    if extra:
        raise _fail(
            source, node, f"{what} has unknown language(s) {extra}; declared: {list(languages)}"
        )
    return out


def _intents(source: str, languages: tuple[str, ...], doc: dict) -> list[Intent]:
    """The document's intents: each with a unique id, examples and an answer."""
    raw_intents = doc.get("intents")
    if not isinstance(raw_intents, list) or not raw_intents:
        raise _fail(source, doc, "'intents' must be a non-empty list")
    intents: list[Intent] = []
    seen: set[str] = set()
    for k, item in enumerate(raw_intents):
        if not isinstance(item, dict):
            raise _fail(
                source, doc, f"intent #{k + 1} must be a mapping with id, examples and answer"
            )
        intent_id = item.get("id")
        if not _is_text(intent_id):
            raise _fail(source, item, f"intent #{k + 1} needs an 'id' (text)")
        if intent_id in seen:
            raise _fail(source, item, f"intent id '{intent_id}' is used twice")
        seen.add(intent_id)
        unknown = sorted(set(item) - {_LINE, "id", "examples", "answer"})
        if unknown:
            raise _fail(source, item, f"intent '{intent_id}' has unknown key(s) {unknown}")
        examples = _per_language(
            source, languages, item.get("examples"), item, f"intent '{intent_id}' examples", True
        )
        answer = _per_language(
            source, languages, item.get("answer"), item, f"intent '{intent_id}' answer", False
        )
        intents.append(Intent(id=intent_id, examples=examples, answer=answer))
    return intents


def _is_text(value: Any) -> bool:
    return isinstance(value, str) and bool(value.strip())


def _is_code(value: Any) -> bool:
    return isinstance(value, str) and 2 <= len(value) <= 3 and value.isalpha()
