"""The navigation grid (paper §V-A, §V-C.1): where agents can stand, and path lengths over it,
derived from the mesh, never drawn by hand: a cell is free when there is floor under its centre
and nothing between step and head height within an agent's radius of it (:func:`build_navgrid`).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import trimesh
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

from svp.errors import RequestError
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Finest spacing of the sub-grid on which free space is decided (m).
SUBGRID_SPACING_M = 0.05


@dataclass(frozen=True, eq=False, kw_only=True)
class NavGrid:
    """Free cells of the floor, indexed ``[iy, ix]``; cell centres at ``origin + index * res``.

    Shortest path lengths use Dijkstra on the 8-connected free cells with true diagonal lengths
    and no corner cutting past a blocked cell; the sparse graph is built once per grid.
    """

    origin_xy: tuple[float, float]  # scenario-frame x, y of the CENTRE of cell [0, 0]
    resolution_m: float
    free: np.ndarray  # bool [ny, nx]
    floor_z: float

    def __post_init__(self) -> None:
        if self.free.ndim != 2 or self.free.dtype != np.bool_:
            raise ValueError("NavGrid.free must be a 2-D bool array")
        if not self.resolution_m > 0.0:
            raise ValueError("NavGrid.resolution_m must be positive")

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx)."""
        return (int(self.free.shape[0]), int(self.free.shape[1]))

    @property
    def bounds_xy(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the cells' outer edges."""
        ny, nx = self.shape
        h = self.resolution_m / 2.0
        x0, y0 = self.origin_xy
        return (
            x0 - h,
            y0 - h,
            x0 + (nx - 1) * self.resolution_m + h,
            y0 + (ny - 1) * self.resolution_m + h,
        )

    def cell_of(self, x: float, y: float) -> tuple[int, int] | None:
        """(iy, ix) of the cell holding (x, y), or None off the array (or NaN)."""
        fx = (x - self.origin_xy[0]) / self.resolution_m + 0.5
        fy = (y - self.origin_xy[1]) / self.resolution_m + 0.5
        if not (math.isfinite(fx) and math.isfinite(fy)):  # NaN, or so far off it overflows
            return None
        ix, iy = math.floor(fx), math.floor(fy)
        ny, nx = self.shape
        if 0 <= ix < nx and 0 <= iy < ny:
            return (iy, ix)
        return None

    def center_of(self, iy: int, ix: int) -> tuple[float, float]:
        return (
            self.origin_xy[0] + ix * self.resolution_m,
            self.origin_xy[1] + iy * self.resolution_m,
        )

    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        """X, Y arrays [ny, nx] of the cell centres."""
        ny, nx = self.shape
        xs = self.origin_xy[0] + np.arange(nx) * self.resolution_m
        ys = self.origin_xy[1] + np.arange(ny) * self.resolution_m
        X, Y = np.meshgrid(xs, ys)
        return X, Y

    def nearest_free(self, x: float, y: float, *, max_snap_m: float = 0.75) -> tuple[int, int]:
        """The free cell whose centre is nearest (x, y), within ``max_snap_m``.

        A point off the map, in an obstacle farther than ``max_snap_m`` from free space, or not
        a number, is a :class:`RequestError` naming the point.
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            raise RequestError(f"point ({x}, {y}) is not a finite position")
        if self.cell_of(x, y) is None:
            xmin, ymin, xmax, ymax = self.bounds_xy
            raise RequestError(
                f"point ({x:.2f}, {y:.2f}) is off the map "
                f"(x in [{xmin:.2f}, {xmax:.2f}], y in [{ymin:.2f}, {ymax:.2f}])"
            )
        res = self.resolution_m
        fx = (x - self.origin_xy[0]) / res
        fy = (y - self.origin_xy[1]) / res
        k = math.ceil(max_snap_m / res) + 1
        ny, nx = self.shape
        ix0, ix1 = max(0, math.floor(fx) - k), min(nx, math.floor(fx) + k + 2)
        iy0, iy1 = max(0, math.floor(fy) - k), min(ny, math.floor(fy) + k + 2)
        window = self.free[iy0:iy1, ix0:ix1]
        if window.any():
            iys, ixs = np.nonzero(window)
            d2 = ((ixs + ix0 - fx) ** 2 + (iys + iy0 - fy) ** 2) * res * res
            best = int(np.argmin(d2))
            if d2[best] <= max_snap_m * max_snap_m + 1e-12:
                return (int(iys[best] + iy0), int(ixs[best] + ix0))
        raise RequestError(
            f"point ({x:.2f}, {y:.2f}) is not on free floor: no free cell within {max_snap_m:g} m"
        )

    @cached_property
    def _graph(self) -> csr_matrix:
        """Undirected 8-connected graph over all cells; edges only between free cells."""
        ny, nx = self.shape
        f = self.free
        idx = np.arange(ny * nx).reshape(ny, nx)
        res = self.resolution_m
        diag = res * math.sqrt(2.0)
        rows: list[np.ndarray] = []
        cols: list[np.ndarray] = []
        weights: list[np.ndarray] = []

        def add(mask: np.ndarray, a: np.ndarray, b: np.ndarray, w: float) -> None:
            rows.append(a[mask])
            cols.append(b[mask])
            weights.append(np.full(int(mask.sum()), w))

        # right and up neighbours
        add(f[:, :-1] & f[:, 1:], idx[:, :-1], idx[:, 1:], res)
        add(f[:-1, :] & f[1:, :], idx[:-1, :], idx[1:, :], res)
        # diagonals, only when both orthogonal cells they pass are free (no corner cutting)
        d1 = f[:-1, :-1] & f[1:, 1:] & f[:-1, 1:] & f[1:, :-1]
        add(d1, idx[:-1, :-1], idx[1:, 1:], diag)
        add(d1, idx[:-1, 1:], idx[1:, :-1], diag)
        r = np.concatenate(rows) if rows else np.zeros(0, dtype=np.int64)
        c = np.concatenate(cols) if cols else np.zeros(0, dtype=np.int64)
        w = np.concatenate(weights) if weights else np.zeros(0)
        n = ny * nx
        g = coo_matrix(
            (np.concatenate([w, w]), (np.concatenate([r, c]), np.concatenate([c, r]))), shape=(n, n)
        )
        return g.tocsr()

    def distances_from(self, x: float, y: float, *, limit_m: float = math.inf) -> np.ndarray:
        """float64 [ny, nx]: shortest path length (m) from the free cell nearest (x, y); inf
        where unreachable (blocked cells included) and, with ``limit_m``, where farther than
        that: the search then stops there, and costs what the cells within it cost."""
        iy, ix = self.nearest_free(x, y)
        src = iy * self.shape[1] + ix
        d = dijkstra(self._graph, directed=True, indices=src, limit=limit_m)
        return np.asarray(d, dtype=np.float64).reshape(self.shape)

    @cached_property
    def _parts(self) -> np.ndarray:
        """int32 [ny * nx]: which connected part of the free floor each cell is in (a blocked
        cell is a part of its own)."""
        _, labels = connected_components(self._graph, directed=False)
        return np.asarray(labels)

    def distances_within(self, x: float, y: float, *, limit_m: float) -> np.ndarray:
        """:meth:`distances_from` searched only to ``limit_m``, and ``limit_m`` (a lower bound)
        where a cell is reachable but farther: "reachable" (finite) stays exact, values up to
        the limit are exact, and the search costs what the cells within the limit cost."""
        d = self.distances_from(x, y, limit_m=limit_m)
        iy, ix = self.nearest_free(x, y)
        flat = d.reshape(-1)
        far = np.isinf(flat) & (self._parts == self._parts[iy * self.shape[1] + ix])
        flat[far] = limit_m
        return d

    def path(self, start_xy: tuple[float, float], goal_xy: tuple[float, float]) -> np.ndarray:
        """[k, 2] cell-centre waypoints of a shortest path, first = start snapped, last = goal
        snapped. :class:`RequestError` when the goal cannot be reached."""
        sy, sx = self.nearest_free(*start_xy)
        gy, gx = self.nearest_free(*goal_xy)
        nx = self.shape[1]
        src, dst = sy * nx + sx, gy * nx + gx
        _, pred = dijkstra(self._graph, directed=True, indices=src, return_predecessors=True)
        if src != dst and pred[dst] < 0:
            raise RequestError(
                f"no path on free floor from ({start_xy[0]:.2f}, {start_xy[1]:.2f}) "
                f"to ({goal_xy[0]:.2f}, {goal_xy[1]:.2f})"
            )
        chain = [dst]
        while chain[-1] != src:
            chain.append(int(pred[chain[-1]]))
        chain.reverse()
        ids = np.asarray(chain)
        iys, ixs = np.divmod(ids, nx)
        return np.stack(
            [
                self.origin_xy[0] + ixs * self.resolution_m,
                self.origin_xy[1] + iys * self.resolution_m,
            ],
            axis=1,
        )

    def walkable(self, points_xy: np.ndarray) -> np.ndarray:
        """bool [n]: whether each point lies on a free cell (a point on the edge between cells
        counts when any cell it touches is free: a diagonal step passes through corners)."""
        pts = np.asarray(points_xy, dtype=float).reshape(-1, 2)
        ny, nx = self.shape
        out = np.zeros(len(pts), dtype=bool)
        for ex in (-1e-6, 1e-6):
            for ey in (-1e-6, 1e-6):
                ix = np.floor((pts[:, 0] + ex - self.origin_xy[0]) / self.resolution_m + 0.5)
                iy = np.floor((pts[:, 1] + ey - self.origin_xy[1]) / self.resolution_m + 0.5)
                ix, iy = ix.astype(np.int64), iy.astype(np.int64)
                ok = (ix >= 0) & (ix < nx) & (iy >= 0) & (iy < ny)
                hit = np.zeros(len(pts), dtype=bool)
                hit[ok] = self.free[iy[ok], ix[ok]]
                out |= hit
        return out

    def predecessors_to(self, goal_xy: tuple[float, float]) -> np.ndarray:
        """int [ny * nx]: for each cell, the next cell on a shortest path to the free cell
        nearest ``goal_xy`` (-9999 where none: the goal itself, or unreachable)."""
        gy, gx = self.nearest_free(*goal_xy)
        _, pred = dijkstra(
            self._graph, directed=True, indices=gy * self.shape[1] + gx, return_predecessors=True
        )
        return np.asarray(pred, dtype=np.int64)

    def path_along(
        self,
        predecessors: np.ndarray,
        start_xy: tuple[float, float],
        goal_xy: tuple[float, float],
    ) -> np.ndarray:
        """[k, 2] cell centres from the free cell nearest ``start_xy`` to that nearest
        ``goal_xy``, along ``predecessors_to(goal_xy)``; RequestError if unreachable."""
        sy, sx = self.nearest_free(*start_xy)
        gy, gx = self.nearest_free(*goal_xy)
        nx = self.shape[1]
        goal = gy * nx + gx
        chain = [sy * nx + sx]
        while chain[-1] != goal:
            nxt = int(predecessors[chain[-1]])
            if nxt < 0 or len(chain) > predecessors.size:
                raise RequestError(
                    f"no path on free floor from ({start_xy[0]:.2f}, {start_xy[1]:.2f}) "
                    f"to ({goal_xy[0]:.2f}, {goal_xy[1]:.2f})"
                )
            chain.append(nxt)
        iys, ixs = np.divmod(np.asarray(chain), nx)
        return np.stack(
            [
                self.origin_xy[0] + ixs * self.resolution_m,
                self.origin_xy[1] + iys * self.resolution_m,
            ],
            axis=1,
        )

    def exit_point(
        self, x: float, y: float, *, from_xy: tuple[float, float]
    ) -> tuple[float, float]:
        """Where a visitor heading for (x, y) leaves the grid (paper §V-A).

        A destination on a free cell reachable from ``from_xy`` is returned as is; otherwise
        (off the map, in an obstacle, or on an island no path reaches) the centre of the free
        cell nearest (x, y) among those reachable from ``from_xy``.
        """
        if not (math.isfinite(x) and math.isfinite(y)):
            raise RequestError(f"destination ({x}, {y}) is not a finite position")
        reach = np.isfinite(self.distances_from(*from_xy))
        cell = self.cell_of(x, y)
        if cell is not None and reach[cell]:
            return (float(x), float(y))
        X, Y = self.centers()
        d2 = np.where(reach, (X - x) ** 2 + (Y - y) ** 2, np.inf)
        best = int(np.argmin(d2))
        if not math.isfinite(float(d2.flat[best])):
            raise RequestError(
                f"destination ({x:.2f}, {y:.2f}): no free cell is reachable from "
                f"({from_xy[0]:.2f}, {from_xy[1]:.2f})"
            )
        iy, ix = divmod(best, self.shape[1])
        return self.center_of(iy, ix)


def _first_hit_z(
    mesh: trimesh.Trimesh, origins: np.ndarray, directions: np.ndarray, *, chunk: int = 1 << 18
) -> np.ndarray:
    """z of each vertical ray's first hit, NaN where it hits nothing (the hit face's plane
    solved at the ray's x, y: cheaper than asking for hit locations)."""
    out = np.full(len(origins), np.nan)
    normals = np.asarray(mesh.face_normals)
    v0 = np.asarray(mesh.triangles[:, 0, :])
    ray = mesh.ray
    for s in range(0, len(origins), chunk):
        o, d = origins[s : s + chunk], directions[s : s + chunk]
        tri = np.asarray(ray.intersects_first(o, d))
        hit = tri >= 0
        t = tri[hit]
        n, p = normals[t], v0[t]
        oh = o[hit]
        nz = n[:, 2]
        # a vertical face cannot be the first hit of a vertical ray, except by rounding
        safe = np.abs(nz) > 1e-9
        z = np.where(
            safe,
            p[:, 2]
            - (n[:, 0] * (oh[:, 0] - p[:, 0]) + n[:, 1] * (oh[:, 1] - p[:, 1]))
            / np.where(safe, nz, 1.0),
            oh[:, 2],
        )
        seg = out[s : s + chunk]
        seg[hit] = z
    return out


def _enclosed(mesh: trimesh.Trimesh, points: np.ndarray, *, chunk: int = 1 << 18) -> np.ndarray:
    """bool [n]: the nearest faces straight above and below each point both face away from
    it, i.e. the point is inside a closed, consistently wound solid. A stray wrongly wound
    face alone cannot trigger it: it takes both."""
    out = np.zeros(len(points), dtype=bool)
    normals_z = np.asarray(mesh.face_normals)[:, 2]
    ray = mesh.ray
    for s in range(0, len(points), chunk):
        p = points[s : s + chunk]
        up = np.zeros_like(p)
        up[:, 2] = 1.0
        tri_up = np.asarray(ray.intersects_first(p, up))
        inside = np.zeros(len(p), dtype=bool)
        cand = tri_up >= 0
        cand[cand] = normals_z[tri_up[cand]] > 1e-6
        if cand.any():
            tri_dn = np.asarray(ray.intersects_first(p[cand], -up[cand]))
            ok = tri_dn >= 0
            ok[ok] = normals_z[tri_dn[ok]] < -1e-6
            inside[np.flatnonzero(cand)[ok]] = True
        out[s : s + chunk] = inside
    return out


def _segment_samples(
    segments_xy: np.ndarray, *, xmin: float, ymin: float, spacing_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """(iy, ix) int64 of the sub-cells touched by densely sampled points of the 2-D segments
    (at most half a sub-cell apart), sorted by row so that a band of rows is one slice."""
    if len(segments_xy) == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    a, b = segments_xy[:, 0, :], segments_xy[:, 1, :]
    length = np.linalg.norm(b - a, axis=1)
    m = np.ceil(length / (0.5 * spacing_m)).astype(np.int64) + 1  # samples per segment
    starts = np.repeat(np.cumsum(m) - m, m)
    seg = np.repeat(np.arange(len(m)), m)
    t = (np.arange(int(m.sum())) - starts) / np.maximum(m[seg] - 1, 1)
    pts = a[seg] + (b[seg] - a[seg]) * t[:, None]
    ix = np.floor((pts[:, 0] - xmin) / spacing_m).astype(np.int64)
    iy = np.floor((pts[:, 1] - ymin) / spacing_m).astype(np.int64)
    order = np.argsort(iy, kind="stable")
    return iy[order], ix[order]


def _disk_offsets(radius_m: float, spacing_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(di, dj) of the sub-cells whose centres lie within ``radius_m`` of a sub-cell's centre:
    the same test an exact Euclidean distance transform of the sub-grid makes."""
    n = int(math.floor(radius_m / spacing_m)) + 1
    di, dj = np.mgrid[-n : n + 1, -n : n + 1]
    inside = np.sqrt((di * di + dj * dj).astype(np.float64)) * spacing_m <= radius_m
    return di[inside].astype(np.int64), dj[inside].astype(np.int64)


#: Sub-cells decided per band of cell rows: bounds the memory of a build whatever the floor's
#: size (280 MB peak for the terminal's, the process included).
SUBCELLS_PER_BAND = 1 << 19


def build_navgrid(
    scenario: Scenario,
    *,
    resolution_m: float,
    agent_radius_m: float = 0.3,
    clearance_height_m: float = 1.8,
    step_height_m: float = 0.1,
) -> NavGrid:
    """Derive the navigation grid from the scenario's mesh.

    A cell is free when there is floor under its centre and nothing stands between just above
    the floor (``step_height_m``) and head height (``clearance_height_m``) within
    ``agent_radius_m`` of it. The test runs on a fine sub-grid so that thin walls and narrow
    doors come out right whatever the cell size:

    * downward rays from just above the floor find the floor (a hole or a stairwell has none);
    * horizontal cross-sections of the mesh at several heights in the band are rasterised
      (meshes need not be watertight: a wall is its faces, not its volume);
    * downward rays from head height catch anything whose top lies in the band (tables, boxes);
    * obstacles and missing floor are grown by the agent's radius: a cell is free when no bad
      sub-cell lies within ``agent_radius_m`` of the cell's centre (what an exact distance
      transform would say).

    Only a cell's centre is ever asked whether it is free, so only the sub-cells within
    ``agent_radius_m`` of some centre are decided (under half of them at the default 0.3 m
    radius and 0.8 m cells), a band of cell rows at a time, so the memory of a build does not
    grow with the floor.
    """
    if not resolution_m > 0.0:
        raise ValueError(f"resolution_m must be positive, not {resolution_m}")
    if not 0.0 <= step_height_m < clearance_height_m:
        raise ValueError("need 0 <= step_height_m < clearance_height_m")
    if agent_radius_m < 0.0:
        raise ValueError("agent_radius_m must not be negative")
    t0 = time.perf_counter()
    mesh = scenario.mesh
    floor_z = scenario.floor_z
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    nx = max(1, math.ceil((xmax - xmin) / resolution_m - 1e-9))
    ny = max(1, math.ceil((ymax - ymin) / resolution_m - 1e-9))
    # odd sub-grid factor: a cell's centre is the centre of one sub-cell
    fine = min(SUBGRID_SPACING_M, max(agent_radius_m, 0.06) / 3.0)
    k = max(1, math.ceil(resolution_m / fine - 1e-9))
    if k % 2 == 0:
        k += 1
    spacing = resolution_m / k
    sub_ny, sub_nx = ny * k, nx * k

    # cross-sections of the band between step and head height, as touched sub-cells
    band = clearance_height_m - step_height_m
    n_planes = max(3, math.ceil(band / 0.25) + 1)
    heights = floor_z + np.linspace(step_height_m + 0.02, clearance_height_m - 0.01, n_planes)
    segs: list[np.ndarray] = []
    for h in heights:
        lines = trimesh.intersections.mesh_plane(
            mesh, plane_normal=[0, 0, 1], plane_origin=[0, 0, h]
        )
        if len(lines):
            segs.append(np.asarray(lines)[:, :, :2])
    seg_iy, seg_ix = _segment_samples(
        np.concatenate(segs) if segs else np.zeros((0, 2, 2)),
        xmin=xmin,
        ymin=ymin,
        spacing_m=spacing,
    )

    di, dj = _disk_offsets(agent_radius_m, spacing)
    reach = int(np.abs(di).max())
    rows_per_band = max(1, SUBCELLS_PER_BAND // max(1, len(di) * nx))
    free = np.zeros((ny, nx), dtype=bool)
    for r0 in range(0, ny, rows_per_band):
        r1 = min(ny, r0 + rows_per_band)
        free[r0:r1] = _free_cells_of_band(
            mesh,
            rows=(r0, r1),
            nx=nx,
            k=k,
            spacing_m=spacing,
            origin_xy=(xmin, ymin),
            sub_shape=(sub_ny, sub_nx),
            offsets=(di, dj),
            reach=reach,
            segment_cells=(seg_iy, seg_ix),
            floor_z=floor_z,
            step_height_m=step_height_m,
            clearance_height_m=clearance_height_m,
        )
    grid = NavGrid(
        origin_xy=(xmin + resolution_m / 2.0, ymin + resolution_m / 2.0),
        resolution_m=float(resolution_m),
        free=free,
        floor_z=float(floor_z),
    )
    log.info(
        "navgrid %s: %d x %d cells at %.2f m, %d free (sub-grid %d x %d at %.3f m) in %.2f s",
        scenario.name,
        nx,
        ny,
        resolution_m,
        int(free.sum()),
        sub_nx,
        sub_ny,
        spacing,
        time.perf_counter() - t0,
    )
    return grid


def _free_cells_of_band(
    mesh: trimesh.Trimesh,
    *,
    rows: tuple[int, int],
    nx: int,
    k: int,
    spacing_m: float,
    origin_xy: tuple[float, float],
    sub_shape: tuple[int, int],
    offsets: tuple[np.ndarray, np.ndarray],
    reach: int,
    segment_cells: tuple[np.ndarray, np.ndarray],
    floor_z: float,
    step_height_m: float,
    clearance_height_m: float,
) -> np.ndarray:
    """bool [r1 - r0, nx]: whether each cell of cell rows ``rows`` is free. A sub-cell is bad
    without floor (within ``step_height_m``) or with something in the band above it; a cell is
    free when no bad sub-cell lies within the agent's radius (``offsets``) of its centre."""
    r0, r1 = rows
    sub_ny, sub_nx = sub_shape
    di, dj = offsets
    c = k // 2
    # the band's sub-rows, with the disks' reach above and below, clipped to the grid
    s0 = max(0, r0 * k + c - reach)
    s1 = min(sub_ny, (r1 - 1) * k + c + reach + 1)
    h = s1 - s0
    cy = (np.arange(r0, r1) * k + c)[:, None, None]  # [rows, 1, 1] global sub-row of centres
    cx = (np.arange(nx) * k + c)[None, :, None]  # [1, nx, 1]
    gy = cy + di[None, None, :]  # [rows, 1, m]
    gx = cx + dj[None, None, :]  # [1, nx, m]
    inside = (gy >= 0) & (gy < sub_ny) & (gx >= 0) & (gx < sub_nx)  # [rows, nx, m]
    local = np.where(inside, (gy - s0) * sub_nx + gx, -1)  # flat index in the band
    mark = np.zeros(h * sub_nx, dtype=bool)
    mark[local[inside]] = True
    needed = np.flatnonzero(mark)
    iy = needed // sub_nx
    ix = needed % sub_nx
    n = len(needed)
    x = origin_xy[0] + (ix + 0.5) * spacing_m
    y = origin_xy[1] + (s0 + iy + 0.5) * spacing_m

    def rays_from(z: float) -> np.ndarray:
        return np.stack([x, y, np.full(n, z)], axis=1)

    down = np.zeros((n, 3))
    down[:, 2] = -1.0
    # floor under the sub-cell: the first surface below just-above-floor is at floor level
    z_floor = _first_hit_z(mesh, rays_from(floor_z + step_height_m + 1e-3), down)
    tol = max(step_height_m, 0.02)
    bad = ~(np.abs(z_floor - floor_z) <= tol)  # NaN compares False: no floor
    # anything whose top lies in the band, seen from head height
    z_top = _first_hit_z(mesh, rays_from(floor_z + clearance_height_m), down)
    bad |= z_top > floor_z + step_height_m + 1e-3  # NaN -> False
    # inside a closed solid (a shop block, a thick pillar): from the middle of the band, the
    # first faces above and below are both seen from behind. The cross-sections only give
    # such a solid's outline, which would leave its inside as a free, unreachable island.
    bad |= _enclosed(mesh, rays_from(floor_z + (step_height_m + clearance_height_m) / 2.0))
    # the band's cross-sections
    seg_iy, seg_ix = segment_cells
    lo, hi = np.searchsorted(seg_iy, [s0, s1])
    sy, sx = seg_iy[lo:hi], seg_ix[lo:hi]
    ok = (sx >= 0) & (sx < sub_nx)
    mark[:] = False
    mark[(sy[ok] - s0) * sub_nx + sx[ok]] = True
    bad |= mark[needed]

    mark[:] = False
    mark[needed] = bad
    hits = np.where(inside, mark[np.maximum(local, 0)], False)
    return np.asarray(~hits.any(axis=2))
