"""The visitor kiosk and the operator page as people use them: Debian's chromium (headless,
driven by playwright) on the pages, the real agent and simulated world in this process at time
scale 20, every party on its own Zenoh session on loopback, in the test hall with named shops
(the bookshop, seen from the desk; the elevators, where the visitor must be guided).

What the page shows is read through the accessible names docs/interfaces.md fixes (a text box
labelled Destination, the Ask button, the robot's words in the ``log``, the answer buttons,
the outcome in the ``status``); what the agent did is read independently, by the recorder's
own subscriber on ``guide/{r}/**``. Screenshots of both pages go to the test's tmp dir.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest

from guide_agent.kiosk.app import KioskSettings, create_app
from guide_agent.kiosk.floorplan import FloorMap
from guide_agent.kiosk.server import KioskServer
from guide_agent.kiosk.suggest import Places
from guide_agent.sim.config import WorldConfig
from guide_agent.task.config import AgentConfig
from guide_msgs.keys import Keys
from svp.models import PlannerParams
from tests.guide_agent.browser import BROWSER_PROBLEM, CHROMIUM, REQUIRED, needs_browser
from tests.guide_agent.conftest import (
    TEST_RESOLUTION_M,
    TEST_TIME_SCALE,
    Shops,
    TaskSystem,
    ZenohNet,
)

#: Wall seconds a whole task may take in these tests (most take 2-6 s at time scale 20).
TASK_S = 40.0
#: A token long enough for the gate.
TOKEN = "kiosk-test-token-0123456789"


@dataclass
class Rig:
    """Agent, world and recorder (the TaskSystem), and the kiosk serving on loopback."""

    system: TaskSystem
    server: KioskServer
    token: str | None = None

    @property
    def url(self) -> str:
        return self.server.url

    def page_url(self, path: str = "/") -> str:
        return f"{self.url}{path}" + (f"?token={self.token}" if self.token else "")

    def state(self) -> dict[str, Any]:
        headers = {"Authorization": f"Bearer {self.token}"} if self.token else {}
        data: dict[str, Any] = httpx.get(f"{self.url}/api/state", headers=headers).json()
        return data

    def requests(self) -> list[dict[str, Any]]:
        return self.system.recorder.on("dialogue/request")

    def results_for(self, request_id: str) -> list[dict[str, Any]]:
        return [r for r in self.system.recorder.on("task/result") if r["request_id"] == request_id]

    def one_result(self, request_id: str) -> dict[str, Any]:
        """The one TaskResult the agent published for ``request_id`` (waited for, then a
        moment more to catch a second one)."""
        assert self.system.recorder.wait_for(
            lambda _: bool(self.results_for(request_id)), timeout_s=TASK_S
        ), f"no TaskResult for {request_id}"
        time.sleep(0.5)
        results = self.results_for(request_id)
        assert len(results) == 1, results
        return results[0]


def wait_until(predicate: Callable[[], bool], *, timeout_s: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.05)
    return predicate()


@pytest.fixture
def rig(
    task_system: Callable[..., TaskSystem], shops: Shops, zenoh_net: ZenohNet, keys: Keys
) -> Iterator[Callable[..., Rig]]:
    servers: list[KioskServer] = []

    def make(
        *,
        token: str | None = None,
        reset_after_s: float = 30.0,
        patient: bool = True,
        public_url: str | None = None,
    ) -> Rig:
        """``patient``: the robot waits 10 wall seconds for an answer (the default 15 s and
        5 s of world time are under a second at time scale 20: a loaded machine's browser
        may take longer to click), so a test's answers are never late."""
        waits = {"answer_timeout_s": 200.0, "follow_answer_timeout_s": 200.0} if patient else {}
        system = task_system(
            scenario=shops.scenario,
            navgrid=shops.navgrid,
            planner=shops.planner,
            world=WorldConfig(time_scale=TEST_TIME_SCALE, resolution_m=TEST_RESOLUTION_M),
            agent=AgentConfig(
                time_scale=TEST_TIME_SCALE,
                params=PlannerParams(resolution_m=TEST_RESOLUTION_M),
                **waits,
            ),
        )
        settings = KioskSettings(
            keys=keys,
            places=Places.from_scenario(shops.scenario),
            floor=FloorMap(shops.scenario, navgrid=shops.navgrid),
            token=token,
            reset_after_s=reset_after_s,
            public_url=public_url,
        )
        server = KioskServer(create_app(session=zenoh_net.session(), settings=settings))
        servers.append(server.start())
        made = Rig(system=system, server=server, token=token)
        assert wait_until(lambda: bool(made.state()["ready"])), "the kiosk never saw the agent"
        return made

    try:
        yield make
    finally:
        for server in reversed(servers):
            server.stop()


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if BROWSER_PROBLEM is not None:
        if REQUIRED:
            pytest.fail(f"a browser is required here (SVP_REQUIRE_BROWSER): {BROWSER_PROBLEM}")
        pytest.skip(BROWSER_PROBLEM)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(headless=True, executable_path=CHROMIUM)
        try:
            yield b
        finally:
            b.close()


