"""Every policy kind on every simulator variant of a suite (``sayhi benchmark --suite``).

Each kind (the paper's pipeline, sayhi's policy, the shortcut baselines)
is a classifier giving class scores per frame plus a commit rule, and every
kind gets **the same** commit-rule tuning (:func:`tune_and_fit`: grouped
folds of its training interactions, the same grid and objective); the
held-out TEST seeds of a variant are only ever scored. Per variant:

- ``shift``: the kinds trained on the *default* variant's training set;
- ``in_domain`` (with ``train_each``): the kinds trained on the variant's own.

Every figure gets a 95 % bootstrap interval (:func:`compare`) and every kind
a trade-off curve (:func:`tradeoff_curve`). Results are JSON-ready and the
same on every run: seeded, and BLAS / OpenMP / torch held to one thread.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

from sayhi.evaluate._calibration import calibration
from sayhi.evaluate._compare import compare
from sayhi.evaluate._hazard import HazardOptions, at_risk, collision_cost_s
from sayhi.evaluate._options import PolicyOptions
from sayhi.evaluate._threads import single_threaded
from sayhi.evaluate._tradeoff import THRESHOLDS, tradeoff_curve
from sayhi.models import TrainOptions, WindowOptions
from sayhi.schema import LABELS
from sayhi.timing import CommitRule, commit_actions

__all__ = ["KINDS", "SuiteOptions", "QUICK_SUITE", "PaperScores", "ScoredPolicy", "train_kinds", "score_variant",
           "run_suite", "variant_data", "check_kinds", "calibration_rows"]  # fmt: skip

_NAMES = np.asarray(LABELS, dtype=object)
PAPER, OURS, HAZARD = "paper pipeline", "sayhi policy", "hazard policy"
KINDS = (PAPER, OURS, HAZARD, "shortcut: mouth cue", "shortcut: distance",
         "shortcut: distance + time")  # fmt: skip


@dataclass(frozen=True)
class SuiteOptions:
    """What ``sayhi benchmark --suite`` runs.

    ``n_train`` / ``n_per_test_seed`` / ``n_test_seeds``: None takes the
    variant's own (201 training interactions; 3 test seeds x 60).
    ``paper``: the paper's pipeline at the demo's preset (BlockRNN 12
    epochs, every 2nd frame for the SVC, no grid search).
    """

    suite: str = "v1"
    variants: tuple[str, ...] | None = None
    kinds: tuple[str, ...] = KINDS
    train_each: bool = False
    policy: PolicyOptions = field(default_factory=PolicyOptions)
    paper: TrainOptions = TrainOptions(epochs=12, frame_step=2)
    hazard: HazardOptions = field(default_factory=HazardOptions)
    n_train: int | None = None
    n_per_test_seed: int | None = None
    n_test_seeds: int | None = None
    thresholds: tuple[float, ...] = THRESHOLDS
    n_boot: int = 1000
    quick: bool = False


#: ``--quick``: tiny (a test and CI run it in well under a minute).
QUICK_SUITE = SuiteOptions(
    policy=PolicyOptions(window=WindowOptions(n_components=6, max_iter=8, max_bins=16), folds=2,
                         min_close_s=(0.0, 1.0), evidence_frames=(10,),
                         threshold=(0.6, 0.8), max_wait_s=(None, 4.0), speak_lead_s=(0.0,),
                         listen_delay_s=(0.0,)),
    paper=TrainOptions(epochs=1, frame_step=6, max_samples_per_ts=20),
    n_train=14, n_per_test_seed=8, n_test_seeds=1, thresholds=(0.0, 0.25, 0.5, 0.75, 1.0),
    n_boot=50, quick=True,
)  # fmt: skip


@dataclass
class ScoredPolicy:
    """A fitted classifier (``scores(features) -> (N, 3)``) and its tuned commit rule."""

    model: object
    rule: CommitRule
    training: dict

    def actions(self, scores: np.ndarray, rule: CommitRule | None = None) -> np.ndarray:
        return _NAMES[commit_actions(scores, rule or self.rule)]


def check_kinds(kinds) -> tuple[str, ...]:
    """``kinds`` as a tuple, in :data:`KINDS` order; ConfigError naming the known ones otherwise."""
    from sayhi.errors import ConfigError

    unknown = [k for k in kinds if k not in KINDS]
    if unknown or not kinds:
        raise ConfigError(f"--kinds: unknown policy kind {unknown[0]!r}; known: "
                          f"{', '.join(repr(k) for k in KINDS)}" if unknown else
                          "--kinds: give at least one policy kind")  # fmt: skip
    return tuple(k for k in KINDS if k in set(kinds))


def variant_data(v, options: SuiteOptions) -> tuple[list, dict]:
    """A variant's training interactions (the train split of its training dataset)
    and its held-out TEST datasets ``{"seed s": interactions}``."""
    from sayhi.simulate import simulate, variant_options

    n_train = options.n_train or v.n_train
    n_test = max(1, n_train // 9)
    train = [i for i in simulate(variant_options(v, v.train_seeds[0], n_train, n_test))
             if i.meta["split"] == "train"]  # fmt: skip
    n = options.n_per_test_seed or v.n_per_test_seed
    seeds = v.test_seeds[: options.n_test_seeds or len(v.test_seeds)]
    test = {f"seed {s}": list(simulate(variant_options(v, s, n))) for s in seeds}
    return train, test


class PaperScores:
    """The paper's timing classifier's unsmoothed scores (forecast, then classify)."""

    def __init__(self, timing):
        self.timing = timing

    @classmethod
    def of(cls, forecaster, action_model) -> PaperScores:
        from sayhi.models import ActionScorer
        from sayhi.timing import TimingClassifier

        return cls(TimingClassifier(forecaster, ActionScorer(action_model)))

    def scores(self, features: np.ndarray) -> np.ndarray:
        return self.timing.raw_scores(features)[0]


def _training_data(interactions: Sequence):
    from sayhi.models import TrainingData

    series = [i.features for i in interactions]
    groups = np.concatenate([[i.interaction_id] * len(i) for i in interactions])
    y = np.concatenate([i.labels for i in interactions])
    return TrainingData(None, series, np.concatenate(series), y, groups)


def _paper_fit(train: Sequence, opts: TrainOptions, progress) -> Callable:
    """``fit(interactions)`` of the paper's pipeline, by `sayhi train`'s stages.

    The BlockRNN forecasts poses and never sees a label: it is trained once
    on all training interactions; the action classifier, which learns the
    labels, is refitted on each fold's interactions.
    """
    from sayhi.models import train_action, train_forecaster

    progress(f"paper pipeline: BlockRNN on {len(train)} interactions ({opts.epochs} epochs)")
    forecaster, _ = train_forecaster(_training_data(train), opts)
    return lambda inters: PaperScores.of(
        forecaster, train_action(_training_data(inters), opts)[0].model
    )


def _fit_of(kind: str, train: Sequence, options: SuiteOptions, progress) -> Callable:
    from sayhi.evaluate._baselines import SHORTCUTS, ShortcutScorer
    from sayhi.evaluate._hazard import HazardScorer
    from sayhi.models import fit_window_classifier

    if kind == HAZARD:
        return lambda inters: HazardScorer(options.hazard).fit(inters)
    if kind == OURS:
        return lambda inters: fit_window_classifier(inters, options.policy.window)
    if kind == PAPER:
        return _paper_fit(train, options.paper, progress)
    if kind in SHORTCUTS:
        return lambda inters: ShortcutScorer(kind).fit(inters)
    raise ValueError(f"unknown policy kind {kind!r}")


def train_kinds(train: Sequence, options: SuiteOptions,
                progress: Callable[[str], None] = print) -> dict[str, ScoredPolicy]:  # fmt: skip
    """Every kind of ``options.kinds`` trained and its commit rule tuned on ``train`` only."""
    from sayhi.evaluate._policy_training import tune_and_fit

    out = {}
    for kind in options.kinds:
        progress(f"training {kind} on {len(train)} interactions")
        fit = _fit_of(kind, train, options, progress)
        model, rule, record = tune_and_fit(train, fit, options.policy, lambda m: None)
        record.pop("seconds", None)  # the results are the same on every run; times are not
        record["commit_rule"] = asdict(rule)
        if kind == HAZARD:  # the price of a collision the tuned threshold stands for
            cost = collision_cost_s(rule.threshold, options.hazard)
            record["collision_cost_s"] = None if cost == float("inf") else round(cost, 3)
        out[kind] = ScoredPolicy(model, rule, record)
    return out


def score_variant(policies: dict[str, ScoredPolicy], test: dict[str, list],
                  options: SuiteOptions) -> dict:  # fmt: skip
    """Figures with intervals (each kind with its tuned rule, and its argmax alone)
    and a trade-off curve per kind, over the TEST datasets."""
    scores = {k: {d: [p.model.scores(i.features) for i in inters] for d, inters in test.items()}
              for k, p in policies.items()}  # fmt: skip

    def tuned(k):
        return lambda d, inters: {i.interaction_id: policies[k].actions(s)
                                  for i, s in zip(inters, scores[k][d], strict=True)}  # fmt: skip

    def argmax(k):
        return lambda d, inters: {i.interaction_id: _NAMES[np.argmax(s, axis=1)]
                                  for i, s in zip(inters, scores[k][d], strict=True)}  # fmt: skip

    rules = {}
    for k in policies:
        rules[k], rules[f"{k}, no commit rule"] = tuned(k), argmax(k)
    reference = OURS if OURS in policies else next(iter(policies))
    every = [i for inters in test.values() for i in inters]
    curves = {k: tradeoff_curve(every, [s for d in test for s in scores[k][d]], p.rule,
                                options.thresholds) for k, p in policies.items()}  # fmt: skip
    out = {"comparison": compare(test, rules, reference, options.n_boot), "curves": curves}
    out["calibration"] = {k: _calibration(p.model, test, options.n_boot) for k, p in policies.items()
                          if hasattr(p.model, "open_probability")}  # fmt: skip
    return out


def _calibration(model, test: dict[str, list], n_boot: int) -> dict:
    """Brier score and reliability of ``model.open_probability`` on the TEST frames at risk."""
    return calibration({d: [(model.open_probability(i.features)[at_risk(i)], i.opener == "user")
                            for i in inters if i.opener != "unknown"]
                        for d, inters in test.items()}, n_boot)  # fmt: skip


def _variant_job(v, options: SuiteOptions, shift: dict | None, progress=lambda m: None) -> dict:
    """Train (where asked) and score one variant: its JSON record and the trained kinds."""
    with single_threaded():
        train, test = variant_data(v, options)
        own = train_kinds(train, options, progress) if shift is None or options.train_each else None
        out = {"knobs": {"behaviour": v.behaviour, "user_opens_share": v.user_opens_share},
               "description": v.description, "test_datasets": {d: len(i) for d, i in test.items()},
               "n_train": len(train)}  # fmt: skip
        if own is not None:
            out["in_domain"] = score_variant(own, test, options)
            out["training"] = {k: p.training for k, p in own.items()}
        if shift is not None:
            out["shift"] = score_variant(shift, test, options)
    return {"record": out, "policies": own}


def run_suite(options: SuiteOptions, progress: Callable[[str], None] = print,
              scheduler: str | None = None, given: dict | None = None) -> dict:  # fmt: skip
    """Run the suite; ``given``: already trained ScoredPolicy objects to score instead of
    training on the default variant (``sayhi benchmark --suite`` with model folders)."""
    from sayhi.simulate import SUITES, sources_json, suite_fingerprint, variant

    names = options.variants or tuple(SUITES[options.suite])
    variants = [variant(n, options.suite) for n in names]
    head = {"suite": options.suite, "fingerprint": suite_fingerprint(options.suite),
            "simulated": True, "quick": options.quick, "train_each": options.train_each,
            "kinds": list(options.kinds), "thresholds": list(options.thresholds),
            "sources": sources_json()}  # fmt: skip
    runner = _run_dask if scheduler else _run_here
    records = runner(variant("default", options.suite), variants, options, progress, given,
                     scheduler)  # fmt: skip
    return {**head, "variants": {v.name: records[v.name] for v in variants}}


class _Eta:
    """Progress lines with the elapsed time and an estimate of the time left."""

    def __init__(self, total: int, progress):
        self.total, self.done, self.progress, self.t0 = total, 0, progress, time.perf_counter()

    def finished(self, what: str) -> None:
        self.done += 1
        spent = time.perf_counter() - self.t0
        left = spent / self.done * (self.total - self.done)
        self.progress(f"[{self.done}/{self.total}] {what} done; {spent:.0f} s so far, about "
                      f"{left:.0f} s left")  # fmt: skip


def _given_plus_shortcuts(default, options: SuiteOptions, given: dict, progress) -> dict:
    """Model folders to score, with the shortcut kinds of ``options`` trained on the
    default variant's training set (they train in seconds)."""
    from dataclasses import replace

    from sayhi.evaluate._baselines import SHORTCUTS

    shortcuts = tuple(k for k in options.kinds if k in SHORTCUTS)
    if not shortcuts:
        return dict(given)
    with single_threaded():
        train, _ = variant_data(default, options)
        return {**given, **train_kinds(train, replace(options, kinds=shortcuts), progress)}


