"""The paper's experiment, end to end: train every model, evaluate as deployed.

:func:`run_experiment` takes an opened dataset and a :class:`Preset` and
returns an :class:`ExperimentResult` holding every figure of the paper's
Tables I–V beside ours, the forecast errors of the BlockRNN and its
baselines, the baselines without learning, the event-level metrics and a
smoothing sweep. It computes; :mod:`sayhi.evaluate.report` writes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from sayhi.data import Dataset, class_distribution
from sayhi.evaluate._baselines import furhat_rule, median_wait_s, wait_then_speak
from sayhi.evaluate._compare import compare, standard_rules
from sayhi.evaluate._events import interaction_events, summarise_events
from sayhi.evaluate._metrics import confusion, report_from_confusion
from sayhi.evaluate._policy_training import PolicyOptions, train_policy
from sayhi.evaluate._threads import single_threaded
from sayhi.models import (
    ActionScorer,
    ModelBundle,
    SearchOptions,
    TrainingData,
    TrainOptions,
    WindowOptions,
    forecast_errors,
    train_action,
    train_forecaster,
    training_record,
)
from sayhi.models.action import PAPER_GRIDS
from sayhi.schema import LABELS
from sayhi.timing import Smoothing, TimingClassifier, smooth

__all__ = [
    "Preset",
    "PRESETS",
    "ExperimentResult",
    "run_experiment",
    "evaluate_runs",
    "evaluate_actions",
    "compare_policies",
]


@dataclass(frozen=True)
class Preset:
    """How much of the paper's training to do.

    The paper: BlockRNN 200 epochs, GridSearchCV with 10 folds for both
    classifiers, all training frames. ``demo`` and ``quick`` do less, and the
    report says exactly what.
    """

    name: str
    n_interactions: int = 201
    n_test: int = 22
    epochs: int = 200
    max_samples_per_ts: int | None = None
    frame_step: int = 1  # action classifiers train on every k-th frame
    grid: bool = True  # grid search (PAPER_GRIDS) or the paper's best point
    folds: int = 10
    rf_trees: int = 100
    smoothing_dwell: tuple[int, ...] = (1, 2, 3, 5, 8)
    smoothing_hysteresis: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3)
    #: sayhi's policy, and the held-out simulated datasets (seeds x interactions).
    policy: PolicyOptions = field(default_factory=PolicyOptions)
    #: The frozen suite's TEST seeds of its default variant: no choice was ever made on them
    #: (the development seeds 1-3 were looked at while policy and simulator were tuned).
    holdout_seeds: tuple[int, ...] = field(default_factory=lambda: _suite_test_seeds())
    holdout_n: int = 60
    n_boot: int = 1000

    def deviations(self) -> list[str]:
        """What this preset does differently from the paper (for the report)."""
        out = []
        if self.epochs != 200:
            out.append(f"BlockRNN trained for {self.epochs} epochs (paper: 200)")
        if self.max_samples_per_ts:
            out.append(f"BlockRNN sees at most {self.max_samples_per_ts} windows per "
                       "interaction and epoch (paper: all)")  # fmt: skip
        if self.frame_step != 1:
            nth = {2: "2nd", 3: "3rd"}.get(self.frame_step, f"{self.frame_step}th")
            out.append(f"action classifiers trained on every {nth} training "
                       "frame (paper: all; consecutive frames at 10 fps are near copies)")  # fmt: skip
        if not self.grid:
            out.append("no grid search: the classifiers use the paper's best hyper-parameters "
                       "directly (paper: GridSearchCV, 10 folds)")  # fmt: skip
        elif self.folds != 10:
            out.append(f"grid search with {self.folds} grouped folds (paper: 10)")
        if self.rf_trees != 100:
            out.append(f"random forest with {self.rf_trees} trees (paper: 100)")
        if self.n_interactions != 201:
            out.append(f"{self.n_interactions} simulated interactions (paper: 201)")
        return out


def _suite_test_seeds() -> tuple[int, ...]:
    from sayhi.simulate import SUITE_VERSION, variant

    return variant("default", SUITE_VERSION).test_seeds


PRESETS = {
    "quick": Preset("quick", n_interactions=40, n_test=8, epochs=2, max_samples_per_ts=None,
                    frame_step=3, grid=False, rf_trees=30,
                    smoothing_dwell=(1, 3), smoothing_hysteresis=(0.0, 0.2),
                    policy=PolicyOptions(window=WindowOptions(n_components=12, max_iter=30),
                                         folds=2, min_close_s=(0.5, 1.5), evidence_frames=(10,),
                                         threshold=(0.5, 0.6, 0.7), max_wait_s=(None, 4.0)),
                    holdout_n=12, n_boot=200),
    "demo": Preset("demo", epochs=12, max_samples_per_ts=None, frame_step=2, grid=False),
    "paper": Preset("paper"),
}  # fmt: skip


@dataclass
class ExperimentResult:
    """Everything the report shows; ``figures`` is JSON-ready."""

    preset: Preset
    simulated: bool
    figures: dict = field(default_factory=dict)
    timelines: list = field(default_factory=list)
    bundle: ModelBundle | None = None
    policy: object = None  # sayhi's WindowPolicy, once compare_policies has run
    policy_training: dict = field(default_factory=dict)


def _seconds(t0: float) -> float:
    return round(time.perf_counter() - t0, 2)


def evaluate_runs(runs: dict, test, smoothing: Smoothing = Smoothing()) -> dict:
    """Frame metrics (now and 5 frames ahead) and events for per-interaction scores."""
    names = np.asarray(LABELS, dtype=object)
    return evaluate_actions({i.interaction_id: names[smooth(runs[i.interaction_id], smoothing)]
                             for i in test}, test)  # fmt: skip


def evaluate_actions(actions: dict, test) -> dict:
    """Frame metrics (now and 5 frames ahead) and events for per-interaction actions (str)."""
    y_now, y_ahead, p_now, p_ahead, events = [], [], [], [], []
    for inter in test:
        acts = actions[inter.interaction_id]
        y_now.append(inter.labels)
        p_now.append(acts)
        y_ahead.append(inter.labels[5:])
        p_ahead.append(acts[:-5])
        if inter.opener != "unknown":
            events.append(interaction_events(inter.interaction_id, inter.opener, acts,
                                             inter.labels, inter.utterance_frame))  # fmt: skip
    now = report_from_confusion(confusion(np.concatenate(y_now), np.concatenate(p_now)))
    ahead = report_from_confusion(confusion(np.concatenate(y_ahead), np.concatenate(p_ahead)))
    return {"now": now, "ahead": ahead, "events": summarise_events(events)}


def run_experiment(
    ds: Dataset, preset: Preset, progress: Callable[[str], None] = print, seed: int = 0
) -> ExperimentResult:
    """Train and evaluate everything on ``ds`` (its train and test splits), on one thread
    (:func:`~sayhi.evaluate._threads.single_threaded`: the same figures on every run)."""
    with single_threaded():
        return _run_experiment(ds, preset, progress, seed)


def _run_experiment(ds: Dataset, preset: Preset, progress, seed: int) -> ExperimentResult:
    res = ExperimentResult(preset=preset, simulated=bool(ds.info.simulated))
    fig = res.figures
    fig["preset"] = {"name": preset.name, "deviations": preset.deviations()}
    fig["dataset"] = {"root": str(ds.root), "name": ds.info.name, "simulated": res.simulated}
    times = fig.setdefault("seconds", {})

    progress("loading the dataset")
    data = TrainingData.load(ds)
    train = list(ds.interactions("train"))
    test = list(ds.interactions("test"))
    fig["table_i"] = class_distribution(
        {"train": [i.labels for i in train], "test": [i.labels for i in test]}
    ).to_json()

    # ---- pose forecasters (the same stage as `sayhi train`) ----------------------
    opts = TrainOptions(epochs=preset.epochs, max_samples_per_ts=preset.max_samples_per_ts,
                        frame_step=preset.frame_step, seed=seed)  # fmt: skip
    forecasters = _forecasters(ds, data, opts, test, fig, progress)
    svc = _action_classifiers(res, data, opts, forecasters["blockrnn"], test, progress)
    paper_runs = _timing_classifier(fig, forecasters, svc, test, progress)
    _baselines(fig, train, test)
    _smoothing_sweep(fig, preset, paper_runs, test)
    fig["seconds"] = {k: round(v, 2) for k, v in times.items()}
    _timelines(res, paper_runs, test)
    return res


def _forecasters(ds: Dataset, data: TrainingData, opts: TrainOptions, test: list, fig: dict,
                 progress) -> dict:  # fmt: skip
    """Train the BlockRNN and its two baselines; score their forecasts on ``test``."""
    progress(f"training the BlockRNN forecaster ({opts.epochs} epochs)")
    blockrnn, fig["seconds"]["train_blockrnn"] = train_forecaster(data, opts)
    one = TrainingData(ds, data.series[:1], data.X[:1], data.y[:1], data.groups[:1])
    forecasters = {
        "blockrnn": blockrnn,
        "zero_velocity": train_forecaster(one, replace(opts, forecaster="zero"))[0],
        "constant_velocity": train_forecaster(one, replace(opts, forecaster="constant"))[0],
    }
    progress("scoring forecasts on the test interactions")
    fig["forecast"] = {
        name: forecast_errors(f, [i.features for i in test]).to_dict()
        for name, f in forecasters.items()
    }
    return forecasters


def _action_classifiers(res: ExperimentResult, data: TrainingData, opts: TrainOptions,
                        blockrnn, test: list, progress) -> ActionScorer:  # fmt: skip
    """Train and score the action classifiers (Tables II, III); keep the paper's
    model (SVC on all features) as ``res.bundle``; returns its scorer."""
    fig, times, preset = res.figures, res.figures["seconds"], res.preset
    Xt = np.concatenate([i.features for i in test])
    yt = np.concatenate([i.labels for i in test])
    scorers, table_ii = {}, {}
    # The paper's four (Table II) and, beyond it, the SVC with the distance proxy
    # the paper names as the next feature to try.
    for kind, groups in (("svc", "all"), ("svc", "face"), ("rf", "all"), ("rf", "face"),
                         ("svc", "all+distance")):  # fmt: skip
        grid = PAPER_GRIDS[kind] if preset.grid else None
        stage = replace(opts, action=kind, groups=groups,
                        search=SearchOptions(grid=grid, folds=preset.folds, n_jobs=-1))  # fmt: skip
        stage.check()
        progress(f"training action classifier {kind} on {groups} features "
                 f"({len(data.X[::preset.frame_step])} frames{', grid search' if grid else ''})")  # fmt: skip
        params = {} if kind != "rf" else {"n_jobs": -1} if grid else {
            "n_estimators": preset.rf_trees, "n_jobs": -1}  # fmt: skip
        result, times[f"train_{kind}_{groups}"] = train_action(data, stage, params)
        if kind == "rf":
            result.model[-1].set_params(n_jobs=1)  # live: one row at a time
        scorer = ActionScorer(result.model)
        scorers[(kind, groups)] = scorer
        t0 = time.perf_counter()
        pred = np.asarray(LABELS, dtype=object)[np.argmax(scorer(Xt), axis=1)]
        times[f"predict_{kind}_{groups}"] = _seconds(t0)
        rep = report_from_confusion(confusion(yt, pred))
        table_ii[f"{kind}/{groups}"] = {
            "accuracy": rep.accuracy, "macro_f1": rep.macro_f1,
            "best_params": result.best_params, "cv": result.cv_scores,
            "n_train_frames": int(len(data.X[:: preset.frame_step])),
            "n_columns": int(scorer.select.transform(Xt[:1]).shape[1]),
        }  # fmt: skip
        if (kind, groups) == ("svc", "all"):
            fig["table_iii"] = rep.to_json()
            record = training_record(
                data,
                stage,
                result,
                {"forecaster": times["train_blockrnn"], "action": times["train_svc_all"]},
            )
            record["preset"] = preset.name
            res.bundle = ModelBundle(blockrnn, result.model, kind, groups, record,
                                     parts=tuple(record["parts"]))  # fmt: skip
    fig["table_ii"] = table_ii
    return scorers[("svc", "all")]


def _timing_classifier(fig: dict, forecasters: dict, svc: ActionScorer, test: list,
                       progress) -> dict:  # fmt: skip
    """The timing classifier (Tables IV, V) with each forecaster, and without one;
    returns the paper's runs (BlockRNN) per interaction."""
    times = fig["seconds"]
    variants = {}
    for name, f in forecasters.items():
        progress(f"running the timing classifier (forecaster: {name}) over the test stream")
        tc = TimingClassifier(f, svc)
        t0 = time.perf_counter()
        variants[name] = {i.interaction_id: tc.raw_scores(i.features)[0] for i in test}
        times[f"timing_{name}"] = _seconds(t0)
    paper_runs = variants["blockrnn"]
    main = evaluate_runs(paper_runs, test)
    fig["table_iv"] = main["now"].to_json()
    fig["timing_ahead"] = main["ahead"].to_json()
    fig["events"] = {"timing classifier (paper protocol)": main["events"].to_json()}
    fig["timing_variants"] = {}
    variants["no forecast (classify each frame)"] = {
        i.interaction_id: svc(i.features) for i in test
    }
    for name, runs in variants.items():
        ev = evaluate_runs(runs, test)
        fig["timing_variants"][name] = {"now": ev["now"].to_json(), "ahead": ev["ahead"].to_json(),
                                        "events": ev["events"].to_json()}  # fmt: skip
    return paper_runs