def new_page(browser: Any, url: str, *, width: int = 1180, height: int = 820) -> Any:
    page = browser.new_page(viewport={"width": width, "height": height})
    page.set_default_timeout(TASK_S * 1000)
    page.goto(url)
    return page


# --- a visitor at the kiosk ---------------------------------------------------------------------


@needs_browser
def test_visitor_types_picks_asks_answers_and_sees_the_outcome(
    rig: Callable[..., Rig], browser: Any, tmp_path: Path
) -> None:
    from playwright.sync_api import expect

    r = rig()
    page = new_page(browser, r.page_url())
    box = page.get_by_role("textbox", name="Destination")
    expect(box).to_be_focused()
    box.press_sequentially("book", delay=40)
    suggestion = page.get_by_role("button", name="Bookshop")
    expect(suggestion).to_be_visible()  # by its alias "books"
    page.screenshot(animations="disabled", path=str(tmp_path / "kiosk-suggestions.png"))
    suggestion.click()
    expect(box).to_have_value("Bookshop")
    page.get_by_role("button", name="Ask", exact=True).click()

    log = page.get_by_role("log")
    expect(log).to_contain_text("Sure, let me show you the way to the Bookshop")
    seen = page.get_by_role("button", name="I see it", exact=True)
    expect(seen).to_be_visible()
    expect(seen).to_be_focused()  # the keyboard is where the answer is
    expect(page.get_by_role("button", name="I don't see it", exact=True)).to_be_visible()
    expect(page.get_by_role("button", name="Yes", exact=True)).to_be_hidden()
    page.screenshot(animations="disabled", path=str(tmp_path / "kiosk-question.png"))
    seen.click()
    expect(seen).to_be_hidden()

    status = page.get_by_role("status")
    expect(status).to_contain_text("Done: I showed you the way to Bookshop")
    # the scenario words the bookshop's route itself: the map draws the walk, no numbers
    expect(page.get_by_role("img", name="Route map")).to_be_visible()
    [said] = [u for u in r.system.recorder.on("dialogue/say") if u["act"] == "route"]
    assert said["route"]["steps"] == [] and len(said["route"]["path"]) >= 2
    expect(log).to_contain_text("have a nice day")
    page.screenshot(animations="disabled", path=str(tmp_path / "kiosk-outcome.png"))

    # what the agent did, seen by the recorder's own subscriber
    [request] = r.requests()
    assert request["destination"] == "bookshop"  # the picked suggestion's name
    result = r.one_result(request["request_id"])
    assert result["outcome"] == "succeeded", result
    answers = r.system.recorder.on("dialogue/answer")
    assert [(a["request_id"], a["act"]) for a in answers] == [(request["request_id"], "seen")]
    assert r.system.recorder.on("task/tree"), "the agent publishes the tree as it ticks"
    assert wait_until(lambda: not r.state()["busy"])
    page.close()


