import numpy as np
import pytest
from sklearn.svm import SVC

from sayhi.errors import ConfigError, ModelError
from sayhi.models import (
    ActionScorer,
    SearchOptions,
    load_action_classifier,
    make_action_classifier,
    save_action_classifier,
    search_action_classifier,
)
from sayhi.models._fast_svc import CompiledSVC
from sayhi.schema import N_FEATURES


def _data(n=240, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.random((n, N_FEATURES), dtype=np.float32)
    y = np.array(["listen", "speak", "wait"], dtype=object)[(X[:, 200] * 2.99).astype(int)]
    groups = np.repeat(np.arange(n // 10), 10)
    return X, y, groups


def test_compiled_svc_gives_sklearns_decisions_and_predictions():
    X, y, _ = _data()
    svc = SVC(C=1.0, gamma="scale", class_weight="balanced").fit(X[:, 132:1536], y)
    fast = CompiledSVC(svc)
    Xt = _data(seed=1)[0][:, 132:1536]
    svc.decision_function_shape = "ovo"
    assert np.allclose(fast.decision_ovo(Xt), svc.decision_function(Xt), atol=1e-4)
    assert (fast.predict(Xt) == svc.predict(Xt)).all()


def test_grouped_search_keeps_interactions_out_of_their_validation_fold():
    X, y, groups = _data()
    res = search_action_classifier("rf", "face", X, y, groups,
                                   SearchOptions(grid={"n_estimators": [5, 10]}, folds=4))  # fmt: skip
    assert res.best_params["n_estimators"] in (5, 10)
    assert res.cv_scores["folds"] == 4 and len(res.cv_scores["mean_accuracy"]) == 2
    scores = ActionScorer(res.model)(X[:3])
    assert scores.shape == (3, 3) and np.allclose(scores.sum(axis=1), 1)


def test_feature_group_selects_the_columns_the_classifier_reads():
    X, y, g = _data()
    model = make_action_classifier("svc", "face").fit(X, y)
    assert model[-1].n_features_in_ == 1404
    shuffled = X.copy()
    shuffled[:, :132] = 0.0  # pose columns are not read by a face model
    assert (model.predict(shuffled) == model.predict(X)).all()


def test_skops_round_trip_and_untrusted_files(tmp_path):
    X, y, _ = _data()
    model = make_action_classifier("svc").fit(X, y)
    save_action_classifier(model, tmp_path / "a.skops")
    back = load_action_classifier(tmp_path / "a.skops")
    assert (back.predict(X) == model.predict(X)).all()
    (tmp_path / "bad.skops").write_bytes(b"garbage")
    with pytest.raises(ModelError, match="not a readable skops file"):
        load_action_classifier(tmp_path / "bad.skops")
    with pytest.raises(ConfigError, match="unknown action classifier 'knn'"):
        make_action_classifier("knn")
