"""The suite benchmark's machinery (``sayhi benchmark --suite v1 --quick``): simulated data."""

import hashlib
import json
from dataclasses import replace

import numpy as np
import pytest

from sayhi.cli import main
from sayhi.evaluate import _policy_training
from sayhi.evaluate._baselines import ShortcutScorer, mouth_cue_columns
from sayhi.evaluate._suite import QUICK_SUITE, run_suite, variant_data
from sayhi.evaluate._tradeoff import tradeoff_curve
from sayhi.schema import BLENDSHAPE_SLICE, BLENDSHAPES
from sayhi.simulate import variant
from sayhi.timing import CommitRule

SHORT = ("shortcut: mouth cue", "shortcut: distance")


def _key(inter) -> str:
    return hashlib.sha256(inter.features.tobytes()).hexdigest()


def test_mouth_cue_columns_are_causal_and_read_the_jaw():
    x = np.zeros((60, BLENDSHAPE_SLICE.stop), dtype=np.float32)
    jaw = BLENDSHAPE_SLICE.start + BLENDSHAPES.index("jawOpen")
    x[40::2, jaw] = 0.2  # the jaw moves from frame 40 on
    cols = mouth_cue_columns(x)
    assert cols.shape == (60, 3)
    assert np.all(cols[:40, 2] == 0)
    assert cols[45, 2] == pytest.approx(6 * 0.2 / 30, rel=1e-5)  # 6 changes of 0.2 over 3 s
    np.testing.assert_array_equal(mouth_cue_columns(x[:45])[:, 2], cols[:45, 2])  # causal


def test_tradeoff_curves_are_monotone_in_the_threshold():
    train, test = variant_data(variant("default"), QUICK_SUITE)
    scorer = ShortcutScorer("shortcut: mouth cue").fit(train)
    inters = [i for d in test.values() for i in d]
    curve = tradeoff_curve(inters, [scorer.scores(i.features) for i in inters],
                           CommitRule(0.0, 10, 0.5, 6.0), [0.0, 0.3, 0.6, 0.9, 1.0])  # fmt: skip
    coll = [p["collision_rate"] for p in curve]
    delay = [np.inf if p["median_delay_s"] == "never" else p["median_delay_s"] for p in curve]
    assert coll == sorted(coll, reverse=True) and delay == sorted(delay)
    assert coll[0] > coll[-1]  # the threshold matters: not a flat curve


def test_tuning_sees_only_training_interactions_never_test_seeds(monkeypatch):
    tuned, scored = set(), set()
    real_tune = _policy_training.tune_commit_rule

    def spy(interactions, scores, options):
        tuned.update(_key(i) for i in interactions)
        return real_tune(interactions, scores, options)

    monkeypatch.setattr(_policy_training, "tune_commit_rule", spy)
    opts = replace(QUICK_SUITE, variants=("default",), kinds=(*SHORT, "sayhi policy",
                                                              "hazard policy"))  # fmt: skip
    result = run_suite(opts, progress=lambda m: None)
    train, test = variant_data(variant("default"), opts)
    scored = {_key(i) for d in test.values() for i in d}
    assert tuned == {_key(i) for i in train}  # every kind tuned on the training set
    assert scored and not tuned & scored
    rec = result["variants"]["default"]
    assert rec["test_datasets"] == {"seed 7101": 8}
    assert set(rec["in_domain"]["curves"]) == set(opts.kinds)
    # only the hazard policy gives a probability that the visitor will open
    assert set(rec["in_domain"]["calibration"]) == {"hazard policy"}


def _quick(tmp_path, name, *extra):
    out = tmp_path / f"{name}.json"
    assert main(["benchmark", "--suite", "v1", "--quick", "--only", "default", *extra,
                 "-o", str(out)]) == 0  # fmt: skip
    return out


