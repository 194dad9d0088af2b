"""Options of model training, light to import (no scikit-learn, torch or darts).

The CLI reads its defaults from these dataclasses at import, so ``sayhi
--help`` stays fast; :mod:`sayhi.models._bundle` and
:mod:`sayhi.models.action` re-export them where they were.
"""

from __future__ import annotations

from dataclasses import dataclass

from sayhi._option import option
from sayhi.errors import ConfigError

__all__ = ["FORECAST_LOSSES", "FORECAST_TARGETS", "SearchOptions", "TrainOptions"]

#: BlockRNN training losses and forecast targets (TrainOptions.forecast_loss/_target).
FORECAST_LOSSES = ("plain", "masked")
FORECAST_TARGETS = ("rows", "deltas")


@dataclass(frozen=True)
class SearchOptions:
    """Grid search settings.

    ``grid=None`` fits the paper's best point without a search. ``backend``
    is a joblib backend name (``"loky"``, ``"threading"``, or ``"dask"`` with a
    ``dask.distributed.Client`` connected), so the same search runs on a
    cluster unchanged.
    """

    grid: dict | None = None
    folds: int = 10
    n_jobs: int | None = None
    backend: str = "loky"
    verbose: int = 0


@dataclass(frozen=True)
class TrainOptions:
    """How to train a timing model.

    Parameters
    ----------
    forecaster : {"blockrnn", "zero", "constant"}
    epochs, hidden_dim, batch_size, max_samples_per_ts
        BlockRNN settings (paper: 200 epochs).
    forecast_loss : {"plain", "masked"}
        BlockRNN training loss: darts' MSE over every entry (the paper's) or
        over the detected (non-zero) target entries only.
    forecast_target : {"rows", "deltas"}
        What the BlockRNN's network forecasts: the feature rows (the paper's)
        or their change from the last input frame.
    action : {"svc", "rf"}
    groups : str
        Feature groups of the action classifier.
    search : SearchOptions
        Grid search (``grid=None``: the paper's best point, no search).
    frame_step : int
        Train the action classifier on every ``frame_step``-th frame (1 = all).
    """

    forecaster: str = option("blockrnn", "blockrnn, zero or constant (baselines).")
    epochs: int = option(200, "BlockRNN epochs (paper: 200).")
    hidden_dim: int = 25
    batch_size: int = 32
    max_samples_per_ts: int | None = None
    forecast_loss: str = option(
        "plain", "BlockRNN loss: plain (MSE, the paper's) or masked (undetected entries ignored)."
    )
    forecast_target: str = option(
        "rows", "BlockRNN forecasts rows (the paper's) or deltas (change from the last frame)."
    )
    action: str = option("svc", "Action classifier: svc (paper's choice) or rf.")
    groups: str = option("all", "Feature groups, e.g. all, face, all+distance.")
    search: SearchOptions = SearchOptions()
    frame_step: int = option(1, "Train the classifier on every k-th frame.")
    seed: int = 0

    def check(self) -> None:
        """Raise ConfigError for options that cannot train (before anything trains)."""
        from sayhi.schema import parse_groups

        if self.forecaster not in ("blockrnn", "zero", "constant"):
            raise ConfigError(f"unknown forecaster {self.forecaster!r}; use blockrnn, zero or "
                              "constant")  # fmt: skip
        if self.forecast_loss not in FORECAST_LOSSES:
            raise ConfigError(f"unknown forecast loss {self.forecast_loss!r}; use "
                              f"{' or '.join(FORECAST_LOSSES)}")  # fmt: skip
        if self.forecast_target not in FORECAST_TARGETS:
            raise ConfigError(f"unknown forecast target {self.forecast_target!r}; use "
                              f"{' or '.join(FORECAST_TARGETS)}")  # fmt: skip
        for name in ("epochs", "hidden_dim", "batch_size", "frame_step"):
            if int(getattr(self, name)) < 1:
                raise ConfigError(f"{name} must be at least 1, got {getattr(self, name)}")
        if self.action not in ("svc", "rf"):
            raise ConfigError(f"unknown action classifier {self.action!r}; use svc or rf")
        if self.search.grid is not None and self.search.folds < 2:
            raise ConfigError(f"folds must be at least 2, got {self.search.folds}")
        parse_groups(self.groups)
