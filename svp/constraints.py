"""Constraints of §V-B, vectorised: interaction ring, pointing elevation, thresholds, stages.

What the bodies hide is measured with rays (svp.bodies, svp.measure), not tested here.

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
    """Cell offsets (diy, dix) where the visitor may stand around the guide, sorted by angle."""

    offsets: np.ndarray  # int[K, 2]
    distances_m: np.ndarray  # float[K]

    @property
    def size(self) -> int:
        return int(len(self.offsets))

    def index_of(self, diy: int, dix: int) -> int | None:
        hit = np.nonzero((self.offsets[:, 0] == diy) & (self.offsets[:, 1] == dix))[0]
        return int(hit[0]) if len(hit) else None


@lru_cache(maxsize=64)
def ring_offsets(
    *,
    resolution_m: float,
    interaction_distance_m: float,
    tolerance: float,
    min_distance_m: float,
) -> Ring:
    """Offsets meeting (|p_v p_g| - D_I)^2 < (D_I tol)^2 and |p_v p_g| >= min_distance_m.

    Computed once per resolution and parameters (cached): the ring is the same around every cell.
    """
    reach = interaction_distance_m * (1.0 + tolerance)
    n = int(math.ceil(reach / resolution_m)) + 1
    dy, dx = np.mgrid[-n : n + 1, -n : n + 1]
    dist = np.hypot(dy, dx).ravel() * resolution_m
    dy, dx = dy.ravel(), dx.ravel()
    keep = ((dist - interaction_distance_m) ** 2 < (interaction_distance_m * tolerance) ** 2) & (
        dist >= min_distance_m
    )
    order = np.argsort(np.arctan2(dy[keep], dx[keep]), kind="stable")
    offsets = np.stack([dy[keep], dx[keep]], axis=1)[order].astype(np.int64)
    offsets.setflags(write=False)
    dists = dist[keep][order]
    dists.setflags(write=False)
    return Ring(offsets=offsets, distances_m=dists)


def ring_for(params: PlannerParams, guide: GuideModel, visitor: VisitorModel, res_m: float) -> Ring:
    """The ring for a request: bodies never overlap, nor come closer than collision_distance_m."""
    return ring_offsets(
        resolution_m=float(res_m),
        interaction_distance_m=params.interaction_distance_m,
        tolerance=params.interaction_tolerance,
        min_distance_m=max(
            params.collision_distance_m, guide.body_radius_m + visitor.body_radius_m
        ),
    )


def elevation_rad(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Elevation of target above the horizontal plane of eye (rad), row by row."""
    d = np.asarray(target, dtype=float) - np.asarray(eye, dtype=float)
    return np.asarray(np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1])))


def visitor_threshold(params: PlannerParams, visitor: VisitorModel) -> float:
    """V_minv / acuity: a visitor who sees less needs a bigger landmark."""
    return params.v_min_visitor / visitor.acuity
