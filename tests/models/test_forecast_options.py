"""The BlockRNN's training options: masked loss and delta targets."""

import json

import numpy as np
import pytest
import torch

from sayhi.errors import ConfigError
from sayhi.models import BlockRNNForecaster, TrainOptions, load_forecaster, save_forecaster
from sayhi.models._bundle import make_forecaster
from sayhi.models._forecast_net import BlockRNNNet, MaskedMSELoss, output_to_rows


def waves_with_dropouts(n_series, n_frames=40, seed=0):
    """Sinusoids in 4 features; feature 0 is never detected, feature 1 drops out now and then."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None]
    out = []
    for _ in range(n_series):
        s = 0.5 + 0.3 * np.sin(2 * np.pi * t / 8 + rng.uniform(0, 2 * np.pi, (1, 4)))
        s[:, 0] = 0.0
        s[rng.uniform(size=n_frames) < 0.3, 1] = 0.0
        out.append(s.astype(np.float32))
    return out


@pytest.fixture(scope="module")
def series():
    return waves_with_dropouts(8)


@pytest.fixture(scope="module")
def delta_rnn(series):
    return BlockRNNForecaster(n_epochs=2, hidden_dim=8, masked_loss=True, deltas=True).fit(series)


def test_masked_loss_is_the_mse_over_the_non_zero_target_entries():
    target = torch.tensor([[[0.0, 0.5], [0.2, 0.0]]])
    pred = torch.tensor([[[9.0, 0.7], [0.1, -4.0]]])
    loss = MaskedMSELoss()(pred, target)
    assert loss.item() == pytest.approx((0.2**2 + 0.1**2) / 2)
    # what it forecasts for an undetected entry does not count
    other = pred.clone()
    other[0, 0, 0], other[0, 1, 1] = 0.0, 123.0
    assert MaskedMSELoss()(other, target).item() == pytest.approx(loss.item())
    assert MaskedMSELoss()(pred, torch.zeros_like(target)).item() == 0.0


def test_output_to_rows_adds_deltas_and_keeps_undetected_entries_at_zero():
    last = torch.tensor([[[0.4, 0.0, 0.9]]])  # (B=1, 1, C=3)
    out = torch.tensor([[[0.1, 0.3, -0.2], [0.0, 0.5, 0.1]]])  # (1, T=2, 3)
    rows = output_to_rows(last, out, deltas=True, zero_undetected=True)
    assert torch.allclose(rows, torch.tensor([[[0.5, 0.0, 0.7], [0.4, 0.0, 1.0]]]))
    kept = output_to_rows(last, out, deltas=False, zero_undetected=True)
    assert torch.equal(kept, torch.tensor([[[0.1, 0.0, -0.2], [0.0, 0.0, 0.1]]]))
    assert torch.equal(output_to_rows(last, out, deltas=False, zero_undetected=False), out)


def test_a_delta_network_with_zero_output_repeats_the_last_frame():
    net = BlockRNNNet(n_features=3, input_chunk_length=4, output_chunk_length=2, deltas=True,
                      zero_undetected=True)  # fmt: skip
    torch.nn.init.zeros_(net.fc[-1].weight)
    torch.nn.init.zeros_(net.fc[-1].bias)
    x = torch.tensor([0.3, 0.0, 0.8]).repeat(1, 4, 1)  # a constant series, one part undetected
    assert torch.equal(net(x), torch.tensor([0.3, 0.0, 0.8]).repeat(1, 2, 1))


def test_delta_rnn_trains_with_the_masked_loss_and_matches_darts(delta_rnn, series):
    from darts import TimeSeries

    from sayhi.models._forecast_darts import _quiet

    assert isinstance(delta_rnn.darts_model_.model.criterion, MaskedMSELoss)
    window = series[0][-10:]
    with _quiet():
        theirs = delta_rnn.darts_model_.predict(
            n=5, series=TimeSeries.from_values(window), verbose=False
        ).values()
    ours = delta_rnn.predict(window)
    np.testing.assert_allclose(ours, theirs, atol=1e-5)
    # an entry undetected in the last input frame is forecast as undetected
    zero = window[-1] == 0
    assert zero[0] and np.all(ours[:, zero] == 0) and np.all(ours[:, ~zero] != 0)


def test_saved_delta_rnn_reloads_with_its_options_and_identical_predictions(
    delta_rnn, series, tmp_path
):
    folder = save_forecaster(delta_rnn, tmp_path / "fc")
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["params"]["masked_loss"] is True and manifest["params"]["deltas"] is True
    assert manifest["network"]["deltas"] is True and manifest["network"]["zero_undetected"]
    back = load_forecaster(folder)
    assert back.get_params() == delta_rnn.get_params() and back.network_.deltas
    windows = np.stack([s[i : i + 10] for s in series for i in (0, 25)])
    assert np.array_equal(back.predict(windows), delta_rnn.predict(windows))


def test_a_folder_saved_before_the_options_loads_with_the_old_behaviour(series, tmp_path):
    rnn = BlockRNNForecaster(n_epochs=1, hidden_dim=8).fit(series)
    folder = save_forecaster(rnn, tmp_path / "fc")
    manifest = json.loads((folder / "manifest.json").read_text())
    del manifest["params"]["masked_loss"], manifest["params"]["deltas"]
    del manifest["network"]["deltas"], manifest["network"]["zero_undetected"]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    back = load_forecaster(folder)
    assert back.masked_loss is False and back.deltas is False
    assert not back.network_.deltas and not back.network_.zero_undetected
    windows = np.stack([s[:10] for s in series])
    assert np.array_equal(back.predict(windows), rnn.predict(windows))


def test_masked_rows_keep_parts_undetected_in_the_last_frame_at_zero(series):
    rnn = BlockRNNForecaster(n_epochs=1, hidden_dim=8, masked_loss=True).fit(series)
    assert rnn.network_.zero_undetected and not rnn.network_.deltas
    windows = np.stack([s[i : i + 10] for s in series for i in range(0, 30, 3)])
    pred = rnn.predict(windows)
    zero = windows[:, -1:, :] == 0  # (B, 1, C)
    assert zero.any() and np.all(pred[np.broadcast_to(zero, pred.shape)] == 0)
    assert np.all(pred[np.broadcast_to(~zero, pred.shape)] != 0)


def test_train_options_choose_the_forecaster_options():
    f = make_forecaster(TrainOptions(forecast_loss="masked", forecast_target="deltas"))
    assert f.masked_loss and f.deltas
    default = make_forecaster(TrainOptions())
    assert not default.masked_loss and not default.deltas
    with pytest.raises(ConfigError, match="unknown forecast loss 'l1'"):
        TrainOptions(forecast_loss="l1").check()
    with pytest.raises(ConfigError, match="unknown forecast target 'velocity'"):
        TrainOptions(forecast_target="velocity").check()
