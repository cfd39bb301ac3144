"""Benchmark of the visitor kiosk: from a click on "Ask" to the robot's first words on the
page, in a real browser, on loopback.

Agent, simulated world and kiosk run in this process (each on its own Zenoh session), the
page in Debian's chromium (headless, driven by playwright). The page itself times each ask:
``performance.now()`` at the click (a capturing listener on the Ask button) and when the
first robot line is added to the log (a MutationObserver), so the figure is what a visitor
sees: websocket, kiosk, Zenoh, the agent's tick, and back. Each task is then answered ("Yes",
"I see it") and run to its outcome before the next ask. Prints the median, p95 and max over
``--asks`` asks (target: median <= 100 ms). Not a test: figures only.

    python3 tools/bench_kiosk.py --scenario mall --asks 20
    python3 tools/bench_kiosk.py --scenario mall --asks 1 --screenshots docs/img   # README
"""

from __future__ import annotations

import argparse
import logging
import statistics
import sys
import time
from collections import Counter
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import httpx  # noqa: E402
from PIL import Image  # noqa: E402

from guide_agent.kiosk.app import KioskSettings, create_app  # noqa: E402
from guide_agent.kiosk.floorplan import FloorMap  # noqa: E402
from guide_agent.kiosk.server import KioskServer  # noqa: E402
from guide_agent.kiosk.suggest import Places  # noqa: E402
from guide_agent.net.transport import ZenohOptions, free_port, open_session  # noqa: E402
from guide_agent.sim.config import WorldConfig, load_navgrid  # noqa: E402
from guide_agent.sim.node import World  # noqa: E402
from guide_agent.task.agent import GuideAgent  # noqa: E402
from guide_agent.task.config import AgentConfig  # noqa: E402
from guide_msgs.keys import Keys  # noqa: E402
from svp.planner import Planner  # noqa: E402
from svp.scenario import load_scenario  # noqa: E402

log = logging.getLogger("bench_kiosk")

#: Installed in the page: times the click on Ask and the first robot line after it.
TIMER_JS = """
() => {
  window.__asks = [];
  document.getElementById("ask").addEventListener("click", () => {
    window.__asks.push({t0: performance.now(), t1: null});
  }, true);
  new MutationObserver((records) => {
    const last = window.__asks[window.__asks.length - 1];
    if (!last || last.t1 !== null) return;
    for (const r of records) for (const n of r.addedNodes) {
      if (n.classList && n.classList.contains("say")) { last.t1 = performance.now(); return; }
    }
  }).observe(document.getElementById("log"), {childList: true});
}
"""


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))]


