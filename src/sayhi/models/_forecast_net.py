"""The BlockRNN network itself, as a plain torch module of our own.

darts trains the forecaster, but its ``predict()`` builds a dataset, a data
loader and a Lightning trainer on every call (about 8 ms). Live, one forecast
a frame must take well under a millisecond, so after training the weights are
copied into this module, which mirrors darts' ``_BlockRNNModule.forward``
(darts 0.48, ``darts/models/forecasting/block_rnn_model.py``) for the case
sayhi uses: target only (no covariates), no likelihood, no reversible
instance norm. Its parameter names are darts' own, so darts' state dict loads
into it unchanged, and loading a saved model never needs darts.

Two training options live here too, torch-only, so that training (darts) and
prediction (this module) share one definition: :func:`output_to_rows` (a
network that forecasts the change from the last input frame, undetected parts
kept at 0) and
:class:`MaskedMSELoss` (a loss that ignores undetected target entries).

Shape legend: B batch, L input length, T output length (horizon),
C features (target components), H hidden size.
"""

from __future__ import annotations

import torch
from torch import nn

from sayhi.errors import ConfigError

__all__ = ["BlockRNNNet", "MaskedMSELoss", "RNN_KINDS", "output_to_rows"]

RNN_KINDS = ("RNN", "LSTM", "GRU")


def output_to_rows(
    last: torch.Tensor, out: torch.Tensor, *, deltas: bool, zero_undetected: bool
) -> torch.Tensor:
    """The forecast rows from the network's output.

    ``last`` is the last input frame, (B, 1, C[, 1]); ``out`` the network's
    output, (B, T, C[, 1]). ``deltas``: the output is the change from
    ``last``, the forecast ``last + out``. ``zero_undetected``: an entry that
    is exactly 0 in the last frame (an undetected part, or a landmark below
    visibility 0.5) is forecast as 0, the part stays undetected as repeating
    the last frame would have it; so the action classifier never sees small
    non-zero values where it learned that 0 means "not seen".
    """
    if deltas:
        out = last + out
    if zero_undetected:
        out = torch.where(last != 0, out, torch.zeros_like(out))
    return out


class MaskedMSELoss(nn.Module):
    """Mean squared error over the target entries that are not exactly 0.

    An exact 0 in a target row is an undetected part (MediaPipe found no
    face or hand, or a landmark's visibility was below 0.5), not a position:
    the plain MSE would teach the network to forecast the moment a part drops
    out. Called as darts calls its ``loss_fn``: ``loss(prediction, target)``,
    both (B, T, C); a batch without any detected entry gives 0.
    """

    def forward(self, prediction: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        mask = (target != 0).to(prediction.dtype)
        return (mask * (prediction - target) ** 2).sum() / mask.sum().clamp(min=1.0)


class BlockRNNNet(nn.Module):
    """RNN encoder over the L input frames, a fully connected decoder per output step.

    Parameters
    ----------
    n_features : int
        C, the number of features in and out.
    input_chunk_length, output_chunk_length : int
        L and T.
    rnn : {"RNN", "LSTM", "GRU"}
        The torch recurrent layer.
    hidden_dim : int
        H.
    n_rnn_layers : int
        Stacked recurrent layers.
    hidden_fc_sizes : sequence of int
        Hidden layers of the decoder (darts' ``hidden_fc_sizes``), with
        ``activation`` between them.
    dropout : float
        Dropout between stacked recurrent layers (only active in training).
    activation : str
        Name of a ``torch.nn`` activation, used between decoder layers.
    deltas, zero_undetected : bool
        How the decoder's output becomes the forecast (:func:`output_to_rows`);
        both False: the output is the forecast, as in darts' own module.
    """

    def __init__(
        self,
        n_features: int,
        input_chunk_length: int,
        output_chunk_length: int,
        rnn: str = "RNN",
        hidden_dim: int = 25,
        n_rnn_layers: int = 1,
        hidden_fc_sizes: tuple[int, ...] = (),
        dropout: float = 0.0,
        activation: str = "ReLU",
        deltas: bool = False,
        zero_undetected: bool = False,
    ):
        super().__init__()
        if rnn not in RNN_KINDS:
            raise ConfigError(f"rnn must be one of {RNN_KINDS}, got {rnn!r}")
        self.n_features = n_features
        self.input_chunk_length = input_chunk_length
        self.output_chunk_length = output_chunk_length
        self.deltas = bool(deltas)
        self.zero_undetected = bool(zero_undetected)
        self.rnn = getattr(nn, rnn)(
            n_features, hidden_dim, n_rnn_layers, batch_first=True, dropout=dropout
        )
        # darts up-samples the L encoder outputs to T steps when the horizon is
        # longer than the input; otherwise it keeps the last T outputs.
        if output_chunk_length > input_chunk_length:
            self.up_sampler = nn.Linear(input_chunk_length, output_chunk_length)
        else:
            self.up_sampler = None
        layers: list[nn.Module] = []
        last = hidden_dim
        sizes = [*hidden_fc_sizes, n_features]
        for index, size in enumerate(sizes):
            layers.append(nn.Linear(last, size))
            if activation and index < len(sizes) - 1:
                layers.append(getattr(nn, activation)())
            last = size
        self.fc = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Forecast T frames from L frames: (B, L, C) -> (B, T, C)."""
        batch_size = x.shape[0]
        # -> (B, L, H)
        out, _ = self.rnn(x)
        if self.up_sampler is not None:
            # -> (B, H, L) -> (B, H, T) -> (B, T, H)
            out = self.up_sampler(out.permute(0, 2, 1)).permute(0, 2, 1)
        else:
            # -> (B, T, H)
            out = out[:, -self.output_chunk_length :, :]
        # -> (B, T, C)
        out = self.fc(out)
        # darts views this as (B, T, C, 1) for its single likelihood parameter;
        # without a likelihood that last axis carries nothing. -> (B, T, C)
        out = out.view(batch_size, self.output_chunk_length, self.n_features)
        return output_to_rows(
            x[:, -1:, :], out, deltas=self.deltas, zero_undetected=self.zero_undetected
        )
