"""Training the BlockRNN with darts, quietly and reproducibly.

darts (and the Lightning trainer under it) is imported only here and only
when a model is trained: ``import darts.models`` takes seconds, and neither
prediction nor loading a saved model needs it.
"""

from __future__ import annotations

import contextlib
import functools
import logging
import tempfile
import time
import warnings
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

__all__ = ["DartsFit", "fit_block_rnn"]

# Lightning announces every fit on INFO ("GPU available: False", "`Trainer.fit`
# stopped: `max_epochs=...` reached"); a library that trains inside a CLI run
# must not print that.
_NOISY_LOGGERS = ("pytorch_lightning", "lightning.pytorch", "lightning_fabric", "darts")


@dataclass
class DartsFit:
    """What a darts fit leaves: the trained darts model, its loss and epoch-time history."""

    model: object  # darts.models.BlockRNNModel
    state_dict: dict
    train_loss: list[float]
    val_loss: list[float]
    epoch_seconds: list[float]


def fit_block_rnn(
    series: Sequence[np.ndarray],
    val_series: Sequence[np.ndarray] | None,
    *,
    input_chunk_length: int,
    output_chunk_length: int,
    model: str,
    hidden_dim: int,
    n_rnn_layers: int,
    hidden_fc_sizes: Sequence[int],
    dropout: float,
    n_epochs: int,
    batch_size: int,
    learning_rate: float,
    random_state: int | None,
    max_samples_per_ts: int | None,
    n_threads: int | None,
    show_progress: bool,
    masked_loss: bool = False,
    deltas: bool = False,
    zero_undetected: bool = False,
) -> DartsFit:
    """Train darts' ``BlockRNNModel`` on float32 arrays of shape (N_i, C).

    No scaling: the features are already in about [0, 1], and the paper did
    none. Checkpoints, loggers and the work folder are switched off or sent to
    a temporary folder, so training leaves nothing in the working directory.
    ``masked_loss`` trains with :class:`MaskedMSELoss` (darts' ``loss_fn``);
    ``deltas`` or ``zero_undetected`` with :func:`output_module` as darts'
    ``model`` (a custom block-RNN module that ends in :func:`output_to_rows`).
    """
    with _quiet(), _torch_threads(n_threads):
        from darts import TimeSeries
        from darts.models import BlockRNNModel
        from torch import nn

        from sayhi.models._forecast_net import MaskedMSELoss

        history = _epoch_history()
        network = (
            output_module(model, deltas, zero_undetected) if deltas or zero_undetected else model
        )
        train = [TimeSeries.from_values(s) for s in series]
        val = None if val_series is None else [TimeSeries.from_values(s) for s in val_series]
        with tempfile.TemporaryDirectory(prefix="sayhi-darts-") as work_dir:
            darts_model = BlockRNNModel(
                input_chunk_length=input_chunk_length,
                output_chunk_length=output_chunk_length,
                model=network,
                loss_fn=MaskedMSELoss() if masked_loss else nn.MSELoss(),  # darts' default
                hidden_dim=hidden_dim,
                n_rnn_layers=n_rnn_layers,
                hidden_fc_sizes=list(hidden_fc_sizes) or None,
                dropout=dropout,
                n_epochs=n_epochs,
                batch_size=batch_size,
                optimizer_kwargs={"lr": learning_rate},
                random_state=random_state,
                save_checkpoints=False,
                log_tensorboard=False,
                work_dir=work_dir,
                pl_trainer_kwargs=_trainer_kwargs(history, show_progress),
            )
            darts_model.fit(
                train,
                val_series=val,
                max_samples_per_ts=max_samples_per_ts,
                # darts asks for pinned memory, which warns on a CPU-only machine.
                dataloader_kwargs={"pin_memory": False},
                verbose=show_progress,
            )
    state = _network_state(darts_model)
    return DartsFit(darts_model, state, history.train, history.val, history.seconds)


def _epoch_history():
    """A Lightning callback that keeps each epoch's train and validation loss and seconds."""
    from pytorch_lightning.callbacks import Callback

    class _History(Callback):
        def __init__(self) -> None:
            self.train: list[float] = []
            self.val: list[float] = []
            self.seconds: list[float] = []
            self._started = 0.0

        def on_train_epoch_start(self, trainer, pl_module) -> None:
            self._started = time.perf_counter()

        def on_train_epoch_end(self, trainer, pl_module) -> None:
            # validation runs before this hook, so its time is included
            self.seconds.append(time.perf_counter() - self._started)
            metrics = trainer.callback_metrics
            if "train_loss" in metrics:
                self.train.append(float(metrics["train_loss"]))
            if "val_loss" in metrics:
                self.val.append(float(metrics["val_loss"]))

    return _History()