def _baselines(fig: dict, train: list, test: list) -> None:
    """Baselines without learning: Furhat's rule and waiting the median wait."""
    yt = np.concatenate([i.labels for i in test])
    wait_s = median_wait_s([i.labels for i in train])
    baselines = {
        "Furhat rule (distance proxy < 1 m -> speak)": lambda i: furhat_rule(i.features, 1.0),
        f"wait {wait_s:.1f} s, then speak": lambda i: wait_then_speak(len(i), wait_s),
    }
    fig["baselines"] = {}
    for name, rule in baselines.items():
        acts = {i.interaction_id: rule(i) for i in test}
        rep = report_from_confusion(
            confusion(yt, np.concatenate([acts[i.interaction_id] for i in test]))
        )
        evs = summarise_events([interaction_events(i.interaction_id, i.opener,
                                                   acts[i.interaction_id], i.labels,
                                                   i.utterance_frame) for i in test])  # fmt: skip
        fig["baselines"][name] = {"now": rep.to_json()}
        fig["events"][name] = evs.to_json()


def _smoothing_sweep(fig: dict, preset: Preset, paper_runs: dict, test: list) -> None:
    """The smoothing sweep (cheap: scores are computed once) and its best on test."""
    sweep = []
    for dwell in preset.smoothing_dwell:
        for hyst in preset.smoothing_hysteresis:
            ev = evaluate_runs(paper_runs, test, Smoothing(dwell, hyst))
            sweep.append({"min_dwell": dwell, "hysteresis": hyst,
                          "accuracy": ev["now"].accuracy, "macro_f1": ev["now"].macro_f1,
                          **{k: v for k, v in ev["events"].to_json().items()
                             if k in ("ready_rate", "median_lead_s", "collision_rate",
                                      "premature_rate", "median_delay_s")}})  # fmt: skip
    fig["smoothing"] = sweep
    best = max(sweep, key=lambda r: (r["macro_f1"], -r["min_dwell"]))
    fig["events"][
        f"timing classifier, smoothed (dwell {best['min_dwell']}, hysteresis "
        f"{best['hysteresis']}; best of the sweep on test, optimistic)"
    ] = evaluate_runs(paper_runs, test, Smoothing(best["min_dwell"], best["hysteresis"]))[
        "events"
    ].to_json()


