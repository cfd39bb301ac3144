"""Directions on a Z-shaped corridor drawn by hand (svp/routes/directions.py): what is passed,
in what order the word limit shortens, and how the arrival is counted.

The floor: 2 m wide corridors, east from the start (1, 1) to x = 22, north to y = 22, east to
the Pharmacy's door at (41, 23). Every landmark is seen from everywhere, so only the rules
under test decide what is said; each expectation is read off the drawing.
"""

from __future__ import annotations

import numpy as np
import pytest

from svp.navgrid import NavGrid
from svp.routes import directions as mod
from svp.routes.directions import (
    Directions,
    RouteContext,
    compute_directions,
    second_landmark_candidates,
)
from svp.routes.graph import build_route_graph

RES_M = 0.5
ORIGIN_XY = (-1.75, -1.75)
START_XY = (1.0, 1.0)
GOAL_XY = (41.0, 21.0)
DOOR = np.array([41.0, 23.0, 1.0])


def _floor(rects: list[tuple[float, float, float, float]]) -> NavGrid:
    nx, ny = 92, 52
    xs = ORIGIN_XY[0] + RES_M * np.arange(nx)
    ys = ORIGIN_XY[1] + RES_M * np.arange(ny)
    x, y = np.meshgrid(xs, ys)
    free = np.zeros((ny, nx), dtype=bool)
    for x0, y0, x1, y1 in rects:
        free |= (x >= x0) & (x <= x1) & (y >= y0) & (y <= y1)
    return NavGrid(origin_xy=ORIGIN_XY, resolution_m=RES_M, free=free, floor_z=0.0)


NAV = _floor([(0.0, 0.0, 22.0, 2.0), (20.0, 0.0, 22.0, 22.0), (20.0, 20.0, 42.0, 22.0)])
GRAPH = build_route_graph(NAV)


def _directions(
    landmarks: dict[str, tuple[float, float]],
    *,
    places: tuple[tuple[float, float], ...] = ((41.0, 23.0),),
    destination_landmark: str | None = "door",
    start_xy: tuple[float, float] = START_XY,
) -> Directions:
    centres = {n: np.array([x, y, 1.5]) for n, (x, y) in landmarks.items()} | {"door": DOOR}
    ctx = RouteContext(
        navgrid=NAV,
        graph=GRAPH,
        centres=centres,
        names={n: f"the {n}" for n in centres},
        titled=set(landmarks),
        seen_from=lambda name, pts: np.ones(len(pts)),
        places=places,
        marks=frozenset({"door"}),
    )
    return compute_directions(
        ctx,
        start_xy=start_xy,
        goal_xy=GOAL_XY,
        pointed=None,
        destination="the Pharmacy",
        destination_landmark=destination_landmark,
    )


def _actions(d: Directions) -> list[str]:
    return [s.action for s in d.route.steps]


#: one beside the middle of each leg: the kiosk south of the first, the fountain east of the
#: second, the clock north of the third (each 2 to 2.5 m from the walk)
BESIDE_EACH_LEG = {"kiosk": (10.0, -0.5), "fountain": (23.5, 10.0), "clock": (31.0, 22.5)}


def test_passes_are_said_while_the_six_steps_last_each_on_its_hand() -> None:
    d = _directions(BESIDE_EACH_LEG)
    # set off, two turns, arrive: room for two passes of three, the first two on the way
    assert _actions(d) == ["straight", "pass", "left", "pass", "right", "arrive"], d.text
    passes = [s for s in d.route.steps if s.action == "pass"]
    assert [s.landmark for s in passes] == ["kiosk", "fountain"]
    # walking east the kiosk (south) is on the right; walking north the fountain (east) too
    assert [s.side for s in passes] == ["right", "right"]
    # each is said where the visitor walks abreast of it
    assert passes[0].at == pytest.approx((10.0, 1.35), abs=0.3)
    assert passes[1].at == pytest.approx((21.0, 10.0), abs=0.3)
    assert "You pass the kiosk on your right" in d.text and "clock" not in d.text


def test_too_many_words_drop_the_passes_before_any_turn() -> None:
    full = _directions(BESIDE_EACH_LEG)
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(mod, "MAX_WORDS", len(full.text.split()) - 1)
        short = _directions(BESIDE_EACH_LEG)
    assert _actions(short) == ["straight", "left", "right", "arrive"], short.text
    assert "Pharmacy is on your left" in short.text


def test_the_third_pass_is_said_when_the_first_two_are_not_there() -> None:
    d = _directions({"clock": BESIDE_EACH_LEG["clock"]})
    assert _actions(d) == ["straight", "left", "right", "pass", "arrive"], d.text
    assert d.route.steps[3].side == "left"  # walking east, the clock (north) is on the left


