"""Model folders on disk: a manifest, weights in formats that load safely, file hashes.

A trained model is a folder::

    manifest.json     kind, format version, schema id, the feature parts it
                      was trained with, labels, feature groups,
                      parameters, training-data summary, metrics, versions,
                      and "files": the sha256 and size of every other file
    <weights files>   safetensors (torch), skops (scikit-learn): neither runs
                      arbitrary code when loaded (unlike pickle); skops files
                      are audited against sayhi's allow-list first
                      (sayhi.models._trusted)

Folders are written into a temporary sibling and renamed into place, so a
failed save leaves nothing half-written. :func:`write_manifest` is written
last and hashes everything already in the folder; :func:`read_manifest`
refuses a folder whose files differ from that list in any way: a changed,
missing or extra file, a symbolic link, a path leaving the folder. Every
model kind that writes and reads its folder with these two gets this.

Folders of format 1 (before file hashes) are refused with a message to
retrain: their files cannot be checked, and accepting them with a warning
would let a hostile folder claim to be old.

The hashes are not a signature: whoever can edit the files can edit the
manifest. They make a folder one checkable thing (its fingerprint, the
sha256 of ``manifest.json``, covers every file), catch corruption and swapped
files, and stop a loader from reading anything but the files listed.
"""

from __future__ import annotations

import hashlib
import json
import os
from datetime import UTC, datetime
from pathlib import Path, PurePosixPath

from sayhi._atomic import staged_folder
from sayhi._versions import library_versions
from sayhi.errors import ModelError
from sayhi.schema import BASE_PARTS, KNOWN_SCHEMAS, LABELS, LAYOUT, SCHEMA_ID, schema_id

__all__ = [
    "MODEL_FORMAT_VERSION", "file_hashes", "listed_file", "model_parts", "read_manifest",
    "staged_folder",
    "verify_files", "versions", "write_manifest",
]  # fmt: skip

MODEL_FORMAT_VERSION = 2  # 2: the manifest lists every file's sha256
MANIFEST = "manifest.json"
_MAX_MANIFEST_BYTES = 16 << 20


def versions() -> dict[str, str]:
    """Versions of the libraries a model depends on (recorded in its manifest)."""
    return library_versions(
        ("sayhi", "numpy", "scikit-learn", "torch", "darts", "skops", "safetensors")
    )


def write_manifest(folder: str | os.PathLike, kind: str, *, parts=None, **fields) -> dict:
    """Write ``manifest.json`` for a model of ``kind`` with extra ``fields``.

    ``parts``: the feature parts the model was trained with (names; None: the
    parts every dataset has, ``BASE_PARTS``). Applied to rows, the model sees the other parts absent,
    as in training; data lacking one of its parts is refused
    (:func:`sayhi.timing.check_policy_parts`).

    Call it last: it records the sha256 of every file already in ``folder``
    (``files``), and loading refuses any file not recorded.
    """
    names = list(BASE_PARTS if parts is None else parts)
    schema_id(names)  # SchemaError for an unknown part
    manifest = {
        "kind": kind,
        "format_version": MODEL_FORMAT_VERSION,
        "schema_id": SCHEMA_ID,
        "parts": [p.name for p in LAYOUT if p.name in names],
        "labels": list(LABELS),
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "versions": versions(),
        **fields,
        "files": file_hashes(folder),
    }
    Path(folder, MANIFEST).write_text(json.dumps(manifest, indent=2, default=_jsonable))
    return manifest


def read_manifest(folder: str | os.PathLike, kind: str | None) -> dict:
    """Read and check a model manifest, and verify the folder's files against it.

    Parameters
    ----------
    folder : path
    kind : str or None
        The model kind expected (None: any).

    Raises
    ------
    ModelError
        If the folder or manifest is missing or unreadable, the model is of
        another kind, format or feature schema, or its files differ from the
        manifest (:func:`verify_files`).
    """
    folder = Path(folder)
    manifest = _load_manifest(folder)
    if kind is not None and manifest.get("kind") != kind:
        raise ModelError(f"'{folder}' holds a {manifest.get('kind')!r} model, expected {kind!r}")
    if manifest.get("schema_id") != SCHEMA_ID:
        raise ModelError(_schema_problem(folder, manifest.get("schema_id")))
    try:
        model_parts(manifest)
    except ValueError as exc:
        raise ModelError(f"'{folder}': {exc}") from exc
    if tuple(manifest.get("labels", ())) != LABELS:
        raise ModelError(f"'{folder}' predicts labels {manifest.get('labels')}, expected {LABELS}")
    if manifest.get("format_version") == 1:
        raise ModelError(
            f"'{folder}' was saved by an older sayhi without file hashes, so its files cannot "
            "be checked; retrain it with `sayhi train`"
        )
    if manifest.get("format_version") != MODEL_FORMAT_VERSION:
        raise ModelError(
            f"'{folder}' has model format {manifest.get('format_version')}, this sayhi reads "
            f"{MODEL_FORMAT_VERSION}"
        )
    verify_files(folder, manifest)
    return manifest


def _schema_problem(folder: Path, schema) -> str:
    if schema in KNOWN_SCHEMAS:  # a layout of before a part was added
        older = {p.name for p in KNOWN_SCHEMAS[schema]}
        new = ", ".join(p.name for p in LAYOUT if p.name not in older)
        return (f"'{folder}' was trained on feature schema {schema!r}, from before the feature "
                f"part(s) {new}; its rows are narrower than this sayhi's ({SCHEMA_ID!r}): "
                "retrain it (`sayhi train`; its datasets still load)")  # fmt: skip
    return (f"'{folder}' was trained on feature schema {schema!r}, this sayhi "
            f"uses {SCHEMA_ID!r}; retrain it on a dataset of this schema")


