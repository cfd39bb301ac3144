"""The searches on hand-made grids: exhaustive = a slow scalar reference; propagation <= it."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from svp.models import GuideModel, PlannerParams, VisitorModel
from svp.search import Problem, evaluate, exhaustive, propagation
from tests.svp.planner_scenes import make_problem


def _scalar_reference(p: Problem) -> tuple[float, tuple[int, int, int, int] | None]:
    """min over (guide cell, visitor cell, landmark) of eq. (1), one tuple at a time.

    Written from the paper, independently of svp.search/svp.cost, with the side-by-side
    window on the angle at the visitor. Bodies are not part of the grid's evaluation: the ray
    re-measurement tests them on meshes (tests/svp/test_planner.py).
    """
    res = p.resolution_m
    ny, nx = p.shape
    gm, vm, pr = p.guide_model, p.visitor_model, p.params
    kv, kg = pr.k_visitor * (0.5 + vm.urgency), pr.k_guide
    best, arg = math.inf, None

    def angle(a: np.ndarray, b: np.ndarray) -> float:
        c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
        return math.acos(max(-1.0, min(1.0, c)))

    for giy in range(ny):
        for gix in range(nx):
            dg = p.d_guide_m[giy, gix]
            db = p.d_base_m[giy, gix]
            if not p.free[giy, gix] or not (db < gm.max_range_m or db == 0):
                continue
            # the visitor at D_I in each of K directions, read from the cell it stands in
            for k in range(pr.visitor_directions):
                theta = 2.0 * math.pi * k / pr.visitor_directions
                vx = gix * res + pr.interaction_distance_m * math.cos(theta)
                vy = giy * res + pr.interaction_distance_m * math.sin(theta)
                viy, vix = round(vy / res), round(vx / res)
                if not (0 <= viy < ny and 0 <= vix < nx) or not p.free[viy, vix]:
                    continue
                dv = p.d_visitor_m[viy, vix]
                if not math.isfinite(dv):
                    continue
                ge = np.array([gix * res, giy * res, gm.eye_height_m])
                ve = np.array([vx, vy, vm.eye_height_m])
                for e, lm in enumerate(p.entry_landmark):
                    c = p.landmark_center[lm]
                    if p.guide_score[lm, giy, gix] < pr.v_min_guide:
                        continue
                    if p.visitor_score[lm, viy, vix] < pr.v_min_visitor / vm.acuity:
                        continue
                    elev = math.atan2(c[2] - ge[2], math.hypot(*(c[:2] - ge[:2])))
                    if elev > gm.max_pointing_elevation_rad:
                        continue
                    t_guide = max(dg / gm.speed_mps, dv / vm.speed_mps)
                    t_ret = db / gm.speed_mps
                    if t_guide + t_ret + p.entry_duration_s[e] >= pr.t_max_s:
                        continue
                    a1 = angle(ge - c, ve - c)
                    a2 = angle(ge - ve, c - ve)
                    a3 = angle(ve - ge, c - ge)
                    window = abs(a2 - pr.side_by_side_angle_rad)
                    if pr.side_by_side and window > pr.side_by_side_tolerance_rad:
                        continue
                    dd = p.d_destination_m[p.entry_destination[e], viy, vix]
                    deficit = max(0.0, pr.v_desired - p.visitor_score[lm, viy, vix] * vm.acuity)
                    penalty = pr.guiding_penalty_s if dv >= pr.guiding_threshold_m else 0.0
                    t_indic = p.entry_duration_s[e] + pr.k_complexity_s * p.entry_complexity[e]
                    base = (
                        (t_guide + t_indic) * (kv + kg)
                        + dd / vm.speed_mps * kv
                        + t_ret * kg
                        + pr.k_visibility * deficit
                        + penalty
                        + 1.0
                    )
                    cost = base * (a1 * pr.k_a1 + a2 * pr.k_a2 + a3 * pr.k_a3)
                    if cost < best:
                        best, arg = cost, (giy, gix, viy * nx + vix, e)
    return best, arg


def in_range_states(p: Problem, *, max_range_m: float) -> int:
    """States counted from the problem alone: guide cells whose path from the base is shorter
    than ``max_range_m``, times the directions (``visitor_directions`` at D_I) whose spot falls
    in a free cell (visitor reachable: these tests use one connected room)."""
    res, d_i = p.resolution_m, p.params.interaction_distance_m
    k_dirs = p.params.visitor_directions
    spots = [
        (
            round(d_i * math.sin(2 * math.pi * k / k_dirs) / res),
            round(d_i * math.cos(2 * math.pi * k / k_dirs) / res),
        )
        for k in range(k_dirs)
    ]
    ny, nx = p.shape
    return sum(
        1
        for iy in range(ny)
        for ix in range(nx)
        if p.free[iy, ix] and p.d_base_m[iy, ix] < max_range_m
        for dy, dx in spots
        if 0 <= iy + dy < ny and 0 <= ix + dx < nx and p.free[iy + dy, ix + dx]
    )


def room(ny: int = 12, nx: int = 14) -> np.ndarray:
    free = np.ones((ny, nx), dtype=bool)
    free[[0, -1], :] = False
    free[:, [0, -1]] = False
    return free


def two_landmark_problem(**kw: object) -> Problem:
    free = room()
    free[1:8, 7] = False  # a wall with a gap at the top
    ny, nx = free.shape
    score = np.zeros((2, ny, nx))
    score[0, :, 8:] = np.linspace(0.4, 3.0, nx - 8)[None, :]  # seen only beyond the wall
    score[1, :, :7] = 0.7  # barely seen on the start side
    centers = np.array([[6.5, 2.0, 2.2], [-0.5, 2.0, 1.8]])
    args: dict[str, object] = dict(
        free=free,
        guide_score=score,
        landmark_center=centers,
        guide_start=(3, 3),
        visitor_start=(3, 5),
        destination=(10, 12),
        durations_s=[4.0, 30.0],
        complexities=[1, 3],
    )
    args.update(kw)
    return make_problem(**args)  # type: ignore[arg-type]


@pytest.mark.parametrize("side_by_side", [True, False])
@pytest.mark.parametrize("max_range_m", [1.0, 3.0, 8.0])
def test_exhaustive_matches_a_scalar_reference(max_range_m: float, side_by_side: bool) -> None:
    p = two_landmark_problem(
        guide_model=GuideModel(max_range_m=max_range_m),
        params=PlannerParams(resolution_m=0.4, side_by_side=side_by_side),
    )
    ev = evaluate(p)
    out = exhaustive(ev)
    ref_cost, ref_arg = _scalar_reference(p)
    assert out.state is not None and ref_arg is not None
    assert out.cost == pytest.approx(ref_cost, rel=1e-9)
    nx = p.shape[1]
    assert (int(ev.guide_cell[out.state]) // nx, int(ev.guide_cell[out.state]) % nx) == ref_arg[:2]
    assert int(ev.visitor_cell[out.state]) == ref_arg[2]
    assert out.entry == ref_arg[3]


def test_longer_range_lets_the_guide_use_the_well_seen_landmark() -> None:
    near = exhaustive(evaluate(two_landmark_problem(guide_model=GuideModel(max_range_m=1.0))))
    far = exhaustive(evaluate(two_landmark_problem(guide_model=GuideModel(max_range_m=8.0))))
    assert near.entry == 1  # stuck on the start side: the barely-seen landmark
    assert far.entry == 0
    assert far.cost < near.cost


def test_both_propagations_equal_exhaustive_and_reach_every_state_in_an_open_room() -> None:
    rng = np.random.default_rng(7)
    free = room()
    ny, nx = free.shape
    for trial in range(6):
        score = rng.uniform(0.0, 2.0, size=(3, ny, nx))
        centers = np.column_stack(
            [rng.uniform(-1, 6, 3), rng.uniform(-1, 5, 3), rng.uniform(1.0, 3.0, 3)]
        )
        p = make_problem(
            free=free,
            guide_score=score,
            landmark_center=centers,
            guide_start=(2 + trial, 3),
            visitor_start=(3 + trial, 4),
            destination=(10, 12),
            guide_model=GuideModel(max_range_m=3.0),
        )
        ev = evaluate(p)
        best = exhaustive(ev)
        plain = propagation(ev)
        restart = propagation(ev, restart_on_improvement=True)
        assert best.state is not None
        assert plain.cost == pytest.approx(best.cost)
        assert restart.cost == pytest.approx(best.cost)
        # nothing blocks the waves in an open room: the propagation reaches every state there
        # is, counted here from the problem alone (guide cells in range, times the directions
        # whose spot is free), and the exhaustive search evaluates those same states
        expected = in_range_states(p, max_range_m=3.0)
        assert best.states_explored == plain.states_explored == expected
        assert restart.states_explored == expected


def test_propagation_stays_within_range_plus_one_shell() -> None:
    free = room(30, 30)
    score = np.ones((1, 30, 30))
    p = make_problem(
        free=free,
        guide_score=score,
        landmark_center=np.array([[20.0, 6.0, 2.0]]),
        guide_start=(15, 15),
        visitor_start=(15, 17),
        destination=(2, 2),
        guide_model=GuideModel(max_range_m=2.0),
    )
    ev = evaluate(p)
    out = propagation(ev)
    # the shell of out-of-range and wall states the propagation closes is not counted (Table I
    # counts states)
    expected = in_range_states(p, max_range_m=2.0)
    assert expected > 24 * 50
    assert out.states_explored == expected


def test_propagation_cannot_cross_states_it_must_not_expand() -> None:
    """Two rooms joined by a diagonal one-cell passage: with the visitor in four directions
    only (along the axes, as on the paper's 0.8 m grid), the visitor's spot is always a wall
    in the passage, so those states are closed unexpanded. The exhaustive search finds the far
    room; the propagation never gets there."""
    n = 14
    free = np.zeros((n, n), dtype=bool)
    free[1:5, 1:5] = True
    for i in range(5, 9):
        free[i, i] = True
    free[9:13, 9:13] = True
    score = np.zeros((1, n, n))
    score[0, 9:13, 9:13] = 2.0
    p = make_problem(
        free=free,
        guide_score=score,
        landmark_center=np.array([[11.0, 11.0, 2.0]]),
        guide_start=(2, 2),
        visitor_start=(2, 3),
        destination=(12, 12),
        resolution_m=0.8,
        guide_model=GuideModel(max_range_m=20.0),
        params=PlannerParams(resolution_m=0.8, t_max_s=300.0, visitor_directions=4),
    )
    ev = evaluate(p)
    best = exhaustive(ev)
    assert best.state is not None
    assert int(ev.guide_cell[best.state]) // n >= 9  # in the far room
    out = propagation(ev)
    assert out.state is None
    # the two 4 x 4 rooms hold 4 x 12 states each (a direction along an axis whose spot is in
    # the room: 12 of the 16 cells have a neighbour that way), the passage none: the
    # exhaustive search evaluates both rooms, the propagation only the start room's
    room_states = 4 * 12
    assert best.states_explored == 2 * room_states
    assert out.states_explored == room_states
    assert out.explored is not None
    explored_cells = {int(c) for c in ev.guide_cell[out.explored]}
    assert explored_cells == {iy * n + ix for iy in range(1, 5) for ix in range(1, 5)}


def test_no_solution_reason_names_the_constraint_and_the_best_score() -> None:
    free = room()
    ny, nx = free.shape
    score = np.full((1, ny, nx), 0.3)
    p = make_problem(
        free=free,
        guide_score=score,
        landmark_center=np.array([[3.0, 6.0, 2.0]]),
        guide_start=(3, 3),
        visitor_start=(3, 5),
        destination=(10, 12),
    )
    ev = evaluate(p)
    assert exhaustive(ev).state is None
    reason = ev.reason()
    assert "guide visibility" in reason
    assert "best guide score 0.30 (need 0.50) for lm0" in reason
    assert "best visitor score" not in reason  # no state got as far as the visitor's threshold


def test_low_acuity_needs_a_better_seen_landmark() -> None:
    free = room()
    ny, nx = free.shape
    score = np.full((1, ny, nx), 0.6)
    kw: dict[str, object] = dict(
        free=free,
        guide_score=score,
        landmark_center=np.array([[3.0, 6.0, 2.0]]),
        guide_start=(3, 3),
        visitor_start=(3, 5),
        destination=(10, 12),
    )
    assert exhaustive(evaluate(make_problem(**kw))).state is not None  # type: ignore[arg-type]
    poor = make_problem(visitor_model=VisitorModel(acuity=0.8), **kw)  # type: ignore[arg-type]
    ev = evaluate(poor)
    assert exhaustive(ev).state is None
    assert "visitor visibility" in ev.reason()


def test_the_re_measurement_walks_down_the_ranking_and_counts_what_it_rejects() -> None:
    """A verifier that refuses the five best pairs (as a body hiding the landmark would): the
    choice is the sixth best, five are reported rejected; refusing all, none is chosen and at
    most max_candidates are tried."""
    from svp.search import choose

    ev = evaluate(two_landmark_problem(guide_model=GuideModel(max_range_m=8.0)))
    outcome = exhaustive(ev)
    order = np.lexsort((np.arange(len(ev.pair_cost)), ev.pair_cost))
    refused = set(order[:5].tolist())
    key = {
        (int(s), int(e)): i
        for i, (s, e) in enumerate(zip(ev.pair_state, ev.pair_entry, strict=True))
    }
    seen: list[int] = []

    def verify(states: np.ndarray, entries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = [key[(int(s), int(e))] for s, e in zip(states, entries, strict=True)]
        seen.extend(idx)
        vs = ev.problem.visitor_score.reshape(2, -1)[
            ev.problem.entry_landmark[entries], ev.visitor_cell[states]
        ]
        return np.array([i not in refused for i in idx]), vs

    choice = choose(ev, outcome, verify, max_candidates=256)
    assert choice.rejected == 5
    assert (choice.state, choice.entry) == (
        int(ev.pair_state[order[5]]),
        int(ev.pair_entry[order[5]]),
    )
    assert seen[:5] == order[:5].tolist()  # best first

    def refuse_all(states: np.ndarray, entries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(len(states), dtype=bool), np.zeros(len(states))

    none = choose(ev, outcome, refuse_all, max_candidates=50)
    assert none.state is None and none.rejected == 50 and none.remeasured == 50


@pytest.mark.parametrize(
    ("change", "headline", "counted"),
    [
        ({"center_z": 40.0}, "too high for the robot to point at", "by pointing elevation"),
        ({"t_max_s": 0.5}, "takes longer than 0.5 s", "by time"),
        (
            {"side_by_side_tolerance_rad": 1e-9, "side_by_side_angle_rad": 1.234567},
            "lets them stand side by side",
            "by side-by-side angle",
        ),
    ],
    ids=["elevation", "time", "side-by-side"],
)
def test_no_solution_names_the_constraint_that_bound(
    change: dict[str, float], headline: str, counted: str
) -> None:
    """Both see the landmark well everywhere; one later constraint alone rules every state out,
    and the answer names it, in its headline and in the counts (by the stage it was set)."""
    free = room()
    ny, nx = free.shape
    center_z = change.pop("center_z", 2.0)
    params = PlannerParams(**change)  # type: ignore[arg-type]
    p = make_problem(
        free=free,
        guide_score=np.full((1, ny, nx), 2.0),
        landmark_center=np.array([[3.0, 6.0, center_z]]),
        guide_start=(3, 3),
        visitor_start=(3, 5),
        destination=(10, 12),
        params=params,
    )
    ev = evaluate(p)
    assert exhaustive(ev).state is None
    reason = ev.reason()
    assert headline in reason.split(":")[0]
    assert counted in reason
    others = {"by guide visibility", "by visitor visibility", "by pointing elevation", "by time"}
    assert not any(o in reason for o in others - {counted})
    # both saw it well enough: neither threshold is hinted at
    assert "best guide score" not in reason and "best visitor score" not in reason


def test_the_chosen_states_terms_hold_the_routes_own_duration_and_steps() -> None:
    """T_Indic is the route's duration (8 s) plus k_complexity_s per step (3 steps), and the
    reported cost is eq. (1) of those terms: a search's answer re-evaluated term by term."""
    free = room()
    ny, nx = free.shape
    p = make_problem(
        free=free,
        guide_score=np.full((1, ny, nx), 2.0),
        landmark_center=np.array([[3.0, 6.0, 2.0]]),
        guide_start=(3, 3),
        visitor_start=(3, 5),
        destination=(10, 12),
        durations_s=[8.0],
        complexities=[3],
    )
    ev = evaluate(p)
    out = exhaustive(ev)
    assert out.state is not None and out.entry is not None
    terms = ev.terms(out.state, out.entry)
    assert float(terms.t_indic_s[0]) == pytest.approx(8.0)
    assert float(terms.t_complexity_s[0]) == pytest.approx(3 * p.params.k_complexity_s)
    assert float(terms.cost[0]) == pytest.approx(out.cost)


def test_a_robot_that_cannot_move_turns_the_visitor_round_it() -> None:
    """Range 0: one guide cell, so every other direction of the visitor is reached only by
    stepping round the guide; the propagation still finds the exhaustive optimum, which is
    not the direction it starts from (the landmark is behind the visitor's start)."""
    free = room()
    ny, nx = free.shape
    p = make_problem(
        free=free,
        guide_score=np.full((1, ny, nx), 2.0),
        landmark_center=np.array([[1.0, 0.5, 2.0]]),
        guide_start=(4, 4),
        visitor_start=(6, 6),
        destination=(10, 12),
        guide_model=GuideModel(max_range_m=0.0),
    )
    ev = evaluate(p)
    best, plain = exhaustive(ev), propagation(ev)
    assert best.state is not None and plain.state == best.state
    assert plain.cost == pytest.approx(best.cost)
    assert len({int(c) for c in ev.guide_cell}) == 1
    # the search starts from another direction than the best: it has to turn round the guide
    from svp.search import _seed

    assert int(ev.offset[_seed(ev)]) != int(ev.offset[best.state])


def test_the_visitor_visibility_hint_names_the_best_landmark_even_the_first() -> None:
    """Only the visitor's threshold rules states out: the hint gives the best visitor score
    and its landmark (index 0 here), and says nothing of the robot's, which was met."""
    free = room()
    ny, nx = free.shape
    p = make_problem(
        free=free,
        guide_score=np.full((1, ny, nx), 0.6),
        landmark_center=np.array([[3.0, 6.0, 2.0]]),
        guide_start=(3, 3),
        visitor_start=(3, 5),
        destination=(10, 12),
        visitor_model=VisitorModel(acuity=0.8),
    )
    ev = evaluate(p)
    assert exhaustive(ev).state is None
    reason = ev.reason()
    assert "best visitor score 0.48 (need 0.50) for lm0" in reason  # 0.6 seen x acuity 0.8
    assert "best guide score" not in reason


def test_a_floor_raised_with_everything_on_it_costs_the_same() -> None:
    """The same room and landmark, 2 m higher (a first floor): every eye is 2 m higher too, so
    the triangle, and so the cost and the placement, are unchanged."""
    import dataclasses

    free = room()
    ny, nx = free.shape
    kw: dict[str, Any] = dict(
        free=free,
        guide_score=np.full((1, ny, nx), 2.0),
        guide_start=(3, 3),
        visitor_start=(3, 5),
        destination=(10, 12),
    )
    ground = make_problem(landmark_center=np.array([[3.0, 6.0, 2.2]]), **kw)
    upstairs = dataclasses.replace(
        make_problem(landmark_center=np.array([[3.0, 6.0, 4.2]]), **kw), floor_z=2.0
    )
    a, b = exhaustive(evaluate(ground)), exhaustive(evaluate(upstairs))
    assert a.state is not None and (a.state, a.entry) == (b.state, b.entry)
    assert b.cost == pytest.approx(a.cost)
    ev = evaluate(upstairs)
    assert b.state is not None and b.entry is not None
    assert float(ev.terms(b.state, b.entry).cost[0]) == pytest.approx(a.cost)


def test_a_landmark_seen_exactly_at_the_threshold_is_seen_well_enough() -> None:
    """V >= V_min (the paper's "at least"): a score of exactly 0.5 everywhere still has
    placements; just below it, none."""
    free = room()
    ny, nx = free.shape
    kw: dict[str, Any] = dict(
        free=free,
        landmark_center=np.array([[3.0, 6.0, 2.0]]),
        guide_start=(3, 3),
        visitor_start=(3, 5),
        destination=(10, 12),
    )
    at = make_problem(guide_score=np.full((1, ny, nx), 0.5), **kw)
    below = make_problem(guide_score=np.full((1, ny, nx), 0.4999), **kw)
    assert at.params.v_min_guide == at.params.v_min_visitor == 0.5
    assert exhaustive(evaluate(at)).state is not None
    assert exhaustive(evaluate(below)).state is None


#: the eight cells round a cell, as (dy, dx), and the ring direction k of 8 that looks at each
#: (k = 0 along +x, counter-clockwise: +y is +iy on these grids)
AROUND = [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)]


