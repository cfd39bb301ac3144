"""The precomputed 3-D visibility grid (paper §V-C.2, Fig. 3): how well each landmark is seen
from every free cell, so the planner looks scores up instead of casting rays for each request.
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from tqdm import tqdm

from svp.errors import RequestError
from svp.models import VISIBILITY_UNIT_SR
from svp.navgrid import NavGrid
from svp.npzstore import LazyNpz, write_npz_atomic
from svp.quantise import LOG_STEP, SCORE_MIN, decode_sr, encode_sr
from svp.raycast import lattice
from svp.raypool import RayTask, run_ray_tasks
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Version of the on-disk layout written by :meth:`VisibilityGrid.save`: 2 holds each landmark's
#: window of cells (exact float32 solid angles, or uint16 score codes of ``svp.quantise``).
FORMAT_VERSION = 2

#: How a window's values are stored (the ``values`` entry of the file's meta).
EXACT_VALUES = "sr_float32"
QUANTISED_VALUES = "score_log_uint16"

#: Eyes per task handed to a worker (times rays_per_landmark rays).
_RAYS_PER_TASK = 1 << 19


@dataclass(frozen=True, kw_only=True)
class Window:
    """One landmark's layers over the smallest block of cells that holds anything (rows
    ``iy0`` .., columns ``ix0`` ..): a landmark is seen from a small part of a large floor."""

    iy0: int
    ix0: int
    values: np.ndarray  # [E, h, w]: float32 solid angles (sr), or uint16 codes (svp.quantise)

    @property
    def rows(self) -> slice:
        return slice(self.iy0, self.iy0 + int(self.values.shape[1]))

    @property
    def cols(self) -> slice:
        return slice(self.ix0, self.ix0 + int(self.values.shape[2]))

    @property
    def quantised(self) -> bool:
        return bool(self.values.dtype == np.uint16)

    def solid_angle_sr(self) -> np.ndarray:
        """float32 [E, h, w] solid angles (decoded when quantised)."""
        if self.quantised:
            return decode_sr(self.values)
        return np.asarray(self.values, dtype=np.float32)

    def tight(self) -> Window:
        """The same values over the smallest window holding every nonzero one."""
        seen = np.any(np.asarray(self.values) != 0, axis=0)
        rows, cols = np.flatnonzero(seen.any(axis=1)), np.flatnonzero(seen.any(axis=0))
        if len(rows) == 0:
            return Window(iy0=0, ix0=0, values=self.values[:, :0, :0].copy())
        r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
        return Window(
            iy0=self.iy0 + r0,
            ix0=self.ix0 + c0,
            values=np.ascontiguousarray(self.values[:, r0:r1, c0:c1]),
        )


class VisibilityGrid:
    """Solid angles (sr) [landmark, eye height, iy, ix] over a navigation grid's cells.

    For every free cell of the navigation grid, each precomputed eye height and each landmark:
    the solid angle of the landmark's visible part, every other piece of geometry (other
    landmarks included) occluding. Eye heights between the precomputed ones are interpolated
    linearly (:meth:`solid_angle`).

    Held per landmark as a :class:`Window`, so memory and files grow with the landmarks'
    reach, not the floor's area; zero outside it. Built from rays the values are exact
    float32; from the cache they are 16-bit codes (``svp.quantise``: within 0.012 %),
    each landmark read (or memory-mapped) when first asked for.
    """

    def __init__(
        self,
        *,
        landmark_names: Sequence[str],
        eye_heights_m: np.ndarray,
        origin_xy: tuple[float, float],
        resolution_m: float,
        backend: str,
        solid_angle_sr: np.ndarray | None = None,
        windows: Sequence[Window] | None = None,
        shape: tuple[int, int] | None = None,
        fetch: Callable[[int], Window] | None = None,
    ) -> None:
        """Either ``solid_angle_sr`` (dense float32 [L, E, ny, nx]), or ``shape`` with the
        ``windows`` (or a ``fetch`` that reads window i when first asked for)."""
        self.landmark_names = tuple(landmark_names)
        self.eye_heights_m = np.asarray(eye_heights_m, dtype=np.float64)
        self.origin_xy = (float(origin_xy[0]), float(origin_xy[1]))
        self.resolution_m = float(resolution_m)
        self.backend = backend
        L, E = len(self.landmark_names), len(self.eye_heights_m)
        if self.eye_heights_m.ndim != 1:
            raise ValueError("eye_heights_m must be one-dimensional")
        if E > 1 and not np.all(np.diff(self.eye_heights_m) > 0):
            raise ValueError("eye_heights_m must be strictly increasing")
        self._fetch = fetch
        if solid_angle_sr is not None:
            sa = np.asarray(solid_angle_sr, dtype=np.float32)
            if sa.ndim != 4 or sa.shape[0] != L:
                raise ValueError("solid_angle_sr must be [landmarks, eye heights, ny, nx]")
            if sa.shape[1] != E:
                raise ValueError("eye_heights_m must have one entry per layer of solid_angle_sr")
            self._shape = (int(sa.shape[2]), int(sa.shape[3]))
            self._windows: list[Window | None] = [
                Window(iy0=0, ix0=0, values=sa[i]).tight() for i in range(L)
            ]
            return
        if shape is None or (windows is None) == (fetch is None):
            raise ValueError("give solid_angle_sr, or shape with windows or fetch")
        self._shape = (int(shape[0]), int(shape[1]))
        self._windows = [None] * L if windows is None else list(windows)
        if len(self._windows) != L:
            raise ValueError("one window per landmark")
        for w in self._windows:
            if w is not None:
                self._check(w)

    def _check(self, w: Window) -> None:
        ny, nx = self._shape
        v = w.values
        if v.ndim != 3 or v.shape[0] != len(self.eye_heights_m):
            raise ValueError("a window's values must be [eye heights, h, w]")
        if v.dtype not in (np.float32, np.uint16):
            raise ValueError(f"a window holds float32 or uint16 values, not {v.dtype}")
        inside = 0 <= w.iy0 and w.iy0 + v.shape[1] <= ny and 0 <= w.ix0 and w.ix0 + v.shape[2] <= nx
        if not inside:
            raise ValueError("a window lies outside the grid")

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) of the navigation grid."""
        return self._shape

    def window(self, landmark: str | int) -> Window:
        """The landmark's window (read from the file on first use when loaded lazily)."""
        li = self._layer_index(landmark)
        w = self._windows[li]
        if w is None:
            assert self._fetch is not None
            w = self._fetch(li)
            self._check(w)
            self._windows[li] = w
        return w

    @property
    def quantised(self) -> bool:
        """Whether the values are 16-bit codes (as the cache holds them)."""
        return any(self.window(i).quantised for i in range(len(self.landmark_names)))

    @property
    def nbytes(self) -> int:
        """Bytes of the values held (every window)."""
        return sum(int(self.window(i).values.nbytes) for i in range(len(self.landmark_names)))

    def layers_sr(self, landmark: str | int) -> np.ndarray:
        """float32 [E, ny, nx]: one landmark's solid angles at every precomputed height."""
        w = self.window(landmark)
        out = np.zeros((len(self.eye_heights_m), *self._shape), dtype=np.float32)
        out[:, w.rows, w.cols] = w.solid_angle_sr()
        return out

    @property
    def solid_angle_sr(self) -> np.ndarray:
        """float32 [L, E, ny, nx], dense: a copy for small grids, tests and pictures (a large
        site's is what the windows avoid; use :meth:`solid_angle` or :meth:`layers_sr`)."""
        if not self.landmark_names:
            return np.zeros((0, len(self.eye_heights_m), *self._shape), dtype=np.float32)
        return np.stack([self.layers_sr(i) for i in range(len(self.landmark_names))])

    def index(self, landmark: str) -> int:
        try:
            return self.landmark_names.index(landmark)
        except ValueError:
            raise RequestError(
                f"unknown landmark {landmark!r} (known: {', '.join(self.landmark_names)})"
            ) from None

    def _layer_index(self, landmark: str | int) -> int:
        if isinstance(landmark, str):
            return self.index(landmark)
        i = int(landmark)
        if not 0 <= i < len(self.landmark_names):
            raise RequestError(
                f"landmark index {i} out of range (0..{len(self.landmark_names) - 1})"
            )
        return i

    def solid_angle(self, landmark: str | int, eye_height_m: float) -> np.ndarray:
        """float64 [ny, nx]: linear interpolation between the two precomputed heights around
        ``eye_height_m``. A height outside them is refused, never clamped: a 0.9 m eye does not
        see what a 1.1 m one does (the planner measures such heights itself)."""
        li = self._layer_index(landmark)
        if not math.isfinite(eye_height_m):
            raise RequestError(f"eye height {eye_height_m} is not a finite number")
        h = self.eye_heights_m
        if not self.covers(eye_height_m):
            raise RequestError(
                f"eye height {eye_height_m:g} m is outside the precomputed layers "
                f"({h[0]:g}..{h[-1]:g} m)"
            )
        w = self.window(li)
        layers = w.solid_angle_sr()
        out = np.zeros(self._shape, dtype=np.float64)
        if eye_height_m <= h[0]:
            out[w.rows, w.cols] = layers[0]
        elif eye_height_m >= h[-1]:
            out[w.rows, w.cols] = layers[-1]
        else:
            j = int(np.searchsorted(h, eye_height_m, side="right"))
            t = (eye_height_m - h[j - 1]) / (h[j] - h[j - 1])
            out[w.rows, w.cols] = (1.0 - t) * layers[j - 1].astype(np.float64) + t * layers[
                j
            ].astype(np.float64)
        return out

    def covers(self, eye_height_m: float) -> bool:
        """Whether the layers bracket this eye height (within a micrometre)."""
        h = self.eye_heights_m
        return bool(h[0] - 1e-6 <= eye_height_m <= h[-1] + 1e-6)

    def score(self, landmark: str | int, eye_height_m: float) -> np.ndarray:
        """Visibility score [ny, nx]: 1 = the solid angle of a 10 deg x 10 deg patch."""
        return self.solid_angle(landmark, eye_height_m) / VISIBILITY_UNIT_SR

    def quantise(self) -> VisibilityGrid:
        """The same grid with 16-bit codes (what the cache stores and gives back)."""
        windows = []
        for i in range(len(self.landmark_names)):
            w = self.window(i)
            if not w.quantised:
                w = Window(iy0=w.iy0, ix0=w.ix0, values=encode_sr(w.values)).tight()
            windows.append(w)
        return self._with(windows)

    def _with(self, windows: Sequence[Window]) -> VisibilityGrid:
        return VisibilityGrid(
            landmark_names=self.landmark_names,
            eye_heights_m=self.eye_heights_m,
            origin_xy=self.origin_xy,
            resolution_m=self.resolution_m,
            backend=self.backend,
            windows=windows,
            shape=self._shape,
        )

    def to_arrays(self, prefix: str = "", *, quantise: bool = False) -> dict[str, np.ndarray]:
        """Plain arrays for an npz file (no pickles): the meta, the heights, a table of the
        windows (iy0, ix0, h, w) and one array per landmark. ``quantise``: 16-bit codes
        (within ``svp.quantise.MAX_RELATIVE_ERROR``) instead of exact float32 values."""
        grid = self.quantise() if quantise else self
        windows = [grid.window(i) for i in range(len(self.landmark_names))]
        coded = quantise or any(w.quantised for w in windows)
        meta = {
            "format_version": FORMAT_VERSION,
            "landmark_names": list(self.landmark_names),
            "origin_xy": list(self.origin_xy),
            "resolution_m": self.resolution_m,
            "backend": self.backend,
            "shape": list(self._shape),
            "values": QUANTISED_VALUES if coded else EXACT_VALUES,
            "score_min": SCORE_MIN,
            "log_step": LOG_STEP,
        }
        arrays = {
            prefix + "meta": np.array(json.dumps(meta)),
            prefix + "eye_heights_m": np.asarray(self.eye_heights_m, dtype=np.float64),
            prefix + "windows": np.array(
                [[w.iy0, w.ix0, w.values.shape[1], w.values.shape[2]] for w in windows],
                dtype=np.int64,
            ).reshape(-1, 4),
        }
        for i, w in enumerate(windows):
            values = encode_sr(w.values) if coded and not w.quantised else w.values
            arrays[f"{prefix}lm{i:05d}"] = np.ascontiguousarray(values)
        return arrays

    @classmethod
    def from_arrays(cls, arrays: Any, prefix: str = "", *, lazy: bool = False) -> VisibilityGrid:
        """The grid of :meth:`to_arrays`' arrays (a mapping: a dict, an npz). ``lazy``: read
        each landmark's array when first asked for (the mapping must stay open)."""
        meta = json.loads(str(arrays[prefix + "meta"]))
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"visibility grid format {meta.get('format_version')} is not {FORMAT_VERSION}"
            )
        values = meta.get("values")
        if values == QUANTISED_VALUES and (
            meta.get("score_min") != SCORE_MIN or meta.get("log_step") != LOG_STEP
        ):
            raise ValueError("the file's score codes are not those of svp.quantise")
        if values not in (EXACT_VALUES, QUANTISED_VALUES):
            raise ValueError(f"unknown visibility values {values!r}")
        dtype = np.uint16 if values == QUANTISED_VALUES else np.float32
        table = np.asarray(arrays[prefix + "windows"], dtype=np.int64).reshape(-1, 4)
        names = tuple(meta["landmark_names"])
        if len(table) != len(names):
            raise ValueError("one window per landmark")

        def fetch(i: int) -> Window:
            block = arrays[f"{prefix}lm{i:05d}"]
            if block.dtype != dtype or tuple(block.shape[1:]) != tuple(table[i, 2:]):
                raise ValueError(f"landmark {i}'s window does not match the table")
            return Window(iy0=int(table[i, 0]), ix0=int(table[i, 1]), values=block)

        return cls(
            landmark_names=names,
            eye_heights_m=np.asarray(arrays[prefix + "eye_heights_m"], dtype=np.float64),
            origin_xy=(float(meta["origin_xy"][0]), float(meta["origin_xy"][1])),
            resolution_m=float(meta["resolution_m"]),
            backend=str(meta["backend"]),
            shape=(int(meta["shape"][0]), int(meta["shape"][1])),
            fetch=fetch if lazy else None,
            windows=None if lazy else [fetch(i) for i in range(len(names))],
        )

    def save(self, path: Path, *, quantise: bool = False, compress: bool = True) -> None:
        """Write an npz file atomically (a reader never sees half a file); ``compress=False``
        stores the windows uncompressed, memory-mapped when loaded."""
        write_npz_atomic(Path(path), self.to_arrays(quantise=quantise), compress=compress)

    @classmethod
    def load(cls, path: Path) -> VisibilityGrid:
        """The grid of a file :meth:`save` wrote, each landmark read when first asked for."""
        return cls.from_arrays(LazyNpz(Path(path)), lazy=True)


