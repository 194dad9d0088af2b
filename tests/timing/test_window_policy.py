"""sayhi's window policy: trees as arrays, streaming = batch, model folder, commit rule."""

import json

import numpy as np
import pytest

from sayhi.errors import ConfigError, ModelError
from sayhi.evaluate import PolicyOptions, train_policy
from sayhi.models import TreeEnsemble, WindowOptions, file_hashes, fit_window_classifier
from sayhi.schema import LABELS
from sayhi.simulate import SimulationOptions, simulate
from sayhi.timing import (
    CommitRule,
    WindowPolicy,
    commit_actions,
    load_policy,
    save_window_policy,
)

SMALL = WindowOptions(n_components=6, max_iter=8, frame_step=4, pca_frames=500)


@pytest.fixture(scope="module")
def sim():
    return list(simulate(SimulationOptions(n_interactions=10, n_test=3, seed=3)))


@pytest.fixture(scope="module")
def model(sim):
    return fit_window_classifier([i for i in sim if i.meta["split"] == "train"], SMALL)


def test_exported_trees_give_sklearns_probabilities():
    from sklearn.ensemble import HistGradientBoostingClassifier

    rng = np.random.default_rng(0)
    X = rng.normal(size=(600, 7))
    y = np.array(LABELS)[(X[:, 0] > 0).astype(int) + (X[:, 1] > 0.5)]
    gb = HistGradientBoostingClassifier(max_iter=20, max_depth=4).fit(X, y)
    trees = TreeEnsemble.from_sklearn(gb)
    Xt = rng.normal(size=(50, 7))
    assert np.allclose(trees.predict_proba(Xt), gb.predict_proba(Xt), atol=1e-9)
    again = TreeEnsemble.from_arrays(trees.arrays(), trees.depth)
    assert np.allclose(again.predict_proba(Xt), gb.predict_proba(Xt), atol=1e-9)


def test_exported_trees_send_missing_values_where_sklearn_does():
    from sklearn.ensemble import HistGradientBoostingClassifier

    rng = np.random.default_rng(1)
    X = rng.normal(size=(600, 5))
    y = np.array(LABELS)[(X[:, 0] > 0).astype(int) + (X[:, 1] > 0.5)]
    X[rng.random(X.shape) < 0.15] = np.nan
    gb = HistGradientBoostingClassifier(max_iter=15, max_depth=4).fit(X, y)
    Xt = rng.normal(size=(80, 5))
    Xt[rng.random(Xt.shape) < 0.3] = np.nan
    trees = TreeEnsemble.from_sklearn(gb)
    assert np.allclose(trees.predict_proba(Xt), gb.predict_proba(Xt), atol=1e-9)
    one_by_one = np.concatenate([trees.predict_proba(row[None]) for row in Xt])
    assert np.array_equal(one_by_one, trees.predict_proba(Xt))


def test_streaming_steps_equal_the_batch_run(sim, model):
    policy = WindowPolicy(model, CommitRule(min_close_s=0.5, evidence_frames=5, threshold=0.55,
                                            max_wait_s=3.0))  # fmt: skip
    for inter in sim[:3]:
        run = policy.run(inter.features)
        policy.reset()
        steps = [policy.step(row) for row in inter.features]
        assert [d.action for d in steps] == list(run.labels)
        assert np.allclose(np.stack([d.scores for d in steps]), run.scores, atol=1e-6)


def test_commit_rule_greets_once_and_never_takes_it_back():
    scores = np.tile([0.1, 0.1, 0.8], (40, 1))  # far
    scores[10:] = [0.45, 0.45, 0.1]  # close, undecided
    scores[25:30] = [0.1, 0.8, 0.1]  # speak evidence
    scores[30:] = [0.8, 0.1, 0.1]  # would listen again
    acts = np.asarray(LABELS)[commit_actions(scores, CommitRule(1.0, 3, 0.6, None))]
    assert set(acts[:11]) == {"wait"} and set(acts[12:25]) == {"listen"}
    first = list(acts).index("speak")
    assert 25 <= first <= 27 and set(acts[first:]) == {"speak"}
    # without evidence, max_wait_s greets 2 s after the visitor came close
    flat = scores.copy()
    flat[25:30] = [0.45, 0.45, 0.1]
    acts = np.asarray(LABELS)[commit_actions(flat, CommitRule(1.0, 3, 0.6, 2.0))]
    assert list(acts).index("speak") in (31, 32, 33)


def test_policy_folder_round_trips_through_load_policy(tmp_path, sim, model):
    policy = WindowPolicy(model, CommitRule(0.5, 10, 0.6, 4.0))
    folder = save_window_policy(policy, tmp_path / "pol", {"note": "test"})
    manifest = json.loads((folder / "manifest.json").read_text())
    assert (
        manifest["kind"] == "sayhi.window-policy" and manifest["commit_rule"]["max_wait_s"] == 4.0
    )
    assert sorted(p.name for p in folder.iterdir()) == ["manifest.json", "window.safetensors"]
    loaded = load_policy(folder)
    x = sim[0].features
    assert np.array_equal(loaded.run(x).actions, policy.run(x).actions)
    assert loaded.step(x[0]).action in LABELS