def _one_lane_problem(free: np.ndarray, seen_at: tuple[int, int], **kw: Any) -> Problem:
    """Everything seen by the guide; the visitor sees the landmark from one cell only, so one
    state is valid; 8 visitor directions at 0.75 m on a 0.8 m grid, each on a neighbour cell."""
    ny, nx = free.shape
    visitor_score = np.zeros((1, ny, nx))
    visitor_score[0][seen_at] = 2.0
    args: dict[str, Any] = dict(
        free=free,
        guide_score=np.where(free, 2.0, 0.0)[None],
        visitor_score=visitor_score,
        landmark_center=np.array([[seen_at[1] * 0.8, seen_at[0] * 0.8, 2.0]]),
        destination=seen_at,
        resolution_m=0.8,
        guide_model=GuideModel(max_range_m=20.0),
        params=PlannerParams(
            resolution_m=0.8, t_max_s=300.0, visitor_directions=8, side_by_side=False
        ),
    )
    args.update(kw)
    return make_problem(**args)


@pytest.mark.parametrize(("dy", "dx"), AROUND)
def test_the_pair_walks_a_one_cell_lane_in_each_of_the_eight_directions(dy: int, dx: int) -> None:
    """A lane one cell wide: the pair can only walk it together, the visitor a step ahead, so
    the one valid state at its far end is reached only by the joint step along the lane."""
    n = 16  # the lane's eight cells fit from the middle in every direction
    free = np.zeros((n, n), dtype=bool)
    lane = [(7 + i * dy, 7 + i * dx) for i in range(8)]
    for c in lane:
        free[c] = True
    p = _one_lane_problem(free, lane[-1], guide_start=(7, 7), visitor_start=(7 + dy, 7 + dx))
    ev = evaluate(p)
    best, plain = exhaustive(ev), propagation(ev)
    assert best.state is not None
    assert int(ev.guide_cell[best.state]) == lane[-2][0] * n + lane[-2][1]  # the end's neighbour
    assert plain.state == best.state