def test_quick_suite_writes_json_figure_and_progress_and_repeats_exactly(tmp_path, capsys):
    a = _quick(tmp_path, "a")
    captured = capsys.readouterr()
    assert "left" in captured.err and "Where the simulator's behaviours come from" in captured.out
    res = json.loads(a.read_text())
    assert {"suite", "fingerprint", "sources", "variants", "kinds", "thresholds"} <= set(res)
    rec = res["variants"]["default"]
    assert set(rec["in_domain"]["curves"]) == set(res["kinds"]) == {
        "paper pipeline", "sayhi policy", "hazard policy", "shortcut: mouth cue",
        "shortcut: distance", "shortcut: distance + time"}  # fmt: skip
    cal = rec["in_domain"]["calibration"]["hazard policy"]
    assert cal["n_frames"] > 0 and 0 <= cal["brier"]["low"] <= cal["brier"]["value"] <= 1
    assert a.with_name("a-reliability.png").stat().st_size > 10_000
    rules = rec["in_domain"]["comparison"]["rules"]
    assert "paper pipeline, no commit rule" in rules and "collision_rate" in rules["sayhi policy"]
    for curve in rec["in_domain"]["curves"].values():
        assert [p["threshold"] for p in curve] == res["thresholds"]
    assert a.with_suffix(".png").stat().st_size > 10_000
    # the same figures on every run, the paper's pipeline included
    assert _quick(tmp_path, "b").read_text() == a.read_text()


@pytest.mark.parametrize(("args", "says"), [
    (["--suite", "v9"], "unknown suite 'v9'"),
    (["--suite", "v1", "--only", "nope"], "unknown variant 'nope'"),
    (["--quick"], "need --suite"),
    (["--kinds", "hazard policy"], "need --suite"),
    (["--suite", "v1", "--kinds", "nope"], "unknown policy kind 'nope'"),
])  # fmt: skip
def test_suite_refuses_bad_options_in_one_line(args, says, capsys):
    assert main(["benchmark", *args]) == 2
    err = capsys.readouterr().err
    assert says in err and "Traceback" not in err


def test_kinds_restricts_the_suite_to_the_kinds_given(tmp_path):
    out = _quick(tmp_path, "k", "--kinds", "shortcut: distance", "--kinds", "hazard policy")
    res = json.loads(out.read_text())
    assert res["kinds"] == ["hazard policy", "shortcut: distance"]  # in the suite's order
    part = res["variants"]["default"]["in_domain"]
    assert set(part["curves"]) == {"hazard policy", "shortcut: distance"}
    assert set(part["comparison"]["rules"]) == {
        "hazard policy", "hazard policy, no commit rule", "shortcut: distance",
        "shortcut: distance, no commit rule"}  # fmt: skip
    assert out.with_name("k-reliability.png").stat().st_size > 10_000
    # positive control: without the hazard policy no kind gives a probability, no plot
    bare = _quick(tmp_path, "s", "--kinds", "shortcut: distance")
    assert json.loads(bare.read_text())["variants"]["default"]["in_domain"]["calibration"] == {}
    assert not bare.with_name("s-reliability.png").exists()


def test_single_threaded_holds_blas_and_torch_to_one_thread_and_restores_them():
    import torch
    from threadpoolctl import threadpool_info

    from sayhi.evaluate._threads import single_threaded

    before = torch.get_num_threads()
    with single_threaded():
        assert torch.get_num_threads() == 1
        assert all(p["num_threads"] == 1 for p in threadpool_info())
    assert torch.get_num_threads() == before


@pytest.mark.slow
def test_variants_on_a_dask_scheduler_give_the_same_json_as_here():
    distributed = pytest.importorskip("distributed")
    opts = replace(QUICK_SUITE, variants=("default", "no-cue"), kinds=SHORT)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                                  dashboard_address=None) as cluster:  # fmt: skip
        lines = []
        there = run_suite(opts, lines.append, scheduler=cluster.scheduler_address)
    here = run_suite(opts, lambda m: None)
    assert json.dumps(there, sort_keys=True) == json.dumps(here, sort_keys=True)
    assert any("[2/2] variant no-cue done" in m and "left" in m for m in lines)
