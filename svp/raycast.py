"""The ray-casting engine of the visibility grid: trimesh over Embree (the ``embreex`` wheel).

The grid's build, the planner's plan-time measurements and the pictures' scores all cast with it.
"""

from __future__ import annotations

import logging
import math

import numpy as np
import trimesh

from svp.bodies import Cylinders, ray_cylinder_entry
from svp.scenario import FaceLandmarks, Scenario

log = logging.getLogger(__name__)

#: first_hit_group codes besides group indices
OTHER_GEOMETRY = -1
NOTHING = -2

_GOLDEN_ANGLE = math.pi * (3.0 - math.sqrt(5.0))

#: Rays per embree call: bounds the memory of one batch (about 40 bytes a ray).
RAYS_PER_CALL = 1 << 21


def _embree_intersector(mesh: object) -> object:
    """The mesh's Embree intersector; a loud error when embreex is missing."""
    try:
        import embreex  # noqa: F401
        from trimesh.ray.ray_pyembree import RayMeshIntersector
    except ImportError as exc:  # pragma: no cover - depends on the installation
        raise RuntimeError(
            "the embreex package is required for ray casting (pip install embreex): "
            f"trimesh's numpy ray engine is 1000x slower ({exc})"
        ) from exc
    ray = mesh.ray  # type: ignore[attr-defined]
    if not isinstance(ray, RayMeshIntersector):
        raise RuntimeError(
            f"trimesh chose {type(ray).__module__}.{type(ray).__name__}, not the Embree "
            "intersector: is embreex importable?"
        )
    return ray


