"""The command line as a user meets it: one-line errors, exit codes, the quick demo."""

import json

import pandas as pd
import pytest

from sayhi.cli import main
from sayhi.data import DatasetInfo, write_dataset


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    return err


def test_missing_dataset_is_one_line_and_exit_2(tmp_path, capsys):
    assert main(["dataset", "stats", str(tmp_path / "nope")]) == 2
    err = _err(capsys)
    assert err.count("\n") == 0 and "does not exist" in err and "sayhi simulate" in err


def test_broken_dataset_lists_its_problems(tmp_path, capsys, interactions):
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    t = pd.read_parquet(root / "interactions" / "int-003.parquet")
    t.loc[0, "label"] = "hello"
    t.to_parquet(root / "interactions" / "int-003.parquet")
    assert main(["dataset", "check", str(root)]) == 2
    assert "int-003.parquet': unknown label(s) ['hello']" in _err(capsys)


def test_dataset_stats_prints_table_i(tmp_path, capsys, interactions):
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    assert main(["dataset", "stats", str(root)]) == 0
    out = capsys.readouterr().out
    assert "Table I" in out and "interactions" in out and "23775 / 2900" in out


def test_simulate_refuses_to_overwrite(tmp_path, capsys):
    (tmp_path / "d").mkdir()
    assert main(["simulate", "--out", str(tmp_path / "d"), "--n", "4", "--n-test", "2"]) == 2
    assert "already exists" in _err(capsys)


def test_quick_demo_writes_report_model_and_consistent_json(tmp_path, capsys):
    assert main(["demo", "--quick", "--out", str(tmp_path / "demo")]) == 0
    out = capsys.readouterr().out
    for title in (
        "Table I",
        "Table II",
        "Table III",
        "Table IV",
        "Table V",
        "Event metrics",
        "Policies side by side, test split",
        "Policies side by side, held-out seeds",
    ):
        assert title in out
    assert "SIMULATED" in out
    report = tmp_path / "demo" / "report"
    md = (report / "report.md").read_text()
    assert "simulated data" in md and "figures/confusion.png" in md
    for png in ("confusion", "forecast_rmse", "timelines", "smoothing"):
        assert (report / "figures" / f"{png}.png").stat().st_size > 5000
    res = json.loads((report / "results.json").read_text())
    held = res["comparison"]["held-out seeds"]
    from sayhi.simulate import variant

    test_seeds = variant("default").test_seeds  # the suite's TEST seeds, never the dev seeds 1-3
    assert held["datasets"] == {f"seed {s}": 12 for s in test_seeds}
    assert set(test_seeds).isdisjoint(variant("default").dev_seeds)
    assert "Headline (SIMULATED; seed 7101" in out and "sayhi policy: collisions" in out
    for rule in (
        "paper pipeline",
        "sayhi policy",
        "shortcut: distance",
        "shortcut: distance + time",
        "Furhat rule (< 1 m)",
    ):
        iv = held["rules"][rule]["macro_f1"]
        assert iv["low"] <= iv["value"] <= iv["high"]
    policy = json.loads((tmp_path / "demo" / "policy" / "manifest.json").read_text())
    assert policy["kind"] == "sayhi.window-policy" and policy["training"]["folds"] == 2
    cm = res["table_iv"]["confusion_pred_by_true"]
    n_test = res["table_i"]["counts"]["instances"]["test"]
    assert sum(map(sum, cm)) == n_test  # one decision per test frame
    assert res["table_iv"]["accuracy"] == pytest.approx(sum(cm[i][i] for i in range(3)) / n_test)
    # the saved model evaluates to the same Table IV under the paper's protocol
    assert main(["evaluate", str(tmp_path / "demo" / "model"),
                 str(next((tmp_path / "demo").glob("dataset-*"))), "--protocol", "paper",
                 "--out", str(tmp_path / "ev.json")]) == 0  # fmt: skip
    ev = json.loads((tmp_path / "ev.json").read_text())
    assert ev["now"]["confusion_pred_by_true"] == cm


def test_model_of_another_schema_is_refused(tmp_path, capsys, interactions):
    model = tmp_path / "m"
    model.mkdir()
    (model / "manifest.json").write_text(json.dumps({
        "kind": "sayhi.timing-model", "format_version": 1, "schema_id": "mediapipe-1682-xyz",
        "labels": ["listen", "speak", "wait"]}))  # fmt: skip
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    assert main(["evaluate", str(model), str(root)]) == 2
    err = _err(capsys)
    assert "trained on feature schema 'mediapipe-1682-xyz'" in err and "retrain" in err


