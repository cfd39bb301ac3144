"""Visibility by rendering, as the paper does it (§V-C.2): the second visibility backend.

Each landmark gets a unique colour, every other triangle is drawn as an occluder, and the scene
is rendered offscreen (pyrender through EGL, Mesa's llvmpipe on the CPU) onto the faces of a
cube map: six 90° views, so no view is distorted beyond the paper's 90° limit. Each pixel is
weighted by its exact solid angle, so a landmark's solid angle is the sum of the weights of its
pixels. Only the faces that some landmark's bounding cone touches are rendered, and landmarks
whose bounding cone is smaller than the ``min_score`` threshold are skipped from that cell.

Importing this module registers the backend as ``svp.visibility.BACKENDS["render"]``; the grid
it returns has the same format as the ray backend's, so the planner cannot tell them apart.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType
from typing import Any

import numpy as np
import trimesh

from svp.errors import SvpError
from svp.models import VISIBILITY_UNIT_SR

log = logging.getLogger(__name__)

#: Debian packages that give pyrender an EGL context on the CPU (Mesa llvmpipe).
EGL_PACKAGES: tuple[str, ...] = (
    "libegl1",
    "libegl-mesa0",
    "libgl1-mesa-dri",
    "libgbm1",
    "libopengl0",
    "libgl1",
)
EGL_HINT = "render backend needs EGL: apt-get install " + " ".join(EGL_PACKAGES)

#: Pixels along each edge of a cube-map face: 0.7 % error on the total against 1024 px (FACTS.md).
DEFAULT_FACE_PX = 128
#: Near clipping plane. Cell centres stand in free space, far closer to nothing than this.
ZNEAR_M = 0.01
#: Below this many viewpoints, worker processes cost more to start than they save.
MIN_VIEWPOINTS_PER_WORKER = 400

#: Unit vectors of the six cube-map faces (forward) and an up vector for each.
CUBE_FACES: tuple[tuple[tuple[float, float, float], tuple[float, float, float]], ...] = (
    ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)),
)
#: Angle between a face's axis and the corners of its 90° frustum.
FACE_HALF_DIAGONAL_RAD = math.atan(math.sqrt(2.0))


class RenderUnavailableError(SvpError, RuntimeError):
    """No OpenGL context can be made here (EGL missing): the ray backend still works."""


def import_pyrender() -> ModuleType:
    """Import pyrender headless: EGL platform and the numpy 2 shim must precede the import."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    if not hasattr(np, "infty"):
        np.infty = np.inf  # type: ignore[attr-defined]  # pyrender/mesh.py uses the removed name
    try:
        import pyrender
    except Exception as exc:  # ImportError, OSError, OpenGL errors: all mean "no EGL here"
        raise RenderUnavailableError(f"{EGL_HINT} ({type(exc).__name__}: {exc})") from exc
    return pyrender


def offscreen_renderer(width_px: int, height_px: int) -> Any:
    """A pyrender OffscreenRenderer, or one clear error line when no context can be made."""
    pyrender = import_pyrender()
    try:
        return pyrender.OffscreenRenderer(width_px, height_px)
    except Exception as exc:
        raise RenderUnavailableError(f"{EGL_HINT} ({type(exc).__name__}: {exc})") from exc


@lru_cache(maxsize=1)
def egl_status() -> str | None:
    """None when an offscreen context works here, else the reason it does not (for test skips)."""
    try:
        renderer = offscreen_renderer(8, 8)
    except RenderUnavailableError as exc:
        return str(exc)
    renderer.delete()
    return None


def face_solid_angles_sr(face_px: int) -> np.ndarray:
    """Exact solid angle of each pixel of a 90° cube-map face (FACTS.md), float64[px, px].

    F(x, y) = atan2(x·y, √(1+x²+y²)) integrated over each pixel's rectangle on the plane z = 1;
    the six faces sum to 4π.
    """
    edges = np.linspace(-1.0, 1.0, face_px + 1)
    x, y = np.meshgrid(edges, edges, indexing="xy")
    F = np.arctan2(x * y, np.sqrt(1.0 + x * x + y * y))
    return np.asarray(F[1:, 1:] - F[1:, :-1] - F[:-1, 1:] + F[:-1, :-1])


