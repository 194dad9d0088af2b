"""Does the BlockRNN earn its place? Its training options against the baselines.

    OMP_NUM_THREADS=1 nice -n 10 .venv/bin/python benchmarks/forecast_options.py \\
        DATASET [--holdout DATASET2 ...] [--epochs 12] [--frame-step 2] [--out results.json]

Trains one SVC action classifier (the paper's best point, every
``frame-step``-th train frame) and the BlockRNN for each combination of
``masked_loss`` (plain / masked) and ``deltas`` (rows / deltas), then prints,
on the test split of DATASET and on every interaction of each held-out
dataset:

1. forecast RMSE over every window (and over the detected target entries),
   and its ratio to repeating the last frame (zero velocity);
2. the timing classifier's frame accuracy and macro-F1 (default smoothing, as
   ``sayhi evaluate`` counts them) with each forecaster, beside classifying
   each frame directly (no forecast) and zero / constant velocity;
3. paired differences of accuracy and macro-F1 against classifying each
   frame and against the paper's BlockRNN (plain/rows), with 95 % bootstrap
   intervals over interactions.

Accuracy figures, not timings; on simulated data they are figures on
simulated data.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from sayhi.data import open_dataset
from sayhi.evaluate._bootstrap import paired_difference, score_rule
from sayhi.evaluate._experiment import evaluate_runs
from sayhi.models import (
    ActionScorer,
    BlockRNNForecaster,
    ConstantVelocityForecaster,
    TrainingData,
    TrainOptions,
    ZeroVelocityForecaster,
    forecast_errors,
    train_action,
)
from sayhi.schema import LABELS
from sayhi.timing import Smoothing, TimingClassifier, smooth

PAIRED_AGAINST = ("no forecast (classify each frame)", "blockrnn plain/rows")

COMBINATIONS = {
    f"blockrnn {loss}/{target}": dict(masked_loss=loss == "masked", deltas=target == "deltas")
    for loss in ("plain", "masked")
    for target in ("rows", "deltas")
}


def detected_rmse(forecaster, series: list[np.ndarray]) -> float:
    """RMSE over the target entries that are not 0 (the parts that were detected)."""
    L, T = forecaster.input_chunk_length, forecaster.output_chunk_length
    sq = n = 0.0
    for s in series:
        if len(s) < L + T:
            continue
        w = np.lib.stride_tricks.sliding_window_view(s, L + T, axis=0).transpose(0, 2, 1)
        target = w[:, L:]
        err = forecaster.predict(np.ascontiguousarray(w[:, :L])) - target
        mask = target != 0
        sq += float(np.square(err[mask], dtype=np.float64).sum())
        n += int(mask.sum())
    return float(np.sqrt(sq / max(n, 1)))


def score(name: str, forecaster, scorer, inters: list) -> dict:
    series = [i.features for i in inters]
    if forecaster is None:
        runs = {i.interaction_id: scorer(i.features) for i in inters}
        out = {}
    else:
        tc = TimingClassifier(forecaster, scorer)
        runs = {i.interaction_id: tc.raw_scores(i.features)[0] for i in inters}
        out = {"rmse": forecast_errors(forecaster, series).rmse,
               "rmse_detected": detected_rmse(forecaster, series)}  # fmt: skip
    ev = evaluate_runs(runs, inters)
    names = np.asarray(LABELS, dtype=object)
    out["records"] = score_rule(inters, {k: names[smooth(v, Smoothing())] for k, v in runs.items()})
    out |= {"accuracy": ev["now"].accuracy, "macro_f1": ev["now"].macro_f1,
            "ahead_accuracy": ev["ahead"].accuracy, "ahead_macro_f1": ev["ahead"].macro_f1}  # fmt: skip
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dataset")
    parser.add_argument("--holdout", nargs="*", default=[], help="held-out datasets (all splits)")
    parser.add_argument("--epochs", type=int, default=12)
    parser.add_argument("--frame-step", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--only", nargs="*", help="combinations to train (default: all four)")
    parser.add_argument("--out", help="write the figures as JSON here")
    args = parser.parse_args()

    ds = open_dataset(args.dataset)
    data = TrainingData.load(ds)
    sets = {"test": list(ds.interactions("test"))}
    for path in args.holdout:
        sets[path] = list(open_dataset(path).interactions(None))
    t0 = time.perf_counter()
    result, _ = train_action(data, TrainOptions(frame_step=args.frame_step, seed=args.seed))
    scorer = ActionScorer(result.model)
    print(f"SVC trained in {time.perf_counter() - t0:.0f} s", flush=True)
    forecasters = {"no forecast (classify each frame)": None,
                   "zero velocity": ZeroVelocityForecaster().fit(data.series[:1]),
                   "constant velocity": ConstantVelocityForecaster().fit(data.series[:1])}  # fmt: skip
    for name, params in COMBINATIONS.items():
        if args.only and name.split()[1] not in args.only:
            continue
        t0 = time.perf_counter()
        forecasters[name] = BlockRNNForecaster(n_epochs=args.epochs, random_state=args.seed,
                                               **params).fit(data.series)  # fmt: skip
        print(f"{name} trained in {time.perf_counter() - t0:.0f} s", flush=True)
    figures = {}
    for set_name, inters in sets.items():
        figures[set_name] = {
            name: score(name, f, scorer, inters) for name, f in forecasters.items()
        }
        _print(set_name, figures[set_name])
        _print_paired(figures[set_name])
    if args.out:
        with open(args.out, "w") as fh:
            json.dump({"args": vars(args), "simulated": bool(ds.info.simulated),
                       "figures": figures}, fh, indent=1,
                      default=lambda records: None)  # fmt: skip


def _print(set_name: str, rows: dict) -> None:
    base = rows["zero velocity"]
    print(
        f"\n{set_name}: forecaster                      RMSE  /zero  RMSE(det) /zero"
        "   acc  macroF1  acc+5  F1+5"
    )
    for name, r in rows.items():
        fc = (
            (
                f"{r['rmse']:.4f} {r['rmse'] / base['rmse']:5.3f}  {r['rmse_detected']:.4f}"
                f"  {r['rmse_detected'] / base['rmse_detected']:5.3f}"
            )
            if "rmse" in r
            else " " * 32
        )
        print(f"  {name:<36} {fc}  {r['accuracy']:.3f}  {r['macro_f1']:.3f}  "
              f"{r['ahead_accuracy']:.3f}  {r['ahead_macro_f1']:.3f}")  # fmt: skip


def _print_paired(rows: dict) -> None:
    for base in (b for b in PAIRED_AGAINST if b in rows):
        print(f"  minus {base}: accuracy, macro-F1 [95 % interval over interactions]")
        for name, r in rows.items():
            if name == base:
                continue
            d = paired_difference(r["records"], rows[base]["records"])
            a, f = d["accuracy"], d["macro_f1"]
            print(f"    {name:<36} {a.value:+.3f} [{a.low:+.3f}, {a.high:+.3f}]  "
                  f"{f.value:+.3f} [{f.low:+.3f}, {f.high:+.3f}]")  # fmt: skip


if __name__ == "__main__":
    main()
