import json
import os
import subprocess
import sys

import numpy as np
import pytest
from sklearn.base import clone

from sayhi.errors import ModelError, NotFittedError, SchemaError
from sayhi.models import (
    BlockRNNForecaster,
    ConstantVelocityForecaster,
    ZeroVelocityForecaster,
    file_hashes,
    forecast_errors,
    load_forecaster,
    save_forecaster,
    write_manifest,
)
from sayhi.schema import FEATURE_COLUMNS, GROUPS, N_FEATURES

C = 4  # features of the small synthetic series


def waves(n_series, n_frames=60, n_features=C, seed=0):
    """Sinusoids of period 8 frames with random phases: 10 frames pin the phase
    down, so the next 5 are learnable, while the pose is never still."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)[:, None]
    return [
        (0.5 + 0.3 * np.sin(2 * np.pi * t / 8 + rng.uniform(0, 2 * np.pi, (1, n_features)))).astype(
            np.float32
        )
        for _ in range(n_series)
    ]


def lines(n_series, n_frames=30, n_features=C, seed=0):
    """Linear motion: constant velocity is exact on it, zero velocity is not."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames, dtype=np.float32)[:, None]
    return [
        (rng.uniform(0.2, 0.8, n_features) + rng.uniform(-0.01, 0.01, n_features) * t).astype(
            np.float32
        )
        for _ in range(n_series)
    ]


def darts_predict(forecaster, window):
    from darts import TimeSeries

    from sayhi.models._forecast_darts import _quiet

    with _quiet():
        pred = forecaster.darts_model_.predict(
            n=forecaster.output_chunk_length, series=TimeSeries.from_values(window), verbose=False
        )
    return pred.values()


@pytest.fixture(scope="module")
def train_series():
    return waves(16)


@pytest.fixture(scope="module")
def test_series():
    return waves(4, seed=1)


@pytest.fixture(scope="module")
def rnn(train_series, test_series):
    return BlockRNNForecaster(n_epochs=10, learning_rate=1e-2, hidden_dim=16).fit(
        train_series, val_series=test_series
    )


# -- baselines -----------------------------------------------------------------


def test_zero_velocity_repeats_the_last_frame():
    window = np.arange(10 * C, dtype=np.float32).reshape(10, C)
    pred = ZeroVelocityForecaster().fit([window]).predict(window)
    assert pred.shape == (5, C) and pred.dtype == np.float32
    assert np.array_equal(pred, np.repeat(window[-1:], 5, axis=0))


def test_constant_velocity_is_exact_on_linear_motion_and_zero_velocity_is_not():
    series = lines(5)
    cv = forecast_errors(ConstantVelocityForecaster().fit(series), series)
    zv = forecast_errors(ZeroVelocityForecaster().fit(series), series)
    assert cv.rmse < 1e-5
    assert zv.rmse > 1e-2
    # zero velocity's error grows linearly with the horizon on a straight line
    steps = np.array(zv.rmse_per_step)
    assert np.allclose(steps / steps[0], np.arange(1, 6), rtol=1e-4)


def test_constant_velocity_needs_two_input_frames():
    with pytest.raises(ValueError, match="input_chunk_length >= 2"):
        ConstantVelocityForecaster(input_chunk_length=1).fit(lines(2))


# -- the learned model ------------------------------------------------------------


def test_block_rnn_beats_zero_velocity_on_a_learnable_signal(rnn, train_series, test_series):
    learned = forecast_errors(rnn, test_series).rmse
    zero = forecast_errors(ZeroVelocityForecaster().fit(train_series), test_series).rmse
    assert learned < 0.5 * zero, (learned, zero)
    assert len(rnn.train_loss_) == 10 and rnn.train_loss_[-1] < rnn.train_loss_[0]
    assert len(rnn.val_loss_) == len(rnn.epoch_seconds_) == 10
    # darts' validation loss after the last epoch is our network's MSE on the same windows
    windows = np.stack([s[i : i + 15] for s in test_series for i in range(60 - 15 + 1)])
    mse = np.mean((rnn.predict(windows[:, :10]) - windows[:, 10:]) ** 2)
    assert rnn.val_loss_[-1] == pytest.approx(mse, rel=1e-4)
    assert rnn.n_train_series_ == 16 and rnn.n_train_windows_ == 16 * (60 - 15 + 1)


