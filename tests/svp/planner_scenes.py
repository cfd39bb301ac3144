"""Builders for the planner's tests: hand-made search problems and small scenario folders.

Problems are plain arrays (a free mask, path lengths by an independent Dijkstra, visibility
scores chosen per cell) so the searches can be tested without the grids; scenario folders are
real meshes (boxes with named nodes, z up) written as GLB beside a scenario.toml.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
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
    resolution_m: float = 0.4,
    durations_s: list[float] | None = None,
    complexities: list[int] | None = None,
    guide_model: GuideModel | None = None,
    visitor_model: VisitorModel | None = None,
    params: PlannerParams | None = None,
) -> Problem:
    """A problem on a hand-made grid whose origin is (0, 0): cell (iy, ix) is at (ix r, iy r)."""
    L = len(landmark_center)
    return Problem(
        origin_xy=(0.0, 0.0),
        resolution_m=resolution_m,
        floor_z=0.0,
        free=free,
        d_guide_m=grid_distances(free, resolution_m, guide_start),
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


# --- scenario folders ----------------------------------------------------------------------


def box(
    name: str, lo: tuple[float, float, float], hi: tuple[float, float, float]
) -> tuple[str, trimesh.Trimesh]:
    """An axis-aligned box between two corners, with its node name."""
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi_a - lo_a)
    m.apply_translation((lo_a + hi_a) / 2.0)
    return name, m


def write_scenario(
    root: Path,
    *,
    name: str,
    parts: list[tuple[str, trimesh.Trimesh]],
    landmarks: dict[str, list[str]],
    destinations: list[dict[str, object]],
    resolution_m: float = 0.4,
    eye_heights_m: tuple[float, ...] = (1.1, 1.5, 1.9),
    base: tuple[float, float] = (0.0, 0.0),
) -> Path:
    """Write a scenario folder (GLB, z up) and return its path."""
    root.mkdir(parents=True, exist_ok=True)
    scene = trimesh.Scene()
    for node, mesh in parts:
        scene.add_geometry(mesh, node_name=node, geom_name=node)
    scene.export(root / "scene.glb")
    lines = [
        f'name = "{name}"',
        'mesh = "scene.glb"',
        'up = "z"',
        "floor_z = 0.0",
        "[grid]",
        f"resolution_m = {resolution_m}",
        f"eye_heights_m = [{', '.join(str(h) for h in eye_heights_m)}]",
        "[guide]",
        f"base = [{base[0]}, {base[1]}]",
    ]
    for lm, nodes in landmarks.items():
        lines += ["[[landmarks]]", f'name = "{lm}"', f"nodes = {nodes!r}".replace("'", '"')]
    for dest in destinations:
        pos = dest["position"]
        assert isinstance(pos, tuple | list)
        lines += [
            "[[destinations]]",
            f'name = "{dest["name"]}"',
            f"position = [{pos[0]}, {pos[1]}]",
        ]
        routes = dest["routes"]
        assert isinstance(routes, list)
        for r in routes:
            lines += ["[[destinations.routes]]"]
            for key, value in r.items():
                if isinstance(value, str):
                    lines.append(f'{key} = "{value}"')
                elif isinstance(value, tuple | list):
                    lines.append(f"{key} = [{value[0]}, {value[1]}]")
                else:
                    lines.append(f"{key} = {value}")
    (root / "scenario.toml").write_text("\n".join(lines) + "\n")
    return root
