"""The type classifier: choose_greeting's behaviour, the shipped model and data, their errors."""

from __future__ import annotations

import datetime as dt
import json
from pathlib import Path

import numpy as np
import pytest

from sayhi.cli import main
from sayhi.errors import ConfigError, DatasetError, ModelError, NotFittedError
from sayhi.models import (
    GreetingClassifier,
    choose_greeting,
    evaluate_greeting_classifier,
    load_greeting_classifier,
    train_greeting_classifier,
)
from sayhi.models._greeting_data import (
    keyword_greeting,
    normalize_utterance,
    read_first_utterances,
    read_greeting_examples,
    split_of,
)
from sayhi.models.greeting import evaluate_replies, shipped_model_path

DATA = Path(__file__).parent / "data"
#: First utterances written for issue 18, never used for training or choosing anything
#: (first_utterances_2.csv became development data once its errors were read).
HELD_OUT = DATA / "first_utterances.csv"
HELD_OUT_SETS = [HELD_OUT, DATA / "first_utterances_3.csv"]


def at(hour: int, minute: int = 0) -> dt.datetime:
    return dt.datetime(2026, 5, 4, hour, minute)


def said(heard, now, locale="de-DE"):
    g = choose_greeting(heard, now, locale)
    return g.text, g.type, g.language


# -- the robot opens: time of day and locale ---------------------------------
@pytest.mark.parametrize(
    ("time", "locale", "expected"),
    [
        (at(4, 59), "de-DE", ("Guten Abend!", "time_of_day", "de")),
        (at(5, 0), "de-DE", ("Guten Morgen!", "time_of_day", "de")),
        (at(10, 59), "de-DE", ("Guten Morgen!", "time_of_day", "de")),
        (at(11, 0), "de-DE", ("Guten Tag!", "formal", "de")),
        (at(17, 59), "de-DE", ("Guten Tag!", "formal", "de")),
        (at(18, 0), "de-DE", ("Guten Abend!", "time_of_day", "de")),
        (at(0, 0), "de-DE", ("Guten Abend!", "time_of_day", "de")),
        (at(11, 0), "en-GB", ("Good morning!", "time_of_day", "en")),
        (at(11, 59), "en-GB", ("Good morning!", "time_of_day", "en")),
        (at(12, 0), "en-GB", ("Good afternoon!", "formal", "en")),
        (at(18, 0), "en-US", ("Good evening!", "time_of_day", "en")),
        (at(14, 0), "de-AT", ("Grüß Gott!", "regional", "de")),
        (at(9, 0), "de_AT", ("Guten Morgen!", "time_of_day", "de")),
        (at(14, 0), "de-CH", ("Grüezi!", "regional", "de")),
        (at(14, 0), "en-AU", ("G'day!", "regional", "en")),
        (at(14, 0), "de", ("Guten Tag!", "formal", "de")),
    ],
)
def test_the_robot_opens_by_time_of_day_and_locale(time, locale, expected):
    assert said(None, time, locale) == expected


def test_blank_words_count_as_the_robot_opening():
    assert said("  ", at(9)) == said(None, at(9))


def test_a_locale_in_another_language_is_a_config_error():
    with pytest.raises(ConfigError, match="German or English.*'fr-FR'"):
        choose_greeting(None, at(9), "fr-FR")


# -- the visitor opens: mirror register and language -------------------------
@pytest.mark.parametrize(
    ("heard", "expected"),
    [
        ("Moin!", ("Moin!", "regional", "de")),
        ("Good evening", ("Good evening!", "time_of_day", "en")),  # at 09:00: mirrored anyway
        ("guten Tag", ("Guten Tag!", "formal", "de")),
        ("Good afternoon!", ("Good afternoon!", "formal", "en")),
        ("hallo, wo sind die Toiletten?", ("Hallo!", "informal", "de")),
        ("moin moin, wo ist das klo", ("Moin!", "regional", "de")),
        ("Servus, wo ist die Toilette?", ("Servus!", "regional", "de")),
        ("grüezi mitenand", ("Grüezi!", "regional", "de")),
        ("howdy", ("Howdy!", "regional", "en")),
        ("good morning, wo ist der ausgang", ("Good morning!", "time_of_day", "en")),
    ],
)
def test_the_visitor_s_greeting_is_mirrored(heard, expected):
    assert said(heard, at(9)) == expected


