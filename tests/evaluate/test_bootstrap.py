"""Bootstrap intervals over interactions and paired comparisons."""

import numpy as np
import pytest

from interaction_helpers import make_interaction
from sayhi.errors import ConfigError
from sayhi.evaluate import (
    bootstrap_figures,
    concat_records,
    paired_difference,
    report_from_confusion,
    score_rule,
    summarise_events,
)


def _inters(n=24):
    return [make_interaction(k, n=40, opener="user" if k % 2 else "robot") for k in range(n)]


def _noisy(inters, p_wrong, seed):
    rng = np.random.default_rng(seed)
    out = {}
    for i in inters:
        acts = i.labels.copy()
        flip = rng.random(len(acts)) < p_wrong
        acts[flip] = rng.choice(["wait", "listen", "speak"], flip.sum())
        out[i.interaction_id] = acts
    return out


def test_point_values_equal_the_pooled_report_and_event_summary():
    inters = _inters()
    acts = _noisy(inters, 0.3, 1)
    rec = score_rule(inters, acts)
    fig = bootstrap_figures(rec, n_boot=200)
    rep = report_from_confusion(rec.confusions.sum(0))
    ev = summarise_events(rec.events)
    assert fig["macro_f1"].value == pytest.approx(rep.macro_f1)
    assert fig["accuracy"].value == pytest.approx(rep.accuracy)
    assert fig["listen_recall"].value == pytest.approx(rep.recall[0])
    assert fig["collision_rate"].value == pytest.approx(ev.collision_rate)
    assert fig["ready_rate"].value == pytest.approx(ev.ready_rate)
    assert fig["median_delay_s"].value == pytest.approx(ev.median_delay_s)
    for k, iv in fig.items():
        if not np.isnan(iv.low):
            assert iv.low <= iv.value + 1e-9 and iv.value <= iv.high + 1e-9, k


def test_interval_narrows_with_more_interactions():
    small, big = _inters(12), _inters(96)
    w = []
    for inters in (small, big):
        iv = bootstrap_figures(score_rule(inters, _noisy(inters, 0.3, 2)), n_boot=300)["macro_f1"]
        w.append(iv.high - iv.low)
    assert w[1] < w[0] * 0.75


def test_paired_difference_separates_a_better_rule_and_is_zero_for_itself():
    inters = _inters(40)
    good = score_rule(inters, _noisy(inters, 0.1, 3))
    bad = score_rule(inters, _noisy(inters, 0.4, 4))
    diff = paired_difference(good, bad, n_boot=300)["macro_f1"]
    assert diff.low > 0 and diff.value > 0.1
    same = paired_difference(good, good, n_boot=100)["macro_f1"]
    assert same.value == same.low == same.high == 0.0


def test_several_datasets_average_per_dataset_figures():
    a, b = _inters(12), [make_interaction(100 + k, opener="user" if k % 2 else "robot")
                         for k in range(12)]  # fmt: skip
    ra = score_rule(a, _noisy(a, 0.0, 5), dataset="a")
    rb = score_rule(b, _noisy(b, 0.5, 6), dataset="b")
    both = bootstrap_figures(concat_records([ra, rb]), n_boot=100)["accuracy"]
    one = [bootstrap_figures(r, n_boot=100)["accuracy"].value for r in (ra, rb)]
    assert both.value == pytest.approx(np.mean(one))


def test_pairing_needs_the_same_interactions():
    inters = _inters(8)
    a = score_rule(inters, _noisy(inters, 0.1, 1))
    b = score_rule(inters[::-1], _noisy(inters, 0.1, 1))
    with pytest.raises(ConfigError, match="same interactions"):
        paired_difference(a, b)
