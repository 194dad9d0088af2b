"""Test audio: speech synthesized by espeak-ng, museum-like noise, muxed with real video.

espeak-ng (Debian's ``espeak-ng``; .ci/run installs it) speaks the visitor's
words; the noise is babble (several other synthesized voices at once, far
and overlapping) plus pink noise, mixed at a known SNR. Nothing is
downloaded. Tests that need espeak-ng skip with the reason when it is absent.
"""

from __future__ import annotations

import functools
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

RATE = 16_000
ESPEAK = shutil.which("espeak-ng")
needs_espeak = pytest.mark.skipif(
    ESPEAK is None, reason="espeak-ng is not installed (apt-get install espeak-ng; .ci/run does)"
)

_BABBLE = [("en+m3", "The painting in the next room was finished in sixteen forty two."),
           ("de+f2", "Wir gehen nachher noch in die Cafeteria, kommst du mit?"),
           ("fr+m1", "Regarde cette sculpture, elle est vraiment magnifique."),
           ("en+f4", "Do you know where the exit to the garden is, please?"),
           ("de+m5", "Die Ausstellung ist bis Ende des Monats geöffnet."),
           ("es+f1", "Me gusta mucho el museo, volveremos el domingo.")]  # fmt: skip


@functools.lru_cache(maxsize=64)
def _spoken(text: str, voice: str, speed: int) -> np.ndarray:
    from sayhi.runtime.audio import read_audio

    out = subprocess.run([ESPEAK, "-v", voice, "-s", str(speed), "--stdout", text],
                         capture_output=True, check=True).stdout  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "speech.wav"
        path.write_bytes(out)
        return read_audio(path)


def speak(text: str, voice: str = "en", *, speed: int = 160) -> np.ndarray:
    """espeak-ng's speech of ``text`` as 16 kHz mono float32 (its leading silence kept)."""
    return _spoken(text, voice, speed).copy()


