"""The planner's own ray caster: visibility measured at plan time, where the grid cannot tell
(what the agents' bodies hide, eyes outside the precomputed heights).
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from svp.bodies import Cylinders
from svp.models import VISIBILITY_UNIT_SR, GuideModel, VisitorModel
from svp.raycast import SceneRaycaster
from svp.scenario import Scenario
from svp.visibility import landmark_reach_m

log = logging.getLogger(__name__)


class Remeasurer:
    """Exact visibility scores for one scenario, safe to share between threads.

    The precomputed grid holds each landmark's visible solid angle from cell centres at a few
    eye heights, with no agents in the scene. Two things only a measurement at plan time can
    give:

    * what each agent's body hides from the other (a wide or low landmark half hidden by the
      robot while the line to its centre passes beside it): :meth:`pair_scores` casts the rays
      from both eyes at their true heights with the other agent as a solid cylinder;
    * eye heights outside the precomputed layers (a child's 0.9 m eyes under a 1.1 m layer):
      :meth:`layer` measures the cells a request can use, once, and keeps them.

    The same lattice of rays as the grid's (``svp.raycast``), so with no body in the way a
    measurement at a layer's height reproduces the grid's value.
    """

    def __init__(self, scenario: Scenario, *, min_score: float) -> None:
        self.scenario = scenario
        self.min_score = float(min_score)
        self._caster: SceneRaycaster | None = None
        self._reach: dict[int, float] = {}
        self._layers: dict[tuple[float, int, float], tuple[np.ndarray, np.ndarray]] = {}
        self._lock = threading.Lock()

    def _raycaster(self) -> SceneRaycaster:
        if self._caster is None:
            t0 = time.perf_counter()
            self._caster = SceneRaycaster(self.scenario)
            log.info(
                "ray caster of %s built in %.2f s for plan-time re-measurement",
                self.scenario.name,
                time.perf_counter() - t0,
            )
        return self._caster

    def prepare(self) -> None:
        """Build the ray caster now rather than at the first re-measurement."""
        with self._lock:
            self._raycaster()

    def reach_m(self, landmark: int) -> float:
        """Beyond this distance the landmark cannot reach ``min_score`` (as in the grid)."""
        r = self._reach.get(landmark)
        if r is None:
            mesh = self.scenario.landmarks[landmark].mesh
            r = landmark_reach_m(mesh, min_score=self.min_score)
            self._reach[landmark] = r
        return r

    def scores(
        self,
        *,
        eyes: np.ndarray,
        landmarks: np.ndarray,
        rays: int,
        blockers: Cylinders | None = None,
    ) -> np.ndarray:
        """float[n]: visibility score of ``landmarks[i]`` (scenario indices) from ``eyes[i]``,
        row i of ``blockers`` hiding what lies behind it."""
        eyes = np.asarray(eyes, dtype=float).reshape(-1, 3)
        landmarks = np.asarray(landmarks, dtype=np.int64)
        with self._lock:
            out = self._raycaster().solid_angles(eyes, landmarks, rays=rays, blockers=blockers)
        return out / VISIBILITY_UNIT_SR

    def spots_clear(
        self, *, xy: np.ndarray, radius_m: float, floor_z: float, top_m: float
    ) -> np.ndarray:
        """bool[n]: whether a body of ``radius_m`` standing at each spot touches no geometry
        (horizontal rays from its axis, 16 directions at 5 heights between a step and ``top_m``
        above the floor). The visitor does not stand on a cell centre, so the navigation grid's
        clearance does not cover the spot itself."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        n = len(xy)
        if n == 0:
            return np.zeros(0, dtype=bool)
        angles = np.arange(16) * (2.0 * np.pi / 16)
        heights = np.linspace(0.15, max(0.2, top_m), 5)
        dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros(16)], axis=1)
        origins = np.zeros((n, 5, 16, 3))
        origins[..., 0] = xy[:, None, None, 0]
        origins[..., 1] = xy[:, None, None, 1]
        origins[..., 2] = floor_z + heights[None, :, None]
        d = np.broadcast_to(dirs[None, None], (n, 5, 16, 3)).reshape(-1, 3)
        with self._lock:
            hit = self._raycaster().hit_within(origins.reshape(-1, 3), d, radius_m)
        return np.asarray(~hit.reshape(n, -1).any(axis=1))

    def pair_scores(
        self,
        *,
        guide_xy: np.ndarray,
        visitor_xy: np.ndarray,
        landmarks: np.ndarray,
        floor_z: float,
        guide: GuideModel,
        visitor: VisitorModel,
        head_clearance_m: float,
        rays: int,
    ) -> tuple[np.ndarray, np.ndarray]:
        """(guide score, visitor score) float[n] of each placement: the robot's eyes with the
        visitor's body in the scene, the visitor's with the robot's, at their true heights."""
        guide_xy = np.asarray(guide_xy, dtype=float).reshape(-1, 2)
        visitor_xy = np.asarray(visitor_xy, dtype=float).reshape(-1, 2)
        n = len(guide_xy)
        guide_eyes = np.column_stack([guide_xy, np.full(n, floor_z + guide.eye_height_m)])
        visitor_eyes = np.column_stack([visitor_xy, np.full(n, floor_z + visitor.eye_height_m)])
        guide_body = Cylinders.standing(
            xy=guide_xy,
            radius_m=guide.body_radius_m,
            floor_z=floor_z,
            eye_height_m=guide.eye_height_m,
            head_clearance_m=head_clearance_m,
        )
        visitor_body = Cylinders.standing(
            xy=visitor_xy,
            radius_m=visitor.body_radius_m,
            floor_z=floor_z,
            eye_height_m=visitor.eye_height_m,
            head_clearance_m=head_clearance_m,
        )
        both = self.scores(  # the guide's eyes, then the visitor's: one batch of rays
            eyes=np.concatenate([guide_eyes, visitor_eyes]),
            landmarks=np.concatenate([landmarks, landmarks]),
            rays=rays,
            blockers=Cylinders.concatenate(visitor_body, guide_body),
        )
        return both[:n], both[n:]

    def layer(
        self,
        *,
        landmark: int,
        eye_height_m: float,
        centres_xy: np.ndarray,
        needed: np.ndarray,
        floor_z: float,
        resolution_m: float,
        rays: int,
    ) -> np.ndarray:
        """Score float[ny, nx] of a landmark at an eye height the grid does not hold, measured
        on the ``needed`` cells (bool[ny, nx]) within the landmark's reach; kept, so a later
        request only measures the cells it adds. Other cells hold 0."""
        key = (float(resolution_m), int(landmark), round(float(eye_height_m), 4))
        with self._lock:
            values, filled = self._layers.get(key, (None, None))
            if values is None or filled is None:
                values = np.zeros(needed.shape)
                filled = np.zeros(needed.shape, dtype=bool)
        mesh = self.scenario.landmarks[landmark].mesh
        lo, hi = mesh.bounds[0], mesh.bounds[1]
        todo = needed & ~filled
        if todo.any():
            flat = np.flatnonzero(todo)
            xy = np.asarray(centres_xy, dtype=float).reshape(-1, 2)[flat]
            eyes = np.column_stack([xy, np.full(len(xy), floor_z + eye_height_m)])
            gap = np.maximum(np.maximum(lo - eyes, eyes - hi), 0.0)
            near = np.linalg.norm(gap, axis=1) <= self.reach_m(landmark)
            t0 = time.perf_counter()
            got = np.zeros(len(flat))
            if near.any():
                got[near] = self.scores(
                    eyes=eyes[near],
                    landmarks=np.full(int(near.sum()), landmark),
                    rays=rays,
                )
            values = values.copy()
            filled = filled.copy()
            values.ravel()[flat] = got
            filled.ravel()[flat] = True
            log.info(
                "measured %s at eye height %.2f m (outside the grid's layers) on %d cells "
                "in %.2f s",
                self.scenario.landmarks[landmark].name,
                eye_height_m,
                int(near.sum()),
                time.perf_counter() - t0,
            )
            with self._lock:
                if len(self._layers) > 256:
                    self._layers.clear()
                self._layers[key] = (values, filled)
        return values