@pytest.mark.parametrize(
    ("heard", "text"),
    [
        ("gutn morgen", "Guten Morgen!"),
        ("guten moargen", "Guten Morgen!"),
        ("goood evening", "Good evening!"),
        ("servuss", "Servus!"),
        ("hellloo", "Hello!"),
        ("gooten tag", "Guten Tag!"),
        ("grüß gott miteinand", "Grüß Gott!"),
    ],
)
def test_asr_misspellings_not_in_the_data_are_still_recognised(heard, text):
    assert heard not in {e.text for e in read_greeting_examples()}
    assert choose_greeting(heard, at(9)).text == text


def test_hi_and_hey_take_the_language_of_the_sentence_else_the_locale():
    assert said("Hi!", at(9), "de-DE") == ("Hi!", "informal", "de")
    assert said("Hi!", at(9), "en-GB") == ("Hi!", "informal", "en")
    assert said("hi, where are the toilets?", at(9), "de-DE")[2] == "en"
    assert said("hi, wo sind die Toiletten?", at(9), "en-GB")[2] == "de"


@pytest.mark.parametrize(
    "heard",
    [
        "can i take pictures in here",
        "where do the guided tours begin",
        "are there toilets on this floor",
        "who built you",
        "is this the way out",
        "can i leave my stroller here",
    ],
)
def test_an_english_question_without_greeting_is_answered_in_english(heard):
    # at a German station: the visitor's sentence decides, not the locale
    assert said(heard, at(9), "de-DE") == ("Good morning!", "time_of_day", "en")


@pytest.mark.parametrize(
    ("heard", "expected"),
    [
        ("Hi, where is the exit?", ("Hi!", "informal", "en")),
        ("hi where is the cloakroom", ("Hi!", "informal", "en")),
        ("hi where is the nearest toilet", ("Hi!", "informal", "en")),
        ("hey where can i get a coffee", ("Hey!", "informal", "en")),
        ("hi is this the way out", ("Hi!", "informal", "en")),
        ("hi who built you", ("Hi!", "informal", "en")),
        ("hey is there a café here", ("Hey!", "informal", "en")),
        ("good evening where can i leave my bag", ("Good evening!", "time_of_day", "en")),
        ("hi wie alt ist das skelett", ("Hi!", "informal", "de")),
        pytest.param(
            "hey ist das der weg nach draußen",
            ("Hey!", "informal", "de"),
            marks=pytest.mark.xfail(strict=True, reason="known miss: taken for none"),
        ),
        ("moin ist das der ausgang", ("Moin!", "regional", "de")),
    ],
)
def test_a_greeting_that_opens_a_question_is_heard(heard, expected):
    assert said(heard, at(9), "de-DE") == expected


@pytest.mark.parametrize(
    "heard",
    [
        "Heyne hat das Buch verlegt",
        "heinrich heine war ein dichter",
        "heydt museum ist schön",
        "heizkörper sind warm",
        "hallig hooge liegt im norden",
        "morgenmantel im schaufenster",
        "tagung im saal zwei",
        "heidi guck mal",
        "high ceilings in this room",
        "hilary come here",
    ],
)
def test_words_and_names_that_look_like_greetings_are_not_greetings(heard):
    assert str(load_greeting_classifier().predict([heard])[0]) == "none"


def test_a_first_sentence_without_greeting_gets_the_time_greeting_in_its_language():
    assert said("wo sind die Toiletten?", at(9), "en-GB") == ("Guten Morgen!", "time_of_day", "de")
    assert said("where is the exit", at(20), "de-DE") == ("Good evening!", "time_of_day", "en")
    assert said("where is the exit", at(14), "de-AT") == ("Good afternoon!", "formal", "en")


