"""The precomputed 3-D visibility grid (paper §V-C.2, Fig. 3).

For every free cell of the navigation grid, each precomputed eye height and each landmark: the
solid angle of the landmark's visible part, every other piece of geometry (other landmarks
included) occluding. Eye heights between the precomputed ones are interpolated linearly.

A landmark whose largest projected area is A subtends at most A/d^2 sr from distance d, so
beyond d = sqrt(A / (min_score * VISIBILITY_UNIT_SR)) it can never reach ``min_score``: cells
beyond a landmark's reach are not computed and hold 0. The cost then grows with the landmarks'
reach rather than with the floor's area.
"""

from __future__ import annotations

import io
import json
import logging
import math
import multiprocessing
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from tqdm import tqdm

from svp.errors import RequestError
from svp.models import VISIBILITY_UNIT_SR
from svp.navgrid import NavGrid
from svp.raycast import SceneRaycaster, lattice
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Version of the on-disk layout written by :meth:`VisibilityGrid.save`.
FORMAT_VERSION = 1

#: Eyes per task handed to a worker (times rays_per_landmark rays).
_RAYS_PER_TASK = 1 << 19


@dataclass(frozen=True, eq=False, kw_only=True)
class VisibilityGrid:
    """Solid angles (sr) [landmark, eye height, iy, ix] over a navigation grid's cells."""

    landmark_names: tuple[str, ...]
    eye_heights_m: np.ndarray  # [E] strictly increasing
    solid_angle_sr: np.ndarray  # float32 [L, E, ny, nx]
    origin_xy: tuple[float, float]
    resolution_m: float
    backend: str

    def __post_init__(self) -> None:
        sa = self.solid_angle_sr
        if sa.ndim != 4 or sa.shape[0] != len(self.landmark_names):
            raise ValueError("solid_angle_sr must be [landmarks, eye heights, ny, nx]")
        if self.eye_heights_m.ndim != 1 or len(self.eye_heights_m) != sa.shape[1]:
            raise ValueError("eye_heights_m must have one entry per layer of solid_angle_sr")
        if len(self.eye_heights_m) > 1 and not np.all(np.diff(self.eye_heights_m) > 0):
            raise ValueError("eye_heights_m must be strictly increasing")

    @property
    def shape(self) -> tuple[int, int]:
        """(ny, nx) of the navigation grid."""
        return (int(self.solid_angle_sr.shape[2]), int(self.solid_angle_sr.shape[3]))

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
        layers = self.solid_angle_sr[li]
        if not self.covers(eye_height_m):
            raise RequestError(
                f"eye height {eye_height_m:g} m is outside the precomputed layers "
                f"({h[0]:g}..{h[-1]:g} m)"
            )
        if eye_height_m <= h[0]:
            return layers[0].astype(np.float64)
        if eye_height_m >= h[-1]:
            return layers[-1].astype(np.float64)
        j = int(np.searchsorted(h, eye_height_m, side="right"))
        w = (eye_height_m - h[j - 1]) / (h[j] - h[j - 1])
        return (1.0 - w) * layers[j - 1].astype(np.float64) + w * layers[j].astype(np.float64)

    def covers(self, eye_height_m: float) -> bool:
        """Whether the layers bracket this eye height (within a micrometre)."""
        h = self.eye_heights_m
        return bool(h[0] - 1e-6 <= eye_height_m <= h[-1] + 1e-6)

    def score(self, landmark: str | int, eye_height_m: float) -> np.ndarray:
        """Visibility score [ny, nx]: 1 = the solid angle of a 10 deg x 10 deg patch."""
        return self.solid_angle(landmark, eye_height_m) / VISIBILITY_UNIT_SR

    def to_arrays(self, prefix: str = "") -> dict[str, np.ndarray]:
        """Plain arrays for an npz file (no pickles)."""
        meta = {
            "format_version": FORMAT_VERSION,
            "landmark_names": list(self.landmark_names),
            "origin_xy": list(self.origin_xy),
            "resolution_m": self.resolution_m,
            "backend": self.backend,
        }
        return {
            prefix + "meta": np.array(json.dumps(meta)),
            prefix + "eye_heights_m": np.asarray(self.eye_heights_m, dtype=np.float64),
            prefix + "solid_angle_sr": np.asarray(self.solid_angle_sr, dtype=np.float32),
        }

    @classmethod
    def from_arrays(cls, arrays: Any, prefix: str = "") -> VisibilityGrid:
        meta = json.loads(str(arrays[prefix + "meta"]))
        if meta.get("format_version") != FORMAT_VERSION:
            raise ValueError(
                f"visibility grid format {meta.get('format_version')} is not {FORMAT_VERSION}"
            )
        return cls(
            landmark_names=tuple(meta["landmark_names"]),
            eye_heights_m=np.asarray(arrays[prefix + "eye_heights_m"], dtype=np.float64),
            solid_angle_sr=np.asarray(arrays[prefix + "solid_angle_sr"], dtype=np.float32),
            origin_xy=(float(meta["origin_xy"][0]), float(meta["origin_xy"][1])),
            resolution_m=float(meta["resolution_m"]),
            backend=str(meta["backend"]),
        )

    def save(self, path: Path) -> None:
        """Write an npz file atomically (a reader never sees half a file)."""
        write_npz_atomic(Path(path), self.to_arrays())

    @classmethod
    def load(cls, path: Path) -> VisibilityGrid:
        with np.load(Path(path), allow_pickle=False) as z:
            return cls.from_arrays(z)