def _trainer_kwargs(history, show_progress: bool) -> dict:
    """Lightning's trainer: on the CPU, no logger, checkpoints or model summary."""
    callbacks: list = [history]
    if show_progress:
        from pytorch_lightning.callbacks import RichProgressBar

        callbacks.append(RichProgressBar(leave=True))
    return {
        "accelerator": "cpu",
        "enable_progress_bar": show_progress,
        "enable_model_summary": False,
        "logger": False,
        "enable_checkpointing": False,
        "callbacks": callbacks,
    }


def _network_state(darts_model) -> dict:
    """A copy of the network's own parameters.

    darts' module also holds its loss criteria and metric collections; only
    the network's own parameters are ours to copy.
    """
    return {
        k: v.detach().clone()
        for k, v in darts_model.model.state_dict().items()
        if k.startswith(("rnn.", "up_sampler.", "fc."))
    }


@functools.cache
def output_module(rnn: str, deltas: bool, zero_undetected: bool) -> type:
    """darts' block-RNN module for ``rnn`` that ends in :func:`output_to_rows`.

    Its forward is darts' own, followed by
    :func:`sayhi.models._forecast_net.output_to_rows` with the last input
    frame, the same step :class:`BlockRNNNet` takes with the same flags; its
    parameters are darts' own, so the trained state dict still loads into
    :class:`BlockRNNNet`. darts takes a custom module as a subclass of
    ``CustomBlockRNNModule`` (the class, not an instance) that it builds with
    no ``name``; one class per setting carries it. With ``deltas`` the
    decoder's last layer starts at zero, so training starts from "repeat the
    last frame" (the zero-velocity baseline) rather than from random changes.
    """
    from darts.models.forecasting.block_rnn_model import _BlockRNNModule
    from torch import nn

    from sayhi.models._forecast_net import output_to_rows

    class OutputBlockRNNModule(_BlockRNNModule):
        def __init__(self, **kwargs) -> None:
            super().__init__(name=rnn, **kwargs)
            if deltas:
                nn.init.zeros_(self.fc[-1].weight)
                nn.init.zeros_(self.fc[-1].bias)

        def forward(self, x_in):
            out = super().forward(x_in)
            # (B, 1, C, 1): the last input frame, against (B, T, C, 1) predictions
            last = x_in.past_target[:, -1:, :, None]
            rows = output_to_rows(last, out.prediction, deltas=deltas,
                                  zero_undetected=zero_undetected)  # fmt: skip
            return out.replace(prediction=rows)

    OutputBlockRNNModule.__qualname__ = OutputBlockRNNModule.__name__ = (
        f"{'Delta' if deltas else 'Row'}{rnn}Module"
    )
    return OutputBlockRNNModule


@contextlib.contextmanager
def _torch_threads(n: int | None) -> Iterator[None]:
    import torch

    before = torch.get_num_threads()
    if n is not None:
        torch.set_num_threads(n)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    # Lightning sets its loggers to INFO when first imported: import it before
    # lowering them, or the first fit of a process would still talk.
    import pytorch_lightning  # noqa: F401

    loggers = [logging.getLogger(name) for name in _NOISY_LOGGERS]
    levels = [lg.level for lg in loggers]
    for lg in loggers:
        lg.setLevel(logging.WARNING)
    try:
        with warnings.catch_warnings():
            # Lightning suggests more data-loader workers on every fit; darts'
            # in-memory datasets are not worth worker processes.
            warnings.filterwarnings("ignore", message=".*does not have many workers.*")
            warnings.filterwarnings("ignore", message=".*pin_memory.*")
            # Lightning warns that a run without validation data has none.
            warnings.filterwarnings("ignore", message=".*across ranks is zero.*")
            # torch 2.13 deprecates a pytree class that Lightning 2.6 still uses.
            warnings.filterwarnings("ignore", message=r".*isinstance\(treespec, LeafSpec\).*")
            yield
    finally:
        for lg, level in zip(loggers, levels, strict=True):
            lg.setLevel(level)
