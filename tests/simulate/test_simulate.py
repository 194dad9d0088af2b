import collections
import re
from dataclasses import replace

import numpy as np
import pytest

from sayhi.errors import ConfigError
from sayhi.schema import BLENDSHAPES, DistanceOptions, distance_m
from sayhi.simulate import Behaviour, SimulationOptions, simulate


@pytest.fixture(scope="module")
def sim():
    return list(simulate(SimulationOptions(n_interactions=201, seed=0)))


def test_same_seed_same_data_other_seed_other_data():
    a = list(simulate(SimulationOptions(n_interactions=3, n_test=1, seed=5)))
    b = list(simulate(SimulationOptions(n_interactions=3, n_test=1, seed=5)))
    c = list(simulate(SimulationOptions(n_interactions=3, n_test=1, seed=6)))
    assert all(np.array_equal(x.features, y.features) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0].features[:10], c[0].features[:10])


def _close_s(sim, opener):
    return np.array([(i.labels != "wait").sum() / 10 for i in sim if i.meta["opener"] == opener])


def test_dataset_shape_is_calibrated_to_the_paper(sim):
    n_frames = sum(len(i) for i in sim)
    assert 24_000 <= n_frames <= 30_000  # paper: 26,675
    labels = collections.Counter(lab for i in sim for lab in i.labels)
    assert labels["wait"] / n_frames == pytest.approx(0.48, abs=0.05)
    # close phases of equal length for both openers: listen outnumbers speak
    # as the user opens in 59 % (the paper: 25 % / 27 %, see docs/simulator.md)
    assert labels["listen"] / labels["speak"] == pytest.approx(119 / 82, rel=0.15)
    assert sum(i.meta["gender"] == "female" for i in sim) == 88
    assert sum(i.meta["opener"] == "user" for i in sim) == round(0.59 * 201)
    test = [i for i in sim if i.meta["split"] == "test"]
    assert len(test) == 22 and sum(i.meta["gender"] == "female" for i in test) == 11


def test_close_phase_length_does_not_give_the_opener_away(sim):
    user, robot = _close_s(sim, "user"), _close_s(sim, "robot")
    assert abs(user.mean() - robot.mean()) < 1.0 and abs(np.median(user) - np.median(robot)) < 1.0
    paper = list(simulate(SimulationOptions(
        n_interactions=120, behaviour=Behaviour(paper_close_lengths=True))))  # fmt: skip
    assert _close_s(paper, "robot").mean() - _close_s(paper, "user").mean() > 2.0


def test_labels_follow_the_annotation_rules(sim):
    for inter in sim[:60]:
        labels = "".join(lab[0] for lab in inter.labels)
        if inter.meta["opener"] == "user":
            assert re.fullmatch("w+l+", labels), labels
            assert inter.utterance_frame >= labels.index("l")
        else:  # the visitor waits in vain, then turns to leave: too late to greet
            assert re.fullmatch("w+s+w+", labels), labels
            assert inter.utterance_frame is None


def test_a_visitor_who_waited_in_vain_turns_away_and_leaves(sim):
    d = DistanceOptions()
    for inter in [i for i in sim if i.meta["opener"] == "robot"][:20]:
        end = np.flatnonzero(inter.labels == "speak")[-1]
        face = inter.detected[:, 1]
        assert face[end + 6 :].mean() < 0.5 * max(face[end - 10 : end].mean(), 0.2) + 0.05
        assert np.isfinite(distance_m(inter.features, d)).all()


def test_visitors_have_different_faces(sim):
    def shape(inter):
        k = np.flatnonzero(inter.detected[:, 1])[-1]
        pts = inter.features[k, 132:1536].reshape(468, 3)[:, :2]
        pts = pts - pts.mean(0)
        return pts / np.linalg.norm(pts)

    shapes = np.stack([shape(i) for i in sim[:30]])
    spread = np.linalg.norm(shapes - shapes.mean(0), axis=(1, 2))
    assert np.median(spread) > 0.02  # far above the jitter of one face (~0.005)


def test_blendshapes_are_those_of_real_faces_at_rest(sim):
    bs = np.concatenate([i.features[i.detected[:, 1], 1662:] for i in sim[:40]])
    smile = bs[:, BLENDSHAPES.index("mouthSmileLeft")]
    assert smile.mean() < 0.15  # real faces talking: 0.03; the astronaut's smile: 0.90


def test_features_look_like_mediapipe(sim):
    X = np.concatenate([i.features for i in sim[:40]])
    det = np.concatenate([i.detected for i in sim[:40]])
    assert np.isfinite(X).all()
    pose = X[:, :132].reshape(-1, 33, 4)
    assert pose[..., 3].min() >= 0 and pose[..., 3].max() <= 1
    low = pose[..., 3] < 0.5
    assert np.all(pose[low][:, :3] == 0)  # the visibility rule
    assert np.all(X[~det[:, 1], 132:1536] == 0)  # no face: zeros
    bs = X[det[:, 1], 1662:]
    assert bs.min() >= 0 and bs.max() <= 1
    y = np.concatenate([i.labels for i in sim[:40]])
    assert det[y == "wait", 1].mean() < det[y != "wait", 1].mean()  # faces are found up close


