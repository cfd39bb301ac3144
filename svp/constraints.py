"""Constraints of §V-B, vectorised: interaction ring, pointing elevation, thresholds, stages.

Each function works on whole arrays of candidate states so the searches never loop per cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from svp.models import GuideModel, PlannerParams, VisitorModel

#: Why a (landmark, state) tuple was rejected, in the order the constraints are tested.
STAGE_GUIDE_VISIBILITY = 0
STAGE_VISITOR_VISIBILITY = 1
STAGE_ELEVATION = 2
STAGE_TIME = 3
STAGE_SIDE_BY_SIDE = 4
# What the bodies hide is measured with rays (svp.bodies, svp.measure), not tested here.
STAGE_BODIES = 5
STAGE_OK = 6
STAGE_NAMES = (
    "guide visibility",
    "visitor visibility",
    "pointing elevation",
    "time",
    "side-by-side angle",
    "bodies (ray re-measurement)",
)


@dataclass(frozen=True)
class Ring:
    """Where the visitor may stand around the guide: K directions, evenly spaced, at the
    interaction distance, sorted by angle. The visitor's position is not a cell centre: a
    person stands where the pointing needs them (side by side at 80 deg, say), and a coarse
    grid's neighbours alone (four of them at 0.8 m) would leave most angles unreachable."""

    angles_rad: np.ndarray  # float[K], from +x, counter-clockwise
    offsets_m: np.ndarray  # float[K, 2]: (dx, dy) from the guide to the visitor
    distances_m: np.ndarray  # float[K]

    @property
    def size(self) -> int:
        return int(len(self.angles_rad))


@lru_cache(maxsize=64)
def ring_directions(*, directions: int, distance_m: float) -> Ring:
    """K = ``directions`` offsets at ``distance_m``, the first along +x (cached, read-only)."""
    angles = np.arange(directions) * (2.0 * math.pi / max(1, directions))
    offsets = distance_m * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    dists = np.full(directions, float(distance_m))
    for a in (angles, offsets, dists):
        a.setflags(write=False)
    return Ring(angles_rad=angles, offsets_m=offsets, distances_m=dists)


def interaction_distance_ok(
    distance_m: np.ndarray | float,
    *,
    params: PlannerParams,
    guide: GuideModel,
    visitor: VisitorModel,
) -> np.ndarray:
    """(|p_v p_g| - D_I)^2 < (D_I tol)^2 (§V-B), and the bodies neither overlap nor come
    closer than collision_distance_m."""
    d = np.asarray(distance_m, dtype=float)
    d_i = params.interaction_distance_m
    return np.asarray(
        ((d - d_i) ** 2 < (d_i * params.interaction_tolerance) ** 2)
        & (d >= max(params.collision_distance_m, guide.body_radius_m + visitor.body_radius_m))
    )


def ring_for(params: PlannerParams, guide: GuideModel, visitor: VisitorModel) -> Ring:
    """The ring for a request: ``visitor_directions`` directions at D_I, or none when D_I
    itself breaks the interaction-distance constraint (bodies closer than allowed)."""
    d_i = params.interaction_distance_m
    if not bool(interaction_distance_ok(d_i, params=params, guide=guide, visitor=visitor)):
        return ring_directions(directions=0, distance_m=d_i)
    return ring_directions(directions=params.visitor_directions, distance_m=d_i)


def elevation_rad(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Elevation of target above the horizontal plane of eye (rad), row by row."""
    d = np.asarray(target, dtype=float) - np.asarray(eye, dtype=float)
    return np.asarray(np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1])))


def visitor_threshold(params: PlannerParams, visitor: VisitorModel) -> float:
    """V_minv / acuity: a visitor who sees less needs a bigger landmark."""
    return params.v_min_visitor / visitor.acuity
