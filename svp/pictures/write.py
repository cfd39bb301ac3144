"""All the pictures of one plan at once: the API the guide agent's demo calls for each task,
and ``svp render --request``. A machine without EGL still gets ``plan.png``."""

from __future__ import annotations

import logging
from pathlib import Path

from svp.models import PlanRequest, PlanResult
from svp.navgrid import NavGrid
from svp.offscreen import RenderUnavailableError
from svp.pictures.plan import write_plan_picture
from svp.pictures.views import (
    VIEW_SCORE_RAYS,
    ViewRenderer,
    landmark_for_views,
    plan_views,
    write_views_picture,
)
from svp.raycast import SceneRaycaster
from svp.scenario import Scenario

log = logging.getLogger(__name__)


def write_plan_pictures(
    scenario: Scenario,
    request: PlanRequest,
    result: PlanResult,
    out_dir: Path | str,
    *,
    navgrid: NavGrid | None = None,
) -> list[Path]:
    """Write the plan's pictures under ``out_dir`` and return their paths.

    ``plan.png`` always; ``visitor_views.png`` and ``guide_views.png`` when an OpenGL context
    can be made (otherwise one warning says what to install). Without ``navgrid`` the plan is
    drawn on the scenario's cached navigation grid.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if navgrid is None:
        navgrid = _navgrid_for(scenario, request)
    written: list[Path] = []
    written.append(
        write_plan_picture(
            out / "plan.png", scenario=scenario, navgrid=navgrid, request=request, result=result
        )
    )

    name = landmark_for_views(request, result)
    index = scenario.landmark(name).index
    visitor_views, guide_views = plan_views(scenario, request, result)
    try:
        views_renderer = ViewRenderer(scenario)
        raycaster = SceneRaycaster(scenario)
        rays = int(getattr(request.params, "verification_rays", VIEW_SCORE_RAYS))
        for file, views, who, other in (
            ("visitor_views.png", visitor_views, "the visitor", "robot"),
            ("guide_views.png", guide_views, "the robot", "visitor"),
        ):
            written.append(
                write_views_picture(
                    out / file,
                    views_renderer=views_renderer,
                    raycaster=raycaster,
                    views=views,
                    landmark_index=index,
                    heading=f"What {who} sees looking at {name} (outlined)\n"
                    f"The {other} drawn as the planner models it: a cylinder hiding what "
                    "is behind it",
                    body_name=other,
                    rays=rays,
                )
            )
    except RenderUnavailableError as exc:
        log.warning("perspective views not drawn: %s", exc)
    return written


def _navgrid_for(scenario: Scenario, request: PlanRequest) -> NavGrid:
    from svp.cache import load_or_build_grids

    return load_or_build_grids(scenario, resolution_m=request.params.resolution_m).navgrid
