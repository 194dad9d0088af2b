"""The station's microphone (``--audio SOURCE``): the audio edge of the live loop.

``SOURCE`` that is an existing path is a file, read with PyAV (any
container FFmpeg reads: wav, m4a, mp4, mkv: its first audio stream);
anything else names a capture device of PortAudio (``sounddevice``: a
number or a name, ``default``). Either way the samples are resampled to
16 kHz mono float32 and handed on in chunks of :data:`CHUNK` samples (32 ms,
what Silero VAD takes), each with its time on the loop's clock (samples
since the start / 16 000).

Read on its own thread (:class:`AudioReader`): a file is played at real
time when the video is (``--realtime``), else as fast as the consumer takes
it; a device delivers at its own rate.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from sayhi.errors import ConfigError, SayhiError

__all__ = [
    "CHUNK",
    "RATE",
    "AudioError",
    "AudioReader",
    "check_source",
    "file_chunks",
    "read_audio",
]

RATE = 16_000
CHUNK = 512  # 32 ms at 16 kHz


class AudioError(SayhiError, OSError):
    """An audio file or device that cannot be read."""


def _decoded(path: str | os.PathLike) -> Iterator[np.ndarray]:
    """The file's first audio stream as 16 kHz mono float32 blocks (any size)."""
    import av

    try:
        container = av.open(str(path))
    except (av.error.FFmpegError, OSError) as exc:
        raise AudioError(f"audio '{path}' could not be opened: {exc}") from exc
    try:
        if not container.streams.audio:
            raise AudioError(f"'{path}' has no audio stream")
        resampler = av.AudioResampler(format="flt", layout="mono", rate=RATE)
        try:
            for frame in container.decode(audio=0):
                for out in resampler.resample(frame):
                    yield out.to_ndarray().reshape(-1)
            for out in resampler.resample(None):
                yield out.to_ndarray().reshape(-1)
        except av.error.FFmpegError as exc:
            raise AudioError(f"audio '{path}' could not be decoded ({exc}; truncated?)") from exc
    finally:
        container.close()


def check_source(source: str) -> str:
    """``"file"`` or ``"device"`` for ``--audio SOURCE``, checked now (not on the thread).

    Raises
    ------
    ConfigError
        A path that does not exist, a file without audio FFmpeg can decode, a
        device PortAudio does not know.
    """
    path = Path(source)
    if path.is_file():
        try:
            next(iter(_decoded(path)), None)
        except AudioError as exc:
            raise ConfigError(f"--audio: {exc}") from exc
        return "file"
    if path.suffix or "/" in source or os.sep in source:
        raise ConfigError(f"--audio '{source}' does not exist (a file), and is no device name")
    try:
        import sounddevice as sd

        sd.query_devices(int(source) if source.isdigit() else source, kind="input")
    except (OSError, ValueError) as exc:  # no PortAudio; an unknown device
        raise ConfigError(f"--audio {source!r}: no such capture device ({exc}); "
                          "give a file or one of `python -m sounddevice`") from exc  # fmt: skip
    return "device"


def _chunked(blocks: Iterator[np.ndarray], size: int = CHUNK) -> Iterator[np.ndarray]:
    """Blocks of any size -> chunks of ``size`` samples (the last one zero-padded)."""
    buf = np.zeros(0, dtype=np.float32)
    for block in blocks:
        buf = np.concatenate([buf, block.astype(np.float32, copy=False)])
        while len(buf) >= size:
            yield buf[:size]
            buf = buf[size:]
    if len(buf):
        yield np.concatenate([buf, np.zeros(size - len(buf), dtype=np.float32)])


def file_chunks(path: str | os.PathLike) -> Iterator[np.ndarray]:
    """A file's audio as 16 kHz mono chunks of :data:`CHUNK` samples."""
    return _chunked(_decoded(path))


def read_audio(path: str | os.PathLike) -> np.ndarray:
    """A whole file as 16 kHz mono float32 (for offline use: ``sayhi labels from-audio``)."""
    blocks = list(_decoded(path))
    return np.concatenate(blocks) if blocks else np.zeros(0, dtype=np.float32)


def _device_chunks(device: str, stop: threading.Event) -> Iterator[np.ndarray]:
    """A PortAudio capture device as chunks (``sounddevice``), until ``stop``."""
    import queue

    try:
        import sounddevice as sd
    except OSError as exc:  # the package is there, PortAudio is not
        raise AudioError(f"--audio {device!r}: no PortAudio ({exc})") from exc
    q: queue.Queue = queue.Queue(maxsize=64)

    def callback(indata, frames, when, status):
        try:
            q.put_nowait(indata[:, 0].copy())
        except queue.Full:
            pass  # the consumer stalled: a chunk is lost, not queued without end

    dev = int(device) if device.isdigit() else (None if device == "default" else device)
    try:
        stream = sd.InputStream(samplerate=RATE, channels=1, dtype="float32", blocksize=CHUNK,
                                device=dev, callback=callback)  # fmt: skip
    except Exception as exc:  # sounddevice.PortAudioError, ValueError for an unknown name
        raise AudioError(f"--audio {device!r} is neither a file nor a capture device "
                         f"that opens ({exc})") from exc  # fmt: skip
    with stream:
        while not stop.is_set():
            try:
                yield q.get(timeout=0.5)
            except queue.Empty:
                continue


class AudioReader:
    """Audio chunks on their own thread, handed to ``sink(t, chunk)`` (t: the chunk's start).

    Parameters
    ----------
    source : str
        An existing file, else a capture device (see the module docstring).
    sink : callable
        ``sink(t, chunk)``, called on the reader's thread; it may block (the
        VAD's bounded queue): a file run as fast as possible then waits.
    realtime : bool
        A file: play it at real time (else as fast as ``sink`` takes it).
    notice : callable
    on_end : callable
        Called on the thread once the audio has ended (or failed).

    Raises
    ------
    ConfigError
        If ``source`` is empty.
    """

    def __init__(self, source: str, sink: Callable[[float, np.ndarray], None], *,
                 realtime: bool = True, notice: Callable[[str], None] = print,
                 on_end: Callable[[], None] = lambda: None):  # fmt: skip
        if not source:
            raise ConfigError("--audio needs a file or a capture device")
        self.source, self.sink, self.notice, self.on_end = source, sink, notice, on_end
        self.is_file = Path(source).is_file()
        self.realtime = realtime or not self.is_file
        self._stop = threading.Event()
        self.error: Exception | None = None
        self.ended = threading.Event()
        self.n_chunks = 0
        self._thread = threading.Thread(target=self._run, name="audio", daemon=True)

    def chunks(self) -> Iterator[np.ndarray]:
        return file_chunks(self.source) if self.is_file else _device_chunks(self.source, self._stop)

    def start(self) -> None:
        self._t0 = time.monotonic()
        self._thread.start()

    def _run(self) -> None:
        try:
            for n, chunk in enumerate(self.chunks()):
                if self._stop.is_set():
                    return
                t = n * CHUNK / RATE
                if self.realtime and self.is_file:
                    delay = self._t0 + t + CHUNK / RATE - time.monotonic()
                    if delay > 0:
                        time.sleep(delay)  # a chunk is there once it has been "heard"
                self.sink(t, chunk)
                self.n_chunks = n + 1
        except Exception as exc:  # the station goes on without voice activity: said once
            self.error = exc
            self.notice(f"audio {self.source!r} stopped ({exc}); no voice activity from now on")
        finally:
            self.ended.set()
            self.on_end()

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
