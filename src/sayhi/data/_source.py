"""Where an interaction comes from: its id from a file name, and its manifest ``source``.

Both are made here, in ``data``, because the extractor writes them and the
annotation importer reads them back: the two must agree on a name and on
where frame 0 sits in the video.
"""

from __future__ import annotations

import re
import unicodedata
from pathlib import Path

__all__ = ["interaction_id_from_name", "parse_source", "source_of"]

#: An id is a file name on every common file system: at most this many UTF-8 bytes.
_MAX_ID_BYTES = 120


def interaction_id_from_name(name: str) -> str:
    """A valid interaction id from a file name or stem.

    NFC-normalised (so ``Ölgemälde`` typed on macOS and on Linux is one id),
    Unicode letters and digits kept, every other character (spaces, ``/``,
    ``:``, punctuation other than ``.``, ``_``, ``-``) becomes ``_``, leading
    ``.``/``_``/``-`` dropped, cut to 120 UTF-8 bytes; ``"video"`` if nothing is left.

    Examples
    --------
    >>> interaction_id_from_name("Ölgemälde im Saal 3")
    'Ölgemälde_im_Saal_3'
    """
    text = unicodedata.normalize("NFC", str(name))
    stem = re.sub(r"[^\w.-]", "_", text).lstrip("._-")
    out = stem.encode("utf-8")[:_MAX_ID_BYTES].decode("utf-8", "ignore")
    return out or "video"


def source_of(path, start_s: float = 0.0, end_s: float | None = None) -> str:
    """The manifest's ``source`` of a (trimmed) video, as a W3C media fragment.

    ``clip.mp4`` untrimmed, ``clip.mp4#t=12.300,40.000`` trimmed; frame 0 of
    the interaction is at video time ``start_s``. :func:`parse_source` reads
    the offset back (the renderer and ``sayhi labels apply`` use it).
    """
    path = str(Path(path).resolve())
    if not start_s and end_s is None:
        return path
    return f"{path}#t={start_s:.3f}" + ("" if end_s is None else f",{end_s:.3f}")


_FRAGMENT = re.compile(r"^(?P<path>.*)#t=(?P<start>[0-9.]+)(,(?P<end>[0-9.]+))?$")


def parse_source(source: str) -> tuple[Path, float]:
    """Path and start offset (s, video time of frame 0) of a manifest ``source``."""
    m = _FRAGMENT.match(str(source))
    if m is None:
        return Path(source), 0.0
    return Path(m["path"]), float(m["start"])