def write_npz_atomic(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """Compressed npz through a temporary file in the same folder and ``os.replace``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(buf.getbuffer())
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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
    """Distance beyond which the landmark cannot reach ``min_score`` (FACTS.md)."""
    if min_score <= 0.0:
        return math.inf
    return math.sqrt(max_projected_area(mesh) / (min_score * VISIBILITY_UNIT_SR))


def _distance_to_box(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.maximum(np.maximum(lo - points, points - hi), 0.0), axis=1)


# --- worker processes ---------------------------------------------------------------------

_WORKER_RAYCASTER: SceneRaycaster | None = None


def _worker_init(arrays: dict[str, Any]) -> None:
    global _WORKER_RAYCASTER
    _WORKER_RAYCASTER = SceneRaycaster.from_arrays(**arrays)


def _worker_task(
    task_id: int, eyes: np.ndarray, landmark: int, rays: int
) -> tuple[int, np.ndarray]:
    assert _WORKER_RAYCASTER is not None, "worker not initialised"
    return task_id, _WORKER_RAYCASTER.landmark_solid_angles(eyes, landmark, rays=rays)


@dataclass(frozen=True, kw_only=True)
class _Task:
    landmark: int
    height: int
    flat_cells: np.ndarray  # indices into the flattened [ny * nx] grid
    eyes: np.ndarray  # [m, 3]


def _plan_tasks(
    scenario: Scenario,
    navgrid: NavGrid,
    heights: np.ndarray,
    *,
    rays: int,
    min_score: float,
) -> Iterator[_Task]:
    X, Y = navgrid.centers()
    free = navgrid.free.ravel()
    flat = np.flatnonzero(free)
    xy = np.stack([X.ravel()[flat], Y.ravel()[flat]], axis=1)
    per_task = max(16, _RAYS_PER_TASK // rays)
    for lm in scenario.landmarks:
        reach = landmark_reach_m(lm.mesh, min_score=min_score)
        lo, hi = lm.mesh.bounds[0], lm.mesh.bounds[1]
        log.debug("landmark %s: reach %.1f m", lm.name, reach)
        for ei, h in enumerate(heights):
            eyes = np.concatenate([xy, np.full((len(xy), 1), navgrid.floor_z + h)], axis=1)
            near = _distance_to_box(eyes, lo, hi) <= reach
            cells, eyes = flat[near], eyes[near]
            for s in range(0, len(cells), per_task):
                yield _Task(
                    landmark=lm.index,
                    height=ei,
                    flat_cells=cells[s : s + per_task],
                    eyes=eyes[s : s + per_task],
                )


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
    tasks = _plan_tasks(scenario, navgrid, heights, rays=1 << 30, min_score=min_score)
    return sum(len(t.flat_cells) for t in tasks)


def build_visibility_grid(
    scenario: Scenario,
    navgrid: NavGrid,
    *,
    eye_heights_m: Sequence[float],
    rays_per_landmark: int = 1024,
    min_score: float = 0.05,
    workers: int = 2,
    progress: bool = False,
) -> VisibilityGrid:
    """Ray-cast the visible solid angle of every landmark from every free cell and eye height.

    ``workers`` > 1 runs chunks of cells in that many processes (Embree gives threads nothing
    useful); each rebuilds the ray caster once. ``progress`` shows a tqdm bar on stderr.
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
    out = np.zeros((L, E, ny * nx), dtype=np.float32)
    tasks = list(
        _plan_tasks(scenario, navgrid, heights, rays=rays_per_landmark, min_score=min_score)
    )
    n_eyes = sum(len(t.flat_cells) for t in tasks)
    n_rays = n_eyes * rays_per_landmark
    bar = tqdm(
        total=n_eyes,
        disable=not progress,
        file=sys.stderr,
        unit="view",
        unit_scale=True,
        mininterval=0.5,
        desc=f"visibility {scenario.name}",
    )

    def store(task: _Task, values: np.ndarray) -> None:
        out[task.landmark, task.height, task.flat_cells] = values
        bar.update(len(task.flat_cells))

    use_pool = workers > 1 and len(tasks) > 1 and n_rays > 2 * _RAYS_PER_TASK
    try:
        if not use_pool:
            caster = SceneRaycaster(scenario)
            for task in tasks:
                store(
                    task,
                    caster.landmark_solid_angles(task.eyes, task.landmark, rays=rays_per_landmark),
                )
        else:
            arrays = {
                "vertices": np.asarray(scenario.mesh.vertices),
                "faces": np.asarray(scenario.mesh.faces),
                "face_group": np.asarray(scenario.face_landmarks.face_group),
                "groups": np.asarray(scenario.face_landmarks.groups),
                "landmark_names": tuple(lm.name for lm in scenario.landmarks),
                "landmark_vertices": [np.asarray(lm.mesh.vertices) for lm in scenario.landmarks],
            }
            # spawn: a forked child would inherit Embree's threads in an unknown state
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(
                max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(arrays,)
            ) as pool:
                futures = [
                    pool.submit(_worker_task, i, t.eyes, t.landmark, rays_per_landmark)
                    for i, t in enumerate(tasks)
                ]
                for fut in as_completed(futures):
                    i, values = fut.result()
                    store(tasks[i], values)
    finally:
        bar.close()
    out[:, :, ~navgrid.free.ravel()] = 0.0
    dt = time.perf_counter() - t0
    log.info(
        "visibility grid %s: %d landmarks x %d heights over %d free cells: %d views computed "
        "(%.0f %% of all), %.3g rays in %.1f s (%.3g rays/s, %d worker%s)",
        scenario.name,
        L,
        E,
        int(navgrid.free.sum()),
        n_eyes,
        100.0 * n_eyes / max(1, L * E * int(navgrid.free.sum())),
        float(n_rays),
        dt,
        n_rays / dt if dt > 0 else 0.0,
        workers if use_pool else 1,
        "s" if use_pool and workers > 1 else "",
    )
    return VisibilityGrid(
        landmark_names=tuple(lm.name for lm in scenario.landmarks),
        eye_heights_m=heights,
        solid_angle_sr=out.reshape(L, E, ny, nx),
        origin_xy=navgrid.origin_xy,
        resolution_m=navgrid.resolution_m,
        backend="ray",
    )


#: Visibility backends by name: each has the signature of :func:`build_visibility_grid`.
#: "render" is registered by ``svp.render`` when imported.
BACKENDS: dict[str, Callable[..., VisibilityGrid]] = {"ray": build_visibility_grid}
