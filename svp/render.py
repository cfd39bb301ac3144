"""Visibility by rendering, as the paper does it (§V-C.2): the second visibility backend. Its
grid has the ray backend's format, so the planner cannot tell them apart; importing this module
registers it as ``svp.visibility.BACKENDS["render"]`` (``svp precompute --backend render``).
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import sys
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from tqdm import tqdm

from svp.errors import SvpError
from svp.models import VISIBILITY_UNIT_SR
from svp.navgrid import NavGrid

# The OpenGL context, the pinhole camera and the EGL hint are svp.offscreen's, shared with the
# pictures' perspective views.
from svp.offscreen import (
    RenderUnavailableError,
    camera_pose,
    egl_status,
    focal_px,
    import_pyrender,
    render_scene,
    zfar_m,
)
from svp.scenario import FaceLandmarks, Scenario
from svp.visibility import BACKENDS, VisibilityGrid

log = logging.getLogger(__name__)

#: Pixels along each edge of a cube-map face: the paper's 256 per 90°. On the mall, against
#: 16384 rays, with the magnified tiles below: median error 0.5 %, 95th percentile 2.5 %
#: (plain faces: 1.3 %, 7.8 %) at about the cost of 128 px ones (tools/bench_render.py).
DEFAULT_FACE_PX = 256
#: Near clipping plane. Cell centres stand in free space, far closer to nothing than this.
ZNEAR_M = 0.01
#: A landmark covering fewer pixels of a face is measured again on a magnified tile of it.
REFINE_BELOW_PX = 1024
#: ... unless it shows less than this on the face (sr): a score of 0.05, the default min_score.
REFINE_ABOVE_SR = 0.05 * VISIBILITY_UNIT_SR
#: Triangles the renderer may copy to draw a landmark's tile with two nodes instead of L + 1.
SOLO_FACE_BUDGET = 4_000_000
#: Largest magnification of such a tile (a 256 px face then has 4096 px across).
MAX_ZOOM = 16
#: Below this many viewpoints, more worker processes cost more to start than they save.
MIN_VIEWPOINTS_PER_WORKER = 400


class RenderWorkerDiedError(SvpError, RuntimeError):
    """A render worker process died (a crash in the GL driver): this grid build failed."""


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


def face_solid_angles_sr(face_px: int) -> np.ndarray:
    """Exact solid angle of each pixel of a 90° cube-map face (docs/sources.md), float64[px, px].

    F(x, y) = atan2(x·y, √(1+x²+y²)) integrated over each pixel's rectangle on the plane z = 1;
    the six faces sum to 4π.
    """
    edges = np.linspace(-1.0, 1.0, face_px + 1)
    return pixel_solid_angles_sr(edges, edges)


def bounding_spheres(
    vertices: np.ndarray, faces: np.ndarray, face_landmarks: FaceLandmarks
) -> tuple[np.ndarray, np.ndarray]:
    """Centre float[L, 3] and radius float[L] of a sphere around each landmark's triangles
    (every face it holds, shared with other landmarks or not)."""
    n_landmarks = face_landmarks.n_landmarks
    centers = np.zeros((n_landmarks, 3))
    radii = np.zeros(n_landmarks)
    for i in range(n_landmarks):
        pts = vertices[np.unique(faces[face_landmarks.face_mask(i)])]
        if len(pts) == 0:
            continue
        centers[i] = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
        radii[i] = float(np.linalg.norm(pts - centers[i], axis=1).max())
    return centers, radii


def landmark_box_corners(
    vertices: np.ndarray, faces: np.ndarray, face_landmarks: FaceLandmarks
) -> np.ndarray:
    """float[L, 8, 3]: the corners of each landmark's axis-aligned bounding box."""
    out = np.zeros((face_landmarks.n_landmarks, 8, 3))
    for i in range(face_landmarks.n_landmarks):
        pts = vertices[np.unique(faces[face_landmarks.face_mask(i)])]
        if len(pts):
            out[i] = trimesh.bounds.corners(np.array([pts.min(axis=0), pts.max(axis=0)]))
    return out


