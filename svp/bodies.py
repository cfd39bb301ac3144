"""The agents as bodies: vertical cylinders standing on the floor that hide what is behind them,
so the planner can measure what the guide's body hides from the visitor and the visitor's from
the guide.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, kw_only=True)
class Cylinders:
    """M vertical solid cylinders, one per row (one blocker for each of M eyes).

    A person pointing stands beside the listener; either body can hide part of a landmark from
    the other. The planner measures that exactly: each agent is a solid cylinder from the floor
    to a little above its eyes, and a ray from the other agent's eye that enters it before
    reaching the scene stops there (:meth:`svp.raycast.SceneRaycaster.landmark_solid_angles`).
    """

    axis_xy: np.ndarray  # float[M, 2]
    radius_m: np.ndarray  # float[M]
    bottom_z: np.ndarray  # float[M]
    top_z: np.ndarray  # float[M]

    def __len__(self) -> int:
        return int(len(self.radius_m))

    @classmethod
    def standing(
        cls,
        *,
        xy: np.ndarray,
        radius_m: float,
        floor_z: float,
        eye_height_m: float,
        head_clearance_m: float,
    ) -> Cylinders:
        """Bodies standing at xy ([M, 2]): floor to ``head_clearance_m`` above the eyes."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        m = len(xy)
        return cls(
            axis_xy=xy,
            radius_m=np.full(m, float(radius_m)),
            bottom_z=np.full(m, float(floor_z)),
            top_z=np.full(m, float(floor_z + eye_height_m + head_clearance_m)),
        )

    @classmethod
    def concatenate(cls, *parts: Cylinders) -> Cylinders:
        """The rows of ``parts``, one after another."""
        return cls(
            axis_xy=np.concatenate([p.axis_xy for p in parts]).reshape(-1, 2),
            radius_m=np.concatenate([p.radius_m for p in parts]),
            bottom_z=np.concatenate([p.bottom_z for p in parts]),
            top_z=np.concatenate([p.top_z for p in parts]),
        )

    def take(self, index: np.ndarray) -> Cylinders:
        """The cylinders of some rows, in that order."""
        i = np.asarray(index, dtype=np.int64)
        return Cylinders(
            axis_xy=self.axis_xy[i],
            radius_m=self.radius_m[i],
            bottom_z=self.bottom_z[i],
            top_z=self.top_z[i],
        )


def ray_cylinder_entry(
    origins: np.ndarray, directions: np.ndarray, cylinders: Cylinders
) -> np.ndarray:
    """Distance along each ray to where it enters its cylinder; inf where it misses.

    ``origins`` [M, 3] and ``cylinders`` (M rows) pair up with ``directions`` [M, n, 3] (unit
    vectors): ray j of eye i is tested against cylinder i. The solid cylinder is the
    intersection of an infinite vertical cylinder and a z slab, so the ray's inside interval is
    the overlap of the two intervals (slab method); a ray starting inside enters at 0.
    """
    o = np.asarray(origins, dtype=np.float64)[:, None, :]
    d = np.asarray(directions, dtype=np.float64)
    cx = cylinders.axis_xy[:, None, 0]
    cy = cylinders.axis_xy[:, None, 1]
    r = cylinders.radius_m[:, None]
    fx, fy = o[..., 0] - cx, o[..., 1] - cy
    dx, dy, dz = d[..., 0], d[..., 1], d[..., 2]
    a = dx * dx + dy * dy
    b = 2.0 * (fx * dx + fy * dy)
    c = fx * fx + fy * fy - r * r
    disc = b * b - 4.0 * a * c
    with np.errstate(divide="ignore", invalid="ignore"):
        sq = np.sqrt(np.maximum(disc, 0.0))
        side_ok = a > 1e-12
        t0_xy = np.where(side_ok, (-b - sq) / (2.0 * a), np.where(c <= 0.0, -np.inf, np.inf))
        t1_xy = np.where(side_ok, (-b + sq) / (2.0 * a), np.where(c <= 0.0, np.inf, -np.inf))
        misses_xy = side_ok & (disc < 0.0)
        z0 = cylinders.bottom_z[:, None] - o[..., 2]
        z1 = cylinders.top_z[:, None] - o[..., 2]
        flat = np.abs(dz) < 1e-12
        ta = np.where(flat, np.where(z0 <= 0.0, -np.inf, np.inf), z0 / dz)
        tb = np.where(flat, np.where(z1 >= 0.0, np.inf, -np.inf), z1 / dz)
    t0_z, t1_z = np.minimum(ta, tb), np.maximum(ta, tb)
    enter = np.maximum(np.maximum(t0_xy, t0_z), 0.0)
    leave = np.minimum(t1_xy, t1_z)
    hit = ~misses_xy & (enter <= leave)
    return np.where(hit, enter, np.inf)
