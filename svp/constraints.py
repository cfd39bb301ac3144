"""Constraints of §V-B, vectorised: interaction ring, bodies, pointing elevation, thresholds.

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


def segment_hits_cylinder(
    *,
    start: np.ndarray,
    end: np.ndarray,
    axis_xy: np.ndarray,
    radius_m: float,
    bottom_z: float | np.ndarray,
    top_z: float | np.ndarray,
) -> np.ndarray:
    """Whether each segment start->end ([n, 3]) passes through a vertical cylinder ([n, 2] axes).

    Solves |xy(t) - c|^2 <= r^2 for t in [0, 1], then tests the segment's height over that
    interval against [bottom_z, top_z] (z is linear in t, so its extremes are at the ends).
    """
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    d = end - start
    f = start[:, :2] - np.asarray(axis_xy, dtype=float)
    a = np.einsum("ij,ij->i", d[:, :2], d[:, :2])
    b = 2.0 * np.einsum("ij,ij->i", f, d[:, :2])
    c = np.einsum("ij,ij->i", f, f) - radius_m**2
    disc = b * b - 4.0 * a * c
    vertical = a < 1e-12
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        t0 = np.where(vertical, 0.0, (-b - sq) / (2.0 * a))
        t1 = np.where(vertical, 1.0, (-b + sq) / (2.0 * a))
    inside_2d = np.where(vertical, c <= 0.0, disc >= 0.0)
    lo = np.clip(t0, 0.0, 1.0)
    hi = np.clip(t1, 0.0, 1.0)
    overlap = inside_2d & (hi >= lo) & (t1 >= 0.0) & (t0 <= 1.0)
    z_lo = start[:, 2] + lo * d[:, 2]
    z_hi = start[:, 2] + hi * d[:, 2]
    z_min = np.minimum(z_lo, z_hi)
    z_max = np.maximum(z_lo, z_hi)
    return np.asarray(overlap & (z_min <= top_z) & (z_max >= bottom_z))


def bodies_clear(
    *,
    guide_eye: np.ndarray,
    visitor_eye: np.ndarray,
    landmark_center: np.ndarray,
    floor_z: float,
    guide: GuideModel,
    visitor: VisitorModel,
    head_clearance_m: float,
) -> np.ndarray:
    """Neither body (a cylinder up to a little above its eyes) hides the landmark from the other."""
    guide_hides = segment_hits_cylinder(
        start=visitor_eye,
        end=landmark_center,
        axis_xy=guide_eye[:, :2],
        radius_m=guide.body_radius_m,
        bottom_z=floor_z,
        top_z=floor_z + guide.eye_height_m + head_clearance_m,
    )
    visitor_hides = segment_hits_cylinder(
        start=guide_eye,
        end=landmark_center,
        axis_xy=visitor_eye[:, :2],
        radius_m=visitor.body_radius_m,
        bottom_z=floor_z,
        top_z=floor_z + visitor.eye_height_m + head_clearance_m,
    )
    return np.asarray(~(guide_hides | visitor_hides))


def elevation_rad(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Elevation of target above the horizontal plane of eye (rad), row by row."""
    d = np.asarray(target, dtype=float) - np.asarray(eye, dtype=float)
    return np.asarray(np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1])))


def visitor_threshold(params: PlannerParams, visitor: VisitorModel) -> float:
    """V_minv / acuity: a visitor who sees less needs a bigger landmark."""
    return params.v_min_visitor / visitor.acuity
