"""The type classifier: which greeting the visitor used, and which one the robot says.

The paper defines a type classifier but builds none. Here it is a character
n-gram model (scikit-learn ``TfidfVectorizer(analyzer="char_wb")`` + two
``LogisticRegression``: one for the greeting, one for the language), trained
on the labelled utterances of ``sayhi/models/data/greetings.csv`` and stored
as JSON (vocabularies, idf and coefficients; no pickle). The greeting model
sees the n-grams of the whole utterance and, beside them, those of its first
words: a visitor greets at the start ("Hi, where is the exit?"), and the rest
of a long question would otherwise drown the greeting. :func:`choose_greeting`
turns its answer into what the robot says:

- the visitor opened: mirror the greeting, its register and its language
  ("Moin!" gets "Moin!", "good evening" gets "Good evening!"); a first sentence
  without a greeting ("wo sind die Toiletten?") gets the time-of-day greeting
  in the visitor's language;
- the robot opens: by the time of day and the configured locale.

========  =====================  ========================  =========================
language  05:00-10:59 / 11:59    then until 17:59          18:00-04:59
========  =====================  ========================  =========================
de        Guten Morgen! (-10:59)  Guten Tag! (AT: Grüß Gott!, CH: Grüezi!)  Guten Abend!
en        Good morning! (-11:59)  Good afternoon! (AU: G'day!)              Good evening!
========  =====================  ========================  =========================
"""

from __future__ import annotations

import base64
import datetime
import functools
import json
import re
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from sayhi._atomic import atomic_write_bytes
from sayhi.errors import ConfigError, ModelError, NotFittedError
from sayhi.models._greeting_data import (
    CATALOGUE,
    GREETING_TYPES,
    LANGUAGES,
    FirstUtterance,
    GreetingExample,
    keyword_greeting,
    normalize_utterance,
)

__all__ = [
    "GREETING_TYPES",
    "Greeting",
    "GreetingClassifier",
    "GreetingEvaluation",
    "ReplyEvaluation",
    "choose_greeting",
    "evaluate_greeting_classifier",
    "evaluate_replies",
    "load_greeting_classifier",
    "save_greeting_classifier",
    "train_greeting_classifier",
]

FORMAT = "sayhi-greeting-classifier/2"


@dataclass(frozen=True)
class Greeting:
    """What the robot says, of which type, in which language (``de`` / ``en``)."""

    text: str
    type: str
    language: str