@pytest.mark.parametrize(
    "forecaster",
    [ZeroVelocityForecaster(), ConstantVelocityForecaster(), "rnn"],
    ids=["zero", "constant", "rnn"],
)
def test_predict_shapes_for_one_window_and_a_batch(forecaster, rnn, train_series):
    f = rnn if forecaster == "rnn" else forecaster.fit(train_series)
    batch = np.stack([s[:10] for s in train_series[:3]]).astype(np.float64)
    one = f.predict(batch[0])
    many = f.predict(batch)
    assert one.shape == (5, C) and one.dtype == np.float32
    assert many.shape == (3, 5, C) and many.dtype == np.float32
    assert np.allclose(many[0], one, atol=1e-6)
    assert f.n_features_in_ == C


def test_our_network_gives_darts_predict_output(rnn, test_series):
    for s in test_series:
        for start in (0, 17, 40):
            window = s[start : start + 10]
            expected = darts_predict(rnn, window)
            assert np.abs(rnn.predict(window) - expected).max() < 1e-5


def test_mirrored_network_covers_lstm_stacks_hidden_layers_and_up_sampling(train_series):
    # T > L makes darts up-sample the encoder outputs instead of keeping the last T
    f = BlockRNNForecaster(
        input_chunk_length=3,
        output_chunk_length=5,
        model="LSTM",
        n_rnn_layers=2,
        dropout=0.1,
        hidden_fc_sizes=(8,),
        n_epochs=1,
    ).fit(train_series[:4])
    assert f.network_.up_sampler is not None
    window = train_series[5][:3]
    assert np.abs(f.predict(window) - darts_predict(f, window)).max() < 1e-5


