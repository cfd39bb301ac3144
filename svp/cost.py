"""The cost of eq. (1), vectorised over (landmark, state) tuples: what the searches minimise
to choose where the guide and the visitor stand and which landmark is pointed at.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from svp.models import GuideModel, PlannerParams, VisitorModel


@dataclass(frozen=True, kw_only=True)
class CostWeights:
    """The weights and speeds of eq. (1) for one request."""

    k_visitor_time: float
    k_guide_time: float
    k_visibility: float
    k_complexity_s: float
    k_a1: float
    k_a2: float
    k_a3: float
    v_desired: float
    guiding_penalty_s: float
    guiding_threshold_m: float
    guide_speed_mps: float
    visitor_speed_mps: float

    @classmethod
    def from_models(
        cls, *, params: PlannerParams, guide: GuideModel, visitor: VisitorModel
    ) -> CostWeights:
        return cls(
            k_visitor_time=params.k_visitor * (0.5 + visitor.urgency),
            k_guide_time=params.k_guide,
            k_visibility=params.k_visibility,
            k_complexity_s=params.k_complexity_s,
            k_a1=params.k_a1,
            k_a2=params.k_a2,
            k_a3=params.k_a3,
            v_desired=params.v_desired,
            guiding_penalty_s=params.guiding_penalty_s,
            guiding_threshold_m=params.guiding_threshold_m,
            guide_speed_mps=guide.speed_mps,
            visitor_speed_mps=visitor.speed_mps,
        )


@dataclass(frozen=True)
class CostTerms:
    """Every term of eq. (1), one entry per evaluated (landmark, state) tuple."""

    cost: np.ndarray
    t_guide_s: np.ndarray
    t_indic_s: np.ndarray
    t_complexity_s: np.ndarray
    t_destination_s: np.ndarray
    t_return_s: np.ndarray
    visibility_deficit: np.ndarray
    guiding_penalty_s: np.ndarray
    angle_factor: np.ndarray
    a1_rad: np.ndarray
    a2_rad: np.ndarray
    a3_rad: np.ndarray

    def at(self, i: int) -> dict[str, float]:
        """The terms of tuple i, as PlanResult.cost_terms (the total is PlanResult.cost)."""
        return {f.name: float(getattr(self, f.name)[i]) for f in fields(self) if f.name != "cost"}


def _angle_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Unsigned angle between rows of u and v: atan2(|u x v|, u.v) stays exact near 0 and pi."""
    cx = u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1]
    cy = u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2]
    cz = u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]
    cross = np.sqrt(cx * cx + cy * cy + cz * cz)
    dot = np.einsum("...i,...i->...", u, v)
    return np.asarray(np.arctan2(cross, dot))


