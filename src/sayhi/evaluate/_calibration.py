"""Calibration of a probability that the visitor will open: Brier score and reliability (pure).

For a kind that gives ``open_probability(features)`` (the hazard policy),
every frame *at risk* (the visitor close, silent and not greeted:
:func:`sayhi.evaluate._hazard.at_risk`) of a held-out interaction is one
forecast, and its outcome is whether that visitor opened. Frames of one
interaction are strongly correlated, so the interval resamples
interactions (within each dataset and opener, as the other figures'
bootstrap); over several datasets a figure is the mean of the per-dataset
figures.

- **Brier score**: the mean squared difference of forecast and outcome over
  the frames at risk (0 is perfect). Beside it the Brier of the constant at
  the frames' own opener share (``share x (1 - share)``: no constant does
  better, in hindsight) and the skill ``1 - Brier / that``.
- **Reliability**: per bin of the forecast (10 equal bins of [0, 1]), the
  mean forecast against the share of those frames whose visitor opened.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["calibration", "reliability_bins"]


def reliability_bins(p: np.ndarray, y: np.ndarray, n_bins: int = 10) -> list[dict]:
    """Per non-empty bin: its edges, the frames in it, the mean forecast and the observed share."""
    p, y = np.asarray(p, dtype=float), np.asarray(y, dtype=float)
    edges = np.linspace(0.0, 1.0, n_bins + 1)
    which = np.clip(np.digitize(p, edges[1:-1]), 0, n_bins - 1)
    out = []
    for b in range(n_bins):
        m = which == b
        if m.any():
            out.append({"low": float(edges[b]), "high": float(edges[b + 1]), "n": int(m.sum()),
                        "mean_forecast": float(p[m].mean()), "observed": float(y[m].mean())})  # fmt: skip
    return out


def _per_interaction(p: np.ndarray, y: np.ndarray) -> tuple[float, float, float]:
    """Sums of squared error, outcome and frames of one interaction."""
    return float(((p - y) ** 2).sum()), float(y.sum()), float(len(y))


def _figures(sums: np.ndarray) -> tuple[float, float]:
    """Brier and the constant's Brier from stacked per-interaction sums (n, 3)."""
    sq, pos, n = sums.sum(axis=0)
    share = pos / n
    return sq / n, share * (1 - share)


def calibration(datasets: dict[str, Sequence[tuple[np.ndarray, bool]]], n_boot: int = 1000,
                seed: int = 0, n_bins: int = 10) -> dict:  # fmt: skip
    """Brier score with its 95 % bootstrap interval, the constant's Brier, skill and reliability.

    ``datasets[name]`` lists, per held-out interaction, the forecasts at its
    frames at risk (possibly none) and whether that visitor opened.
    JSON-ready.
    """
    rng = np.random.default_rng(seed)
    parts = {}
    for name, items in datasets.items():
        kept = [(np.asarray(p, dtype=float), bool(o)) for p, o in items if len(p)]
        if kept:
            sums = np.array([_per_interaction(p, np.full(len(p), float(o))) for p, o in kept])
            parts[name] = (sums, np.array([o for _, o in kept]))
    if not parts:
        return {"n_frames": 0, "brier": None, "constant_brier": None, "skill": None,
                "reliability": []}  # fmt: skip
    value = np.mean([_figures(s) for s, _ in parts.values()], axis=0)
    boot = []
    for _ in range(n_boot):
        reps = []
        for sums, opened in parts.values():
            pick = np.concatenate([rng.choice(np.flatnonzero(opened == o), (opened == o).sum())
                                   for o in (False, True) if (opened == o).any()])  # fmt: skip
            reps.append(_figures(sums[pick])[0])
        boot.append(np.mean(reps))
    low, high = (np.percentile(boot, [2.5, 97.5]) if boot else (np.nan, np.nan))
    every = [(p, o) for items in datasets.values() for p, o in items if len(p)]
    p = np.concatenate([p for p, _ in every])
    y = np.concatenate([np.full(len(p), float(o)) for p, o in every])
    return {"n_frames": int(len(p)), "n_interactions": len(every),
            "brier": {"value": float(value[0]), "low": float(low), "high": float(high)},
            "constant_brier": float(value[1]),
            "skill": float(1 - value[0] / value[1]) if value[1] > 0 else None,
            "reliability": reliability_bins(p, y, n_bins)}  # fmt: skip
