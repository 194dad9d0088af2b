"""Batches: resumable, one bad video never stops the rest; local pool and Dask."""

import shutil

import numpy as np
import pytest

from sayhi.data import DatasetInfo, DatasetWriter, open_dataset
from sayhi.errors import ConfigError, DatasetError
from sayhi.features import CheckOptions
from sayhi.features._batch import BatchEvents, BatchOptions, assign_ids, extract_batch


class Recorder(BatchEvents):
    def __init__(self):
        self.started_, self.progress_, self.finished_ = [], [], []

    def started(self, path, interaction_id):
        self.started_.append(path.name)

    def progress(self, path, done, total):
        self.progress_.append((path.name, done, total))

    def finished(self, report):
        self.finished_.append((report.path.name, report.status))


@pytest.fixture
def videos(tmp_path, short_clip):
    folder = tmp_path / "videos"
    folder.mkdir()
    shutil.copy(short_clip, folder / "a_good.mp4")
    (folder / "b_empty.mp4").write_bytes(b"")
    (folder / "c_text.mp4").write_text("not a video\n" * 50)
    return [folder / "a_good.mp4", folder / "b_empty.mp4", folder / "c_text.mp4"]


def test_bad_videos_are_reported_and_the_good_one_written(tmp_path, videos):
    out = tmp_path / "ds"
    events = Recorder()
    report = extract_batch(videos, out, events=events)
    status = {v.path.name: v.status for v in report.videos}
    assert status == {"a_good.mp4": "done", "b_empty.mp4": "failed", "c_text.mp4": "failed"}
    msgs = {v.path.name: v.message for v in report.videos}
    assert "b_empty.mp4' is empty" in msgs["b_empty.mp4"]
    assert "c_text.mp4' could not be opened" in msgs["c_text.mp4"]
    assert report.n_frames == 15 and report.detection_rates["face"] > 0.8
    assert any(name == "a_good.mp4" and done == 15 for name, done, _ in events.progress_)
    ds = open_dataset(out, require_labels=False)
    assert ds.ids == ["a_good"] and len(ds.interaction("a_good")) == 15
    assert sorted(events.finished_) == sorted(status.items())


def test_a_second_run_skips_finished_videos_and_redoes_half_done_ones(tmp_path, videos):
    out = tmp_path / "ds"
    good = videos[0]
    second = good.with_name("d_second.mp4")
    shutil.copy(good, second)
    extract_batch([good, second], out)
    # a crash while "d_second" was being written: its table never got renamed
    # into place and the manifest does not list it; a temporary file is left
    ds = open_dataset(out, require_labels=False)
    (ds.path_of("d_second")).unlink()
    manifest = (out / "manifest.csv").read_text().splitlines()
    (out / "manifest.csv").write_text("\n".join(m for m in manifest if "d_second" not in m) + "\n")
    stale = out / "interactions" / ".d_second.parquet.x1y2.tmp"
    stale.write_bytes(b"half")
    report = extract_batch([good, second], out)
    assert [v.status for v in report.videos] == ["skipped", "done"]
    assert not stale.exists()
    assert open_dataset(out, require_labels=False).ids == ["a_good", "d_second"]


def test_same_file_names_in_two_folders_get_distinct_ids(tmp_path):
    a, b = tmp_path / "x" / "clip.mp4", tmp_path / "y" / "clip.mp4"
    ids = assign_ids([a, b, tmp_path / "other.mp4"])
    assert ids[2] == "other" and ids[0] != ids[1] and all(i.startswith("clip-") for i in ids[:2])
    assert assign_ids([a, b, tmp_path / "other.mp4"]) == ids  # stable across runs


def test_an_id_taken_by_another_video_is_not_overwritten(tmp_path, videos):
    out = tmp_path / "ds"
    extract_batch([videos[0]], out)
    other = tmp_path / "elsewhere" / "a_good.mp4"
    other.parent.mkdir()
    shutil.copy(videos[0], other)
    report = extract_batch([other], out)
    assert report.videos[0].status == "failed" and "is taken by" in report.videos[0].message


