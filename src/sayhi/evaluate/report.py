"""The report of an experiment: tables, plots, and a JSON of every figure."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from sayhi._atomic import staged_folder
from sayhi.data import ClassDistribution
from sayhi.evaluate._compare import comparison_rows
from sayhi.evaluate._metrics import (
    PAPER_FORECAST_RMSE,
    PAPER_TABLE_II,
    PAPER_TABLE_III,
    PAPER_TABLE_IV,
    PAPER_TABLE_V,
)
from sayhi.evaluate.tables import SIMULATED_NOTE, Table, pct, table_i
from sayhi.schema import LABELS

__all__ = ["confusion_table", "experiment_tables", "metrics_rows", "write_report"]


def confusion_table(title: str, ours: list, paper: np.ndarray, note: str) -> Table:
    rows = []
    for i, lab in enumerate(LABELS):
        rows.append([f'pred "{lab}"'] + [f"{ours[i][j]} ({paper[i][j]})" for j in range(3)])
    cols = [""] + [f'true "{lab}"' for lab in LABELS]
    return Table(title, cols, rows, note + " Cells: ours (paper). Rows predicted, columns true.")


def metrics_rows(rep: dict, paper: dict | None) -> list[list[str]]:
    rows = []
    for avg in ("macro", "weighted"):
        cells = [f"{avg} average"]
        for m in ("precision", "recall", "f1"):
            v = pct(rep[f"{avg}_{m}"])
            cells.append(v + (f" ({pct(paper[f'{avg}_{m}'], 0)})" if paper else ""))
        rows.append(cells + [""])
    rows.append(["accuracy", "", "", "", pct(rep["accuracy"]) + (
        f" ({pct(paper['accuracy'])})" if paper else "")])  # fmt: skip
    return rows


def experiment_tables(fig: dict) -> list[Table]:
    """Every table of the report, in order."""
    sim = fig["dataset"]["simulated"]
    note = SIMULATED_NOTE if sim else ""
    return [
        *_paper_tables(fig, note),
        _forecast_table(fig, note),
        _variants_table(fig, note),
        _events_table(fig, note),
        _smoothing_table(fig, note),
        *_comparison_tables(fig, note),
    ]


def _paper_tables(fig: dict, note: str) -> list[Table]:
    """The paper's Tables I-V, and the timing classifier against the label 5 frames ahead."""
    sim = fig["dataset"]["simulated"]
    tables = []
    dist = fig["table_i"]
    import pandas as pd

    counts = pd.DataFrame(dist["counts"]).T
    tables.append(table_i(ClassDistribution(counts, dist["n_interactions"]), simulated=sim))

    rows = []
    for key, v in fig["table_ii"].items():
        kind, groups = key.split("/")
        rows.append([{"svc": "SVC", "rf": "random forest"}[kind], f"{groups} ({v['n_columns']})",
                     ", ".join(f"{k}={v2}" for k, v2 in v["best_params"].items()),
                     pct(v["accuracy"]), pct(PAPER_TABLE_II.get((kind, groups)))])  # fmt: skip
    tables.append(Table("Table II: action classifiers on the test frames",
                        ["model", "features (columns)", "hyper-parameters", "accuracy", "paper"],
                        rows, note + " Paper counts 1682 'all' and 1404 'face' columns; all+distance (4 distance-proxy columns) is beyond the paper."))  # fmt: skip
    t3 = fig["table_iii"]
    tables.append(confusion_table("Table III: action classifier (SVC, all features), test frames",
                            t3["confusion_pred_by_true"], PAPER_TABLE_III, note))  # fmt: skip
    t4 = fig["table_iv"]
    tables.append(confusion_table("Table IV: timing classifier (BlockRNN forecast + SVC), test stream",
                            t4["confusion_pred_by_true"], PAPER_TABLE_IV, note))  # fmt: skip
    tables.append(Table("Table V: timing classifier metrics (label at the decision frame)",
                        ["", "precision", "recall", "F1", "accuracy"],
                        metrics_rows(t4, PAPER_TABLE_V), note + " Cells: ours (paper)."))  # fmt: skip
    tables.append(Table("Timing classifier against the label 5 frames ahead (what the forecast aims at)",
                        ["", "precision", "recall", "F1", "accuracy"],
                        metrics_rows(fig["timing_ahead"], None), note))  # fmt: skip

    return tables


