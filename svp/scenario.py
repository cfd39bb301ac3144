"""Scenario folders (docs/interfaces.md): a ``scenario.toml`` beside a mesh with named nodes,
loaded and checked once here, so everything downstream works in one frame with named landmarks.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import logging
import tomllib
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Literal

import numpy as np
import trimesh
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from svp.errors import ScenarioError, condense
from svp.models import LandmarkRequest, Point2

log = logging.getLogger(__name__)

#: Folder of the scenarios shipped with the project (``scenarios/`` at the repository root).
BUILTIN_SCENARIOS_DIR = Path(__file__).resolve().parent.parent / "scenarios"

#: glTF is y-up: (x, y, z) in the file is (x, -z, y) in the scenario frame.
Y_UP_TO_Z_UP = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


class _Spec(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class GridSpec(_Spec):
    resolution_m: float = Field(0.4, gt=0.05, le=5.0)
    eye_heights_m: list[float] = Field(default_factory=lambda: [1.1, 1.5, 1.9], min_length=1)

    @model_validator(mode="after")
    def _sorted_heights(self) -> GridSpec:
        if sorted(set(self.eye_heights_m)) != self.eye_heights_m:
            raise ValueError("grid.eye_heights_m must be strictly increasing")
        return self


class GuideSpec(_Spec):
    base: tuple[float, float] = (0.0, 0.0)


class LandmarkSpec(_Spec):
    name: str = Field(min_length=1)
    title: str | None = Field(None, min_length=1)  # what people call it (default: none)
    nodes: list[str] = Field(min_length=1)


class RouteSpec(_Spec):
    """One way to give directions to a destination, based on one landmark. Duration, step
    count and text are optional: when absent, they are computed from the building."""

    landmark: str
    route_duration_s: float | None = Field(None, ge=0.0)
    route_complexity: int | None = Field(None, ge=0)
    text: str = ""
    name: str | None = None
    exit: tuple[float, float] | None = None  # where this route leaves the map, if not `position`


class DestinationSpec(_Spec):
    name: str = Field(min_length=1)
    title: str | None = None  # what people call it (default: name)
    aliases: list[str] = Field(default_factory=list)  # other words a visitor may use
    position: tuple[float, float]
    routes: list[RouteSpec] = Field(min_length=1)

    @property
    def spoken(self) -> str:
        """What the robot calls the place."""
        return self.title or self.name.replace("_", " ")


class VisitorPreset(_Spec):
    """A named visitor model (e.g. ``child``), fields as in :class:`svp.models.VisitorModel`."""

    name: str
    eye_height_m: float | None = None
    speed_mps: float | None = None
    acuity: float | None = None
    urgency: float | None = None


class ScenarioSpec(_Spec):
    name: str
    mesh: str
    up: Literal["y", "z"] = "y"
    floor_z: float = 0.0
    description: str = ""
    grid: GridSpec = GridSpec()
    guide: GuideSpec = GuideSpec()
    landmarks: list[LandmarkSpec] = Field(min_length=1)
    destinations: list[DestinationSpec] = Field(default_factory=list)
    visitors: list[VisitorPreset] = Field(default_factory=list)


@dataclass(frozen=True)
class Landmark:
    name: str
    index: int
    mesh: trimesh.Trimesh  # scenario frame

    @property
    def center(self) -> np.ndarray:
        """Centre of the landmark's bounding box (the pointing target, paper Fig. 2)."""
        return np.asarray(self.mesh.bounds.mean(axis=0), dtype=float)


@dataclass(frozen=True)
class FaceLandmarks:
    """The landmarks holding each face of a merged mesh; a face may belong to several.

    Faces are sorted into groups, one per distinct set of landmarks (a group landmark and its
    members share the members' faces): ``face_group[f]`` is the group of face f (-1: a face of
    no landmark, i.e. an occluder) and ``groups[g, l]`` says whether group g belongs to l.
    A ray whose first hit is face f counts for every landmark of its group.
    """

    face_group: np.ndarray  # int32[F]
    groups: np.ndarray  # bool[G, L]

    @property
    def n_landmarks(self) -> int:
        return int(self.groups.shape[1])

    def group_lut(self) -> np.ndarray:
        """bool[G + 1, L]: ``groups`` with a last all-False row, so ``lut[face_group]`` works
        for occluder faces (-1) too."""
        return np.concatenate([self.groups, np.zeros((1, self.n_landmarks), dtype=bool)])

    def face_mask(self, landmark: int) -> np.ndarray:
        """bool[F]: the faces of one landmark."""
        return np.asarray(self.group_lut()[self.face_group, landmark])

    @classmethod
    def single(cls, face_landmark: np.ndarray, n_landmarks: int) -> FaceLandmarks:
        """From one owner per face (landmark index or -1): each landmark its own group."""
        owner = np.asarray(face_landmark, dtype=np.int32)
        return cls(face_group=owner, groups=np.eye(n_landmarks, dtype=bool))