@needs_browser
def test_keyboard_alone_asks_and_answers_yes_while_the_operator_watches(
    rig: Callable[..., Rig], browser: Any, tmp_path: Path
) -> None:
    """Enter asks, Tab reaches the buttons, the follow question takes Yes; the operator page
    draws the plan (triangle, paths), the tree, the timeline and the peers."""
    from playwright.sync_api import expect

    r = rig()
    operator = new_page(browser, r.page_url("/operator"), width=1400, height=900)
    expect(operator.locator("#peers")).to_contain_text("agent alive")
    expect(operator.locator("#map .wall").first).to_be_attached()
    page = new_page(browser, r.page_url(), width=820, height=1180)  # a tablet, upright
    page.keyboard.type("elevators", delay=20)
    page.keyboard.press("Enter")
    yes = page.get_by_role("button", name="Yes", exact=True)
    expect(yes).to_be_visible()
    expect(yes).to_be_focused()
    page.keyboard.press("Tab")
    expect(page.get_by_role("button", name="No", exact=True)).to_be_focused()
    page.keyboard.press("Shift+Tab")
    page.keyboard.press("Enter")  # Yes
    expect(yes).to_be_hidden()
    expect(operator.locator("#map .triangle")).to_be_attached()
    expect(operator.locator("#map .gpath")).to_be_attached()
    expect(operator.locator("#tree .s-running").first).to_be_attached()
    expect(operator.locator("#timeline")).to_contain_text("ask_to_follow")
    seen = page.get_by_role("button", name="I see it", exact=True)
    expect(seen).to_be_visible()
    operator.wait_for_timeout(300)
    operator.screenshot(animations="disabled", path=str(tmp_path / "operator.png"))
    page.screenshot(animations="disabled", path=str(tmp_path / "kiosk-tablet.png"))
    expect(seen).to_be_focused()
    page.keyboard.press("Enter")
    expect(page.get_by_role("status")).to_contain_text("Elevators")
    expect(operator.locator("#timeline .k-result")).to_contain_text("succeeded")
    [request] = r.requests()
    assert request["destination"] == "lifts"
    assert r.one_result(request["request_id"])["outcome"] == "succeeded"
    acts = [a["act"] for a in r.system.recorder.on("dialogue/answer")]
    assert acts == ["yes", "seen"]
    operator.screenshot(animations="disabled", path=str(tmp_path / "operator-after.png"))
    page.close()
    operator.close()


# --- bad input ----------------------------------------------------------------------------------


@needs_browser
def test_words_matching_nothing_get_suggestions_and_no_request(
    rig: Callable[..., Rig], browser: Any, tmp_path: Path
) -> None:
    from playwright.sync_api import expect

    r = rig()
    page = new_page(browser, r.page_url())
    box = page.get_by_role("textbox", name="Destination")
    box.fill("zzz")
    box.press("Enter")
    expect(page.get_by_role("alert")).to_contain_text("I don't know a place called “zzz”")
    offered = page.get_by_role("list", name="Suggestions").get_by_role("button")
    expect(offered.first).to_be_visible()
    assert offered.count() >= 2
    page.screenshot(animations="disabled", path=str(tmp_path / "kiosk-unmatched.png"))
    time.sleep(0.5)
    assert r.requests() == [], "words matching nothing must not become a request"
    assert page.get_by_role("log").inner_text().startswith("Hello!")
    # one of the closest is a destination: picking it asks for that one
    offered.first.click()
    page.get_by_role("button", name="Ask", exact=True).click()
    expect(page.get_by_role("log")).to_contain_text("Sure, let me show you the way")
    assert wait_until(lambda: len(r.requests()) == 1)
    page.close()


@needs_browser
def test_ask_pressed_in_a_loop_is_asked_to_wait_on_the_page(
    rig: Callable[..., Rig], browser: Any, tmp_path: Path
) -> None:
    """A visitor (or a child) pressing Ask again and again: from the fourth press at once the
    page says to wait, and the robot is asked nothing more."""
    from playwright.sync_api import expect

    from guide_agent.kiosk.limits import ASK_TOO_FAST

    r = rig()
    page = new_page(browser, r.page_url())
    page.get_by_role("textbox", name="Destination").fill("zzz")
    ask_button = page.get_by_role("button", name="Ask", exact=True)
    for _ in range(4):
        ask_button.click()
    expect(page.get_by_role("alert")).to_have_text(ASK_TOO_FAST)
    page.screenshot(animations="disabled", path=str(tmp_path / "kiosk-too-fast.png"))
    page.get_by_role("textbox", name="Destination").fill("bookshop")
    ask_button.click()  # still too soon
    expect(page.get_by_role("alert")).to_have_text(ASK_TOO_FAST)
    assert r.requests() == []
    page.close()