class GreetingClassifier:
    """Character n-gram logistic regressions for the greeting and the language of an utterance.

    The text is normalised (:func:`normalize_utterance`) and runs of three or more
    equal letters are cut to two ("hiiiii" -> "hii"). The greeting regression sees
    the TF-IDF n-grams of the whole utterance and, as separate features, those of its
    first ``opening_words`` words; the language regression sees the whole utterance's.

    Parameters
    ----------
    ngram_range : tuple of int
        Character n-gram lengths (within word boundaries).
    C : float
        Inverse regularisation strength of both regressions.
    language_threshold : float
        Below this probability the utterance's language counts as unknown
        (``hi`` alone) and the locale's language is used.
    opening_words : int
        How many words count as the utterance's opening (at least 1).

    ``ngram_range`` and ``language_threshold`` were set before any evaluation; ``C``
    (10 -> 100) and ``opening_words`` (of 1, 2, 3) were chosen by 5-fold
    cross-validation on the train split (docs/greeting.md). None is tuned on a test set.
    """

    def __init__(self, ngram_range=(1, 4), C=100.0, language_threshold=0.8, opening_words=2):
        self.ngram_range = ngram_range
        self.C = C
        self.language_threshold = language_threshold
        self.opening_words = opening_words

    def _vectorizer(self, vocabulary=None):
        from sklearn.feature_extraction.text import TfidfVectorizer

        return TfidfVectorizer(
            analyzer="char_wb",
            ngram_range=tuple(self.ngram_range),
            sublinear_tf=True,
            vocabulary=vocabulary,
        )

    def _opening(self, norm: list[str]) -> list[str]:
        return [" ".join(t.split()[: self.opening_words]) for t in norm]

    def fit(self, texts, greetings, languages):
        """Fit on utterances, their greeting keys and languages (``any`` rows skip the language model)."""
        from scipy.sparse import hstack
        from sklearn.linear_model import LogisticRegression

        unknown = sorted(set(greetings) - set(CATALOGUE))
        if unknown:
            raise ModelError(f"unknown greeting labels {unknown}")
        if int(self.opening_words) < 1:
            raise ModelError(f"opening_words must be at least 1, got {self.opening_words!r}")
        norm = [_squeezed(normalize_utterance(t)) for t in texts]
        self.vectorizer_ = self._vectorizer()
        self.opening_vectorizer_ = self._vectorizer()
        whole = self.vectorizer_.fit_transform(norm)
        opening = self.opening_vectorizer_.fit_transform(self._opening(norm))
        x = hstack([whole, opening], format="csr")
        self.greeting_ = LogisticRegression(C=self.C, max_iter=5000).fit(x, list(greetings))
        known = np.array([lang in LANGUAGES for lang in languages])
        self.language_ = LogisticRegression(C=self.C, max_iter=5000).fit(
            whole[known], np.asarray(languages)[known]
        )
        return self

    def _check_fitted(self):
        if not hasattr(self, "greeting_"):
            raise NotFittedError("GreetingClassifier is not fitted; call fit() or load one")

    def _features(self, texts):
        """(whole-utterance features, those and the opening words' features side by side)."""
        from scipy.sparse import hstack

        self._check_fitted()
        norm = [_squeezed(normalize_utterance(t)) for t in texts]
        whole = self.vectorizer_.transform(norm)
        opening = self.opening_vectorizer_.transform(self._opening(norm))
        return whole, hstack([whole, opening], format="csr")

    def predict(self, texts) -> np.ndarray:
        """Greeting keys (``CATALOGUE``), ``none`` where no greeting is heard."""
        _, x = self._features(texts)
        return self.greeting_.predict(x)

    def predict_language(self, texts) -> list[str | None]:
        """``de`` / ``en``, or None where the model is less sure than ``language_threshold``."""
        whole, _ = self._features(texts)
        return self._languages(whole)

    def predict_with_language(self, texts) -> list[tuple[str, str | None]]:
        """(greeting key, language) per utterance: ``predict`` and ``predict_language`` at once."""
        whole, x = self._features(texts)
        keys = [str(k) for k in self.greeting_.predict(x)]
        return list(zip(keys, self._languages(whole), strict=True))

    def _languages(self, whole) -> list[str | None]:
        proba = self.language_.predict_proba(whole)
        best = proba.argmax(axis=1)
        classes = self.language_.classes_
        return [
            str(classes[b]) if p[b] >= self.language_threshold else None
            for b, p in zip(best, proba, strict=True)
        ]

    # -- storage: JSON, floats as base64 little-endian float64 (exact, half the size)
    def to_dict(self) -> dict:
        self._check_fitted()
        return {
            "format": FORMAT,
            "params": {
                "ngram_range": list(self.ngram_range),
                "C": self.C,
                "language_threshold": self.language_threshold,
                "opening_words": self.opening_words,
            },
            "whole": _vectorizer_dict(self.vectorizer_),
            "opening": _vectorizer_dict(self.opening_vectorizer_),
            "greeting": _regression_dict(self.greeting_),
            "language": _regression_dict(self.language_),
        }

    @classmethod
    def from_dict(cls, data: dict) -> GreetingClassifier:
        if data.get("format") != FORMAT:
            raise ModelError(
                f"not a {FORMAT} model (format {data.get('format')!r}); "
                "retrain it with `sayhi greeting train`"
            )
        try:
            model = cls(**{**data["params"], "ngram_range": tuple(data["params"]["ngram_range"])})
            model.vectorizer_ = model._vectorizer_from(data["whole"])
            model.opening_vectorizer_ = model._vectorizer_from(data["opening"])
            n_whole = len(model.vectorizer_.vocabulary_)
            n_features = n_whole + len(model.opening_vectorizer_.vocabulary_)
            model.greeting_ = _regression_from(data["greeting"], n_features)
            model.language_ = _regression_from(data["language"], n_whole)
        except (KeyError, TypeError, ValueError) as exc:
            raise ModelError(f"greeting model is incomplete or corrupt: {exc}") from exc
        unknown = sorted(set(model.greeting_.classes_) - set(CATALOGUE))
        if unknown:
            raise ModelError(f"greeting model knows greetings this sayhi does not: {unknown}")
        return model

    def _vectorizer_from(self, data: dict):
        vocabulary = {term: i for i, term in enumerate(data["vocabulary"])}
        vectorizer = self._vectorizer(vocabulary)
        vectorizer.idf_ = _unpack(data["idf"], (len(vocabulary),))
        return vectorizer


