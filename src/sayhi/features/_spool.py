"""Every person's row of every frame, kept on disk while a video is extracted.

Which person becomes the interaction is only known at the end of a video
(:func:`sayhi.features.choose_person` needs every track), but keeping every
row in memory costs ~7 KB per person and frame: half a gigabyte an hour. The
spool writes each row (N_FEATURES float32) to a temporary file as it comes and
keeps only a few bytes per row in memory (frame, person, detection flags,
distance), so memory stays flat in video length; the chosen person's rows
are read back in chunks and streamed to the dataset.

The file lives in the system's temporary folder (``TMPDIR``) and is removed
when the spool is closed or garbage-collected. Pickled (a worker process
returning its result), the spool's file changes owner: the receiving side
removes it. :meth:`RowSpool.to_memory` reads it into the object for a
machine that cannot see the file (a Dask worker).
"""

from __future__ import annotations

import os
import tempfile
import weakref
from array import array
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from sayhi.schema import N_FEATURES, PARTS

__all__ = ["RowSpool"]

_ROW_BYTES = N_FEATURES * 4
#: Output frames per chunk read back (~1.7 MB of float32).
CHUNK_FRAMES = 256


def _unlink(path: str) -> None:
    Path(path).unlink(missing_ok=True)


class RowSpool:
    """Rows of people per frame, appended in frame order; read back one person at a time."""

    def __init__(self) -> None:
        fd, path = tempfile.mkstemp(prefix=".sayhi-rows.", suffix=".spool.tmp")
        self.path = path
        self._fh: BinaryIO | None = os.fdopen(fd, "wb")
        self._data: bytes | None = None
        self.frame = array("i")
        self.person = array("i")
        self.distance = array("f")
        self.flags = array("B")  # detected parts, one bit each in PARTS order
        self._finalizer = weakref.finalize(self, _unlink, path)

    def __len__(self) -> int:
        return len(self.frame)

    def add(self, frame: int, person_id: int, features, detected, distance: float) -> None:
        """Append one person's row of output frame ``frame``."""
        assert self._fh is not None, "the spool is sealed"
        self._fh.write(np.ascontiguousarray(features, dtype=np.float32).tobytes())
        self.frame.append(frame)
        self.person.append(person_id)
        self.distance.append(distance)
        self.flags.append(sum(1 << j for j, d in enumerate(detected) if d))

    def seal(self) -> None:
        """No more rows: flush and close the file (reading needs it)."""
        if self._fh is not None:
            self._fh.close()
            self._fh = None

    def close(self) -> None:
        """Remove the file."""
        self.seal()
        self._finalizer()

    def to_memory(self) -> None:
        """Read the file into this object and remove it (for another machine)."""
        self.seal()
        self._data = Path(self.path).read_bytes()
        self._finalizer()

    def __getstate__(self) -> dict:
        self.seal()
        state = {k: v for k, v in self.__dict__.items() if k not in ("_fh", "_finalizer")}
        if self._data is None:
            self._finalizer.detach()  # the unpickled copy owns the file now
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._fh = None
        self._finalizer = weakref.finalize(self, _unlink, self.path)
        if self._data is not None:
            self._finalizer.detach()

    def detected_of(self, person_id: int | None, lo: int, hi: int) -> np.ndarray:
        """Detection flags (hi - lo, 4) of one person over output frames [lo, hi)."""
        out = np.zeros((hi - lo, len(PARTS)), dtype=bool)
        frames, rows = self._rows_of(person_id, lo, hi)
        bits = np.frombuffer(self.flags, dtype=np.uint8)[rows]
        for j in range(len(PARTS)):
            out[frames - lo, j] = (bits >> j) & 1
        return out

    def _rows_of(self, person_id: int | None, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        frame = np.frombuffer(self.frame, dtype=np.int32)
        if person_id is None or not len(frame):
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        person = np.frombuffer(self.person, dtype=np.int32)
        a, b = np.searchsorted(frame, [lo, hi])  # appended in frame order
        rows = a + np.flatnonzero(person[a:b] == person_id)
        return frame[rows].astype(np.int64), rows

    def chunks(
        self, person_id: int | None, lo: int, hi: int, size: int = CHUNK_FRAMES
    ) -> Iterator[tuple[np.ndarray, np.ndarray]]:
        """One person's (features, detected) over output frames [lo, hi), ``size`` at a time.

        Frames without them are zeros with no flag (as the schema wants).
        """
        self.seal()
        with open(os.devnull if self._data is not None else self.path, "rb") as fh:
            for start in range(lo, hi, size):
                end = min(hi, start + size)
                feats = np.zeros((end - start, N_FEATURES), dtype=np.float32)
                frames, rows = self._rows_of(person_id, start, end)
                for f, r in zip(frames - start, rows, strict=True):
                    feats[f] = self._read(fh, int(r))
                yield feats, self.detected_of(person_id, start, end)

    def _read(self, fh, row: int) -> np.ndarray:
        if self._data is not None:
            return np.frombuffer(self._data, dtype=np.float32, count=N_FEATURES,
                                 offset=row * _ROW_BYTES)  # fmt: skip
        fh.seek(row * _ROW_BYTES)
        return np.frombuffer(fh.read(_ROW_BYTES), dtype=np.float32)
