"""The station's state machine, frame by frame, with a scripted policy (pure, fast)."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest

from sayhi.errors import ConfigError
from sayhi.runtime import (
    BackendCall,
    Record,
    Reply,
    RobotCall,
    RobotEvent,
    Station,
    StationOptions,
    Tick,
    constant_greeter,
)
from sayhi.schema import LABELS, N_FEATURES
from sayhi.timing import Decision, Smoothing

WALL = dt.datetime(2026, 5, 1, 10, 0, tzinfo=dt.UTC)
ROW = np.zeros(N_FEATURES, dtype=np.float32)


class ScriptedPolicy:
    """Says the actions it is given, one per frame, then the last one forever.

    Its scores favour its action, or (``scores_say``) another one: the
    station must act on the action, never on the scores.
    """

    def __init__(self, actions, scores_say=None, decides_greeting=False):
        self.actions = list(actions)
        self.scores_say = scores_say
        self.decides_greeting = decides_greeting
        self.k = 0
        self.resets = 0

    def reset(self):
        self.k = 0
        self.resets += 1

    def step(self, features):
        assert features.shape == (N_FEATURES,)
        a = self.actions[min(self.k, len(self.actions) - 1)]
        self.k += 1
        scores = np.full(3, 0.1)
        scores[LABELS.index(self.scores_say or a)] = 0.8
        return Decision(a, scores, self.k - 1, self.k > 10)


class Driver:
    """Feeds ticks at 10 fps and keeps every effect."""

    def __init__(self, station):
        self.st = station
        self.t = 0.0
        self.effects = []

    def tick(self, present=True, events=(), replies=()):
        feats = ROW if self.st.needs_features else None
        out = self.st.step(Tick(self.t, WALL, present, feats, tuple(events), tuple(replies), "t"))
        self.effects += [(round(self.t, 2), e) for e in out]
        self.t += 0.1
        return out

    def run(self, n, **kw):
        return [e for _ in range(n) for e in self.tick(**kw)]

    def robot(self, method=None):
        return [
            (t, e)
            for t, e in self.effects
            if isinstance(e, RobotCall) and (method is None or e.method == method)
        ]

    def records(self, type_=None):
        return [
            e
            for _, e in self.effects
            if isinstance(e, Record) and (type_ is None or e.type == type_)
        ]


def _station(actions, policy=None, **opts):
    policy = policy or ScriptedPolicy(actions)
    return Station(policy, constant_greeter("Hallo!"), StationOptions(**opts))


def test_nothing_is_recorded_before_consent_and_the_reminder_comes_once_per_interval():
    d = Driver(_station(["wait"], consent="server", reminder_interval_s=5.0))
    calls = d.run(3)  # confirm_frames = 3
    assert BackendCall("presence", {"present": True}) in calls
    remind = Reply("presence", True, {"action": "remind_consent"})
    for _ in range(80):  # 8 s of a person without consent, the back-end reminding each poll
        d.tick(replies=[remind] if round(d.t * 10) % 10 == 0 else [])
    says = d.robot("say")
    assert len(says) == 2 and says[1][0] - says[0][0] >= 5.0
    assert "Datenschutz" in says[0][1].args[0]
    # no record carries a session (nothing can reach a log or the back-end), no features asked
    assert all(r.session_id is None for r in d.records())
    assert [r.data["state"] for r in d.records()] == ["waiting_consent"]
    assert d.st.session_id is None and not d.st.needs_features


def test_consent_from_the_back_end_opens_a_session_that_records_every_decision():
    d = Driver(_station(["wait"] * 5 + ["speak"], consent="server"))
    d.run(3)
    out = d.tick(replies=[Reply("presence", True, {"action": "decide"})])
    assert BackendCall("start_session", {"give_consent": False}) in out
    d.tick(replies=[Reply("start_session", True, {"session_id": "s-1", "condition": None})])
    assert d.st.state == "in_session" and d.st.session_id == "s-1"
    d.run(10)
    decisions = d.records("timing_decision")
    assert len(decisions) == 10 and [r.data["frame"] for r in decisions] == list(range(10))
    assert all(r.session_id == "s-1" for r in d.records() if r.type != "state" or
               r.data["state"] != "waiting_consent")  # fmt: skip
    # the station greets on the policy's first speak (its commit rule is the policy's)
    commit = d.records("commit")
    assert [(c.data["action"], c.data["frame"]) for c in commit] == [("greet", 5)]
    assert d.robot("say")[0][1].args == ("Hallo!", "de")
    assert d.records("greeting")[0].data["opener"] == "robot"


def test_a_409_from_the_back_end_keeps_the_station_waiting():
    d = Driver(_station(["wait"], consent="server"))
    d.run(3)
    d.tick(replies=[Reply("presence", True, {"action": "decide"})])
    d.tick(replies=[Reply("start_session", False, {"status": 409})])
    assert d.st.state == "waiting_consent" and d.st.session_id is None
    out = d.run(12)
    assert BackendCall("presence", {"present": True}) in out  # asks again


def _in_session(actions, policy=None, **opts):
    d = Driver(_station(actions, policy, consent="always", **opts))
    out = d.run(3)
    assert BackendCall("start_session", {"give_consent": True}) in out
    d.tick(replies=[Reply("start_session", True, {"session_id": "s-1"})])
    return d


def test_listen_commits_at_once_to_listen_led_attend_and_the_visitor_gets_greeted_back():
    d = _in_session(["listen"])
    d.run(3)
    assert [e.method for _, e in d.robot()] == ["listen", "led", "attend"]
    d.tick(events=[RobotEvent("user_speaking")])
    d.tick(events=[RobotEvent("heard", "Hallo, wo ist das Café?", "de", 0.9),
                   RobotEvent("user_silent")])  # fmt: skip
    utt = d.records("utterance")
    assert [(u.data["speaker"], u.data["text"]) for u in utt] == [
        ("user", "Hallo, wo ist das Café?")
    ]
    assert [e.args[0] for _, e in d.robot("say")] == ["Hallo!"]  # said; recorded once it is over
    assert d.records("greeting")[0].data["opener"] == "user"
    ref = utt[0].data["client_ref"]
    d.tick(replies=[Reply("answer", True, {"text": "Das Café ist im Erdgeschoss.",
                                           "intent": "cafe", "language": "de",
                                           "client_ref": ref})])  # fmt: skip
    d.run(20)  # the greeting ends, then the answer is said
    d.tick(events=[RobotEvent("speech_done")])
    d.run(1)
    says = [e.args[0] for _, e in d.robot("say")]
    assert says == ["Hallo!", "Das Café ist im Erdgeschoss."]
    utt = d.records("utterance")
    assert [(u.data["speaker"], u.data["text"]) for u in utt] == [
        ("user", "Hallo, wo ist das Café?"),
        ("robot", "Hallo!"),
    ]


def test_the_robot_never_starts_talking_while_the_visitor_talks():
    d = _in_session(["wait"] * 3 + ["speak"])
    d.tick(events=[RobotEvent("user_speaking")])  # the visitor starts before the robot commits
    d.run(20)
    assert d.robot("say") == []
    assert [e.method for _, e in d.robot()][:1] == ["listen"]  # it listens instead
    d.tick(events=[RobotEvent("heard", "Hi there", "en", 0.8), RobotEvent("user_silent")])
    assert d.robot("say")[0][1].args == ("Hallo!", "de")  # the constant greeter: the locale


def test_a_visitor_who_leaves_mid_greeting_stops_the_robot_and_ends_the_session():
    d = _in_session(["speak"], lost_after_s=1.0)
    d.run(4)
    assert len(d.robot("say")) == 1
    d.run(11, present=False)
    methods = [e.method for _, e in d.robot()]
    assert methods[-2:] == ["stop_speaking", "led"]
    assert d.records("session_end")[0].data["reason"] == "user_left"
    assert d.st.state == "idle" and d.st.session_id is None


def test_a_person_lost_before_anyone_spoke_is_person_lost():
    d = _in_session(["wait"], lost_after_s=1.0)
    d.run(11, present=False)
    assert d.records("session_end")[0].data["reason"] == "person_lost"
    assert d.records("presence")[0].data["present"] is False


def test_a_goodbye_intent_ends_the_session_after_the_answer_and_greetings_are_not_repeated():
    d = _in_session(["listen"])
    d.run(3)
    d.tick(events=[RobotEvent("heard", "Hallo!", "de", 0.9)])
    ref = d.records("utterance")[0].data["client_ref"]
    d.tick(replies=[Reply("answer", True, {"text": "Hallo! Wie kann ich helfen?",
                                           "intent": "greeting", "client_ref": ref})])  # fmt: skip
    d.tick(events=[RobotEvent("speech_done")])
    d.tick(events=[RobotEvent("heard", "Tschüss", "de", 0.9)])
    ref2 = d.records("utterance")[-1].data["client_ref"]
    d.tick(replies=[Reply("answer", True, {"text": "Auf Wiedersehen!", "intent": "farewell",
                                           "language": "de", "client_ref": ref2})])  # fmt: skip
    d.tick(events=[RobotEvent("speech_done")])
    assert [e.args[0] for _, e in d.robot("say")] == ["Hallo!", "Auf Wiedersehen!"]
    assert d.records("session_end")[0].data["reason"] == "finished"
    assert d.st.state == "departing"  # a new session only after the person has gone


def test_no_answer_in_time_gives_the_fallback_and_a_late_answer_is_ignored():
    d = _in_session(["listen"], answer_timeout_s=2.0)
    d.run(3)
    d.tick(events=[RobotEvent("heard", "Where is the exit?", "en", 0.9)])
    ref = d.records("utterance")[0].data["client_ref"]
    d.tick(events=[RobotEvent("speech_done")])
    d.run(21)
    assert d.robot("say")[-1][1].args[0] == "Sorry, I cannot answer that right now."
    d.tick(replies=[Reply("answer", True, {"text": "late", "client_ref": ref})])
    d.tick(events=[RobotEvent("speech_done")])
    assert all(e.args[0] != "late" for _, e in d.robot("say"))


def test_a_robot_that_drops_gets_no_calls_until_it_is_back_then_listens():
    d = _in_session(["wait"] * 2 + ["listen"])
    d.run(1)
    d.tick(events=[RobotEvent("disconnected", "socket closed")])
    d.run(10)
    assert d.robot() == []  # the commit to listen happened while it was down
    assert d.records("commit")[0].data["action"] == "listen"
    d.tick(events=[RobotEvent("connected")])
    assert [e.method for _, e in d.robot()] == ["listen"]
    assert [r.data["connected"] for r in d.records("robot")] == [False, True]


def test_the_experiment_condition_overrides_the_policy_once_someone_is_close():
    d = Driver(_station(["wait"] * 4 + ["listen"], consent="server"))
    d.run(3)
    d.tick(replies=[Reply("presence", True, {"action": "greet"})])
    d.tick(replies=[Reply("start_session", True, {"session_id": "s", "condition": "greet"})])
    d.run(10)
    assert d.records("commit")[0].data["action"] == "greet"


def test_options_are_checked():
    with pytest.raises(ConfigError, match="consent must be 'server' or 'always'"):
        StationOptions(consent="maybe")
    with pytest.raises(ConfigError, match="lost_after_s must be positive"):
        StationOptions(lost_after_s=0)


def test_a_session_that_opens_after_the_person_left_is_ended_at_once():
    d = Driver(_station(["wait"], consent="always", lost_after_s=0.5))
    d.run(3)
    d.run(6, present=False)  # gone before the back-end answered
    assert d.st.state == "idle"
    d.tick(present=False, replies=[Reply("start_session", True, {"session_id": "s-9"})])
    assert [r.type for r in d.records() if r.session_id == "s-9"] == [
        "state",
        "session_start",
        "state",
        "session_end",
    ]
    assert d.st.session_id is None and d.st.ended == [("s-9", "person_lost")]


def test_the_station_acts_on_the_policy_s_action_not_on_its_scores():
    policy = ScriptedPolicy(["wait"] * 10 + ["listen"], scores_say="speak")
    d = _in_session([], policy)
    d.run(30, events=[])
    assert d.robot("say") == [] and d.records("greeting") == []
    assert [(c.data["action"], c.data["frame"]) for c in d.records("commit")] == [("listen", 10)]
    decided = [r.data for r in d.records("timing_decision")]
    assert [x["action"] for x in decided] == [x["policy_action"] for x in decided]
    assert [x["action"] for x in decided] == ["wait"] * 10 + ["listen"] * 20
    assert all(max(x["scores"], key=x["scores"].get) == "speak" for x in decided)


def test_a_policy_that_decides_the_greeting_is_not_greeted_over_by_the_listen_timeout():
    actions = ["wait"] * 2 + ["listen"] * 60 + ["speak"]  # listens 6 s, then greets
    d = _in_session([], ScriptedPolicy(actions, decides_greeting=True), listen_timeout_s=2.0)
    d.run(80)
    commits = [(c.data["action"], c.data["frame"], c.data["why"]) for c in d.records("commit")]
    assert commits == [("listen", 2, "policy"), ("greet", 62, "policy")]
    # a policy that does not decide it (the paper's pipeline) is greeted after 2 s of silence
    d = _in_session([], ScriptedPolicy(actions), listen_timeout_s=2.0)
    d.run(80)
    commits = [(c.data["action"], c.data["frame"], c.data["why"]) for c in d.records("commit")]
    assert commits == [("listen", 2, "policy"), ("greet", 22, "listen_timeout")]


def test_under_the_listen_condition_the_listen_timeout_applies_to_any_policy():
    policy = ScriptedPolicy(["wait"] * 2 + ["listen"] * 10 + ["speak"], decides_greeting=True)
    d = Driver(_station([], policy, consent="server", listen_timeout_s=2.0))
    d.run(3)
    d.tick(replies=[Reply("presence", True, {"action": "listen"})])
    d.tick(replies=[Reply("start_session", True, {"session_id": "s", "condition": "listen"})])
    d.run(40)
    commits = [(c.data["action"], c.data["why"]) for c in d.records("commit")]
    assert commits == [("listen", "policy"), ("greet", "listen_timeout")]
    decided = [r.data for r in d.records("timing_decision")]
    assert decided[20]["policy_action"] == "speak" and decided[20]["action"] == "listen"


class _ScriptedScorer:
    """The paper's pipeline's action scorer, scripted: one scored row per step (L = T = 1)."""

    def __init__(self, script):
        self.script, self.k = list(script), 0

    def __call__(self, rows):
        a = self.script[min(self.k, len(self.script) - 1)]
        self.k += len(rows)
        scores = np.full((len(rows), 3), 0.1)
        scores[:, LABELS.index(a)] = 0.8
        return scores


def test_the_paper_s_pipeline_keeps_its_dwell_inside_the_policy():
    from sayhi.models import ZeroVelocityForecaster
    from sayhi.timing import TimingClassifier

    forecaster = ZeroVelocityForecaster(1, 1).fit([np.zeros((4, N_FEATURES), np.float32)])
    # a flickering speak (2 frames, at the start and later) never wins a dwell of 3
    script = ["speak"] * 2 + ["wait"] * 5 + ["speak"] * 2 + ["wait"] * 5 + ["speak"] * 3
    policy = TimingClassifier(forecaster, _ScriptedScorer(script), Smoothing(min_dwell=3))
    d = _in_session([], policy)
    d.run(25)
    assert [(c.data["action"], c.data["frame"]) for c in d.records("commit")] == [("greet", 16)]
    decided = [r.data for r in d.records("timing_decision")]
    assert [x["action"] for x in decided[:16]] == ["wait"] * 16
    assert max(decided[0]["scores"], key=decided[0]["scores"].get) == "speak"


def test_a_frame_the_detector_missed_as_the_session_opens_does_not_end_it():
    # seen in a replay of simulated footage: one frame without a face at the moment the
    # back-end's start_session answer came ended the session at once as "person_lost"
    d = Driver(_station(["wait"], consent="always", lost_after_s=1.0))
    d.run(3)
    d.tick(present=False)
    d.tick(replies=[Reply("start_session", True, {"session_id": "s-1"})])
    d.run(20)
    assert d.st.session_id == "s-1" and d.st.state == "in_session" and d.st.ended == []
    d.run(11, present=False)
    assert d.st.ended == [("s-1", "person_lost")]


def test_after_a_silence_the_robot_listens_again_and_hears_a_visitor_who_speaks_later():
    # issue 18: after one SILENCE from listen the station never listened again
    d = _in_session(["listen"])
    d.run(3)
    assert len(d.robot("listen")) == 1
    d.tick(events=[RobotEvent("user_silent", "SILENCE")])  # the robot's listen timed out
    assert len(d.robot("listen")) == 2  # listening again, nobody talking
    d.run(5)
    d.tick(events=[RobotEvent("user_silent", "SILENCE")])
    assert len(d.robot("listen")) == 3
    d.tick(events=[RobotEvent("user_speaking")])
    d.tick(events=[RobotEvent("heard", "Wo ist der Ausgang?", "de", 0.9)])
    assert [u.data["speaker"] for u in d.records("utterance")] == ["user"]
    assert d.records("greeting")[0].data["opener"] == "user"


def test_a_silence_while_the_robot_talks_does_not_start_listening():
    d = _in_session(["speak"])
    d.run(2)
    assert len(d.robot("say")) == 1 and d.robot("listen") == []
    d.tick(events=[RobotEvent("user_silent")])  # e.g. the end of a hear without words
    assert d.robot("listen") == []
    d.tick(events=[RobotEvent("speech_done", "Hallo!")])
    assert len(d.robot("listen")) == 1  # after its greeting the robot listens


def test_nobody_in_view_is_never_greeted_by_the_policy_or_the_listen_timeout():
    # issue 18: the robot greeted a visitor whose data had ended, until --lost-after
    d = _in_session(["wait", "speak"], lost_after_s=3.0)
    d.run(5, present=False)
    assert d.robot("say") == [] and d.records("greeting") == []
    d.tick(present=True)
    assert len(d.robot("say")) == 1  # back in view: greeted
    d = _in_session(["listen"], lost_after_s=3.0, listen_timeout_s=1.0)
    d.run(5)
    d.run(31, present=False)
    assert d.records("greeting") == [] and d.st.ended == [("s-1", "person_lost")]


def test_a_refused_say_is_not_recorded_as_said_and_the_session_goes_on():
    # issue 18: a say refused with HTTP 500 was recorded as said, no speech_done came,
    # and the robot made no further request for the rest of the session
    d = _in_session(["speak"])
    d.run(2)
    assert [e.args[0] for _, e in d.robot("say")] == ["Hallo!"]
    d.tick(events=[RobotEvent("say_failed", "Hallo!", reason="HTTP 500 Server Error")])
    assert d.records("utterance") == []
    assert [r.data["reason"] for r in d.records("say_failed")] == ["HTTP 500 Server Error"]
    assert len(d.robot("listen")) == 1  # it goes on: listens to the visitor
    d.tick(events=[RobotEvent("user_speaking")])
    d.tick(events=[RobotEvent("heard", "Hallo, wo ist der Ausgang?", "de", 0.9)])
    assert [u.data["speaker"] for u in d.records("utterance")] == ["user"]
    d.tick(replies=[Reply("answer", True, {"text": "Links.", "intent": "exit", "language": "de",
                                           "client_ref": d.records("utterance")[0].data["client_ref"]})])  # fmt: skip
    d.run(1)
    assert [e.args[0] for _, e in d.robot("say")] == ["Hallo!", "Links."]
    d.tick(events=[RobotEvent("speech_done", "Links.")])
    said = [(u.data["speaker"], u.data["text"]) for u in d.records("utterance")]
    assert said == [("user", "Hallo, wo ist der Ausgang?"), ("robot", "Links.")]


def test_a_say_still_under_way_when_the_session_ends_is_recorded_interrupted():
    d = _in_session(["speak"], lost_after_s=1.0)
    d.run(3)
    d.run(11, present=False)
    (u,) = d.records("utterance")
    assert u.data["text"] == "Hallo!" and u.data["interrupted"] is True
    types = [r.type for r in d.records() if r.type != "state"]
    assert types.index("utterance") < types.index("session_end")
