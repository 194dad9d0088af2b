"""``sayhi labels from-audio``: the opener and spans from the VAD, read back by ``labels apply``."""

from __future__ import annotations

import dataclasses

import pytest
from audio_helpers import (
    RATE,
    mix_at,
    museum_noise,
    mux_with_video,
    needs_espeak,
    speak,
    true_onset,
)
from runtime_helpers import CARPHONE

from sayhi.cli import main
from sayhi.data import DatasetInfo, open_dataset, write_dataset
from sayhi.data.annotations._audio import propose_labels
from sayhi.schema import FPS


def test_the_visitor_first_opens_and_the_lead_before_it_is_listen():
    p = propose_labels([(3.0, 4.0), (6.0, None)], [(5.0, 5.8)], lead_s=2.0)
    assert (p.opener, p.opening_s) == ("user", 3.0)
    assert [(s.start_s, s.end_s, s.label) for s in p.segments] == [(0.0, 1.0, "wait"),
                                                                   (1.0, 3.0, "listen")]  # fmt: skip


def test_speech_inside_the_robots_own_is_not_the_visitor_and_the_robot_opens():
    p = propose_labels([(2.1, 3.0), (4.0, 4.5)], [(2.0, 3.5)], lead_s=1.0)
    assert (p.opener, p.opening_s) == ("robot", 2.0)
    assert [s.label for s in p.segments] == ["wait", "speak"]


def test_nobody_speaking_proposes_nothing():
    assert propose_labels([], []).segments == ()


def _dataset_for(root, interaction_id: str):
    """A one-interaction dataset (simulated features) under the recording's name."""
    from sayhi.simulate import SimulationOptions, simulate

    inter = next(iter(simulate(SimulationOptions(n_interactions=2, n_test=1, seed=5))))
    inter = dataclasses.replace(inter, interaction_id=interaction_id)
    write_dataset(root, [inter], DatasetInfo(name="one", simulated=True))
    return root


@needs_espeak
@pytest.mark.parametrize("at", [1.5, 2.4])
def test_from_audio_labels_read_back_by_apply_turn_within_two_frames_of_the_onset(tmp_path, at,
                                                                                  capsys):  # fmt: skip
    speech = speak("Excuse me, where is the exit?", "en+f3")
    truth = at + true_onset(speech)
    audio = mix_at(speech, at, museum_noise(int(4.5 * RATE), seed=11), snr_db=10.0)
    clip = mux_with_video(CARPHONE, audio, tmp_path / "visitor-7.mp4")
    assert main(["labels", "from-audio", str(clip), "--out", str(tmp_path / "eaf")]) == 0
    assert "user opens at" in capsys.readouterr().out
    ds_root = _dataset_for(tmp_path / "ds", "visitor-7")
    assert main(["labels", "apply", str(ds_root), "-a", str(tmp_path / "eaf")]) == 0
    labels = list(open_dataset(ds_root).interaction("visitor-7").labels)
    last_listen = max(i for i, x in enumerate(labels) if x == "listen")
    assert abs((last_listen + 1) - truth * FPS) <= 2  # the opening, within 2 frames (0.2 s)
    first_listen = labels.index("listen")  # --lead 2 s before the opening; wait before that
    assert abs(first_listen - max(0.0, truth - 2.0) * FPS) <= 2
    assert set(labels[:first_listen]) <= {"wait"}


def test_a_missing_recording_is_refused(tmp_path, capsys):
    rc = main(["labels", "from-audio", str(tmp_path / "nope.mp4"), "--out", str(tmp_path / "o")])
    assert rc != 0 and "nope.mp4" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
