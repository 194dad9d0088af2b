"""Many videos → one dataset: resumable, fault-tolerant, serial, local or on Dask.

Every video is one task (:func:`_run_one`). Tasks run in this process
(``workers=1``), in a pool of local processes (``workers=N``) or on a Dask
cluster (``scheduler="tcp://host:8786"``); they send progress through a
queue and return their :class:`VideoExtraction` (or an error message) to this
process, the only one that writes the dataset, so the manifest has one writer
and cluster nodes need no shared output folder (they do need to read the videos).
A local process hands over its temporary file of rows with the result; a Dask
task, on another machine, sends the rows themselves.

Resuming: a video whose interaction is already in the dataset's manifest (same
id, same source file) is skipped. A video interrupted halfway left nothing in
the dataset (every write is atomic), so it is simply done again.
"""

from __future__ import annotations

import hashlib
import queue as queue_mod
import re
import time
import uuid
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

from sayhi.data import DatasetInfo, DatasetWriter, open_dataset
from sayhi.errors import ConfigError, DatasetError, SayhiError
from sayhi.features._checks import CheckOptions, CheckResult, run_checks_on
from sayhi.features._options import BatchOptions
from sayhi.features._pipeline import (
    Labeler,
    VideoExtraction,
    VideoOptions,
    extract_video,
    interaction_id_for,
    parse_source,
)
from sayhi.features._row import EXTRACTED_SCHEMA_ID
from sayhi.schema import PARTS

__all__ = ["BatchOptions", "BatchReport", "VideoReport", "extract_batch", "assign_ids"]

#: Progress messages are sent every this many frames (a Dask queue costs a round trip).
_PROGRESS_EVERY = 5

#: How long to wait for a Dask scheduler before giving up.
_DASK_CONNECT_TIMEOUT = "10s"


@dataclass(frozen=True)
class VideoReport:
    """What happened to one video: ``status`` is done, skipped, rejected or failed.

    ``interaction_id`` is the video's id; ``interaction_ids`` the interactions
    written (``<id>`` or, with ``--people all``, ``<id>-p1``, ``<id>-p2``, ...).
    """

    path: Path
    interaction_id: str
    status: str
    message: str = ""
    n_frames: int = 0
    detection_rates: dict = field(default_factory=dict)
    elapsed_s: float = 0.0
    checks: tuple[CheckResult, ...] = ()
    ms_per_frame: dict = field(default_factory=dict)
    interaction_ids: tuple[str, ...] = ()


@dataclass(frozen=True)
class BatchReport:
    """The whole batch: one report per video, in input order."""

    out: Path
    videos: tuple[VideoReport, ...]
    elapsed_s: float

    @property
    def counts(self) -> dict[str, int]:
        c = Counter(v.status for v in self.videos)
        return {s: c.get(s, 0) for s in ("done", "skipped", "rejected", "failed")}

    @property
    def n_frames(self) -> int:
        return sum(v.n_frames for v in self.videos if v.status == "done")

    @property
    def detection_rates(self) -> dict[str, float]:
        """Per part, the fraction of frames (of videos done now) it was found in."""
        done = [v for v in self.videos if v.status == "done" and v.n_frames]
        total = sum(v.n_frames for v in done)
        if not total:
            return {p: 0.0 for p in PARTS}
        return {p: sum(v.detection_rates[p] * v.n_frames for v in done) / total for p in PARTS}


class BatchEvents:
    """Callbacks of a running batch (the CLI draws progress bars with them); no-ops here."""

    def started(self, path: Path, interaction_id: str) -> None: ...

    def progress(self, path: Path, done: int, total: int) -> None: ...

    def finished(self, report: VideoReport) -> None: ...


