"""The dataset format, as data: info, manifest columns, table validation.

A dataset is a folder::

    info.json                 format version, fps, schema id, labels, name
    manifest.csv              one row per interaction (see MANIFEST_COLUMNS)
    interactions/<id>.parquet one table per interaction: the meta columns, then
                              the columns of the dataset's feature parts

The schema id names the parts (``sayhi.schema.KNOWN_SCHEMAS``): a dataset
written before a part existed (the ``audio`` part) lacks its columns and flag
and is read with the part absent (0.0, flag False).

This module only describes and checks; reading and writing are in ``io``.
"""

from __future__ import annotations

import re
import unicodedata
from dataclasses import asdict, dataclass, field

import numpy as np
import pandas as pd

from sayhi.schema import (
    FEATURE_COLUMNS,
    FPS,
    KNOWN_SCHEMAS,
    LABELS,
    LAYOUT,
    META_COLUMNS,
    SCHEMA_ID,
    Part,
    parts_of,
    schema_id,
)

__all__ = [
    "FORMAT_VERSION",
    "MANIFEST_COLUMNS",
    "SPLITS",
    "GENDERS",
    "OPENERS",
    "MIN_FRAMES",
    "DatasetInfo",
    "check_table",
    "check_columns",
    "check_rows",
    "meta_columns",
    "missing_parts_note",
    "check_manifest",
    "valid_interaction_id",
]

FORMAT_VERSION = 1

#: A model needs 10 frames of history before it can forecast (paper).
MIN_FRAMES = 10

SPLITS = ("train", "test", "")
GENDERS = ("female", "male", "unknown")
OPENERS = ("user", "robot", "unknown")

#: Manifest columns and their dtypes. ``utterance_s`` is the time (seconds from
#: the interaction's first frame) of the first utterance: the user's when the
#: user opened, the robot's greeting when the robot did; empty when unknown.
MANIFEST_COLUMNS: dict[str, str] = {
    "interaction_id": "string",
    "split": "string",
    "gender": "string",
    "opener": "string",
    "source": "string",
    "n_frames": "int64",
    "utterance_s": "float64",
}

_ID_RE = re.compile(r"^[^\W_][\w.-]{0,127}$")


def valid_interaction_id(interaction_id: str) -> bool:
    """Ids are file names: Unicode letters and digits, ``.``, ``_``, ``-``; no path parts.

    NFC-normalised and at most 120 UTF-8 bytes (see
    :func:`sayhi.data.interaction_id_from_name`, which makes them).
    """
    text = str(interaction_id)
    return (
        bool(_ID_RE.match(text))
        and unicodedata.normalize("NFC", text) == text
        and len(text.encode("utf-8")) <= 120
    )


@dataclass(frozen=True)
class DatasetInfo:
    """The ``info.json`` of a dataset."""

    name: str = "dataset"
    description: str = ""
    fps: float = FPS
    schema_id: str = SCHEMA_ID
    labels: tuple[str, ...] = LABELS
    format_version: int = FORMAT_VERSION
    simulated: bool = False
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        d = asdict(self)
        d["labels"] = list(self.labels)
        return d

    @classmethod
    def from_json(cls, d: dict) -> DatasetInfo:
        known = {k: d[k] for k in cls.__dataclass_fields__ if k in d}
        if "labels" in known:
            known["labels"] = tuple(known["labels"])
        return cls(**known)

    @property
    def parts(self) -> tuple[Part, ...]:
        """The feature parts its tables hold (SchemaError for an unknown schema id)."""
        return parts_of(self.schema_id)

    def problems(self) -> list[str]:
        out = []
        if self.format_version != FORMAT_VERSION:
            out.append(
                f"format_version is {self.format_version}, this sayhi reads {FORMAT_VERSION}"
            )
        if self.schema_id not in KNOWN_SCHEMAS:
            out.append(f"schema_id is {self.schema_id!r}, not a feature schema this sayhi reads "
                       f"(this sayhi writes {SCHEMA_ID!r})")  # fmt: skip
        if tuple(self.labels) != LABELS:
            out.append(f"labels are {list(self.labels)}, expected {list(LABELS)}")
        if not (isinstance(self.fps, int | float) and self.fps > 0):
            out.append(f"fps must be a positive number, got {self.fps!r}")
        elif abs(float(self.fps) - FPS) > 1e-9:
            out.append(f"fps is {self.fps}, sayhi models run at {FPS:g} fps (resample first)")
        return out


