"""Eq. (1) and the geometric constraints, on small arrays built by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svp.constraints import elevation_rad, interaction_distance_ok, ring_for
from svp.cost import CostWeights, eq1_cost, triangle_angles
from svp.models import GuideModel, PlannerParams, VisitorModel


def weights(**kw: float) -> CostWeights:
    params = PlannerParams(**{k: v for k, v in kw.items() if k in PlannerParams.model_fields})
    visitor = VisitorModel(**{k: v for k, v in kw.items() if k in ("urgency", "speed_mps")})
    return CostWeights.from_models(params=params, guide=GuideModel(), visitor=visitor)


def cost(w: CostWeights, **kw: object) -> dict[str, float]:
    args: dict[str, object] = dict(
        d_guide_m=np.array([2.0]),
        d_visitor_m=np.array([1.0]),
        d_destination_m=np.array([8.0]),
        d_return_m=np.array([2.0]),
        route_duration_s=np.array([5.0]),
        route_complexity=np.array([2.0]),
        visitor_score=np.array([2.0]),
        guide_eye=np.array([[0.0, 0.0, 1.25]]),
        visitor_eye=np.array([[-0.75, 0.0, 1.6]]),
        landmark_center=np.array([[5.0, 1.0, 2.0]]),
    )
    args.update(kw)
    terms = eq1_cost(w=w, **args)  # type: ignore[arg-type]
    return {"cost": float(terms.cost[0]), **terms.at(0)}


def test_triangle_angles_sum_to_pi_and_match_a_right_triangle() -> None:
    g = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 1.5]])
    v = np.array([[1.0, 0.0, 0.0], [-0.5, 0.2, 1.6]])
    lm = np.array([[0.0, 1.0, 0.0], [6.0, -3.0, 2.5]])
    a1, a2, a3 = triangle_angles(g, v, lm)
    assert np.allclose(a1 + a2 + a3, math.pi)
    # first triangle: right angle at the guide, 45 deg at the landmark and the visitor
    assert a3[0] == pytest.approx(math.pi / 2)
    assert a1[0] == pytest.approx(math.pi / 4)
    assert a2[0] == pytest.approx(math.pi / 4)


@pytest.mark.parametrize("urgency", [0.0, 0.5, 1.0])
def test_terms_follow_eq1(urgency: float) -> None:
    """By hand: K_v = 1 weighs the visitor's durations by (0.5 + urgency) (svp/cost.py's
    reading of the paper), so 0.5 when relaxed, 1.5 in a hurry (2u, the same at 0.5, would give
    0 and 2)."""
    w = weights(urgency=urgency)
    t = cost(w)
    assert t["t_guide_s"] == pytest.approx(max(2.0 / 0.8, 1.0 / 0.8))
    assert t["t_destination_s"] == pytest.approx(8.0 / 0.8)
    assert t["t_return_s"] == pytest.approx(2.0 / 0.8)
    assert t["t_complexity_s"] == pytest.approx(2.0)
    assert t["guiding_penalty_s"] == pytest.approx(10.0)  # the visitor walks 1 m >= 0.4 m
    assert t["visibility_deficit"] == 0.0  # score 2 is above the desired 1
    kv, kg = {0.0: 0.5, 0.5: 1.0, 1.0: 1.5}[urgency], 1.0
    base = (
        (t["t_guide_s"] + 5.0 + 2.0) * (kv + kg)
        + t["t_destination_s"] * kv
        + t["t_return_s"] * kg
        + 10.0
        + 1.0
    )
    factor = t["a1_rad"] * 1.0 + t["a2_rad"] * 1.0 + t["a3_rad"] * 0.2
    assert t["angle_factor"] == pytest.approx(factor)
    assert t["cost"] == pytest.approx(base * factor)


def test_guiding_penalty_only_when_the_visitor_walks_far_enough() -> None:
    w = weights()
    near = cost(w, d_visitor_m=np.array([0.39]))
    far = cost(w, d_visitor_m=np.array([0.41]))
    assert near["guiding_penalty_s"] == 0.0 and far["guiding_penalty_s"] == 10.0
    assert far["cost"] > near["cost"] + 9.0


def test_a_barely_seen_landmark_costs_more_than_a_well_seen_one() -> None:
    w = weights()
    barely = cost(w, visitor_score=np.array([0.5]))
    well = cost(w, visitor_score=np.array([1.5]))
    assert barely["visibility_deficit"] == pytest.approx(0.5)
    assert barely["cost"] - well["cost"] == pytest.approx(5.0 * 0.5 * well["angle_factor"])


def test_urgency_weighs_the_visitor_durations() -> None:
    relaxed = cost(weights(urgency=0.0))
    hurried = cost(weights(urgency=1.0))
    assert hurried["cost"] > relaxed["cost"]
    # the terms are the same durations, only their weight changed
    assert hurried["t_destination_s"] == relaxed["t_destination_s"]


def test_aligned_placement_beats_a_side_by_side_one() -> None:
    """The guide in front of the visitor, both facing the landmark: small a1 and a2."""
    w = weights()
    aligned = cost(
        w, visitor_eye=np.array([[-0.75, 0.0, 1.6]]), landmark_center=np.array([[8.0, 0.0, 2.0]])
    )
    side = cost(
        w, visitor_eye=np.array([[0.0, 0.75, 1.6]]), landmark_center=np.array([[8.0, 0.0, 2.0]])
    )
    assert aligned["a2_rad"] < side["a2_rad"]
    assert aligned["cost"] < side["cost"]


def test_equal_angle_weights_are_refused() -> None:
    with pytest.raises(ValueError, match="must not all be equal"):
        PlannerParams(k_a1=1.0, k_a2=1.0, k_a3=1.0)


# --- constraints ---------------------------------------------------------------------------


def test_the_ring_puts_the_visitor_at_the_interaction_distance_in_every_direction() -> None:
    params = PlannerParams()
    ring = ring_for(params, GuideModel(), VisitorModel())
    assert ring.size == 24
    d = np.hypot(ring.offsets_m[:, 0], ring.offsets_m[:, 1])
    assert np.allclose(d, 0.75) and np.allclose(ring.distances_m, 0.75)
    # every 15 deg from +x, counter-clockwise: a 30 deg side-by-side window holds two of them
    angles = np.degrees(np.arctan2(ring.offsets_m[:, 1], ring.offsets_m[:, 0])) % 360.0
    assert np.allclose(angles, np.arange(0.0, 360.0, 15.0))
    for centre in np.arange(0.0, 360.0, 7.0):
        gap = np.abs((angles - centre + 180.0) % 360.0 - 180.0)
        assert int(np.count_nonzero(gap <= 15.0)) >= 2


def test_no_ring_when_the_interaction_distance_makes_the_bodies_collide() -> None:
    params = PlannerParams(interaction_distance_m=0.5)  # bodies 0.3 + 0.25, collision 0.7
    assert ring_for(params, GuideModel(), VisitorModel()).size == 0
    assert not interaction_distance_ok(
        0.5, params=params, guide=GuideModel(), visitor=VisitorModel()
    )
    assert interaction_distance_ok(
        0.8, params=PlannerParams(), guide=GuideModel(), visitor=VisitorModel()
    )
    # 20 % of 0.75 m: 0.61 m and 0.89 m are the limits (0.61 also collides)
    assert not interaction_distance_ok(
        0.9, params=PlannerParams(), guide=GuideModel(), visitor=VisitorModel()
    )


def test_elevation() -> None:
    e = elevation_rad(
        np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]), np.array([[1.0, 0.0, 2.0], [0.0, 0.0, 3.0]])
    )
    assert e[0] == pytest.approx(math.pi / 4)
    assert e[1] == pytest.approx(math.pi / 2)


def test_the_interaction_distance_limits_are_strict_and_the_collision_limit_is_not() -> None:
    """At D_I = 1 m with a 50 % tolerance the ring is (0.5, 1.5) m, open at both ends (the
    paper's strict inequality, exact in binary); bodies may touch the collision distance."""
    params = PlannerParams(
        interaction_distance_m=1.0, interaction_tolerance=0.5, collision_distance_m=0.6
    )
    g, v = GuideModel(), VisitorModel()  # 0.3 + 0.25 m: less than the collision distance
    ok = [
        bool(interaction_distance_ok(d, params=params, guide=g, visitor=v))
        for d in (1.5, 1.4999, 0.6, 0.5999)
    ]
    assert ok == [False, True, True, False]


def test_the_cached_ring_cannot_be_written_to() -> None:
    """Every request with the same D_I shares one ring: a caller writing into it would move
    every later visitor, so its arrays are read-only."""
    ring = ring_for(PlannerParams(), GuideModel(), VisitorModel())
    for array in (ring.angles_rad, ring.offsets_m, ring.distances_m):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0