def _vectorizer_dict(vectorizer) -> dict:
    vocab = vectorizer.vocabulary_
    return {
        "vocabulary": sorted(vocab, key=vocab.get),
        "idf": _pack(vectorizer.idf_),
    }  # index order


_RUN = re.compile(r"(\w)\1{2,}")


def _squeezed(text: str) -> str:
    """Runs of three or more equal letters cut to two ("hiiii" -> "hii", "moooin" -> "mooin")."""
    return _RUN.sub(r"\1\1", text)


def _pack(array: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(array, dtype="<f8").tobytes()).decode("ascii")


def _unpack(text: str, shape: tuple[int, ...]) -> np.ndarray:
    array = np.frombuffer(base64.b64decode(text, validate=True), dtype="<f8")
    if array.size != int(np.prod(shape)):
        raise ValueError(f"{array.size} numbers where {shape} were expected")
    return array.reshape(shape).astype(np.float64)


def _regression_dict(reg) -> dict:
    return {
        "classes": [str(c) for c in reg.classes_],
        "coef": _pack(reg.coef_),
        "intercept": _pack(reg.intercept_),
    }


def _regression_from(data: dict, n_features: int):
    from sklearn.linear_model import LogisticRegression

    reg = LogisticRegression()
    reg.classes_ = np.asarray(data["classes"])
    # a binary regression has one row of coefficients, a multinomial one per class
    rows = 1 if len(reg.classes_) == 2 else len(reg.classes_)
    reg.coef_ = _unpack(data["coef"], (rows, n_features))
    reg.intercept_ = _unpack(data["intercept"], (rows,))
    reg.n_features_in_ = n_features
    return reg


def shipped_model_path() -> Path:
    return Path(str(resources.files("sayhi.models") / "data" / "greeting_model.json"))


def save_greeting_classifier(model: GreetingClassifier, path, evaluation: dict | None = None):
    """Write the model (and optionally its evaluation) as JSON, atomically."""
    data = model.to_dict()
    if evaluation is not None:
        data["evaluation"] = evaluation
    atomic_write_bytes(Path(path), (json.dumps(data, ensure_ascii=False) + "\n").encode("utf-8"))


def load_greeting_classifier(path=None) -> GreetingClassifier:
    """The classifier stored at ``path`` (default: the shipped one).

    Raises
    ------
    ModelError
        If the file is missing, not JSON, or not a greeting model.
    """
    if path is None:
        return _shipped_classifier()
    return _load(Path(path))


@functools.cache
def _shipped_classifier() -> GreetingClassifier:
    return _load(shipped_model_path())