def pixel_solid_angles_sr(x_edges: np.ndarray, y_edges: np.ndarray) -> np.ndarray:
    """Exact solid angle float64[ny, nx] of the pixels between the given edges on z = 1."""
    x, y = np.meshgrid(np.asarray(x_edges, float), np.asarray(y_edges, float), indexing="xy")
    F = np.arctan2(x * y, np.sqrt(1.0 + x * x + y * y))
    return np.abs(F[1:, 1:] - F[1:, :-1] - F[:-1, 1:] + F[:-1, :-1])


#: Segmentation colour of every triangle that is not a landmark.
OCCLUDER_RGB = (255, 255, 255)


def id_rgb(code: int) -> tuple[int, int, int]:
    """Segmentation colour of a code (a face group's index + 1) in 24 bits (0: background)."""
    return (code & 255, (code >> 8) & 255, (code >> 16) & 255)


def group_rgb(group: int) -> tuple[int, int, int]:
    """Segmentation colour of a face group: its index + 1."""
    return id_rgb(group + 1)


#: The code a solo render (one landmark's faces against everything else) gives its pixels.
_SOLO_CODE = 1


@dataclass(frozen=True)
class SceneArrays:
    """What a renderer needs, as plain arrays (cheap to send to worker processes).

    ``face_group`` and ``groups`` are :class:`svp.scenario.FaceLandmarks`: a face may belong to
    several landmarks (a group landmark and its members), and a pixel showing it counts for
    each of them.
    """

    vertices: np.ndarray  # float[V, 3], scenario frame
    faces: np.ndarray  # int[F, 3]
    face_group: np.ndarray  # int[F]: face group, -1 for an occluder
    groups: np.ndarray  # bool[G, L]: the landmarks holding each face group

    @property
    def n_landmarks(self) -> int:
        return int(self.groups.shape[1])

    @property
    def face_landmarks(self) -> FaceLandmarks:
        return FaceLandmarks(face_group=self.face_group, groups=self.groups)

    @classmethod
    def from_mesh(cls, *, mesh: trimesh.Trimesh, face_landmarks: FaceLandmarks) -> SceneArrays:
        if len(face_landmarks.face_group) != len(mesh.faces):
            raise ValueError("face_landmarks does not match the mesh's faces")
        return cls(
            vertices=np.asarray(mesh.vertices, dtype=np.float64),
            faces=np.asarray(mesh.faces, dtype=np.int64),
            face_group=np.asarray(face_landmarks.face_group, dtype=np.int64),
            groups=np.asarray(face_landmarks.groups, dtype=bool).reshape(
                -1, face_landmarks.n_landmarks
            ),
        )

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> SceneArrays:
        """The scenario's merged mesh and which landmarks hold each of its faces."""
        return cls.from_mesh(mesh=scenario.mesh, face_landmarks=scenario.face_landmarks)


