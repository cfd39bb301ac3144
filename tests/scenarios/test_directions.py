"""Route directions computed from the building, checked by a follower that hears only the
steps (never the path) and walks them on the navigation grid, on the mall and the lab."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svp.navgrid import NavGrid
from svp.planner import Planner
from svp.routes.directions import Directions
from svp.routes.models import Route
from svp.routes.words import default_wording
from tests.scenarios.support import LAB_RESOLUTION_M, MALL_RESOLUTION_M

ARRIVED_M = 1.5


def _free(nav: NavGrid, xy: np.ndarray) -> bool:
    return bool(nav.walkable(np.asarray(xy))[0])


def follow(nav: NavGrid, start_xy: tuple[float, float], route: Route) -> np.ndarray:
    """Walk the steps as a visitor would: set off the way the first step says, walk each
    distance, turn by each step's angle to its side. When the way ahead is blocked, keep to
    the free floor by the smallest deviation (as one follows a corridor). Only the steps'
    actions, distances, angles and first heading are read; their ``at`` and the path are not."""
    p = np.asarray(start_xy, dtype=float)
    heading = 0.0
    step_m = nav.resolution_m / 4.0
    for s in route.steps:
        if s.action == "straight":
            assert s.heading_rad is not None
            heading = s.heading_rad
        elif s.action in ("left", "right"):
            assert s.turn_deg is not None
            heading += math.radians(s.turn_deg) * (1.0 if s.action == "left" else -1.0)
        else:
            continue
        walked, tries = 0.0, 0
        u = np.array([math.cos(heading), math.sin(heading)])
        while walked < float(s.distance_m or 0.0) - 1e-9 and tries < 2000:
            tries += 1
            for dev in (0, 10, -10, 20, -20, 35, -35, 50, -50, 70, -70):
                h = heading + math.radians(dev)
                nxt = p + step_m * np.array([math.cos(h), math.sin(h)])
                if _free(nav, nxt):
                    walked += float((nxt - p) @ u)  # progress the way the words say
                    p = nxt
                    break
            else:
                break  # stuck: the end position will tell
    return p


def _directions_everywhere(planner: Planner, res: float) -> list[tuple[str, Directions]]:
    base = planner.scenario.base
    start = (base.x + 0.8, base.y)
    out = []
    for dest in planner.scenario.spec.destinations:
        pointed = dest.routes[0].landmark
        out.append(
            (
                dest.name,
                planner.directions(dest.name, start_xy=start, pointed=pointed, resolution_m=res),
            )
        )
    return out


@pytest.mark.parametrize(("place", "res"), [("mall", MALL_RESOLUTION_M), ("lab", LAB_RESOLUTION_M)])
def test_a_follower_hearing_only_the_steps_reaches_every_destination(
    place: str, res: float, request: pytest.FixtureRequest
) -> None:
    planner: Planner = request.getfixturevalue(place)
    nav = planner.grids(res).navgrid
    base = planner.scenario.base
    start = (base.x + 0.8, base.y)
    for name, d in _directions_everywhere(planner, res):
        goal = np.array(d.route.path[-1])
        end = follow(nav, start, d.route)
        assert math.dist(end, goal) <= ARRIVED_M, (
            f"{name}: ended {math.dist(end, goal):.1f} m off: {d.text}"
        )


@pytest.mark.parametrize(("place", "res"), [("mall", MALL_RESOLUTION_M), ("lab", LAB_RESOLUTION_M)])
def test_paths_are_on_walkable_floor_and_turns_match_them(
    place: str, res: float, request: pytest.FixtureRequest
) -> None:
    planner: Planner = request.getfixturevalue(place)
    nav = planner.grids(res).navgrid
    for name, d in _directions_everywhere(planner, res):
        path = np.asarray(d.route.path)
        dest = planner.scenario.destination(name)
        # on free floor all the way, sampled every tenth of a cell between the points
        for a, b in zip(path[:-1], path[1:], strict=True):
            n = max(2, int(math.hypot(*(b - a)) / (res / 10)) + 1)
            for t in np.linspace(0, 1, n):
                assert _free(nav, a + t * (b - a)), f"{name}: {a + t * (b - a)} is not free"
        pointed = dest.routes[0]
        goal = pointed.exit or dest.position  # or where the visitor leaves the map for it
        assert math.dist(path[-1], goal) < res  # ends at the destination
        assert d.route.steps[0].action == "straight" and d.route.steps[-1].action == "arrive"
        # every left/right is the way the path bends at its corner there
        for s in d.route.steps:
            if s.action not in ("left", "right"):
                continue
            k = int(np.argmin(np.hypot(*(path - np.array(s.at)).T)))
            assert 0 < k < len(path) - 1 and math.dist(path[k], s.at) < 1e-6
            h1 = math.atan2(*(path[k] - path[k - 1])[::-1])
            h2 = math.atan2(*(path[k + 1] - path[k])[::-1])
            turn = math.degrees((h2 - h1 + math.pi) % (2 * math.pi) - math.pi)
            assert (turn > 0) == (s.action == "left"), f"{name}: {s.action}, path turns {turn:.0f}"
            assert s.turn_deg == pytest.approx(abs(turn), abs=0.1)
            assert s.turn_deg is not None and s.turn_deg > 0.5


def test_the_words_say_the_steps_and_their_duration(mall: Planner) -> None:
    d = mall.directions("l2", start_xy=(20.8, 6.0), pointed="corridor_left_sign", resolution_m=0.8)
    words = default_wording()
    assert d.text.startswith("Walk towards this corridor left sign")  # the pointed anchor
    assert d.complexity == len(d.route.steps) - 1
    assert d.duration_s == pytest.approx(len(d.text.split()) / words.speaking_rate_wps)
    arrive = d.route.steps[-1]
    assert arrive.side == "left"  # l2 is on the west side of the left corridor
    assert arrive.ordinal == 2 and "the second on your left" in d.text  # after l1
