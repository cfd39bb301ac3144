"""A small information hall built in code, for the sim and the whole task flow.

Plan view (z up, metres; the base desk at the origin)::

    y=5  +-------------------------------------------+
         |   NorthSign                                |
         |                                            |
      W  |  base(0,0) visitor(0.75,0)  |              E   EastSign on the east wall,
      e  |                             | partition     a   hidden from the desk by the
      s  +-gap-+===== railing 1.35 m ==+ (x=2, full)   s   partition: seeing it needs
      t  |     SouthSign (low wall)    |               t   guiding around its north end
    y=-5 +-------------------------------------------+
        x=-2                          x=2            x=12

* ``cafe``: WestSign is on the west wall straight behind the robot, seen from the desk
  (no guiding); its second route uses NorthSign (a fallback).
* ``exit``: only EastSign, hidden by the partition: the visitor must be guided.
* A closed pen at x 8..10, y 2..4: free floor inside that no path reaches.
* ``lockers``: in the south-east part of the hall, beyond the partition; its only route is
  based on NorthSign (seen from the desk) and has no text: the robot computes its directions
  from the building; they turn round the partition under PartitionSign, which the robot
  points at too.
* ``library``: SouthSign, low behind a 1.35 m railing: an adult (eye 1.7 m) sees it over the
  railing from the desk, a child (eye 1.1 m) must step back to see its top over the railing.
"""

from __future__ import annotations

from pathlib import Path

from tests.svp.scenes import box, floor_box, make_scene, sign

HALL_X = (-2.0, 12.0)
HALL_Y = (-5.0, 5.0)
BASE_XY = (0.0, 0.0)
WALL_H_M = 2.5
RAILING_H_M = 1.35

DESTINATIONS: list[dict[str, object]] = [
    {
        "name": "cafe",
        "position": [-1.5, 3.5],
        "routes": [
            {
                "landmark": "west_sign",
                "route_duration_s": 4.0,
                "route_complexity": 1,
                "text": "The cafe is right under that sign.",
            },
            {
                "landmark": "north_sign",
                "route_duration_s": 8.0,
                "route_complexity": 2,
                "text": "Walk to that sign, then turn left: the cafe is there.",
            },
        ],
    },
    {
        "name": "exit",
        "position": [11.5, -3.0],
        "routes": [
            {
                "landmark": "east_sign",
                "route_duration_s": 6.0,
                "route_complexity": 1,
                "text": "Walk to the big sign at the end of the hall: the exit is below it.",
            }
        ],
    },
    {
        # no text, duration or step count: the directions are computed from the building
        "name": "lockers",
        "title": "the lockers",
        "position": [6.0, -4.0],
        "routes": [{"landmark": "north_sign"}],
    },
    {
        "name": "library",
        "position": [0.0, -4.0],
        "routes": [
            {
                "landmark": "south_sign",
                "route_duration_s": 5.0,
                "route_complexity": 1,
                "text": "The library is behind the railing, under that sign.",
            }
        ],
    },
]

VISITOR_PRESETS = """
[[visitors]]
name = "adult"
eye_height_m = 1.7
speed_mps = 0.9

[[visitors]]
name = "child"
eye_height_m = 1.1
speed_mps = 0.6
"""


def make_hall(tmp_path: Path, *, resolution_m: float = 0.4) -> Path:
    """Write the hall as a scenario folder under ``tmp_path`` and return it."""
    x0, x1 = HALL_X
    y0, y1 = HALL_Y
    t = 0.1
    boxes = [
        floor_box(x0, y0, x1, y1),
        box("WallWest", (x0 - t, y0 - t, 0.0), (x0, y1 + t, WALL_H_M)),
        box("WallEast", (x1, y0 - t, 0.0), (x1 + t, y1 + t, WALL_H_M)),
        box("WallSouth", (x0, y0 - t, 0.0), (x1, y0, WALL_H_M)),
        box("WallNorth", (x0, y1, 0.0), (x1, y1 + t, WALL_H_M)),
        box("Partition", (1.95, y0, 0.0), (2.05, 0.5, WALL_H_M)),
        box("Railing", (-0.8, -1.05, 0.0), (1.95, -0.95, RAILING_H_M)),
        # a closed pen: free floor inside that no path reaches
        box("PenWest", (8.0, 2.0, 0.0), (8.1, 4.1, WALL_H_M)),
        box("PenEast", (10.0, 2.0, 0.0), (10.1, 4.1, WALL_H_M)),
        box("PenSouth", (8.0, 2.0, 0.0), (10.1, 2.1, WALL_H_M)),
        box("PenNorth", (8.0, 4.0, 0.0), (10.1, 4.1, WALL_H_M)),
        sign("WestSign", center=(x0 + 0.03, 0.0, 1.8), size=(0.05, 2.0, 1.0)),
        sign("NorthSign", center=(0.5, y1 - 0.03, 1.8), size=(2.0, 0.05, 1.0)),
        sign("EastSign", center=(x1 - 0.03, -3.0, 1.8), size=(0.05, 3.0, 1.5)),
        sign("SouthSign", center=(0.0, y0 + 0.03, 1.7), size=(3.0, 0.05, 1.2)),
        # a flag sign over the way round the partition's north end, above head height
        sign("PartitionSign", center=(2.0, 0.9, 2.2), size=(0.9, 0.05, 0.5)),
    ]
    root = make_scene(
        tmp_path,
        boxes=boxes,
        landmarks={
            "west_sign": ["WestSign"],
            "north_sign": ["NorthSign"],
            "east_sign": ["EastSign"],
            "south_sign": ["SouthSign"],
            "partition_sign": ["PartitionSign"],
        },
        name="hall",
        resolution_m=resolution_m,
        eye_heights_m=(1.1, 1.25, 1.7),
        base_xy=BASE_XY,
        destinations=DESTINATIONS,
    )
    toml = root / "scenario.toml"
    toml.write_text(toml.read_text() + VISITOR_PRESETS)
    return root
