"""How bodies move in the simulated world: polylines on the navigation grid at a speed. Plain numpy,
no Zenoh and no clock: a Mover only moves when told how much time passed, so the world (and a
test) decides what a step is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from svp.models import Point2
from svp.navgrid import NavGrid

#: Where a visitor stands by default: this far from the robot's start, toward +x.
DEFAULT_VISITOR_OFFSET_M = 0.75


class FollowPolicy(BaseModel):
    """How willingly the visitor follows: always, never, or for that many simulated seconds."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    kind: Literal["always", "never", "stop-after"] = "always"
    after_s: float | None = Field(None, ge=0.0, description="stop-after only: seconds of walking.")

    @classmethod
    def parse(cls, text: str) -> FollowPolicy:
        """``always``, ``never`` or ``stop-after:SECONDS``; ValueError (one line) otherwise."""
        text = text.strip()
        if text in ("always", "never"):
            return cls(kind=text)
        if text.startswith("stop-after:"):
            try:
                seconds = float(text.split(":", 1)[1])
            except ValueError:
                seconds = math.nan
            if not math.isfinite(seconds) or seconds < 0.0:
                raise ValueError(f"--follow {text!r}: SECONDS must be a number >= 0")
            return cls(kind="stop-after", after_s=seconds)
        raise ValueError(f"--follow {text!r}: expected always, never or stop-after:SECONDS")

    def __str__(self) -> str:
        return f"stop-after:{self.after_s:g}" if self.kind == "stop-after" else self.kind

    def willing(self, *, spent_s: float) -> bool:
        """Whether a visitor who already walked ``spent_s`` for this request starts again."""
        if self.kind == "never":
            return False
        return not (
            self.kind == "stop-after" and self.after_s is not None and spent_s >= self.after_s
        )

    def walk_s(self, dt_s: float, *, spent_s: float) -> float:
        """How much of the next ``dt_s`` the visitor still walks (the rest it stands)."""
        if self.kind != "stop-after" or self.after_s is None:
            return dt_s
        return min(dt_s, max(0.0, self.after_s - spent_s))


@dataclass
class Mover:
    """A body on the floor moving along a polyline at a constant speed; yaw follows the motion."""

    xy: np.ndarray
    yaw: float
    speed_mps: float
    waypoints: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def moving(self) -> bool:
        return len(self.waypoints) > 0

    def go(self, waypoints: np.ndarray) -> None:
        self.waypoints = np.asarray(waypoints, dtype=float).reshape(-1, 2)

    def stop(self) -> None:
        self.waypoints = np.zeros((0, 2))

    def advance(self, dt_s: float) -> bool:
        """Move ``speed * dt`` along the waypoints; True when the last one was just reached."""
        if not self.moving or dt_s <= 0.0:
            return False
        budget = self.speed_mps * dt_s
        pts = np.vstack([self.xy[None, :], self.waypoints])
        seg = np.diff(pts, axis=0)
        seg_len = np.hypot(seg[:, 0], seg[:, 1])
        cum = np.cumsum(seg_len)
        moving = seg_len > 1e-9
        if cum[-1] <= budget:
            if moving.any():
                last = seg[np.flatnonzero(moving)[-1]]
                self.yaw = math.atan2(last[1], last[0])
            self.xy = pts[-1].copy()
            self.stop()
            return True
        k = int(np.searchsorted(cum, budget, side="right"))  # segment being walked
        before = cum[k - 1] if k > 0 else 0.0
        frac = (budget - before) / seg_len[k]
        self.xy = pts[k] + frac * seg[k]
        self.yaw = math.atan2(seg[k, 1], seg[k, 0])
        self.waypoints = self.waypoints[k:]
        return False


def route_between(navgrid: NavGrid, start_xy: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
    """Waypoints from start to goal along the grid, exact ends, start excluded.

    Raises ValueError (one line) when the goal is off the grid or unreachable."""
    try:
        path = np.asarray(
            navgrid.path(
                (float(start_xy[0]), float(start_xy[1])), (float(goal_xy[0]), float(goal_xy[1]))
            ),
            dtype=float,
        )
    except ValueError as exc:
        raise ValueError(str(exc).splitlines()[0]) from None
    if path.ndim != 2 or len(path) == 0:
        raise ValueError(
            f"no path from ({start_xy[0]:.2f}, {start_xy[1]:.2f}) to "
            f"({goal_xy[0]:.2f}, {goal_xy[1]:.2f}) on the navigation grid"
        )
    # The grid path runs between cell centres: keep its interior, ride the exact ends.
    return np.vstack([path[1:-1], np.asarray(goal_xy, dtype=float)[None, :]])


def on_grid(navgrid: NavGrid, xy: np.ndarray) -> bool:
    """True when ``xy`` lies in a free cell of the grid."""
    cell = navgrid.cell_of(float(xy[0]), float(xy[1]))
    return cell is not None and bool(navgrid.free[cell])


def visitor_start(navgrid: NavGrid, *, robot_xy: np.ndarray, given: Point2 | None) -> np.ndarray:
    """Where the visitor starts: ``given`` (which must be on the grid), else 0.75 m from the
    robot toward +x, or the free cell nearest that point."""
    if given is not None:
        xy = np.array(given.as_tuple(), dtype=float)
        if not on_grid(navgrid, xy):
            raise ValueError(f"visitor start ({xy[0]:.2f}, {xy[1]:.2f}) is off the navigation grid")
        return xy
    guess = np.asarray(robot_xy, dtype=float) + np.array([DEFAULT_VISITOR_OFFSET_M, 0.0])
    if on_grid(navgrid, guess):
        return guess
    return np.array(navgrid.center_of(*navgrid.nearest_free(*guess)))