def model_parts(manifest: dict) -> tuple[str, ...]:
    """The feature parts a model was trained with (its manifest's ``parts``; all if absent).

    Raises ValueError (SchemaError) for a part this sayhi does not know.
    """
    names = manifest.get("parts")
    if names is None:
        return tuple(p.name for p in LAYOUT)
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        raise ValueError(f"the manifest's parts must be a list of names, got {names!r}")
    schema_id(names)
    return tuple(p.name for p in LAYOUT if p.name in names)


def _load_manifest(folder: Path) -> dict:
    path = folder / MANIFEST
    if not folder.is_dir():
        raise ModelError(f"model folder '{folder}' does not exist (train one with `sayhi train`)")
    if path.is_symlink() or (path.exists() and not path.is_file()):
        raise ModelError(f"'{path}' is not a plain file; model folders hold plain files only")
    try:
        if path.stat().st_size > _MAX_MANIFEST_BYTES:
            raise ModelError(f"'{path}' is larger than {_MAX_MANIFEST_BYTES >> 20} MiB")
        manifest = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ModelError(f"'{folder}' is not a sayhi model folder (no {MANIFEST})") from exc
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as exc:
        raise ModelError(f"'{path}' is not valid JSON ({exc})") from exc
    if not isinstance(manifest, dict):
        raise ModelError(f"'{path}' is not a model manifest (not a JSON object)")
    return manifest


def file_hashes(folder: str | os.PathLike) -> dict[str, dict]:
    """``{relative path: {"sha256": hex, "bytes": size}}`` of every file but the manifest.

    Raises
    ------
    ModelError
        If the folder holds a symbolic link or anything but plain files and folders.
    """
    folder = Path(folder)
    return {rel: {"sha256": _sha256(folder / rel), "bytes": (folder / rel).stat().st_size}
            for rel in _plain_files(folder)}  # fmt: skip


def _plain_files(folder: Path) -> list[str]:
    """Relative POSIX paths of the files under ``folder`` (not following links), sorted."""
    found = []
    for root, dirs, files in os.walk(folder, followlinks=False):
        for name in sorted(dirs + files):
            path = Path(root, name)
            rel = path.relative_to(folder).as_posix()
            if path.is_symlink():
                raise ModelError(f"'{folder}' holds a symbolic link '{rel}'; model folders hold "
                                 "plain files only")  # fmt: skip
            if name in files and not path.is_file():
                raise ModelError(f"'{folder}' holds '{rel}', which is not a plain file")
            if name in files and rel != MANIFEST:
                found.append(rel)
    return sorted(found)


def _sha256(path: Path) -> str:
    with open(path, "rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


def verify_files(folder: str | os.PathLike, manifest: dict) -> None:
    """Check that ``folder`` holds exactly the files its manifest lists, unchanged.

    Raises
    ------
    ModelError
        If a listed path is not a plain relative path inside the folder, a
        file is missing, extra, of another size or sha256, or the folder holds
        a symbolic link.
    """
    folder = Path(folder)
    listed = manifest.get("files")
    if not isinstance(listed, dict) or not all(
        isinstance(v, dict) and isinstance(v.get("sha256"), str) and isinstance(v.get("bytes"), int)
        for v in listed.values()
    ):
        raise ModelError(f"'{folder / MANIFEST}' has no valid list of file hashes ('files')")
    for rel in listed:
        _check_relative(folder, rel)
    present = _plain_files(folder)
    extra = sorted(set(present) - set(listed))
    if extra:
        raise ModelError(f"'{folder}' holds '{extra[0]}', which its manifest does not list; "
                         "model folders hold only the files they were saved with")  # fmt: skip
    missing = sorted(set(listed) - set(present))
    if missing:
        raise ModelError(f"'{folder}' lacks '{missing[0]}', listed in its manifest")
    for rel, entry in listed.items():
        path = folder / rel
        if path.stat().st_size != entry["bytes"] or _sha256(path) != entry["sha256"]:
            raise ModelError(f"'{path}' differs from the file the model was saved with (sha256 "
                             "mismatch): the folder is damaged or was altered")  # fmt: skip


def _check_relative(folder: Path, rel) -> None:
    pure = PurePosixPath(rel) if isinstance(rel, str) else None
    if (
        pure is None
        or pure.is_absolute()
        or "\\" in rel
        or rel != pure.as_posix()
        or any(part in ("..", ".", "") for part in rel.split("/"))
        or rel == MANIFEST
    ):
        raise ModelError(f"'{folder / MANIFEST}' lists {rel!r}, which is not a file inside the "
                         "folder")  # fmt: skip


def listed_file(folder: str | os.PathLike, manifest: dict, rel: str) -> Path:
    """The path of ``rel`` in a verified folder; refuse a name its manifest does not list.

    Use it for every file name a manifest field gives (e.g. a weights file),
    so a manifest cannot point a loader outside its folder.
    """
    if not isinstance(rel, str) or rel not in (manifest.get("files") or {}):
        raise ModelError(f"'{Path(folder) / MANIFEST}' names {rel!r}, which is not one of its "
                         "listed files")  # fmt: skip
    return Path(folder) / rel


def _jsonable(value):
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
