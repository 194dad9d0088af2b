"""A trained timing model: forecaster + action classifier in one folder.

::

    model/
      manifest.json      kind "sayhi.timing-model", schema id, labels, the
                         action classifier's kind and feature groups, the
                         training data summary, metrics, versions
      forecaster/        a forecaster model folder (safetensors)
      action.skops       the action classifier pipeline (skops)
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sayhi.errors import ConfigError
from sayhi.models._forecast_io import load_forecaster, save_forecaster
from sayhi.models._forecast_models import (
    BlockRNNForecaster,
    ConstantVelocityForecaster,
    ZeroVelocityForecaster,
)
from sayhi.models._options import TrainOptions
from sayhi.models._store import (
    listed_file,
    model_parts,
    read_manifest,
    staged_folder,
    write_manifest,
)
from sayhi.models.action import (
    load_action_classifier,
    save_action_classifier,
    search_action_classifier,
)
from sayhi.schema import BASE_PARTS, LABELS, parts_with_values

__all__ = ["ModelBundle", "TrainOptions", "TrainingData", "train_bundle", "train_forecaster",
           "train_action", "training_record", "save_bundle", "load_bundle", "make_forecaster"]  # fmt: skip

KIND = "sayhi.timing-model"


@dataclass
class ModelBundle:
    """A fitted forecaster and action classifier, with what is known about them."""

    forecaster: object
    action: object  # sklearn Pipeline
    action_kind: str
    groups: str
    training: dict = field(default_factory=dict)
    metrics: dict = field(default_factory=dict)
    #: the feature parts it was trained with (a bundle made by hand: say so if it read
    #: an optional part; the default leaves them out, so they are read as absent)
    parts: tuple[str, ...] = BASE_PARTS


def make_forecaster(opts: TrainOptions):
    if opts.forecaster == "blockrnn":
        return BlockRNNForecaster(
            n_epochs=opts.epochs, hidden_dim=opts.hidden_dim, batch_size=opts.batch_size,
            max_samples_per_ts=opts.max_samples_per_ts, random_state=opts.seed,
            masked_loss=opts.forecast_loss == "masked", deltas=opts.forecast_target == "deltas",
        )  # fmt: skip
    if opts.forecaster == "zero":
        return ZeroVelocityForecaster()
    if opts.forecaster == "constant":
        return ConstantVelocityForecaster()
    raise ConfigError(f"unknown forecaster {opts.forecaster!r}; use blockrnn, zero or constant")


@dataclass(frozen=True)
class TrainingData:
    """A dataset's train split as the training stages need it (from ``Dataset.arrays``)."""

    dataset: object
    series: list  # one (N_i, N_FEATURES) array per interaction, for the forecaster
    X: np.ndarray
    y: np.ndarray
    groups: np.ndarray  # interaction id of each frame

    @classmethod
    def load(cls, dataset) -> TrainingData:
        """The train split of ``dataset``; a ConfigError if it is empty or lacks a label."""
        if "train" not in set(dataset.manifest["split"]):
            raise ConfigError(
                f"dataset '{dataset.root}' has no interactions in split 'train'; assign splits "
                "with `sayhi dataset split`"
            )
        X, y, groups = dataset.arrays("train")
        missing = [lab for lab in LABELS if lab not in set(y)]
        if missing:
            raise ConfigError(
                f"the train split of '{dataset.root}' has no frame labelled {missing}; the action "
                f"classifier needs all of {list(LABELS)} (label more interactions or re-split)"
            )
        cuts = np.flatnonzero(groups[1:] != groups[:-1]) + 1
        return cls(dataset, np.split(X, cuts), X, y, groups)


def train_forecaster(data: TrainingData, opts: TrainOptions) -> tuple[object, float]:
    """Stage 1: the forecaster on the train series; returns it and the seconds taken."""
    t0 = time.perf_counter()
    return make_forecaster(opts).fit(data.series), time.perf_counter() - t0


def train_action(data: TrainingData, opts: TrainOptions, params: dict | None = None):
    """Stage 2: the action classifier on every ``frame_step``-th frame; (SearchResult, seconds)."""
    sel = slice(None, None, opts.frame_step)
    t0 = time.perf_counter()
    result = search_action_classifier(opts.action, opts.groups, data.X[sel], data.y[sel],
                                      data.groups[sel], opts.search, params)  # fmt: skip
    return result, time.perf_counter() - t0


def training_record(data: TrainingData, opts: TrainOptions, result, seconds: dict) -> dict:
    """The training record a model folder keeps (the same for `sayhi train` and the demo)."""
    ds = data.dataset
    return {
        "dataset": str(ds.root),
        "dataset_name": ds.info.name,
        "simulated": bool(ds.info.simulated),
        "n_interactions": len(data.series),
        "parts": list(parts_with_values(data.X)),
        "n_frames": int(len(data.X)),
        "n_frames_action": int(len(data.X[:: opts.frame_step])),
        "class_counts": {
            str(k): int(v) for k, v in zip(*np.unique(data.y, return_counts=True), strict=True)
        },
        "forecaster": opts.forecaster,
        "epochs": opts.epochs if opts.forecaster == "blockrnn" else None,
        "forecast_loss": opts.forecast_loss if opts.forecaster == "blockrnn" else None,
        "forecast_target": opts.forecast_target if opts.forecaster == "blockrnn" else None,
        "best_params": result.best_params,
        "cv": result.cv_scores,
        "seconds": seconds,
    }


def train_bundle(
    dataset, opts: TrainOptions, progress: Callable[[str], None] = print
) -> ModelBundle:
    """Train a forecaster and an action classifier on a dataset's train split.

    Raises
    ------
    ConfigError
        For options that cannot train (checked before any training) or a
        train split without every label.
    """
    opts.check()
    data = TrainingData.load(dataset)
    progress(f"training forecaster {opts.forecaster} on {len(data.series)} interactions")
    forecaster, t_fc = train_forecaster(data, opts)
    progress(f"training action classifier {opts.action} on "
             f"{len(data.X[:: opts.frame_step])} frames ({opts.groups})")  # fmt: skip
    result, t_ac = train_action(data, opts)
    training = training_record(data, opts, result, {"forecaster": t_fc, "action": t_ac})
    return ModelBundle(forecaster, result.model, opts.action, opts.groups, training,
                       parts=tuple(training["parts"]))  # fmt: skip


def save_bundle(bundle: ModelBundle, folder: str | os.PathLike) -> Path:
    """Write a bundle to a model folder (atomically)."""
    folder = Path(folder)
    with staged_folder(folder) as tmp:
        save_forecaster(bundle.forecaster, tmp / "forecaster")
        save_action_classifier(bundle.action, tmp / "action.skops")
        write_manifest(
            tmp, KIND, parts=bundle.parts, action_kind=bundle.action_kind,
            groups=bundle.groups,
            training=bundle.training, metrics=bundle.metrics,
        )  # fmt: skip
    return folder


def load_bundle(folder: str | os.PathLike) -> ModelBundle:
    """Load a bundle; a folder of another schema or kind, or one whose files are not exactly
    those it was saved with, fails with a clear ModelError before anything is built."""
    folder = Path(folder)
    manifest = read_manifest(folder, KIND)
    forecaster = load_forecaster(folder / "forecaster")
    action = load_action_classifier(listed_file(folder, manifest, "action.skops"))
    return ModelBundle(forecaster, action, manifest["action_kind"], manifest["groups"],
                       manifest.get("training", {}), manifest.get("metrics", {}),
                       model_parts(manifest))  # fmt: skip
