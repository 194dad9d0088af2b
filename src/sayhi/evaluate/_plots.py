"""Plots of the report (matplotlib, no display needed)."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from sayhi.evaluate._metrics import PAPER_TABLE_III, PAPER_TABLE_IV  # noqa: E402
from sayhi.schema import FPS, LABELS  # noqa: E402

_COLOURS = {"listen": "tab:blue", "speak": "tab:orange", "wait": "tab:gray"}
SIM = " (simulated data)"


def _cm(ax, cm, title):
    cm = np.asarray(cm)
    norm = cm / np.maximum(cm.sum(axis=0, keepdims=True), 1)
    ax.imshow(norm, cmap="Blues", vmin=0, vmax=1)
    for i in range(3):
        for j in range(3):
            ax.text(j, i, f"{cm[i, j]}\n{100 * norm[i, j]:.0f}%", ha="center", va="center",
                    color="white" if norm[i, j] > 0.6 else "black", fontsize=9)  # fmt: skip
    ax.set_xticks(range(3), [f"true {x}" for x in LABELS])
    ax.set_yticks(range(3), [f"pred {x}" for x in LABELS])
    ax.set_title(title, fontsize=10)


def confusion_plot(fig_data: dict, path: Path, sim: bool) -> None:
    fig, axes = plt.subplots(2, 2, figsize=(10, 9))
    tag = SIM if sim else ""
    _cm(
        axes[0, 0], fig_data["table_iii"]["confusion_pred_by_true"], "action classifier, ours" + tag
    )
    _cm(axes[0, 1], PAPER_TABLE_III, "action classifier, paper (Table III)")
    _cm(axes[1, 0], fig_data["table_iv"]["confusion_pred_by_true"], "timing classifier, ours" + tag)
    _cm(axes[1, 1], PAPER_TABLE_IV, "timing classifier, paper (Table IV)")
    fig.suptitle("Confusion matrices (columns normalised to recall)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def rmse_plot(fig_data: dict, path: Path, sim: bool) -> None:
    fig, ax = plt.subplots(figsize=(6.5, 4))
    for name, f in fig_data["forecast"].items():
        steps = np.arange(1, len(f["rmse_per_step"]) + 1)
        ax.plot(steps / FPS, f["rmse_per_step"], marker="o", label=f"{name} (all {f['rmse']:.4f})")
    ax.axhline(0.0426, color="k", ls=":", label="paper BlockRNN overall 0.0426")
    ax.set_xlabel("forecast horizon (s)")
    ax.set_ylabel("RMSE (normalised units)")
    ax.set_title("Forecast error per horizon step" + (SIM if sim else ""))
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def timeline_plot(timelines: list, path: Path, sim: bool) -> None:
    fig, axes = plt.subplots(len(timelines), 1, figsize=(10, 2.3 * len(timelines)), squeeze=False)
    for ax, tl in zip(axes[:, 0], timelines, strict=True):
        n = len(tl["labels"])
        t = np.arange(n) / FPS
        scores = np.asarray(tl["scores"])
        for k, lab in enumerate(LABELS):
            ax.plot(t, scores[:, k], color=_COLOURS[lab], lw=1.2, label=f"score {lab}")
        for row, key, name in ((1.12, "labels", "true"), (1.04, "actions", "decision")):
            vals = tl[key]
            for i in range(n):
                ax.add_patch(plt.Rectangle((t[i], row), 1 / FPS, 0.06, color=_COLOURS[vals[i]],
                                           clip_on=False, lw=0))  # fmt: skip
            ax.text(-0.01 * t[-1] - 0.1, row, name, ha="right", fontsize=7, va="bottom")
        if tl["utterance_frame"] is not None:
            ax.axvline(tl["utterance_frame"] / FPS, color="red", ls="--", lw=1)
            what = " user's first utterance" if tl["opener"] == "user" else " robot's greeting"
            ax.text(tl["utterance_frame"] / FPS, 0.5, what, color="red", fontsize=8)
        ax.set_ylim(0, 1.2)
        ax.set_xlim(0, t[-1] + 0.1)
        ax.set_ylabel("score")
        ax.set_title(f"{tl['interaction_id']} ({tl['opener']} opens)", fontsize=9, loc="right")
    axes[0, 0].legend(fontsize=7, loc="center left")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle("Timing classifier on test interactions: true label, decision, class scores"
                 + (SIM if sim else ""), fontsize=10)  # fmt: skip
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def smoothing_plot(sweep: list, path: Path, sim: bool) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    hyst = sorted({r["hysteresis"] for r in sweep})
    for h in hyst:
        rows = [r for r in sweep if r["hysteresis"] == h]
        d = [r["min_dwell"] for r in rows]
        axes[0].plot(d, [r["macro_f1"] for r in rows], marker="o", label=f"hysteresis {h}")
        axes[1].plot(
            d, [r["collision_rate"] or 0 for r in rows], marker="o", label=f"hysteresis {h}"
        )
    axes[0].set_ylabel("macro F1")
    axes[1].set_ylabel("collision rate (user-opened)")
    for ax in axes:
        ax.set_xlabel("minimum dwell (frames)")
        ax.legend(fontsize=8)
    fig.suptitle("Decision smoothing" + (SIM if sim else ""))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def all_plots(fig_data: dict, timelines: list, folder: Path) -> dict[str, str]:
    sim = fig_data["dataset"]["simulated"]
    out = {"confusion": "confusion.png", "forecast_rmse": "forecast_rmse.png",
           "smoothing": "smoothing.png"}  # fmt: skip
    confusion_plot(fig_data, folder / out["confusion"], sim)
    rmse_plot(fig_data, folder / out["forecast_rmse"], sim)
    smoothing_plot(fig_data["smoothing"], folder / out["smoothing"], sim)
    if timelines:
        out["timelines"] = "timelines.png"
        timeline_plot(timelines, folder / out["timelines"], sim)
    return out


def _delay_x(point: dict, never: float) -> float:
    d = point["median_delay_s"]
    return never if d == "never" else min(float(d), never)


def suite_curves_plot(result: dict, path: Path, never_s: float = 12.0) -> None:
    """Each policy's trade-off curve (collisions against median delay, one point per
    commit threshold) per variant; "never" (most greetings missed) at the right edge."""
    names = list(result["variants"])
    cols = 3
    rows = (len(names) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.4 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        rec = result["variants"][name]
        part = rec.get("in_domain") or rec["shift"]
        for kind, curve in part["curves"].items():
            xs = [_delay_x(p, never_s) for p in curve]
            ys = [100 * (p["collision_rate"] or 0.0) for p in curve]
            ax.plot(xs, ys, marker=".", label=kind)
        ax.set_title(f"{name} ({'own' if 'in_domain' in rec else 'default'} training)",
                     fontsize=9)  # fmt: skip
        ax.set_xlim(-0.5, never_s + 0.5)
        ax.set_xlabel(f"median robot-opened delay, s ({never_s:.0f} = never)", fontsize=8)
        ax.set_ylabel("collisions, %", fontsize=8)
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"Suite {result['suite']}: trade-off per commit threshold" + SIM, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def suite_reliability_plot(result: dict, path: Path) -> None:
    """Reliability of each probability that the visitor will open (the kinds that give one),
    per variant: mean forecast against the observed share of openers, per bin, with the
    Brier score in the legend; the diagonal is perfect calibration."""
    names = [n for n, rec in result["variants"].items()
             if (rec.get("in_domain") or rec["shift"]).get("calibration")]  # fmt: skip
    cols = max(1, min(3, len(names)))
    rows = max(1, (len(names) + cols - 1) // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.6 * cols, 3.4 * rows), squeeze=False)
    for ax, name in zip(axes.flat, names, strict=False):
        rec = result["variants"][name]
        part = rec.get("in_domain") or rec["shift"]
        ax.plot([0, 1], [0, 1], color="0.7", lw=1)
        for kind, cal in part["calibration"].items():
            bins = cal["reliability"]
            b = cal["brier"]
            label = kind if b is None else f"{kind} (Brier {b['value']:.3f})"
            ax.plot([x["mean_forecast"] for x in bins], [x["observed"] for x in bins], marker="o",
                    label=label)  # fmt: skip
        ax.set_title(f"{name} ({'own' if 'in_domain' in rec else 'default'} training)", fontsize=9)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_xlabel("P(visitor opens), frames at risk", fontsize=8)
        ax.set_ylabel("share who opened", fontsize=8)
        ax.legend(fontsize=7, loc="upper left")
    for ax in list(axes.flat)[len(names) :]:
        ax.axis("off")
    fig.suptitle(f"Suite {result['suite']}: calibration" + SIM, fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