def _run_here(default, variants, options, progress, given, scheduler=None) -> dict:
    eta = _Eta(len(variants) + (given is None and default not in variants), progress)
    records = {}
    if given is None:
        job = _variant_job(default, options, None, progress)
        shift, records["default"] = job["policies"], job["record"]
        records["default"]["shift"] = records["default"]["in_domain"]
        eta.finished("training on the default variant")
    else:
        shift = _given_plus_shortcuts(default, options, given, progress)
    for v in variants:
        if v.name in records:
            continue
        progress(f"variant {v.name}")
        records[v.name] = _variant_job(v, options, shift, progress)["record"]
        eta.finished(f"variant {v.name}")
    return records


def _run_dask(default, variants, options, progress, given, scheduler) -> dict:
    from sayhi.errors import ConfigError

    try:
        from distributed import Client, as_completed
    except ImportError as exc:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'sayhi[dask]'") from exc
    try:
        client = Client(scheduler, timeout=30)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(
            f"could not connect to the Dask scheduler at {scheduler!r} ({exc})"
        ) from exc
    eta = _Eta(len(variants) + (given is None and default not in variants), progress)
    records = {}
    with client:
        if given is None:
            job = client.submit(_variant_job, default, options, None, pure=False).result()
            shift, records["default"] = job["policies"], job["record"]
            records["default"]["shift"] = records["default"]["in_domain"]
            eta.finished("training on the default variant")
        else:
            shift = _given_plus_shortcuts(default, options, given, progress)
        futures = {client.submit(_variant_job, v, options, shift, pure=False): v.name
                   for v in variants if v.name not in records}  # fmt: skip
        for fut in as_completed(futures):
            records[futures[fut]] = fut.result()["record"]
            eta.finished(f"variant {futures[fut]}")
    return records