@pytest.mark.parametrize("way", [1, -1])
def test_a_robot_that_cannot_move_turns_the_visitor_round_it_either_way(way: int) -> None:
    """Range 0 and two free cells beside the robot, neighbouring directions: the visitor starts
    on one and sees the landmark only from the other, one step round the robot, ``way``
    (+1 counter-clockwise); every other spot round it is a wall."""
    n, g = 9, (4, 4)
    k0 = 3
    start = (g[0] + AROUND[k0][0], g[1] + AROUND[k0][1])
    k1 = (k0 + way) % 8
    target = (g[0] + AROUND[k1][0], g[1] + AROUND[k1][1])
    free = np.zeros((n, n), dtype=bool)
    for c in (g, start, target):
        free[c] = True
    p = _one_lane_problem(
        free, target, guide_start=g, visitor_start=start, guide_model=GuideModel(max_range_m=0.0)
    )
    ev = evaluate(p)
    best, plain = exhaustive(ev), propagation(ev)
    assert best.state is not None and int(ev.offset[best.state]) == k1
    assert plain.state == best.state


def _textbook_reach(ev: Any, seed: int) -> set[int]:
    """The states a breadth-first search from ``seed`` reaches, written plainly: from each
    expandable state, both agents step to any of the 8 neighbouring cells that lie on the map,
    or the visitor turns one direction round the guide."""
    p = ev.problem
    ny, nx = p.shape
    K = ev.ring.size
    cells = zip(ev.guide_cell, ev.offset, strict=True)
    state_of = {(int(c), int(k)): s for s, (c, k) in enumerate(cells)}
    seen = {seed}
    todo = [seed]
    while todo:
        s = todo.pop()
        if not ev.expandable[s]:
            continue
        iy, ix = divmod(int(ev.guide_cell[s]), nx)
        k = int(ev.offset[s])
        moves = [(iy + dy, ix + dx, k) for dy in (-1, 0, 1) for dx in (-1, 0, 1) if dy or dx]
        moves += [(iy, ix, (k + 1) % K), (iy, ix, (k - 1) % K)]
        for y, x, kk in moves:
            if 0 <= y < ny and 0 <= x < nx:
                t = state_of.get((y * nx + x, kk))
                if t is not None and t not in seen:
                    seen.add(t)
                    todo.append(t)
    return seen


