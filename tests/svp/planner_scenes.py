"""Hand-made search problems for the planner's tests (scenes with meshes: tests/svp/scenes.py).

Problems are plain arrays (a free mask, path lengths by an independent Dijkstra, visibility
scores chosen per cell) so the searches can be tested without building any grid.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from svp.models import GuideModel, PlannerParams, VisitorModel
from svp.search import Problem


def grid_distances(free: np.ndarray, resolution_m: float, start: tuple[int, int]) -> np.ndarray:
    """8-connected path lengths from a start cell over free cells (inf elsewhere)."""
    ny, nx = free.shape
    ids = np.arange(ny * nx).reshape(ny, nx)
    rows, cols, w = [], [], []
    for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
        x0, x1 = max(0, -dx), nx - max(0, dx)
        ia = ids[0 : ny - dy, x0:x1]
        ib = ids[dy:ny, x0 + dx : x1 + dx]
        both = free.ravel()[ia] & free.ravel()[ib]
        rows.append(ia[both])
        cols.append(ib[both])
        w.append(np.full(int(both.sum()), resolution_m * np.hypot(dy, dx)))
    graph = coo_matrix(
        (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(ny * nx,) * 2
    ).tocsr()
    d = dijkstra(graph, directed=False, indices=start[0] * nx + start[1])
    return np.asarray(d).reshape(ny, nx)


def make_problem(
    *,
    free: np.ndarray,
    guide_score: np.ndarray,
    visitor_score: np.ndarray | None = None,
    landmark_center: np.ndarray,
    guide_start: tuple[int, int],
    visitor_start: tuple[int, int],
    destination: tuple[int, int],
    base: tuple[int, int] | None = None,
    resolution_m: float = 0.4,
    durations_s: list[float] | None = None,
    complexities: list[int] | None = None,
    guide_model: GuideModel | None = None,
    visitor_model: VisitorModel | None = None,
    params: PlannerParams | None = None,
) -> Problem:
    """A problem on a hand-made grid whose origin is (0, 0): cell (iy, ix) is at (ix r, iy r).

    ``base`` (default: the guide's start) is where the range and the return are measured from.
    """
    L = len(landmark_center)
    d_guide = grid_distances(free, resolution_m, guide_start)
    return Problem(
        origin_xy=(0.0, 0.0),
        resolution_m=resolution_m,
        floor_z=0.0,
        free=free,
        d_guide_m=d_guide,
        d_base_m=d_guide if base is None else grid_distances(free, resolution_m, base),
        d_visitor_m=grid_distances(free, resolution_m, visitor_start),
        d_destination_m=grid_distances(free, resolution_m, destination)[None],
        guide_score=guide_score,
        visitor_score=guide_score if visitor_score is None else visitor_score,
        landmark_center=np.asarray(landmark_center, dtype=float),
        landmark_names=tuple(f"lm{i}" for i in range(L)),
        entry_landmark=np.arange(L),
        entry_destination=np.zeros(L, dtype=np.int64),
        entry_duration_s=np.asarray(durations_s or [5.0] * L, dtype=float),
        entry_complexity=np.asarray(complexities or [1] * L, dtype=float),
        guide_start=guide_start,
        visitor_start=visitor_start,
        guide_model=guide_model or GuideModel(max_range_m=10.0),
        visitor_model=visitor_model or VisitorModel(),
        params=params or PlannerParams(resolution_m=resolution_m),
    )