# -- the data, its split, the baseline ----------------------------------------
def test_the_shipped_data_and_its_fixed_split():
    examples = read_greeting_examples()
    assert len(examples) == 782
    assert sum(e.split == "test" for e in examples) == 186
    assert {e.type for e in examples} == {"informal", "formal", "time_of_day", "regional", "none"}
    assert {e.language for e in examples} == {"de", "en", "any"}
    # the split follows the normalised text, not the row order or punctuation
    assert split_of("Hallo!") == split_of("hallo") == split_of("  HALLO ")
    assert all(e.split == split_of(e.text) for e in examples)


def test_the_keyword_baseline_takes_the_earliest_longest_keyword():
    assert keyword_greeting("guten morgen, hallo") == "guten_morgen"
    assert keyword_greeting("Hallo, guten Morgen!") == "hallo"
    assert keyword_greeting("Wo ist der Ausgang?") == "none"
    assert keyword_greeting("Morgen komme ich wieder") == "guten_morgen"  # its known weakness


def test_bad_rows_are_listed_with_their_line(tmp_path):
    path = tmp_path / "g.csv"
    path.write_text("text,greeting,language\nhallo,hallo,de\nmoin,hamburg,de\n,hi,en\nhi,hi,fr\n")
    with pytest.raises(DatasetError) as err:
        read_greeting_examples(path)
    message = str(err.value)
    assert "line 3: greeting 'hamburg'" in message and "line 4: empty text" in message
    assert "line 5: language 'fr'" in message


def test_missing_or_misshapen_data_files_are_dataset_errors(tmp_path):
    with pytest.raises(DatasetError, match="cannot be read"):
        read_greeting_examples(tmp_path / "nope.csv")
    (tmp_path / "cols.csv").write_text("utterance,label\nhallo,hallo\n")
    with pytest.raises(DatasetError, match="columns must be text,greeting,language"):
        read_greeting_examples(tmp_path / "cols.csv")


@pytest.mark.parametrize("path", [*HELD_OUT_SETS, DATA / "first_utterances_2.csv"])
def test_first_utterances_overlap_nothing_in_the_training_data_or_each_other(path):
    trained_on = {normalize_utterance(e.text) for e in read_greeting_examples()}
    others = {
        normalize_utterance(u.text)
        for other in DATA.glob("first_utterances*.csv")
        if other != path
        for u in read_first_utterances(other)
    }
    norm = [normalize_utterance(u.text) for u in read_first_utterances(path)]
    assert len(norm) == len(set(norm))
    assert not (trained_on | others) & set(norm)


def test_the_held_out_first_utterances_cover_every_kind():
    held_out = read_first_utterances(HELD_OUT)
    assert len(held_out) >= 120
    kinds = {u.kind for u in held_out}
    assert {"question", "greeting_question", "greeting", "lookalike", "typo", "asr"} <= kinds
    for kind in ("question", "greeting_question"):
        assert {u.language for u in held_out if u.kind == kind} == {"de", "en"}


def test_bad_first_utterance_rows_are_listed_with_their_line(tmp_path):
    path = tmp_path / "f.csv"
    rows = ["text,type,language,kind", "hallo,informal,de,g", "hi,casual,en,g", ",none,de,q"]
    path.write_text("\n".join([*rows, "moin,regional,nds,g"]) + "\n")
    with pytest.raises(DatasetError) as err:
        read_first_utterances(path)
    message = str(err.value)
    assert "line 3: type 'casual'" in message and "line 4: empty text" in message
    assert "line 5: language 'nds' is not de, en or locale" in message
    (tmp_path / "g.csv").write_text("text,greeting,language\nhallo,hallo,de\n")
    with pytest.raises(DatasetError, match="columns must be text,type,language,kind"):
        read_first_utterances(tmp_path / "g.csv")


# -- the shipped model ----------------------------------------------------------
@pytest.mark.parametrize("path", HELD_OUT_SETS, ids=lambda p: p.name)
def test_the_shipped_model_is_right_for_95_percent_of_first_utterances_it_never_saw(path):
    evaluation = evaluate_replies(load_greeting_classifier(), read_first_utterances(path))
    assert evaluation.accuracy >= 0.95, evaluation.errors


