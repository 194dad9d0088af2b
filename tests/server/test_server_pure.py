"""The I/O-free parts: block randomisation, sentence limit, prompt, knowledge base, NLU."""

from __future__ import annotations

from collections import Counter

import pytest
import yaml
from server_helpers import DATA

from sayhi.errors import ConfigError
from sayhi.server import (
    CONDITIONS,
    PAPER_PROMPT,
    IntentMatcher,
    KnowledgeBaseError,
    Turn,
    assign_condition,
    chat_messages,
    guess_language,
    limit_sentences,
    load_knowledge_base,
    parse_knowledge_base,
    shipped_knowledge_base,
)


def test_block_randomisation_is_balanced_in_every_block():
    seq = [assign_condition(7, i, block_size=4) for i in range(400)]
    for start in range(0, 400, 4):
        assert Counter(seq[start : start + 4]) == {c: 2 for c in CONDITIONS}
    assert seq[:40] != [CONDITIONS[i % 2] for i in range(40)]  # not simply alternating


def test_block_randomisation_reproduces_from_the_seed_and_differs_between_seeds():
    a = [assign_condition(1, i) for i in range(64)]
    assert a == [assign_condition(1, i) for i in range(64)]
    assert a != [assign_condition(2, i) for i in range(64)]


@pytest.mark.parametrize("block_size", [0, 3, -2])
def test_block_randomisation_rejects_bad_block_sizes(block_size):
    with pytest.raises(ConfigError, match="block size"):
        assign_condition(0, 0, block_size)


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("One. Two. Three.", "One. Two."),
        ("Hallo! Wie geht's? Mir gut.", "Hallo! Wie geht's?"),
        (
            "Open from 10.30 to 17.00 daily. Closed Mondays. Really.",
            "Open from 10.30 to 17.00 daily. Closed Mondays.",
        ),
        (
            "Z.B. das Café, d.h. im Foyer. Dann links. Dann rechts.",
            "Z.B. das Café, d.h. im Foyer. Dann links.",
        ),
        ("Dr. Müller kommt. Gleich.", "Dr. Müller kommt. Gleich."),
        ("  no end mark\n at all ", "no end mark at all"),
        ("", ""),
    ],
)
def test_limit_sentences_keeps_two(text, expected):
    assert limit_sentences(text, 2) == expected


def test_chat_messages_start_with_the_prompt_and_keep_recent_history():
    history = [Turn("user", f"u{i}") if i % 2 == 0 else Turn("robot", f"r{i}") for i in range(6)]
    msgs = chat_messages(PAPER_PROMPT, history, "new", max_turns=4)
    assert msgs[0] == {"role": "system", "content": PAPER_PROMPT}
    assert [m["content"] for m in msgs[1:]] == ["u2", "r3", "u4", "r5", "new"]
    assert [m["role"] for m in msgs[1:]] == ["user", "assistant", "user", "assistant", "user"]
    assert "no more than two sentences" in PAPER_PROMPT and "mira" in PAPER_PROMPT


GOOD_KB = """\
name: tiny
languages: [de, en]
fallback: {de: Entschuldigung., en: Sorry.}
intents:
  - id: hours
    examples: {de: [Wann habt ihr offen], en: [When are you open]}
    answer: {de: Zehn bis fünf., en: Ten to five.}
"""


def test_parse_knowledge_base_reads_a_valid_file():
    kb = parse_knowledge_base(GOOD_KB, "tiny.yaml")
    assert kb.name == "tiny" and kb.languages == ("de", "en")
    assert kb.intent("hours").answer == {"de": "Zehn bis fünf.", "en": "Ten to five."}


@pytest.mark.parametrize(
    ("broken", "message"),
    [
        (
            GOOD_KB.replace(
                "answer: {de: Zehn bis fünf., en: Ten to five.}", "answer: {de: Zehn.}"
            ),
            r"'kb.yaml', line 7: intent 'hours' answer needs a non-empty text for 'en'",
        ),
        (
            GOOD_KB.replace("examples: {de: [Wann habt ihr offen], en", "examples: {de: [], en"),
            r"line 6: intent 'hours' examples needs a non-empty list of phrases for 'de'",
        ),
        (
            GOOD_KB.replace("  - id: hours", "  - id: hours\n    anwser: x"),
            r"line 5: intent 'hours' has unknown key\(s\) \['anwser'\]",
        ),
        (
            GOOD_KB
            + "  - id: hours\n    examples: {de: [a], en: [b]}\n    answer: {de: a, en: b}\n",
            r"line 8: intent id 'hours' is used twice",
        ),
        (
            GOOD_KB.replace(
                "fallback: {de: Entschuldigung., en: Sorry.}", "fallback: {de: [unclosed"
            ),
            r"'kb.yaml', line 4: invalid YAML",
        ),
        ("- just\n- a list\n", "the top level must be a mapping"),
    ],
)
def test_parse_knowledge_base_names_the_line_of_each_problem(broken, message):
    with pytest.raises(KnowledgeBaseError, match=message):
        parse_knowledge_base(broken, "kb.yaml")