class SegmentationRenderer:
    """Renders which face group covers each pixel of a perspective view (segmentation colours).

    One node holds every occluder (per-node overhead dominates, docs/sources.md) and one node each
    face group, coloured by group index + 1; :meth:`members` turns a pixel's code into the
    landmarks it counts for (all those holding the group: a group landmark and its members
    share faces). Back faces are drawn too, so a wall occludes from both sides as a ray would.
    """

    def __init__(
        self,
        *,
        arrays: SceneArrays,
        width_px: int,
        height_px: int,
        yfov_rad: float,
        znear_m: float = ZNEAR_M,
    ) -> None:
        if width_px < 2 or height_px < 2:
            raise ValueError(f"image must be at least 2x2 pixels, got {width_px}x{height_px}")
        pyrender = import_pyrender()
        self._pyrender = pyrender
        self.n_landmarks = arrays.n_landmarks
        self.n_groups = int(arrays.groups.shape[0])
        self.width_px = width_px
        self.height_px = height_px
        faces = arrays.face_landmarks
        self.centers, self.radii = bounding_spheres(arrays.vertices, arrays.faces, faces)
        self.box_corners = landmark_box_corners(arrays.vertices, arrays.faces, faces)
        #: bool[G + 1, L]: row ``code`` (group + 1, 0 none) names the landmarks a pixel counts for
        self.code_members = np.concatenate(
            [np.zeros((1, self.n_landmarks), dtype=bool), np.asarray(arrays.groups, dtype=bool)]
        )
        self._arrays = arrays
        self._scene = pyrender.Scene(bg_color=(0.0, 0.0, 0.0, 1.0))
        self._seg_map: dict[Any, tuple[int, int, int]] = {}
        occluder = arrays.face_group < 0
        node = self._add_node(arrays.vertices, arrays.faces[occluder])
        if node is not None:
            self._seg_map[node] = OCCLUDER_RGB
        self._group_nodes: list[Any] = []
        for g in range(self.n_groups):
            node = self._add_node(arrays.vertices, arrays.faces[arrays.face_group == g])
            if node is not None:
                self._seg_map[node] = group_rgb(g)
            self._group_nodes.append(node)
        # per landmark: {its groups' nodes: one colour, the rest merged: occluder}, on demand
        self._solo_maps: dict[int, dict[Any, tuple[int, int, int]]] = {}
        self._solo_faces = 0
        f = focal_px(height_px, yfov_rad)
        #: (fx, fy, cx, cy) of the whole view; a tile of it is rendered with other ones
        self.intrinsics = (f, f, width_px / 2.0, height_px / 2.0)
        self._camera = pyrender.IntrinsicsCamera(
            *self.intrinsics, znear=znear_m, zfar=zfar_m(arrays.vertices)
        )
        self._camera_node = self._scene.add(self._camera, pose=np.eye(4))
        self._flags = pyrender.RenderFlags.SEG | pyrender.RenderFlags.SKIP_CULL_FACES
        self.views_rendered = 0

    def _add_node(self, vertices: np.ndarray, faces: np.ndarray) -> Any:
        """A scene node of these triangles (drawn only when in a render's seg map), or None."""
        if len(faces) == 0:
            return None
        used, inverse = np.unique(faces.ravel(), return_inverse=True)
        prim = self._pyrender.Primitive(
            positions=vertices[used].astype(np.float32),
            indices=inverse.reshape(-1, 3).astype(np.uint32),
            mode=self._pyrender.constants.GLTF.TRIANGLES,
        )
        return self._scene.add(self._pyrender.Mesh(primitives=[prim]))

    def _solo_map(self, landmark: int) -> dict[Any, tuple[int, int, int]] | None:
        """Few nodes that draw one landmark as the full map would, in one colour: the nodes
        of the groups holding it, and all the rest merged (per-node overhead dominates a
        render). None once the merged copies would exceed SOLO_FACE_BUDGET triangles in all."""
        solo = self._solo_maps.get(landmark)
        if solo is not None:
            return solo
        a = self._arrays
        holding = np.flatnonzero(a.groups[:, landmark])
        nodes = [self._group_nodes[g] for g in holding if self._group_nodes[g] is not None]
        mine = np.isin(a.face_group, holding)
        rest = ~mine
        if not nodes or self._solo_faces + int(rest.sum()) > SOLO_FACE_BUDGET:
            return None
        self._solo_faces += int(rest.sum())
        solo = dict.fromkeys(nodes, id_rgb(_SOLO_CODE))
        rest_node = self._add_node(a.vertices, a.faces[rest])
        if rest_node is not None:
            solo[rest_node] = OCCLUDER_RGB
        self._solo_maps[landmark] = solo
        return solo

    def _render_codes(
        self,
        pose: np.ndarray,
        seg_map: dict[Any, tuple[int, int, int]],
        *,
        intrinsics: tuple[float, float, float, float] | None,
        occluders: Sequence[trimesh.Trimesh],
    ) -> np.ndarray:
        """The 24-bit colour code under each pixel, int32[height, width] (0: nothing)."""
        fx, fy, cx, cy = intrinsics if intrinsics is not None else self.intrinsics
        self._camera.fx, self._camera.fy, self._camera.cx, self._camera.cy = fx, fy, cx, cy
        self._scene.set_pose(self._camera_node, pose)
        extra = [
            self._add_node(np.asarray(m.vertices, float), np.asarray(m.faces)) for m in occluders
        ]
        if extra:
            seg_map = {**seg_map, **{n: OCCLUDER_RGB for n in extra if n is not None}}
        try:
            colour = render_scene(
                self._scene,
                width_px=self.width_px,
                height_px=self.height_px,
                flags=self._flags,
                seg_node_map=seg_map,
            )
        finally:
            for n in extra:
                if n is not None:
                    self._scene.remove_node(n)
        self.views_rendered += 1
        c = colour.astype(np.int32)
        return np.asarray(c[..., 0] | (c[..., 1] << 8) | (c[..., 2] << 16))

    def render_groups(
        self,
        pose: np.ndarray,
        *,
        intrinsics: tuple[float, float, float, float] | None = None,
        occluders: Sequence[trimesh.Trimesh] = (),
    ) -> np.ndarray:
        """Face group + 1 under each pixel (0: occluder or nothing), int[height, width].

        ``intrinsics`` (fx, fy, cx, cy in pixels) replaces the view's own, e.g. to render a
        magnified tile of it; ``occluders`` are extra meshes (bodies) hiding what is behind
        them in this render only. ``code_members[codes]`` gives each pixel's landmarks.
        """
        codes = self._render_codes(pose, self._seg_map, intrinsics=intrinsics, occluders=occluders)
        codes[codes > self.n_groups] = 0
        return codes

    def members(self, codes: np.ndarray) -> np.ndarray:
        """bool[..., L]: the landmarks each pixel code of :meth:`render_groups` counts for."""
        return np.asarray(self.code_members[np.asarray(codes)])

    def render_landmark_mask(
        self,
        pose: np.ndarray,
        landmark: int,
        *,
        intrinsics: tuple[float, float, float, float] | None = None,
        occluders: Sequence[trimesh.Trimesh] = (),
    ) -> np.ndarray:
        """bool[height, width]: the pixels where one landmark's faces are seen (shared faces
        included), everything else occluding; arguments as :meth:`render_groups`."""
        if not 0 <= landmark < self.n_landmarks:
            raise IndexError(f"landmark index {landmark} out of range")
        solo = self._solo_map(landmark)
        if solo is None:
            codes = self.render_groups(pose, intrinsics=intrinsics, occluders=occluders)
            return np.asarray(self.code_members[codes, landmark])
        codes = self._render_codes(pose, solo, intrinsics=intrinsics, occluders=occluders)
        return np.asarray(codes == _SOLO_CODE)


