"""Reading and writing datasets on disk: the only I/O of ``sayhi.data``.

Every write goes to a temporary file (or folder) that is renamed into place,
so an interrupted or failed write leaves the previous state, never half a file.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from sayhi._atomic import atomic_write_bytes, publish_mode, staged_folder
from sayhi.data._format import (
    MANIFEST_COLUMNS,
    DatasetInfo,
    check_columns,
    check_manifest,
    check_rows,
    missing_parts_note,
    valid_interaction_id,
)
from sayhi.data._interaction import Interaction, arrow_rows
from sayhi.errors import DatasetError
from sayhi.schema import (
    DETECTION_COLUMNS,
    FEATURE_COLUMNS,
    KNOWN_SCHEMAS,
    LAYOUT,
    PARTS,
    SLICES,
    FeatureSelection,
    part_columns,
)

__all__ = [
    "Dataset", "DatasetWriter", "TableWriter", "open_dataset", "write_dataset", "read_table",
]  # fmt: skip

INFO_FILE = "info.json"
MANIFEST_FILE = "manifest.csv"
INTERACTIONS_DIR = "interactions"


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read one interaction table (as written by sayhi or ``sayhi extract``).

    Raises
    ------
    DatasetError
        If the file is missing or not a readable parquet file.
    """
    path = Path(path)
    try:
        return pq.read_table(path).to_pandas()
    except FileNotFoundError as exc:
        raise DatasetError(f"interaction table '{path}' does not exist") from exc
    except (pa.ArrowException, OSError) as exc:
        raise DatasetError(
            f"interaction table '{path}' is not a readable parquet file ({exc})"
        ) from exc