def test_no_first_utterances_is_a_model_error():
    with pytest.raises(ModelError, match="no first utterances"):
        evaluate_replies(load_greeting_classifier(), [])


def test_the_shipped_model_reproduces_its_stored_evaluation():
    stored = json.loads(shipped_model_path().read_text(encoding="utf-8"))["evaluation"]
    evaluation = evaluate_greeting_classifier(load_greeting_classifier(), read_greeting_examples())
    assert json.loads(json.dumps(evaluation.to_dict())) == stored
    assert evaluation.type_accuracy > evaluation.baseline_type_accuracy


def test_retraining_on_the_shipped_data_gives_the_shipped_model():
    examples = read_greeting_examples()
    fresh = train_greeting_classifier(examples)
    shipped = load_greeting_classifier()
    texts = [e.text for e in examples]
    assert list(fresh.predict(texts)) == list(shipped.predict(texts))
    np.testing.assert_allclose(fresh.greeting_.coef_, shipped.greeting_.coef_, atol=1e-6)


def test_a_saved_model_loads_back_exactly(tmp_path):
    from sayhi.models import save_greeting_classifier

    shipped = load_greeting_classifier()
    save_greeting_classifier(shipped, tmp_path / "m.json")
    again = load_greeting_classifier(tmp_path / "m.json")
    np.testing.assert_array_equal(again.greeting_.coef_, shipped.greeting_.coef_)
    np.testing.assert_array_equal(again.vectorizer_.idf_, shipped.vectorizer_.idf_)


def test_broken_model_files_are_model_errors(tmp_path):
    with pytest.raises(ModelError, match="cannot be read"):
        load_greeting_classifier(tmp_path / "none.json")
    (tmp_path / "a.json").write_text("{not json")
    with pytest.raises(ModelError, match="is not JSON"):
        load_greeting_classifier(tmp_path / "a.json")
    (tmp_path / "b.json").write_text(json.dumps({"format": "something-else"}))
    with pytest.raises(ModelError, match="not a sayhi-greeting-classifier/2 model"):
        load_greeting_classifier(tmp_path / "b.json")
    (tmp_path / "v1.json").write_text(json.dumps({"format": "sayhi-greeting-classifier/1"}))
    with pytest.raises(ModelError, match="format 'sayhi-greeting-classifier/1'.*retrain it"):
        load_greeting_classifier(tmp_path / "v1.json")
    data = json.loads(shipped_model_path().read_text(encoding="utf-8"))
    data["greeting"]["coef"] = data["greeting"]["coef"][:400]
    (tmp_path / "c.json").write_text(json.dumps(data))
    with pytest.raises(ModelError, match="incomplete or corrupt"):
        load_greeting_classifier(tmp_path / "c.json")


def test_an_opening_of_no_words_is_refused_at_fit():
    with pytest.raises(ModelError, match="opening_words must be at least 1, got 0"):
        GreetingClassifier(opening_words=0).fit(["hallo", "wo"], ["hallo", "none"], ["de", "de"])


def test_an_unfitted_classifier_says_so():
    with pytest.raises(NotFittedError, match="not fitted"):
        GreetingClassifier().predict(["hallo"])


# -- the command line -------------------------------------------------------------
def test_greeting_evaluate_prints_the_figures(capsys):
    assert main(["greeting", "evaluate"]) == 0
    out = capsys.readouterr().out
    stored = json.loads(shipped_model_path().read_text(encoding="utf-8"))["evaluation"]
    assert f"type accuracy {stored['type_accuracy']:.1%}" in out
    assert f"type accuracy {stored['baseline_type_accuracy']:.1%}" in out
    assert "confusion (classifier" in out and "confusion (keywords" in out


def test_greeting_choose_and_its_bad_time(capsys):
    assert main(["greeting", "choose", "Moin!"]) == 0
    assert capsys.readouterr().out.split("\t")[0] == "Moin!"
    assert main(["greeting", "choose", "--at", "14:00", "--locale", "de-AT"]) == 0
    assert capsys.readouterr().out.startswith("Grüß Gott!")
    assert main(["greeting", "choose", "--at", "25:99"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == "error: --at must be a time HH:MM, got '25:99'"
