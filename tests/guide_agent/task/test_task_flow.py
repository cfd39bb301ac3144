"""The whole guiding task as a visitor lives it: agent, simulated world and scripted dialogue
in this process, each on its own Zenoh session on loopback, at time scale 20.

Assertions are about what a person would notice: what the robot says and in which order,
where the robot and the visitor stand when it points, where the robot ends, the outcome.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import pytest

from guide_agent.sim.config import WorldConfig, load_navgrid
from guide_agent.task.config import AgentConfig
from svp.models import PlannerParams
from svp.planner import Planner
from svp.scenario import Scenario, load_scenario
from tests.guide_agent.conftest import (
    TEST_RESOLUTION_M,
    TEST_TIME_SCALE,
    Hall,
    Record,
    TaskSystem,
)

#: Robot this close to a point stands there (the agent's own base tolerance is 0.3 m).
AT_M = 0.35
#: Visitor this close to its placement has arrived (the agent's arrival tolerance).
ARRIVED_M = 0.6


@pytest.fixture(scope="module")
def hall_planner(hall: Hall) -> Planner:
    return Planner(hall.scenario, workers=1)


def agent_config(**overrides: Any) -> AgentConfig:
    return AgentConfig(
        time_scale=TEST_TIME_SCALE,
        params=PlannerParams(resolution_m=TEST_RESOLUTION_M),
        **overrides,
    )


def world_config(**overrides: Any) -> WorldConfig:
    return WorldConfig(time_scale=TEST_TIME_SCALE, resolution_m=TEST_RESOLUTION_M, **overrides)


@pytest.fixture
def in_hall(
    task_system: Callable[..., TaskSystem], hall: Hall, hall_planner: Planner
) -> Callable[..., TaskSystem]:
    def make(*, world: WorldConfig | None = None, agent: AgentConfig | None = None) -> TaskSystem:
        return task_system(
            scenario=hall.scenario,
            navgrid=hall.navgrid,
            planner=hall_planner,
            world=world or world_config(),
            agent=agent or agent_config(),
        )

    return make


# --- reading what happened ------------------------------------------------------------------


def said(system: TaskSystem, request_id: str | None = None) -> list[dict[str, Any]]:
    return [u for u in system.recorder.on("dialogue/say") if request_id in (None, u["request_id"])]


def acts(system: TaskSystem, request_id: str | None = None) -> list[str]:
    return [u["act"] for u in said(system, request_id)]


def first_index(records: list[Record], key: str) -> int:
    return next(i for i, r in enumerate(records) if r.key == key)


def last_before(records: list[Record], index: int, key: str) -> dict[str, Any]:
    return next(r.data for r in reversed(records[:index]) if r.key == key)


def dist(a: dict[str, Any] | Any, b: dict[str, Any] | Any) -> float:
    ax, ay = (a["x"], a["y"]) if isinstance(a, dict) else (a.x, a.y)
    bx, by = (b["x"], b["y"]) if isinstance(b, dict) else (b.x, b.y)
    return math.hypot(ax - bx, ay - by)


def positions_when_pointing(system: TaskSystem, visitor_id: str = "visitor") -> tuple[Any, Any]:
    """The robot's and the visitor's last reported positions when the first point began."""
    records = list(system.recorder.records)
    i = first_index(records, "gesture/point")
    return (
        last_before(records, i, "nav/state"),
        last_before(records, i, f"perception/human/{visitor_id}"),
    )


def robot_at_end(system: TaskSystem) -> dict[str, Any]:
    return system.recorder.on("nav/state")[-1]


def assert_back_at_base(system: TaskSystem) -> None:
    base = system.scenario.base
    end = robot_at_end(system)
    assert dist(end, base) < AT_M, f"robot ended at ({end['x']:.2f}, {end['y']:.2f})"


# --- the scenarios ----------------------------------------------------------------------------


def test_landmark_seen_from_the_desk_no_guiding(in_hall: Callable[..., TaskSystem]) -> None:
    system = in_hall()
    [result] = system.ask(["cafe"])
    assert result.outcome == "succeeded", result.reason
    assert result.landmark == "west_sign"
    spoken = acts(system, result.request_id)
    assert spoken[0] == "acknowledge"
    assert "ask_to_follow" not in spoken
    assert spoken.index("point") < spoken.index("check_seen") < spoken.index("route")
    assert spoken[-1] == "farewell"
    route = next(u for u in said(system) if u["act"] == "route")
    assert route["text"] == system.scenario.route_text("cafe", "west_sign")
    # eq. (1) decides (the start is not kept by default): the robot may take a step to stand
    # side by side, the visitor is never asked to move
    [plan] = [p for p in system.recorder.on("task/plan") if p["request_id"] == result.request_id]
    assert not plan["result"]["guiding"]
    robot, visitor = positions_when_pointing(system)
    assert dist(robot, plan["result"]["guide"]) < AT_M
    assert dist(visitor, {"x": 0.75, "y": 0.0}) < 1e-6  # never asked to move
    assert_back_at_base(system)


def test_guiding_round_the_partition(in_hall: Callable[..., TaskSystem]) -> None:
    system = in_hall()
    [result] = system.ask(["exit"])
    assert result.outcome == "succeeded", result.reason
    assert result.landmark == "east_sign"
    spoken = acts(system, result.request_id)
    assert spoken.index("acknowledge") < spoken.index("ask_to_follow") < spoken.index("point")
    ask = next(u for u in said(system) if u["act"] == "ask_to_follow")
    assert ask["target"] is not None
    assert result.guide is not None and result.visitor is not None
    assert dist(ask["target"], result.visitor) < 1e-6
    robot, visitor = positions_when_pointing(system)
    assert dist(robot, result.guide) < AT_M, "robot at its placement when pointing"
    assert dist(visitor, result.visitor) < ARRIVED_M, "visitor at its placement when pointing"
    assert dist(visitor, {"x": 0.75, "y": 0.0}) > 1.0, "the visitor did come along"
    assert_back_at_base(system)
    # what was decided is on task/plan: the request asked and the plan that was followed
    [plan] = [p for p in system.recorder.on("task/plan") if p["request_id"] == result.request_id]
    assert plan["result"]["landmark"] == "east_sign" and plan["result"]["guiding"] is True
    assert dist(plan["result"]["visitor"], result.visitor) < 1e-6
    assert dist(plan["request"]["visitor"], {"x": 0.75, "y": 0.0}) < 0.3, "planned from the start"


def test_not_seen_then_seen_after_pointing_again(in_hall: Callable[..., TaskSystem]) -> None:
    system = in_hall()
    [result] = system.ask(["cafe"], ["not_seen", "seen"])
    assert result.outcome == "succeeded", result.reason
    assert result.landmark == "west_sign"
    points = [u for u in said(system, result.request_id) if u["act"] == "point"]
    assert [u["landmark"] for u in points] == ["west_sign", "west_sign"]
    assert acts(system, result.request_id).count("check_seen") == 2
    gestures = system.recorder.on("gesture/point")
    assert [g["landmark"] for g in gestures] == ["west_sign", "west_sign"]


def test_fallback_to_the_next_landmark(in_hall: Callable[..., TaskSystem]) -> None:
    system = in_hall()
    [result] = system.ask(["cafe"], ["not_seen", "not_seen", "seen"])
    assert result.outcome == "succeeded", result.reason
    assert result.landmark == "north_sign"
    pointed = [u["landmark"] for u in said(system, result.request_id) if u["act"] == "point"]
    assert pointed[:2] == ["west_sign", "west_sign"] and pointed[-1] == "north_sign"
    route = [u for u in said(system, result.request_id) if u["act"] == "route"]
    assert [u["text"] for u in route] == [system.scenario.route_text("cafe", "north_sign")]
    assert_back_at_base(system)


def test_unknown_destination_is_rejected_with_a_reason(
    in_hall: Callable[..., TaskSystem],
) -> None:
    system = in_hall()
    [result] = system.ask(["atlantis"])
    assert result.outcome == "rejected"
    assert result.reason is not None and "atlantis" in result.reason
    assert acts(system, result.request_id) == ["apologize"]
    assert not system.recorder.on("nav/goal")
    assert not system.recorder.on("gesture/point")


def test_visitor_stops_following_replan_then_fail_back_at_base(
    in_hall: Callable[..., TaskSystem],
) -> None:
    # 0.05 s of walking (4 cm): never enough to reach a placement the plan guides to (>= 0.5 m
    # away, arrival within 0.6 m), whatever the timing of the ticks
    system = in_hall(world=world_config(follow="stop-after:0.05"))
    [result] = system.ask(["exit"], timeout_s=60.0)
    assert result.outcome == "failed"
    assert result.reason
    spoken = acts(system, result.request_id)
    assert spoken.count("ask_to_follow") >= 2, f"re-planned and asked again: {spoken}"
    assert "point" not in spoken
    # a failed task apologizes last; it never says farewell (that is for a task done)
    assert spoken[-1] == "apologize" and "farewell" not in spoken
    assert system.world.snapshot()["visitor_mode"] == "stopped"
    assert_back_at_base(system)


def test_two_requests_in_a_row(in_hall: Callable[..., TaskSystem]) -> None:
    system = in_hall()
    results = system.ask(["exit", "cafe"], timeout_s=60.0)
    assert [r.outcome for r in results] == ["succeeded", "succeeded"], [r.reason for r in results]
    assert [r.landmark for r in results] == ["east_sign", "west_sign"]
    assert len({r.request_id for r in results}) == 2
    second = acts(system, results[1].request_id)
    assert "ask_to_follow" not in second, "the next visitor stood at the desk"
    task_results = system.recorder.on("task/result")
    assert [r["request_id"] for r in task_results] == [r.request_id for r in results]
    assert_back_at_base(system)


def test_child_and_adult_get_different_placements_in_the_hall(
    in_hall: Callable[..., TaskSystem],
) -> None:
    placements = {}
    for preset in ("adult", "child"):
        system = in_hall(world=world_config(visitor_preset=preset))
        [result] = system.ask(["library"])
        assert result.outcome == "succeeded", (preset, result.reason)
        robot, visitor = positions_when_pointing(system)
        placements[preset] = (result.visitor, visitor)
        system.stop()
    (adult_plan, adult_at), (child_plan, child_at) = placements["adult"], placements["child"]
    assert dist(adult_plan, child_plan) > 0.5
    assert dist(adult_at, {"x": 0.75, "y": 0.0}) < 1e-6, "the adult sees it from the desk"
    assert dist(child_at, child_plan) < ARRIVED_M, "the child was guided to its own place"


@pytest.fixture(scope="module")
def lab() -> tuple[Scenario, Planner]:
    scenario = load_scenario("lab")
    return scenario, Planner(scenario, workers=1)


def test_child_and_adult_get_different_placements_in_the_lab(
    task_system: Callable[..., TaskSystem], lab: tuple[Scenario, Planner]
) -> None:
    scenario, planner = lab
    navgrid = load_navgrid(scenario, resolution_m=TEST_RESOLUTION_M)
    seen = {}
    for preset in ("adult", "child"):
        system = task_system(
            scenario=scenario,
            navgrid=navgrid,
            planner=planner,
            world=world_config(visitor_preset=preset),
            agent=agent_config(),
        )
        [result] = system.ask(["bedroom"], timeout_s=60.0)
        assert result.outcome == "succeeded", (preset, result.reason)
        robot, visitor = positions_when_pointing(system)
        assert dist(robot, result.guide) < AT_M
        assert dist(visitor, result.visitor) < ARRIVED_M
        seen[preset] = (result.guide, result.visitor)
        assert_back_at_base(system)
        system.stop()
    assert (
        dist(seen["adult"][0], seen["child"][0]) > 0.5
        or dist(seen["adult"][1], seen["child"][1]) > 0.5
    ), seen


def test_a_destination_with_no_text_gets_directions_from_the_building(
    in_hall: Callable[..., TaskSystem],
) -> None:
    """``lockers`` has a route with no text, duration or step count: the robot computes the
    directions from where the visitor stands, says them, and sends their path and steps on
    the route utterance; a listener that hears only the words gets there."""
    import numpy as np

    from svp.routes.models import Route
    from svp.routes.names import spoken_names
    from svp.routes.words import default_wording
    from tests.scenarios.listener import Listener

    system = in_hall()
    [result] = system.ask(["lockers"])
    assert result.outcome == "succeeded", result.reason
    [route_said] = [u for u in said(system, result.request_id) if u["act"] == "route"]
    assert route_said["text"] and "the lockers" in route_said["text"].lower()
    route = Route.model_validate(route_said["route"])
    assert route.steps[0].action == "straight" and route.steps[-1].action == "arrive"
    goal = system.scenario.destination("lockers").position
    assert (
        dist({"x": route.path[-1][0], "y": route.path[-1][1]}, {"x": goal[0], "y": goal[1]}) < 0.6
    )
    scenario = system.scenario
    seen = {
        said.lower(): np.asarray(scenario.landmark(name).center[:2])
        for name, said in spoken_names(scenario.spec.landmarks).items()
    }
    seen.update({d.spoken.lower(): np.asarray(d.position) for d in scenario.spec.destinations})
    listener = Listener(nav=system.navgrid, wording=default_wording(), seen=seen)
    end = listener.hear(route_said["text"], route.path[0], route.steps[0].heading_rad or 0.0)
    assert dist({"x": end[0], "y": end[1]}, {"x": goal[0], "y": goal[1]}) <= 1.5
    # the directions start where the visitor stood when they were given
    _, visitor = positions_when_pointing(system)
    assert dist({"x": route.path[0][0], "y": route.path[0][1]}, visitor) < 0.6


def test_a_visitor_who_never_sees_is_walked_to_the_destination(
    in_hall: Callable[..., TaskSystem],
) -> None:
    """Not seen twice at the west sign, not seen at the north sign, no other landmark left:
    the robot offers to walk the visitor to the cafe, both walk there (the world moves them),
    the robot says they are there, then goes home: succeeded, not failed."""
    system = in_hall()
    [result] = system.ask(["cafe"], ["not_seen", "not_seen", "not_seen"])
    assert result.outcome == "succeeded", result.reason
    spoken = acts(system, result.request_id)
    assert spoken.count("check_seen") == 3
    walk = [u for u in said(system, result.request_id) if u["act"] == "ask_to_follow"][-1]
    cafe = system.scenario.destination("cafe").position
    assert dist(walk["target"], {"x": cafe[0], "y": cafe[1]}) < 1e-6
    assert spoken.index("ask_to_follow") > max(i for i, a in enumerate(spoken) if a == "check_seen")
    assert "arrive" in spoken and spoken.index("arrive") < spoken.index("farewell")
    # when the robot says "here we are", the visitor is at the cafe, as perception saw them
    records = list(system.recorder.records)
    i = next(
        k for k, r in enumerate(records) if r.key == "dialogue/say" and r.data["act"] == "arrive"
    )
    visitor = last_before(records, i, "perception/human/visitor")
    assert dist(visitor, {"x": cafe[0], "y": cafe[1]}) <= 0.6
    assert_back_at_base(system)


def test_walking_there_is_bounded_by_the_config(in_hall: Callable[..., TaskSystem]) -> None:
    """With accompany_max_m 0 the robot never walks anyone anywhere: the same visitor gets
    the apology and a failed result naming why pointing failed."""
    system = in_hall(agent=agent_config(accompany_max_m=0.0))
    [result] = system.ask(["cafe"], ["not_seen", "not_seen", "not_seen"])
    assert result.outcome == "failed"
    assert result.reason is not None and "no other landmark" in result.reason
    assert "arrive" not in acts(system, result.request_id)


def test_a_second_landmark_along_the_way_is_pointed_at_and_named(
    in_hall: Callable[..., TaskSystem],
) -> None:
    """The robot may not leave its desk (range 0.5 m): from there the computed directions to
    the lockers turn round the partition, under the partition sign both see. The robot points
    at the north sign, then at the partition sign (a second point act and gesture), and the
    words anchor a turn on "that partition sign" (paper Fig. 2d)."""
    from svp.models import GuideModel

    system = in_hall(agent=agent_config(guide_model=GuideModel(max_range_m=0.5)))
    [result] = system.ask(["lockers"])
    assert result.outcome == "succeeded", result.reason
    points = [u for u in said(system, result.request_id) if u["act"] == "point"]
    assert [u["landmark"] for u in points] == ["north_sign", "partition_sign"]
    gestures = [g["landmark"] for g in system.recorder.on("gesture/point")]
    assert gestures[-1] == "partition_sign" and "north_sign" in gestures
    [route] = [u for u in said(system, result.request_id) if u["act"] == "route"]
    assert "at that partition sign" in route["text"]
    assert any(s["landmark"] == "partition_sign" for s in route["route"]["steps"])