class Dataset:
    """A dataset folder, validated when opened (see :func:`open_dataset`)."""

    def __init__(self, root: Path, info: DatasetInfo, manifest: pd.DataFrame):
        self.root = root
        self.info = info
        self.manifest = manifest.reset_index(drop=True)
        self._rows = {r["interaction_id"]: r for r in self.manifest.to_dict("records")}

    def __len__(self) -> int:
        return len(self.manifest)

    @property
    def parts(self) -> tuple[str, ...]:
        """The names of the feature parts its tables hold (the others read as absent)."""
        return tuple(p.name for p in self.info.parts)

    def __repr__(self) -> str:
        return f"Dataset('{self.root}', {len(self)} interactions)"

    @property
    def ids(self) -> list[str]:
        return list(self._rows)

    def split_ids(self, split: str | None) -> list[str]:
        """Interaction ids of a split (``"train"``, ``"test"``), or all for None."""
        if split is None:
            return self.ids
        return [i for i, r in self._rows.items() if r["split"] == split]

    def path_of(self, interaction_id: str) -> Path:
        return self.root / INTERACTIONS_DIR / f"{interaction_id}.parquet"

    def interaction(self, interaction_id: str) -> Interaction:
        """Load one interaction."""
        if interaction_id not in self._rows:
            raise DatasetError(f"dataset '{self.root}' has no interaction {interaction_id!r}")
        path = self.path_of(interaction_id)
        try:
            table = pq.read_table(path)
        except (pa.ArrowException, OSError) as exc:
            raise DatasetError(f"'{path}' could not be read ({exc})") from exc
        parts = self.info.parts
        features = np.zeros((table.num_rows, len(FEATURE_COLUMNS)), dtype=np.float32)
        for p in parts:  # a part the dataset lacks stays absent: 0.0
            for j, col in zip(range(SLICES[p.name].start, SLICES[p.name].stop), p.columns,
                              strict=True):  # fmt: skip
                features[:, j] = table.column(col).to_numpy()
        # unlabelled frames (None) only pass validation with require_labels=False
        labels = np.asarray(table.column("label").to_pylist(), dtype=object)
        detected = np.zeros((table.num_rows, len(PARTS)), dtype=bool)  # absent: False
        flags = {p.flag for p in parts}
        for j, (flag, c) in enumerate(zip(PARTS, DETECTION_COLUMNS, strict=True)):
            if flag in flags:
                detected[:, j] = table.column(c).to_numpy()
        return Interaction(
            interaction_id=interaction_id,
            features=features,
            labels=labels,
            timestamps=table.column("timestamp_s").to_numpy(),
            meta=dict(self._rows[interaction_id]),
            detected=detected,
        )

    def interactions(self, split: str | None = None) -> Iterator[Interaction]:
        """Iterate over the interactions of a split, in manifest order."""
        for interaction_id in self.split_ids(split):
            yield self.interaction(interaction_id)

    def arrays(
        self, split: str | None, selection: FeatureSelection | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All frames of a split as ``(X, y, groups)`` for scikit-learn.

        ``X`` is (N, n_columns) float32, ``y`` label strings, ``groups`` the
        interaction id of each frame (for grouped cross-validation).
        """
        xs, ys, gs = [], [], []
        for inter in self.interactions(split):
            xs.append(inter.features if selection is None else selection.transform(inter.features))
            ys.append(inter.labels)
            gs.append(np.full(len(inter), inter.interaction_id, dtype=object))
        if not xs:
            raise DatasetError(f"dataset '{self.root}' has no interactions in split {split!r}")
        return np.concatenate(xs), np.concatenate(ys), np.concatenate(gs)


def _read_info(root: Path, problems: list[str]) -> DatasetInfo | None:
    path = root / INFO_FILE
    try:
        raw = json.loads(path.read_text())
        info = DatasetInfo.from_json(raw)
    except FileNotFoundError:
        problems.append(f"'{path}' is missing")
        return None
    except (json.JSONDecodeError, TypeError, ValueError) as exc:
        problems.append(f"'{path}' is not valid JSON ({exc})")
        return None
    problems.extend(f"'{path}': {p}" for p in info.problems())
    return info


def _read_manifest(root: Path, problems: list[str]) -> pd.DataFrame | None:
    path = root / MANIFEST_FILE
    try:
        manifest = pd.read_csv(
            path,
            dtype={"interaction_id": str, "split": str},
            keep_default_na=False,
            na_values={"utterance_s": [""]},
        )
    except FileNotFoundError:
        problems.append(f"'{path}' is missing")
        return None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        problems.append(f"'{path}' is not a readable CSV ({exc})")
        return None
    found = check_manifest(manifest)
    problems.extend(f"'{path}': {p}" for p in found)
    return None if found else manifest


def _note(line: str) -> None:
    import sys

    print(line, file=sys.stderr)


def open_dataset(
    root: str | os.PathLike,
    *,
    check_tables: bool = True,
    require_labels: bool = True,
    notice=_note,
) -> Dataset:
    """Open and validate a dataset folder.

    Validation reads ``info.json``, the manifest, and for every interaction its
    parquet schema and label column; it collects every problem and raises one
    error listing all of them. A dataset of an older schema (without a part
    added since: ``audio``) is read with that part absent, said in one line
    to ``notice`` (stderr by default).

    Raises
    ------
    DatasetError
        If anything is wrong, with every problem in its message.
    """
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(
            f"dataset folder '{root}' does not exist (make one with `sayhi simulate`)"
        )
    problems: list[str] = []
    info = _read_info(root, problems)
    manifest = _read_manifest(root, problems)
    known = info is not None and info.schema_id in KNOWN_SCHEMAS
    parts = info.parts if known else None  # unknown: the columns are not checked
    if manifest is not None and check_tables:
        for row in manifest.itertuples(index=False):
            problems.extend(_check_file(root, row, require_labels, parts))
    if problems:
        n = len(problems)
        shown = "; ".join(problems[:12]) + (f"; and {n - 12} more" if n > 12 else "")
        raise DatasetError(f"dataset '{root}' has {n} problem(s): {shown}")
    assert info is not None and manifest is not None
    manifest = manifest.astype({k: v for k, v in MANIFEST_COLUMNS.items() if k != "utterance_s"})
    manifest["utterance_s"] = pd.to_numeric(manifest["utterance_s"], errors="coerce")
    note = missing_parts_note(f"dataset '{root}'", info.parts)
    if note and notice is not None:
        notice(note)
    return Dataset(root, info, manifest)


def _check_file(root: Path, row, require_labels: bool, parts) -> list[str]:
    path = root / INTERACTIONS_DIR / f"{row.interaction_id}.parquet"
    if not path.is_file():
        return [f"'{path}' is missing"]
    try:
        pf = pq.ParquetFile(path)
        names = pf.schema_arrow.names
        head = pf.read(columns=[c for c in ("frame", "label") if c in names]).to_pandas()
    except (pa.ArrowException, OSError) as exc:
        return [f"'{path}' is corrupt ({exc})"]
    where = f"'{path}'"
    problems = check_columns(names, where, parts) if parts is not None else []
    problems += check_rows(
        head.get("frame"), head.get("label"), where, require_labels=require_labels
    )
    if row.n_frames != pf.metadata.num_rows:
        problems.append(
            f"'{path}': {pf.metadata.num_rows} frames but the manifest says {row.n_frames}"
        )
    return problems


class TableWriter:
    """One interaction's table, streamed: row groups go to a temporary file as they come.

    Made by :meth:`DatasetWriter.table`; each :meth:`write` is validated
    (labels, feature shape, finite values) and written at once, so memory
    stays flat however long the interaction is. The table appears in the
    dataset only when the ``with`` block ends without error.
    """

    def __init__(self, tmp: Path, where: str, require_labels: bool, parts=LAYOUT):
        self._tmp, self._where, self._require_labels = tmp, where, require_labels
        self._parts = parts
        self._pq: pq.ParquetWriter | None = None
        self.n_rows = 0

    def write(self, features, labels, detected, timestamps=None) -> None:
        """Append rows (features (n, N_FEATURES), labels (n,), detected (n, len(PARTS))).

        Only the dataset's parts are written; a value in a part it lacks is an error.
        """
        problems = _chunk_problems(features, labels, self._where, self._require_labels,
                                   self._parts)  # fmt: skip
        if problems:
            raise DatasetError("; ".join(problems))
        table = arrow_rows(self.n_rows, features, labels, timestamps, detected, self._parts)
        if self._pq is None:
            # 1,700+ float columns: statistics and dictionaries cost more than they save
            self._pq = pq.ParquetWriter(
                self._tmp, table.schema, use_dictionary=["label"], write_statistics=False
            )
        self._pq.write_table(table)
        self.n_rows += table.num_rows

    def _close(self) -> None:
        if self._pq is not None:
            self._pq.close()
            self._pq = None


def _chunk_problems(features, labels, where: str, require_labels: bool,
                    parts=LAYOUT) -> list[str]:  # fmt: skip
    problems = check_rows(None, labels, where, require_labels=require_labels)
    features = np.asarray(features)
    lacking = [p.name for p in LAYOUT if p not in parts]
    if features.ndim != 2 or features.shape[1] != len(FEATURE_COLUMNS):
        problems.append(f"{where}: features must be (N, {len(FEATURE_COLUMNS)}), got "
                        f"{features.shape}")  # fmt: skip
    elif not np.isfinite(features).all():
        problems.append(f"{where}: {int((~np.isfinite(features)).sum())} NaN or infinite "
                        "feature value(s); missing parts must be 0.0")  # fmt: skip
    elif lacking and np.any(features[:, part_columns(lacking)] != 0):
        problems.append(f"{where}: values in feature part(s) {', '.join(lacking)}, which this "
                        "dataset's schema lacks (write to a dataset of the full schema)")  # fmt: skip
    if len(labels) != len(features):
        problems.append(f"{where}: {len(labels)} labels for {len(features)} frames")
    return problems


class DatasetWriter:
    """Adds interactions to a dataset folder one at a time, atomically.

    Each interaction's table is validated, streamed to a temporary file and
    renamed; the manifest is rewritten (atomically) after each one. A crash
    leaves a valid dataset holding every interaction added before it, which is
    what makes ``sayhi extract`` resumable.

    A folder that does not exist yet is only created with its first
    interaction (built in a hidden sibling folder and renamed into place): a
    run that writes nothing, or fails or is killed before its first table is
    complete, leaves nothing at ``root``.
    """

    def __init__(self, root: str | os.PathLike, info: DatasetInfo):
        self.root = Path(root)
        self.info = info
        self._manifest: list[dict] = []
        self._stage: Path | None = None  # the folder that becomes a new root
        if not self.root.exists():
            return
        info_path = self.root / INFO_FILE
        if info_path.exists():
            existing = DatasetInfo.from_json(json.loads(info_path.read_text()))
            if existing.schema_id != info.schema_id and existing.schema_id in KNOWN_SCHEMAS:
                # the folder's layout goes on (a value in a part it lacks is refused)
                self.info = dataclasses.replace(info, schema_id=existing.schema_id)
            elif existing.schema_id != info.schema_id:
                raise DatasetError(
                    f"'{self.root}' holds a dataset of schema {existing.schema_id!r}, "
                    f"not {info.schema_id!r}; write to a new folder"
                )
        else:
            atomic_write_bytes(info_path, json.dumps(info.to_json(), indent=2).encode())
        manifest_path = self.root / MANIFEST_FILE
        if manifest_path.exists():
            self._manifest = pd.read_csv(
                manifest_path,
                dtype={"interaction_id": str},
                keep_default_na=False,
                na_values={"utterance_s": [""]},
            ).to_dict("records")
        else:
            self._write_manifest(self.root)  # a dataset with no interaction yet is still valid

    @property
    def rows(self) -> list[dict]:
        """The manifest rows written so far (copies)."""
        return [dict(r) for r in self._manifest]

    def has(self, interaction_id: str) -> bool:
        return any(r["interaction_id"] == interaction_id for r in self._manifest)

    @property
    def scratch(self) -> Path:
        """A folder for temporary files on the dataset's file system (renames stay atomic)."""
        if self.root.exists():
            return self.root
        if self._stage is None:
            self.root.parent.mkdir(parents=True, exist_ok=True)
            self._stage = Path(tempfile.mkdtemp(dir=self.root.parent,
                                                prefix=f".{self.root.name}.", suffix=".tmp"))  # fmt: skip
        return self._stage

    def add(self, interaction: Interaction, *, require_labels: bool = True) -> Path:
        """Validate and write one interaction; replaces one with the same id.

        ``require_labels=False`` accepts frames without a label (None): an
        extracted video that is not annotated yet.
        """
        features = np.asarray(interaction.features)
        where = f"'{self.root / INTERACTIONS_DIR / f'{interaction.interaction_id}.parquet'}'"
        problems = check_rows(np.arange(len(interaction)), None, where)
        problems += _chunk_problems(features, interaction.labels, where, require_labels,
                                    self.info.parts)  # fmt: skip
        if problems:
            raise DatasetError("; ".join(problems))
        with self.table(interaction.interaction_id, interaction.meta,
                        require_labels=require_labels) as table:  # fmt: skip
            table.write(features, interaction.labels, interaction.detected,
                        interaction.timestamps)  # fmt: skip
        return self.root / INTERACTIONS_DIR / f"{interaction.interaction_id}.parquet"

    @contextlib.contextmanager
    def table(
        self, interaction_id: str, meta: dict, *, require_labels: bool = True
    ) -> Iterator[TableWriter]:
        """Stream one interaction's rows; it is added (replacing one of the same id)
        when the block ends without error, and nothing of it is left otherwise."""
        if not valid_interaction_id(interaction_id):
            raise DatasetError(f"interaction id {interaction_id!r} is not a valid file name")
        path = self.root / INTERACTIONS_DIR / f"{interaction_id}.parquet"
        fd, tmp = tempfile.mkstemp(dir=self.scratch, prefix=f".{path.name}.", suffix=".tmp")
        os.close(fd)
        tmp = Path(tmp)
        writer = TableWriter(tmp, f"'{path}'", require_labels, self.info.parts)
        try:
            yield writer
            writer._close()
            problems = check_rows(np.arange(writer.n_rows), None, f"'{path}'")
            if problems:
                raise DatasetError("; ".join(problems))
            self._commit(tmp, interaction_id, writer.n_rows, meta)
        finally:
            writer._close()
            tmp.unlink(missing_ok=True)

    def _commit(self, tmp: Path, interaction_id: str, n_rows: int, meta: dict) -> None:
        row = {c: meta.get(c, "") for c in MANIFEST_COLUMNS}
        row["interaction_id"] = interaction_id
        row["n_frames"] = n_rows
        for key, default in (("split", ""), ("gender", "unknown"), ("opener", "unknown")):
            row[key] = row[key] if row[key] not in (None, "") else default
        ut = meta.get("utterance_s")
        row["utterance_s"] = "" if ut is None or (isinstance(ut, float) and np.isnan(ut)) else ut
        self._manifest = [r for r in self._manifest if r["interaction_id"] != interaction_id]
        self._manifest.append(row)
        folder = self.scratch  # the root, or the stage that becomes it
        (folder / INTERACTIONS_DIR).mkdir(exist_ok=True)
        publish_mode(tmp)
        os.replace(tmp, folder / INTERACTIONS_DIR / f"{interaction_id}.parquet")
        if folder == self.root:
            self._write_manifest(self.root)
            return
        atomic_write_bytes(folder / INFO_FILE, json.dumps(self.info.to_json(), indent=2).encode())
        self._write_manifest(folder)
        publish_mode(folder, folder=True)
        os.replace(folder, self.root)
        self._stage = None

    def discard(self) -> None:
        """Remove the hidden folder of a new dataset that got no interaction (if any)."""
        if self._stage is not None:
            shutil.rmtree(self._stage, ignore_errors=True)
            self._stage = None

    def set_splits(self, splits: dict[str, str]) -> None:
        """Set the split of interactions by id."""
        for r in self._manifest:
            if r["interaction_id"] in splits:
                r["split"] = splits[r["interaction_id"]]
        self._write_manifest(self.root)

    def _write_manifest(self, folder: Path) -> None:
        frame = pd.DataFrame(self._manifest, columns=list(MANIFEST_COLUMNS))
        atomic_write_bytes(folder / MANIFEST_FILE, frame.to_csv(index=False).encode())


def write_dataset(
    root: str | os.PathLike,
    interactions: Iterable[Interaction],
    info: DatasetInfo,
    *,
    overwrite: bool = False,
) -> Path:
    """Write a whole dataset into a new folder, atomically.

    The dataset is built in a temporary sibling folder and renamed into place
    at the end; on any error nothing is left at ``root``.
    """
    root = Path(root)
    if root.exists() and not overwrite:
        raise DatasetError(f"'{root}' already exists; choose another folder or pass overwrite")
    with staged_folder(root) as tmp:
        writer = DatasetWriter(tmp, info)
        for inter in interactions:
            writer.add(inter)
    return root