#: the first leg runs 19.3 m east from x = 1, the second 18.6 m north from y = 1.75
@pytest.mark.parametrize(
    ("where", "passed"),
    [
        ((3.0, -0.5), False),  # 10 % of the first leg
        ((6.8, -0.5), True),  # 30 %
        ((10.0, -0.5), True),  # half way
        ((16.0, -0.5), False),  # 78 %
        ((23.5, 5.5), False),  # 20 % of the second leg
        ((23.5, 7.3), True),  # 30 %
        ((23.5, 14.7), True),  # 70 %
        ((23.5, 16.5), False),  # 80 %, and too far from the next turn to tell it
    ],
)
def test_only_a_landmark_beside_the_middle_half_of_a_leg_is_passed(
    where: tuple[float, float], passed: bool
) -> None:
    d = _directions({"kiosk": where})
    said = [s.landmark for s in d.route.steps if s.action == "pass"]
    assert said == (["kiosk"] if passed else []), d.text


@pytest.mark.parametrize(
    ("other_xy", "ordinal"),
    [
        (None, 1),  # the only place on the left of the last corridor
        ((33.0, 23.0), 2),  # a door 2.5 m to the left before it: the second
        ((33.0, 24.5), 1),  # 4 m to the left, past the corridor's wall: not a door on the way
        ((33.0, 18.0), 1),  # on the right
    ],
)
def test_the_arrival_counts_the_places_on_its_hand_along_the_last_corridor(
    other_xy: tuple[float, float] | None, ordinal: int
) -> None:
    places = ((41.0, 23.0),) + ((other_xy,) if other_xy else ())
    d = _directions({}, places=places)
    arrive = d.route.steps[-1]
    assert (arrive.action, arrive.side, arrive.ordinal) == ("arrive", "left", ordinal), d.text
    assert ("the second on your left" in d.text) == (ordinal == 2), d.text


def test_a_destination_landmark_the_building_does_not_have_arrives_ahead() -> None:
    d = _directions({}, destination_landmark="sign_that_was_removed")
    arrive = d.route.steps[-1]
    assert arrive.action == "arrive" and arrive.side is None, d.text
    assert abs(arrive.at[0] - GOAL_XY[0]) <= RES_M and abs(arrive.at[1] - GOAL_XY[1]) <= RES_M


def test_a_visitor_already_at_the_door_is_told_where_it_is() -> None:
    """A walk of no length (the visitor stands on the goal's cell): set off, then arrive."""
    d = _directions({}, start_xy=(40.75, 20.75))
    assert _actions(d) == ["straight", "arrive"], d.text
    assert d.route.steps[0].distance_m == 0.0
    assert d.route.steps[-1].at == (40.75, 20.75)


def test_every_pair_of_bends_a_short_leg_apart_becomes_one_bend() -> None:
    """Two jogs of 1 m on an open floor: each pair of bends becomes one, at its leg's middle."""
    open_floor = NavGrid(
        origin_xy=(-2.0, -2.0), resolution_m=RES_M, free=np.ones((20, 80), bool), floor_z=0.0
    )
    zigzag = np.array([[0, 0], [10, 0], [10, 1], [20, 1], [20, 2], [30, 2]], dtype=float)
    merged = mod._merge_short_legs(open_floor, zigzag)
    np.testing.assert_allclose(merged, [[0, 0], [10, 0.5], [20, 1.5], [30, 2]])


@pytest.mark.parametrize(
    ("kiosk_y", "passed"),
    [(-0.5, True), (-1.5, True), (-3.0, False)],  # 1.9, 2.9 and 4.4 m beside the walk
)
def test_a_landmark_well_beside_the_way_is_not_passed(kiosk_y: float, passed: bool) -> None:
    d = _directions({"kiosk": (10.0, kiosk_y)})
    said = [s.landmark for s in d.route.steps if s.action == "pass"]
    assert said == (["kiosk"] if passed else []), d.text


@pytest.mark.parametrize(("first_leg_m", "passed"), [(10.0, False), (14.5, True)])
def test_only_a_long_leg_has_a_landmark_passed(first_leg_m: float, passed: bool) -> None:
    """The first corridor cut short (its turn north at x = start + first_leg_m): a landmark
    beside its middle is passed on a 14.5 m leg, not on a 10 m one (12 m: docs/directions.md)."""
    turn_x = 1.0 + first_leg_m
    nav = _floor([(0.0, 0.0, turn_x + 1.0, 2.0), (turn_x - 1.0, 0.0, turn_x + 1.0, 22.0)])
    ctx = RouteContext(
        navgrid=nav,
        graph=build_route_graph(nav),
        centres={"kiosk": np.array([1.0 + first_leg_m / 2, -0.5, 1.5])},
        names={"kiosk": "the kiosk"},
        titled={"kiosk"},
        seen_from=lambda name, pts: np.ones(len(pts)),
    )
    d = compute_directions(
        ctx,
        start_xy=START_XY,
        goal_xy=(turn_x, 21.0),
        pointed=None,
        destination="the lifts",
        destination_landmark=None,
    )
    assert _actions(d)[:2] == (["straight", "pass"] if passed else ["straight", "left"]), d.text