def assign_ids(paths: Sequence[Path]) -> list[str]:
    """Interaction ids for a batch: the file stem, plus a path hash where stems collide.

    Deterministic for the same set of inputs, so a resumed batch finds its ids.
    """
    stems = [interaction_id_for(p) for p in paths]
    count = Counter(stems)
    out = []
    for p, s in zip(paths, stems, strict=True):
        if count[s] > 1:
            digest = hashlib.sha1(str(Path(p).resolve()).encode()).hexdigest()[:8]
            s = f"{s}-{digest}"
        out.append(s)
    return out


def _run_one(
    path: Path,
    interaction_id: str,
    options: VideoOptions,
    labeler: Labeler | None,
    sink,
    portable: bool = False,
) -> tuple[str, VideoExtraction | str]:
    """One task: extract a video; never raises, so one bad video cannot stop a batch.

    ``portable``: the rows travel in the result, not in a temporary file (a
    Dask worker's files are on another machine).
    """

    def progress(done: int, total: int) -> None:
        if sink is not None and (done == 1 or done % _PROGRESS_EVERY == 0):
            sink.put((str(path), done, total))

    try:
        result = extract_video(
            path, options, interaction_id=interaction_id, labeler=labeler, on_progress=progress
        )
        if portable:
            result.spool.to_memory()
        return "ok", result
    except SayhiError as exc:
        return "error", str(exc)
    except Exception as exc:  # a library failing on odd input: report, go on
        return "error", f"'{path}': unexpected {type(exc).__name__}: {exc}"


def _existing_sources(out: Path) -> dict[str, str]:
    if not (out / "info.json").is_file():
        return {}
    try:
        ds = open_dataset(out, check_tables=False, require_labels=False)
    except DatasetError as exc:
        raise DatasetError(f"cannot resume into '{out}': {exc}") from exc
    return dict(zip(ds.manifest["interaction_id"], ds.manifest["source"].astype(str), strict=True))


def _written_as(existing: dict[str, str], iid: str) -> str | None:
    """The manifest id under which a video's id is already there (itself or ``<id>-pN``)."""
    if iid in existing:
        return iid
    return next((k for k in existing if re.fullmatch(re.escape(iid) + r"-p[0-9]+", k)), None)


def _remove_stale_temporaries(out: Path) -> None:
    # A process killed while writing leaves its temporary file (never a
    # half-written table: tables only appear by rename); tidy them away.
    for tmp in [*out.glob(".*.parquet.*.tmp"), *(out / "interactions").glob(".*.tmp")]:
        tmp.unlink(missing_ok=True)


def extract_batch(
    inputs: Sequence[Path],
    out: Path,
    options: BatchOptions = BatchOptions(),
    *,
    labeler: Labeler | None = None,
    events: BatchEvents | None = None,
) -> BatchReport:
    """Extract videos into the dataset at ``out`` (created or resumed).

    Parameters
    ----------
    inputs : sequence of Path
        Video files (see :func:`sayhi.features.video.find_videos` for folders).
    out : Path
        Dataset folder.
    options : BatchOptions
    labeler : Labeler, optional
        Labels per frame; must be picklable for ``workers > 1`` or Dask.
    events : BatchEvents, optional

    Returns
    -------
    BatchReport

    A new ``out`` into which nothing was written (every video failed or was
    rejected, or the run was interrupted first) is removed again; an
    existing one is left as it was.

    Raises
    ------
    DatasetError
        If ``out`` holds something that is not a dataset of this schema.
    """
    events = events or BatchEvents()
    t0 = time.perf_counter()
    out = Path(out)
    paths = [Path(p) for p in inputs]
    ids = assign_ids(paths)
    existing = _existing_sources(out)
    # a new --out only appears with its first interaction (DatasetWriter)
    writer = DatasetWriter(out, DatasetInfo(name=options.name, description="sayhi extract",
                                            schema_id=EXTRACTED_SCHEMA_ID))  # fmt: skip
    _remove_stale_temporaries(out)
    try:
        reports = _run_batch(paths, ids, out, existing, writer, options, labeler, events)
    finally:
        writer.discard()  # the hidden folder of a new --out that got nothing
    return BatchReport(out, tuple(reports[i] for i in range(len(paths))), time.perf_counter() - t0)


