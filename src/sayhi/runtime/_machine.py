"""The station's state machine, the paper's Figure 2: ticks in, effects out (pure).

:class:`Station` holds no clock, file, device or socket: every tick the loop
hands it what was observed (presence, the frame's features once a session is
open, the robot's events, the back-end's replies) and carries out the effects
it returns (robot calls, back-end calls, records). That keeps the whole flow
testable frame by frame and the I/O in the edge modules.

States (``state`` events): ``idle`` (nobody), ``waiting_consent`` (someone
present, no consent yet: nothing about them is recorded, at most a reminder
of the data-privacy agreement every ``reminder_interval_s``), ``in_session``
(consented: features -> policy -> action, greeting, dialogue), ``departing``
(a session ended; the next one starts only after the person has gone).

Inside a session, ``phase`` is ``timing`` (policy running, robot quiet),
``listening`` (committed to listen: the robot listens, LED on, attends),
``dialogue`` (someone opened: greeting, utterances, answers). The robot never
starts talking while the visitor is talking: speech waits in a queue until
the visitor is silent.
"""

from __future__ import annotations

import datetime as dt
import uuid
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from sayhi._option import option
from sayhi.errors import ConfigError
from sayhi.runtime._greeter import Greeter
from sayhi.runtime._robot import RobotEvent
from sayhi.schema import LABELS
from sayhi.timing import Conduct

__all__ = ["BackendCall", "Record", "Reply", "RobotCall", "Station", "StationOptions", "Tick"]

STATES = ("idle", "waiting_consent", "in_session", "departing")
END_REASONS = ("finished", "user_left", "person_lost", "timeout")
#: The ``text`` of the visitor's voice events from the station's own microphone (``--audio``).
VOICE_ACTIVITY = "voice activity"


@dataclass(frozen=True)
class StationOptions:
    """How the station behaves (every knob of the flow; times in seconds).

    Parameters
    ----------
    station_id : str
        The robot's information point, as the back-end knows it.
    consent : {"server", "always"}
        ``server``: the back-end's buzzer consent (``/presence``, ``/consent``);
        ``always``: every person present is taken as consenting (a lab).
    locale : str
        Language the robot opens in (``de``, ``en``), given to the greeter.
    reminder_text : str
        Said to a person present without consent.
    reminder_interval_s : float
        At most one reminder per this interval.
    consent_poll_s : float
        How often ``/presence`` is asked again while someone waits without consent.
    confirm_frames : int
        Consecutive frames with a person before someone counts as present.
    lost_after_s : float
        Seconds without a person that end a session (or the wait for consent).
    listen_timeout_s : float
        After committing to listen: greet if the visitor has not spoken by
        then; only for a policy that does not decide this itself
        (``Policy.decides_greeting`` False: the paper's pipeline). A window
        policy's own deadline decides while it says ``listen``.
    answer_timeout_s : float
        How long to wait for the back-end's answer before the fallback answer.
    dialogue_idle_s : float
        A session with nothing said for this long ends (``timeout``).
    session_timeout_s : float
        The longest session (``timeout``).
    goodbye_intents : tuple of str
        Intents of the back-end's answer that end the session (``finished``).
    greeting_intents : tuple of str
        Intents of an answer to the visitor's opening not said again (the robot
        already greeted back).
    fallback_answer : dict
        Said, per language, when the back-end gives no answer in time.
    listen_led : tuple of int
        LED colour while listening (idle: off).

    The station acts on the policy's own decision (``Decision.action``): a
    commit rule or smoothing is the policy's (``sayhi run --min-dwell`` goes
    into the paper's pipeline via ``load_policy``), never applied twice.
    """

    station_id: str = option("station-1", "Station id at the back-end.", flag="--station")
    consent: str = "server"
    locale: str = option("de", "Language the robot opens in (de, en).")
    reminder_text: str = option(
        "Hallo! Wenn Sie mit mir sprechen möchten, drücken Sie bitte den Knopf: "
        "damit stimmen Sie unserer Datenschutzerklärung zu.",
        "Said to a person without consent.",
        flag="--reminder",
    )
    reminder_interval_s: float = option(
        60.0, "Seconds between reminders.", flag="--reminder-interval"
    )
    consent_poll_s: float = 1.0
    confirm_frames: int = 3
    lost_after_s: float = option(
        3.0, "Seconds without a person that end a session.", flag="--lost-after"
    )
    listen_timeout_s: float = option(
        6.0,
        "Paper's pipeline: greet after listening this long in silence (a window policy's "
        "commit rule holds its own deadline).",
        flag="--listen-timeout",
    )
    answer_timeout_s: float = 10.0
    dialogue_idle_s: float = 30.0
    session_timeout_s: float = option(300.0, "Longest session, seconds.", flag="--session-timeout")
    goodbye_intents: tuple[str, ...] = ("farewell",)
    greeting_intents: tuple[str, ...] = ("greeting",)
    fallback_answer: dict = field(
        default_factory=lambda: {
            "de": "Entschuldigung, das kann ich gerade nicht beantworten.",
            "en": "Sorry, I cannot answer that right now.",
        }
    )
    listen_led: tuple[int, int, int] = (0, 180, 0)

    def __post_init__(self):
        if self.consent not in ("server", "always"):
            raise ConfigError(f"consent must be 'server' or 'always', got {self.consent!r}")
        if int(self.confirm_frames) < 1:
            raise ConfigError(f"confirm_frames must be at least 1, got {self.confirm_frames}")
        for name in ("reminder_interval_s", "consent_poll_s", "lost_after_s",
                     "listen_timeout_s", "answer_timeout_s", "dialogue_idle_s",
                     "session_timeout_s"):  # fmt: skip
            if not getattr(self, name) > 0:
                raise ConfigError(f"{name} must be positive, got {getattr(self, name)!r}")


