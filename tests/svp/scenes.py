"""Small synthetic scenes built in code, written as real scenario folders (.glb + scenario.toml).

Everyone's tests can reuse these: geometry is given in the scenario frame (z up, metres) and
written as a y-up glTF, exactly as a scenario from a modelling tool would be, so the loader's
axis conversion is exercised too.

Typical use::

    root = make_scene(
        tmp_path,
        boxes=[floor_box(0, 0, 10, 8), box("Wall", (4, 0, 0), (4.1, 8, 2.5)),
               sign("SignA", center=(8, 4, 2.0), size=(0.02, 0.5, 0.5))],
        landmarks={"sign_a": ["SignA"]},
    )
    scenario = load_scenario(root)
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from svp.raycast import SceneRaycaster
from svp.scenario import Y_UP_TO_Z_UP, Scenario

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class Box:
    """An axis-aligned box node of the scene (scenario frame, metres)."""

    name: str
    min_xyz: Vec3
    max_xyz: Vec3

    def mesh(self) -> trimesh.Trimesh:
        return trimesh.creation.box(bounds=np.array([self.min_xyz, self.max_xyz], dtype=float))


def box(name: str, min_xyz: Sequence[float], max_xyz: Sequence[float]) -> Box:
    lo = tuple(float(v) for v in min_xyz)
    hi = tuple(float(v) for v in max_xyz)
    if any(h <= lo_ for lo_, h in zip(lo, hi, strict=True)):
        raise ValueError(f"box {name!r}: max {hi} must exceed min {lo} on every axis")
    return Box(name=name, min_xyz=lo, max_xyz=hi)  # type: ignore[arg-type]


def floor_box(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    *,
    name: str = "Floor",
    top_z: float = 0.0,
    thickness_m: float = 0.1,
) -> Box:
    """A floor slab whose top face is at ``top_z``."""
    return box(name, (x0, y0, top_z - thickness_m), (x1, y1, top_z))


def sign(name: str, *, center: Sequence[float], size: Sequence[float]) -> Box:
    """A box of the given (sx, sy, sz) size around ``center`` (a sign is a thin box)."""
    c = np.asarray(center, dtype=float)
    s = np.asarray(size, dtype=float) / 2.0
    return box(name, tuple(c - s), tuple(c + s))


def wall_with_door(
    name: str,
    *,
    x: float,
    y0: float,
    y1: float,
    door_y0: float,
    door_y1: float,
    thickness_m: float = 0.1,
    height_m: float = 2.5,
    lintel_z: float | None = 2.1,
) -> list[Box]:
    """A wall along y at ``x`` with a door opening between ``door_y0`` and ``door_y1``.

    The lintel above the door (from ``lintel_z`` to the wall's top) is part of the wall, as in
    a real building: the opening must still come out free on the navigation grid.
    """
    t = thickness_m / 2.0
    parts = [
        box(f"{name}_a", (x - t, y0, 0.0), (x + t, door_y0, height_m)),
        box(f"{name}_b", (x - t, door_y1, 0.0), (x + t, y1, height_m)),
    ]
    if lintel_z is not None and lintel_z < height_m:
        parts.append(box(f"{name}_lintel", (x - t, door_y0, lintel_z), (x + t, door_y1, height_m)))
    return parts


def write_glb(path: Path, meshes: Mapping[str, trimesh.Trimesh]) -> None:
    """Write named scenario-frame (z-up) meshes as a y-up glTF binary, one node per mesh."""
    to_file = np.linalg.inv(Y_UP_TO_Z_UP)
    scene = trimesh.Scene()
    for node, m in meshes.items():
        mm = m.copy()
        mm.apply_transform(to_file)
        scene.add_geometry(mm, node_name=node, geom_name=node)
    path.write_bytes(scene.export(file_type="glb"))


def _toml_value(v: object) -> str:
    # json's string/number/list/bool spelling is valid TOML for the values used here
    return json.dumps(v)


def make_scene(
    tmp_path: Path,
    *,
    boxes: Sequence[Box],
    landmarks: Mapping[str, Sequence[str]],
    meshes: Mapping[str, trimesh.Trimesh] | None = None,
    name: str = "test_scene",
    folder: str | None = None,
    floor_z: float = 0.0,
    resolution_m: float = 0.4,
    eye_heights_m: Sequence[float] = (1.1, 1.5, 1.9),
    base_xy: tuple[float, float] = (0.0, 0.0),
    destinations: Sequence[Mapping[str, object]] = (),
) -> Path:
    """Write a scenario folder under ``tmp_path`` and return it.

    ``landmarks`` maps a landmark name to its node names or patterns. ``meshes`` adds arbitrary
    named nodes (z-up). ``destinations`` are dicts shaped like the TOML tables, e.g.
    ``{"name": "shop", "position": [9, 4], "routes": [{"landmark": "sign_a",
    "route_duration_s": 5.0}]}``.
    """
    root = tmp_path / (folder or name)
    root.mkdir(parents=True, exist_ok=True)
    nodes: dict[str, trimesh.Trimesh] = {b.name: b.mesh() for b in boxes}
    for node, m in (meshes or {}).items():
        if node in nodes:
            raise ValueError(f"node {node!r} given twice")
        nodes[node] = m
    write_glb(root / "scene.glb", nodes)
    lines = [
        f"name = {_toml_value(name)}",
        'mesh = "scene.glb"',
        'up = "y"',
        f"floor_z = {float(floor_z)!r}",
        "",
        "[grid]",
        f"resolution_m = {float(resolution_m)!r}",
        f"eye_heights_m = {_toml_value([float(h) for h in eye_heights_m])}",
        "",
        "[guide]",
        f"base = {_toml_value([float(base_xy[0]), float(base_xy[1])])}",
    ]
    for lm_name, lm_nodes in landmarks.items():
        lines += ["", "[[landmarks]]", f"name = {_toml_value(lm_name)}"]
        lines.append(f"nodes = {_toml_value(list(lm_nodes))}")
    for dest in destinations:
        lines += ["", "[[destinations]]"]
        for key, value in dest.items():
            if key != "routes":
                lines.append(f"{key} = {_toml_value(value)}")
        routes = dest.get("routes", [])
        assert isinstance(routes, list)
        for route in routes:
            lines.append("[[destinations.routes]]")
            for key, value in route.items():
                lines.append(f"{key} = {_toml_value(value)}")
    (root / "scenario.toml").write_text("\n".join(lines) + "\n")
    return root


def open_room(
    tmp_path: Path,
    *,
    size_xy: tuple[float, float] = (10.0, 8.0),
    extra: Sequence[Box] = (),
    landmarks: Mapping[str, Sequence[str]] | None = None,
    **kwargs: object,
) -> Path:
    """A floor with one sign ("SignA", landmark "sign_a") on a post near the far end, plus
    ``extra`` boxes: the smallest scene a planner test can start from."""
    sx, sy = size_xy
    boxes = [
        floor_box(0.0, 0.0, sx, sy),
        sign("SignA", center=(sx - 0.5, sy / 2.0, 2.0), size=(0.05, 0.8, 0.6)),
        *extra,
    ]
    lms = landmarks if landmarks is not None else {"sign_a": ["SignA"]}
    return make_scene(tmp_path, boxes=boxes, landmarks=lms, **kwargs)  # type: ignore[arg-type]


# --- ready-made scenes (each returns a scenario folder) -------------------------------------


def quad(corners: Sequence[Sequence[float]]) -> trimesh.Trimesh:
    """A flat, open, four-cornered sheet (two triangles), e.g. a sign without thickness."""
    v = np.asarray(corners, dtype=float)
    if v.shape != (4, 3):
        raise ValueError("a quad needs four 3-D corners")
    return trimesh.Trimesh(vertices=v, faces=[[0, 1, 2], [0, 2, 3]], process=False)


def door_scene(tmp_path: Path) -> Path:
    """10 x 8 m floor cut by a wall at x = 5 (0.1 m thick, 2.5 m high) with a 1.2 m door
    between y = 3.4 and 4.6 (lintel from 2.1 m); a sign at the far end."""
    boxes = [
        floor_box(0.0, 0.0, 10.0, 8.0),
        *wall_with_door("Wall", x=5.0, y0=0.0, y1=8.0, door_y0=3.4, door_y1=4.6),
        sign("SignA", center=(9.9, 4.0, 2.2), size=(0.05, 0.8, 0.6)),
    ]
    return make_scene(tmp_path, boxes=boxes, landmarks={"sign_a": ["SignA"]}, name="door")


def hole_scene(tmp_path: Path) -> Path:
    """10 x 8 m floor with a 2 x 2 m hole (a stairwell) over x 4..6, y 3..5, a table (top at
    0.75 m) over x 1..2, y 6..7, a 5 cm mat over x 7..9, y 1..2, a sign hanging above head
    height (2.0 to 2.6 m) over x 8..8.6, y 6..6.05 and a solid 3 m high block (a shop) over
    x 7..9.6, y 2.6..5.4."""
    boxes = [
        floor_box(0.0, 0.0, 4.0, 8.0, name="Floor_w"),
        floor_box(6.0, 0.0, 10.0, 8.0, name="Floor_e"),
        floor_box(4.0, 0.0, 6.0, 3.0, name="Floor_s"),
        floor_box(4.0, 5.0, 6.0, 8.0, name="Floor_n"),
        box("Basement", (0.0, 0.0, -3.1), (10.0, 8.0, -3.0)),
        box("Table", (1.0, 6.0, 0.0), (2.0, 7.0, 0.75)),
        box("Mat", (7.0, 1.0, 0.0), (9.0, 2.0, 0.05)),
        box("HangingSign", (8.0, 6.0, 2.0), (8.6, 6.05, 2.6)),
        box("Block", (7.0, 2.6, 0.0), (9.6, 5.4, 3.0)),
    ]
    return make_scene(tmp_path, boxes=boxes, landmarks={"sign": ["HangingSign"]}, name="hole")


def closed_room_scene(tmp_path: Path) -> Path:
    """12 x 8 m floor with a closed room (walls all round, no door) over x 8..11, y 2..6."""
    t = 0.1
    boxes = [
        floor_box(0.0, 0.0, 12.0, 8.0),
        box("Room_s", (8.0, 2.0, 0.0), (11.0, 2.0 + t, 2.5)),
        box("Room_n", (8.0, 6.0 - t, 0.0), (11.0, 6.0, 2.5)),
        box("Room_w", (8.0, 2.0, 0.0), (8.0 + t, 6.0, 2.5)),
        box("Room_e", (11.0 - t, 2.0, 0.0), (11.0, 6.0, 2.5)),
        sign("SignA", center=(0.1, 4.0, 2.2), size=(0.05, 0.8, 0.6)),
    ]
    return make_scene(tmp_path, boxes=boxes, landmarks={"sign_a": ["SignA"]}, name="closed_room")


def window_scene(tmp_path: Path) -> Path:
    """A wall at x = 5 (full width) with a window over y 3..5 whose sill is at 1.3 m and top at
    2.0 m; behind it, a 0.4 m box ("Bed", landmark "bed") at x 6.8..7.2, y 3.8..4.2,
    z 0.9..1.3: no eye below the sill sees it (a child's 1.1 m eyes); 1.5 m eyes at x = 3 see
    its top over the sill."""
    t = 0.05
    boxes = [
        floor_box(0.0, 0.0, 10.0, 8.0),
        box("Wall_s", (5.0 - t, 0.0, 0.0), (5.0 + t, 3.0, 2.5)),
        box("Wall_n", (5.0 - t, 5.0, 0.0), (5.0 + t, 8.0, 2.5)),
        box("Wall_sill", (5.0 - t, 3.0, 0.0), (5.0 + t, 5.0, 1.3)),
        box("Wall_top", (5.0 - t, 3.0, 2.0), (5.0 + t, 5.0, 2.5)),
        box("Bed", (6.8, 3.8, 0.9), (7.2, 4.2, 1.3)),
    ]
    return make_scene(tmp_path, boxes=boxes, landmarks={"bed": ["Bed"]}, name="window")


def wall_hides_sign_scene(tmp_path: Path) -> Path:
    """12 x 8 m floor; a sign ("SignA", landmark "sign_a") on a post at x 11.5, y 1.5, 1.2 to
    1.8 m high, facing -x; a 2.5 m wall at x = 6 over y 0..3.5 between it and the west end."""
    boxes = [
        floor_box(0.0, 0.0, 12.0, 8.0),
        box("Wall", (5.95, 0.0, 0.0), (6.05, 3.5, 2.5)),
        sign("SignA", center=(11.5, 1.5, 1.5), size=(0.04, 1.0, 0.6)),
    ]
    return make_scene(tmp_path, boxes=boxes, landmarks={"sign_a": ["SignA"]}, name="wall_sign")


def two_landmarks_scene(tmp_path: Path) -> Path:
    """Landmark "front" (a 1 m cube at x 6..7, y 3.5..4.5, z 1..2) stands in front of landmark
    "back" (a 1 x 2 x 2 m box at x 9..9.5, y 3..5, z 0.5..2.5), seen from the west."""
    boxes = [
        floor_box(0.0, 0.0, 12.0, 8.0),
        box("Front", (6.0, 3.5, 1.0), (7.0, 4.5, 2.0)),
        box("Back", (9.0, 3.0, 0.5), (9.5, 5.0, 2.5)),
    ]
    return make_scene(
        tmp_path, boxes=boxes, landmarks={"front": ["Front"], "back": ["Back"]}, name="two"
    )


# --- an independent check of what the bodies hide ------------------------------------------


def caster_with_bodies(
    scenario: Scenario, bodies: Sequence[tuple[float, float, float, float]]
) -> SceneRaycaster:
    """A ray caster over the scenario's mesh with each body (x, y, radius, top z) added as a
    mesh cylinder (64 sides, floor to top): bodies occlude as ordinary geometry, without the
    planner's analytic ray-cylinder code."""
    parts = [scenario.mesh]
    for x, y, r, top in bodies:
        c = trimesh.creation.cylinder(radius=r, height=top - scenario.floor_z, sections=64)
        c.apply_translation([x, y, scenario.floor_z + (top - scenario.floor_z) / 2.0])
        parts.append(c)
    merged = trimesh.util.concatenate(parts)
    fl = scenario.face_landmarks
    extra = len(merged.faces) - len(scenario.mesh.faces)
    return SceneRaycaster.from_arrays(
        vertices=np.asarray(merged.vertices),
        faces=np.asarray(merged.faces),
        face_group=np.concatenate([fl.face_group, np.full(extra, -1, dtype=np.int32)]),
        groups=fl.groups,
        landmark_names=tuple(lm.name for lm in scenario.landmarks),
        landmark_vertices=[np.asarray(lm.mesh.vertices) for lm in scenario.landmarks],
    )