def _run_task(page: Any, *, timeout_s: float) -> str:
    """Answer the robot (Yes, I see it) until the outcome shows; the outcome's class."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        outcome = page.locator("#outcome")
        if outcome.inner_text().strip():
            return str(outcome.get_attribute("class")).replace("outcome", "").strip()
        for group, name in (("#answers-follow", "Yes"), ("#answers-seen", "I see it")):
            if page.locator(group).is_visible():
                page.get_by_role("button", name=name, exact=True).click()
        time.sleep(0.03)
    return "timeout"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="mall")
    parser.add_argument("--words", default="books", help="what the visitor types (default books)")
    parser.add_argument("--asks", type=int, default=20, help="asks to time (default 20)")
    parser.add_argument(
        "--time-scale",
        type=float,
        default=None,
        help="simulated time runs K times faster (default 50; 2 with --screenshots, so the "
        "question waits for its picture)",
    )
    parser.add_argument("--chromium", default="/usr/bin/chromium")
    parser.add_argument("--task-timeout-s", type=float, default=60.0)
    parser.add_argument(
        "--screenshots",
        type=Path,
        default=None,
        metavar="DIR",
        help="write kiosk.png and operator.png of the first task into DIR",
    )
    args = parser.parse_args(argv)
    if args.time_scale is None:
        args.time_scale = 2.0 if args.screenshots is not None else 50.0
    logging.basicConfig(level=logging.WARNING, format="%(levelname).1s %(name)s: %(message)s")
    from playwright.sync_api import sync_playwright

    scenario = load_scenario(args.scenario)
    planner = Planner(scenario)
    print(f"scenario {scenario.name}: loading grids...", flush=True)
    planner.grids()
    navgrid = load_navgrid(scenario, resolution_m=None)
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    hub = open_session(ZenohOptions(listen=(endpoint,)))
    peers = [
        open_session(ZenohOptions(listen=("tcp/127.0.0.1:0",), connect=(endpoint,)))
        for _ in range(2)
    ]
    keys = Keys("bench")
    world = World(
        scenario=scenario,
        session=peers[0],
        keys=keys,
        navgrid=navgrid,
        config=WorldConfig(time_scale=args.time_scale),
    )
    agent = GuideAgent(
        scenario=scenario,
        session=hub,
        keys=keys,
        planner=planner,
        config=AgentConfig(time_scale=args.time_scale),
    )
    settings = KioskSettings(
        keys=keys,
        places=Places.from_scenario(scenario),
        floor=FloorMap(scenario, navgrid=navgrid),
        reset_after_s=0.3,
    )
    server = KioskServer(create_app(session=peers[1], settings=settings))
    latencies_ms: list[float] = []
    outcomes: Counter[str] = Counter()
    world.start()
    agent.start()
    server.start()
    try:
        deadline = time.monotonic() + 20.0
        while not httpx.get(f"{server.url}/api/state").json()["ready"]:
            if time.monotonic() > deadline:
                print("the kiosk never saw the agent", file=sys.stderr)
                return 1
            time.sleep(0.05)
        with sync_playwright() as p:
            browser = p.chromium.launch(headless=True, executable_path=args.chromium)
            page = browser.new_page(viewport={"width": 1180, "height": 820})
            operator = None
            if args.screenshots is not None:
                operator = browser.new_page(viewport={"width": 1400, "height": 900})
                operator.goto(f"{server.url}/operator")
            page.goto(f"{server.url}/")
            page.evaluate(TIMER_JS)
            box = page.get_by_role("textbox", name="Destination")
            for i in range(args.asks):
                page.wait_for_function("document.getElementById('outcome').textContent === ''")
                box.fill(args.words)
                page.get_by_role("button", name="Ask", exact=True).click()
                page.wait_for_function(
                    "window.__asks.length > 0 && window.__asks[window.__asks.length-1].t1 !== null",
                    timeout=10_000,
                )
                t = page.evaluate("window.__asks[window.__asks.length-1]")
                latencies_ms.append(float(t["t1"]) - float(t["t0"]))
                if i == 0 and args.screenshots is not None and operator is not None:
                    _screenshots(page, operator, args.screenshots)
                outcomes[_run_task(page, timeout_s=args.task_timeout_s)] += 1
            browser.close()
    finally:
        server.stop()
        agent.stop()
        world.stop()
        for s in [*peers, hub]:
            s.close()
    n = len(latencies_ms)
    print(
        f"ask -> first words on the page ({scenario.name}, '{args.words}', n={n}, "
        f"time x{args.time_scale:g}): median {statistics.median(latencies_ms):.1f} ms, "
        f"p95 {_percentile(latencies_ms, 0.95):.1f} ms, max {max(latencies_ms):.1f} ms, "
        f"min {min(latencies_ms):.1f} ms"
    )
    print("outcomes: " + ", ".join(f"{k} {v}" for k, v in sorted(outcomes.items())))
    return 0


def _screenshots(page: Any, operator: Any, out_dir: Path) -> None:
    """The kiosk while the robot asks its question, and the operator page at that moment."""
    out_dir.mkdir(parents=True, exist_ok=True)
    page.wait_for_selector("#answers-seen:not([hidden]), #answers-follow:not([hidden])")
    operator.wait_for_selector("#map .triangle", state="attached")
    operator.wait_for_timeout(400)
    for shot, name in ((page, "kiosk.png"), (operator, "operator.png")):
        path = out_dir / name
        shot.screenshot(path=str(path), animations="disabled")
        # a palette of 256 colours: a third of the bytes, the same picture (for the README)
        with Image.open(path) as im:
            im.convert("RGB").quantize(colors=256).save(path, optimize=True)
    print(f"screenshots: {out_dir / 'kiosk.png'}, {out_dir / 'operator.png'}", flush=True)


if __name__ == "__main__":
    sys.exit(main())