def lattice(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(u, phi) of an n-point spherical Fibonacci lattice: u in (0, 1) uniform in solid angle
    from the cap's axis outwards, phi the azimuth."""
    i = np.arange(n, dtype=np.float64)
    return (i + 0.5) / n, np.mod(i * _GOLDEN_ANGLE, 2.0 * math.pi)


def cone_directions(axes: np.ndarray, cos_half: np.ndarray, n: int) -> np.ndarray:
    """float32 [M, n, 3]: n lattice directions over each cone (unit axis [M, 3], cos of the
    half-angle [M]); cos_half = -1 covers the whole sphere."""
    u, phi = lattice(n)
    cz = (1.0 - u[None, :] * (1.0 - cos_half[:, None])).astype(np.float32)  # [M, n]
    sz = np.sqrt(np.clip(1.0 - cz * cz, 0.0, None))
    local = np.empty((len(axes), n, 3), dtype=np.float32)
    local[:, :, 0] = sz * np.cos(phi).astype(np.float32)[None, :]
    local[:, :, 1] = sz * np.sin(phi).astype(np.float32)[None, :]
    local[:, :, 2] = cz
    helper = np.zeros_like(axes)
    use_x = np.abs(axes[:, 2]) > 0.9
    helper[use_x, 0] = 1.0
    helper[~use_x, 2] = 1.0
    e1 = np.cross(axes, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(axes, e1)
    frame = np.stack([e1, e2, axes], axis=1).astype(np.float32)  # rows: local x, y, z
    return np.matmul(local, frame)


def bounding_sphere(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    """A sphere holding every vertex: centre of the bounding box, radius to the farthest one."""
    v = np.asarray(vertices, dtype=np.float64)
    c = (v.min(axis=0) + v.max(axis=0)) / 2.0
    r = float(np.sqrt(((v - c) ** 2).sum(axis=1).max()))
    return c, r * (1.0 + 1e-6) + 1e-9


class SceneRaycaster:
    """First hits and landmark solid angles over one scenario's merged mesh (built once)."""

    def __init__(self, scenario: Scenario) -> None:
        self._setup(
            mesh=scenario.mesh,
            faces=scenario.face_landmarks,
            landmark_names=tuple(lm.name for lm in scenario.landmarks),
            landmark_vertices=[np.asarray(lm.mesh.vertices) for lm in scenario.landmarks],
        )

    @classmethod
    def from_arrays(
        cls,
        *,
        vertices: np.ndarray,
        faces: np.ndarray,
        face_group: np.ndarray,
        groups: np.ndarray,
        landmark_names: tuple[str, ...],
        landmark_vertices: list[np.ndarray],
    ) -> SceneRaycaster:
        """Rebuild from plain arrays (what a worker process receives)."""
        self = cls.__new__(cls)
        mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
        self._setup(
            mesh=mesh,
            faces=FaceLandmarks(face_group=face_group, groups=groups),
            landmark_names=landmark_names,
            landmark_vertices=landmark_vertices,
        )
        return self

    def to_arrays(self) -> dict[str, object]:
        """Keyword arguments of :meth:`from_arrays`."""
        return {
            "vertices": np.asarray(self.mesh.vertices),
            "faces": np.asarray(self.mesh.faces),
            "face_group": self.faces.face_group,
            "groups": self.faces.groups,
            "landmark_names": self.landmark_names,
            "landmark_vertices": self._landmark_vertices,
        }

    def _setup(
        self,
        *,
        mesh: trimesh.Trimesh,
        faces: FaceLandmarks,
        landmark_names: tuple[str, ...],
        landmark_vertices: list[np.ndarray],
    ) -> None:
        self.mesh = mesh
        _embree_intersector(mesh)  # fails loudly without embreex
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        # our own Embree scene, shifted and scaled as trimesh does for float32 precision,
        # so that each eye is converted once rather than each of its rays
        vertices = np.asarray(mesh.vertices, dtype=np.float64)
        self._shift = vertices.min(axis=0) if len(vertices) else np.zeros(3)
        self._scale = 100.0 / float(mesh.scale) if len(vertices) and mesh.scale > 0 else 1.0
        self._embree = rtcore_scene.EmbreeScene()
        TriangleMesh(
            scene=self._embree,
            vertices=((vertices - self._shift) * self._scale).astype(np.float32),
            indices=np.asarray(mesh.faces, dtype=np.int32),
        )
        group = np.asarray(faces.face_group, dtype=np.int32)
        if len(group) != len(mesh.faces):
            raise ValueError("face_landmarks does not match the merged mesh's faces")
        self.faces = faces
        # embree's -1 (no hit) indexes the last slot
        self._group_lut = np.concatenate([group, np.array([NOTHING], dtype=np.int32)])
        # [G + 2, L]: the landmarks of each group, then OTHER_GEOMETRY and NOTHING (none)
        self._members = np.concatenate(
            [np.asarray(faces.groups, dtype=bool), np.zeros((2, len(landmark_names)), bool)]
        )
        self.landmark_names = landmark_names
        self._landmark_vertices = landmark_vertices
        spheres = [bounding_sphere(v) for v in landmark_vertices]
        self.sphere_centers = np.array([c for c, _ in spheres], dtype=np.float64).reshape(-1, 3)
        self.sphere_radii = np.array([r for _, r in spheres], dtype=np.float64)
        # build the Embree scene now, so a worker pays for it once
        self.first_hit_group(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]))

    def _to_embree(self, points: np.ndarray) -> np.ndarray:
        return ((np.asarray(points, dtype=np.float64) - self._shift) * self._scale).astype(
            np.float32
        )

    def _groups(
        self, origins32: np.ndarray, dirs32: np.ndarray, max_dist32: np.ndarray | None = None
    ) -> np.ndarray:
        """Face groups of the first hits of rays already in Embree's frame (float32, unit dirs),
        each ray ending at ``max_dist32`` (Embree's frame) when given."""
        out = np.empty(len(origins32), dtype=np.int32)
        for s in range(0, len(origins32), RAYS_PER_CALL):
            e = s + RAYS_PER_CALL
            if max_dist32 is None:
                tri = self._embree.run(origins32[s:e], dirs32[s:e])
            else:
                tri = self._embree.run(origins32[s:e], dirs32[s:e], dists=max_dist32[s:e])
            out[s:e] = self._group_lut[np.asarray(tri)]
        return out

    def members(self, groups: np.ndarray) -> np.ndarray:
        """bool[..., L]: the landmarks a first hit on each group code counts for."""
        return np.asarray(self._members[np.asarray(groups)])

    def first_hit_landmarks(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """bool [n, L]: the landmarks holding each ray's first hit (none: other geometry or
        nothing)."""
        return self.members(self.first_hit_group(origins, directions))

    def first_hit_group(self, origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """int32 [n]: face group of each ray's first hit (a row of ``faces.groups``), -1 other
        geometry, -2 nothing."""
        origins = np.asarray(origins, dtype=np.float64)
        directions = np.asarray(directions, dtype=np.float64)
        if origins.shape != directions.shape or origins.ndim != 2 or origins.shape[1] != 3:
            raise ValueError("origins and directions must both be [n, 3]")
        norm = np.linalg.norm(directions, axis=1, keepdims=True)
        if not np.all(norm > 0):
            raise ValueError("ray directions must not be zero")
        return self._groups(
            np.ascontiguousarray(self._to_embree(origins)),
            np.ascontiguousarray((directions / norm).astype(np.float32)),
        )

    def hit_within(
        self, origins: np.ndarray, directions: np.ndarray, distance_m: float
    ) -> np.ndarray:
        """bool [n]: whether each ray hits any face within ``distance_m``."""
        origins = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        norm = np.linalg.norm(directions, axis=1, keepdims=True)
        groups = self._groups(
            np.ascontiguousarray(self._to_embree(origins)),
            np.ascontiguousarray((directions / norm).astype(np.float32)),
            np.full(len(origins), distance_m * self._scale, dtype=np.float32),
        )
        return np.asarray(groups != NOTHING)

    def landmark_solid_angles(
        self,
        eyes_xyz: np.ndarray,
        landmark: int,
        *,
        rays: int = 1024,
        blockers: Cylinders | None = None,
    ) -> np.ndarray:
        """float64 [M]: visible solid angle (sr) of ``landmark`` from each eye [M, 3].

        The rays are aimed only at the cone that bounds the landmark (the bounding sphere of its
        vertices), laid on a spherical Fibonacci lattice over the cone's cap: uniform in solid
        angle and stratified, so a small sign gets as many rays as a shop front. The answer is
        the cone's solid angle times the fraction of rays whose first hit belongs to the
        landmark; every other face of the scene occludes. A face may belong to several landmarks
        (a group and its members): a hit on it counts for each of them.

        ``blockers`` (M rows, :mod:`svp.bodies`) adds one body per eye: row i hides what lies
        behind it from eye i (a ray that enters it first is stopped there).
        """
        eyes = np.asarray(eyes_xyz, dtype=np.float64).reshape(-1, 3)
        if not 0 <= landmark < len(self.sphere_radii):
            raise IndexError(f"landmark index {landmark} out of range")
        landmarks = np.full(len(eyes), landmark, dtype=np.int64)
        return self.solid_angles(eyes, landmarks, rays=rays, blockers=blockers)

    def solid_angles(
        self,
        eyes_xyz: np.ndarray,
        landmarks: np.ndarray,
        *,
        rays: int = 1024,
        blockers: Cylinders | None = None,
    ) -> np.ndarray:
        """float64 [M]: visible solid angle (sr) of ``landmarks[i]`` from ``eyes_xyz[i]``, as
        :meth:`landmark_solid_angles` measures it, for any landmark on each row: a plan's few
        re-measurements go to Embree in one call, not one per landmark."""
        eyes = np.asarray(eyes_xyz, dtype=np.float64).reshape(-1, 3)
        landmarks = np.asarray(landmarks, dtype=np.int64).reshape(-1)
        if len(landmarks) != len(eyes):
            raise ValueError("landmarks must have one row per eye")
        if len(landmarks) and not (
            0 <= landmarks.min() and landmarks.max() < len(self.sphere_radii)
        ):
            raise IndexError(f"landmark index out of range 0..{len(self.sphere_radii) - 1}")
        if rays < 1:
            raise ValueError("rays must be positive")
        if blockers is not None and len(blockers) != len(eyes):
            raise ValueError("blockers must have one row per eye")
        out = np.zeros(len(eyes))
        per_call = max(1, RAYS_PER_CALL // rays)
        for s in range(0, len(eyes), per_call):
            e = eyes[s : s + per_call]
            lm = landmarks[s : s + per_call]
            c, r = self.sphere_centers[lm], self.sphere_radii[lm]
            v = c - e
            d = np.linalg.norm(v, axis=1)
            inside = d <= r
            axes = np.where(
                inside[:, None], np.array([0.0, 0.0, 1.0]), v / np.where(d > 0, d, 1.0)[:, None]
            )
            sin_half = np.where(inside, 1.0, r / np.where(d > 0, d, 1.0))
            cos_half = np.where(inside, -1.0, np.sqrt(np.clip(1.0 - sin_half**2, 0.0, 1.0)))
            cone_sr = 2.0 * math.pi * (1.0 - cos_half)
            dirs3 = cone_directions(axes, cos_half, rays)
            max_dist = None
            if blockers is not None:
                t = ray_cylinder_entry(e, dirs3, blockers.take(np.arange(s, s + len(e))))
                max_dist = np.ascontiguousarray(
                    np.minimum(t * self._scale, 1e30).astype(np.float32).ravel()
                )
            origins = np.repeat(self._to_embree(e), rays, axis=0)
            group = self._groups(origins, dirs3.reshape(-1, 3), max_dist).reshape(len(e), rays)
            out[s : s + per_call] = cone_sr * self._members[group, lm[:, None]].mean(axis=1)
        return out

    def landmark_solid_angle(
        self, eye_xyz: np.ndarray, landmark: int, *, rays: int = 2048
    ) -> float:
        """Visible solid angle (sr) of ``landmark`` from one eye, every other face occluding."""
        return float(
            self.landmark_solid_angles(np.asarray(eye_xyz).reshape(1, 3), landmark, rays=rays)[0]
        )