@dataclass(frozen=True)
class Reply:
    """What the back-end (or the stand-in without one) answered a :class:`BackendCall`.

    ``op``: ``presence`` (data ``action``), ``start_session`` (``session_id``,
    ``condition``; not ok: ``status``, ``detail``), ``answer`` (``text``,
    ``intent``, ``language``, ``client_ref``).
    """

    op: str
    ok: bool
    data: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Tick:
    """What was observed in one frame.

    Attributes
    ----------
    t : float
        The loop's clock (monotonic seconds, or media time of a file run as
        fast as possible).
    wall : datetime
        Wall-clock time (UTC), for the greeter and the records.
    present : bool
        A person in the interaction area.
    features : ndarray (N_FEATURES,) or None
        The frame's features; given only when :attr:`Station.needs_features`.
    robot_events, replies : tuple
        Since the last tick.
    detector : str
        Which detector said ``present``.
    """

    t: float
    wall: dt.datetime
    present: bool
    features: np.ndarray | None = None
    robot_events: tuple[RobotEvent, ...] = ()
    replies: tuple[Reply, ...] = ()
    detector: str = ""


@dataclass(frozen=True)
class RobotCall:
    """Call ``Robot.<method>(*args)``."""

    method: str
    args: tuple = ()


@dataclass(frozen=True)
class BackendCall:
    """A control request: ``presence`` {present}, ``start_session`` {give_consent}."""

    op: str
    data: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Record:
    """An event of the open session (docs/runtime-events.md); ``session_id`` None: station only.

    Records with a session id go to the local log and the back-end; the
    ``state`` records of a station without a session only to in-memory sinks.
    """

    type: str
    data: dict
    session_id: str | None