@pytest.fixture(scope="module")
def matcher():
    return IntentMatcher(load_knowledge_base(shipped_knowledge_base()))


@pytest.mark.parametrize(
    ("text", "intent", "language"),
    [
        ("Wann hat das Museum geöffnet?", "opening_hours", "de"),
        ("When is the museum open?", "opening_hours", "en"),
        ("Wo sind hier die Toiletten?", "toilets", "de"),
        ("where r the toilets", "toilets", "en"),
        ("Was kostet der Eintritt für Studenten?", "tickets", "de"),
    ],
)
def test_matcher_finds_the_intent_in_both_languages(matcher, text, intent, language):
    m = matcher.match(text)
    assert (m.intent, m.language) == (intent, language)
    assert m.score >= matcher.threshold


def test_matcher_rejects_what_the_knowledge_base_does_not_cover(matcher):
    m = matcher.match("Erzähl mir einen Witz über Quantenphysik")
    assert m.intent is None and m.score < matcher.threshold
    assert m.language == "de"


def test_guess_language_uses_common_words():
    assert guess_language("Kannst du mir bitte helfen") == "de"
    assert guess_language("Can you please help me") == "en"


def test_shipped_knowledge_base_intent_accuracy_on_held_out_phrasings(matcher):
    # A regression guard for the figure in docs/server.md (measured 84.8 %).
    heldout = yaml.safe_load((DATA / "heldout_phrasings.yaml").read_text(encoding="utf-8"))
    pairs = [
        (p, intent)
        for intent, by_lang in heldout["in_scope"].items()
        for phrases in by_lang.values()
        for p in phrases
    ]
    kb_examples = {p.lower() for i in matcher.kb.intents for ex in i.examples.values() for p in ex}
    assert not {p.lower() for p, _ in pairs} & kb_examples  # truly held out
    correct = sum(matcher.match(p).intent == intent for p, intent in pairs)
    assert correct / len(pairs) >= 0.80


def test_public_face_of_sayhi_server():
    import sayhi.server as server

    wanted = {"create_app", "ServerConfig", "IntentMatcher", "OllamaClient", "Service"}
    assert wanted <= set(server.__all__)
    assert all(hasattr(server, name) for name in server.__all__)


def test_the_server_does_not_import_the_timing_classifier_stack():
    import subprocess
    import sys

    code = (
        "import sys, sayhi.server; "
        "print(sorted(m for m in ('sayhi.timing', 'sayhi.models', 'torch', 'darts', 'mediapipe') "
        "if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_json_depth_counts_nesting_outside_strings_as_the_parser_sees_it():
    import json
    import random

    from sayhi.server._edge import json_depth

    rng = random.Random(7)

    def doc(levels):
        if levels == 0:
            return rng.choice([1, 'a"[{\\', "]]}}", None, "\\"])
        if rng.random() < 0.5:
            return [doc(levels - 1) for _ in range(rng.randint(1, 3))]
        return {f"k[{i}": doc(levels - 1) for i in range(rng.randint(1, 3))}

    def depth(value):
        if isinstance(value, dict | list):
            items = value.values() if isinstance(value, dict) else value
            return 1 + max((depth(v) for v in items), default=0)
        return 0

    for _ in range(300):
        value = doc(rng.randint(0, 9))
        assert json_depth(json.dumps(value).encode()) == depth(value)
    assert json_depth(b"[" * 1000, stop_above=32) == 33


@pytest.mark.parametrize(
    "body",
    [b'"' + b'\\"' * 32000, b'"\\' * 32000, b'"' + b"a" * 60000 + b"\\", b'"a' * 30000],
    ids=["escaped-quotes", "quote-backslash", "trailing-backslash", "unclosed-strings"],
)
def test_json_depth_reads_unterminated_strings_in_one_pass(body):
    # These took 40 s each with a backtracking string pattern (a denial of service).
    from sayhi.server._edge import json_depth

    assert json_depth(body, stop_above=32) == 0
