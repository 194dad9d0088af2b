"""The hazard policy's model and the calibration figures (simulated data)."""

import numpy as np
import pytest

from sayhi.errors import ConfigError
from sayhi.evaluate._calibration import calibration, reliability_bins
from sayhi.evaluate._hazard import HazardOptions, HazardScorer, _chosen_c, at_risk, collision_cost_s
from sayhi.evaluate._suite import QUICK_SUITE, variant_data
from sayhi.schema import LABELS
from sayhi.simulate import variant

_LISTEN, _SPEAK = LABELS.index("listen"), LABELS.index("speak")


@pytest.fixture(scope="module")
def quick():
    return variant_data(variant("default"), QUICK_SUITE)


def test_frames_at_risk_are_close_silent_and_before_the_first_word(quick):
    train, _ = quick
    for inter in train:
        risk, labels = at_risk(inter), np.asarray(inter.labels, dtype=object)
        assert risk.any() and not (labels[risk] == "wait").any()
        if inter.opener == "user":
            assert not risk[inter.utterance_frame :].any()
        else:
            assert np.array_equal(risk, labels == "speak")


def test_a_calibrated_forecast_scores_a_small_brier_and_a_constant_the_base_rate():
    rng = np.random.default_rng(0)
    q = rng.choice([0.05, 0.95], 2000)  # each visitor's true chance of opening
    opened = rng.random(2000) < q
    good = calibration({"d": [(np.full(20, qi), o) for qi, o in zip(q, opened, strict=True)]},
                       n_boot=200)  # fmt: skip
    assert good["brier"]["value"] == pytest.approx(0.05 * 0.95, abs=0.01)
    assert good["brier"]["low"] < good["brier"]["value"] < good["brier"]["high"]
    for b in good["reliability"]:  # the observed share follows the forecast
        assert b["observed"] == pytest.approx(b["mean_forecast"], abs=0.06)
    share = opened.mean()
    flat = calibration({"d": [(np.full(20, share), o) for o in opened]}, n_boot=50)
    assert flat["brier"]["value"] == pytest.approx(share * (1 - share))
    assert flat["constant_brier"] == pytest.approx(share * (1 - share))
    assert flat["skill"] == pytest.approx(0.0, abs=1e-9) and good["skill"] > 0.7


def test_reliability_bins_count_every_forecast_once():
    p = np.array([0.0, 0.05, 0.1, 0.55, 1.0])
    bins = reliability_bins(p, np.array([0, 0, 1, 1, 1]))
    assert sum(b["n"] for b in bins) == 5
    assert [b["low"] for b in bins] == [0.0, 0.1, 0.5, 0.9]


def test_the_hazard_model_scores_frames_and_its_cost_sets_the_speak_share(quick):
    train, test = quick
    model = HazardScorer().fit(train)
    inter = next(iter(test.values()))[0]
    s, p = model.scores(inter.features), model.open_probability(inter.features)
    assert s.shape == (len(inter), 3) and np.allclose(s.sum(axis=1), 1.0)
    assert ((0 <= p) & (p <= 1)).all()
    share = s[:, _SPEAK] / (s[:, _SPEAK] + s[:, _LISTEN])
    k = HazardOptions().collision_cost_s
    np.testing.assert_allclose(share, (1 - p) / (1 - p + k * p))
    dearer = HazardScorer(HazardOptions(collision_cost_s=4 * k)).fit(train).scores(inter.features)
    assert (dearer[:, _SPEAK] / (dearer[:, _SPEAK] + dearer[:, _LISTEN]) <= share + 1e-12).all()
    assert collision_cost_s(0.8) == pytest.approx(4 * k) and collision_cost_s(1.0) == np.inf


def test_the_probability_reads_the_visitor_openers_higher_than_waiters(quick):
    train, _ = quick
    model = HazardScorer().fit(train)
    mean = {o: np.mean([model.open_probability(i.features)[at_risk(i)].mean()
                        for i in train if i.opener == o]) for o in ("user", "robot")}  # fmt: skip
    assert mean["user"] > mean["robot"]


def test_the_hazard_model_refuses_bad_options_and_one_sided_data(quick):
    with pytest.raises(ConfigError, match="collision_cost_s"):
        HazardScorer(HazardOptions(collision_cost_s=0))
    train, _ = quick
    with pytest.raises(ConfigError, match="lack frames at risk of both openers"):
        HazardScorer().fit([i for i in train if i.opener == "user"])


def test_the_penalty_is_chosen_strongest_where_nothing_tells_openers_apart():
    rng = np.random.default_rng(1)
    groups = np.repeat(np.arange(60), 20)
    y = np.repeat(rng.random(60) < 0.6, 20)
    noise = rng.normal(size=(len(y), 10))
    cs = (0.001, 0.01, 0.1, 1.0)
    assert _chosen_c(noise, y, groups, cs) == 0.001  # no cue: the probability stays flat
    cue = noise.copy()
    cue[:, 0] += 1.5 * y  # positive control: one column tells them apart
    assert _chosen_c(cue, y, groups, cs) > 0.001