def _forecast_table(fig: dict, note: str) -> Table:
    """Forecast RMSE of each forecaster, overall and per step."""
    rows = []
    for name, f in fig["forecast"].items():
        rows.append([name, f"{f['rmse']:.4f}", *[f"{x:.4f}" for x in f["rmse_per_step"]]])
    rows.append(["paper (BlockRNN)", f"{PAPER_FORECAST_RMSE:.4f}", "", "", "", "", ""])
    return Table(
        "Forecast RMSE on the test interactions, overall and per step (0.1 s each)",
        ["forecaster", "RMSE", "+1", "+2", "+3", "+4", "+5"],
        rows,
        note,
    )


def _variants_table(fig: dict, note: str) -> Table:
    """The timing variants and the baselines without learning."""
    rows = []
    for name, v in fig["timing_variants"].items():
        rows.append([name, pct(v["now"]["accuracy"]), pct(v["now"]["macro_f1"]),
                     pct(v["ahead"]["accuracy"]), pct(v["events"]["ready_rate"]),
                     pct(v["events"]["collision_rate"])])  # fmt: skip
    for name, v in fig["baselines"].items():
        ev = fig["events"][name]
        rows.append([name, pct(v["now"]["accuracy"]), pct(v["now"]["macro_f1"]), "",
                     pct(ev["ready_rate"]), pct(ev["collision_rate"])])  # fmt: skip
    return Table(
        "Timing variants and baselines without learning (test stream)",
        ["decision rule", "accuracy", "macro F1", "accuracy +5", "ready", "collision"],
        rows,
        note,
    )


def _events_table(fig: dict, note: str) -> Table:
    """Event metrics per interaction for every decision rule."""
    rows = []
    for name, ev in fig["events"].items():
        rows.append([name, f"{ev['n_user']}/{ev['n_robot']}", pct(ev["ready_rate"]),
                     _s(ev["median_lead_s"]), pct(ev["collision_rate"]), pct(ev["greeted_rate"]),
                     pct(ev["premature_rate"]), _s(ev["median_delay_s"]),
                     _s(ev["median_greet_s"])])  # fmt: skip
    return Table(
        "Event metrics per interaction (what a visitor experiences)",
        [
            "decision rule",
            "user/robot",
            "ready",
            "lead",
            "collision",
            "greeted",
            "premature",
            "delay",
            "greeted at",
        ],
        rows,
        note + " The robot greets at its first 'speak' decision. ready: in listen at the user's"
        " first utterance; lead: median seconds in listen before it; collision: greeted before"
        " the user spoke; greeted/premature/delay: robot-opened interactions, delay from the"
        " first frame labelled speak (negative = premature); greeted at: median seconds from"
        " the start of the interaction to the greeting.",
    )


def _smoothing_table(fig: dict, note: str) -> Table:
    """The decision smoothing sweep."""
    rows = [[str(r["min_dwell"]), f"{r['hysteresis']:.1f}", pct(r["accuracy"]), pct(r["macro_f1"]),
             pct(r["ready_rate"]), pct(r["collision_rate"]), _s(r["median_delay_s"])]
            for r in fig["smoothing"]]  # fmt: skip
    return Table(
        "Decision smoothing sweep (min dwell frames × hysteresis)",
        ["dwell", "hysteresis", "accuracy", "macro F1", "ready", "collision", "median delay"],
        rows,
        note + " Sensitivity on the test set; not used to select a model.",
    )