@pytest.fixture(scope="module")
def small_sim(tmp_path_factory):
    root = tmp_path_factory.mktemp("sim") / "ds"
    assert main(["simulate", "--out", str(root), "--n", "12", "--n-test", "4", "--seed", "4"]) == 0
    return root


def test_train_checks_options_before_training(small_sim, tmp_path, capsys):
    assert main(["train", str(small_sim), "--out", str(tmp_path / "m"), "--groups", "bogus"]) == 2
    err = _err(capsys)
    assert "unknown feature group 'bogus'" in err and "training forecaster" not in err
    assert main(["train", str(small_sim), "--out", str(tmp_path / "m"), "--epochs", "0"]) == 2
    assert "epochs must be at least 1, got 0" in _err(capsys)
    assert main(["train", str(small_sim), "--out", str(tmp_path / "m"), "--policy", "magic"]) == 2
    assert "--policy must be paper or window" in _err(capsys)
    assert not (tmp_path / "m").exists()


def test_train_takes_the_forecaster_options_into_the_model(small_sim, tmp_path, capsys):
    out = tmp_path / "m"
    assert main(["train", str(small_sim), "--out", str(out), "--forecast-loss", "l1"]) == 2
    assert "unknown forecast loss 'l1'; use plain or masked" in _err(capsys)
    assert main(["train", str(small_sim), "--out", str(out), "--epochs", "1", "--frame-step",
                 "3", "--forecast-loss", "masked", "--forecast-target", "deltas"]) == 0  # fmt: skip
    done = capsys.readouterr()  # progress on stderr, the result on stdout
    assert "training forecaster blockrnn" in done.err and "training" not in done.out
    assert "model written to" in done.out
    params = json.loads((out / "forecaster" / "manifest.json").read_text())["params"]
    assert params["masked_loss"] is True and params["deltas"] is True


def test_window_policy_trains_evaluates_and_benchmarks(small_sim, tmp_path, capsys):
    pol = tmp_path / "pol"
    assert main(["train", str(small_sim), "--out", str(pol), "--policy", "window",
                 "--max-iter", "10", "--folds", "2"]) == 0  # fmt: skip
    assert json.loads((pol / "manifest.json").read_text())["kind"] == "sayhi.window-policy"
    assert main(["evaluate", str(pol), str(small_sim), "--n-boot", "50",
                 "--out", str(tmp_path / "ev.json")]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "bootstrap" in out and "Furhat" in out
    ev = json.loads((tmp_path / "ev.json").read_text())
    n_test = sum(map(sum, ev["now"]["confusion_pred_by_true"]))
    assert n_test == sum(len(pd.read_parquet(p)) for p in (small_sim / "interactions").glob("*")
                         if p.stem in set(pd.read_csv(small_sim / "manifest.csv").query(
                             "split == 'test'").interaction_id))  # fmt: skip
    figs = ev["comparison"]["rules"]["pol (as deployed)"]
    assert figs["macro_f1"]["low"] <= figs["macro_f1"]["value"] <= figs["macro_f1"]["high"]
    assert main(["benchmark", str(pol), "--seed", "7", "--seed", "8", "--n", "4",
                 "--train", str(small_sim), "--n-boot", "20", "--out", str(tmp_path / "b.json")]) == 0  # fmt: skip
    res = json.loads((tmp_path / "b.json").read_text())
    assert res["datasets"] == {"seed 7": 4, "seed 8": 4}
    assert "shortcut: distance + time" in res["rules"] and "Δ" not in res["reference"]


def test_evaluate_refuses_a_folder_that_is_no_policy(small_sim, tmp_path, capsys):
    (tmp_path / "m").mkdir()
    (tmp_path / "m" / "manifest.json").write_text(json.dumps({"kind": "sayhi.forecaster"}))
    assert main(["evaluate", str(tmp_path / "m"), str(small_sim)]) == 2
    assert "which is not a policy" in _err(capsys)


def test_benchmark_kfold_over_a_dataset(small_sim, tmp_path, capsys):
    assert main(["benchmark", "--dataset", str(small_sim), "--folds", "2", "--n-boot", "20",
                 "--max-iter", "8",
                 "--out", str(tmp_path / "k.json")]) == 0  # fmt: skip
    res = json.loads((tmp_path / "k.json").read_text())
    assert res["datasets"] == {"fold 1": 6, "fold 2": 6} and res["reference"] == "sayhi policy"
    assert "shortcut: distance" in res["rules"]
    assert main(["benchmark"]) == 2
    assert "give model folders" in _err(capsys)