def _load(path: Path) -> GreetingClassifier:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ModelError(f"greeting model {str(path)!r} cannot be read: {exc.strerror}") from exc
    except json.JSONDecodeError as exc:
        raise ModelError(f"greeting model {str(path)!r} is not JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise ModelError(f"greeting model {str(path)!r} is not a JSON object")
    return GreetingClassifier.from_dict(data)


def train_greeting_classifier(examples: list[GreetingExample], **params) -> GreetingClassifier:
    """Fit a :class:`GreetingClassifier` on the ``train`` split of ``examples``."""
    train = [e for e in examples if e.split == "train"]
    if not train:
        raise ModelError("no training examples (split 'train' is empty)")
    return GreetingClassifier(**params).fit(
        [e.text for e in train], [e.greeting for e in train], [e.language for e in train]
    )


@dataclass(frozen=True)
class GreetingEvaluation:
    """Accuracy of a classifier on held-out utterances, beside the keyword baseline.

    ``confusion`` and ``baseline_confusion``: rows true type, columns predicted
    type, both in ``GREETING_TYPES`` order. ``language_accuracy`` is over the
    ``language_n`` utterances labelled ``de`` or ``en``; the ``language_undecided``
    ones (the model below its threshold, the locale decides) count as wrong.
    """

    n: int
    type_accuracy: float
    greeting_accuracy: float
    confusion: list[list[int]]
    baseline_type_accuracy: float
    baseline_greeting_accuracy: float
    baseline_confusion: list[list[int]]
    language_accuracy: float
    language_n: int
    language_undecided: int
    only_classifier_right: int  # utterances whose type only the classifier got right
    only_baseline_right: int  # ... only the keyword baseline got right
    errors: list[tuple[str, str, str]]  # text, true greeting, predicted

    def to_dict(self) -> dict:
        return asdict(self)


def _confusion(true_types, predicted_types) -> list[list[int]]:
    index = {t: i for i, t in enumerate(GREETING_TYPES)}
    matrix = np.zeros((len(GREETING_TYPES),) * 2, dtype=int)
    for t, p in zip(true_types, predicted_types, strict=True):
        matrix[index[t], index[p]] += 1
    return matrix.tolist()


def evaluate_greeting_classifier(
    model: GreetingClassifier, examples: list[GreetingExample], split: str = "test"
) -> GreetingEvaluation:
    """Score ``model`` and the keyword baseline on the ``split`` part of ``examples``."""
    held = [e for e in examples if e.split == split]
    if not held:
        raise ModelError(f"no examples in split {split!r}")
    texts = [e.text for e in held]
    truth = [e.greeting for e in held]
    predicted = [str(p) for p in model.predict(texts)]
    baseline = [keyword_greeting(t) for t in texts]

    def type_of(keys):
        return [CATALOGUE[k].type for k in keys]

    def accuracy(a, b):
        return float(np.mean([x == y for x, y in zip(a, b, strict=True)]))

    paired = list(zip(type_of(truth), type_of(predicted), type_of(baseline), strict=True))
    with_language = [e for e in held if e.language in LANGUAGES]
    languages = model.predict_language([e.text for e in with_language])
    return GreetingEvaluation(
        n=len(held),
        type_accuracy=accuracy(type_of(truth), type_of(predicted)),
        greeting_accuracy=accuracy(truth, predicted),
        confusion=_confusion(type_of(truth), type_of(predicted)),
        baseline_type_accuracy=accuracy(type_of(truth), type_of(baseline)),
        baseline_greeting_accuracy=accuracy(truth, baseline),
        baseline_confusion=_confusion(type_of(truth), type_of(baseline)),
        language_accuracy=accuracy([e.language for e in with_language], languages),
        language_n=len(with_language),
        language_undecided=sum(lang is None for lang in languages),
        only_classifier_right=sum(t == p != b for t, p, b in paired),
        only_baseline_right=sum(t == b != p for t, p, b in paired),
        errors=[(t, y, p) for t, y, p in zip(texts, truth, predicted, strict=True) if y != p],
    )


@dataclass(frozen=True)
class ReplyEvaluation:
    """How the robot answers labelled first utterances: the type heard and the reply's language.

    An utterance is right (``accuracy``) when both its greeting type and the language of
    ``choose_greeting``'s reply are. ``by_kind`` maps each ``kind`` to (right, n);
    ``errors`` lists (text, true type, predicted type, true language, reply language).
    """

    n: int
    locale: str
    accuracy: float
    type_accuracy: float
    language_accuracy: float
    by_kind: dict[str, tuple[int, int]]
    errors: list[tuple[str, str, str, str, str]]


def evaluate_replies(
    model: GreetingClassifier,
    utterances: list[FirstUtterance],
    locale: str = "de-DE",
    now: datetime.datetime | None = None,
) -> ReplyEvaluation:
    """Score ``model`` on first utterances as the station uses it, at ``locale``.

    Parameters
    ----------
    model : GreetingClassifier
    utterances : list of FirstUtterance
        ``language == "locale"`` rows expect the locale's language.
    locale : str
        The station's locale (the reply's language where the words give none).
    now : datetime.datetime, optional
        Local time for the reply (default 14:00; the language does not depend on it).
    """
    if not utterances:
        raise ModelError("no first utterances to evaluate")
    now = now or datetime.datetime(2026, 5, 4, 14, 0)
    texts = [u.text for u in utterances]
    types = [CATALOGUE[str(k)].type for k in model.predict(texts)]
    replies = [choose_greeting(t, now, locale, model).language for t in texts]
    expected = [
        parse_locale(locale)[0] if u.language == "locale" else u.language for u in utterances
    ]
    type_ok = [u.type == t for u, t in zip(utterances, types, strict=True)]
    language_ok = [e == r for e, r in zip(expected, replies, strict=True)]
    right = [a and b for a, b in zip(type_ok, language_ok, strict=True)]
    by_kind: dict[str, tuple[int, int]] = {}
    for u, ok in zip(utterances, right, strict=True):
        hits, n = by_kind.get(u.kind, (0, 0))
        by_kind[u.kind] = (hits + ok, n + 1)
    return ReplyEvaluation(
        n=len(utterances),
        locale=locale,
        accuracy=float(np.mean(right)),
        type_accuracy=float(np.mean(type_ok)),
        language_accuracy=float(np.mean(language_ok)),
        by_kind=by_kind,
        errors=[
            (u.text, u.type, t, e, r)
            for u, t, e, r, ok in zip(utterances, types, expected, replies, right, strict=True)
            if not ok
        ],
    )


# -- what the robot says ----------------------------------------------------
#: Start hours of morning, day and evening per language (evening runs past midnight to morning).
DAY_PARTS = {"de": (5, 11, 18), "en": (5, 12, 18)}
#: Greeting keys per language for morning, day, evening.
DAY_GREETINGS = {
    "de": ("guten_morgen", "guten_tag", "guten_abend"),
    "en": ("good_morning", "good_afternoon", "good_evening"),
}
#: Regions whose daytime greeting is their own.
REGIONAL_DAY = {("de", "AT"): "gruess_gott", ("de", "CH"): "gruezi", ("en", "AU"): "gday"}


def parse_locale(locale: str) -> tuple[str, str | None]:
    """``"de-AT"`` / ``"de_AT"`` / ``"de"`` -> ``("de", "AT")`` / ``("de", None)``.

    Raises
    ------
    ConfigError
        If the language is not German or English.
    """
    parts = locale.replace("_", "-").split("-")
    language = parts[0].lower()
    if language not in LANGUAGES:
        raise ConfigError(f"locale must be German or English (de-DE, en-GB, ...), got {locale!r}")
    return language, parts[1].upper() if len(parts) > 1 and parts[1] else None


def _form(key: str, language: str) -> Greeting:
    form = CATALOGUE[key]
    return Greeting(form.text, form.type, form.language or language)


def greeting_for_time(now: datetime.datetime, language: str, region: str | None = None) -> Greeting:
    """The robot's opening greeting at ``now`` (local time) in ``language``."""
    morning, day, evening = DAY_PARTS[language]
    part = 0 if morning <= now.hour < day else 1 if day <= now.hour < evening else 2
    key = DAY_GREETINGS[language][part]
    if part == 1:
        key = REGIONAL_DAY.get((language, region), key)
    return _form(key, language)


def choose_greeting(
    heard: str | None,
    now: datetime.datetime,
    locale: str = "de-DE",
    classifier: GreetingClassifier | None = None,
) -> Greeting:
    """What the robot says to greet.

    Parameters
    ----------
    heard : str or None
        The visitor's first words when the visitor opened; None (or blank) when the robot opens.
    now : datetime.datetime
        Local time at the robot.
    locale : str
        The station's locale (``de-DE``, ``de-AT``, ``de-CH``, ``en-GB``, ``en-AU``, ...).
    classifier : GreetingClassifier, optional
        Defaults to the shipped model.

    Returns
    -------
    Greeting
        The visitor's greeting mirrored (its register and language), or the
        greeting for the time of day, in the visitor's language when known, else the locale's.

    Raises
    ------
    ConfigError
        If the locale is not German or English.
    """
    language, region = parse_locale(locale)
    if heard is None or not heard.strip():
        return greeting_for_time(now, language, region)
    classifier = classifier or load_greeting_classifier()
    key, spoken = classifier.predict_with_language([heard])[0]
    if key == "none":
        # no greeting in the first sentence: greet by the time, in the visitor's language
        return greeting_for_time(
            now, spoken or language, region if spoken in (None, language) else None
        )
    return _form(key, spoken or language)
