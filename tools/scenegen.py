"""Geometry helpers shared by the scenario generators (``make_mall.py``, ``make_lab.py``).

Places are built z-up in metres from axis-aligned boxes (walls with door and window openings,
lintels and sills, ceilings, thin signboards, shop boxes with a separate front panel) and
written as proper y-up glTF binaries, one named node per part, so that landmarks can be picked
by node name in ``scenario.toml``. Everything is deterministic: the same script writes the same
bytes.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh

log = logging.getLogger(__name__)

#: Scenario frame (z up) -> glTF file frame (y up): (x, y, z) -> (x, z, -y).
#: The inverse of ``svp.scenario.Y_UP_TO_Z_UP``.
Z_UP_TO_Y_UP = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)

RGBA = tuple[int, int, int, int]

WALL_RGBA: RGBA = (205, 205, 200, 255)
FLOOR_RGBA: RGBA = (120, 120, 125, 255)
CEILING_RGBA: RGBA = (235, 235, 235, 255)
SIGN_RGBA: RGBA = (30, 90, 200, 255)
FRONT_RGBA: RGBA = (200, 140, 40, 255)
FURNITURE_RGBA: RGBA = (150, 100, 70, 255)
DOOR_RGBA: RGBA = (120, 70, 40, 255)

Axis = Literal["x", "y"]


@dataclass(frozen=True)
class Opening:
    """A gap in a wall, measured along the wall from its start: a door (bottom 0) or a window.

    Above the opening, up to the wall's height, is the lintel; below a window is its sill.
    """

    start_m: float
    end_m: float
    top_m: float = 2.1
    bottom_m: float = 0.0

    def __post_init__(self) -> None:
        if not (self.end_m > self.start_m and self.top_m > self.bottom_m >= 0.0):
            raise ValueError(f"bad opening {self}")


def box(lo: Sequence[float], hi: Sequence[float], *, open_bottom: bool = False) -> trimesh.Trimesh:
    """An axis-aligned box between two corners (z up).

    ``open_bottom`` drops the underside: the navigation grid takes any surface just under a
    point for floor, so a solid block (a shop) must not offer one inside itself.
    """
    lo_a = np.asarray(lo, dtype=float)
    hi_a = np.asarray(hi, dtype=float)
    if not np.all(hi_a > lo_a):
        raise ValueError(f"box corners out of order: {lo} {hi}")
    m = trimesh.creation.box(extents=hi_a - lo_a)
    m.apply_translation((lo_a + hi_a) / 2.0)
    if open_bottom:
        keep = m.face_normals[:, 2] > -0.5
        m = trimesh.Trimesh(vertices=m.vertices, faces=m.faces[keep], process=False)
    return m


class SceneBuilder:
    """Named parts of a place, in the scenario frame; written once as a y-up ``.glb``."""

    def __init__(self) -> None:
        self._parts: dict[str, list[tuple[trimesh.Trimesh, RGBA]]] = {}

    @property
    def node_names(self) -> list[str]:
        return list(self._parts)

    def add(self, name: str, mesh: trimesh.Trimesh, *, rgba: RGBA = WALL_RGBA) -> None:
        """Add geometry to node ``name`` (created on first use; later parts are merged in)."""
        if not name or any(c.isspace() for c in name):
            raise ValueError(f"node name {name!r} must be non-empty without spaces")
        self._parts.setdefault(name, []).append((mesh, rgba))

    def add_box(
        self,
        name: str,
        lo: Sequence[float],
        hi: Sequence[float],
        *,
        rgba: RGBA = WALL_RGBA,
        open_bottom: bool = False,
    ) -> None:
        self.add(name, box(lo, hi, open_bottom=open_bottom), rgba=rgba)

    def floor(
        self,
        name: str,
        *,
        x_m: tuple[float, float],
        y_m: tuple[float, float],
        thickness_m: float = 0.1,
    ) -> None:
        """A floor slab whose top is at z = 0."""
        self.add_box(name, (x_m[0], y_m[0], -thickness_m), (x_m[1], y_m[1], 0.0), rgba=FLOOR_RGBA)

    def ceiling(
        self,
        name: str,
        *,
        x_m: tuple[float, float],
        y_m: tuple[float, float],
        height_m: float,
        thickness_m: float = 0.1,
    ) -> None:
        """A ceiling slab whose underside is at ``height_m``."""
        self.add_box(
            name,
            (x_m[0], y_m[0], height_m),
            (x_m[1], y_m[1], height_m + thickness_m),
            rgba=CEILING_RGBA,
        )

    def wall(
        self,
        name: str,
        *,
        along: Axis,
        at_m: float,
        span_m: tuple[float, float],
        height_m: float = 3.0,
        thickness_m: float = 0.2,
        openings: Iterable[Opening] = (),
        rgba: RGBA = WALL_RGBA,
    ) -> None:
        """An axis-aligned wall running ``along`` x or y, centred on the line ``at_m``.

        Openings are measured from ``span_m[0]``. The solid parts go to node ``name``; each
        opening's lintel to ``{name}_lintel{k}`` and a window's sill to ``{name}_sill{k}``.
        """
        s0, s1 = span_m
        t0, t1 = at_m - thickness_m / 2.0, at_m + thickness_m / 2.0

        def piece(a: float, b: float, z0: float, z1: float) -> trimesh.Trimesh:
            if along == "x":
                return box((a, t0, z0), (b, t1, z1))
            return box((t0, a, z0), (t1, b, z1))

        cursor = s0
        for k, op in enumerate(sorted(openings, key=lambda o: o.start_m)):
            a, b = s0 + op.start_m, s0 + op.end_m
            if a < cursor - 1e-9 or b > s1 + 1e-9:
                raise ValueError(f"wall {name}: opening {op} overlaps or leaves the wall")
            if a > cursor + 1e-9:
                self.add(name, piece(cursor, a, 0.0, height_m), rgba=rgba)
            if op.top_m < height_m - 1e-9:
                self.add(f"{name}_lintel{k}", piece(a, b, op.top_m, height_m), rgba=rgba)
            if op.bottom_m > 1e-9:
                self.add(f"{name}_sill{k}", piece(a, b, 0.0, op.bottom_m), rgba=rgba)
            cursor = b
        if s1 > cursor + 1e-9:
            self.add(name, piece(cursor, s1, 0.0, height_m), rgba=rgba)

    def panel(
        self,
        name: str,
        *,
        center_m: Sequence[float],
        width_m: float,
        height_m: float,
        normal: Axis,
        thickness_m: float = 0.05,
        rgba: RGBA = SIGN_RGBA,
    ) -> None:
        """A thin vertical board (signboard, shop front, door leaf) facing along ``normal``.

        ``center_m`` is its centre (x, y, z); ``width_m`` runs across the normal.
        """
        cx, cy, cz = (float(v) for v in center_m)
        hw, hh, ht = width_m / 2.0, height_m / 2.0, thickness_m / 2.0
        if normal == "y":
            lo, hi = (cx - hw, cy - ht, cz - hh), (cx + hw, cy + ht, cz + hh)
        else:
            lo, hi = (cx - ht, cy - hw, cz - hh), (cx + ht, cy + hw, cz + hh)
        self.add_box(name, lo, hi, rgba=rgba)

    def face_count(self) -> int:
        return sum(len(m.faces) for parts in self._parts.values() for m, _ in parts)

    def scene(self) -> trimesh.Scene:
        """The glTF scene: one node per part name, geometry converted to y-up."""
        scene = trimesh.Scene()
        for name, parts in self._parts.items():
            meshes = []
            for mesh, rgba in parts:
                m = mesh.copy()
                m.visual = trimesh.visual.ColorVisuals(
                    mesh=m, face_colors=np.tile(np.asarray(rgba, dtype=np.uint8), (len(m.faces), 1))
                )
                meshes.append(m)
            merged = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
            merged.apply_transform(Z_UP_TO_Y_UP)
            scene.add_geometry(merged, node_name=name, geom_name=name)
        return scene

    def write_glb(self, path: Path) -> None:
        """Write the scene as a y-up glTF binary (deterministic bytes)."""
        data = self.scene().export(file_type="glb")
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        log.info("wrote %s: %d nodes, %d faces", path, len(self._parts), self.face_count())


# ---------------------------------------------------------------------------------------------
# scenario.toml writer (tomllib only reads; the generators write a small, fixed schema)


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError("TOML values must be finite")
        return repr(round(v, 6))
    if isinstance(v, str):
        escaped = v.replace("\\", "\\\\").replace('"', '\\"')
        return f'"{escaped}"'
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml_table(header: str, table: dict[str, object], out: list[str]) -> None:
    """Scalars and inline lists first, then sub-tables and arrays of tables."""
    scalars = {k: v for k, v in table.items() if not _is_table(v) and not _is_table_list(v)}
    if header:
        out.append("")
        out.append(header)
    for k, v in scalars.items():
        out.append(f"{k} = {_toml_value(v)}")
    for k, v in table.items():
        name = f"{_strip(header)}.{k}" if header else k
        if _is_table(v):
            assert isinstance(v, dict)
            _toml_table(f"[{name}]", v, out)
        elif _is_table_list(v):
            assert isinstance(v, list)
            for item in v:
                _toml_table(f"[[{name}]]", item, out)


def _strip(header: str) -> str:
    return header.strip("[]")


def _is_table(v: object) -> bool:
    return isinstance(v, dict)


def _is_table_list(v: object) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def toml_text(doc: dict[str, object], *, comment: str) -> str:
    """TOML for a nested dict of scalars, lists, tables and arrays of tables."""
    out = [f"# {line}" if line else "#" for line in comment.splitlines()]
    _toml_table("", doc, out)
    return "\n".join(out) + "\n"


VISITOR_PRESETS: list[dict[str, object]] = [
    {"name": "adult", "eye_height_m": 1.6, "speed_mps": 0.8, "acuity": 1.0, "urgency": 0.5},
    {"name": "tall_adult", "eye_height_m": 1.9, "speed_mps": 0.8, "acuity": 1.0, "urgency": 0.5},
    {"name": "child", "eye_height_m": 1.1, "speed_mps": 0.6, "acuity": 1.0, "urgency": 0.5},
    {"name": "wheelchair", "eye_height_m": 1.2, "speed_mps": 0.5, "acuity": 1.0, "urgency": 0.5},
    {"name": "hurry", "eye_height_m": 1.6, "speed_mps": 1.2, "acuity": 1.0, "urgency": 1.0},
]
"""The visitor presets both places ship (``[[visitors]]``)."""