def max_projected_area(mesh: trimesh.Trimesh, *, directions: int = 1500) -> float:
    """Upper estimate of the largest area the mesh shows in any direction (m^2).

    sum_i A_i |n_i . u| counts every surface crossing of a line along u: once for an open
    sheet, at least twice for a closed surface. Maximised over a dense set of directions (and
    the largest faces' normals), with a small margin for the gaps between them.
    """
    areas = np.asarray(mesh.area_faces, dtype=np.float64)
    normals = np.asarray(mesh.face_normals, dtype=np.float64)
    if len(areas) == 0:
        return 0.0
    u, phi = lattice(directions)
    cz = 1.0 - u  # upper hemisphere suffices: |n . u| is even in u
    sz = np.sqrt(1.0 - cz * cz)
    dirs = np.stack([sz * np.cos(phi), sz * np.sin(phi), cz], axis=1)
    top = np.argsort(areas)[-32:]
    dirs = np.concatenate([dirs, normals[top]])
    best = np.zeros(len(dirs))
    for s in range(0, len(areas), 4096):
        best += np.abs(normals[s : s + 4096] @ dirs.T).T @ areas[s : s + 4096]
    area = float(best.max())
    if mesh.is_watertight:
        area /= 2.0
    return area * 1.03


def landmark_reach_m(mesh: trimesh.Trimesh, *, min_score: float) -> float:
    """Distance beyond which the landmark cannot reach ``min_score`` (docs/sources.md).

    A landmark whose largest projected area is A subtends at most A/d^2 sr from distance d, so
    beyond d = sqrt(A / (min_score * VISIBILITY_UNIT_SR)) it can never reach ``min_score``.
    """
    if min_score <= 0.0:
        return math.inf
    return math.sqrt(max_projected_area(mesh) / (min_score * VISIBILITY_UNIT_SR))