def check_manifest(manifest: pd.DataFrame) -> list[str]:
    """Problems of a manifest table, as messages (empty when valid)."""
    out = []
    missing = [c for c in MANIFEST_COLUMNS if c not in manifest.columns]
    if missing:
        return [f"manifest lacks column(s) {missing}"]
    ids = manifest["interaction_id"].astype("string")
    for bad in ids[~ids.map(valid_interaction_id).astype(bool)].tolist():
        out.append(f"interaction_id {bad!r} is not a valid file name")
    dup = ids[ids.duplicated()].unique().tolist()
    if dup:
        out.append(f"duplicate interaction_id(s) {dup[:5]}")
    for col, allowed in (("split", SPLITS), ("gender", GENDERS), ("opener", OPENERS)):
        vals = manifest[col].fillna("").astype(str)
        bad = sorted(set(vals) - set(allowed))
        if bad:
            out.append(f"column {col!r} has value(s) {bad}, allowed: {list(allowed)}")
    return out


def meta_columns(parts=LAYOUT) -> dict[str, str]:
    """The meta columns (and dtypes) of a table of ``parts``: the flags of those parts only."""
    flags = {p.flag for p in parts}
    return {c: t for c, t in META_COLUMNS.items()
            if not c.endswith("_detected") or c.removesuffix("_detected") in flags}  # fmt: skip


def missing_parts_note(where: str, parts) -> str | None:
    """The one-line note for data of an older schema (None when no part is missing)."""
    have = {p.name for p in parts}
    missing = [p.name for p in LAYOUT if p.name not in have]
    if not missing:
        return None
    return (f"note: {where} has feature schema {schema_id(parts)} without the part(s) "
            f"{', '.join(missing)}; read with them absent (0.0, flag False)")  # fmt: skip


def check_columns(names, where: str, parts=LAYOUT) -> list[str]:
    """Problems of a table's column names against ``parts``: missing or unexpected columns."""
    cols = set(names)
    out = []
    meta = meta_columns(parts)
    features = [c for p in parts for c in p.columns]
    missing = [c for c in (*meta, *features) if c not in cols]
    known = set(meta) | set(features)
    extra = [c for c in names if c not in known]
    if missing:
        shown = ", ".join(missing[:5]) + (
            f" and {len(missing) - 5} more" if len(missing) > 5 else ""
        )
        out.append(f"{where}: missing column(s) {shown}")
    if extra:
        out.append(f"{where}: unexpected column(s) {', '.join(map(str, extra[:5]))}")
    return out


def check_rows(frames, labels, where: str, *, require_labels: bool = True) -> list[str]:
    """Problems of the frame index and labels: NaN or unknown labels, order, length.

    With ``require_labels=False`` a missing label (NA) is allowed: an
    extracted but not yet annotated video.
    """
    out = []
    if labels is not None:
        labels = pd.Series(labels, dtype="object")
        n_nan = int(labels.isna().sum())
        if n_nan and require_labels:
            out.append(f"{where}: {n_nan} frame(s) with no label (NaN)")
        unknown = sorted(set(labels.dropna().astype(str)) - set(LABELS))
        if unknown:
            out.append(f"{where}: unknown label(s) {unknown}, expected one of {list(LABELS)}")
    if frames is not None:
        frames = np.asarray(frames)
        if len(frames) > 1 and not np.all(np.diff(frames) > 0):
            out.append(f"{where}: frame index is not strictly increasing")
        if len(frames) < MIN_FRAMES:
            out.append(
                f"{where}: {len(frames)} frame(s), an interaction needs at least {MIN_FRAMES}"
                " (the forecaster's input window)"
            )
    return out


def check_table(table: pd.DataFrame, where: str, *, require_labels: bool = True,
                parts=LAYOUT) -> list[str]:  # fmt: skip
    """Problems of one interaction table, each naming ``where``.

    Checks: every meta and feature column present, no extra column, no NaN in
    labels or features, labels in the label set, frames strictly increasing,
    at least ``MIN_FRAMES`` rows, numeric features.
    """
    out = check_columns(list(table.columns), where, parts)
    out += check_rows(
        table["frame"] if "frame" in table else np.arange(len(table)),
        table["label"] if "label" in table else None,
        where,
        require_labels=require_labels,
    )
    present = [c for c in FEATURE_COLUMNS if c in table.columns]
    if present:
        values = table[present]
        non_float = [c for c, t in values.dtypes.items() if not np.issubdtype(t, np.floating)]
        if non_float:
            out.append(f"{where}: non-numeric feature column(s) {non_float[:5]}")
        else:
            n_nan = int(np.isnan(values.to_numpy(dtype=np.float32)).sum())
            if n_nan:
                out.append(f"{where}: {n_nan} NaN feature value(s); missing parts must be 0.0")
    return out
