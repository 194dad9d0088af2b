"""Session recordings on disk: the local log and features; datasets from them.

One folder per session, named by its session id (the back-end's uuid, so an
erasure by session id finds it), created only when a session opens (after
consent)::

    <log>/<session_id>/meta.json      station, start time (UTC), source, model
    <log>/<session_id>/session.jsonl  every record: {n, type, at, data} (docs/runtime-events.md)
    <log>/<session_id>/features.f32   the session's feature rows, float32, N x N_FEATURES
    <log>/<session_id>/sent           records acknowledged by the back-end

:func:`sessions_to_dataset` turns recorded sessions into a sayhi dataset
(``sayhi dataset from-sessions``); :func:`prune_sessions` applies the
back-end's retention and erasure to the folders.
"""

from __future__ import annotations

import datetime as dt
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sayhi._atomic import atomic_write_bytes
from sayhi.errors import DatasetError
from sayhi.runtime._machine import Record
from sayhi.schema import (
    BASE_PARTS,
    N_FEATURES,
    SCHEMA_ID,
    SLICES,
    DistanceOptions,
    distance_m,
    parts_of,
    schema_id,
)

__all__ = ["LabelRule", "SessionLog", "blur_faces", "finish_orphans", "prune_sessions",
           "session_interaction", "sessions_to_dataset"]  # fmt: skip

LOG_FILE, FEATURES_FILE, META_FILE = "session.jsonl", "features.f32", "meta.json"


_DURABLE = ("session_start", "utterance", "greeting", "latency", "session_end")
#: Records that carry ``interaction_t`` in a replay (what the evaluation scores).
_REPLAY_TIMED = ("session_start", "commit", "greeting", "heard", "user_speech", "utterance",
                 "session_end")  # fmt: skip


def _now() -> str:
    return dt.datetime.now(dt.UTC).isoformat()


class SessionLog:
    """The local JSON-lines log (a sink): writes records of open sessions only.

    Records without a session id (the station's state before consent) are
    never written. Each line is flushed (the back-end sender reads the file),
    and the file is fsynced at the records in ``_DURABLE`` (at least once a
    second, with the ``latency`` record): a power cut loses at most a second.

    Parameters
    ----------
    root : Path
        The log folder (``--log``, default ``sayhi-run/``).
    meta : dict
        Written to each session's ``meta.json`` (source, model, station).
    locate : callable, optional
        ``clock_t -> (interaction_id, clock time of its first frame)`` of a
        replay (:meth:`ReplaySource.locate`): each session's ``meta.json``
        then names the ``interaction_id`` it replays, and its records with a
        ``t`` carry ``interaction_t``, seconds from the interaction's start.
    """

    def __init__(self, root: str | os.PathLike, meta: dict | None = None, *, locate=None):
        self.root = Path(root)
        self.meta = dict(meta or {})
        self.locate = locate
        self._open: dict[str, dict] = {}
        self._replayed: dict[str, tuple[str, float]] = {}  # session -> (interaction, offset s)

    def folder(self, session_id: str) -> Path:
        return self.root / session_id

    def _session(self, session_id: str) -> dict:
        s = self._open.get(session_id)
        if s is None:
            folder = self.folder(session_id)
            folder.mkdir(parents=True, exist_ok=True)
            meta = {**self.meta, "session_id": session_id, "started_at": _now(),
                    "schema_id": SCHEMA_ID}  # the layout of features.f32's rows
            atomic_write_bytes(folder / META_FILE, json.dumps(meta, indent=2).encode())
            s = {"log": (folder / LOG_FILE).open("a", encoding="utf-8"), "n": 0,
                 "features": (folder / FEATURES_FILE).open("ab")}  # fmt: skip
            self._open[session_id] = s
        return s

    def __call__(self, record: Record) -> None:
        if record.session_id is None:
            return
        s = self._session(record.session_id)
        if record.type == "session_start" and self.locate is not None:
            self._name_interaction(record)
        s["n"] += 1
        data = record.data
        replayed = self._replayed.get(record.session_id)
        if replayed is not None and record.type in _REPLAY_TIMED:
            data = {**data, "interaction_t": round(data["t"] + replayed[1], 3)}
        line = {"n": s["n"], "type": record.type, "at": _now(), "data": data}
        s["log"].write(json.dumps(line, ensure_ascii=False, allow_nan=False) + "\n")
        s["log"].flush()  # the sender reads the file; a crash of the process loses nothing
        if record.type in _DURABLE:
            os.fsync(s["log"].fileno())

    def _name_interaction(self, record: Record) -> None:
        """A replayed session: its meta.json names the interaction it replays."""
        found = self.locate(record.data["clock_t"])
        if found is None:
            return
        iid, start = found
        offset = round(record.data["clock_t"] - start, 3)
        self._replayed[record.session_id] = (iid, offset)
        path = self.folder(record.session_id) / META_FILE
        meta = {**json.loads(path.read_text()), "interaction_id": iid,
                "interaction_offset_s": offset}  # fmt: skip
        atomic_write_bytes(path, json.dumps(meta, indent=2).encode())

    def frame(self, session_id: str, row: np.ndarray) -> None:
        """Keep one frame's features (images and sound: ``SessionMedia``)."""
        s = self._session(session_id)
        s["features"].write(np.asarray(row, dtype=np.float32).tobytes())

    def close_session(self, session_id: str) -> None:
        self._replayed.pop(session_id, None)
        s = self._open.pop(session_id, None)
        if s is None:
            return
        s["log"].close()
        s["features"].close()

    def close(self) -> None:
        for sid in list(self._open):
            self.close_session(sid)