@pytest.mark.parametrize(
    ("door_xy", "side"),
    [
        ((41.0, 23.0), "left"),  # 84 degrees off the last heading
        ((43.75, 23.0), "left"),  # 37 degrees: still to one side
        ((46.0, 22.5), None),  # 17 degrees: straight ahead
    ],
)
def test_a_destination_almost_straight_on_is_ahead(
    door_xy: tuple[float, float], side: str | None, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(f"{__name__}.DOOR", np.array([*door_xy, 1.0]))
    d = _directions({}, places=(door_xy,))
    assert d.route.steps[-1].side == side, d.text
    assert ("straight ahead" in d.text.split(".")[-2]) == (side is None), d.text


def test_the_words_never_pass_sixty() -> None:
    """A destination whose name is long enough to make the full words exactly 61: the passes
    go, and the words fit (what a visitor remembers: docs/directions.md)."""
    short = _directions(BESIDE_EACH_LEG)
    extra = 61 - len(short.text.split())
    assert extra > 0
    title = "the " + " ".join(["Paediatric"] * extra) + " Pharmacy"
    centres = {n: np.array([x, y, 1.5]) for n, (x, y) in BESIDE_EACH_LEG.items()}
    ctx = RouteContext(
        navgrid=NAV,
        graph=GRAPH,
        centres=centres | {"door": DOOR},
        names={n: f"the {n}" for n in [*centres, "door"]},
        titled=set(centres),
        seen_from=lambda name, pts: np.ones(len(pts)),
        places=((41.0, 23.0),),
        marks=frozenset({"door"}),
    )
    d = compute_directions(
        ctx,
        start_xy=START_XY,
        goal_xy=GOAL_XY,
        pointed=None,
        destination=title,
        destination_landmark="door",
    )
    assert len(d.text.split()) <= 60, d.text
    assert _actions(d) == ["straight", "left", "right", "arrive"], d.text


def test_bends_a_leg_of_two_metres_or_more_apart_stay_two_bends() -> None:
    open_floor = NavGrid(
        origin_xy=(-2.0, -2.0), resolution_m=RES_M, free=np.ones((20, 80), bool), floor_z=0.0
    )
    jog = np.array([[0, 0], [10, 0], [10, 2.5], [20, 2.5]], dtype=float)
    np.testing.assert_allclose(mod._merge_short_legs(open_floor, jog), jog)


def test_a_sight_line_past_one_blocked_cell_is_blocked() -> None:
    free = np.ones((10, 40), dtype=bool)
    free[4, 6] = False  # one pillar cell, 3 m along a 10 m line
    nav = NavGrid(origin_xy=(0.0, 0.0), resolution_m=RES_M, free=free, floor_z=0.0)
    assert not mod.line_of_sight(nav, np.array([0.0, 2.0]), np.array([10.0, 2.0]))
    assert mod.line_of_sight(nav, np.array([0.0, 3.0]), np.array([10.0, 3.0]))


def _turning_at(at: tuple[float, float], anchor: str | None) -> Directions:
    from svp.routes.models import Route, RouteStep

    steps = [
        RouteStep(action="straight", at=(0.0, 0.0), distance_m=10.0, landmark="sign"),
        RouteStep(action="pass", at=(5.0, 0.0), landmark="kiosk", side="left"),
        RouteStep(action="left", at=at, distance_m=5.0, landmark=anchor),
        RouteStep(action="arrive", at=(10.0, 5.0), landmark="door"),
    ]
    route = Route(path=[(0.0, 0.0), at, (10.0, 5.0)], steps=steps)
    return Directions(route=route, text="", duration_s=0.0, complexity=3)


def test_a_second_landmark_is_one_near_the_first_turn_not_said_elsewhere() -> None:
    landmarks = {
        n: np.array([x, y, 1.5])
        for n, (x, y) in {
            "sign": (10.5, 0.5),  # pointed at first
            "kiosk": (10.0, 1.0),  # passed on the way
            "door": (10.0, 2.0),  # where the visitor arrives
            "plant": (11.0, 0.0),  # 1 m from the turn, but no name to say
            "clock": (12.0, 0.0),  # 2 m
            "lamp": (10.0, 3.0),  # 3 m, the turn's own anchor: first
            "bench": (13.9, 0.0),  # 3.9 m
            "poster": (14.5, 0.0),  # 4.5 m: too far
        }.items()
    }
    names = {n: f"the {n}" for n in landmarks if n != "plant"}
    turn, candidates = second_landmark_candidates(
        _turning_at((10.0, 0.0), "lamp"), landmarks, pointed="sign", names=names
    )
    assert (turn, candidates) == (2, ["lamp", "clock", "bench"])
    no_turn = _turning_at((10.0, 0.0), None)
    steps = [s for s in no_turn.route.steps if s.action != "left"]
    flat = Directions(
        route=no_turn.route.model_copy(update={"steps": steps}), text="", duration_s=0, complexity=2
    )
    assert second_landmark_candidates(flat, landmarks, pointed="sign", names=names) == (-1, [])
