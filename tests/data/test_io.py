import json

import numpy as np
import pandas as pd
import pytest

from sayhi.data import DatasetInfo, assign_splits, class_distribution, open_dataset, write_dataset
from sayhi.errors import DatasetError
from sayhi.schema import N_FEATURES


def test_written_dataset_reads_back_exactly(tmp_path, interactions):
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo(name="t"))
    ds = open_dataset(root)
    assert len(ds) == 8 and ds.split_ids("test") == ["int-000", "int-001"]
    back = ds.interaction("int-003")
    assert np.array_equal(back.features, interactions[3].features)
    assert list(back.labels) == list(interactions[3].labels)
    assert back.meta["opener"] == "robot" and back.meta["n_frames"] == 40
    X, y, groups = ds.arrays("train")
    assert X.shape == (6 * 40, N_FEATURES) and set(groups) == {f"int-{k:03d}" for k in range(2, 8)}


def test_failed_write_leaves_nothing(tmp_path, interactions):
    bad = interactions[0]
    bad.labels[3] = "greet"
    with pytest.raises(DatasetError, match="unknown label"):
        write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    assert list(tmp_path.iterdir()) == []


def test_open_lists_every_problem_in_one_error(tmp_path, interactions):
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    (root / "interactions" / "int-002.parquet").unlink()
    (root / "interactions" / "int-004.parquet").write_bytes(b"not parquet")
    t = pd.read_parquet(root / "interactions" / "int-005.parquet")
    t.loc[3, "label"] = None
    t.loc[4, "label"] = "hello"
    t.drop(columns=["bs_jawOpen"]).to_parquet(root / "interactions" / "int-005.parquet")
    with pytest.raises(DatasetError) as err:
        open_dataset(root)
    msg = str(err.value)
    assert "5 problem(s)" in msg and "\n" not in msg
    assert "int-002.parquet' is missing" in msg
    assert "int-004.parquet' is corrupt" in msg
    assert "missing column(s) bs_jawOpen" in msg
    assert "1 frame(s) with no label" in msg and "unknown label(s) ['hello']" in msg


def test_short_interaction_and_foreign_schema_are_rejected(tmp_path, interactions):
    root = write_dataset(tmp_path / "ds", interactions, DatasetInfo())
    info = json.loads((root / "info.json").read_text())
    info["schema_id"] = "mediapipe-1682-other"
    (root / "info.json").write_text(json.dumps(info))
    t = pd.read_parquet(root / "interactions" / "int-001.parquet").iloc[:7]
    t.to_parquet(root / "interactions" / "int-001.parquet")
    with pytest.raises(DatasetError) as err:
        open_dataset(root)
    assert "schema_id is 'mediapipe-1682-other'" in str(err.value)
    assert "7 frame(s), an interaction needs at least 10" in str(err.value)


def test_splits_are_by_interaction_and_gender_balanced():
    rng = np.random.default_rng(1)
    manifest = pd.DataFrame(
        {
            "interaction_id": [f"i{k}" for k in range(201)],
            "gender": ["female"] * 88 + ["male"] * 113,
            "opener": rng.choice(["user", "robot"], 201, p=[0.59, 0.41]),
        }
    )
    splits = assign_splits(manifest, 22, seed=3)
    test = manifest[manifest["interaction_id"].map(splits) == "test"]
    assert len(test) == 22 and (test["gender"] == "female").sum() == 11
    assert assign_splits(manifest, 22, seed=3) == splits
    assert 10 <= (test["opener"] == "user").sum() <= 16


def test_class_distribution_counts_frames_per_split(interactions):
    dist = class_distribution(
        {
            "train": [i.labels for i in interactions[2:]],
            "test": [i.labels for i in interactions[:2]],
        }
    )
    assert dist.counts.loc["instances", "total"] == 320
    assert dist.counts.loc["wait", "test"] == 40
    assert dist.n_interactions == {"train": 6, "test": 2, "total": 8}


def test_written_files_get_the_users_usual_mode_not_mkstemps_0600(tmp_path, interactions):
    import os
    import stat

    umask = os.umask(0)
    os.umask(umask)
    root = write_dataset(tmp_path / "ds", interactions[:2], DatasetInfo())
    for path in (root, root / "manifest.csv", root / "interactions" / "int-000.parquet"):
        mode = stat.S_IMODE(path.stat().st_mode)
        expected = (0o777 if path.is_dir() else 0o666) & ~umask
        assert mode == expected, (path, oct(mode))
