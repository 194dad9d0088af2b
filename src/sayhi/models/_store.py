"""Model folders on disk: a manifest plus weights in formats that load safely.

A trained model is a folder::

    manifest.json     kind, format version, schema id, labels, feature groups,
                      parameters, training-data summary, metrics, versions
    <weights files>   safetensors (torch), skops (scikit-learn): neither runs
                      arbitrary code when loaded (unlike pickle)

Folders are written into a temporary sibling and renamed into place, so a
failed save leaves nothing half-written.
"""

from __future__ import annotations

import json
import os
from datetime import UTC, datetime
from pathlib import Path

from sayhi._atomic import staged_folder
from sayhi._versions import library_versions
from sayhi.errors import ModelError
from sayhi.schema import LABELS, SCHEMA_ID

__all__ = ["MODEL_FORMAT_VERSION", "staged_folder", "write_manifest", "read_manifest", "versions"]

MODEL_FORMAT_VERSION = 1
MANIFEST = "manifest.json"


def versions() -> dict[str, str]:
    """Versions of the libraries a model depends on (recorded in its manifest)."""
    return library_versions(
        ("sayhi", "numpy", "scikit-learn", "torch", "darts", "skops", "safetensors")
    )


def write_manifest(folder: str | os.PathLike, kind: str, **fields) -> dict:
    """Write ``manifest.json`` for a model of ``kind`` with extra ``fields``."""
    manifest = {
        "kind": kind,
        "format_version": MODEL_FORMAT_VERSION,
        "schema_id": SCHEMA_ID,
        "labels": list(LABELS),
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "versions": versions(),
        **fields,
    }
    Path(folder, MANIFEST).write_text(json.dumps(manifest, indent=2, default=_jsonable))
    return manifest


def read_manifest(folder: str | os.PathLike, kind: str) -> dict:
    """Read and check a model manifest.

    Raises
    ------
    ModelError
        If the folder or manifest is missing or unreadable, the model is of
        another kind, or it was trained on another feature schema.
    """
    folder = Path(folder)
    path = folder / MANIFEST
    if not folder.is_dir():
        raise ModelError(f"model folder '{folder}' does not exist (train one with `sayhi train`)")
    try:
        manifest = json.loads(path.read_text())
    except FileNotFoundError as exc:
        raise ModelError(f"'{folder}' is not a sayhi model folder (no {MANIFEST})") from exc
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelError(f"'{path}' is not valid JSON ({exc})") from exc
    if manifest.get("kind") != kind:
        raise ModelError(f"'{folder}' holds a {manifest.get('kind')!r} model, expected {kind!r}")
    if manifest.get("format_version") != MODEL_FORMAT_VERSION:
        raise ModelError(
            f"'{folder}' has model format {manifest.get('format_version')}, this sayhi reads "
            f"{MODEL_FORMAT_VERSION}"
        )
    if manifest.get("schema_id") != SCHEMA_ID:
        raise ModelError(
            f"'{folder}' was trained on feature schema {manifest.get('schema_id')!r}, this sayhi "
            f"uses {SCHEMA_ID!r}; retrain it on a dataset of this schema"
        )
    if tuple(manifest.get("labels", ())) != LABELS:
        raise ModelError(f"'{folder}' predicts labels {manifest.get('labels')}, expected {LABELS}")
    return manifest


def _jsonable(value):
    import numpy as np

    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, Path):
        return str(value)
    raise TypeError(f"not JSON serialisable: {type(value).__name__}")
