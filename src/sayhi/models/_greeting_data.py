"""The greetings the robot knows, the labelled utterances, their fixed split, the keyword baseline.

Pure computation except :func:`read_greeting_examples` and :func:`read_first_utterances`,
which read CSV files.
"""

from __future__ import annotations

import csv
import hashlib
import re
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from sayhi.errors import DatasetError

__all__ = [
    "CATALOGUE",
    "GREETING_TYPES",
    "FirstUtterance",
    "GreetingExample",
    "GreetingForm",
    "keyword_greeting",
    "normalize_utterance",
    "read_first_utterances",
    "read_greeting_examples",
    "split_of",
]

#: Greeting types, in the order of confusion matrices. ``none``: not a greeting.
GREETING_TYPES = ("informal", "formal", "time_of_day", "regional", "none")
LANGUAGES = ("de", "en")


@dataclass(frozen=True)
class GreetingForm:
    """One greeting the robot can recognise and say back.

    Attributes
    ----------
    type : str
        One of ``GREETING_TYPES``.
    language : str or None
        ``de`` or ``en``; None where the word is used in both (``hi``, ``hey``).
    text : str
        What the robot says when it mirrors this greeting.
    keywords : tuple of str
        The keyword baseline's patterns (regular expressions on normalised text).
    """

    type: str
    language: str | None
    text: str
    keywords: tuple[str, ...] = ()


#: Every greeting label of the data set; ``none`` marks an utterance without a greeting.
CATALOGUE: dict[str, GreetingForm] = {
    "hallo": GreetingForm("informal", "de", "Hallo!", (r"hallo\w*", r"halli\w*")),
    "hi": GreetingForm("informal", None, "Hi!", (r"hi+",)),
    "hey": GreetingForm("informal", None, "Hey!", (r"hey+",)),
    "hello": GreetingForm("informal", "en", "Hello!", (r"hello+",)),
    "guten_tag": GreetingForm("formal", "de", "Guten Tag!", (r"guten tag", r"tag")),
    "good_afternoon": GreetingForm(
        "formal", "en", "Good afternoon!", (r"good afternoon", r"afternoon")
    ),
    "guten_morgen": GreetingForm(
        "time_of_day", "de", "Guten Morgen!", (r"guten morgen", r"morgen")
    ),
    "guten_abend": GreetingForm(
        "time_of_day", "de", "Guten Abend!", (r"guten abend", r"n ?abend", r"abend")
    ),
    "good_morning": GreetingForm(
        "time_of_day", "en", "Good morning!", (r"good morning", r"morning")
    ),
    "good_evening": GreetingForm(
        "time_of_day", "en", "Good evening!", (r"good evening", r"evening")
    ),
    "moin": GreetingForm("regional", "de", "Moin!", (r"moin\w*",)),
    "servus": GreetingForm("regional", "de", "Servus!", (r"servus",)),
    "gruess_gott": GreetingForm("regional", "de", "Grüß Gott!", (r"gr(ü|u)(ss|ß) gott",)),
    "gruess_dich": GreetingForm("regional", "de", "Grüß dich!", (r"gr(ü|u)(ss|ß) dich",)),
    "gruezi": GreetingForm("regional", "de", "Grüezi!", (r"grüezi",)),
    "hoi": GreetingForm("regional", "de", "Hoi!", (r"hoi",)),
    "howdy": GreetingForm("regional", "en", "Howdy!", (r"howdy",)),
    "hiya": GreetingForm("regional", "en", "Hiya!", (r"hiya",)),
    "gday": GreetingForm("regional", "en", "G'day!", (r"g'?day",)),
    "none": GreetingForm("none", None, ""),
}

_PUNCTUATION = re.compile(r"[^\w' ]+")
_SPACES = re.compile(r"\s+")


def normalize_utterance(text: str) -> str:
    """Lower case, punctuation to spaces, one space between words (ASR output looks like this)."""
    return _SPACES.sub(" ", _PUNCTUATION.sub(" ", text.casefold())).strip()


def split_of(text: str) -> str:
    """``test`` for about a quarter of utterances, ``train`` for the rest, fixed by the text.

    The md5 of the normalised text decides (its integer value modulo 4 == 0 is
    test), so the split never changes when rows are added or reordered, and
    two utterances that normalise alike ("Hallo!", "hallo") fall on the same side.
    """
    digest = hashlib.md5(normalize_utterance(text).encode("utf-8")).hexdigest()
    return "test" if int(digest, 16) % 4 == 0 else "train"


