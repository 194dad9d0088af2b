"""The commit rule's trade-off on training folds: collisions against missed greetings and delay.

Out-of-fold scores of the window classifier (the grouped folds that
``sayhi train --policy window`` tunes on) over a dataset's train split; every
rule of ``PolicyOptions``' grid is scored on them, and the rule the tuner
picks is marked, beside the rule of the earlier default grid. No test or
held-out interaction is used. SIMULATED data unless --dataset is your own.

    python benchmarks/policy_tradeoff.py --dataset sayhi-demo/dataset-201-seed0 \
        --out docs/images/policy_tradeoff.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sayhi.data import open_dataset  # noqa: E402
from sayhi.evaluate import (  # noqa: E402
    PolicyOptions,
    out_of_fold_scores,
    rule_figures,
    tune_commit_rule,
)
from sayhi.timing import CommitRule  # noqa: E402

#: The rule the earlier grid and objective chose on the demo dataset (sayhi 0.1, issue 8).
EARLIER = CommitRule(min_close_s=3.0, evidence_frames=20, threshold=0.8, max_wait_s=None)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--dataset", type=Path, required=True)
    ap.add_argument("--out", type=Path, default=Path("docs/images/policy_tradeoff.png"))
    args = ap.parse_args()
    ds = open_dataset(args.dataset)
    train = list(ds.interactions("train"))
    opts = PolicyOptions()
    oof = out_of_fold_scores(train, opts)
    rules = opts.rules()
    figs = [rule_figures(train, oof, r) for r in rules]
    chosen, record = tune_commit_rule(train, oof, opts)
    best, old = rule_figures(train, oof, chosen), rule_figures(train, oof, EARLIER)
    print(json.dumps({"chosen": chosen.__dict__, "tuning": record, "earlier": EARLIER.__dict__,
                      "earlier_figures": old.__dict__}, default=str, indent=1))  # fmt: skip
    col = np.array([f.collision for f in figs]) * 100
    safe = np.array([f.safe(opts) for f in figs])
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.4))
    for ax, key, label in ((axes[0], "missed", "robot openers never greeted (%)"),
                           (axes[1], "median_delay_s", "robot-opened median delay (s)")):  # fmt: skip
        y = np.array([getattr(f, key) for f in figs], dtype=float)
        y = np.where(np.isfinite(y), y, np.nan) * (100 if key == "missed" else 1)
        ax.scatter(col[~safe], y[~safe], s=8, c="lightgray", label="rules of the grid")
        ax.scatter(col[safe], y[safe], s=10, c="tab:blue",
                   label=f"safe for openers (ready ≥ {opts.min_ready:.0%})")  # fmt: skip
        scale = 100 if key == "missed" else 1
        for f, mark, name in ((best, "*", "chosen"), (old, "s", "earlier default")):
            ax.scatter(
                f.collision * 100,
                getattr(f, key) * scale,
                s=160 if mark == "*" else 70,
                marker=mark,
                c="tab:red" if mark == "*" else "k",
                label=name,
                zorder=3,
            )
        target = opts.max_missed * 100 if key == "missed" else opts.max_delay_s
        ax.axvline(opts.max_collision * 100, ls="--", c="tab:green")
        ax.axhline(target, ls="--", c="tab:green", label="tuning targets (docs/policy.md)")
        ax.set_xlabel("collisions: greeted before a user who opens (%)")
        ax.set_ylabel(label)
    axes[0].legend(fontsize=8, loc="upper right")
    fig.suptitle(f"Commit rules on out-of-fold scores, {len(train)} training interactions of "
                 f"{args.dataset.name} (simulated data)", fontsize=10)  # fmt: skip
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"written {args.out}")


if __name__ == "__main__":
    main()
