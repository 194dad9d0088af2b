"""The visitor's tablet page in a real headless Chromium (Debian's ``chromium``, via Playwright).

A replayed visit (a simulated visitor through the demo's small timing
policy, posted to a real back-end over HTTP as the live loop posts) runs
while the page is open at the tablet's 1280x800; its end is held until the
page has been checked. Screenshots go to ``$SAYHI_TEST_ARTEFACTS`` (default:
a pytest temporary folder); the README's come from
``SAYHI_TEST_ARTEFACTS=docs/images pytest tests/server/test_tablet_browser.py``.

Skipped when Chromium or Playwright is missing.
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

import httpx
import pytest
from server_helpers import CHROMIUM, CHROMIUM_ARGS, playwright_or_skip

from sayhi.server import ServerConfig, create_app
from sayhi.server._view import ViewServer
from sayhi.server._viewdemo import DemoVisit, demo_policy, replay_visit

KEYS = {name: f"{name}-key-for-the-tablet-test" for name in ("robot", "admin")}
HOSTILE = '<img src=x onerror="window.__pwned=1">Wo ist die Toilette?'
TURNS = "() => document.querySelectorAll('#dialogue li').length"

sync_api = playwright_or_skip()


@pytest.fixture(scope="module")
def artefacts(tmp_path_factory) -> Path:
    folder = Path(os.environ.get("SAYHI_TEST_ARTEFACTS") or tmp_path_factory.mktemp("tablet"))
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@pytest.fixture(scope="module")
def backend(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tablet-db")
    config = ServerConfig(
        database_url=f"sqlite:///{folder / 'tablet.db'}",
        robot_key=KEYS["robot"],
        admin_key=KEYS["admin"],
        llm=None,
        purge_every_h=0,
        media_dir=folder / "media",
    )
    with ViewServer(create_app(config)) as server:
        yield server


@pytest.fixture(scope="module")
def page(backend):
    with sync_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        context = browser.new_context(viewport={"width": 1280, "height": 800})  # the tablet
        tab = context.new_page()
        tab.js_errors = []
        tab.on("pageerror", lambda exc: tab.js_errors.append(str(exc)))
        yield tab
        browser.close()


def _client(backend, role: str) -> httpx.Client:
    return httpx.Client(base_url=backend.base, headers={"X-API-Key": KEYS[role]}, timeout=30)


def _open(page, backend, station: str) -> str:
    with _client(backend, "admin") as admin:
        token = admin.post(f"/admin/stations/{station}/tablet-token").json()["token"]
    page.goto(f"{backend.base}/tablet/{station}#token={token}")
    page.wait_for_function("() => document.body.dataset.state === 'idle'")
    return token


class _Held:
    """The robot's client, but the hostile question and the session's end wait for the test."""

    def __init__(self, client: httpx.Client):
        self.client = client
        self.ask, self.end = threading.Event(), threading.Event()

    def post(self, path: str, **kwargs):
        if path.endswith("/end"):
            self.end.wait(60)
        elif kwargs.get("json", {}).get("text") == HOSTILE:
            self.ask.wait(60)
        return self.client.post(path, **kwargs)


def _texts(page) -> list[str]:
    return page.eval_on_selector_all("#dialogue .text", "els => els.map(e => e.textContent)")


def test_the_tablet_follows_a_replayed_visit_and_clears_at_its_end(page, backend, artefacts):
    _open(page, backend, "bonn-1")
    policy, interactions = demo_policy(seed=0)
    visit = DemoVisit(station_id="bonn-1", speed=5.0, skeleton=False,
                      questions=(("de", "Wann habt ihr heute geöffnet?"),
                                 ("de", "Wo finde ich die Toiletten?"), ("de", HOSTILE)))  # fmt: skip
    with _client(backend, "robot") as robot:
        held = _Held(robot)
        done = {}
        worker = threading.Thread(
            target=lambda: done.setdefault(
                "sid", replay_visit(held, interactions[0], policy, visit)
            )
        )
        worker.start()
        try:
            page.wait_for_function(f"() => ({TURNS})() >= 4", timeout=60000)  # 2 asked, 2 answered
            assert page.get_attribute("body", "data-state") == "dialogue"
            assert "Wann habt ihr heute geöffnet?" in _texts(page)
            speakers = page.eval_on_selector_all(
                "#dialogue li", "els => els.map(e => e.dataset.speaker)"
            )
            assert speakers[-4:] == ["user", "robot", "user", "robot"]  # asked and answered
            assert page.inner_text("h1") == "Unser Gespräch"  # the visitor spoke German
            size = page.eval_on_selector(
                "#dialogue .text", "e => parseFloat(getComputedStyle(e).fontSize)"
            )
            assert size >= 32  # readable at arm's length
            at_end = "() => { const m = document.querySelector('main'); return m.scrollTop + m.clientHeight >= m.scrollHeight - 1; }"
            assert page.evaluate(at_end)  # the newest answer is in view
            page.screenshot(path=str(artefacts / "tablet-dialogue.png"))
            page.click("#language")  # the visitor's toggle
            assert page.inner_text("h1") == "Our conversation"
            assert page.inner_text("#dialogue li.user .who") == "You"
            page.screenshot(path=str(artefacts / "tablet-dialogue-en.png"))
            held.ask.set()
            page.wait_for_function(f"() => ({TURNS})() >= 6", timeout=30000)
            assert HOSTILE in _texts(page)  # shown as text ...
            assert page.evaluate("() => window.__pwned") is None  # ... never run
            assert page.locator("#dialogue img").count() == 0
        finally:
            held.ask.set()
            held.end.set()
            worker.join(timeout=60)
    assert "sid" in done
    page.wait_for_function(f"() => ({TURNS})() === 0", timeout=5000)  # cleared at the end
    assert page.get_attribute("body", "data-state") == "idle"
    assert page.inner_text("h1") == "Unser Gespräch"  # the toggle went with the visitor
    assert HOSTILE not in page.content()
    page.screenshot(path=str(artefacts / "tablet-idle.png"))
    assert page.js_errors == []


def test_the_tablet_shows_nothing_for_a_session_without_consent(page, backend):
    _open(page, backend, "bonn-2")
    with _client(backend, "robot") as robot:
        assert robot.post("/presence", json={"station_id": "bonn-2", "present": True}).json()[
            "action"
        ] == "remind_consent"  # fmt: skip
        refused = robot.post("/sessions", json={"station_id": "bonn-2"})
        assert refused.status_code == 409  # no consent: no session, nothing to say to it
        other = robot.post("/consent", json={"station_id": "bonn-3"})  # someone else, elsewhere
        assert other.status_code == 201
        sid = robot.post("/sessions", json={"station_id": "bonn-3"}).json()["session_id"]
        body = {"speaker": "user", "text": "Ich heiße Erika.", "language": "de"}
        assert robot.post(f"/sessions/{sid}/utterances", json=body).status_code == 201
    page.wait_for_timeout(1500)  # three polls
    assert page.evaluate(TURNS) == 0 and page.get_attribute("body", "data-state") == "idle"
    assert "Erika" not in page.content()
    assert page.js_errors == []


def test_a_replaced_or_foreign_token_locks_the_page(page, backend, artefacts):
    old = _open(page, backend, "bonn-4")
    _open(page, backend, "bonn-4")  # a new token: the old one stops working
    page.goto(f"{backend.base}/tablet/bonn-4#token={old}")
    page.wait_for_function("() => document.body.dataset.state === 'locked'")
    assert page.inner_text("#problem") == "Dieses Tablet ist nicht freigeschaltet."
    foreign = _open(page, backend, "bonn-5")
    page.goto(f"{backend.base}/tablet/bonn-4?token={foreign}")  # another station's token
    page.wait_for_function("() => document.body.dataset.state === 'locked'")
    assert page.evaluate(TURNS) == 0
    page.screenshot(path=str(artefacts / "tablet-locked.png"))
