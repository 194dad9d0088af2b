"""The BlockRNN network itself, as a plain torch module of our own.

darts trains the forecaster, but its ``predict()`` builds a dataset, a data
loader and a Lightning trainer on every call (about 8 ms). Live, one forecast
a frame must take well under a millisecond, so after training the weights are
copied into this module, which mirrors darts' ``_BlockRNNModule.forward``
(darts 0.48, ``darts/models/forecasting/block_rnn_model.py``) for the case
sayhi uses: target only (no covariates), no likelihood, no reversible
instance norm. Its parameter names are darts' own, so darts' state dict loads
into it unchanged, and loading a saved model never needs darts.

Shape legend: B batch, L input length, T output length (horizon),
C features (target components), H hidden size.
"""

from __future__ import annotations

import torch
from torch import nn

from sayhi.errors import ConfigError

__all__ = ["BlockRNNNet", "RNN_KINDS"]

RNN_KINDS = ("RNN", "LSTM", "GRU")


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
    ):
        super().__init__()
        if rnn not in RNN_KINDS:
            raise ConfigError(f"rnn must be one of {RNN_KINDS}, got {rnn!r}")
        self.n_features = n_features
        self.input_chunk_length = input_chunk_length
        self.output_chunk_length = output_chunk_length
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
        return out.view(batch_size, self.output_chunk_length, self.n_features)