#: Figures of the suite table (rates in %, times in s).
SUITE_FIGURES = ("collision_rate", "ready_rate", "greeted_2s_rate", "median_delay_s", "macro_f1")


def suite_rows(result: dict) -> tuple[list[str], list[list[str]]]:
    """Columns and rows of the suite table: per variant and kind (tuned commit rule),
    shift and in-domain where present, each figure with its 95 % interval."""
    from sayhi.evaluate._compare import _fmt

    cols = ["variant", "trained on", "policy",
            *[f.replace("_rate", "").replace("_s", " (s)").replace("_", " ") for f in SUITE_FIGURES]]  # fmt: skip
    rows = []
    for name, rec in result["variants"].items():
        for part, label in (("in_domain", "own"), ("shift", "default")):
            if part not in rec or (part == "shift" and name == "default"):
                continue
            for kind, figs in rec[part]["comparison"]["rules"].items():
                if kind.endswith("no commit rule"):
                    continue
                rows.append([name, label, kind, *[_fmt(figs[f], f) for f in SUITE_FIGURES]])
    return cols, rows


def calibration_rows(result: dict) -> tuple[list[str], list[list[str]]]:
    """Columns and rows of the calibration table: per variant and kind with a probability
    that the visitor will open, its Brier score [95 % interval], the constant's, the skill."""
    cols = ["variant", "trained on", "policy", "frames at risk", "Brier", "constant's Brier",
            "skill"]  # fmt: skip
    rows = []
    for name, rec in result["variants"].items():
        for part, label in (("in_domain", "own"), ("shift", "default")):
            if part not in rec or (part == "shift" and name == "default"):
                continue
            for kind, cal in rec[part].get("calibration", {}).items():
                b = cal["brier"]
                rows.append([name, label, kind, str(cal["n_frames"]),
                             "–" if b is None else f"{b['value']:.3f} [{b['low']:.3f}, {b['high']:.3f}]",
                             "–" if b is None else f"{cal['constant_brier']:.3f}",
                             "–" if cal["skill"] is None else f"{cal['skill']:.2f}"])  # fmt: skip
    return cols, rows