@dataclass
class Scenario:
    """A loaded scenario: spec, geometry in the scenario frame, and landmark ownership of faces."""

    spec: ScenarioSpec
    root: Path
    mesh_path: Path
    node_meshes: dict[str, trimesh.Trimesh]
    landmarks: list[Landmark]
    _by_name: dict[str, Landmark] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self._by_name = {lm.name: lm for lm in self.landmarks}

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def floor_z(self) -> float:
        return self.spec.floor_z

    @property
    def base(self) -> Point2:
        return Point2(x=self.spec.guide.base[0], y=self.spec.guide.base[1])

    def landmark(self, name: str) -> Landmark:
        try:
            return self._by_name[name]
        except KeyError:
            raise ScenarioError(
                f"unknown landmark {name!r} in scenario {self.name!r} "
                f"(known: {', '.join(sorted(self._by_name))})"
            ) from None

    def destination(self, name: str) -> DestinationSpec:
        for dest in self.spec.destinations:
            if dest.name == name:
                return dest
        known = ", ".join(d.name for d in self.spec.destinations)
        raise ScenarioError(
            f"unknown destination {name!r} in scenario {self.name!r} (known: {known})"
        )

    def landmark_requests(self, destination: str) -> list[LandmarkRequest]:
        """The destination's routes, as the ``landmarks`` of a PlanRequest."""
        dest = self.destination(destination)
        return [
            LandmarkRequest(
                name=route.landmark,
                route_duration_s=route.route_duration_s,
                route_complexity=route.route_complexity,
                route=route.name,
                destination=None
                if route.exit is None
                else Point2(x=route.exit[0], y=route.exit[1]),
            )
            for route in dest.routes
        ]

    def landmark_title(self, name: str) -> str | None:
        """What people call a landmark (its ``title``), None when it has none or is unknown."""
        for ls in self.spec.landmarks:
            if ls.name == name:
                return ls.title
        return None

    def route_text(self, destination: str, landmark: str, route: str | None = None) -> str:
        for r in self.destination(destination).routes:
            if r.landmark == landmark and (route is None or r.name == route):
                return r.text
        raise ScenarioError(f"destination {destination!r} has no route based on {landmark!r}")

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        """Every node merged into one mesh (the occluders, landmarks included)."""
        return _merge(list(self.node_meshes.values()))

    @cached_property
    def face_landmarks(self) -> FaceLandmarks:
        """Which landmarks hold each face of :attr:`mesh` (docs/interfaces.md: a face belongs to
        every landmark that names its node, so a group and its members all count a hit)."""
        holders: dict[str, list[int]] = {}
        for lm in self.landmarks:
            for node in self._landmark_nodes[lm.name]:
                holders.setdefault(node, []).append(lm.index)
        group_of: dict[tuple[int, ...], int] = {}
        parts = []
        for node, m in self.node_meshes.items():
            key = tuple(sorted(holders.get(node, ())))
            g = -1 if not key else group_of.setdefault(key, len(group_of))
            parts.append(np.full(len(m.faces), g, dtype=np.int32))
        groups = np.zeros((len(group_of), len(self.landmarks)), dtype=bool)
        for key, g in group_of.items():
            groups[g, list(key)] = True
        return FaceLandmarks(face_group=np.concatenate(parts), groups=groups)

    @cached_property
    def _landmark_nodes(self) -> dict[str, list[str]]:
        spec_by_name = {ls.name: ls for ls in self.spec.landmarks}
        return {
            lm.name: _match_nodes(spec_by_name[lm.name], list(self.node_meshes))
            for lm in self.landmarks
        }

    @cached_property
    def content_hash(self) -> str:
        """Hash of what the grids are made of: the mesh file, its frame and the landmarks.

        Destinations, routes, texts and presets are left out on purpose: editing a route text
        must not throw away minutes of visibility precompute. The grid parameters (resolution,
        eye heights, ...) are part of the cache key beside this hash.
        """
        h = hashlib.sha256()
        h.update(self.mesh_path.read_bytes())
        geometry = {
            "up": self.spec.up,
            "floor_z": self.spec.floor_z,
            # a title is words, not geometry: titling a landmark keeps its grids
            "landmarks": [ls.model_dump(exclude={"title"}) for ls in self.spec.landmarks],
        }
        h.update(json.dumps(geometry, sort_keys=True).encode())
        return h.hexdigest()

    @property
    def bounds_xy(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the whole mesh in the scenario frame."""
        b = self.mesh.bounds
        return (float(b[0, 0]), float(b[0, 1]), float(b[1, 0]), float(b[1, 1]))


def resolve_scenario_dir(name_or_path: str | Path) -> Path:
    """A built-in scenario name (``mall``) or a path to a scenario folder."""
    p = Path(name_or_path)
    if p.is_dir():
        return p
    if p.is_file() and p.name == "scenario.toml":
        return p.parent
    builtin = BUILTIN_SCENARIOS_DIR / str(name_or_path)
    if builtin.is_dir() and (builtin / "scenario.toml").is_file():
        return builtin
    known = sorted(
        d.name for d in BUILTIN_SCENARIOS_DIR.glob("*/") if (d / "scenario.toml").is_file()
    )
    raise ScenarioError(
        f"unknown scenario {str(name_or_path)!r}: not a folder, nor a built-in one "
        f"(built-in: {', '.join(known) or 'none'})"
    )


def _merge(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    merged = trimesh.util.concatenate(meshes)
    assert isinstance(merged, trimesh.Trimesh)  # concatenating Trimesh gives a Trimesh
    return merged


def _match_nodes(spec: LandmarkSpec, node_names: list[str]) -> list[str]:
    matched: list[str] = []
    for pattern in spec.nodes:
        hits = [n for n in node_names if n == pattern or fnmatch.fnmatchcase(n, pattern)]
        if not hits:
            raise ScenarioError(
                f"landmark {spec.name!r}: node pattern {pattern!r} matches no mesh node"
            )
        matched.extend(h for h in hits if h not in matched)
    return matched


def _load_node_meshes(mesh_path: Path, up: str) -> dict[str, trimesh.Trimesh]:
    try:
        if mesh_path.suffix.lower() == ".obj":
            scene = trimesh.load_scene(mesh_path, split_objects=True)
        else:
            scene = trimesh.load_scene(mesh_path)
    except Exception as exc:  # trimesh raises many types on a bad file
        raise ScenarioError(f"cannot read mesh {mesh_path}: {exc}") from exc
    to_frame = Y_UP_TO_Z_UP if up == "y" else np.eye(4)
    meshes: dict[str, trimesh.Trimesh] = {}
    for node in scene.graph.nodes_geometry:
        transform, geom_name = scene.graph[node]
        geom = scene.geometry.get(geom_name)
        if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
            continue
        m = geom.copy()
        m.apply_transform(to_frame @ transform)
        meshes[str(node)] = m
    if not meshes:
        raise ScenarioError(f"mesh {mesh_path} has no named nodes with triangles")
    return meshes


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load and check a scenario; every problem is a :class:`ScenarioError` naming its culprit.

    The mesh is converted to the scenario frame (z up) once here; everything downstream works in
    that frame. Landmarks are sets of mesh nodes chosen by exact name or fnmatch pattern.
    """
    root = resolve_scenario_dir(name_or_path)
    toml_path = root / "scenario.toml"
    if not toml_path.is_file():
        raise ScenarioError(f"{root}: no scenario.toml")
    try:
        raw = tomllib.loads(toml_path.read_text())
        spec = ScenarioSpec.model_validate(raw)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{toml_path}: {exc}") from exc
    except ValidationError as exc:
        raise ScenarioError(f"{toml_path}: {condense(exc, where='scenario')}") from exc
    mesh_path = root / spec.mesh
    if not mesh_path.is_file():
        raise ScenarioError(f"{toml_path}: mesh file {spec.mesh!r} not found")
    node_meshes = _load_node_meshes(mesh_path, spec.up)

    names = [ls.name for ls in spec.landmarks]
    if len(set(names)) != len(names):
        raise ScenarioError(f"{toml_path}: two landmarks share a name")
    landmarks = []
    for i, ls in enumerate(spec.landmarks):
        nodes = _match_nodes(ls, list(node_meshes))
        mesh = _merge([node_meshes[n] for n in nodes])
        landmarks.append(Landmark(name=ls.name, index=i, mesh=mesh))
    known = set(names)
    for dest in spec.destinations:
        for route in dest.routes:
            if route.landmark not in known:
                raise ScenarioError(
                    f"{toml_path}: destination {dest.name!r}: route names unknown landmark "
                    f"{route.landmark!r}"
                )
    scenario = Scenario(
        spec=spec, root=root, mesh_path=mesh_path, node_meshes=node_meshes, landmarks=landmarks
    )
    log.info(
        "loaded scenario %s: %d nodes, %d faces, %d landmarks, %d destinations",
        spec.name,
        len(node_meshes),
        sum(len(m.faces) for m in node_meshes.values()),
        len(landmarks),
        len(spec.destinations),
    )
    return scenario
