"""The station's microphone: audio files, Silero VAD's onsets, the robot's speech masked out."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from audio_helpers import (
    RATE,
    mix_at,
    museum_noise,
    mux_with_video,
    needs_espeak,
    speak,
    true_onset,
    write_wav,
)
from runtime_helpers import CARPHONE

from sayhi.runtime._vad import CHUNK_S, Onsets, VadOptions, VoiceActivity, speech_onsets
from sayhi.runtime.audio import CHUNK, file_chunks
from sayhi.schema import AUDIO_SLICE

_UTTERANCES = [("Hello, where is the cafe?", "en"), ("Excuse me, can you help me?", "en+f3"),
               ("Hallo, wo ist die Toilette?", "de"), ("Good morning robot.", "en+m2"),
               ("Hi there!", "en+f2")]  # fmt: skip


@pytest.fixture(scope="module")
def vad():
    from sayhi.runtime._vad import SileroVad

    return SileroVad()


def test_an_onset_needs_min_speech_and_is_dated_to_the_runs_first_chunk():
    o = Onsets(VadOptions(threshold=0.5, neg_threshold=0.35, min_speech_s=3 * CHUNK_S,
                          min_silence_s=2 * CHUNK_S))  # fmt: skip
    probs = [0.1, 0.9, 0.9, 0.2, 0.8, 0.9, 0.9, 0.4, 0.3, 0.3, 0.9]
    events = [(k, o.push(k * CHUNK_S, p)) for k, p in enumerate(probs)]
    said = [(k, e[0], round(e[1] / CHUNK_S)) for k, e in events if e]
    # two chunks (1, 2) are too short; the run from chunk 4 is speech from its third chunk;
    # 0.4 is above neg_threshold (still speech), two below end it, dated to chunk 8
    assert said == [(6, "start", 4), (9, "end", 8)]


def test_a_file_is_resampled_to_16khz_mono_chunks(tmp_path):
    import av

    path = tmp_path / "tone.wav"  # 1 s of 440 Hz at 44.1 kHz stereo
    t = np.arange(44100) / 44100
    tone = (0.5 * np.sin(2 * np.pi * 440 * t)).astype(np.float32)
    with av.open(str(path), "w") as out:
        stream = out.add_stream("pcm_s16le", rate=44100, layout="stereo")
        pcm = (np.stack([tone, tone]) * 32767).astype(np.int16).T.reshape(1, -1)
        frame = av.AudioFrame.from_ndarray(pcm, format="s16", layout="stereo")
        frame.sample_rate = 44100
        out.mux(stream.encode(frame))
        out.mux(stream.encode(None))
    chunks = list(file_chunks(path))
    assert all(c.shape == (CHUNK,) and c.dtype == np.float32 for c in chunks)
    x = np.concatenate(chunks)
    assert abs(len(x) - RATE) <= CHUNK  # 1 s at 16 kHz, the last chunk padded
    peak = np.argmax(np.abs(np.fft.rfft(x[:RATE])))  # 1 Hz bins over one second
    assert abs(peak - 440) <= 2


@needs_espeak
def test_voice_onsets_at_10db_snr_in_museum_noise_are_within_150ms_p95(vad):
    errors = []
    for i in range(20):
        text, voice = _UTTERANCES[i % len(_UTTERANCES)]
        speech = speak(text, voice)
        at = 1.0 + 0.37 * (i % 7)
        x = mix_at(speech, at, museum_noise(6 * RATE, seed=100 + i), snr_db=10.0)
        truth = at + true_onset(speech)
        found = [a for a, b in speech_onsets(x, vad) if b is None or b > truth]
        errors.append(found[0] - truth if found else np.inf)
    errors = np.abs(errors)
    print(f"voice onset error at 10 dB SNR over {len(errors)} utterances: p95 "
          f"{np.percentile(errors, 95) * 1000:.0f} ms, max {errors.max() * 1000:.0f} ms")  # fmt: skip
    assert np.percentile(errors, 95) <= 0.150, np.round(errors, 3)


@needs_espeak
def test_sixty_seconds_of_museum_noise_give_no_onset(vad):
    noise = museum_noise(60 * RATE, seed=1)
    assert speech_onsets(noise, vad) == []
    # the positive control: the same noise with a visitor in it
    speech = speak("Hello, where is the cafe?")
    spans = speech_onsets(mix_at(speech, 30.0, noise, 10.0), vad)
    assert spans and abs(spans[0][0] - (30.0 + true_onset(speech))) <= 0.15


def _start_reader(voice: VoiceActivity, x: np.ndarray) -> None:
    """Start ``voice`` and feed it ``x`` in 32-ms chunks from a thread, as the audio reader does."""
    import threading

    def reader():
        for k in range(0, len(x) - CHUNK + 1, CHUNK):
            voice.feed(k / RATE, x[k : k + CHUNK])
        voice.end_of_audio()

    voice.start()
    threading.Thread(target=reader, daemon=True).start()


def _feed_in_step(voice: VoiceActivity, x: np.ndarray, masked_until: float | None = None):
    """The reader's and the loop's sides by hand: chunks fed, the loop's frames at 10 fps."""
    _start_reader(voice, x)
    events = []
    for f in range(int(len(x) / RATE * 10)):
        t = f / 10
        events += voice.events(t)
        voice.mask(t, masked_until is not None and t < masked_until)
    voice.close()
    return events


