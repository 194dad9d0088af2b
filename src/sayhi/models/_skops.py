"""Loading skops files that someone else may have made: audit first, build only what is listed.

:func:`load_skops` reads the file once, audits it without building anything
(:func:`audit_skops`), rebuilds it with skops trusting exactly the listed
types it found, and runs the content checks of
:mod:`sayhi.models._content_checks` on the result. Every refusal is a
:class:`~sayhi.errors.ModelError` of one line naming the file and the reason.

The audit reads skops' own format (a zip of ``schema.json`` and ``.npy``
arrays): every node of the schema, wherever it sits, must use a listed loader
with a listed type (:mod:`sayhi.models._trusted`); arrays must be plain
numpy data (no object dtype) whose header matches the bytes stored, and the
file may unpack to at most :data:`MAX_UNPACKED_BYTES`.
"""

from __future__ import annotations

import io
import json
import math
import os
import re
import zipfile
from pathlib import Path

import numpy as np

from sayhi.errors import ModelError
from sayhi.models import _content_checks  # noqa: F401  registers the checks
from sayhi.models._trusted import BIT_GENERATORS, content_checks, trusted_types

__all__ = ["MAX_UNPACKED_BYTES", "audit_skops", "load_skops"]

#: Largest total size a skops file may unpack to (an SVC on the paper's 26,000
#: frames is about 0.2 GB; this bounds what a hostile file can make us allocate).
MAX_UNPACKED_BYTES = 4 << 30
_MAX_SCHEMA_BYTES = 256 << 20
_MEMBER = re.compile(r"[0-9]+\.npy")


def load_skops(path: str | os.PathLike, data: bytes | None = None) -> object:
    """Load a skops file holding only allow-listed types with sound contents.

    Parameters
    ----------
    path : path
        The file (named in messages; read unless ``data`` is given).
    data : bytes, optional
        The file's bytes, when the caller has read (and verified) them.

    Raises
    ------
    ModelError
        If the file is missing, not a skops file, holds a type or loader that
        is not on the list, an array that is not plain data or lies about its
        size, or contents that fail a check. Nothing from the file is built
        before the audit has passed.
    """
    import skops.io as sio
    from skops.io.exceptions import UntrustedTypesFoundException

    path = Path(path)
    if data is None:
        data = _read(path)
    names = audit_skops(data, path)
    try:
        obj = sio.loads(data, trusted=sorted(names))
    except UntrustedTypesFoundException as exc:  # skops' own audit found more than ours
        raise ModelError(f"'{path}' contains types sayhi does not load: {exc}") from exc
    except Exception as exc:  # skops raises assorted errors on inconsistent files
        raise ModelError(f"'{path}' cannot be rebuilt ({type(exc).__name__}: {exc})") from exc
    _check_contents(obj, path)
    return obj


def _size(n: int) -> str:
    return f"{n / (1 << 30):.1f} GiB" if n >= 1 << 30 else f"{n / (1 << 20):.1f} MiB"


def _read(path: Path) -> bytes:
    try:
        if path.stat().st_size > MAX_UNPACKED_BYTES:
            raise ModelError(f"'{path}' is larger than {_size(MAX_UNPACKED_BYTES)}")
        return path.read_bytes()
    except FileNotFoundError as exc:
        raise ModelError(f"'{path}' does not exist") from exc
    except IsADirectoryError as exc:
        raise ModelError(f"'{path}' is a folder, not a skops file") from exc


def audit_skops(data: bytes, path: str | os.PathLike) -> set[str]:
    """Check a skops file's contents against the allow-list without building anything.

    Returns
    -------
    set of str
        The full type names the file uses (all of them listed).

    Raises
    ------
    ModelError
        As :func:`load_skops`.
    """
    try:
        archive = zipfile.ZipFile(io.BytesIO(data))
        members = {info.filename: info for info in archive.infolist()}
    except (zipfile.BadZipFile, ValueError, OSError) as exc:
        raise ModelError(f"'{path}' is not a readable skops file ({exc})") from exc
    if len(members) != len(archive.infolist()):
        raise ModelError(f"'{path}' has duplicate entries")
    odd = [n for n in members if n != "schema.json" and not _MEMBER.fullmatch(n)]
    if odd or "schema.json" not in members:
        raise ModelError(f"'{path}' is not a skops file sayhi writes (entries {sorted(odd)[:3]})")
    if sum(i.file_size for i in members.values()) > MAX_UNPACKED_BYTES:
        raise ModelError(f"'{path}' unpacks to more than {_size(MAX_UNPACKED_BYTES)}")
    if members["schema.json"].file_size > _MAX_SCHEMA_BYTES:
        raise ModelError(f"'{path}' has a schema.json over {_size(_MAX_SCHEMA_BYTES)}")
    try:
        schema = json.loads(archive.read("schema.json"))
    except (ValueError, RecursionError, zipfile.BadZipFile) as exc:
        raise ModelError(f"'{path}': schema.json is not valid JSON ({type(exc).__name__})") from exc
    return _audit_nodes(schema, archive, members, path)