def _run_batch(
    paths: list[Path], ids: list[str], out: Path, existing: dict, writer: DatasetWriter,
    options: BatchOptions, labeler, events: BatchEvents,
) -> dict[int, VideoReport]:  # fmt: skip
    """Skip what is there, extract the rest: the report of each input, by index."""

    reports: dict[int, VideoReport] = {}
    todo = []
    for i, (path, iid) in enumerate(zip(paths, ids, strict=True)):
        have = _written_as(existing, iid)
        if have is not None:
            prev = parse_source(existing[have])[0]
            if prev == path.resolve():
                reports[i] = VideoReport(path, iid, "skipped", "already in the dataset")
                events.finished(reports[i])
                continue
            reports[i] = VideoReport(
                path, iid, "failed",
                f"'{path}': interaction id {iid!r} is taken by '{prev}' in '{out}'; "
                "rename the video or extract into another folder",
            )  # fmt: skip
            events.finished(reports[i])
            continue
        todo.append(i)

    def finish(i: int, status: str, payload) -> None:
        path, iid = paths[i], ids[i]
        if status == "error":
            reports[i] = VideoReport(path, iid, "failed", str(payload))
        else:
            split = options.video.people == "all"
            try:
                reports[i] = _write(writer, iid, payload, options.checks, split)
            finally:
                payload.close()  # its rows on disk
        events.finished(reports[i])

    runner = _run_dask if options.scheduler else (_run_pool if options.workers > 1 else _run_here)
    runner([(i, paths[i], ids[i]) for i in todo], options, labeler, events, finish)
    return reports


def _write(
    writer: DatasetWriter,
    iid: str,
    result: VideoExtraction,
    checks: CheckOptions | None,
    split: bool,
) -> VideoReport:
    """Check and write a video's interaction(s); ``split``: one per person (``--people all``)."""
    common = dict(
        n_frames=result.n_frames,
        detection_rates=result.detection_rates,
        elapsed_s=result.elapsed_s,
        ms_per_frame=result.ms_per_frame,
    )
    verdicts: tuple[CheckResult, ...] = ()
    if checks is not None:
        if split:  # each interaction is one person: single_user is what splitting answers
            checks = replace(checks, enabled=tuple(c for c in checks.enabled if c != "single_user"))
        for k, iid_k in enumerate(result.interaction_ids):
            verdicts = tuple(run_checks_on(result.chunks(k), result.n_seen, checks))
            failed = [c for c in verdicts if not c.passed]
            if failed:
                why = "; ".join(f"{c.name}: {c.reason}" for c in failed)
                if split:
                    why = f"{iid_k}: {why}"
                return VideoReport(result.path, iid, "rejected", why, checks=verdicts, **common)
    try:
        for k in range(len(result.interaction_ids)):
            result.write(writer, k)
    except DatasetError as exc:
        return VideoReport(result.path, iid, "failed", str(exc), **common)
    notes = []
    if split:
        notes.append(f"{len(result.interaction_ids)} people: " + ", ".join(
            result.interaction_ids))  # fmt: skip
    elif len(result.people) > 1:
        notes.append(
            f"person {result.person_ids[0]} of {len(result.people)} tracked "
            f"(more than one in {len(result.multi_person_frames())} frames)"
        )
    notes.extend(result.notes)
    if result.variable_rate:
        notes.append("variable frame rate (resampled by timestamp)")
    if result.grayscale:
        notes.append("grayscale")
    return VideoReport(
        result.path, iid, "done", "; ".join(notes), checks=verdicts,
        interaction_ids=result.interaction_ids, **common,
    )  # fmt: skip


class _Direct:
    def __init__(self, events: BatchEvents):
        self.events = events

    def put(self, item) -> None:
        path, done, total = item
        self.events.progress(Path(path), done, total)