@needs_espeak
def test_the_robots_own_speech_is_masked_out(vad):
    robot = speak("Hello! I am the museum robot. How can I help you?", "en+m1")
    x = mix_at(robot, 0.5, museum_noise(5 * RATE, seed=7), snr_db=20.0)
    masked = _feed_in_step(VoiceActivity(vad, in_step=True), x, masked_until=4.5)
    assert masked == []
    heard = _feed_in_step(VoiceActivity(vad, in_step=True), x)  # the control: not masked
    assert [kind for kind, _ in heard][:1] == ["start"]


def _session_rows(log):
    from sayhi.schema import N_FEATURES

    (folder,) = [p for p in log.iterdir() if (p / "features.f32").is_file()]
    return np.fromfile(folder / "features.f32", dtype=np.float32).reshape(-1, N_FEATURES)


def _session_lines(log):
    (folder,) = [p for p in log.iterdir() if (p / "session.jsonl").is_file()]
    return [json.loads(x) for x in (folder / "session.jsonl").read_text().splitlines()]


@pytest.mark.slow  # a sayhi run of its own, over 20 s
@needs_espeak
def test_the_visitors_voice_makes_the_robot_listen_at_once(tiny_model, tmp_path):
    speech = speak("Hello, where is the cafe?")
    at = 1.0
    onset = at + true_onset(speech)
    audio = mix_at(speech, at, museum_noise(int(4.5 * RATE), seed=3), snr_db=10.0)
    clip = mux_with_video(CARPHONE, audio, tmp_path / "visitor.mp4")
    log = tmp_path / "log"
    args = ["run", "--model", str(tiny_model), "--video", str(clip), "--audio", str(clip),
            "--greeting", "Hallo!", "--log", str(log), "--listen-timeout", "30"]  # fmt: skip
    proc = subprocess.run([sys.executable, "-m", "sayhi.cli", *args], capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "voice activity by Silero VAD" in proc.stderr
    lines = _session_lines(log)
    start = next(x for x in lines if x["type"] == "session_start")["data"]["clock_t"]
    speech_on = [x["data"]["t"] + start for x in lines
                 if x["type"] == "user_speech" and x["data"]["speaking"]]  # fmt: skip
    assert speech_on and abs(speech_on[0] - onset) <= 0.15 + 0.1  # the VAD's, and a frame
    commits = [x["data"] for x in lines if x["type"] == "commit"]
    if commits[0]["t"] + start >= speech_on[0]:  # the policy had not committed yet
        assert commits[0]["action"] == "listen" and commits[0]["why"] == "user_speaking"
    greetings = [x["data"]["t"] + start for x in lines if x["type"] == "greeting"]
    assert all(not (speech_on[0] <= g <= onset + 1.5) for g in greetings)  # not over them
    audio = _session_rows(log)[:, AUDIO_SLICE]  # the rows' audio part: the voice in it
    assert audio[:, 1].max() > 0.5 and audio[:, 0].min() < 0.5


@pytest.mark.slow  # a sayhi run of its own, over 20 s
@needs_espeak
def test_without_audio_the_same_clip_has_no_voice(tiny_model, tmp_path):  # the control
    speech = speak("Hello, where is the cafe?")
    clip = mux_with_video(CARPHONE, mix_at(speech, 1.0, museum_noise(int(4.5 * RATE)), 10.0),
                          tmp_path / "visitor.mp4")  # fmt: skip
    log = tmp_path / "log"
    args = ["run", "--model", str(tiny_model), "--video", str(clip), "--log", str(log)]
    proc = subprocess.run([sys.executable, "-m", "sayhi.cli", *args], capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert not [x for x in _session_lines(log) if x["type"] == "user_speech"]
    assert not _session_rows(log)[:, AUDIO_SLICE].any()  # the audio part absent


def test_a_missing_audio_file_is_refused_in_one_line(tiny_model, tmp_path):
    args = ["run", "--model", str(tiny_model), "--video", str(CARPHONE), "--audio",
            str(tmp_path / "a.wav"), "--log", str(tmp_path / "log")]  # fmt: skip
    proc = subprocess.run([sys.executable, "-m", "sayhi.cli", *args], capture_output=True,
                          text=True, timeout=120)  # fmt: skip
    assert proc.returncode != 0
    assert "a.wav' does not exist" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "log").exists() or not any((tmp_path / "log").iterdir())


def test_a_wav_written_for_the_tests_reads_back(tmp_path):
    x = (0.1 * np.sin(2 * np.pi * 200 * np.arange(RATE) / RATE)).astype(np.float32)
    back = np.concatenate(list(file_chunks(write_wav(tmp_path / "a.wav", x))))[:RATE]
    assert np.abs(back - x).max() < 1e-3


def test_the_stations_voice_activity_commits_to_listen_and_its_end_keeps_the_listen():
    from test_station import _in_session

    from sayhi.runtime._machine import VOICE_ACTIVITY
    from sayhi.runtime._robot import RobotEvent

    d = _in_session(["wait"], listen_timeout_s=60.0)
    d.tick(events=[RobotEvent("user_speaking", VOICE_ACTIVITY)])  # before the policy commits
    assert [(c.data["action"], c.data["why"]) for c in d.records("commit")] == [
        ("listen", "user_speaking")
    ]
    d.run(20)
    assert d.robot("say") == []  # never over a speaking visitor
    n_listen = len(d.robot("listen"))
    d.tick(events=[RobotEvent("user_silent", VOICE_ACTIVITY)])
    assert len(d.robot("listen")) == n_listen  # the robot's own listen goes on, not restarted
    d.tick(events=[RobotEvent("user_silent", "SILENCE")])  # the control: the robot's timeout
    assert len(d.robot("listen")) == n_listen + 1


class _ScriptedVad:
    """A VAD whose speech probability is a function of the chunk's place in the stream."""

    def __init__(self, prob_at):
        self.prob_at, self.k = prob_at, 0

    def __call__(self, chunk):
        p = self.prob_at(self.k * CHUNK_S)
        self.k += 1
        return p


def test_the_rows_audio_part_is_the_voice_probability_and_its_last_1_and_3_s():

    from sayhi.runtime._vad import Microphone
    from sayhi.schema import N_FEATURES, audio_features

    def prob_at(t):  # a voice from 1.0 to 1.6 s, quiet room otherwise
        return 0.9 if 1.0 <= t < 1.6 else 0.05

    voice = VoiceActivity(_ScriptedVad(prob_at), in_step=True)
    mic = Microphone.__new__(Microphone)  # its loop side only: no reader
    mic.voice = voice
    x = np.zeros(5 * RATE, np.float32)
    _start_reader(voice, x)
    row = np.ones(N_FEATURES, np.float32)
    at, rows = {}, {}
    for f in range(45):
        t = f / 10
        voice.events(t)  # as the loop: the chunks up to t are done
        at[t] = voice.audio_part(t)
        rows[t] = mic.with_voice(row, t)
    voice.close()
    # the oracle: every chunk that ended by t, from the script itself
    starts = np.arange(0, len(x) - CHUNK + 1, CHUNK) / RATE
    probs = np.array([prob_at(s) for s in starts])
    for t, part in at.items():
        assert part == pytest.approx(audio_features(starts + CHUNK_S, probs, t), abs=1e-6)
        assert rows[t][AUDIO_SLICE].tolist() == pytest.approx(part.tolist())
    assert at[1.3][0] == pytest.approx(0.9) and at[2.0][0] == pytest.approx(0.05)
    assert at[2.5][1] == pytest.approx(0.9)  # within the last second
    assert at[3.0][1] == pytest.approx(0.05) and at[3.0][3] == pytest.approx(0.9)  # 3 s only
    assert at[0.0].tolist() == [0.0] * 5  # no chunk done yet
    assert row.all() and rows[2.5][: AUDIO_SLICE.start].all()  # a copy; the rest as it was
    assert mic.with_voice(None, 2.5) is None