@dataclass(frozen=True)
class GreetingExample:
    """One labelled utterance: its greeting (a key of ``CATALOGUE``), language and split."""

    text: str
    greeting: str
    language: str  # de, en, or any (no clue to the language: "hi", "ok")
    split: str

    @property
    def type(self) -> str:
        return CATALOGUE[self.greeting].type


def shipped_examples_path() -> Path:
    return Path(str(resources.files("sayhi.models") / "data" / "greetings.csv"))


def _read_rows(path: Path, columns: tuple[str, ...], what: str) -> list[dict[str, str]]:
    """The rows of a UTF-8 CSV file whose header must be exactly ``columns``."""
    try:
        with path.open(encoding="utf-8", newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as exc:
        raise DatasetError(f"{what} {str(path)!r} cannot be read: {exc.strerror}") from exc
    if rows and set(rows[0]) != set(columns):
        raise DatasetError(f"{path}: columns must be {','.join(columns)}, got {','.join(rows[0])}")
    return rows


def _checked(path: Path, rows: list[dict[str, str]], check, what: str) -> list:
    """``check(row)`` for each row: an object, or the problem as a string; all problems at once."""
    problems, items = [], []
    for line, row in enumerate(rows, start=2):
        item = check({k: v or "" for k, v in row.items()})
        if isinstance(item, str):
            problems.append(f"line {line}: {item}")
        else:
            items.append(item)
    if problems:
        raise DatasetError(f"{path}: " + "; ".join(problems))
    if not items:
        raise DatasetError(f"{path}: no {what}")
    return items


def _example(row: dict[str, str]) -> GreetingExample | str:
    text, greeting, language = row["text"], row["greeting"], row["language"]
    if not text.strip():
        return "empty text"
    if greeting not in CATALOGUE:
        return f"greeting {greeting!r} is not one of {sorted(CATALOGUE)}"
    if language not in (*LANGUAGES, "any"):
        return f"language {language!r} is not de, en or any"
    return GreetingExample(text, greeting, language, split_of(text))


def read_greeting_examples(path: str | Path | None = None) -> list[GreetingExample]:
    """The labelled utterances of a CSV with columns ``text,greeting,language``.

    Parameters
    ----------
    path : path, optional
        Defaults to the shipped ``sayhi/models/data/greetings.csv``.

    Raises
    ------
    DatasetError
        If the file is missing or a row has an unknown greeting or language, or no text
        (every such row is listed).
    """
    path = Path(path) if path is not None else shipped_examples_path()
    rows = _read_rows(path, ("text", "greeting", "language"), "greeting examples")
    return _checked(path, rows, _example, "greeting examples")


@dataclass(frozen=True)
class FirstUtterance:
    """A visitor's first words with what the robot should make of them.

    Attributes
    ----------
    text : str
        The words as heard.
    type : str
        The greeting type in them (one of ``GREETING_TYPES``; ``none``: no greeting).
    language : str
        The language of the robot's reply: ``de``, ``en``, or ``locale`` where the
        words give no clue ("hi!") and the station's locale decides.
    kind : str
        A free label for reporting by group ("question", "lookalike", ...).
    """

    text: str
    type: str
    language: str
    kind: str


def _first_utterance(row: dict[str, str]) -> FirstUtterance | str:
    text, kind = row["text"], row["kind"]
    if not text.strip():
        return "empty text"
    if row["type"] not in GREETING_TYPES:
        return f"type {row['type']!r} is not one of {list(GREETING_TYPES)}"
    if row["language"] not in (*LANGUAGES, "locale"):
        return f"language {row['language']!r} is not de, en or locale"
    return FirstUtterance(text, row["type"], row["language"], kind.strip() or "-")


def read_first_utterances(path: str | Path) -> list[FirstUtterance]:
    """Labelled first utterances for a held-out check, a CSV ``text,type,language,kind``.

    Raises
    ------
    DatasetError
        If the file is missing, its columns differ, or a row has no text or an unknown
        type or language (every such row is listed).
    """
    path = Path(path)
    rows = _read_rows(path, ("text", "type", "language", "kind"), "first utterances")
    return _checked(path, rows, _first_utterance, "first utterances")


_KEYWORDS = [
    (re.compile(rf"\b{pattern}\b"), key)
    for key, form in CATALOGUE.items()
    for pattern in form.keywords
]


def keyword_greeting(text: str) -> str:
    """The keyword baseline: the greeting whose keyword starts earliest in the utterance.

    Ties (``guten morgen`` also contains ``morgen``) go to the longer match.
    """
    norm = normalize_utterance(text)
    best = None
    for pattern, key in _KEYWORDS:
        match = pattern.search(norm)
        if match and (best is None or (match.start(), -len(match[0])) < best[0]):
            best = ((match.start(), -len(match[0])), key)
    return best[1] if best else "none"
