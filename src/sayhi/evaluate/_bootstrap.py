"""Figures with 95 % bootstrap intervals over interactions, and paired comparisons (pure).

Frames of one interaction are strongly correlated, so the unit of
resampling is the interaction: a replicate draws interactions with
replacement (within each dataset and opener, so every replicate has users
and robots who open in the original numbers), pools their confusion
matrices and event records, and recomputes every figure. Over several
datasets (held-out seeds, or folds) a replicate resamples within each
dataset and averages the per-dataset figures: the interval is that of the
mean over datasets.

Comparisons are paired: both rules are scored on the same resampled
interactions, so the interval of a difference excludes the variation that
both rules share.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sayhi.errors import ConfigError
from sayhi.evaluate._events import InteractionEvents, interaction_events
from sayhi.evaluate._metrics import confusion

__all__ = ["FIGURES", "Interval", "RuleRecords", "score_rule", "concat_records",
           "bootstrap_figures", "paired_difference"]  # fmt: skip

#: Figures with intervals, in the order they are shown; the first are the headline.
FIGURES = (
    "collision_rate", "ready_rate", "median_lead_s", "median_delay_s", "greeted_2s_rate",
    "missed_rate", "premature_rate", "macro_f1", "accuracy", "weighted_f1", "listen_recall", "speak_recall",
)  # fmt: skip


@dataclass(frozen=True)
class Interval:
    """A figure on the data (``value``) with its 95 % bootstrap interval."""

    value: float
    low: float
    high: float

    def to_json(self) -> dict:
        """NaN (undefined) -> None; +inf (a median delay over mostly missed greetings) -> "never"."""
        return {k: None if np.isnan(v) else "never" if v == np.inf else float(v)
                for k, v in self.__dict__.items()}  # fmt: skip


@dataclass(frozen=True)
class RuleRecords:
    """What one decision rule did on each interaction, in a fixed interaction order.

    Attributes
    ----------
    confusions : ndarray (n, 3, 3)
        Per-interaction confusion (rows predicted, columns true).
    events : list of InteractionEvents
    datasets : ndarray (n,)
        Which dataset each interaction comes from (one value for one dataset).
    """

    confusions: np.ndarray
    events: list[InteractionEvents]
    datasets: np.ndarray

    @property
    def openers(self) -> np.ndarray:
        return np.array([e.opener for e in self.events], dtype=object)


def score_rule(interactions: Sequence, actions: dict, dataset: str = "") -> RuleRecords:
    """Records of one rule: ``actions[interaction_id]`` are its decided labels (str, N)."""
    cms, events = [], []
    for inter in interactions:
        acts = np.asarray(actions[inter.interaction_id], dtype=object)
        cms.append(confusion(inter.labels, acts))
        events.append(interaction_events(inter.interaction_id, inter.opener, acts,
                                         inter.labels, inter.utterance_frame))  # fmt: skip
    return RuleRecords(np.stack(cms), events, np.full(len(events), dataset, dtype=object))


def concat_records(parts: Sequence[RuleRecords]) -> RuleRecords:
    """One record set from several datasets' (keeps each dataset's label)."""
    return RuleRecords(np.concatenate([p.confusions for p in parts]),
                       [e for p in parts for e in p.events],
                       np.concatenate([p.datasets for p in parts]))  # fmt: skip


def _frame_figures(cm: np.ndarray) -> dict[str, np.ndarray]:
    """Figures from stacked confusion matrices (B, 3, 3) -> each (B,)."""
    tp = np.diagonal(cm, axis1=1, axis2=2)
    pred, true = cm.sum(axis=2), cm.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        precision = np.where(pred > 0, tp / pred, 0.0)
        recall = np.where(true > 0, tp / true, 0.0)
        f1 = np.where(precision + recall > 0, 2 * precision * recall / (precision + recall), 0.0)
        w = true / true.sum(axis=1, keepdims=True)
    # LABELS order: listen, speak, wait
    return {"accuracy": tp.sum(1) / cm.sum((1, 2)), "macro_f1": f1.mean(1),
            "weighted_f1": (f1 * w).sum(1), "listen_recall": recall[:, 0],
            "speak_recall": recall[:, 1]}  # fmt: skip


def _event_arrays(events: list[InteractionEvents]) -> dict[str, np.ndarray]:
    def col(name):
        return np.array([np.nan if getattr(e, name) is None else float(getattr(e, name))
                         for e in events])  # fmt: skip

    ready = col("ready")
    lead = np.where(ready == 1, col("lead_s"), np.nan)
    missed = col("missed")
    # a missed greeting is a delay of never (+inf): never greeting cannot improve a delay
    delay = np.where(missed == 1, np.inf, col("delay_s"))
    return {"collision": col("collision"), "ready": ready, "lead": lead,
            "delay": delay, "missed": missed}  # fmt: skip


def _nan_stat(values: np.ndarray, counts: np.ndarray, stat: str) -> np.ndarray:
    """Weighted mean / median of ``values`` (n,) under bootstrap counts (B, n)."""
    ok = ~np.isnan(values)
    v, c = values[ok], counts[:, ok]
    if not ok.any():
        return np.full(len(counts), np.nan)
    if stat == "mean":
        total = c.sum(1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(total > 0, c @ v / total, np.nan)
    order = np.argsort(v)
    v, c = v[order], c[:, order]
    cum = np.cumsum(c, axis=1)
    half = cum[:, -1:] / 2.0
    lo = np.argmax(cum >= half, axis=1)
    hi = np.argmax(cum > half, axis=1)
    out = (v[lo] + v[hi]) / 2.0
    return np.where(cum[:, -1] > 0, out, np.nan)


def _figures(records: RuleRecords, counts: np.ndarray) -> dict[str, np.ndarray]:
    """All figures for bootstrap counts (B, n) over the interactions of one dataset."""
    out = _frame_figures(np.einsum("bn,nij->bij", counts, records.confusions))
    ev = _event_arrays(records.events)
    delay = ev["delay"]
    premature = np.where(np.isnan(delay) | np.isinf(delay), np.nan, (delay < 0).astype(float))
    within_2s = np.where(np.isnan(delay), np.nan, (delay <= 2.0).astype(float))
    out.update(
        collision_rate=_nan_stat(ev["collision"], counts, "mean"),
        ready_rate=_nan_stat(ev["ready"], counts, "mean"),
        median_lead_s=_nan_stat(ev["lead"], counts, "median"),
        median_delay_s=_nan_stat(delay, counts, "median"),
        greeted_2s_rate=_nan_stat(within_2s, counts, "mean"),
        missed_rate=_nan_stat(ev["missed"], counts, "mean"),
        premature_rate=_nan_stat(premature, counts, "mean"),
    )
    return out


def _counts(records: RuleRecords, n_boot: int, seed: int) -> dict[str, np.ndarray]:
    """Bootstrap counts (B+1, n_d) per dataset: row 0 is the data itself (all ones)."""
    rng = np.random.default_rng(seed)
    openers = records.openers
    out = {}
    for d in dict.fromkeys(records.datasets):
        idx = np.flatnonzero(records.datasets == d)
        counts = np.zeros((n_boot + 1, len(idx)))
        counts[0] = 1.0
        for op in dict.fromkeys(openers[idx]):
            stratum = np.flatnonzero(openers[idx] == op)
            draws = rng.integers(0, len(stratum), (n_boot, len(stratum)))
            np.add.at(counts[1:], (np.arange(n_boot)[:, None], stratum[draws]), 1.0)
        out[d] = counts
    return out


def _replicates(records: RuleRecords, counts: dict) -> dict[str, np.ndarray]:
    """Figures (B+1,) averaged over datasets, for the given counts."""
    per = []
    for d, c in counts.items():
        idx = np.flatnonzero(records.datasets == d)
        sub = RuleRecords(records.confusions[idx], [records.events[i] for i in idx],
                          records.datasets[idx])  # fmt: skip
        per.append(_figures(sub, c))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a figure undefined on every dataset
        return {k: np.nanmean(np.stack([p[k] for p in per]), axis=0) for k in per[0]}


def _interval(reps: np.ndarray) -> Interval:
    boot = reps[1:][np.isfinite(reps[1:])]
    if not len(boot):
        return Interval(float(reps[0]), float("nan"), float("nan"))
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return Interval(float(reps[0]), float(lo), float(hi))


def _check_same(records: Sequence[RuleRecords]) -> None:
    ids = [[e.interaction_id for e in r.events] for r in records]
    if any(i != ids[0] for i in ids[1:]):
        raise ConfigError("paired comparison needs the rules scored on the same interactions "
                          "in the same order")  # fmt: skip


def bootstrap_figures(records: RuleRecords, n_boot: int = 1000, seed: int = 0
                      ) -> dict[str, Interval]:  # fmt: skip
    """Every figure of :data:`FIGURES` with its 95 % interval over interactions.

    Parameters
    ----------
    records : RuleRecords
        One rule's records (from :func:`score_rule`, or several datasets'
        concatenated with :func:`concat_records`).
    n_boot : int
        Bootstrap replicates.
    seed : int
        Seed of the resampling (the same seed resamples the same interactions,
        which makes intervals of different rules paired).

    Returns
    -------
    dict
        Figure name -> :class:`Interval` (value: the mean over datasets of the
        figure on the data itself).
    """
    if n_boot < 10:
        raise ConfigError(f"n_boot must be at least 10, got {n_boot}")
    reps = _replicates(records, _counts(records, n_boot, seed))
    return {k: _interval(reps[k]) for k in FIGURES}


def paired_difference(a: RuleRecords, b: RuleRecords, n_boot: int = 1000, seed: int = 0
                      ) -> dict[str, Interval]:  # fmt: skip
    """Figures of ``a`` minus those of ``b`` on the same resampled interactions.

    Raises
    ------
    ConfigError
        If the two rules were not scored on the same interactions.
    """
    _check_same([a, b])
    counts = _counts(a, n_boot, seed)
    ra, rb = _replicates(a, counts), _replicates(b, counts)
    with np.errstate(invalid="ignore"):  # never - never (both missed most greetings): no number
        return {k: _interval(ra[k] - rb[k]) for k in FIGURES}