def test_failing_checks_reject_a_video_with_reasons(tmp_path, videos):
    # the clip is a close-up in a car: hips are never visible, he is near
    report = extract_batch(videos[:1], tmp_path / "ds", BatchOptions(checks=CheckOptions()))
    v = report.videos[0]
    assert v.status == "rejected"
    assert "fully_visible" in v.message and "entrance_at_start" in v.message
    assert "single_user" not in v.message
    assert {c.name: c.passed for c in v.checks}["single_user"]
    assert not (tmp_path / "ds").exists()  # a new folder that got nothing is not left behind


def test_a_failed_run_leaves_a_new_folder_absent_and_an_existing_one_as_it_was(tmp_path):
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video")
    report = extract_batch([bad], tmp_path / "new")
    assert report.videos[0].status == "failed" and not (tmp_path / "new").exists()
    old = tmp_path / "old"
    old.mkdir()
    DatasetWriter(old, DatasetInfo(name="x", description="made before"))  # an empty dataset
    before = sorted((p.name, p.read_bytes()) for p in old.rglob("*") if p.is_file())
    assert [n for n, _ in before] == ["info.json", "manifest.csv"]
    assert extract_batch([bad], old).videos[0].status == "failed"
    assert sorted((p.name, p.read_bytes()) for p in old.rglob("*") if p.is_file()) == before


def test_resuming_into_a_folder_that_is_not_a_dataset(tmp_path, videos):
    out = tmp_path / "ds"
    out.mkdir()
    (out / "info.json").write_text("{broken")
    with pytest.raises(DatasetError, match="cannot resume into"):
        extract_batch(videos[:1], out)


def test_local_process_pool(tmp_path, videos):
    shutil.copy(videos[0], videos[0].with_name("e_copy.mp4"))
    inputs = [*videos, videos[0].with_name("e_copy.mp4")]
    events = Recorder()
    report = extract_batch(inputs, tmp_path / "ds", BatchOptions(workers=2), events=events)
    assert [v.status for v in report.videos] == ["done", "failed", "failed", "done"]
    assert any(p[0] == "e_copy.mp4" for p in events.progress_)
    ds = open_dataset(tmp_path / "ds", require_labels=False)
    a, e = ds.interaction("a_good"), ds.interaction("e_copy")
    np.testing.assert_allclose(a.features, e.features, atol=1e-5)


def test_dask_local_cluster(tmp_path, videos):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None
    ) as cluster:
        events = Recorder()
        opts = BatchOptions(scheduler=cluster.scheduler_address)
        report = extract_batch(videos, tmp_path / "ds", opts, events=events)
        assert [v.status for v in report.videos] == ["done", "failed", "failed"]
        assert "is empty" in report.videos[1].message
        assert any(p[0] == "a_good.mp4" for p in events.progress_)
        again = extract_batch(videos, tmp_path / "ds", opts)
        assert [v.status for v in again.videos] == ["skipped", "failed", "failed"]
    ds = open_dataset(tmp_path / "ds", require_labels=False)
    assert ds.ids == ["a_good"] and len(ds.interaction("a_good")) == 15


def test_unreachable_scheduler_is_one_clear_error(tmp_path, videos, monkeypatch):
    pytest.importorskip("distributed")
    import sayhi.features._batch as batch

    monkeypatch.setattr(batch, "_DASK_CONNECT_TIMEOUT", "1s")
    with pytest.raises(ConfigError, match="could not connect to the Dask scheduler"):
        extract_batch(videos[:1], tmp_path / "ds", BatchOptions(scheduler="tcp://127.0.0.1:9"))


def test_workers_must_be_positive():
    with pytest.raises(ConfigError, match="workers"):
        BatchOptions(workers=0)
