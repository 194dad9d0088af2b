"""Forecaster folders: the manifest plus, for the BlockRNN, safetensors weights.

Loading never unpickles anything and never imports darts: the network is
rebuilt from the manifest and its weights are read with safetensors.
"""

from __future__ import annotations

import os
from pathlib import Path

from sayhi.errors import ModelError, NotFittedError
from sayhi.models._forecast_models import (
    BlockRNNForecaster,
    ConstantVelocityForecaster,
    Forecaster,
    ZeroVelocityForecaster,
)
from sayhi.models._store import listed_file, read_manifest, staged_folder, write_manifest

__all__ = ["KIND", "WEIGHTS", "load_forecaster", "save_forecaster"]

KIND = "forecaster"
WEIGHTS = "weights.safetensors"
_METHODS: dict[str, type[Forecaster]] = {
    cls.method: cls
    for cls in (BlockRNNForecaster, ZeroVelocityForecaster, ConstantVelocityForecaster)
}
# Learned attributes worth keeping in the manifest (the training summary).
_SUMMARY = (
    "train_loss_",
    "val_loss_",
    "epoch_seconds_",
    "n_train_series_",
    "n_train_windows_",
    "fit_seconds_",
)


def save_forecaster(forecaster: Forecaster, folder: str | os.PathLike, **fields) -> Path:
    """Write a fitted forecaster to a model folder (replacing it atomically).

    Parameters
    ----------
    forecaster : BlockRNNForecaster, ZeroVelocityForecaster or ConstantVelocityForecaster
        Fitted.
    folder : path
        The model folder to write.
    **fields
        Extra manifest fields (metrics, a training-data summary).

    Returns
    -------
    Path
        The folder.

    Raises
    ------
    NotFittedError
        If the forecaster was not fitted.
    """
    if forecaster.method not in _METHODS:
        raise ModelError(f"cannot save a {type(forecaster).__name__}: not a sayhi forecaster")
    if not hasattr(forecaster, "n_features_in_"):
        raise NotFittedError(f"{type(forecaster).__name__} is not fitted yet; nothing to save")
    training = {k.rstrip("_"): getattr(forecaster, k) for k in _SUMMARY if hasattr(forecaster, k)}
    with staged_folder(folder) as tmp:
        network = None
        if isinstance(forecaster, BlockRNNForecaster):
            from safetensors.torch import save_file

            network = forecaster.network_config(forecaster.n_features_in_)
            state = {k: v.contiguous() for k, v in forecaster.network_.state_dict().items()}
            save_file(state, str(tmp / WEIGHTS))
        write_manifest(
            tmp,
            KIND,
            method=forecaster.method,
            params=forecaster.get_params(),
            n_features_in=int(forecaster.n_features_in_),
            network=network,
            weights=WEIGHTS if network is not None else None,
            training=training,
            **fields,
        )
    return Path(folder)


def load_forecaster(folder: str | os.PathLike) -> Forecaster:
    """Load a forecaster saved by :func:`save_forecaster`.

    Returns
    -------
    BlockRNNForecaster, ZeroVelocityForecaster or ConstantVelocityForecaster
        Fitted and ready to ``predict``; a BlockRNN's ``darts_model_`` is
        ``None`` (its network is all prediction needs).

    Raises
    ------
    ModelError
        If the folder is not a forecaster of this schema, or its weights are
        missing or do not fit the manifest.
    """
    folder = Path(folder)
    manifest = read_manifest(folder, KIND)
    method = manifest.get("method")
    if method not in _METHODS:
        raise ModelError(
            f"'{folder}' holds an unknown forecaster method {method!r}; known: {sorted(_METHODS)}"
        )
    params = dict(manifest.get("params") or {})
    if "hidden_fc_sizes" in params:
        params["hidden_fc_sizes"] = tuple(params["hidden_fc_sizes"])
    try:
        forecaster = _METHODS[method](**params)
    except TypeError as exc:
        raise ModelError(f"'{folder}' has parameters this sayhi does not know ({exc})") from exc
    forecaster.n_features_in_ = int(manifest["n_features_in"])
    for key, value in (manifest.get("training") or {}).items():
        if key + "_" in _SUMMARY:
            setattr(forecaster, key + "_", value)
    if isinstance(forecaster, BlockRNNForecaster):
        forecaster.network_ = _load_network(folder, manifest)
        forecaster.darts_model_ = None
    return forecaster


def _load_network(folder: Path, manifest: dict):
    from safetensors import SafetensorError
    from safetensors.torch import load_file

    from sayhi.models._forecast_net import BlockRNNNet

    name = manifest.get("weights") or WEIGHTS
    if name not in (manifest.get("files") or {}):
        raise ModelError(f"'{folder}' has no weights file {name!r}; save the model again")
    path = listed_file(folder, manifest, name)
    config = dict(manifest["network"])
    config["hidden_fc_sizes"] = tuple(config.get("hidden_fc_sizes", ()))
    network = BlockRNNNet(**config)
    try:
        network.load_state_dict(load_file(str(path)), strict=True)
    except (SafetensorError, RuntimeError, OSError) as exc:
        first = str(exc).strip().splitlines()[0]
        raise ModelError(f"'{path}' does not hold this forecaster's weights ({first})") from exc
    return network.eval()