def true_onset(speech: np.ndarray, rel_db: float = -35.0) -> float:
    """Seconds to the first 10 ms of ``speech`` within ``rel_db`` of its loudest 10 ms."""
    frames = speech[: len(speech) // 160 * 160].reshape(-1, 160)
    rms = np.sqrt((frames**2).mean(axis=1)) + 1e-12
    loud = 20 * np.log10(rms / rms.max()) > rel_db
    return float(np.argmax(loud) * 160 / RATE)


def pink_noise(n: int, rng: np.random.Generator) -> np.ndarray:
    """Unit-RMS pink (1/f power) noise of ``n`` samples."""
    spectrum = np.fft.rfft(rng.standard_normal(n))
    f = np.fft.rfftfreq(n, 1 / RATE)
    spectrum[1:] /= np.sqrt(f[1:])
    spectrum[0] = 0
    x = np.fft.irfft(spectrum, n)
    return (x / np.sqrt((x**2).mean())).astype(np.float32)


def _reverb(x: np.ndarray, rng: np.random.Generator, rt60_s: float = 0.8) -> np.ndarray:
    """``x`` in a hall: convolved with exponentially decaying noise (RT60 ``rt60_s``)."""
    from scipy.signal import fftconvolve

    t = np.arange(int(rt60_s * RATE)) / RATE
    ir = rng.standard_normal(len(t)) * np.exp(-6.9 * t / rt60_s)
    ir[0] = 0.0
    return fftconvolve(x, ir / np.sqrt((ir**2).sum()))[: len(x)].astype(np.float32)


def babble(n: int, rng: np.random.Generator, talkers: int = 18) -> np.ndarray:
    """Unit-RMS babble: ``talkers`` other voices, each looped from a random offset, at once,
    reverberant (a museum hall: many visitors, none near the microphone)."""
    out = np.zeros(n, dtype=np.float32)
    for k in range(talkers):
        voice, text = _BABBLE[k % len(_BABBLE)]
        v = speak(text, voice, speed=140 + 10 * (k // len(_BABBLE)))
        v = np.tile(v, n // len(v) + 2)
        start = int(rng.integers(0, len(v) - n))
        out += v[start : start + n] / (np.sqrt((v**2).mean()) + 1e-9)
    out = _reverb(out, rng)
    return out / np.sqrt((out**2).mean())


def museum_noise(n: int, seed: int = 0, babble_share: float = 0.5,
                 rms: float = 0.02) -> np.ndarray:  # fmt: skip
    """Museum-like noise of RMS ``rms`` (-34 dBFS): babble and pink noise, ``babble_share``
    of the power babble."""
    rng = np.random.default_rng(seed)
    mix = np.sqrt(babble_share) * babble(n, rng) + np.sqrt(1 - babble_share) * pink_noise(n, rng)
    return (rms * mix / np.sqrt((mix**2).mean())).astype(np.float32)


def mix_at(speech: np.ndarray, at_s: float, noise: np.ndarray, snr_db: float) -> np.ndarray:
    """``speech`` placed at ``at_s`` into ``noise`` so that speech/noise power is ``snr_db``.

    The speech's power is taken over its voiced part (within 35 dB of its peak).
    """
    frames = speech[: len(speech) // 160 * 160].reshape(-1, 160)
    rms = np.sqrt((frames**2).mean(axis=1))
    voiced = frames[20 * np.log10(rms / rms.max() + 1e-12) > -35]
    p_speech = float((voiced**2).mean())
    p_noise = float((noise**2).mean())
    gain = np.sqrt(p_noise * 10 ** (snr_db / 10) / p_speech)
    out = noise.copy()
    k = int(at_s * RATE)
    seg = speech[: max(0, min(len(speech), len(out) - k))]
    out[k : k + len(seg)] += gain * seg
    return out / max(1.0, float(np.abs(out).max()) / 0.99)


def write_wav(path: Path, samples: np.ndarray) -> Path:
    """16 kHz mono 16-bit PCM .wav (with PyAV)."""
    import av

    pcm = (np.clip(samples, -1, 1) * 32767).astype(np.int16)
    with av.open(str(path), "w") as out:
        stream = out.add_stream("pcm_s16le", rate=RATE, layout="mono")
        frame = av.AudioFrame.from_ndarray(pcm.reshape(1, -1), format="s16", layout="mono")
        frame.sample_rate = RATE
        for packet in stream.encode(frame):
            out.mux(packet)
        for packet in stream.encode(None):
            out.mux(packet)
    return path


def mux_with_video(video: Path, samples: np.ndarray, out_path: Path) -> Path:
    """``video``'s frames (re-encoded H.264) with ``samples`` as AAC, in one .mp4 (PyAV)."""
    import av

    with av.open(str(video)) as src, av.open(str(out_path), "w") as out:
        vin = src.streams.video[0]
        rate = vin.average_rate or 30
        vout = out.add_stream("libx264", rate=rate)
        vout.width, vout.height, vout.pix_fmt = vin.width, vin.height, "yuv420p"
        aout = out.add_stream("aac", rate=RATE, layout="mono")
        for frame in src.decode(video=0):  # new frames: the encoder numbers them
            img = av.VideoFrame.from_ndarray(frame.to_ndarray(format="rgb24"), format="rgb24")
            out.mux(vout.encode(img))
        out.mux(vout.encode(None))
        _encode_audio(aout, samples, out)
    return out_path


def _encode_audio(stream, samples: np.ndarray, out) -> None:
    fmt = stream.codec_context.format.name  # aac: fltp
    size = stream.codec_context.frame_size or 1024
    pts = 0
    for k in range(0, len(samples), size):
        block = samples[k : k + size].astype(np.float32)
        block = np.pad(block, (0, size - len(block)))
        frame = av_frame(block.reshape(1, -1), fmt)
        frame.pts = pts
        pts += size
        out.mux(stream.encode(frame))
    out.mux(stream.encode(None))


def av_frame(block: np.ndarray, fmt: str):
    import av

    frame = av.AudioFrame.from_ndarray(block, format=fmt, layout="mono")
    frame.sample_rate = RATE
    return frame