@needs_browser
def test_a_second_page_is_told_the_robot_is_busy(
    rig: Callable[..., Rig], browser: Any, tmp_path: Path
) -> None:
    from playwright.sync_api import expect

    r = rig(reset_after_s=2.0)
    first = new_page(browser, r.page_url())
    first.get_by_role("textbox", name="Destination").fill("bookshop")
    first.get_by_role("button", name="Ask", exact=True).click()
    expect(first.get_by_role("log")).to_contain_text("Sure")
    second = new_page(browser, r.page_url())
    expect(second.get_by_role("alert")).to_contain_text("busy")
    second.get_by_role("textbox", name="Destination").fill("bakery")
    second.get_by_role("button", name="Ask", exact=True).click()
    expect(second.get_by_role("alert")).to_contain_text("The robot is busy with another visitor")
    second.screenshot(animations="disabled", path=str(tmp_path / "kiosk-busy.png"))
    first.get_by_role("button", name="I see it", exact=True).click()
    expect(first.get_by_role("status")).to_contain_text("Done")
    [request] = r.requests()  # the second page's never went out
    assert request["destination"] == "bookshop"
    r.one_result(request["request_id"])
    expect(second.get_by_role("alert")).to_contain_text("free now")
    # the first page resets for the next visitor (reset_after_s)
    expect(first.locator("#reset")).to_contain_text("Ready for the next visitor in")
    expect(first.locator("#outcome")).to_be_empty(timeout=5000)
    expect(first.get_by_role("log")).to_have_text("Hello! Tell me where you would like to go.")
    expect(first.get_by_role("textbox", name="Destination")).to_have_value("")
    expect(first.get_by_role("textbox", name="Destination")).to_be_focused()
    first.close()
    second.close()


@needs_browser
def test_read_aloud_is_a_toggle_and_off_without_speech_synthesis(
    rig: Callable[..., Rig], browser: Any
) -> None:
    from playwright.sync_api import expect

    r = rig()
    page = new_page(browser, r.page_url())
    speak = page.get_by_role("button", name="Read aloud")
    expect(speak).to_have_attribute("aria-pressed", "false")
    speak.click()
    expect(speak).to_have_attribute("aria-pressed", "true")
    speak.press("Enter")
    expect(speak).to_have_attribute("aria-pressed", "false")
    page.close()
    mute = browser.new_page()
    mute.add_init_script("delete window.speechSynthesis; delete window.SpeechSynthesisUtterance;")
    mute.goto(r.page_url())
    speak = mute.get_by_role("button", name="Read aloud")
    expect(speak).to_be_disabled()
    expect(speak).to_contain_text("not available")
    mute.close()


@needs_browser
def test_a_page_closed_mid_task_still_gets_its_one_result(
    rig: Callable[..., Rig], browser: Any, caplog: pytest.LogCaptureFixture
) -> None:
    from playwright.sync_api import expect

    caplog.set_level(logging.INFO, logger="guide_agent.kiosk.desk")
    r = rig(patient=False)  # nobody answers: the robot's own waits end the task
    page = new_page(browser, r.page_url())
    page.get_by_role("textbox", name="Destination").fill("bookshop")
    page.get_by_role("button", name="Ask", exact=True).click()
    expect(page.get_by_role("log")).to_contain_text("Sure")
    page.close()  # the visitor walks away before answering
    assert wait_until(lambda: r.state()["visitors"] == 0)
    [request] = r.requests()
    result = r.one_result(request["request_id"])
    assert result["outcome"] in ("succeeded", "failed"), result
    # the kiosk waited for it, logged it and is free for the next visitor
    assert wait_until(lambda: not r.state()["busy"])
    assert any(
        request["request_id"] in rec.getMessage() and "had left" in rec.getMessage()
        for rec in caplog.records
    ), [rec.getMessage() for rec in caplog.records]
    nxt = new_page(browser, r.page_url())
    expect(nxt.locator("#notice")).to_be_empty()  # not busy
    nxt.get_by_role("textbox", name="Destination").fill("bakery")
    nxt.get_by_role("button", name="Ask", exact=True).click()
    expect(nxt.get_by_role("log")).to_contain_text("Sure, let me show you the way to the Bakery")
    nxt.close()


