"""Fixtures of the scenario tests: one planner per shipped place, its grids built once.

Grids come from the ordinary cache (``$SVP_CACHE_DIR`` or ``~/.cache/svp``), as ``svp
precompute`` leaves them, so a second run does not rebuild them. The mall is planned at
0.8 m (the resolution of the paper's Table I); the lab at its own 0.4 m, which its window
and doors need.
"""

from __future__ import annotations

import pytest

from svp.planner import Planner
from svp.raycast import SceneRaycaster
from tests.scenarios.support import LAB_RESOLUTION_M, MALL_RESOLUTION_M


@pytest.fixture(scope="session")
def mall() -> Planner:
    planner = Planner.from_scenario("mall")
    planner.grids(MALL_RESOLUTION_M)
    return planner


@pytest.fixture(scope="session")
def lab() -> Planner:
    planner = Planner.from_scenario("lab")
    planner.grids(LAB_RESOLUTION_M)
    return planner


@pytest.fixture(scope="session")
def lab_raycaster(lab: Planner) -> SceneRaycaster:
    return SceneRaycaster(lab.scenario)