def finish_orphans(root: str | os.PathLike) -> list[str]:
    """End the logs of sessions a crash left open (no ``session_end``); return their ids.

    Each gets a last ``session_end`` record (``person_lost``, ``after_restart``),
    which the back-end sender then sends with the rest.
    """
    ended = []
    for folder in sorted(p for p in Path(root).glob("*") if (p / LOG_FILE).is_file()):
        lines = _read_log(folder)
        if lines and lines[-1]["type"] != "session_end":
            t = max((x["data"].get("t", 0.0) for x in lines), default=0.0)
            line = {"n": lines[-1]["n"] + 1, "type": "session_end", "at": _now(),
                    "data": {"reason": "person_lost", "t": t, "after_restart": True}}  # fmt: skip
            with (folder / LOG_FILE).open("a", encoding="utf-8") as f:
                f.write(json.dumps(line) + "\n")
                f.flush()
                os.fsync(f.fileno())
            ended.append(folder.name)
    return ended


def blur_faces(rgb: np.ndarray, row: np.ndarray, margin: float = 0.25) -> np.ndarray:
    """The frame with the face (mesh box, else the pose's head points) blurred beyond recognition."""
    import cv2

    from sayhi.schema import FACE_SLICE, POSE_SLICE

    h, w = rgb.shape[:2]
    face = np.asarray(row[FACE_SLICE]).reshape(-1, 3)[:, :2]
    pts = face[np.any(face != 0, axis=1)]
    if len(pts) == 0:
        head = np.asarray(row[POSE_SLICE]).reshape(33, 4)[:11, :2]  # nose, eyes, ears, mouth
        pts = head[np.any(head != 0, axis=1)]
    if len(pts) == 0:
        return rgb
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    size = max(x1 - x0, (y1 - y0) * h / w, 0.05)
    mx, my = margin * size + 0.02, margin * size * w / h + 0.02
    a = int(np.clip((x0 - mx) * w, 0, w)), int(np.clip((y0 - my) * h, 0, h))
    b = int(np.clip((x1 + mx) * w, 0, w)), int(np.clip((y1 + my) * h, 0, h))
    out = rgb.copy()
    if b[0] - a[0] > 1 and b[1] - a[1] > 1:
        roi = out[a[1] : b[1], a[0] : b[0]]
        k = max(3, (min(roi.shape[:2]) // 2) | 1)
        out[a[1] : b[1], a[0] : b[0]] = cv2.GaussianBlur(roi, (k, k), 0)
    return out


# ------------------------------------------------------------------ datasets


@dataclass(frozen=True)
class LabelRule:
    """How a recorded session is labelled (documented in docs/runtime.md).

    Frames farther than ``close_m`` by the distance proxy are ``wait`` (the
    visitor is still approaching); the rest up to the first utterance are
    ``listen`` when the visitor spoke first and ``speak`` when the robot
    did. Frames after the first utterance are dropped: the timing decision
    is about what comes before. The first utterance is the visitor's speech
    onset (``user_speech`` start, else the ``heard`` time) or the robot's
    greeting (``greeting`` record), whichever came first.
    """

    close_m: float = 2.3
    distance: DistanceOptions = DistanceOptions()


def _read_log(folder: Path) -> list[dict]:
    path = folder / LOG_FILE
    lines = []
    with path.open(encoding="utf-8") as f:
        for n, raw in enumerate(f, 1):
            if raw.endswith("\n"):
                try:
                    lines.append(json.loads(raw))
                except json.JSONDecodeError as exc:
                    raise DatasetError(f"'{path}', line {n}: not JSON ({exc})") from exc
    return lines


def _first_utterance(lines: list[dict]) -> tuple[str, float] | None:
    """(opener, seconds since session start) of the first utterance, or None."""
    user = [
        x["data"]["t"]
        for x in lines
        if (x["type"] == "user_speech" and x["data"].get("speaking")) or x["type"] == "heard"
    ]
    robot = [x["data"]["t"] for x in lines
             if x["type"] == "greeting" and x["data"].get("opener") == "robot"]  # fmt: skip
    candidates = []
    if user:
        candidates.append(("user", min(user)))
    if robot:
        candidates.append(("robot", min(robot)))
    return min(candidates, key=lambda c: c[1]) if candidates else None


def _session_rows(folder: Path) -> np.ndarray:
    """The session's feature rows (N, N_FEATURES); a session recorded before the schema's
    parts (no ``schema_id`` in its meta.json: the base parts) with the newer parts absent."""
    try:
        recorded = json.loads((folder / META_FILE).read_text()).get("schema_id")
    except (OSError, ValueError, AttributeError):
        recorded = None
    try:
        parts = parts_of(recorded or schema_id(BASE_PARTS))
    except ValueError as exc:
        raise DatasetError(f"'{folder / META_FILE}': {exc}") from exc
    width = sum(p.count for p in parts)
    size = (folder / FEATURES_FILE).stat().st_size
    if size % (4 * width):
        raise DatasetError(f"'{folder / FEATURES_FILE}' holds {size} bytes, not a multiple of "
                           f"{width} float32 rows (a truncated recording?)")  # fmt: skip
    raw = np.fromfile(folder / FEATURES_FILE, dtype=np.float32).reshape(-1, width)
    if width == N_FEATURES:
        return raw
    rows, at = np.zeros((len(raw), N_FEATURES), dtype=np.float32), 0
    for p in parts:  # the parts it has, in layout order; the others stay absent
        rows[:, SLICES[p.name]] = raw[:, at : at + p.count]
        at += p.count
    return rows


def session_interaction(folder: str | os.PathLike, rule: LabelRule = LabelRule()):
    """One recorded session as a labelled :class:`~sayhi.data.Interaction`, or None.

    None when nobody opened (the visitor left first) or fewer than
    ``MIN_FRAMES`` frames came before the opening.

    Raises
    ------
    DatasetError
        If the folder's log or features are unreadable or do not agree.
    """
    from sayhi.data import MIN_FRAMES, Interaction

    folder = Path(folder)
    if not (folder / LOG_FILE).is_file() or not (folder / FEATURES_FILE).is_file():
        raise DatasetError(
            f"'{folder}' is not a recorded session (no {LOG_FILE} / {FEATURES_FILE})"
        )
    lines = _read_log(folder)
    features = _session_rows(folder)
    times = np.array([x["data"]["t"] for x in lines if x["type"] == "timing_decision"])
    n = min(len(times), len(features))
    first = _first_utterance(lines)
    if first is None:
        return None
    opener, at = first
    keep = int(np.searchsorted(times[:n], at, side="right"))  # frames up to the utterance
    if keep < MIN_FRAMES:
        return None
    x = features[:keep]
    far = distance_m(x, rule.distance) > rule.close_m
    labels = np.where(far, "wait", "listen" if opener == "user" else "speak").astype(object)
    return Interaction(
        interaction_id=f"session-{folder.name}",
        features=x, labels=labels, timestamps=times[:keep] - times[0],
        meta={"split": "train", "gender": "unknown", "opener": opener, "source": "sayhi-run",
              "utterance_s": round(float(at - times[0]), 3)},
    )  # fmt: skip


def sessions_to_dataset(log_root: str | os.PathLike, out: str | os.PathLike, *,
                        rule: LabelRule = LabelRule(), n_test: int = 0, seed: int = 0,
                        overwrite: bool = False) -> tuple[int, int]:  # fmt: skip
    """Write every usable recorded session under ``log_root`` as a dataset at ``out``.

    Returns
    -------
    (written, skipped)

    Raises
    ------
    DatasetError
        If no session is usable, or ``out`` exists (without ``overwrite``).
    """
    from sayhi.data import DatasetInfo, assign_splits, write_dataset

    root = Path(log_root)
    folders = sorted(p for p in root.glob("*") if (p / LOG_FILE).is_file())
    inters = [i for i in (session_interaction(f, rule) for f in folders) if i is not None]
    if not inters:
        raise DatasetError(f"'{root}' holds no recorded session with an opening "
                           f"({len(folders)} session folder(s) looked at)")  # fmt: skip
    if n_test:
        import pandas as pd

        manifest = pd.DataFrame([{"interaction_id": i.interaction_id, **i.meta} for i in inters])
        splits = assign_splits(manifest, n_test, balance_gender=False, seed=seed)
        inters = [type(i)(i.interaction_id, i.features, i.labels, i.timestamps,
                          {**i.meta, "split": splits[i.interaction_id]}) for i in inters]  # fmt: skip
    info = DatasetInfo(name=f"sessions of {root.name}", description=f"from sayhi run logs in {root}",
                       extra={"label_rule": {"close_m": rule.close_m}})  # fmt: skip
    write_dataset(out, inters, info, overwrite=overwrite)
    return len(inters), len(folders) - len(inters)


# ---------------------------------------------------------- retention, erasure


def prune_sessions(log_root: str | os.PathLike, *, retention_days: float | None = None,
                   exists=None, now: dt.datetime | None = None) -> list[str]:  # fmt: skip
    """Delete session folders older than the retention, or that the back-end no longer has.

    Parameters
    ----------
    retention_days : float, optional
        Folders whose session started earlier are deleted.
    exists : callable, optional
        ``exists(session_id) -> bool | None``: the back-end's answer (None:
        could not ask; the folder is kept).

    Returns
    -------
    list of str
        The session ids deleted.
    """
    now = now or dt.datetime.now(dt.UTC)
    removed = []
    for folder in sorted(p for p in Path(log_root).glob("*") if (p / META_FILE).is_file()):
        try:
            started = dt.datetime.fromisoformat(json.loads((folder / META_FILE).read_text())
                                                ["started_at"])  # fmt: skip
        except (ValueError, KeyError, json.JSONDecodeError):
            started = None
        old = retention_days is not None and started is not None and \
            (now - started).total_seconds() > retention_days * 86400  # fmt: skip
        if old or (exists is not None and exists(folder.name) is False):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder.name)
    return removed