@needs_browser
# Open question (docs/TESTING.md): in about 4 of 10 full runs on 2 cores the page hears the whole
# task, answers, gets the route with its links, yet its route map never shows as visible before
# the page resets; never alone. Run again up to twice, each failure printing what the page and
# the robot did, until that is understood: a real regression fails every run.
def test_the_route_told_is_shown_on_the_floor_plan_and_on_the_phone(
    rig: Callable[..., Rig], browser: Any, tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """The lockers' directions are computed: once the robot says them, the page shows the
    route map and a link to the phone page, whose steps are the words said, one per step, and
    whose QR code (a public URL given) reads as that page's public address. A phone needs only
    the route's own key, which opens nothing else."""
    import io
    import re

    from PIL import Image
    from playwright.sync_api import expect
    from pyzbar.pyzbar import decode

    caplog.set_level(logging.DEBUG, logger="guide_agent.kiosk")
    public = "http://192.0.2.10:8080"
    r = rig(token=TOKEN, public_url=public)
    page = browser.new_page(viewport={"width": 1180, "height": 820})
    page.set_default_timeout(TASK_S * 1000)
    frames: list[str] = []  # what the page's websocket carried, for a failure's report
    t0 = time.time()

    def at() -> str:
        return f"{time.time() - t0:6.2f} s"

    page.on(
        "websocket",
        lambda ws: (
            frames.append(f"{at()} open {ws.url.split('?')[0]}"),
            ws.on("framereceived", lambda f: frames.append(f"{at()} in {str(f)[:140]}")),
            ws.on("framesent", lambda f: frames.append(f"{at()} out {str(f)[:140]}")),
            ws.on("close", lambda _: frames.append(f"{at()} closed")),
        ),
    )
    page.on("console", lambda m: frames.append(f"{at()} console {m.type}: {m.text[:140]}"))
    page.goto(r.page_url())
    page.get_by_role("textbox", name="Destination").fill("lockers")
    page.get_by_role("button", name="Ask").click()
    route_map = page.get_by_role("img", name="Route map")
    map_state = (
        "(() => { const i = document.getElementById('route-map');"
        " const b = i.getBoundingClientRect();"
        " return [i.getAttribute('src'), i.complete, i.naturalWidth, b.width, b.height,"
        " document.getElementById('route').hidden]; })()"
    )
    states: list[str] = []  # the map image's state each time it changed, while waiting
    deadline = time.monotonic() + TASK_S
    while not route_map.is_visible() and time.monotonic() < deadline:
        state = str(page.evaluate(map_state))
        if not states or states[-1] != state:
            states.append(state)
        for name in ("I see it", "Yes"):
            button = page.get_by_role("button", name=name, exact=True)
            if button.is_visible():
                button.click()
        time.sleep(0.1)
    page.screenshot(animations="disabled", path=str(tmp_path / "kiosk-route.png"))
    if not route_map.is_visible():  # say what the visitor saw, and what the robot did
        pytest.fail(
            "\n".join(
                [
                    f"no route map; the page says {page.get_by_role('log').inner_text()!r}",
                    "the map image (src, complete, natural width, box, section hidden): "
                    + str(page.evaluate(map_state)),
                    *(f"while waiting: {x}" for x in states),
                    *(f"websocket {x}" for x in frames),
                    *(
                        f"robot {u['act']}{' (with a route)' if u.get('route') else ''}: "
                        f"{u['text'][:100]}"
                        for u in r.system.recorder.on("dialogue/say")
                    ),
                    *(
                        f"status {s['phase']}: {s['detail']}"
                        for s in r.system.recorder.on("task/status")
                    ),
                    *(f"result {x}" for x in r.system.recorder.on("task/result")),
                    *(
                        f"log {rec.created - t0:6.2f} s {rec.name}: {rec.getMessage()[:160]}"
                        for rec in caplog.records
                        if rec.name.startswith("guide_agent.kiosk")
                    ),
                ]
            ),
            pytrace=False,
        )
    [said] = [u for u in r.system.recorder.on("dialogue/say") if u["act"] == "route"]
    assert said["route"] is not None
    expect(page.get_by_role("log")).to_contain_text(said["text"])  # said before it is shown
    href = page.get_by_role("link", name="On your phone").get_attribute("href")
    assert href is not None and href.startswith(f"/route/{said['request_id']}?key=")

    phone = httpx.get(r.url + href)  # no token, no cookie: the route's key alone
    assert phone.status_code == 200, phone.text
    steps = [re.sub(r"<[^>]+>", "", li) for li in re.findall(r"<li>(.*?)</li>", phone.text)]
    words = " ".join(said["text"].split())
    assert len(steps) == len(said["route"]["steps"]) and " ".join(steps) == words
    assert 'alt="Route map"' in phone.text
    svg = httpx.get(r.url + href.replace("?key=", "/map.svg?key="))
    assert svg.status_code == 200 and 'aria-label="Route map"' in svg.text
    assert svg.text.count('class="step"') == len(said["route"]["steps"])  # numbered as said
    # the key opens that route's pages, nothing else; a wrong key opens nothing
    assert httpx.get(r.url + "/api/state?key=" + href.split("key=")[1]).status_code == 401
    assert httpx.get(r.url + href[:-1] + ("0" if href[-1] != "0" else "1")).status_code == 401
    assert httpx.get(r.url + f"/route/{said['request_id']}").status_code == 401

    qr_src = page.get_by_role("img", name="QR code of the route for your phone").get_attribute(
        "src"
    )
    assert qr_src is not None
    png = httpx.get(r.url + qr_src)
    assert png.status_code == 200 and png.headers["content-type"] == "image/png"
    [code] = decode(Image.open(io.BytesIO(png.content)))
    assert code.data.decode() == public + href
    page.close()


@needs_browser
def test_a_route_heard_after_its_result_is_still_shown_to_the_visitor(
    shops: Shops, zenoh_net: ZenohNet, keys: Keys, browser: Any
) -> None:
    """Zenoh orders one key's samples, not two keys': a route said before the result can come
    after it (recovered from the publisher's cache a heartbeat later). A stand-in agent sends
    exactly that order; the visitor still reads the route and sees its map, under the outcome's
    line, and no question is left on screen."""
    from playwright.sync_api import expect

    from guide_agent.net.delivery import reliable_publisher
    from guide_msgs.keys import AGENT
    from guide_msgs.messages import GuidanceRequest, TaskResult, Utterance
    from svp.routes.models import Route, RouteStep

    words = "Walk straight ahead. Then turn left at the sign."
    agent = zenoh_net.session()
    says = reliable_publisher(agent, keys.dialogue_say)
    results = reliable_publisher(agent, keys.task_result)

    def serve(sample: Any) -> None:
        request = GuidanceRequest.model_validate_json(sample.payload.to_bytes())
        rid = request.request_id
        says.put(Utterance(request_id=rid, act="check_seen", text="Do you see it?").to_bytes())
        time.sleep(0.3)
        results.put(TaskResult(request_id=rid, outcome="succeeded").to_bytes())
        time.sleep(0.5)
        route = Route(
            path=[(0.0, 0.0), (3.0, 0.0), (3.0, 2.0)],
            steps=[
                RouteStep(action="straight", at=(0.0, 0.0), distance_m=3.0),
                RouteStep(action="left", at=(3.0, 0.0), landmark="sign", turn_deg=90.0),
            ],
        )
        says.put(Utterance(request_id=rid, act="route", text=words, route=route).to_bytes())

    handles = [
        agent.declare_subscriber(keys.dialogue_request, serve),
        agent.liveliness().declare_token(keys.alive(AGENT)),
    ]
    settings = KioskSettings(
        keys=keys,
        places=Places.from_scenario(shops.scenario),
        floor=FloorMap(shops.scenario, navgrid=shops.navgrid),
        reset_after_s=30.0,
    )
    server = KioskServer(create_app(session=zenoh_net.session(), settings=settings)).start()
    try:
        assert wait_until(lambda: bool(httpx.get(f"{server.url}/api/state").json()["ready"]))
        page = new_page(browser, server.url)
        page.get_by_role("textbox", name="Destination").fill("lockers")
        page.get_by_role("button", name="Ask").click()
        expect(page.get_by_role("status")).to_contain_text("the lockers")
        expect(page.get_by_role("img", name="Route map")).to_be_visible()
        log_lines = page.get_by_role("log").locator("p").all_inner_texts()
        assert log_lines[-2:] == ["Do you see it?", words]
        for name in ("I see it", "I don't see it"):
            expect(page.get_by_role("button", name=name, exact=True)).to_be_hidden()
        page.close()
    finally:
        server.stop()
        for handle in handles:
            handle.undeclare()
        says.undeclare()
        results.undeclare()
