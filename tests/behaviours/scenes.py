"""A small information-desk scene for the agent's tests, written as a real scenario folder.

A 12 x 8 m hall. The robot's base is at (1.5, 2.0) and the visitor stands 0.75 m east of it.
- ``hall`` is signed by ``hall_sign``, high on the east wall and in plain view from the desk:
  no guiding, and the sign is the destination itself (no route text).
- ``office`` lies behind a wall (x = 4, y 0..5.4): its sign ``office_sign`` on the north wall
  at x = 2.5 is hidden from the desk by a screen, so the planner has the visitor step around it;
  the route is based on that sign. A second landmark ``exit_sign`` serves the same destination
  (a fallback when the first is not seen).
"""

from __future__ import annotations

from pathlib import Path

from tests.svp.scenes import box, floor_box, make_scene, sign

BASE_XY = (1.5, 2.0)
VISITOR_XY = (2.25, 2.0)

DESTINATIONS: list[dict[str, object]] = [
    {
        "name": "hall",
        "position": [11.0, 4.0],
        "routes": [
            {"landmark": "hall_sign", "route_duration_s": 0.0, "route_complexity": 0, "text": ""}
        ],
    },
    {
        "name": "office",
        "position": [6.0, 7.0],
        "routes": [
            {
                "landmark": "office_sign",
                "route_duration_s": 4.0,
                "route_complexity": 1,
                "text": "The office is just behind that sign, through the gap on the left.",
            },
            {
                "landmark": "exit_sign",
                "route_duration_s": 8.0,
                "route_complexity": 2,
                "text": "Walk to that exit sign, then turn left: the office is the first door.",
            },
        ],
    },
]


def desk_scene(tmp_path: Path) -> Path:
    """Write the scene under ``tmp_path`` and return its folder."""
    boxes = [
        floor_box(0.0, 0.0, 12.0, 8.0),
        sign("HallSign", center=(11.9, 2.0, 2.0), size=(0.05, 3.0, 1.5)),
        # a screen north of the desk hides the office sign from where the visitor stands
        box("Screen", (1.0, 3.2, 0.0), (3.4, 3.3, 2.6)),
        sign("OfficeSign", center=(2.5, 7.9, 2.0), size=(0.8, 0.05, 0.5)),
        sign("ExitSign", center=(0.9, 7.9, 2.2), size=(0.8, 0.05, 0.5)),
    ]
    return make_scene(
        tmp_path,
        boxes=boxes,
        landmarks={
            "hall_sign": ["HallSign"],
            "office_sign": ["OfficeSign"],
            "exit_sign": ["ExitSign"],
        },
        name="desk",
        resolution_m=0.4,
        eye_heights_m=(1.1, 1.6),
        base_xy=BASE_XY,
        destinations=DESTINATIONS,
    )