def test_distance_proxy_tracks_the_approach(sim):
    inter = sim[0]
    d = distance_m(inter.features, DistanceOptions())
    assert np.median(d[:10]) > np.median(d[-10:]) + 1.0


def test_bad_options_are_refused():
    with pytest.raises(ConfigError, match="n_test must be between 1 and 9"):
        list(simulate(SimulationOptions(n_interactions=10, n_test=10)))
    with pytest.raises(ConfigError, match="read_share must be three shares in"):
        list(simulate(SimulationOptions(behaviour=Behaviour(read_share=(0.2, 1.0, 0.0)))))


def _visitors(n: int, opener: str, behaviour: Behaviour = Behaviour()):
    from sayhi.simulate import simulate_one

    options = SimulationOptions(behaviour=behaviour)
    return [simulate_one(s, "female", opener, options)[2]
            for s in np.random.SeedSequence(11).spawn(n)]  # fmt: skip


def _mouth_bumps_per_s(sc, before_s: float = 3.0) -> float:
    """Jaw movements per second while close, leaving out the last seconds before speaking."""
    close = np.flatnonzero(sc.labels != "wait")
    end = close[-1] if np.isnan(sc.utterance_s) else int(sc.utterance_s * 10 - before_s * 10)
    jaw = sc.jaw[close[0] : max(close[0], end)]
    starts = np.flatnonzero((jaw[1:] > 0.04) & (jaw[:-1] <= 0.04))
    return len(starts) / max(len(jaw) / 10, 1e-9)


def test_visitors_who_will_open_make_small_mouth_movements_well_before_speaking():
    # the paper: "listen" is distinguished only by minimal mouth movements;
    # here they come at a rate of the visitor's own from the moment it attends
    # to the robot, not only right before the utterance
    users = [
        sc
        for sc in _visitors(40, "user")
        if sc.utterance_s - (sc.labels != "wait").argmax() / 10 > 5
    ]
    robots = _visitors(40, "robot")
    tellers = [sc for sc in users if sc.visitor.tells]
    assert len(tellers) >= 0.7 * len(users) and any(not sc.visitor.tells for sc in users)
    user_rate = np.mean([_mouth_bumps_per_s(sc) for sc in tellers])
    robot_rate = np.mean([_mouth_bumps_per_s(sc) for sc in robots])
    assert user_rate > 0.3 and user_rate > 4 * robot_rate
    # without separation the cue is gone
    flat = _visitors(40, "user", Behaviour(separation=0.0))
    assert all(sc.visitor.cue_rate == 0.0 for sc in flat)


def test_where_a_visitor_stops_does_not_give_the_opener_away():
    from sayhi.simulate._scenario import draw_visitor

    rng = np.random.default_rng(3)
    stops = {o: np.array([draw_visitor(rng, "male", o, Behaviour()).stop_m for _ in range(4000)])
             for o in ("user", "robot")}  # fmt: skip
    assert abs(stops["user"].mean() - stops["robot"].mean()) < 0.015


def _pitched_down_share(sc) -> float:
    """Share of the frames standing close in which the head pitches down (reading the tablet)."""
    close = (sc.labels != "wait") & (sc.gait_amp < 0.05)
    return float((sc.head_pitch[close] < -0.2).mean()) if close.any() else 0.0


READING = Behaviour(read_share=(0.25, 0.7, 0.05))  # the paper's recall pattern (docs/simulator.md)


def test_visitors_who_wait_read_the_robots_tablet_those_about_to_open_rarely():
    # the robot's housing has a tablet below the head (the paper's setup):
    # a visitor waiting for the robot reads it part of the time, head pitched
    # down; one about to address the robot looks at its face
    robots = [_pitched_down_share(sc) for sc in _visitors(40, "robot", READING)]
    tellers = [_pitched_down_share(sc) for sc in _visitors(40, "user", READING)
               if sc.visitor.tells]  # fmt: skip
    assert 0.2 < np.mean(robots) < 0.8
    assert np.mean(robots) > 4 * np.mean(tellers)
    # without separation both read alike
    flat = replace(READING, separation=0.0)
    flat_r = [sc.visitor.read_share for sc in _visitors(40, "robot", flat)]
    flat_u = [sc.visitor.read_share for sc in _visitors(40, "user", flat)]
    assert abs(np.mean(flat_r) - np.mean(flat_u)) < 0.1


def test_by_default_nobody_reads_the_tablet():
    scenes = _visitors(20, "robot") + _visitors(20, "user")
    assert all(sc.visitor.read_share == 0.0 for sc in scenes)
    assert np.mean([_pitched_down_share(sc) for sc in scenes]) < 0.05  # looking around only