def _run_here(jobs, options: BatchOptions, labeler, events: BatchEvents, finish: Callable) -> None:
    sink = _Direct(events)
    for i, path, iid in jobs:
        events.started(path, iid)
        status, payload = _run_one(path, iid, options.video, labeler, sink)
        finish(i, status, payload)


def _drain(q, events: BatchEvents, *, get_many: Callable) -> None:
    for path, done, total in get_many(q):
        events.progress(Path(path), done, total)


def _local_many(q) -> list:
    items = []
    while True:
        try:
            items.append(q.get_nowait())
        except queue_mod.Empty:
            return items


def _run_pool(jobs, options: BatchOptions, labeler, events: BatchEvents, finish: Callable) -> None:
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    # spawn: MediaPipe's native threads do not survive fork
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager, ProcessPoolExecutor(options.workers, mp_context=ctx) as pool:
        q = manager.Queue()
        pending = {}
        for i, path, iid in jobs:
            events.started(path, iid)
            pending[pool.submit(_run_one, path, iid, options.video, labeler, q)] = i
        while pending:
            done, _ = wait(pending, timeout=0.2, return_when=FIRST_COMPLETED)
            _drain(q, events, get_many=_local_many)
            for fut in done:
                i = pending.pop(fut)
                try:
                    status, payload = fut.result()
                except Exception as exc:  # the worker process died
                    status, payload = "error", f"'{_path_of(jobs, i)}': worker failed ({exc})"
                finish(i, status, payload)
        _drain(q, events, get_many=_local_many)


def _path_of(jobs, i) -> Path:
    return next(p for j, p, _ in jobs if j == i)


class _DaskSink:
    """Progress from a Dask task: a named ``distributed.Queue``, opened on the worker.

    Only the name travels with the task; a Queue object itself would be
    unpickled by the scheduler, which then deadlocks trying to become a client.
    """

    def __init__(self, name: str):
        self.name = name
        self._queue = None

    def __getstate__(self):
        return {"name": self.name, "_queue": None}

    def put(self, item) -> None:
        if self._queue is None:
            from distributed import Queue

            self._queue = Queue(self.name)
        self._queue.put(item)


def _run_dask(jobs, options: BatchOptions, labeler, events: BatchEvents, finish: Callable) -> None:
    # Imported here only: without --scheduler nothing of Dask is loaded.
    try:
        from distributed import Client, Queue
    except ImportError as exc:
        raise ConfigError("--scheduler needs dask.distributed: pip install 'sayhi[dask]'") from exc
    try:
        client = Client(options.scheduler, timeout=_DASK_CONNECT_TIMEOUT)
    except (OSError, TimeoutError) as exc:
        raise ConfigError(
            f"could not connect to the Dask scheduler at {options.scheduler!r} ({exc})"
        ) from exc
    with client:
        name = f"sayhi-progress-{uuid.uuid4().hex}"
        q = Queue(name, client=client)
        sink = _DaskSink(name)
        futures = {}
        for i, path, iid in jobs:
            events.started(path, iid)
            fut = client.submit(
                _run_one, path, iid, options.video, labeler, sink, True, pure=False,
                key=f"sayhi-extract-{iid}-{uuid.uuid4().hex[:8]}",
            )  # fmt: skip
            futures[fut] = i

        def many(qq):
            try:
                return qq.get(timeout=0.05, batch=True)
            except (TimeoutError, queue_mod.Empty):
                return []

        remaining = set(futures)
        while remaining:
            ready = [f for f in remaining if f.done()]
            _drain(q, events, get_many=many)
            if not ready:
                time.sleep(0.1)
                continue
            for fut in ready:
                remaining.discard(fut)
                i = futures[fut]
                try:
                    status, payload = fut.result()
                except Exception as exc:  # a worker died or the task was lost
                    status, payload = "error", f"'{_path_of(jobs, i)}': Dask task failed ({exc})"
                finish(i, status, payload)
        _drain(q, events, get_many=many)
