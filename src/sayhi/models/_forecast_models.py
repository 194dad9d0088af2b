"""Pose forecasters: the paper's BlockRNN and two baselines.

Every forecaster maps the last L frames of an interaction to the next T
frames, feature by feature: ``predict`` takes ``(L, C)`` or ``(B, L, C)`` and
returns ``(T, C)`` or ``(B, T, C)``, float32. They follow scikit-learn
(``__init__`` only stores its arguments, learned attributes end in ``_``) and
darts (``input_chunk_length`` = L, ``output_chunk_length`` = T).

Shape legend: B batch (windows), L input length, T horizon, C features,
N frames of one interaction.
"""

from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np
from sklearn.base import BaseEstimator

from sayhi.errors import ConfigError, NotFittedError, SchemaError

__all__ = [
    "BlockRNNForecaster",
    "ConstantVelocityForecaster",
    "Forecaster",
    "ZeroVelocityForecaster",
]


class Forecaster(BaseEstimator):
    """Shared checks of every forecaster; subclasses implement ``_fit`` and ``_forecast``."""

    #: Name of the method in a model folder's manifest.
    method: str = ""
    #: Fewest input frames the method can use.
    min_input_length: int = 1

    def fit(
        self, series: Sequence[np.ndarray], val_series: Sequence[np.ndarray] | None = None
    ) -> Forecaster:
        """Fit on a list of interactions.

        Parameters
        ----------
        series : list of ndarray of shape (N_i, C)
            One array of feature rows per interaction, in frame order.
        val_series : list of ndarray of shape (N_i, C), optional
            Validation interactions (used by learned forecasters to report a
            validation loss per epoch; never to pick weights).

        Returns
        -------
        self

        Raises
        ------
        SchemaError
            If an array is not 2-D, the arrays disagree on C, or a value is
            not finite.
        ValueError
            If no interaction has the L + T frames one training window needs,
            or a parameter is out of range.
        """
        self._check_params()
        train = _check_series(series, "series")
        n_features = train[0].shape[1]
        val = None if val_series is None else _check_series(val_series, "val_series", n_features)
        started = time.perf_counter()
        self._fit(train, val)
        self.n_features_in_ = n_features
        self.fit_seconds_ = time.perf_counter() - started
        return self

    def predict(self, windows: np.ndarray) -> np.ndarray:
        """Forecast the next T frames of each window.

        Parameters
        ----------
        windows : ndarray of shape (L, C) or (B, L, C)
            The last L frames, oldest first.

        Returns
        -------
        ndarray of shape (T, C) or (B, T, C), float32

        Raises
        ------
        NotFittedError
            If called before ``fit``.
        SchemaError
            If the windows have another L or C than the forecaster, or hold
            a value that is not finite.
        """
        if not hasattr(self, "n_features_in_"):
            raise NotFittedError(f"{type(self).__name__} is not fitted yet; call fit() first")
        x = np.asarray(windows, dtype=np.float32)
        single = x.ndim == 2
        if single:
            # -> (1, L, C)
            x = x[None]
        if x.ndim != 3:
            raise SchemaError(
                f"windows must have shape (L, C) or (B, L, C), got {np.shape(windows)}"
            )
        if x.shape[1:] != (self.input_chunk_length, self.n_features_in_):
            raise SchemaError(
                f"windows must hold {self.input_chunk_length} frames of {self.n_features_in_} "
                f"features (as in fit), got {x.shape[1]} frames of {x.shape[2]}"
            )
        if not np.isfinite(x).all():
            raise SchemaError("windows hold NaN or infinite values; missing parts must be 0.0")
        # -> (B, T, C)
        y = self._forecast(x)
        return y[0] if single else y

    def __sklearn_is_fitted__(self) -> bool:
        return hasattr(self, "n_features_in_")

    # -- for subclasses -------------------------------------------------------

    def _check_params(self) -> None:
        for name in ("input_chunk_length", "output_chunk_length"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 1:
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")
        if self.input_chunk_length < self.min_input_length:
            raise ConfigError(
                f"{type(self).__name__} needs input_chunk_length >= {self.min_input_length}, "
                f"got {self.input_chunk_length}"
            )

    def _fit(self, series: list[np.ndarray], val_series: list[np.ndarray] | None) -> None:
        pass

    def _forecast(self, x: np.ndarray) -> np.ndarray:  # (B, L, C) -> (B, T, C)
        raise NotImplementedError


class ZeroVelocityForecaster(Forecaster):
    """Baseline: the pose stays where it is (repeat the last frame T times).

    Parameters
    ----------
    input_chunk_length : int
        L, the frames a window holds (only the last one is used); kept equal
        to the learned model's so that all are scored on the same windows.
    output_chunk_length : int
        T, the frames forecast.
    """

    method = "zero_velocity"

    def __init__(self, input_chunk_length: int = 10, output_chunk_length: int = 5):
        self.input_chunk_length = input_chunk_length
        self.output_chunk_length = output_chunk_length

    def _forecast(self, x: np.ndarray) -> np.ndarray:
        # (B, 1, C) -> (B, T, C)
        return np.repeat(x[:, -1:, :], self.output_chunk_length, axis=1)


class ConstantVelocityForecaster(Forecaster):
    """Baseline: every feature keeps its last frame-to-frame velocity.

    ``y[t] = x[-1] + t * (x[-1] - x[-2])`` for t = 1..T. Not clipped: a part
    that drops out (all zeros) between the last two frames is extrapolated
    far out of [0, 1], which is what this baseline honestly does.

    Parameters
    ----------
    input_chunk_length : int
        L (at least 2; only the last two frames are used).
    output_chunk_length : int
        T.
    """

    method = "constant_velocity"
    min_input_length = 2

    def __init__(self, input_chunk_length: int = 10, output_chunk_length: int = 5):
        self.input_chunk_length = input_chunk_length
        self.output_chunk_length = output_chunk_length

    def _forecast(self, x: np.ndarray) -> np.ndarray:
        last = x[:, -1:, :]  # (B, 1, C)
        velocity = last - x[:, -2:-1, :]  # (B, 1, C)
        steps = np.arange(1, self.output_chunk_length + 1, dtype=np.float32)[None, :, None]
        # (B, 1, C) + (1, T, 1) * (B, 1, C) -> (B, T, C)
        return last + steps * velocity


class BlockRNNForecaster(Forecaster):
    """The paper's forecaster: darts' ``BlockRNNModel``, L=10 in, T=5 out.

    darts trains it; prediction calls the trained torch network directly
    (a copy in :class:`sayhi.models._forecast_net.BlockRNNNet`), which gives
    darts' ``predict()`` output without its per-call overhead.

    Parameters
    ----------
    input_chunk_length, output_chunk_length : int
        L and T (the paper: 10 and 5, a 0.5 s lead at 10 fps).
    model : {"RNN", "LSTM", "GRU"}
        The recurrent layer. The paper names only "BlockRNN"; ``"RNN"`` is
        darts' default.
    hidden_dim : int
        Size of the recurrent state (darts' default 25).
    n_rnn_layers : int
        Stacked recurrent layers.
    hidden_fc_sizes : tuple of int
        Hidden layers of the decoder between the recurrent state and the
        C outputs (ReLU between them); empty: one linear layer (darts' default).
    dropout : float
        Dropout between stacked recurrent layers.
    n_epochs : int
        Passes over the training windows (the paper: 200).
    batch_size : int
        Windows per optimiser step (darts' default 32).
    learning_rate : float
        Adam's learning rate.
    random_state : int or None
        Seeds weight initialisation and shuffling: equal seeds, equal models.
    max_samples_per_ts : int or None
        At most this many training windows per interaction (darts keeps the
        most recent ones); ``None`` uses every window. The paper's "each run
        containing 30 examples of a time series" may mean 30.
    n_threads : int or None
        torch intra-op threads while training (restored afterwards); ``None``
        leaves torch's setting. The matrices are small (C × hidden_dim), so a
        second thread gains little, and on a busy 2-core machine two threads
        made epochs up to ten times slower (see docs/forecast.md).
    show_progress : bool
        Show Lightning's progress bar while training.
    masked_loss : bool
        Train on the MSE over the detected target entries only
        (:class:`~sayhi.models._forecast_net.MaskedMSELoss`): an exact 0 in a
        target row (a part not detected, a landmark below visibility 0.5) is
        not a position to forecast. As the network then never learns what
        to forecast for a part that is not seen, an entry that is 0 in the
        last input frame is forecast as 0 (it stays undetected). False:
        darts' plain MSE over every entry (the paper's).
    deltas : bool
        The network forecasts the change from the last input frame; the
        forecast is that frame plus the change, except that an entry that is
        0 in the last input frame is forecast as 0 (it stays undetected;
        :func:`~sayhi.models._forecast_net.output_to_rows`). False: the
        network forecasts the rows (the paper's).

    Attributes
    ----------
    network_ : BlockRNNNet
        The trained network, in eval mode.
    darts_model_ : darts.models.BlockRNNModel or None
        The darts model it was copied from (``None`` after loading a folder).
    n_features_in_ : int
    train_loss_, val_loss_ : list of float
        Mean training (validation) loss after each epoch (the masked MSE
        with ``masked_loss``).
    epoch_seconds_ : list of float
        Wall time of each epoch (``fit_seconds_`` adds darts' set-up).
    n_train_windows_ : int
        Training windows seen per epoch.
    fit_seconds_ : float
    """

    method = "block_rnn"

    def __init__(
        self,
        input_chunk_length: int = 10,
        output_chunk_length: int = 5,
        model: str = "RNN",
        hidden_dim: int = 25,
        n_rnn_layers: int = 1,
        hidden_fc_sizes: tuple[int, ...] = (),
        dropout: float = 0.0,
        n_epochs: int = 200,
        batch_size: int = 32,
        learning_rate: float = 1e-3,
        random_state: int | None = 0,
        max_samples_per_ts: int | None = None,
        n_threads: int | None = 1,
        show_progress: bool = False,
        masked_loss: bool = False,
        deltas: bool = False,
    ):
        self.input_chunk_length = input_chunk_length
        self.output_chunk_length = output_chunk_length
        self.model = model
        self.hidden_dim = hidden_dim
        self.n_rnn_layers = n_rnn_layers
        self.hidden_fc_sizes = hidden_fc_sizes
        self.dropout = dropout
        self.n_epochs = n_epochs
        self.batch_size = batch_size
        self.learning_rate = learning_rate
        self.random_state = random_state
        self.max_samples_per_ts = max_samples_per_ts
        self.n_threads = n_threads
        self.show_progress = show_progress
        self.masked_loss = masked_loss
        self.deltas = deltas

    def network_config(self, n_features: int) -> dict:
        """Arguments of :class:`BlockRNNNet` for this forecaster and C features."""
        return {
            "n_features": int(n_features),
            "input_chunk_length": int(self.input_chunk_length),
            "output_chunk_length": int(self.output_chunk_length),
            "rnn": self.model,
            "hidden_dim": int(self.hidden_dim),
            "n_rnn_layers": int(self.n_rnn_layers),
            "hidden_fc_sizes": tuple(int(s) for s in self.hidden_fc_sizes),
            "dropout": float(self.dropout),
            "deltas": bool(self.deltas),
            "zero_undetected": bool(self.deltas or self.masked_loss),
        }

    def _check_params(self) -> None:
        super()._check_params()
        from sayhi.models._forecast_net import RNN_KINDS

        if self.model not in RNN_KINDS:
            raise ConfigError(f"model must be one of {RNN_KINDS}, got {self.model!r}")
        for name in ("hidden_dim", "n_rnn_layers", "n_epochs", "batch_size"):
            value = getattr(self, name)
            if not isinstance(value, int | np.integer) or value < 1:
                raise ConfigError(f"{name} must be a positive integer, got {value!r}")
        if self.max_samples_per_ts is not None and self.max_samples_per_ts < 1:
            raise ConfigError(
                f"max_samples_per_ts must be a positive integer or None, got "
                f"{self.max_samples_per_ts!r}"
            )
        if self.n_threads is not None and self.n_threads < 1:
            raise ConfigError(
                f"n_threads must be a positive integer or None, got {self.n_threads!r}"
            )
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"dropout must be in [0, 1), got {self.dropout!r}")

    def _fit(self, series: list[np.ndarray], val_series: list[np.ndarray] | None) -> None:
        from sayhi.models._forecast_darts import fit_block_rnn
        from sayhi.models._forecast_net import BlockRNNNet

        need = self.input_chunk_length + self.output_chunk_length
        # darts cannot cut a training window from a shorter interaction.
        train = [s for s in series if len(s) >= need]
        if not train:
            raise ConfigError(
                f"no interaction has the {need} frames (input_chunk_length + "
                f"output_chunk_length) that one training window needs"
            )
        val = None
        if val_series is not None:
            val = [s for s in val_series if len(s) >= need] or None
        fitted = fit_block_rnn(
            train,
            val,
            input_chunk_length=self.input_chunk_length,
            output_chunk_length=self.output_chunk_length,
            model=self.model,
            hidden_dim=self.hidden_dim,
            n_rnn_layers=self.n_rnn_layers,
            hidden_fc_sizes=tuple(self.hidden_fc_sizes),
            dropout=self.dropout,
            n_epochs=self.n_epochs,
            batch_size=self.batch_size,
            learning_rate=self.learning_rate,
            random_state=self.random_state,
            max_samples_per_ts=self.max_samples_per_ts,
            n_threads=self.n_threads,
            show_progress=self.show_progress,
            masked_loss=bool(self.masked_loss),
            deltas=bool(self.deltas),
            zero_undetected=bool(self.deltas or self.masked_loss),
        )
        network = BlockRNNNet(**self.network_config(train[0].shape[1]))
        network.load_state_dict(fitted.state_dict, strict=True)
        self.network_ = network.eval()
        self.darts_model_ = fitted.model
        self.train_loss_ = fitted.train_loss
        self.val_loss_ = fitted.val_loss
        self.epoch_seconds_ = fitted.epoch_seconds
        per_series = [len(s) - need + 1 for s in train]
        if self.max_samples_per_ts is not None:
            per_series = [min(n, self.max_samples_per_ts) for n in per_series]
        self.n_train_series_ = len(train)
        self.n_train_windows_ = int(sum(per_series))

    def _forecast(self, x: np.ndarray) -> np.ndarray:
        import torch

        with torch.inference_mode():
            # (B, L, C) -> (B, T, C)
            return self.network_(torch.from_numpy(np.ascontiguousarray(x))).numpy()


def _check_series(
    series: Sequence[np.ndarray], name: str, n_features: int | None = None
) -> list[np.ndarray]:
    if isinstance(series, np.ndarray) and series.ndim == 2:
        series = [series]
    out = [np.asarray(s, dtype=np.float32) for s in series]
    if not out:
        raise ConfigError(f"{name} is empty; pass one (N, C) array per interaction")
    if n_features is None:
        n_features = out[0].shape[1] if out[0].ndim == 2 else -1
    for i, s in enumerate(out):
        if s.ndim != 2:
            raise SchemaError(f"{name}[{i}] must have shape (N, C), got {s.shape}")
        if s.shape[1] != n_features:
            raise SchemaError(
                f"{name}[{i}] has {s.shape[1]} features, expected {n_features} (as the first "
                f"training series)"
            )
        if not np.isfinite(s).all():
            raise SchemaError(f"{name}[{i}] holds NaN or infinite values")
    return out