def test_same_random_state_same_model_and_no_files_left_behind(
    rnn, train_series, test_series, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    again = clone(rnn).fit(train_series, val_series=test_series)
    assert list(tmp_path.iterdir()) == []  # no darts_logs / lightning_logs in the cwd
    for (name, a), (_, b) in zip(
        rnn.network_.state_dict().items(), again.network_.state_dict().items(), strict=True
    ):
        assert np.array_equal(a.numpy(), b.numpy()), name


def test_max_samples_per_ts_caps_the_training_windows(train_series):
    f = BlockRNNForecaster(n_epochs=1, max_samples_per_ts=7).fit(train_series[:3])
    assert f.n_train_windows_ == 3 * 7


def test_clone_gives_an_unfitted_copy_with_the_same_params(rnn):
    copy = clone(rnn)
    assert copy.get_params() == rnn.get_params()
    with pytest.raises(NotFittedError):
        copy.predict(np.zeros((10, C), np.float32))


# -- misuse -------------------------------------------------------------------------


@pytest.mark.parametrize(
    "forecaster", [ZeroVelocityForecaster(), ConstantVelocityForecaster(), BlockRNNForecaster()]
)
def test_predict_before_fit_raises_not_fitted(forecaster):
    with pytest.raises(NotFittedError, match="not fitted yet"):
        forecaster.predict(np.zeros((10, C), np.float32))


def test_predict_with_the_wrong_number_of_features_names_both(rnn):
    with pytest.raises(SchemaError, match=f"10 frames of {C} features.*got 10 frames of 7"):
        rnn.predict(np.zeros((10, 7), np.float32))


def test_predict_with_the_wrong_window_length(rnn):
    with pytest.raises(SchemaError, match="got 9 frames"):
        rnn.predict(np.zeros((2, 9, C), np.float32))
    with pytest.raises(SchemaError, match=r"shape \(L, C\) or \(B, L, C\)"):
        rnn.predict(np.zeros(10, np.float32))


def test_predict_rejects_nan(rnn):
    window = np.zeros((10, C), np.float32)
    window[3, 1] = np.nan
    with pytest.raises(SchemaError, match="NaN"):
        rnn.predict(window)


def test_fit_rejects_series_of_different_widths_and_nan():
    good = lines(1)[0]
    with pytest.raises(SchemaError, match=r"series\[1\] has 3 features, expected 4"):
        ZeroVelocityForecaster().fit([good, good[:, :3]])
    bad = good.copy()
    bad[2, 2] = np.inf
    with pytest.raises(SchemaError, match=r"val_series\[0\] holds NaN"):
        ZeroVelocityForecaster().fit([good], val_series=[bad])
    with pytest.raises(ValueError, match="series is empty"):
        ZeroVelocityForecaster().fit([])


def test_block_rnn_fit_needs_one_series_of_l_plus_t_frames():
    with pytest.raises(ValueError, match="15 frames"):
        BlockRNNForecaster(n_epochs=1).fit(lines(3, n_frames=14))


def test_block_rnn_rejects_an_unknown_rnn_kind():
    with pytest.raises(ValueError, match="model must be one of"):
        BlockRNNForecaster(model="Transformer").fit(lines(2))


# -- scores --------------------------------------------------------------------------


def test_forecast_errors_match_a_direct_computation_and_skip_short_series():
    series = lines(3, n_frames=25, seed=3) + [lines(1, n_frames=12)[0]]  # the last is too short
    f = ZeroVelocityForecaster().fit(series)
    scores = forecast_errors(f, series, stride=2)
    errs = []
    for s in series[:3]:
        for start in range(0, len(s) - 15 + 1, 2):
            errs.append(f.predict(s[start : start + 10]) - s[start + 10 : start + 15])
    errs = np.array(errs, dtype=np.float64)  # (B, T, C)
    assert scores.n_windows == len(errs) == 3 * 6 and scores.n_series == 3
    assert scores.rmse == pytest.approx(np.sqrt(np.mean(errs**2)), rel=1e-6)
    assert scores.rmse_per_step == pytest.approx(np.sqrt(np.mean(errs**2, axis=(0, 2))), rel=1e-6)
    assert scores.rmse_per_group == {}  # not the full schema
    assert json.loads(json.dumps(scores.to_dict()))["n_windows"] == 18


def test_forecast_errors_per_schema_group():
    rng = np.random.default_rng(0)
    frames = np.full((20, N_FEATURES), 0.5, np.float32)
    blend = [FEATURE_COLUMNS.index(c) for c in GROUPS["blendshapes"]]
    frames[:, blend] = rng.random((20, len(blend)), dtype=np.float32)  # only the face moves
    scores = forecast_errors(ZeroVelocityForecaster().fit([frames]), [frames])
    assert set(scores.rmse_per_group) == {"pose", "face", "hands", "blendshapes"}
    assert scores.rmse_per_group["pose"] == scores.rmse_per_group["hands"] == 0.0
    assert scores.rmse_per_group["face"] == 0.0
    assert scores.rmse_per_group["blendshapes"] > 0.2
    # the total is the column-weighted mean of the groups
    total = scores.rmse_per_group["blendshapes"] ** 2 * len(blend) / N_FEATURES
    assert scores.rmse == pytest.approx(np.sqrt(total), rel=1e-6)


def test_forecast_errors_without_any_window():
    with pytest.raises(ValueError, match="15 frames"):
        forecast_errors(ZeroVelocityForecaster().fit(lines(1)), lines(2, n_frames=14))


# -- model folders -------------------------------------------------------------------


def test_saved_block_rnn_loads_back_with_identical_predictions(rnn, test_series, tmp_path):
    folder = save_forecaster(rnn, tmp_path / "fc", metrics={"rmse": 0.1})
    assert sorted(p.name for p in folder.iterdir()) == ["manifest.json", "weights.safetensors"]
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["kind"] == "forecaster" and manifest["method"] == "block_rnn"
    assert manifest["params"]["n_epochs"] == 10 and manifest["metrics"] == {"rmse": 0.1}
    back = load_forecaster(folder)
    assert isinstance(back, BlockRNNForecaster) and back.darts_model_ is None
    assert back.get_params() == rnn.get_params()
    assert back.train_loss_ == pytest.approx(rnn.train_loss_)
    windows = np.stack([s[i : i + 10] for s in test_series for i in (0, 30)])
    assert np.array_equal(back.predict(windows), rnn.predict(windows))


@pytest.mark.parametrize("cls", [ZeroVelocityForecaster, ConstantVelocityForecaster])
def test_saved_baseline_loads_back(cls, tmp_path):
    series = lines(2)
    f = cls(input_chunk_length=4, output_chunk_length=3).fit(series)
    back = load_forecaster(save_forecaster(f, tmp_path / "fc"))
    assert type(back) is cls and back.output_chunk_length == 3
    assert np.array_equal(back.predict(series[0][:4]), f.predict(series[0][:4]))


def test_loading_needs_neither_darts_nor_pickle(rnn, test_series, tmp_path):
    folder = save_forecaster(rnn, tmp_path / "fc")
    window = test_series[0][:10]
    np.save(tmp_path / "window.npy", window)
    code = (
        "import sys; sys.modules['darts'] = None\n"  # any `import darts` now fails
        "import numpy as np\n"
        "from sayhi.models import load_forecaster\n"
        f"f = load_forecaster({str(folder)!r})\n"
        f"window = np.load({str(tmp_path / 'window.npy')!r})\n"
        f"np.save({str(tmp_path / 'pred.npy')!r}, f.predict(window))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, timeout=120)
    assert np.array_equal(np.load(tmp_path / "pred.npy"), rnn.predict(window))


def test_loading_a_folder_of_another_schema_fails_clearly(rnn, tmp_path):
    folder = save_forecaster(rnn, tmp_path / "fc")
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["schema_id"] = "mediapipe-1682-000000000000"
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="trained on feature schema 'mediapipe-1682"):
        load_forecaster(folder)


def test_loading_a_folder_of_another_kind_fails_clearly(tmp_path):
    (tmp_path / "svc").mkdir()
    write_manifest(tmp_path / "svc", "action_classifier")
    with pytest.raises(
        ModelError, match="holds a 'action_classifier' model, expected 'forecaster'"
    ):
        load_forecaster(tmp_path / "svc")


def test_loading_without_or_with_wrong_weights_fails_clearly(rnn, tmp_path):
    folder = save_forecaster(rnn, tmp_path / "fc")
    (folder / "weights.safetensors").write_bytes(b"not safetensors")
    with pytest.raises(ModelError, match="differs from the file the model was saved with"):
        load_forecaster(folder)
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["files"] = file_hashes(folder)  # as if the manifest had been made for it
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="does not hold this forecaster's weights"):
        load_forecaster(folder)
    (folder / "weights.safetensors").unlink()
    with pytest.raises(ModelError, match="lacks 'weights.safetensors', listed in its manifest"):
        load_forecaster(folder)
    manifest["files"] = {}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="no weights file"):
        load_forecaster(folder)


def test_saving_an_unfitted_forecaster_writes_nothing(tmp_path):
    with pytest.raises(NotFittedError):
        save_forecaster(BlockRNNForecaster(), tmp_path / "fc")
    assert list(tmp_path.iterdir()) == []


def test_training_threads_are_restored_after_fit(train_series):
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        BlockRNNForecaster(n_epochs=1, n_threads=1).fit(train_series[:2])
        assert torch.get_num_threads() == 2
    finally:
        torch.set_num_threads(before)