def _audit_nodes(schema, archive, members, path) -> set[str]:
    """Walk every dict and list of the schema (iteratively); check each node."""
    trusted = trusted_types()
    anywhere = frozenset().union(*trusted.values())
    names: set[str] = set()
    referenced = 0
    stack = [schema]
    while stack:
        item = stack.pop()
        if isinstance(item, list):
            stack.extend(item)
            continue
        if not isinstance(item, dict):
            continue
        stack.extend(item.values())
        if "__loader__" not in item:
            continue
        loader, module, cls = item.get("__loader__"), item.get("__module__"), item.get("__class__")
        if not all(isinstance(v, str) for v in (loader, module, cls)):
            raise ModelError(f"'{path}' has a malformed node ({str(item)[:80]})")
        name = f"{module}.{cls}"
        allowed = anywhere if loader == "CachedNode" else trusted.get(loader)
        if allowed is None:
            raise ModelError(f"'{path}' contains a {loader} ({name}), which sayhi never loads")
        if name not in allowed:
            raise ModelError(f"'{path}' contains type {name} ({loader}), which sayhi does not "
                             "trust; see sayhi.models.trusted_types()")  # fmt: skip
        names.add(name)
        if loader == "NdArrayNode":
            referenced += _audit_array(item, archive, members, path)
        elif loader == "RandomGeneratorNode":
            names.add(_bit_generator(item, path))
    if referenced > MAX_UNPACKED_BYTES:
        raise ModelError(f"'{path}' references more than {_size(MAX_UNPACKED_BYTES)} of arrays")
    return names


def _audit_array(node: dict, archive, members, path) -> int:
    """A stored array is plain data and its header says exactly the bytes it holds."""
    kind = node.get("type")
    if kind == "json":
        return 0
    if kind != "numpy":
        raise ModelError(f"'{path}' has an array node of unknown storage {kind!r}")
    info = members.get(node.get("file"))
    if info is None:
        raise ModelError(f"'{path}' refers to an array file {node.get('file')!r} it does not hold")
    with archive.open(info) as fh:
        try:
            version = np.lib.format.read_magic(fh)
            read = {(1, 0): np.lib.format.read_array_header_1_0,
                    (2, 0): np.lib.format.read_array_header_2_0}[version]  # fmt: skip
            shape, _, dtype = read(fh, max_header_size=10_000)
        except (ValueError, KeyError, OSError, SyntaxError) as exc:
            raise ModelError(f"'{path}': {info.filename} is not a numpy array file") from exc
        header = fh.tell()
    if dtype.hasobject:
        raise ModelError(f"'{path}': {info.filename} holds Python objects, not plain data")
    declared = math.prod(shape) * dtype.itemsize
    if declared > MAX_UNPACKED_BYTES or header + declared != info.file_size:
        raise ModelError(f"'{path}': {info.filename} declares shape {shape} of {dtype} "
                         f"({declared} bytes) but holds {info.file_size - header}")  # fmt: skip
    return info.file_size


def _bit_generator(node: dict, path) -> str:
    """The bit generator a Generator node names in its data (skops calls it)."""
    try:
        raw = node["content"]["bit_generator"]["content"]["bit_generator"]["content"]
        name = f"numpy.random.{json.loads(raw)}"
    except (KeyError, TypeError, ValueError) as exc:
        raise ModelError(f"'{path}' has a malformed random generator") from exc
    if name not in BIT_GENERATORS:
        raise ModelError(f"'{path}' names {name} as a bit generator, which sayhi does not trust")
    return name


def _check_contents(obj: object, path: Path) -> None:
    """Run the registered content checks on every object reachable from ``obj``."""
    checks = content_checks()
    seen: set[int] = set()
    stack = [obj]
    while stack:
        item = stack.pop()
        if id(item) in seen or isinstance(
            item, (str, bytes, int, float, type, np.ndarray, np.generic)
        ):
            continue
        seen.add(id(item))
        if isinstance(item, dict):
            stack.extend(item.values())
            continue
        if isinstance(item, (list, tuple)):
            stack.extend(item)
            continue
        kind = type(item)
        check = checks.get(f"{kind.__module__}.{kind.__qualname__}")
        if check is not None:
            try:
                problem = check(item)
            except Exception as exc:  # noqa: BLE001  a malformed object cannot be checked
                problem = f"a {kind.__name__} cannot be checked ({type(exc).__name__}: {exc})"
            if problem:
                raise ModelError(f"'{path}': {problem}")
        stack.extend(getattr(item, "__dict__", {}).values())
