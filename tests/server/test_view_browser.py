"""The live view in a real headless Chromium (Debian's ``chromium``, driven by Playwright).

A replayed visit (a simulated visitor through a small real timing policy,
posted to a real back-end over HTTP as the live loop posts, see
docs/runtime-events.md) runs while the page is open. Screenshots go to
``$SAYHI_TEST_ARTEFACTS`` (default: a pytest temporary folder).

Skipped when Chromium or Playwright is missing; ``.ci/run`` installs Chromium.
"""

from __future__ import annotations

import json
import os
import threading
import time
from pathlib import Path

import httpx
import pytest
from server_helpers import CHROMIUM, CHROMIUM_ARGS, playwright_or_skip

from sayhi.server import ServerConfig, create_app
from sayhi.server._view import ViewServer, create_view_app
from sayhi.server._viewdemo import DemoVisit, demo_policy, replay_visit
from sayhi.server._viewhub import ViewHub

KEYS = {name: f"{name}-key-for-the-view-test" for name in ("robot", "admin", "viewer")}
HOSTILE = '<img src=x onerror="window.__pwned=1">Wo ist die Toilette?'

sync_api = playwright_or_skip()


@pytest.fixture(scope="module")
def artefacts(tmp_path_factory) -> Path:
    folder = Path(os.environ.get("SAYHI_TEST_ARTEFACTS") or tmp_path_factory.mktemp("view"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"browser test artefacts: {folder}")
    return folder


@pytest.fixture(scope="module")
def browser():
    with sync_api.sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()


@pytest.fixture(scope="module")
def policy():
    return demo_policy(seed=0)


@pytest.fixture(scope="module")
def backend(tmp_path_factory):
    config = ServerConfig(
        database_url=f"sqlite:///{tmp_path_factory.mktemp('view-db') / 'view.db'}",
        robot_key=KEYS["robot"],
        admin_key=KEYS["admin"],
        viewer_key=KEYS["viewer"],
        llm=None,
        purge_every_h=0,
    )
    with ViewServer(create_app(config)) as server:
        yield server


@pytest.fixture
def robot(backend):
    with httpx.Client(base_url=backend.base, headers={"X-API-Key": KEYS["robot"]}) as client:
        yield client


class Page:
    """A fresh browser context and page that records every JavaScript error."""

    def __init__(self, browser, base: str):
        self.context = browser.new_context(viewport={"width": 1280, "height": 860})
        self.page = self.context.new_page()
        self.base = base
        self.js_errors: list[str] = []
        self.console_errors: list[str] = []
        self.page.on("pageerror", lambda exc: self.js_errors.append(str(exc)))
        self.page.on("console", lambda m: m.type == "error" and self.console_errors.append(m.text))

    def login(self, key: str = KEYS["viewer"], hash_: str = "") -> None:
        self.page.goto(self.base + "/view")
        self.page.fill("#key", key)
        self.page.click("#login")
        self.page.wait_for_selector("#connection.live")
        self.console_errors.clear()  # the login form itself is a 401 answer
        if hash_:
            self.page.evaluate(f"location.hash = {json.dumps(hash_)}")

    def js(self, expression: str, arg=None):
        return self.page.evaluate(expression, arg)

    def close(self) -> None:
        self.context.close()


@pytest.fixture
def open_page(browser, backend):
    pages = []

    def make(base: str | None = None) -> Page:
        pages.append(Page(browser, base or backend.base))
        return pages[-1]

    yield make
    for p in pages:
        p.close()


def station_card(page: Page, station: str) -> str:
    return f'[data-station="{station}"]'


def test_the_page_refuses_without_a_key(open_page, backend):
    p = open_page()
    response = p.page.goto(backend.url)
    assert response.status == 401
    assert p.page.locator("#key").count() == 1 and p.page.locator("#stations").count() == 0
    for path in ("/view/stream", "/view/static/view.js", "/view/api/sessions"):
        assert p.context.request.get(backend.base + path).status == 401, path
    # An EventSource without the login cookie is refused too.
    state = p.js("""() => new Promise((done) => {
        const s = new EventSource('/view/stream');
        s.onerror = () => { done(s.readyState); s.close(); };
        s.onopen = () => done('open');
    })""")
    assert state == 2  # CLOSED: the stream answered 401
    p.page.fill("#key", "not-a-key-0123456789")
    p.page.click("#login")
    assert "does not open the view" in p.page.inner_text("#login-message")
    p.page.fill("#key", KEYS["robot"])
    p.page.click("#login")
    assert "may not open the live view" in p.page.inner_text("#login-message")
    assert p.js_errors == []


def visitor_who_opens(interactions):
    """A simulated visitor who says hello first: the visit then has a greeting to show."""
    return next(i for i in interactions if i.meta["opener"] == "user")


def test_live_page_follows_a_replayed_visit(open_page, robot, policy, artefacts):
    p = open_page()
    p.login()
    p.js("() => { window.__loaded_once = true; }")
    # Someone at a second station who has not pressed the buzzer.
    robot.post("/presence", json={"station_id": "bonn-2", "present": True}).raise_for_status()
    p.page.wait_for_selector(station_card(p, "bonn-2") + " .state-waiting_consent")

    _, interactions = policy
    visit = DemoVisit(station_id="bonn-1", speed=1.0,
                      questions=(("de", "Wann habt ihr heute geöffnet?"),
                                 ("de", "Wie hoch ist eigentlich der Kölner Dom?"), ("de", HOSTILE)))  # fmt: skip
    done = {}
    worker = threading.Thread(
        target=lambda: done.setdefault(
            "sid", replay_visit(robot, visitor_who_opens(interactions), policy[0], visit)
        )
    )
    worker.start()
    try:
        card = station_card(p, "bonn-1")
        p.page.wait_for_selector(card + " .state-in_session", timeout=15000)
        chart = "() => { const u = window.sayhiView.charts['bonn-1']; return [u.data[0].length, u.data[0][u.data[0].length - 1]]; }"
        p.page.wait_for_function(f"() => ({chart})()[0] >= 10", timeout=15000)
        n1, t1 = p.js(chart)
        updates1, clock1 = p.js("window.sayhiView.updates"), time.monotonic()
        frame1 = p.page.inner_text(card + " .decision .meta")
        p.page.wait_for_timeout(2000)
        n2, t2 = p.js(chart)
        rate = (p.js("window.sayhiView.updates") - updates1) / (time.monotonic() - clock1)
        assert n2 > n1 and t2 > t1  # the chart moves on, pushed
        assert p.page.inner_text(card + " .decision .meta") != frame1
        assert p.page.is_visible(card + " canvas.skeleton")  # pose2d sent: the skeleton
        assert p.page.locator(card + " .latency tr[data-stage=policy]").count() == 1

        # The dialogue: greeting, answers from the knowledge base and the fixed answer.
        transcript = (
            "() => document.querySelectorAll('[data-station=\"bonn-1\"] .transcript li').length"
        )
        p.page.wait_for_function(f"() => ({transcript})() >= 6", timeout=30000)
        p.page.screenshot(path=str(artefacts / "live-view.png"), full_page=True)
        p.page.wait_for_function(
            "() => document.querySelectorAll('[data-station=\"bonn-1\"] .transcript li').length >= 8",
            timeout=30000,
        )
        sources = p.js("""() => [...document.querySelectorAll('[data-station="bonn-1"] .transcript [data-source]')]
                             .map((e) => e.dataset.source)""")  # fmt: skip
        assert "intent" in sources and "fallback" in sources
        texts = p.js("""() => [...document.querySelectorAll('[data-station="bonn-1"] .transcript .text')]
                           .map((e) => e.textContent)""")  # fmt: skip
        assert HOSTILE in texts  # shown as text ...
        assert p.js("() => window.__pwned") is None  # ... never run
        assert p.page.locator(card + " .transcript img").count() == 0
        commits = p.js("() => window.sayhiView.stations['bonn-1'].commits.map((c) => c.action)")
        assert commits and set(commits) <= {"listen", "greet"}
    finally:
        worker.join(timeout=60)
    assert "sid" in done
    p.page.wait_for_selector(card + " .state-idle")
    # Before consent, the second station shows its state and nothing else.
    other = station_card(p, "bonn-2")
    assert p.js("() => window.sayhiView.charts['bonn-2'].data[0].length") == 0
    assert p.page.locator(other + " .transcript li").count() == 0
    assert p.page.inner_text(other + " .camera-note") == "nothing before consent"
    assert p.js("() => window.__loaded_once") is True  # no reload happened
    (artefacts / "live-view.json").write_text(json.dumps({"updates_per_s": round(rate, 1)}))
    print(f"live view: {rate:.1f} pushed updates/s while decisions were posted at 10/s")
    assert p.js_errors == [] and p.console_errors == []
    robot.post("/presence", json={"station_id": "bonn-2", "present": False})


def test_replay_shows_the_greeting_at_its_time(open_page, robot, policy, backend, artefacts):
    _, interactions = policy
    sid = replay_visit(robot, visitor_who_opens(interactions), policy[0],
                       DemoVisit(station_id="bonn-3", speed=25))  # fmt: skip
    admin = {"X-API-Key": KEYS["admin"]}
    events = httpx.get(f"{backend.base}/sessions/{sid}/events", headers=admin).json()
    greeting = next(e["data"] for e in events if e["type"] == "greeting")
    opener = greeting["opener"]

    p = open_page()
    p.login(hash_=f"#session={sid}")
    p.page.wait_for_selector("#replay:not([hidden])")
    p.page.wait_for_function(
        "() => window.sayhiView.replay && window.sayhiView.replay.rows.length > 0"
    )

    def seek(t: float) -> None:
        p.js("(t) => { const s = document.querySelector('#replay-slider'); s.value = String(t);"
             " s.dispatchEvent(new Event('input')); }", t)  # fmt: skip

    seek(greeting["t"] - 0.1)
    assert "empty" in p.page.get_attribute("#replay-greeting", "class")
    seek(greeting["t"])
    assert p.page.inner_text("#replay-greeting .greeting-text") == greeting["text"]
    assert f"frame {round(greeting['t'] * 10)} " in p.page.inner_text("#replay-decision .meta")
    p.page.screenshot(path=str(artefacts / "replay.png"))
    # Played back, it never shows the greeting before its time.
    seek(max(0.0, greeting["t"] - 1.5))
    p.page.select_option("#replay-speed", "4")
    p.page.click("#replay-play")
    p.page.wait_for_function(
        "() => !document.querySelector('#replay-greeting').classList.contains('empty')"
    )
    assert p.js("() => window.sayhiView.replay.now") >= greeting["t"]

    # The list: filtered by who opened.
    other = "robot" if opener == "user" else "user"
    p.page.fill("#f-station", "bonn-3")
    p.page.select_option("#f-opener", other)
    p.page.click("#filters button[type=submit]")
    p.page.wait_for_function(
        "() => document.querySelector('#page-info').textContent.includes('0 sessions')"
    )
    p.page.select_option("#f-opener", opener)
    p.page.click("#filters button[type=submit]")
    p.page.wait_for_selector(f'tr[data-session="{sid}"]')
    assert p.page.locator("tr[data-session]").count() == 1
    assert p.js_errors == [] and p.console_errors == []


def test_the_robots_own_view_shows_what_the_loop_publishes(open_page):
    hub = ViewHub()
    with ViewServer(create_view_app(hub, KEYS["viewer"])) as server:
        p = open_page(server.base)
        p.login()
        assert p.page.is_hidden("#tab-sessions")  # no back-end: live only
        hub.set_state("robot-1", "waiting_consent")
        p.page.wait_for_selector('[data-station="robot-1"] .state-waiting_consent')
        for frame in range(15):
            hub.publish({"type": "timing_decision", "station_id": "robot-1", "session_id": "local-1",
                         "data": {"frame": frame, "t": frame / 10, "action": "listen",
                                  "scores": {"wait": 0.1, "speak": 0.2, "listen": 0.7}}})  # fmt: skip
            time.sleep(0.1)
        p.page.wait_for_function("() => window.sayhiView.charts['robot-1'].data[0].length === 15")
        assert p.page.inner_text('[data-station="robot-1"] .decision .action') == "LISTEN"
        assert p.js_errors == [] and p.console_errors == []