class CubeMapRenderer(SegmentationRenderer):
    """Each landmark's solid angle from a viewpoint, from 90° segmentation views (a cube map).

    Each face group (the faces held by one set of landmarks: a group landmark such as
    ``elevator_door_?`` shares its members' faces, docs/interfaces.md) gets a unique colour,
    every other triangle is drawn as an occluder, and the scene is rendered offscreen (pyrender
    through EGL, Mesa's llvmpipe on the CPU) onto the faces of a cube map: six 90° views, so no
    view is distorted beyond the paper's 90° limit. Each pixel is weighted by its exact solid
    angle, so a landmark's solid angle is the sum of the weights of the pixels of every group it
    holds (a pixel on a shared face counts for each of its landmarks). Only the faces that some
    landmark's bounding cone touches are rendered.

    A landmark that covers fewer than ``refine_below_px`` pixels of a face, but at least
    ``refine_above_sr`` of it, is measured again on a magnified tile of that face (up to
    ``max_zoom`` times finer, still exact pixel solid angles): a small or distant sign near the
    visibility threshold is then counted over hundreds of pixels instead of a few dozen (its
    pixels are still cube-map pixels, only smaller), and slivers too small to matter cost
    nothing more.
    """

    def __init__(
        self,
        *,
        arrays: SceneArrays,
        face_px: int = DEFAULT_FACE_PX,
        znear_m: float = ZNEAR_M,
        refine_below_px: int = REFINE_BELOW_PX,
        refine_above_sr: float = REFINE_ABOVE_SR,
        max_zoom: int = MAX_ZOOM,
    ) -> None:
        super().__init__(
            arrays=arrays,
            width_px=face_px,
            height_px=face_px,
            yfov_rad=math.pi / 2,
            znear_m=znear_m,
        )
        self.face_px = face_px
        self.pixel_sr = face_solid_angles_sr(face_px).ravel()
        self.refine_below_px = refine_below_px
        self.refine_above_sr = refine_above_sr
        self.max_zoom = max_zoom
        self.tiles_rendered = 0

    def solid_angles_sr(
        self, eye: Sequence[float] | np.ndarray, *, measure: np.ndarray | None = None
    ) -> np.ndarray:
        """Solid angle (sr) of each landmark's visible pixels from ``eye``, float64[L].

        ``measure`` (bool[L]) picks the landmarks to measure, the others get 0 (all by
        default); only the cube faces their bounding cones touch are rendered.
        """
        eye = np.asarray(eye, dtype=float)
        mask = self.radii > 0
        if measure is not None:
            mask = mask & np.asarray(measure, dtype=bool)
        total = np.zeros(self.n_landmarks)
        if not mask.any():
            return total
        offset = self.centers[mask] - eye
        dist = np.linalg.norm(offset, axis=1)
        radius = self.radii[mask]
        # half-angle of the cone around each bounding sphere (pi: the eye is inside it)
        half = np.where(
            dist <= radius, math.pi, np.arcsin(np.clip(radius / np.maximum(dist, 1e-12), 0, 1))
        )
        directions = offset / np.maximum(dist, 1e-12)[:, None]
        axes = np.array([f for f, _up in CUBE_FACES])
        angle_to_axis = np.arccos(np.clip(directions @ axes.T, -1.0, 1.0))  # [Lm, 6]
        touched = angle_to_axis <= FACE_HALF_DIAGONAL_RAD + half[:, None]
        n_codes = self.n_groups + 1
        members = self.code_members.astype(np.float64)  # [G + 1, L]
        for k in np.flatnonzero(touched.any(axis=0)):
            forward, up = CUBE_FACES[k]
            pose = camera_pose(eye, np.array(forward), np.array(up))
            codes = self.render_groups(pose).ravel()
            # per group, then per landmark: a pixel of a shared face counts for each holder
            face_sr = np.bincount(codes, weights=self.pixel_sr, minlength=n_codes) @ members
            if self.refine_below_px > 0 and self.max_zoom > 1:
                counts = np.bincount(codes, minlength=n_codes) @ members
                small = (
                    (counts > 0)
                    & (counts < self.refine_below_px)
                    & (face_sr >= self.refine_above_sr)
                    & mask
                )
                for li in np.flatnonzero(small):
                    refined = self._tile_solid_angle_sr(eye, pose, int(li))
                    if refined is not None:
                        face_sr[li] = refined
            total += face_sr
        total[~mask] = 0.0
        return total

    def _tile_solid_angle_sr(self, eye: np.ndarray, pose: np.ndarray, li: int) -> float | None:
        """The landmark's solid angle on one face, measured on a magnified tile around it.

        The tile is a block of face_px x face_px pixels of the face's grid made ``zoom``
        times finer, placed over the landmark's bounding box as projected on the face; None
        when no magnification fits (the box is too big, or crosses the eye's plane).
        """
        right, true_up, forward = pose[:3, 0], pose[:3, 1], -pose[:3, 2]
        d = self.box_corners[li] - eye
        z = d @ forward
        if (z <= 1e-6).any():
            return None
        x = np.clip((d @ right) / z, -1.0, 1.0)
        y = np.clip((d @ true_up) / z, -1.0, 1.0)
        span = float(max(x.max() - x.min(), y.max() - y.min()))
        T = self.face_px
        zoom = 1
        while zoom * 2 <= self.max_zoom and span * zoom * 2 * T / 2.0 + 2 <= T:
            zoom *= 2
        if zoom == 1:
            return None
        P = T * zoom  # pixels across the whole face at this magnification
        s = 2.0 / P
        i0 = int(np.clip(math.floor((x.min() + 1.0) / s) - 1, 0, P - T))
        j0 = int(np.clip(math.floor((1.0 - y.max()) / s) - 1, 0, P - T))
        seen = self.render_landmark_mask(
            pose, li, intrinsics=(P / 2.0, P / 2.0, P / 2.0 - i0, P / 2.0 - j0)
        )
        self.tiles_rendered += 1
        x_edges = -1.0 + (i0 + np.arange(T + 1)) * s
        y_edges = 1.0 - (j0 + np.arange(T + 1)) * s
        weights = pixel_solid_angles_sr(x_edges, y_edges)
        return float(weights[seen].sum())


