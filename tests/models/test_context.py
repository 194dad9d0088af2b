"""The window classifier's context features: stream = batch, long-window features, old folders."""

import json

import numpy as np
import pytest

from sayhi.models import ContextOptions, WindowOptions, fit_window_classifier
from sayhi.models._context import (
    MOUTH_BLENDSHAPES,
    ContextState,
    base_rows,
    context_features,
)
from sayhi.simulate import SimulationOptions, simulate
from sayhi.timing import CommitRule, WindowPolicy, load_policy, save_window_policy

K = 3  # PCA components of the synthetic base rows
JAW, CLOSE, FUNNEL, GAP = K, K + 1, K + 2, K + len(MOUTH_BLENDSHAPES)
TURN, FACE, DIST = GAP + 1, GAP + 2, -1
LONG = slice(-10, None)  # the long-window features: 4 max, 4 movement, jaw since close, looking


@pytest.fixture(scope="module")
def sim():
    return list(simulate(SimulationOptions(n_interactions=8, n_test=2, seed=5)))


def _pca(rows: np.ndarray, k: int = 5) -> tuple[np.ndarray, np.ndarray]:
    mean = rows.mean(axis=0).astype(np.float32)
    _, _, vt = np.linalg.svd(rows[::7] - mean, full_matrices=False)
    return mean, vt[:k].astype(np.float32)


@pytest.mark.parametrize("long_window", [0, 1, 30])
def test_streamed_rows_give_the_batch_features_bit_for_bit(sim, long_window):
    mean, comps = _pca(np.concatenate([i.features for i in sim]))
    options = ContextOptions(long_window=long_window)
    for inter in sim[:3]:
        batch = context_features(inter.features, mean, comps, options)
        state = ContextState(len(comps), options)
        stream = np.stack([state.update(base_rows(row, mean, comps)[0]) for row in inter.features])
        assert np.array_equal(stream, batch)
        assert batch.shape[1] == state.n_features == 3 * (5 + 22) + 7 + (10 if long_window else 0)


def _base(n: int, face: np.ndarray, jaw: np.ndarray, turn: float = 0.0) -> np.ndarray:
    """Synthetic base rows (n, K + 22): close (1 m), mouth signals equal to ``jaw``."""
    b = np.zeros((n, K + len(MOUTH_BLENDSHAPES) + 6))
    b[:, [JAW, CLOSE, FUNNEL, GAP]] = jaw[:, None]
    b[:, TURN], b[:, FACE], b[:, DIST] = turn, face, 1.0
    return b


def _stream(base: np.ndarray, long_window: int = 8) -> np.ndarray:
    state = ContextState(K, ContextOptions(long_window=long_window))
    return np.stack([state.update(b) for b in base])


def test_mouth_moving_only_without_a_face_is_no_movement():
    rng = np.random.default_rng(0)
    face = np.tile([1.0] * 4 + [0.0] * 3, 6)  # runs of face frames and of frames without one
    # still mouth while a face is seen, noise (and a jump to it) in the frames without one
    jaw = np.where(face > 0, 0.3, rng.uniform(0, 1, len(face)))
    feats = _stream(_base(len(face), face, jaw))[:, LONG]
    assert np.all(feats[:, 4:9] == 0)  # movement over the long window and since close
    assert np.all(feats[:, :4] >= 0.3)  # the maxima still see the signals
    moving = _stream(_base(len(face), face, np.where(face > 0, rng.uniform(0, 1, len(face)), 0)))
    assert np.all(moving[10:, LONG][:, 4:9] > 0)  # the same face frames, moving: movement


def test_looking_share_counts_detected_faces_turned_less_than_the_limit():
    face = np.array([1.0, 1.0, 0.0, 1.0])
    looking = _stream(_base(4, face, np.zeros(4), turn=0.05), long_window=4)[:, -1]
    assert np.allclose(looking, [1.0, 1.0, 2 / 3, 3 / 4])
    away = _stream(_base(4, face, np.zeros(4), turn=-0.3), long_window=4)[:, -1]
    assert np.all(away == 0)


def test_jaw_movement_since_close_is_zero_until_the_visitor_is_close():
    jaw = np.array([0.0, 0.4, 0.0, 0.4, 0.2, 0.2, 0.4])
    base = _base(len(jaw), np.ones(len(jaw)), jaw)
    base[:3, DIST] = 4.0  # far for three frames, close from frame 3 on
    since = _stream(base)[:, -2]
    assert np.allclose(since, [0, 0, 0, 0, 0.2, 0.1, 0.4 / 3])


def test_folders_without_long_window_load_with_none_and_score_as_before(tmp_path, sim):
    options = WindowOptions(n_components=4, max_iter=5, frame_step=4, pca_frames=400,
                            context=ContextOptions(long_window=0))  # fmt: skip
    model = fit_window_classifier([i for i in sim if i.meta["split"] == "train"], options)
    folder = save_window_policy(WindowPolicy(model, CommitRule()), tmp_path / "p")
    manifest = json.loads((folder / "manifest.json").read_text())
    del manifest["window"]["context"]["long_window"]  # as written before it existed
    (folder / "manifest.json").write_text(json.dumps(manifest))
    loaded = load_policy(folder).classifier
    assert loaded.options.context.long_window == 0
    assert loaded.state().n_features == model.state().n_features
    x = sim[0].features
    assert np.array_equal(loaded.scores(x), model.scores(x))