def _distance_to_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=1)


@dataclass(frozen=True, kw_only=True)
class _Task:
    landmark: int
    height: int
    flat_cells: np.ndarray  # indices into the flattened [ny * nx] grid
    eyes: np.ndarray  # [m, 3]


def _near_cells(
    scenario: Scenario, navgrid: NavGrid, heights: np.ndarray, *, min_score: float
) -> Iterator[tuple[int, int, np.ndarray]]:
    """(landmark, height index, flat indices of the free cells within its reach)."""
    X, Y = navgrid.centers()
    flat = np.flatnonzero(navgrid.free.ravel())
    xy = np.stack([X.ravel()[flat], Y.ravel()[flat]], axis=1)
    for lm in scenario.landmarks:
        reach = landmark_reach_m(lm.mesh, min_score=min_score)
        lo, hi = lm.mesh.bounds[0], lm.mesh.bounds[1]
        log.debug("landmark %s: reach %.1f m", lm.name, reach)
        for ei, h in enumerate(heights):
            eyes = np.concatenate([xy, np.full((len(xy), 1), navgrid.floor_z + h)], axis=1)
            yield lm.index, ei, flat[_distance_to_box(eyes, lo, hi) <= reach]


def _plan_tasks(
    scenario: Scenario,
    navgrid: NavGrid,
    heights: np.ndarray,
    *,
    rays: int,
    min_score: float,
) -> Iterator[_Task]:
    """The build's tasks, made as they are asked for (a large site's eyes never all at once)."""
    X, Y = navgrid.centers()
    Xf, Yf = X.ravel(), Y.ravel()
    per_task = _eyes_per_task(rays)
    for li, ei, cells in _near_cells(scenario, navgrid, heights, min_score=min_score):
        z = navgrid.floor_z + heights[ei]
        for s in range(0, len(cells), per_task):
            c = cells[s : s + per_task]
            yield _Task(
                landmark=li,
                height=ei,
                flat_cells=c,
                eyes=np.stack([Xf[c], Yf[c], np.full(len(c), z)], axis=1),
            )


