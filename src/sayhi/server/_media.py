"""The station's recordings on disk: names, content types, atomic placement, removal.

A recording of a session lives at ``MEDIA_DIR/<session id>/<name>``. The
session id is a UUID and the name matches :data:`NAME_PATTERN` (checked
before any path is built), so no request can name a path outside the
folder. An upload is written to ``MEDIA_DIR/incoming`` first and renamed
into place (``os.replace``, same file system): a reader sees the old file
or the new one, never half of one, and a broken upload leaves nothing in
the session's folder.

The checks (:func:`media_kind`, :func:`is_media_upload`) are pure; the
:class:`MediaStore` does the file work.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
from pathlib import Path

__all__ = [
    "CONTENT_TYPES",
    "NAME_PATTERN",
    "MediaRefused",
    "MediaStore",
    "is_media_upload",
    "media_kind",
]

#: A recording's name: e.g. ``camera-0.mp4``, ``audio.m4a``.
NAME_PATTERN = r"^[a-z0-9][a-z0-9_-]{0,39}\.(mp4|m4a|wav|mkv)$"

#: The accepted content types and what they hold.
CONTENT_TYPES = {
    "video/mp4": "video",
    "audio/mp4": "audio",
    "audio/wav": "audio",
    "video/x-matroska": "video",
}

#: Which content types each file extension may carry.
_EXTENSIONS = {
    "mp4": ("video/mp4", "audio/mp4"),
    "m4a": ("audio/mp4",),
    "wav": ("audio/wav",),
    "mkv": ("video/x-matroska",),
}

_UPLOAD_PATH = re.compile(r"^/sessions/[^/]+/media/[^/]+$")


class MediaRefused(Exception):
    """An upload refused before any byte is stored: HTTP status and a message."""

    def __init__(self, status: int, message: str):
        super().__init__(message)
        self.status = status


def is_media_upload(method: str, path: str) -> bool:
    """Whether a request is a recording upload (its body is streamed, not buffered)."""
    return method == "PUT" and _UPLOAD_PATH.match(path) is not None


def media_kind(name: str, content_type: str | None) -> tuple[str, str]:
    """The kind (``video`` or ``audio``) and the bare content type of an upload.

    Raises
    ------
    MediaRefused
        422 for a name that does not match :data:`NAME_PATTERN`, 415 for a
        content type outside :data:`CONTENT_TYPES`, 422 for one that does
        not fit the name's extension.
    """
    if re.fullmatch(NAME_PATTERN, name) is None:
        raise MediaRefused(422, f"media name must match {NAME_PATTERN}")
    bare = (content_type or "").split(";")[0].strip().lower()
    if bare not in CONTENT_TYPES:
        raise MediaRefused(
            415, f"Content-Type must be one of {', '.join(CONTENT_TYPES)} (got {bare[:40]!r})"
        )
    extension = name.rsplit(".", 1)[1]
    if bare not in _EXTENSIONS[extension]:
        raise MediaRefused(
            422, f"a .{extension} file must be sent as {' or '.join(_EXTENSIONS[extension])}"
        )
    return CONTENT_TYPES[bare], bare


class MediaStore:
    """The media folder: created 0700, uploads placed atomically, sessions removed whole.

    Parameters
    ----------
    root : Path
        ``ServerConfig.media_folder()``.
    """

    def __init__(self, root: Path):
        self.root = Path(root)
        self.incoming = self.root / "incoming"

    def prepare(self) -> None:
        """Create the folders (0700) and remove uploads a crash left half-written."""
        self.root.mkdir(parents=True, exist_ok=True, mode=0o700)
        self.incoming.mkdir(exist_ok=True, mode=0o700)
        for leftover in self.incoming.iterdir():
            leftover.unlink(missing_ok=True)

    def new_upload(self) -> tuple[int, Path]:
        """A fresh temporary file (0600) for an upload: its descriptor and path."""
        self.incoming.mkdir(parents=True, exist_ok=True, mode=0o700)
        fd, tmp = tempfile.mkstemp(dir=self.incoming, suffix=".part")
        return fd, Path(tmp)

    def path(self, session_id: str, name: str) -> Path:
        """Where a session's recording ``name`` lives (both already validated)."""
        return self.root / session_id / name

    def place(self, tmp: Path, session_id: str, name: str) -> Path:
        """Move a finished upload into place, replacing an earlier one of that name."""
        folder = self.root / session_id
        folder.mkdir(exist_ok=True, mode=0o700)
        target = folder / name
        os.replace(tmp, target)
        return target

    def remove_sessions(self, session_ids: list[str]) -> int:
        """Delete the folders of these sessions; the number of files deleted."""
        removed = 0
        for sid in session_ids:
            folder = self.root / sid
            if folder.is_dir():
                removed += sum(1 for _ in folder.iterdir())
                shutil.rmtree(folder)
        return removed