def camera_pose(eye: np.ndarray, forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """4x4 pose of a pyrender camera (looks down its -z, y up) at ``eye`` facing ``forward``."""
    f = np.asarray(forward, dtype=float)
    f = f / np.linalg.norm(f)
    right = np.cross(f, up)
    if np.linalg.norm(right) < 1e-9:  # looking straight up or down: any right will do
        right = np.cross(f, np.array([1.0, 0.0, 0.0]))
        if np.linalg.norm(right) < 1e-9:
            right = np.cross(f, np.array([0.0, 1.0, 0.0]))
    right = right / np.linalg.norm(right)
    true_up = np.cross(right, f)
    pose = np.eye(4)
    pose[:3, 0] = right
    pose[:3, 1] = true_up
    pose[:3, 2] = -f
    pose[:3, 3] = eye
    return pose


def bounding_spheres(
    vertices: np.ndarray, faces: np.ndarray, face_landmark: np.ndarray, n_landmarks: int
) -> tuple[np.ndarray, np.ndarray]:
    """Centre float[L, 3] and radius float[L] of a sphere around each landmark's triangles."""
    centers = np.zeros((n_landmarks, 3))
    radii = np.zeros(n_landmarks)
    for i in range(n_landmarks):
        pts = vertices[np.unique(faces[face_landmark == i])]
        if len(pts) == 0:
            continue
        centers[i] = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        radii[i] = float(np.linalg.norm(pts - centers[i], axis=1).max())
    return centers, radii


@dataclass(frozen=True)
class SceneArrays:
    """What a renderer needs, as plain arrays (cheap to send to worker processes)."""

    vertices: np.ndarray  # float[V, 3], scenario frame
    faces: np.ndarray  # int[F, 3]
    face_landmark: np.ndarray  # int[F]: landmark index or -1 (occluder)
    n_landmarks: int

    @classmethod
    def from_mesh(
        cls, *, mesh: trimesh.Trimesh, face_landmark: np.ndarray, n_landmarks: int
    ) -> SceneArrays:
        return cls(
            vertices=np.asarray(mesh.vertices, dtype=np.float64),
            faces=np.asarray(mesh.faces, dtype=np.int64),
            face_landmark=np.asarray(face_landmark, dtype=np.int64),
            n_landmarks=n_landmarks,
        )


class CubeMapRenderer:
    """Measures each landmark's solid angle from a viewpoint by segmentation rendering.

    One node holds every occluder (per-node overhead dominates, FACTS.md) and one node each
    landmark; back faces are drawn too, so a wall occludes from both sides as a ray would see.
    """

    def __init__(
        self, *, arrays: SceneArrays, face_px: int = DEFAULT_FACE_PX, znear_m: float = ZNEAR_M
    ) -> None:
        if face_px < 2:
            raise ValueError(f"face_px must be at least 2, got {face_px}")
        pyrender = import_pyrender()
        self._pyrender = pyrender
        self.n_landmarks = arrays.n_landmarks
        self.face_px = face_px
        self.pixel_sr = face_solid_angles_sr(face_px).ravel()
        self.centers, self.radii = bounding_spheres(
            arrays.vertices, arrays.faces, arrays.face_landmark, arrays.n_landmarks
        )
        extent = float(np.ptp(arrays.vertices, axis=0).max()) if len(arrays.vertices) else 1.0
        self._scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 1.0))
        self._seg_map: dict[Any, tuple[int, int, int]] = {}
        occluder = arrays.face_landmark < 0
        self._add_node(arrays.vertices, arrays.faces[occluder], (255, 255, 255))
        for i in range(arrays.n_landmarks):
            idx = i + 1
            colour = (idx & 255, (idx >> 8) & 255, (idx >> 16) & 255)
            self._add_node(arrays.vertices, arrays.faces[arrays.face_landmark == i], colour)
        camera = pyrender.PerspectiveCamera(
            yfov=math.pi / 2, aspectRatio=1.0, znear=znear_m, zfar=max(10.0, 4.0 * extent)
        )
        self._camera_node = self._scene.add(camera, pose=np.eye(4))
        self._renderer = offscreen_renderer(face_px, face_px)
        self._flags = pyrender.RenderFlags.SEG | pyrender.RenderFlags.SKIP_CULL_FACES
        self.faces_rendered = 0

    def _add_node(
        self, vertices: np.ndarray, faces: np.ndarray, colour: tuple[int, int, int]
    ) -> None:
        if len(faces) == 0:
            return
        used, inverse = np.unique(faces.ravel(), return_inverse=True)
        prim = self._pyrender.Primitive(
            positions=vertices[used].astype(np.float32),
            indices=inverse.reshape(-1, 3).astype(np.uint32),
            mode=self._pyrender.constants.GLTF.TRIANGLES,
        )
        node = self._scene.add(self._pyrender.Mesh(primitives=[prim]))
        self._seg_map[node] = colour

    def close(self) -> None:
        """Free the GL context (a leaked one keeps memory until the process ends)."""
        self._renderer.delete()

    def __enter__(self) -> CubeMapRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def render_ids(self, pose: np.ndarray) -> np.ndarray:
        """Landmark index + 1 of each pixel of one 90° view (0: occluder or nothing), int[px, px]."""
        self._scene.set_pose(self._camera_node, pose)
        colour, _depth = self._renderer.render(
            self._scene, flags=self._flags, seg_node_map=self._seg_map
        )
        c = colour.astype(np.int32)
        ids = c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16)
        ids[ids > self.n_landmarks] = 0
        self.faces_rendered += 1
        return ids

    def reachable(
        self, eye: np.ndarray, min_sr: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Which landmarks can reach ``min_sr`` from ``eye``: mask[L], unit directions, half-angles.

        A landmark inside a sphere of radius r at distance d subtends at most the cone
        2π(1 − √(1 − r²/d²)); when that is below the threshold it cannot be visible enough.
        """
        offset = self.centers - eye
        dist = np.linalg.norm(offset, axis=1)
        inside = dist <= self.radii
        ratio = np.clip(self.radii / np.maximum(dist, 1e-12), 0.0, 1.0)
        half_angle = np.where(inside, math.pi, np.arcsin(ratio))
        cone_sr = 2.0 * math.pi * (1.0 - np.cos(half_angle))
        has_faces = self.radii > 0
        mask = has_faces & (cone_sr >= min_sr)
        directions = offset / np.maximum(dist, 1e-12)[:, None]
        return mask, directions, half_angle

    def solid_angles_sr(
        self, eye: Sequence[float] | np.ndarray, *, min_sr: float = 0.0
    ) -> np.ndarray:
        """Solid angle (sr) of each landmark's visible pixels from ``eye``, float64[L].

        Landmarks whose bounding cone is below ``min_sr`` are not measured and get 0.
        """
        eye = np.asarray(eye, dtype=float)
        mask, directions, half_angle = self.reachable(eye, min_sr)
        total = np.zeros(self.n_landmarks + 1)
        if not mask.any():
            return total[1:]
        axes = np.array([f for f, _up in CUBE_FACES])
        cos_to_axis = np.clip(directions[mask] @ axes.T, -1.0, 1.0)  # [Lm, 6]
        touched = np.arccos(cos_to_axis) <= FACE_HALF_DIAGONAL_RAD + half_angle[mask][:, None]
        for k in np.flatnonzero(touched.any(axis=0)):
            forward, up = CUBE_FACES[k]
            ids = self.render_ids(camera_pose(eye, np.array(forward), np.array(up)))
            total += np.bincount(ids.ravel(), weights=self.pixel_sr, minlength=self.n_landmarks + 1)
        out = total[1:]
        out[~mask] = 0.0
        return out


# ---------------------------------------------------------------------------------------------
# The backend: a VisibilityGrid over a NavGrid, same signature as the ray backend.


def cell_centers(navgrid: Any) -> np.ndarray:
    """Centres of the navgrid's cells as float[ny, nx, 2], whichever layout centers() uses."""
    ny, nx = np.asarray(navgrid.free).shape
    return np.asarray(navgrid.centers(), dtype=float).reshape(ny, nx, 2)


def floor_heights(navgrid: Any, scenario: Any) -> np.ndarray:
    """Floor height under each cell, float[ny, nx] (the navgrid's if it has one)."""
    ny, nx = np.asarray(navgrid.free).shape
    floor = getattr(navgrid, "floor_z", None)
    if floor is None:
        floor = scenario.floor_z
    return np.broadcast_to(np.asarray(floor, dtype=float), (ny, nx))


_worker_renderer: CubeMapRenderer | None = None


def _worker_init(arrays: SceneArrays, face_px: int) -> None:
    global _worker_renderer
    _worker_renderer = CubeMapRenderer(arrays=arrays, face_px=face_px)


def _worker_chunk(job: tuple[np.ndarray, float]) -> np.ndarray:
    eyes, min_sr = job
    assert _worker_renderer is not None
    return np.stack([_worker_renderer.solid_angles_sr(e, min_sr=min_sr) for e in eyes])


def _solid_angles_many(
    *,
    arrays: SceneArrays,
    eyes: np.ndarray,
    min_sr: float,
    face_px: int,
    workers: int,
    progress: bool,
) -> np.ndarray:
    """Solid angles float64[N, L] from N eyes, split over worker processes when it pays."""
    n = len(eyes)
    out = np.zeros((n, arrays.n_landmarks))
    if n == 0:
        return out
    workers = max(1, min(workers, n // MIN_VIEWPOINTS_PER_WORKER))
    chunk = 64
    bounds = [(s, min(n, s + chunk)) for s in range(0, n, chunk)]
    bar = _progress_bar(n, progress)
    if workers == 1:
        with CubeMapRenderer(arrays=arrays, face_px=face_px) as renderer:
            for s, e in bounds:
                out[s:e] = [renderer.solid_angles_sr(eye, min_sr=min_sr) for eye in eyes[s:e]]
                bar(e - s)
        return out
    # spawn: a forked child must not inherit the parent's GL context
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_worker_init, initargs=(arrays, face_px)
    ) as pool:
        jobs = [(eyes[s:e], min_sr) for s, e in bounds]
        for (s, e), res in zip(bounds, pool.map(_worker_chunk, jobs), strict=True):
            out[s:e] = res
            bar(e - s)
    return out


def _progress_bar(total: int, enabled: bool) -> Any:
    if not enabled:
        return lambda _k: None
    from tqdm import tqdm

    bar = tqdm(total=total, unit="viewpoint", desc="render visibility", leave=False)
    return bar.update


def iter_viewpoints(
    centers: np.ndarray, floor: np.ndarray, free: np.ndarray, eye_heights_m: Sequence[float]
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """(height index, cell indices [n, 2], eyes [n, 3]) for the free cells at each eye height."""
    iy, ix = np.nonzero(free)
    for e, h in enumerate(eye_heights_m):
        eyes = np.column_stack([centers[iy, ix], floor[iy, ix] + h])
        yield e, np.column_stack([iy, ix]), eyes


def build_render_visibility_grid(
    scenario: Any,
    navgrid: Any,
    *,
    eye_heights_m: Sequence[float],
    rays_per_landmark: int = 1024,
    min_score: float = 0.05,
    workers: int = 2,
    progress: bool = False,
    face_px: int = DEFAULT_FACE_PX,
) -> Any:
    """The visibility grid by rendering: solid angle of each landmark from each free cell.

    Same signature and result as the ray backend. ``rays_per_landmark`` has no meaning here
    (the cube-map resolution ``face_px`` sets the precision) and is accepted for the registry's
    common signature. Cells from which a landmark's bounding cone is below ``min_score`` get 0.
    """
    from svp.visibility import VisibilityGrid

    del rays_per_landmark  # precision comes from face_px
    free = np.asarray(navgrid.free, dtype=bool)
    ny, nx = free.shape
    heights = [float(h) for h in eye_heights_m]
    n_landmarks = len(scenario.landmarks)
    arrays = SceneArrays.from_mesh(
        mesh=scenario.mesh, face_landmark=scenario.face_landmark, n_landmarks=n_landmarks
    )
    centers = cell_centers(navgrid)
    floor = floor_heights(navgrid, scenario)
    all_cells: list[np.ndarray] = []
    all_eyes: list[np.ndarray] = []
    layers: list[int] = []
    for e, cells, eyes in iter_viewpoints(centers, floor, free, heights):
        all_cells.append(cells)
        all_eyes.append(eyes)
        layers.extend([e] * len(cells))
    eyes_all = np.concatenate(all_eyes) if all_eyes else np.zeros((0, 3))
    cells_all = np.concatenate(all_cells) if all_cells else np.zeros((0, 2), dtype=int)
    min_sr = float(min_score) * VISIBILITY_UNIT_SR
    log.info(
        "render backend: %d viewpoints (%d free cells x %d heights), %d landmarks, %d px faces",
        len(eyes_all),
        int(free.sum()),
        len(heights),
        n_landmarks,
        face_px,
    )
    sr = _solid_angles_many(
        arrays=arrays,
        eyes=eyes_all,
        min_sr=min_sr,
        face_px=face_px,
        workers=workers,
        progress=progress,
    )
    grid = np.zeros((n_landmarks, len(heights), ny, nx), dtype=np.float32)
    if len(eyes_all):
        layer_idx = np.asarray(layers)
        grid[:, layer_idx, cells_all[:, 0], cells_all[:, 1]] = sr.T.astype(np.float32)
    return VisibilityGrid(
        landmark_names=[lm.name for lm in scenario.landmarks],
        eye_heights_m=heights,
        solid_angle_sr=grid,
        origin_xy=navgrid.origin_xy,
        resolution_m=navgrid.resolution_m,
        backend="render",
    )


def _register() -> None:
    """Put this backend into the planner's registry, when the registry exists."""
    try:
        from svp import visibility
    except ImportError:  # the ray backend's module is not there (yet): nothing to register in
        log.debug("svp.visibility not importable; render backend not registered")
        return
    visibility.BACKENDS["render"] = build_render_visibility_grid


_register()
