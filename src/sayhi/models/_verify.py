"""What a model folder holds, checked without loading its weights (``sayhi models verify``).

:func:`verify_model_folder` verifies a folder of any kind as loading would
before building anything: the manifest, every file's sha256, no links or
stray files; the type audit of every skops file against sayhi's allow-list;
the header of every safetensors file. Nested model folders (a timing model's
``forecaster/``) are verified the same way.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

from sayhi.errors import ModelError
from sayhi.models._store import MANIFEST, read_manifest

__all__ = ["FolderReport", "verify_model_folder"]


@dataclass(frozen=True)
class FolderReport:
    """A verified model folder: its manifest and what each file holds.

    Attributes
    ----------
    folder : Path
    manifest : dict
        The manifest as written (kind, schema, training summary, versions, files).
    fingerprint : str
        sha256 of ``manifest.json``: it covers every file through their hashes.
    contents : dict
        Per file: ``"skops: N types, all on sayhi's list"``, ``"safetensors: N tensors"``,
        or ``"model folder"`` for a nested manifest.
    nested : list of FolderReport
        Nested model folders.
    """

    folder: Path
    manifest: dict
    fingerprint: str
    contents: dict[str, str] = field(default_factory=dict)
    nested: list[FolderReport] = field(default_factory=list)


def verify_model_folder(folder: str | os.PathLike) -> FolderReport:
    """Verify a model folder of any kind without loading its weights.

    Raises
    ------
    ModelError
        If loading the folder would be refused: a missing, unreadable or
        foreign manifest, a changed, missing or extra file, a link, a skops
        file with a type off the allow-list, a weights file that is not
        safetensors.
    """
    from sayhi.models._skops import audit_skops

    folder = Path(folder)
    manifest = read_manifest(folder, None)
    fingerprint = hashlib.sha256((folder / MANIFEST).read_bytes()).hexdigest()
    contents: dict[str, str] = {}
    nested = []
    for rel in sorted(manifest["files"]):
        path = folder / rel
        if rel.endswith("/" + MANIFEST):
            nested.append(verify_model_folder(path.parent))
            contents[rel] = "model folder"
        elif path.suffix == ".skops":
            n = len(audit_skops(path.read_bytes(), path))
            contents[rel] = f"skops: {n} types, all on sayhi's list"
        elif path.suffix == ".safetensors":
            contents[rel] = f"safetensors: {_safetensors_tensors(path)} tensors"
    return FolderReport(folder, manifest, fingerprint, contents, nested)


def _safetensors_tensors(path: Path) -> int:
    """Number of tensors in a safetensors file, from its header only."""
    from safetensors import SafetensorError, safe_open

    try:
        with safe_open(str(path), framework="numpy") as fh:
            return len(list(fh.keys()))
    except (SafetensorError, OSError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ModelError(f"'{path}' is not a safetensors file ({first})") from exc