# ---------------------------------------------------------------------------------------------
# The backend: a VisibilityGrid over a NavGrid, same signature as the ray backend.


_worker_renderer: CubeMapRenderer | None = None


def _worker_init(arrays: SceneArrays, face_px: int) -> None:
    global _worker_renderer
    _worker_renderer = CubeMapRenderer(arrays=arrays, face_px=face_px)


def _worker_chunk(job: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    eyes, measure = job
    assert _worker_renderer is not None, "worker not initialised"
    return np.stack(
        [_worker_renderer.solid_angles_sr(e, measure=m) for e, m in zip(eyes, measure, strict=True)]
    )


def solid_angles_many(
    *,
    arrays: SceneArrays,
    eyes: np.ndarray,
    measure: np.ndarray,
    face_px: int = DEFAULT_FACE_PX,
    workers: int = 1,
    progress: bool = False,
) -> np.ndarray:
    """Solid angles float64[N, L] from N eyes (``measure``: bool[N, L] to compute).

    Chunks of eyes go to ``workers`` spawned processes, each with its own GL context (fewer
    when there are too few eyes to pay for their start). The calling process never holds one:
    the planner and the guide agent that asks for this grid never host OpenGL, Mesa's threads
    or their memory, and a renderer that dies fails this build with one line, not its caller.
    """
    n = len(eyes)
    out = np.zeros((n, arrays.n_landmarks))
    todo = np.flatnonzero(measure.any(axis=1))
    if len(todo) == 0:
        return out
    problem = egl_status()  # here, in one line, rather than from inside a worker process
    if problem is not None:
        raise RenderUnavailableError(problem)
    workers = max(1, min(workers, len(todo) // MIN_VIEWPOINTS_PER_WORKER))
    chunk = 64
    chunks = [todo[s : s + chunk] for s in range(0, len(todo), chunk)]
    bar = tqdm(
        total=len(todo),
        disable=not progress,
        file=sys.stderr,
        unit="view",
        unit_scale=True,
        desc="visibility (render)",
    )
    # spawn: a forked child would inherit the parent's threads and locks in any state
    ctx = multiprocessing.get_context("spawn")
    try:
        with ProcessPoolExecutor(
            max_workers=workers,
            mp_context=ctx,
            initializer=_worker_init,
            initargs=(arrays, face_px),
        ) as pool:
            jobs = [(eyes[idx], measure[idx]) for idx in chunks]
            for idx, res in zip(chunks, pool.map(_worker_chunk, jobs), strict=True):
                out[idx] = res
                bar.update(len(idx))
    except BrokenProcessPool as exc:
        raise RenderWorkerDiedError(
            f"a render worker process died while rendering visibility ({exc}); "
            "nothing was cached, the next build starts again"
        ) from exc
    finally:
        bar.close()
    return out


def build_render_visibility_grid(
    scenario: Scenario,
    navgrid: NavGrid,
    *,
    eye_heights_m: Sequence[float],
    rays_per_landmark: int = 1024,
    min_score: float = 0.05,
    workers: int = 2,
    progress: bool = False,
    face_px: int = DEFAULT_FACE_PX,
) -> VisibilityGrid:
    """The visibility grid by rendering: each landmark's solid angle from each free cell.

    Same signature, reach rule and result as the ray backend (``svp.visibility``): cells
    beyond a landmark's reach hold 0, blocked cells hold 0 (beyond sqrt(A / (min_score · unit))
    a landmark of largest projected area A cannot reach ``min_score``, so it is not rendered
    for cells farther than that). ``rays_per_landmark`` has no
    meaning here (the cube-map resolution ``face_px`` sets the precision); it is accepted for
    the registry's common signature.
    """
    from svp.visibility import landmark_reach_m

    del rays_per_landmark  # precision comes from face_px
    heights = np.asarray(list(eye_heights_m), dtype=np.float64)
    if heights.ndim != 1 or len(heights) == 0 or not np.all(np.isfinite(heights)):
        raise ValueError("eye_heights_m must be a non-empty list of finite heights")
    if len(heights) > 1 and not np.all(np.diff(heights) > 0):
        raise ValueError("eye_heights_m must be strictly increasing")
    if workers < 1:
        raise ValueError("workers must be at least 1")
    if face_px < 2:
        raise ValueError(f"face_px must be at least 2, got {face_px}")
    t0 = time.perf_counter()
    free = np.asarray(navgrid.free, dtype=bool)
    ny, nx = free.shape
    n_landmarks = len(scenario.landmarks)
    arrays = SceneArrays.from_scenario(scenario)
    X, Y = navgrid.centers()
    iy, ix = np.nonzero(free)
    xy = np.column_stack([np.asarray(X)[iy, ix], np.asarray(Y)[iy, ix]])
    eyes = np.concatenate(
        [np.column_stack([xy, np.full(len(xy), navgrid.floor_z + h)]) for h in heights]
    ).reshape(-1, 3)
    reach = np.array([landmark_reach_m(lm.mesh, min_score=min_score) for lm in scenario.landmarks])
    lo = np.array([lm.mesh.bounds[0] for lm in scenario.landmarks]).reshape(-1, 3)
    hi = np.array([lm.mesh.bounds[1] for lm in scenario.landmarks]).reshape(-1, 3)
    # distance from each eye to each landmark's box [N, L], against its reach
    gap = np.maximum(np.maximum(lo[None] - eyes[:, None], eyes[:, None] - hi[None]), 0.0)
    measure = np.linalg.norm(gap, axis=2) <= reach[None, :]
    sr = solid_angles_many(
        arrays=arrays,
        eyes=eyes,
        measure=measure,
        face_px=face_px,
        workers=workers,
        progress=progress,
    )
    grid = np.zeros((n_landmarks, len(heights), ny, nx), dtype=np.float32)
    n_free = len(xy)
    for e in range(len(heights)):
        grid[:, e, iy, ix] = sr[e * n_free : (e + 1) * n_free].T
    log.info(
        "visibility grid %s (render): %d landmarks x %d heights over %d free cells: %d views "
        "(%.0f %% of landmark views), %d px faces, %.1f s",
        scenario.name,
        n_landmarks,
        len(heights),
        n_free,
        len(eyes),
        100.0 * measure.sum() / max(1, measure.size),
        face_px,
        time.perf_counter() - t0,
    )
    return VisibilityGrid(
        landmark_names=tuple(lm.name for lm in scenario.landmarks),
        eye_heights_m=heights,
        solid_angle_sr=grid,
        origin_xy=navgrid.origin_xy,
        resolution_m=navgrid.resolution_m,
        backend="render",
    )


BACKENDS["render"] = build_render_visibility_grid
