"""Tuning the commit rule: the objective follows issue 8's targets; only training folds are used."""

from types import SimpleNamespace

import numpy as np
import pytest

from sayhi.evaluate import PolicyOptions, rule_figures, train_policy, tune_commit_rule
from sayhi.models import WindowOptions
from sayhi.simulate import SimulationOptions, simulate
from sayhi.timing import CommitRule

FAR, UNSURE, LISTENISH = [0.1, 0.1, 0.8], [0.45, 0.45, 0.1], [0.7, 0.2, 0.1]


def _inter(k, opener, close_s, visit_s, row):
    """10 far frames, then close; a user speaks after close_s, a waiting visitor leaves."""
    n = 10 + round(visit_s * 10)
    labels = np.array(["wait"] * 10 + ["listen" if opener == "user" else "speak"] * (n - 10),
                      dtype=object)  # fmt: skip
    scores = np.tile(FAR, (n, 1))
    scores[10:] = row
    utt = 10 + round(close_s * 10) if opener == "user" else None
    return SimpleNamespace(interaction_id=f"i{k}", opener=opener, labels=labels,
                           utterance_frame=utt), scores  # fmt: skip


def test_figures_count_collisions_ready_missed_and_delay():
    pairs = [_inter(0, "user", 3.0, 3.5, UNSURE), _inter(1, "user", 6.0, 6.5, UNSURE),
             _inter(2, "robot", 0, 8.0, UNSURE), _inter(3, "robot", 0, 3.0, UNSURE)]  # fmt: skip
    inters, scores = zip(*pairs, strict=True)
    fig = rule_figures(inters, scores, CommitRule(0.0, 5, 1.0, 4.0))
    # greets 4 s after close (seen at frame 11, labelled at 10): over the user
    # who speaks at 6 s, and the robot opener who stays 8 s; the one who
    # leaves after 3 s is missed.
    assert (fig.collision, fig.ready, fig.missed, fig.median_delay_s) == (0.5, 0.5, 0.5, 4.1)


def test_the_tuner_prefers_rules_safe_for_openers():
    # users who open show listen evidence; waiting visitors are unsure. A
    # listen-delayed deadline greets waiting visitors and not users.
    pairs = [_inter(k, "user", 3.0 + k % 3, 8.0, LISTENISH) for k in range(10)]
    pairs += [_inter(10 + k, "robot", 0, 9.0, UNSURE) for k in range(10)]
    inters, scores = zip(*pairs, strict=True)
    opts = PolicyOptions(min_close_s=(0.0,), evidence_frames=(5,), threshold=(1.0,),
                         max_wait_s=(1.5, 3.0), speak_lead_s=(0.0,),
                         listen_delay_s=(0.0, 8.0), max_delay_s=2.0)  # fmt: skip
    rule, record = tune_commit_rule(inters, scores, opts)
    # only (1.5 s, +8 s x 0.56 listen lean) greets waiting visitors within 2 s
    # and users (who speak 3-5 s after close) never
    assert (rule.max_wait_s, rule.listen_delay_s) == (1.5, 8.0)
    assert record["chosen_by"] == "targets met" and record["collision"] == 0.0


@pytest.mark.parametrize("field", ["max_collision", "max_missed"])
def test_bad_tuning_targets_are_refused(field):
    from sayhi.errors import ConfigError

    with pytest.raises(ConfigError, match=field):
        train_policy([], PolicyOptions(**{field: 1.5}), progress=lambda m: None)


def test_tuning_scores_each_interaction_with_a_model_that_did_not_see_it(monkeypatch):
    import sayhi.evaluate._policy_training as pt

    sim = list(simulate(SimulationOptions(n_interactions=12, n_test=4, seed=5)))
    train = [i for i in sim if i.meta["split"] == "train"]
    test_ids = {i.interaction_id for i in sim if i.meta["split"] == "test"}
    fits, scored = [], []
    real_fit, real_tune = pt.fit_window_classifier, pt.tune_commit_rule

    def fit(inters, options):
        ids = {i.interaction_id for i in inters}
        fits.append(ids)
        model = real_fit(inters, options)
        scores = model.scores

        def scores_checked(features):
            # which interaction: the one whose features these are
            (who,) = [i.interaction_id for i in train if i.features is features]
            scored.append((who, ids))
            return scores(features)

        model.scores = scores_checked
        return model

    def tune(inters, scores, options):
        assert {i.interaction_id for i in inters} == {i.interaction_id for i in train}
        return real_tune(inters, scores, options)

    monkeypatch.setattr(pt, "fit_window_classifier", fit)
    monkeypatch.setattr(pt, "tune_commit_rule", tune)
    small = WindowOptions(n_components=4, max_iter=4, frame_step=4, pca_frames=300)
    opts = PolicyOptions(window=small, folds=2, min_close_s=(0.0,), evidence_frames=(5,),
                         threshold=(1.0,), max_wait_s=(2.0,), speak_lead_s=(0.0,),
                         listen_delay_s=(0.0,))  # fmt: skip
    pt.train_policy(train, opts, progress=lambda m: None)
    assert len(fits) == 3 and all(not (ids & test_ids) for ids in fits)
    assert sorted(w for w, _ in scored) == sorted(i.interaction_id for i in train)
    assert all(who not in ids for who, ids in scored)