def test_the_propagation_reaches_what_a_plain_search_reaches_on_a_map_open_to_its_edges() -> None:
    """A floor with no wall round it (a map cut out of a larger one): a step off one edge of the
    grid is no step at all, never a step onto the other edge. A short time limit leaves only
    the states near the start expandable, so a wrong step would show as states seen far away."""
    ny, nx = 10, 12
    free = np.ones((ny, nx), dtype=bool)
    free[2:, 5] = False  # a wall from the bottom, open at the top rows
    p = make_problem(
        free=free,
        guide_score=np.zeros((1, ny, nx)),  # no landmark is seen: every state is explored
        landmark_center=np.array([[0.0, 0.0, 2.0]]),
        guide_start=(5, nx - 1),  # on the right edge
        visitor_start=(5, nx - 2),
        destination=(9, 0),
        guide_model=GuideModel(max_range_m=50.0),
        params=PlannerParams(resolution_m=0.4, t_max_s=9.0),
    )
    ev = evaluate(p)
    from svp.search import _seed

    seed = _seed(ev)
    expected = _textbook_reach(ev, seed)
    got = propagation(ev)
    assert got.explored is not None
    explored = set(np.flatnonzero(got.explored).tolist())
    assert explored == {s for s in expected if ev.visitor_valid[s]}
    assert 0 < len(explored) < len(ev.guide_cell)  # the limit did prune
    # nothing on the left edge was reached by stepping off the right one
    assert not any(int(ev.guide_cell[s]) % nx == 0 for s in explored)