def _comparison_tables(fig: dict, note: str) -> list[Table]:
    """The policies side by side, one table per place compared (test split, held-out sets)."""
    tables = []
    for where, cmp in fig.get("comparison", {}).items():
        cols, rows = comparison_rows(cmp)
        sets = ", ".join(f"{d} ({n})" for d, n in cmp["datasets"].items())
        tables.append(Table(f"Policies side by side, {where}: {sets} interactions", cols, rows,
                            note + " Value [95 % bootstrap interval over interactions]; rates in %,"
                            " times in s; over several datasets the mean of the per-dataset "
                            f"figures. Δ rows: minus {cmp['reference']}, paired (the same "
                            "resampled interactions). 'no commit rule': the classifier's argmax "
                            "per frame. Shortcuts: depth-5 trees on the distance proxy (and the "
                            "seconds since it first fell to 2.5 m)."))  # fmt: skip
    return tables


#: The figures of the demo's headline: what a visitor feels, missed greetings counted.
_HEADLINE = (("collision_rate", "collisions"), ("ready_rate", "clean ready"),
             ("greeted_2s_rate", "waiting visitors greeted within 2 s"),
             ("median_delay_s", "median greeting delay (missed = never)"),
             ("missed_rate", "missed"))  # fmt: skip


def headline(figures: dict, where: str = "held-out seeds") -> list[str]:
    """The demo's last lines: each policy on the held-out TEST seeds, with 95 % intervals."""
    from sayhi.evaluate._compare import _fmt

    cmp = figures.get("comparison", {}).get(where)
    if cmp is None:
        return []
    sets = ", ".join(cmp["datasets"])
    lines = [f"Headline (SIMULATED; {sets} of the frozen suite's default variant, its TEST "
             "seeds, on which no choice was made; rates in %):"]  # fmt: skip
    for rule, figs in cmp["rules"].items():
        if rule.endswith("no commit rule") or "shortcut" in rule or "Furhat" in rule:
            continue
        parts = [f"{label} {_fmt(figs[f], f)}" for f, label in _HEADLINE if f in figs]
        lines.append(f"  {rule}: " + "; ".join(parts))
    return lines


def _s(x) -> str:
    return "–" if x is None else x if isinstance(x, str) else f"{x:.1f} s"


def write_report(result, out: str | os.PathLike) -> Path:
    """Write ``report.md``, ``figures/*.png`` and ``results.json`` into ``out`` (atomically)."""
    from sayhi.evaluate import _plots

    out = Path(out)
    with staged_folder(out) as tmp:
        fig = result.figures
        (tmp / "figures").mkdir()
        pngs = _plots.all_plots(fig, result.timelines, tmp / "figures")
        (tmp / "results.json").write_text(json.dumps(
            {**fig, "timelines": result.timelines}, indent=1, default=_jsonable))  # fmt: skip
        (tmp / "report.md").write_text(_markdown(result, pngs))
    return out


def _markdown(result, pngs: dict[str, str]) -> str:
    fig = result.figures
    lines = ["# sayhi experiment report", ""]
    if fig["dataset"]["simulated"]:
        lines += ["> **Every figure of ours in this report comes from simulated data** (sayhi's "
                  "simulator of museum interactions), not from the paper's recordings, which are "
                  "not public. The paper's figures are shown beside ours for reference.", ""]  # fmt: skip
    lines += [f"Dataset: `{fig['dataset']['root']}` ({fig['dataset']['name']}). "
              f"Preset: `{fig['preset']['name']}`.", ""]  # fmt: skip
    if fig["preset"]["deviations"]:
        lines += ["Trained with less than the paper's settings (run `sayhi demo --paper` for the "
                  "paper's):", ""] + [f"- {d}" for d in fig["preset"]["deviations"]] + [""]  # fmt: skip
    secs = fig.get("seconds", {})
    if secs:
        lines += ["Wall time per step (s): " + ", ".join(f"{k} {v}" for k, v in secs.items()), ""]
    placement = {
        "Table III": "confusion",
        "Forecast RMSE": "forecast_rmse",
        "Event metrics": "timelines",
        "Decision smoothing": "smoothing",
    }
    for table in experiment_tables(fig):
        lines += [table.markdown(), ""]
        for key, png in placement.items():
            if table.title.startswith(key) and png in pngs:
                lines += [f"![{png}](figures/{pngs[png]})", ""]
    return "\n".join(lines)


def _jsonable(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(type(v).__name__)
