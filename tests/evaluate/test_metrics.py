from types import SimpleNamespace

import numpy as np
import pytest

from sayhi.evaluate import (
    PAPER_TABLE_IV,
    PAPER_TABLE_V,
    confusion,
    interaction_events,
    report_from_confusion,
    summarise_events,
    wait_then_speak,
)
from sayhi.evaluate._bootstrap import bootstrap_figures, score_rule


def test_metrics_reproduce_the_papers_table_v_from_its_table_iv():
    rep = report_from_confusion(PAPER_TABLE_IV)
    assert rep.n == 2900
    assert rep.accuracy == pytest.approx(0.736, abs=5e-4)
    # The paper prints whole per cents; weighted precision is 74.50 %, which
    # it prints as 74 %, so compare to within half a point (plus float slack).
    for key, value in PAPER_TABLE_V.items():
        assert abs(getattr(rep, key) - value) <= 0.0051, key
    assert rep.macro_f1 == pytest.approx(0.6888, abs=1e-4)
    assert rep.weighted_f1 == pytest.approx(0.7379, abs=1e-4)
    # support is the true class count: the paper's Table I test column
    assert rep.support.tolist() == [713, 883, 1304]


def test_confusion_rows_are_predicted_and_columns_true():
    cm = confusion(["wait", "wait", "listen"], ["speak", "wait", "listen"])
    assert cm.tolist() == [[1, 0, 0], [0, 0, 1], [0, 0, 1]]
    rep = report_from_confusion(cm)
    assert rep.recall.tolist() == [1.0, 0.0, 0.5]
    assert rep.precision.tolist() == [1.0, 0.0, 1.0]


def test_events_of_a_user_opened_interaction():
    labels = ["wait"] * 5 + ["listen"] * 5
    ready = interaction_events("a", "user", ["wait"] * 6 + ["listen"] * 4, labels, 9)
    assert ready.ready and ready.lead_s == pytest.approx(0.4) and not ready.collision
    # the robot greeted over the visitor, then listened: a collision, never ready (issue 19:
    # `ready` counted visitors already talked over)
    clash = interaction_events("b", "user", ["wait"] * 3 + ["speak"] + ["listen"] * 6, labels, 9)
    assert clash.collision and not clash.ready and clash.greet_s == pytest.approx(0.3)
    talked_over = interaction_events("x", "user", ["listen", "speak", "listen"], ["listen"] * 3, 2)
    assert talked_over.collision and not talked_over.ready
    late = interaction_events("c", "user", ["wait"] * 10, labels, 9)
    assert not late.ready and late.lead_s == 0


def test_events_of_a_robot_opened_interaction():
    labels = ["wait"] * 5 + ["speak"] * 5
    early = interaction_events("a", "robot", ["wait"] * 3 + ["speak"] * 7, labels, None)
    assert early.delay_s == pytest.approx(-0.2) and not early.missed
    never = interaction_events("b", "robot", ["wait"] * 10, labels, None)
    assert never.missed
    s = summarise_events([early, never])
    assert s.greeted_rate == 0.5 and s.premature_rate == 1.0 and s.n_robot == 2


def test_a_missed_greeting_counts_as_never_so_never_greeting_cannot_improve_the_delay():
    labels = ["wait"] * 5 + ["speak"] * 45
    on_time = interaction_events("a", "robot", ["wait"] * 10 + ["speak"] * 40, labels, None)
    late = interaction_events("b", "robot", ["wait"] * 40 + ["speak"] * 10, labels, None)
    never = interaction_events("c", "robot", ["wait"] * 50, labels, None)
    greets_all = summarise_events([on_time, late, late])
    misses_the_late = summarise_events([on_time, never, never])
    assert greets_all.median_delay_s == pytest.approx(3.5)
    assert misses_the_late.median_delay_s == float("inf")  # worse, not 0.5 s
    assert misses_the_late.median_delay_greeted_s == pytest.approx(0.5)
    assert misses_the_late.to_json()["median_delay_s"] == "never"
    assert greets_all.greeted_1s_rate == pytest.approx(1 / 3)
    assert greets_all.greeted_4s_rate == 1.0 and misses_the_late.greeted_4s_rate == pytest.approx(
        1 / 3
    )
    inters = [SimpleNamespace(interaction_id=i, opener="robot", labels=np.array(labels),
                              utterance_frame=None) for i in "ac"]  # fmt: skip
    acts = {"a": ["wait"] * 10 + ["speak"] * 40, "c": ["wait"] * 50}
    fig = bootstrap_figures(score_rule(inters, acts), n_boot=50)
    assert fig["greeted_2s_rate"].value == 0.5 and fig["median_delay_s"].value == float("inf")
    assert fig["median_delay_s"].to_json()["value"] == "never"


def test_wait_then_speak_switches_at_the_given_time():
    acts = wait_then_speak(10, 0.3)
    assert list(acts) == ["wait"] * 3 + ["speak"] * 7