def _timelines(res: ExperimentResult, paper_runs: dict, test: list) -> None:
    """Timelines of a few test interactions: two the user opened, two the robot."""
    users = [i for i in test if i.opener == "user"][:2]
    robots = [i for i in test if i.opener == "robot"][:2]
    for inter in users + robots:
        sc = paper_runs[inter.interaction_id]
        res.timelines.append({
            "interaction_id": inter.interaction_id, "opener": inter.opener,
            "labels": list(inter.labels), "actions": list(np.asarray(LABELS)[np.argmax(sc, 1)]),
            "scores": sc.tolist(), "utterance_frame": inter.utterance_frame,
        })  # fmt: skip


PAPER_PIPELINE = "paper pipeline"
OURS = "sayhi policy"


def compare_policies(res: ExperimentResult, ds: Dataset, preset: Preset,
                     progress: Callable[[str], None] = print, seed: int = 0) -> None:  # fmt: skip
    """Train sayhi's policy on the train split; compare it with the paper's pipeline.

    Adds to ``res.figures["comparison"]``: every rule (both policies, the
    classifier without its commit rule, the Furhat rule, the shortcut
    baselines) on the test split and on freshly simulated held-out datasets
    (``preset.holdout_seeds`` x ``preset.holdout_n``), figures with 95 %
    bootstrap intervals, paired differences against the paper's pipeline.
    On one thread, as :func:`run_experiment`.
    """
    with single_threaded():
        _compare_policies(res, ds, preset, progress, seed)


