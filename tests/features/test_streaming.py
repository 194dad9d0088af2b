"""Extraction streams its rows: nothing half-written, no temporary left, memory flat."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from sayhi.data import DatasetInfo, DatasetWriter, Interaction, open_dataset
from sayhi.errors import DatasetError
from sayhi.features._batch import extract_batch
from sayhi.schema import N_FEATURES, PARTS


def _files(folder: Path) -> list[tuple[str, bytes]]:
    return sorted((str(p.relative_to(folder)), p.read_bytes()) for p in folder.rglob("*")
                  if p.is_file())  # fmt: skip


def _rows(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    feats = rng.random((n, N_FEATURES), dtype=np.float32)
    return feats, np.array(["wait"] * n, dtype=object), rng.random((n, len(PARTS))) > 0.5


@pytest.fixture
def spools(tmp_path, monkeypatch):
    """Extraction's temporary row files go here, so a test can see them."""
    folder = tmp_path / "tmpdir"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def test_a_table_streamed_in_pieces_reads_back_as_one_written_whole(tmp_path):
    feats, labels, det = _rows(300)
    writer = DatasetWriter(tmp_path / "ds", DatasetInfo())
    with writer.table("streamed", {"split": "train"}) as table:
        for a in range(0, 300, 128):
            table.write(feats[a : a + 128], labels[a : a + 128], det[a : a + 128])
    writer.add(Interaction("whole", feats, labels, np.arange(300) / 10, {"split": "train"}, det))
    path = tmp_path / "ds" / "interactions" / "streamed.parquet"
    assert pq.ParquetFile(path).metadata.num_row_groups == 3  # written as it came
    ds = open_dataset(tmp_path / "ds")
    a, b = ds.interaction("streamed"), ds.interaction("whole")
    np.testing.assert_array_equal(a.features, b.features)
    np.testing.assert_array_equal(a.detected, b.detected)
    np.testing.assert_array_equal(a.timestamps, b.timestamps)
    assert list(a.labels) == list(b.labels) and len(a) == 300


def test_a_table_failing_halfway_leaves_a_new_folder_absent_and_an_old_one_as_it_was(tmp_path):
    feats, labels, det = _rows(40)
    new = tmp_path / "new"
    writer = DatasetWriter(new, DatasetInfo())
    with pytest.raises(DatasetError, match="NaN or infinite"):
        with writer.table("x", {}) as table:
            table.write(feats[:20], labels[:20], det[:20])
            bad = feats[20:].copy()
            bad[0, 0] = np.nan
            table.write(bad, labels[20:], det[20:])
    writer.discard()
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no folder, no hidden stage
    old = tmp_path / "old"
    writer = DatasetWriter(old, DatasetInfo())
    writer.add(Interaction("kept", feats, labels, np.arange(40) / 10, {}, det))
    before = _files(old)
    with pytest.raises(RuntimeError):
        with DatasetWriter(old, DatasetInfo()).table("kept", {}) as table:
            table.write(feats[:20] * 0, labels[:20], det[:20])
            raise RuntimeError("the video broke")
    with pytest.raises(DatasetError, match="at least 10"):  # too short: refused at the end
        with DatasetWriter(old, DatasetInfo()).table("short", {}) as table:
            table.write(feats[:5], labels[:5], det[:5])
    assert _files(old) == before and len(before) == 3  # info, manifest, the table


_KILLED_WRITER = """
import os, signal, sys
import numpy as np
from sayhi.data import DatasetInfo, DatasetWriter
from sayhi.schema import N_FEATURES, PARTS
writer = DatasetWriter(sys.argv[1], DatasetInfo())
with writer.table("x", {}, require_labels=False) as table:
    for _ in range(3):
        table.write(np.zeros((50, N_FEATURES), np.float32), [None] * 50, np.zeros((50, len(PARTS)), bool))
    if sys.argv[2] == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
"""


@pytest.mark.parametrize("how", ["kill", "finish"])
def test_a_killed_extraction_leaves_no_dataset_at_a_new_out(tmp_path, how):
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2] / "src")}
    proc = subprocess.run([sys.executable, "-c", _KILLED_WRITER, str(out), how], env=env)
    if how == "kill":  # killed with 150 rows written: nothing at --out
        assert proc.returncode == -signal.SIGKILL and not out.exists()
    else:  # the positive control: the same writer, not killed, leaves the dataset
        assert proc.returncode == 0
        assert open_dataset(out, require_labels=False).interaction("x").features.shape == (
            150, N_FEATURES,
        )  # fmt: skip


def test_an_extraction_leaves_no_temporary_rows_behind(tmp_path, short_clip, spools):
    out = tmp_path / "ds"
    report = extract_batch([short_clip], out)
    assert report.videos[0].status == "done", report.videos[0].message
    assert list(spools.iterdir()) == []  # the spooled rows were removed
    assert sorted(p.name for p in out.rglob("*")) == [
        "info.json", "interactions", "manifest.csv", "short.parquet",
    ]  # fmt: skip
    assert open_dataset(out, require_labels=False).interaction("short").detected[:, 0].any()


def test_a_run_whose_only_video_fails_late_leaves_nothing(tmp_path, short_clip, spools):
    def labeler(path, times):  # extraction done, then the labels do not fit
        return ["wait"] * (len(times) - 1)

    out = tmp_path / "ds"
    report = extract_batch([short_clip], out, labeler=labeler)
    assert report.videos[0].status == "failed" and "labeler gave" in report.videos[0].message
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["tmpdir"]
    assert list(spools.iterdir()) == []


_MEASURE = """
import json, resource, sys
from pathlib import Path
from sayhi.features._batch import extract_batch
report = extract_batch([Path(sys.argv[1])], Path(sys.argv[2]))
v = report.videos[0]
print(json.dumps({"status": v.status, "message": v.message, "n_frames": v.n_frames,
                  "peak_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


def _looped_video(path: Path, frames: list, seconds: float) -> Path:
    import cv2

    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 10.0, (w, h))
    for k in range(int(seconds * 10)):
        cycle, i = divmod(k, len(frames))
        writer.write(cv2.cvtColor(frames[i if cycle % 2 == 0 else -1 - i], cv2.COLOR_RGB2BGR))
    writer.release()
    return path


def _peak_mb(video: Path, out: Path) -> tuple[float, int]:
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).parents[2] / "src"),
           "OMP_NUM_THREADS": "1"}  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", _MEASURE, str(video), str(out)], env=env,
                          capture_output=True, text=True, check=True)  # fmt: skip
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["status"] == "done", got["message"]
    return got["peak_kb"] / 1024, got["n_frames"]


@pytest.mark.slow
def test_memory_of_a_ten_minute_extraction_is_flat(tmp_path, clip, clip_frames):
    """Peak RSS of 10 min (6,000 frames of a real person, the carphone clip played
    back and forth) against 10 s: before streaming the rows alone were ~80 MB more."""
    frames = clip_frames(clip)
    short = _looped_video(tmp_path / "short.mp4", frames, 10)
    long = _looped_video(tmp_path / "long.mp4", frames, 600)
    short_mb, n_short = _peak_mb(short, tmp_path / "ds-short")
    long_mb, n_long = _peak_mb(long, tmp_path / "ds-long")
    assert n_short == 100 and n_long == 6000
    print(f"peak RSS: 10 s {short_mb:.1f} MB, 10 min {long_mb:.1f} MB")
    assert long_mb - short_mb <= 20.0