def test_damaged_policy_folders_are_refused(tmp_path, model):
    folder = save_window_policy(WindowPolicy(model), tmp_path / "pol")
    (folder / "window.safetensors").write_bytes(b"not safetensors")
    with pytest.raises(ModelError, match="differs from the file the model was saved with"):
        load_policy(folder)
    m = json.loads((folder / "manifest.json").read_text())
    m["files"] = file_hashes(folder)  # as if the manifest had been made for the damaged file
    (folder / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ModelError, match="could not be read"):
        load_policy(folder)
    folder = save_window_policy(WindowPolicy(model), tmp_path / "pol2")
    m = json.loads((folder / "manifest.json").read_text())
    m["commit_rule"]["threshold"] = 7
    (folder / "manifest.json").write_text(json.dumps(m))
    with pytest.raises(ModelError, match="commit rule"):
        load_policy(folder)


def test_commit_rule_is_tuned_on_training_folds_only(sim):
    train = [i for i in sim if i.meta["split"] == "train"]
    opts = PolicyOptions(window=SMALL, folds=2, min_close_s=(0.5,), evidence_frames=(5,),
                         threshold=(0.5, 0.7), max_wait_s=(None,))  # fmt: skip
    policy, record = train_policy(train, opts, progress=lambda m: None)
    assert record["n_interactions"] == len(train) and record["commit_rule_tuning"]["n_rules"] == 2
    assert policy.rule.threshold in (0.5, 0.7)


@pytest.mark.parametrize("opts, message", [
    (PolicyOptions(folds=1), "folds must be at least 2"),
    (PolicyOptions(window=WindowOptions(max_iter=0)), "max_iter must be at least 1"),
    (PolicyOptions(threshold=()), "grid is empty"),
])  # fmt: skip
def test_bad_policy_options_fail_before_training(opts, message):
    with pytest.raises(ConfigError, match=message):
        train_policy([], opts, progress=lambda m: None)


def _close_then(lean_scores, n_far=10, n=120):
    """Scores: far for n_far frames, then close with the given (listen, speak, wait) row."""
    scores = np.tile([0.1, 0.1, 0.8], (n, 1))
    scores[n_far:] = lean_scores
    return scores


@pytest.mark.parametrize("row, expected_s", [
    ([0.45, 0.45, 0.1], 4.0),  # no lean: the fixed deadline
    ([0.9, 0.0, 0.1], 4.0 + 3.0),  # full listen lean: pushed back by listen_delay_s
    ([0.6, 0.2, 0.2], 4.0 + 1.5),  # listen lean 1/2
    ([0.2, 0.6, 0.2], 4.0 - 1.0),  # speak lean 1/2: brought forward by speak_lead_s
])  # fmt: skip
def test_deadline_moves_with_the_evidence_frame_by_frame(row, expected_s):
    rule = CommitRule(min_close_s=0.0, evidence_frames=5, threshold=1.0, max_wait_s=4.0,
                      speak_lead_s=2.0, listen_delay_s=3.0)  # fmt: skip
    acts = np.asarray(LABELS)[commit_actions(_close_then(row), rule)]
    close = 11  # the 3-frame wait mean falls below 0.5 at frame 11
    first = list(acts).index("speak")
    assert first == close + round(expected_s * 10)
    assert set(acts[close:first]) == {"listen"} and set(acts[first:]) == {"speak"}


def test_deadline_never_comes_before_min_close_s():
    rule = CommitRule(min_close_s=3.0, evidence_frames=5, threshold=1.0, max_wait_s=4.0,
                      speak_lead_s=4.0)  # fmt: skip
    acts = np.asarray(LABELS)[commit_actions(_close_then([0.2, 0.6, 0.2]), rule)]
    assert list(acts).index("speak") == 11 + 30  # 4 - 4 x 0.5 = 2 s, but not before 3 s


def test_streaming_deadline_rule_equals_the_batch_run(sim, model):
    policy = WindowPolicy(model, CommitRule(0.0, 10, 0.9, 2.0, speak_lead_s=1.0,
                                            listen_delay_s=4.0))  # fmt: skip
    for inter in sim[:4]:
        run = policy.run(inter.features)
        policy.reset()
        assert [policy.step(row).action for row in inter.features] == list(run.labels)


def test_folders_without_the_deadline_shifts_still_load(tmp_path, model):
    folder = save_window_policy(WindowPolicy(model, CommitRule(3.0, 20, 0.8, None)), tmp_path / "p")
    m = json.loads((folder / "manifest.json").read_text())
    for key in ("speak_lead_s", "listen_delay_s"):
        del m["commit_rule"][key]  # as written before these existed
    (folder / "manifest.json").write_text(json.dumps(m))
    rule = load_policy(folder).rule
    assert (rule.speak_lead_s, rule.listen_delay_s, rule.min_close_s) == (0.0, 0.0, 3.0)


def test_negative_deadline_shifts_are_refused():
    with pytest.raises(ConfigError, match="listen_delay_s"):
        CommitRule(0.0, 5, 0.9, 2.0, listen_delay_s=-1.0)