class Station:
    """The Figure-2 flow of one station (see the module docstring).

    Parameters
    ----------
    policy
        A :class:`sayhi.timing.Policy` (``reset()``, ``step(features) -> Decision``).
    greeter : Greeter
    options : StationOptions
    """

    def __init__(self, policy, greeter: Greeter, options: StationOptions = StationOptions()):
        self.policy = policy
        self.greeter = greeter
        self.options = options
        self.state = "idle"
        self.session_id: str | None = None
        self.condition: str | None = None
        self.ended: list[tuple[str, str]] = []  # (session_id, reason)
        self._seen = 0
        self._last_seen = -np.inf
        self._last_reminder = -np.inf
        self._last_poll = -np.inf
        self._starting = False
        self._polls = 0  # presence questions not answered yet
        self._robot_up = True
        self._user_talking = False
        self._present_now = False
        self._conduct = Conduct(options.listen_timeout_s)
        self._out: list = []

    # ---------------------------------------------------------------- public
    @property
    def waiting_on_backend(self) -> bool:
        """Whether a back-end answer is outstanding (a file run as fast as possible waits for it)."""
        answer = self.state == "in_session" and self._awaiting is not None
        return self._starting or self._polls > 0 or answer

    def session_time(self, t: float) -> float:
        """Seconds since the open session started (the ``t`` of its records)."""
        return round(t - self._t0, 3)

    @property
    def robot_speaking(self) -> bool:
        """Whether the robot is saying something in the session (say to ``speech_done``)."""
        return self.state == "in_session" and self._robot_speaking

    @property
    def needs_features(self) -> bool:
        """Whether the next tick should carry the frame's features (only in a session)."""
        return self.state == "in_session"

    def step(self, tick: Tick) -> list:
        """Advance by one frame; return the effects to carry out, in order."""
        self._out = []
        self._t, self._wall = tick.t, tick.wall
        self._present_now = tick.present
        for event in tick.robot_events:
            self._on_robot(event)
        for reply in tick.replies:
            self._on_reply(reply)
        self._on_presence(tick)
        if self.state == "in_session":
            self._in_session(tick)
        return self._out

    def finish(self, t: float, wall: dt.datetime, reason: str = "finished") -> list:
        """End an open session now (the input ended); return the effects."""
        self._out = []
        self._t, self._wall = t, wall
        if self.state == "in_session":
            self._end(reason)
        return self._out

    # ------------------------------------------------------------- helpers
    def _emit(self, effect) -> None:
        self._out.append(effect)

    def _robot(self, method: str, *args) -> None:
        if self._robot_up:
            self._emit(RobotCall(method, args))

    def _record(self, type_: str, **data) -> None:
        if self.session_id is not None:
            self._emit(Record(type_, data, self.session_id))

    def _rel(self) -> float:
        return round(self._t - self._t0, 3)

    def _set_state(self, state: str) -> None:
        if state != self.state:
            self.state = state
            # a station's state holds nothing about a person; recorded only in a session
            self._emit(Record("state", {"state": state, "station_id": self.options.station_id},
                              self.session_id))  # fmt: skip

    # ------------------------------------------------------------ presence
    def _on_presence(self, tick: Tick) -> None:
        o = self.options
        if tick.present:
            self._seen += 1
            self._last_seen = tick.t
        else:
            self._seen = 0
        confirmed = self._seen >= o.confirm_frames
        gone = self._gone()
        if self.state == "idle" and confirmed:
            self._set_state("waiting_consent")
            self._last_poll = -np.inf
        if self.state == "waiting_consent":
            self._wait_for_consent(gone)
        elif self.state == "in_session":
            if self._present != confirmed and (confirmed or gone):
                self._present = confirmed
                self._record("presence", present=confirmed, t=self._rel(), detector=tick.detector)
            if gone:
                self._end("user_left" if self._opened else "person_lost")
        elif self.state == "departing" and gone:
            self._set_state("idle")

    def _gone(self) -> bool:
        """No one seen for ``lost_after_s``: a detector missing a frame or two is not a departure."""
        return self._t - self._last_seen >= self.options.lost_after_s

    def _wait_for_consent(self, gone: bool) -> None:
        o = self.options
        if gone:
            if o.consent == "server":
                self._emit(BackendCall("presence", {"present": False}))
            self._starting = False
            self._set_state("idle")
        elif self._starting:
            return
        elif o.consent == "always":
            self._starting = True
            self._emit(BackendCall("start_session", {"give_consent": True}))
        elif self._seen and self._t - self._last_poll >= o.consent_poll_s:
            self._last_poll = self._t
            self._polls += 1
            self._emit(BackendCall("presence", {"present": True}))

    # -------------------------------------------------------------- replies
    def _on_reply(self, reply: Reply) -> None:
        if reply.op == "presence":
            self._polls = max(0, self._polls - 1)
        if reply.op == "presence" and reply.ok and self.state == "waiting_consent":
            action = reply.data.get("action")
            if action == "remind_consent":
                self._remind()
            elif action in ("decide", "greet", "listen") and not self._starting:
                self._starting = True
                self._emit(BackendCall("start_session", {"give_consent": False}))
        elif reply.op == "start_session":
            self._starting = False
            offline = not reply.ok and reply.data.get("unreachable") \
                and self.options.consent == "always"  # fmt: skip
            if (reply.ok or offline) and self.state in ("waiting_consent", "idle"):
                # back-end down, consent "always": the station opens the session itself; the
                # sender opens it there with this id when it is back (docs/runtime.md)
                sid = reply.data["session_id"] if reply.ok else str(uuid.uuid4())
                self._begin(sid, reply.data.get("condition"), offline=offline)
                if self.state == "in_session" and self._gone():
                    self._end("person_lost")  # gone while the session was being opened
        elif reply.op == "answer" and self.state == "in_session":
            self._on_answer(reply)

    def _remind(self) -> None:
        if self._t - self._last_reminder >= self.options.reminder_interval_s:
            self._last_reminder = self._t
            if not self._user_talking:
                self._robot("say", self.options.reminder_text, self.options.locale)

    # -------------------------------------------------------------- session
    def _begin(self, session_id: str, condition: str | None, offline: bool = False) -> None:
        self.session_id, self.condition = session_id, condition
        self._t0 = self._t
        self._frame = 0
        self._phase = "timing"
        self._present = True
        self._opened = False  # someone (robot or visitor) opened the conversation
        self._committed_at = None
        self._listening = False
        self._robot_speaking = False
        self._speech: deque = deque()  # (text, language, then) waiting to be said
        self._awaiting: tuple[str, float] | None = None  # (client_ref, since)
        self._last_activity = self._t
        self._n_utt = 0
        self._end_after_speech = False
        self.policy.reset()
        self._conduct.reset(self._policy_greets)
        self._set_state("in_session")
        extra = {"offline": True} if offline else {}
        self._record("session_start", t=0.0, station_id=self.options.station_id,
                      condition=condition, at=self._wall.isoformat(),
                      clock_t=round(self._t, 3), **extra)  # fmt: skip

    def _in_session(self, tick: Tick) -> None:
        if tick.features is not None:
            self._decide(tick.features)
        else:
            self._act(self._conduct.tick(self._t, present=self._present_now,
                                         user_talking=self._user_talking))  # fmt: skip
        o = self.options
        if self._awaiting and self._t - self._awaiting[1] >= o.answer_timeout_s:
            self._awaiting = None
            lang = self._last_language or o.locale
            self._queue_say(o.fallback_answer.get(lang, next(iter(o.fallback_answer.values()))),
                            lang)  # fmt: skip
        if self.state == "in_session":
            self._check_timeouts()
        if self.state == "in_session":
            self._speak_next()

    def _check_timeouts(self) -> None:
        o = self.options
        busy = self._robot_speaking or self._user_talking or self._awaiting or self._speech
        if self._t - self._t0 >= o.session_timeout_s:
            self._end("timeout")
        elif self._opened and not busy and self._t - self._last_activity >= o.dialogue_idle_s:
            self._end("timeout")

    @property
    def _policy_greets(self) -> bool:
        """Whether the policy decides when to greet a visitor it listens to (no listen timeout).

        Not under an experiment condition: that overrides the policy's ``speak``.
        """
        overridden = self.condition in ("greet", "listen")
        return bool(getattr(self.policy, "decides_greeting", False)) and not overridden

    def _decide(self, features: np.ndarray) -> None:
        d = self.policy.step(features)
        action = d.action
        if self.condition in ("greet", "listen") and action != "wait":
            action = "speak" if self.condition == "greet" else "listen"  # the experiment's
        self._record("timing_decision", frame=self._frame, t=self._rel(), action=action,
                     policy_action=d.action,
                     scores={k: round(float(s), 4) for k, s in zip(LABELS, d.scores, strict=True)},
                     forecasted=bool(d.forecasted))  # fmt: skip
        self._frame += 1
        self._act(self._conduct.step(self._t, action, present=self._present_now,
                                     user_talking=self._user_talking))  # fmt: skip

    def _act(self, move: str | None) -> None:
        """Carry out what the station's conduct (``sayhi.timing.Conduct``) decided."""
        if move == "listen":
            self._start_listening(self._conduct.why)
        elif move == "greet":
            self._greet_first(self._conduct.why)

    def _start_listening(self, why: str) -> None:
        self._phase = "listening"
        self._committed_at = self._t
        self._record("commit", action="listen", frame=self._frame - 1, t=self._rel(), why=why)
        self._listen()
        self._robot("led", self.options.listen_led)
        self._robot("attend", None)

    def _listen(self) -> None:
        self._listening = True
        self._robot("listen", None)

    def _greet_first(self, why: str) -> None:
        self._record("commit", action="greet", frame=self._frame - 1, t=self._rel(), why=why)
        if self._committed_at is None:
            self._robot("attend", None)
        self._committed_at = self._t
        self._open("robot", None)

    def _open(self, opener: str, heard: str | None) -> None:
        g = self.greeter(heard, self._wall, self.options.locale)
        self._phase, self._opened = "dialogue", True
        self._conduct.opened()
        self._record("greeting", text=g.text, type=g.type, language=g.language, opener=opener,
                     t=self._rel())  # fmt: skip
        self._queue_say(g.text, g.language, front=True)

    # ------------------------------------------------------------ dialogue
    def _queue_say(self, text: str, language: str | None, *, front: bool = False,
                   answer: bool = False) -> None:  # fmt: skip
        item = (text, language, answer)
        self._speech.appendleft(item) if front else self._speech.append(item)

    def _speak_next(self) -> None:
        if self._robot_speaking or self._user_talking or not self._speech or not self._robot_up:
            return
        text, language, answer = self._speech.popleft()
        if self._listening:
            self._listening = False
            self._robot("stop_listening")
        self._said(interrupted=True)  # a say whose end never came (a drop)
        self._robot_speaking = True
        self._robot("say", text, language)
        self._saying = (text, language, answer, self._rel(), self._wall.isoformat())

    def _said(self, **extra) -> None:
        """The robot's say is over: its utterance is recorded (``t``, ``at``: when it began)."""
        if self._saying is None:
            return
        text, language, answer, t, at = self._saying
        self._saying = None
        self._utterance("robot", text, language, answer=answer, t=t, at=at, **extra)

    def _utterance(self, speaker: str, text: str, language: str | None, confidence=None,
                   answer: bool = False, t: float | None = None, at: str | None = None,
                   **extra) -> str:  # fmt: skip
        self._n_utt += 1
        ref = f"{self.session_id}:u{self._n_utt}"
        # answer: the back-end's own answer, which it stored itself (not sent again)
        self._record("utterance", speaker=speaker, text=text, language=language,
                     asr_confidence=confidence, t=self._rel() if t is None else t,
                     client_ref=ref, at=at or self._wall.isoformat(), answer=answer,
                     **extra)  # fmt: skip
        self._last_activity = self._t
        return ref

    def _on_answer(self, reply: Reply) -> None:
        if not self._awaiting or reply.data.get("client_ref") != self._awaiting[0]:
            return  # an answer that came too late (the fallback was said)
        self._awaiting = None
        if not reply.ok:
            lang = self._last_language or self.options.locale
            self._queue_say(self.options.fallback_answer.get(lang, ""), lang)
            return
        intent = reply.data.get("intent")
        if intent in self.options.goodbye_intents:
            self._end_after_speech = True
        if self._first_answer and intent in self.options.greeting_intents:
            self._first_answer = False
            if self._end_after_speech and not self._robot_speaking and not self._speech:
                self._end("finished")
            return  # already greeted back
        self._first_answer = False
        self._queue_say(reply.data.get("text", ""), reply.data.get("language"), answer=True)

    # ---------------------------------------------------------- robot events
    def _on_robot(self, event: RobotEvent) -> None:
        if event.kind == "disconnected":
            self._robot_up = False
            if self.state == "in_session":
                self._robot_speaking = self._listening = False
                self._record("robot", connected=False, t=self._rel())
        elif event.kind == "connected":
            self._robot_up = True
            if self.state == "in_session":
                self._record("robot", connected=True, t=self._rel())
                if self._phase != "timing":
                    self._listen()  # safe state: listening, not talking
        if event.kind in ("user_speaking", "user_silent", "heard"):
            self._user_talking = event.kind == "user_speaking"
        if self.state != "in_session":
            return
        if event.kind == "user_speaking":
            self._record("user_speech", speaking=True, t=self._rel())
            self._act(self._conduct.user_started(self._t))  # the visitor opens: catch the rest
        elif event.kind == "user_silent":
            self._record("user_speech", speaking=False, t=self._rel())
            if event.text != VOICE_ACTIVITY:  # the station's VAD: the robot's listen goes on
                self._listen_again()
        elif event.kind == "heard":
            self._on_heard(event)
        elif event.kind == "speech_done":
            self._said()
            self._on_speech_done()
        elif event.kind == "say_failed" and self._saying is not None:
            # refused or unanswered: never said, so never recorded as said; the session goes on
            self._saying = None
            self._record("say_failed", t=self._rel(), reason=event.reason)
            self._on_speech_done()

    def _on_heard(self, event: RobotEvent) -> None:
        self._listening = False
        text = event.text.strip()
        if not text:
            self._listen()
            return
        self._last_language = event.language
        self._record("heard", t=self._rel(), language=event.language,
                     confidence=event.confidence)  # fmt: skip
        if not self._opened:
            self._first_answer = True
            self._open("user", text)
        ref = self._utterance("user", text, event.language, event.confidence)
        self._awaiting = (ref, self._t)

    def _listen_again(self) -> None:
        """The robot's listening ended in silence: listen again while nobody talks."""
        self._listening = False
        quiet = not (self._robot_speaking or self._speech or self._awaiting)
        if self._phase != "timing" and quiet and self._robot_up:
            self._listen()

    def _on_speech_done(self) -> None:
        self._robot_speaking = False
        self._last_activity = self._t
        if self._end_after_speech and not self._speech and not self._awaiting:
            self._end("finished")
        elif not self._speech:
            self._listen()

    _last_language: str | None = None
    _first_answer = False
    _saying: tuple | None = None  # (text, language, answer, t, at) of the say under way

    def _end(self, reason: str) -> None:
        assert reason in END_REASONS
        if self._robot_speaking:
            self._robot("stop_speaking")
        if self._listening:
            self._robot("stop_listening")
        self._robot("led", (0, 0, 0))
        self._said(interrupted=True)
        self._set_state("departing")
        self._record("session_end", reason=reason, t=self._rel())  # the session's last record
        self.ended.append((self.session_id, reason))
        self.session_id = None
        self._speech.clear()
        self._awaiting = None