def _eyes_per_task(rays: int) -> int:
    return max(16, _RAYS_PER_TASK // rays)


def views_within_reach(
    scenario: Scenario,
    navgrid: NavGrid,
    *,
    eye_heights_m: Sequence[float],
    min_score: float = 0.05,
) -> int:
    """How many (landmark, eye height, free cell) views a build computes: each casts
    ``rays_per_landmark`` rays (the rest lie beyond their landmark's reach)."""
    heights = np.asarray(list(eye_heights_m), dtype=np.float64)
    return sum(len(c) for _, _, c in _near_cells(scenario, navgrid, heights, min_score=min_score))


def build_visibility_grid(
    scenario: Scenario,
    navgrid: NavGrid,
    *,
    eye_heights_m: Sequence[float],
    rays_per_landmark: int = 1024,
    min_score: float = 0.05,
    workers: int = 2,
    progress: bool = False,
    scheduler: str | None = None,
) -> VisibilityGrid:
    """Ray-cast the visible solid angle of every landmark from every free cell and eye height.

    ``workers`` > 1 runs chunks of cells in that many processes (Embree gives threads nothing
    useful); each rebuilds the ray caster once. ``scheduler`` (a dask.distributed address)
    runs them on that cluster instead, with the same result. ``progress`` shows a tqdm bar on
    stderr. Each landmark's values are kept over the window of cells within its reach only.

    Cells beyond a landmark's reach (:func:`landmark_reach_m`) are not computed and hold 0, so
    the cost grows with the landmarks' reach rather than with the floor's area, and so does the
    memory (:class:`Window`). Where the rays are cast (here, local processes, a dask cluster) is
    :mod:`svp.raypool`'s business.
    """
    heights = np.asarray(list(eye_heights_m), dtype=np.float64)
    if heights.ndim != 1 or len(heights) == 0 or not np.all(np.isfinite(heights)):
        raise ValueError("eye_heights_m must be a non-empty list of finite heights")
    if len(heights) > 1 and not np.all(np.diff(heights) > 0):
        raise ValueError("eye_heights_m must be strictly increasing")
    if rays_per_landmark < 16:
        raise ValueError("rays_per_landmark must be at least 16")
    if workers < 1:
        raise ValueError("workers must be at least 1")
    t0 = time.perf_counter()
    L, E = len(scenario.landmarks), len(heights)
    ny, nx = navgrid.shape
    near = [
        (li, ei, len(c), _cell_box(c, nx))
        for li, ei, c in _near_cells(scenario, navgrid, heights, min_score=min_score)
    ]
    blocks = _window_blocks(near, n_landmarks=L, n_heights=E)
    n_eyes = sum(n for _, _, n, _ in near)
    n_rays = n_eyes * rays_per_landmark
    per_task = _eyes_per_task(rays_per_landmark)
    n_tasks = sum(-(-n // per_task) for _, _, n, _ in near)
    use_pool = workers > 1 and n_tasks > 1 and n_rays > 2 * _RAYS_PER_TASK
    in_flight: dict[int, _Task] = {}

    def ray_tasks() -> Iterator[RayTask]:
        plan = _plan_tasks(scenario, navgrid, heights, rays=rays_per_landmark, min_score=min_score)
        for i, t in enumerate(plan):
            in_flight[i] = t
            yield RayTask(landmark=t.landmark, eyes=t.eyes)

    results = run_ray_tasks(
        ray_tasks(),
        scenario=scenario,
        rays=rays_per_landmark,
        workers=workers if use_pool else 1,
        scheduler=scheduler,
    )
    bar = tqdm(
        total=n_eyes,
        disable=not progress,
        file=sys.stderr,
        unit="view",
        unit_scale=True,
        mininterval=0.5,
        desc=f"visibility {scenario.name}",
    )
    try:
        for i, values in results:
            t = in_flight.pop(i)
            iy0, ix0, block = blocks[t.landmark]
            iy, ix = np.divmod(t.flat_cells, nx)
            block[t.height, iy - iy0, ix - ix0] = values
            bar.update(len(t.flat_cells))
    finally:
        bar.close()
    dt = time.perf_counter() - t0
    ran = (
        f"on the cluster at {scheduler}"
        if scheduler is not None
        else f"{workers} workers"
        if use_pool
        else "1 worker"
    )
    log.info(
        "visibility grid %s: %d landmarks x %d heights over %d free cells: %d views computed "
        "(%.0f %% of all), %.3g rays in %.1f s (%.3g rays/s, %s)",
        scenario.name,
        L,
        E,
        int(navgrid.free.sum()),
        n_eyes,
        100.0 * n_eyes / max(1, L * E * int(navgrid.free.sum())),
        float(n_rays),
        dt,
        n_rays / dt if dt > 0 else 0.0,
        ran,
    )
    return VisibilityGrid(
        landmark_names=tuple(lm.name for lm in scenario.landmarks),
        eye_heights_m=heights,
        windows=[Window(iy0=iy0, ix0=ix0, values=block).tight() for iy0, ix0, block in blocks],
        shape=(ny, nx),
        origin_xy=navgrid.origin_xy,
        resolution_m=navgrid.resolution_m,
        backend="ray",
    )


def _cell_box(flat_cells: np.ndarray, nx: int) -> tuple[int, int, int, int] | None:
    """(iy0, ix0, iy1, ix1), inclusive, of flat cell indices; None for none."""
    if len(flat_cells) == 0:
        return None
    iy, ix = np.divmod(flat_cells, nx)
    return int(iy.min()), int(ix.min()), int(iy.max()), int(ix.max())


def _window_blocks(
    near: Sequence[tuple[int, int, int, tuple[int, int, int, int] | None]],
    *,
    n_landmarks: int,
    n_heights: int,
) -> list[tuple[int, int, np.ndarray]]:
    """(iy0, ix0, zeros float32 [E, h, w]) per landmark: the window of the cells it is cast
    from (``near``: landmark, height, count, box of those cells), never the whole floor."""
    boxes: list[list[tuple[int, int, int, int]]] = [[] for _ in range(n_landmarks)]
    for li, _, _, box in near:
        if box is not None:
            boxes[li].append(box)
    out = []
    for b in boxes:
        if not b:
            out.append((0, 0, np.zeros((n_heights, 0, 0), dtype=np.float32)))
            continue
        a = np.array(b)
        iy0, ix0 = int(a[:, 0].min()), int(a[:, 1].min())
        h, w = int(a[:, 2].max()) - iy0 + 1, int(a[:, 3].max()) - ix0 + 1
        out.append((iy0, ix0, np.zeros((n_heights, h, w), dtype=np.float32)))
    return out


#: Visibility backends by name: each has the signature of :func:`build_visibility_grid`.
#: "render" is registered by ``svp.render`` when imported.
BACKENDS: dict[str, Callable[..., VisibilityGrid]] = {"ray": build_visibility_grid}
