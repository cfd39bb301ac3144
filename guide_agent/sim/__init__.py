"""The simulated world the agent acts in: perception, navigation and gestures.

``motion`` moves bodies on the navigation grid, ``config`` says what a world is built from,
``world`` is the pure state machine (``SimWorld``: ``handle(msg)`` and ``step(dt_s)`` return
what to publish), ``node`` serves it over Zenoh (``World``) and ``command`` is
``guide-agent sim``; imports run in that order only. The names below are re-exported for
callers that predate the split; ``World`` is looked up on first use, so that importing the
pure world never loads Zenoh.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from guide_agent.sim.config import (
    DEFAULT_EYE_HEIGHT_M,
    DEFAULT_VISITOR_SPEED_MPS,
    WorldConfig,
    load_navgrid,
    load_scenario_or_fail,
    visitor_model,
)
from guide_agent.sim.motion import (
    DEFAULT_VISITOR_OFFSET_M,
    FollowPolicy,
    Mover,
    on_grid,
    route_between,
    visitor_start,
)
from guide_agent.sim.world import Outgoing, SimWorld

if TYPE_CHECKING:
    from guide_agent.sim.node import World


def __getattr__(name: str) -> object:
    if name == "World":
        from guide_agent.sim.node import World

        return World
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "DEFAULT_EYE_HEIGHT_M",
    "DEFAULT_VISITOR_OFFSET_M",
    "DEFAULT_VISITOR_SPEED_MPS",
    "FollowPolicy",
    "Mover",
    "Outgoing",
    "SimWorld",
    "World",
    "WorldConfig",
    "load_navgrid",
    "load_scenario_or_fail",
    "on_grid",
    "route_between",
    "visitor_model",
    "visitor_start",
]