def _compare_policies(res: ExperimentResult, ds: Dataset, preset: Preset, progress,
                      seed: int) -> None:  # fmt: skip
    from sayhi.simulate import SUITE_VERSION, simulate, variant, variant_options

    train = list(ds.interactions("train"))
    test = list(ds.interactions("test"))
    times = res.figures.setdefault("seconds", {})
    t0 = time.perf_counter()
    policy_opts = replace(preset.policy, window=replace(preset.policy.window, seed=seed))
    res.policy, res.policy_training = train_policy(train, policy_opts, progress)
    times["train_sayhi_policy"] = _seconds(t0)
    paper = TimingClassifier(res.bundle.forecaster, ActionScorer(res.bundle.action))
    rules = standard_rules({PAPER_PIPELINE: paper, OURS: res.policy}, train)
    default = variant("default", SUITE_VERSION)  # the same datasets as the suite's TEST seeds
    held = {f"seed {s}": list(simulate(variant_options(default, s, preset.holdout_n)))
            for s in preset.holdout_seeds}  # fmt: skip
    out = res.figures.setdefault("comparison", {})
    t0 = time.perf_counter()
    progress(f"comparing on the {len(test)} test interactions")
    out["test split"] = compare({"test": test}, rules, PAPER_PIPELINE, preset.n_boot, seed)
    progress(f"comparing on {len(held)} held-out simulated datasets of {preset.holdout_n} "
             "interactions")  # fmt: skip
    out["held-out seeds"] = compare(held, rules, PAPER_PIPELINE, preset.n_boot, seed)
    times["compare_policies"] = _seconds(t0)
    res.figures["sayhi_policy"] = {"commit_rule": res.policy.rule.__dict__,
                                   "training": res.policy_training}  # fmt: skip