def triangle_angles(
    guide_eye: np.ndarray, visitor_eye: np.ndarray, landmark: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a1 at the landmark, a2 at the visitor, a3 at the guide) of the 3D triangle (Fig. 2)."""
    g = np.asarray(guide_eye, dtype=float)
    v = np.asarray(visitor_eye, dtype=float)
    lm = np.asarray(landmark, dtype=float)
    a1 = _angle_between(g - lm, v - lm)
    a2 = _angle_between(g - v, lm - v)
    a3 = _angle_between(v - g, lm - g)
    return a1, a2, a3


def eq1_cost(
    *,
    w: CostWeights,
    d_guide_m: np.ndarray,
    d_visitor_m: np.ndarray,
    d_destination_m: np.ndarray,
    d_return_m: np.ndarray,
    route_duration_s: np.ndarray,
    route_complexity: np.ndarray,
    visitor_score: np.ndarray,
    guide_eye: np.ndarray,
    visitor_eye: np.ndarray,
    landmark_center: np.ndarray,
) -> CostTerms:
    """Eq. (1) for each tuple. Scores are in visibility units, the visitor's already x acuity.

    c(l, X) = ((T_Guide + T_Indic)(K_v + K_g) + T_Destination K_v + T_Return K_g
               + K_vis V(l, X) + P_guiding + 1) x (a1 K_a1 + a2 K_a2 + a3 K_a3)

    Reading of the paper kept here (docs/sources.md): V(l, X) = max(0, v_desired - v(l, p_v))
    penalises a landmark the visitor sees less well than *desired* (above the constraint's
    threshold); K_v is scaled by (0.5 + urgency) wherever it weighs a duration; T_Indic is the
    route's duration plus k_complexity_s per route step; the guiding penalty is added when the
    visitor must walk at least guiding_threshold_m; every K_ai is > 0 so the angle factor never
    vanishes.
    """
    t_guide = np.maximum(d_guide_m / w.guide_speed_mps, d_visitor_m / w.visitor_speed_mps)
    t_indic = np.asarray(route_duration_s, dtype=float)
    t_complexity = w.k_complexity_s * np.asarray(route_complexity, dtype=float)
    t_dest = d_destination_m / w.visitor_speed_mps
    t_return = d_return_m / w.guide_speed_mps
    deficit = np.maximum(0.0, w.v_desired - visitor_score)
    penalty = np.where(d_visitor_m >= w.guiding_threshold_m, w.guiding_penalty_s, 0.0)
    kv, kg = w.k_visitor_time, w.k_guide_time
    base = (
        (t_guide + t_indic + t_complexity) * (kv + kg)
        + t_dest * kv
        + t_return * kg
        + w.k_visibility * deficit
        + penalty
        + 1.0
    )
    a1, a2, a3 = triangle_angles(guide_eye, visitor_eye, landmark_center)
    angle_factor = a1 * w.k_a1 + a2 * w.k_a2 + a3 * w.k_a3
    return CostTerms(
        cost=base * angle_factor,
        t_guide_s=t_guide,
        t_indic_s=np.broadcast_to(t_indic, t_guide.shape),
        t_complexity_s=np.broadcast_to(t_complexity, t_guide.shape),
        t_destination_s=t_dest,
        t_return_s=np.broadcast_to(t_return, t_guide.shape),
        visibility_deficit=deficit,
        guiding_penalty_s=penalty,
        angle_factor=angle_factor,
        a1_rad=a1,
        a2_rad=a2,
        a3_rad=a3,
    )


def eq1_base(
    *,
    w: CostWeights,
    d_guide_m: np.ndarray,
    d_visitor_m: np.ndarray,
    d_destination_m: np.ndarray,
    d_return_m: np.ndarray,
    route_duration_s: np.ndarray,
    route_complexity: np.ndarray,
    visitor_score: np.ndarray,
) -> np.ndarray:
    """The first factor of eq. (1) alone: the searches' fast path, the same arithmetic as
    :func:`eq1_cost`."""
    t_guide = np.maximum(d_guide_m / w.guide_speed_mps, d_visitor_m / w.visitor_speed_mps)
    kv, kg = w.k_visitor_time, w.k_guide_time
    return np.asarray(
        (t_guide + route_duration_s + w.k_complexity_s * route_complexity) * (kv + kg)
        + d_destination_m * (kv / w.visitor_speed_mps)
        + d_return_m * (kg / w.guide_speed_mps)
        + w.k_visibility * np.maximum(0.0, w.v_desired - visitor_score)
        + np.where(d_visitor_m >= w.guiding_threshold_m, w.guiding_penalty_s, 0.0)
        + 1.0
    )


def angles_from_sides(
    gv_m: np.ndarray, vl_m: np.ndarray, gl_m: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(a1, a2, a3) of the triangle from its sides (guide-visitor, visitor-landmark,
    guide-landmark), by the law of cosines: the searches' fast path of :func:`triangle_angles`."""
    cos1 = (gl_m * gl_m + vl_m * vl_m - gv_m * gv_m) / (2.0 * gl_m * vl_m)
    cos2 = (gv_m * gv_m + vl_m * vl_m - gl_m * gl_m) / (2.0 * gv_m * vl_m)
    a1 = np.arccos(np.clip(cos1, -1.0, 1.0))
    a2 = np.arccos(np.clip(cos2, -1.0, 1.0))
    a3 = np.maximum(0.0, np.pi - a1 - a2)
    return a1, a2, a3
