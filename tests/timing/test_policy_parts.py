"""A model knows the feature parts it was trained with: absent ones stay absent, missing
ones are refused (issue 22: feature columns as data)."""

import dataclasses
import json

import numpy as np
import pytest

from sayhi.data import DatasetInfo, open_dataset, write_dataset
from sayhi.errors import ModelError
from sayhi.models import WindowOptions, fit_window_classifier, read_manifest
from sayhi.schema import AUDIO_SLICE, N_FEATURES, PART, SCHEMA_ID
from sayhi.simulate import SIMULATED_SCHEMA_ID, SimulationOptions, simulate
from sayhi.timing import (
    TimingClassifier,
    WindowPolicy,
    check_policy_parts,
    load_policy,
    save_window_policy,
)

SMALL = WindowOptions(n_components=6, max_iter=8, frame_step=4, pca_frames=500)


@pytest.fixture(scope="module")
def sim():
    return list(simulate(SimulationOptions(n_interactions=8, n_test=2, seed=4)))


def _with_audio(inter, seed):
    """The interaction with a voice probability in its audio part (flag True)."""
    x = inter.features.copy()
    rng = np.random.default_rng(seed)
    x[:, AUDIO_SLICE] = rng.uniform(0.01, 1.0, (len(x), AUDIO_SLICE.stop - AUDIO_SLICE.start))
    det = inter.detected.copy()
    det[:, -1] = True
    return dataclasses.replace(inter, features=x, detected=det)


def test_a_policy_trained_without_audio_says_so_and_runs_on_older_datasets(sim, tmp_path):
    train = [i for i in sim if i.meta["split"] == "train"]
    folder = save_window_policy(WindowPolicy(fit_window_classifier(train, SMALL)), tmp_path / "p")
    manifest = read_manifest(folder, None)
    assert manifest["schema_id"] == SCHEMA_ID and "audio" not in manifest["parts"]
    assert manifest["parts"] == ["pose", "face", "left_hand", "right_hand", "blendshapes"]
    data = write_dataset(tmp_path / "sim", sim, DatasetInfo(schema_id=SIMULATED_SCHEMA_ID))
    ds = open_dataset(data, notice=None)
    policy = load_policy(folder)
    check_policy_parts(policy, ds.parts, str(folder), "the dataset")  # no error
    # its audio columns are read as absent: rows with a voice in them decide the same
    inter = sim[-1]
    loud = _with_audio(inter, 0)
    assert np.array_equal(policy.run(loud.features).scores, policy.run(inter.features).scores)
    policy.reset()
    a = [policy.step(r).scores for r in loud.features]
    policy.reset()
    b = [policy.step(r).scores for r in inter.features]
    assert np.array_equal(a, b)


def test_a_policy_trained_with_audio_is_refused_on_data_without_it_naming_the_part(sim, tmp_path):
    train = [_with_audio(i, k) for k, i in enumerate(sim) if i.meta["split"] == "train"]
    model = fit_window_classifier(train, SMALL)
    assert model.parts == tuple(PART)
    folder = save_window_policy(WindowPolicy(model), tmp_path / "p")
    policy = load_policy(folder)
    older = open_dataset(write_dataset(tmp_path / "old", sim,
                                       DatasetInfo(schema_id=SIMULATED_SCHEMA_ID)), notice=None)  # fmt: skip
    with pytest.raises(ModelError, match=r"trained with the feature part 'audio', which the "
                                         r"dataset lacks"):  # fmt: skip
        check_policy_parts(policy, older.parts, str(folder), "the dataset")
    full = open_dataset(write_dataset(tmp_path / "new", train, DatasetInfo()))
    check_policy_parts(policy, full.parts, str(folder), "the dataset")  # positive control
    # and it does read the audio part: the same rows without it score differently
    inter = train[0]
    quiet = inter.features.copy()
    quiet[:, AUDIO_SLICE] = 0
    assert not np.array_equal(policy.run(inter.features).scores, policy.run(quiet).scores)


class _Rows:
    """A scorer that keeps what it was given."""

    def __init__(self):
        self.seen = []

    def __call__(self, x):
        self.seen.append(np.array(x))
        return np.full((len(x), 3), 1 / 3)


class _Still:
    input_chunk_length, output_chunk_length = 2, 1

    def predict(self, w):
        return w[:, -1:]


@pytest.mark.parametrize("parts, audio_seen", [(tuple(PART), True),
                                               (tuple(p for p in PART if p != "audio"), False)])  # fmt: skip
def test_the_papers_pipeline_reads_the_parts_it_was_trained_with(parts, audio_seen):
    scorer = _Rows()
    clf = TimingClassifier(_Still(), scorer, parts=parts)
    rows = np.full((4, N_FEATURES), 0.5, np.float32)
    for r in rows:
        clf.step(r)
    clf.raw_scores(rows)
    assert all(s[:, AUDIO_SLICE].any() == audio_seen for s in scorer.seen)
    assert all(s[:, : AUDIO_SLICE.start].all() for s in scorer.seen)


def test_a_model_of_the_schema_before_the_parts_is_refused_saying_why(sim, tmp_path):
    train = [i for i in sim if i.meta["split"] == "train"]
    folder = save_window_policy(WindowPolicy(fit_window_classifier(train, SMALL)), tmp_path / "p")
    manifest = json.loads((folder / "manifest.json").read_text())
    manifest["schema_id"] = SIMULATED_SCHEMA_ID  # what every model before the audio part had
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="from before the feature part.s. audio.*retrain"):
        load_policy(folder)
    manifest["schema_id"], manifest["parts"] = SCHEMA_ID, ["pose", "voice"]
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="unknown feature part.*'voice'"):
        load_policy(folder)
