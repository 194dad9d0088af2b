import numpy as np
import pytest

from sayhi.errors import ConfigError, SchemaError
from sayhi.models import ConstantVelocityForecaster, ZeroVelocityForecaster
from sayhi.schema import LABELS, N_FEATURES
from sayhi.timing import Smoother, Smoothing, TimingClassifier, smooth


class MeanScorer:
    """Scores from the first three feature columns, recording every call."""

    def __init__(self):
        self.calls = []

    def __call__(self, rows):
        rows = np.asarray(rows)
        self.calls.append(rows.copy())
        e = np.exp(rows[:, :3] * 5)
        return e / e.sum(axis=1, keepdims=True)


def _series(n=30, seed=0):
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(0, 0.1, (n, N_FEATURES)), axis=0).astype(np.float32)


def test_first_ten_frames_are_classified_directly_then_the_forecast():
    scorer = MeanScorer()
    tc = TimingClassifier(ZeroVelocityForecaster().fit([_series()]), scorer)
    x = _series()
    decisions = [tc.step(row) for row in x[:12]]
    assert [d.forecasted for d in decisions] == [False] * 10 + [True] * 2
    # frame 10 (the 11th) classifies the 5 forecast frames of frames 0..9:
    # zero velocity repeats frame 9 five times
    assert np.array_equal(scorer.calls[10], np.repeat(x[9:10], 5, axis=0))
    assert np.array_equal(scorer.calls[3], x[3:4])


def test_batch_run_equals_the_stream_frame_for_frame():
    x = _series(40, seed=1)
    for smoothing in (Smoothing(), Smoothing(min_dwell=3, hysteresis=0.1)):
        for aggregate in ("mean", "last"):
            tc = TimingClassifier(ConstantVelocityForecaster().fit([x]), MeanScorer(), smoothing,
                                  aggregate)  # fmt: skip
            stream = [tc.step(row) for row in x]
            tc.reset()
            batch = tc.run(x)
            assert [d.action for d in stream] == list(batch.labels)
            assert np.allclose(np.stack([d.scores for d in stream]), batch.scores, atol=1e-6)


def test_smoother_waits_for_dwell_and_margin():
    s = np.array([[0.1, 0.1, 0.8]] * 2 + [[0.5, 0.1, 0.4]] * 2 + [[0.8, 0.1, 0.1]] * 3)
    assert list(smooth(s)) == [2, 2, 0, 0, 0, 0, 0]
    assert list(smooth(s, Smoothing(min_dwell=3))) == [2, 2, 2, 2, 0, 0, 0]
    # a margin of 0.2: frames where listen leads by only 0.1 do not count
    assert list(smooth(s, Smoothing(min_dwell=2, hysteresis=0.2))) == [2, 2, 2, 2, 2, 0, 0]
    sm = Smoother(Smoothing(min_dwell=2))
    assert [sm.update(r) for r in s[:3]] == [2, 2, 2]


def test_bad_frames_and_options_are_refused():
    tc = TimingClassifier(ZeroVelocityForecaster().fit([_series()]), MeanScorer())
    with pytest.raises(SchemaError, match=f"must have {N_FEATURES} features, got 12"):
        tc.step(np.zeros(12))
    with pytest.raises(ConfigError, match="min_dwell must be at least 1"):
        Smoothing(min_dwell=0)
    with pytest.raises(ConfigError, match="aggregate must be 'mean' or 'last'"):
        TimingClassifier(ZeroVelocityForecaster(), MeanScorer(), aggregate="max")
    assert LABELS == ("listen", "speak", "wait")


def test_a_saved_timing_model_loads_as_a_policy_that_steps_like_the_classifier(
    tmp_path, interactions
):
    from sayhi.models import ActionScorer, ModelBundle, make_action_classifier, save_bundle
    from sayhi.timing import Policy, load_policy

    train = [i for i in interactions if i.meta["split"] == "train"]
    X = np.concatenate([i.features for i in train])
    y = np.concatenate([i.labels for i in train])
    action = make_action_classifier("rf", "all", n_estimators=5).fit(X, y)
    forecaster = ZeroVelocityForecaster().fit([i.features for i in train])
    save_bundle(ModelBundle(forecaster, action, "rf", "all"), tmp_path / "m")

    policy = load_policy(tmp_path / "m", Smoothing(min_dwell=3))
    assert isinstance(policy, Policy)
    x = interactions[0].features
    reference = TimingClassifier(forecaster, ActionScorer(action), Smoothing(min_dwell=3))
    assert [policy.step(r).action for r in x] == [reference.step(r).action for r in x]


def test_load_policy_names_the_folder_and_the_kinds_it_can_load(tmp_path):
    import json

    from sayhi.errors import ModelError
    from sayhi.timing import load_policy, policy_kinds

    with pytest.raises(ModelError, match="no manifest.json"):
        load_policy(tmp_path)
    (tmp_path / "manifest.json").write_text(json.dumps({"kind": "sayhi.other"}))
    with pytest.raises(ModelError, match=r"'sayhi.other' model, which is not a policy"):
        load_policy(tmp_path)
    assert "sayhi.timing-model" in policy_kinds()
