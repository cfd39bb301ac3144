"""The building and the poses as Foxglove's well-known messages (foxglove-sdk), so that
Foxglove's 3D panel shows the task where it happened.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from foxglove.messages import (
    Color,
    KeyValuePair,
    Point3,
    Pose,
    PoseInFrame,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    TextPrimitive,
    Timestamp,
    TriangleListPrimitive,
    Vector3,
)

from guide_agent.recording.channels import FRAME_ID
from svp.scenario import Scenario

_WALL = Color(r=0.62, g=0.64, b=0.68, a=0.55)
_LANDMARK = Color(r=1.0, g=0.55, b=0.1, a=0.95)
_LABEL = Color(r=1.0, g=1.0, b=1.0, a=1.0)
_DESTINATION = Color(r=0.35, g=0.85, b=0.45, a=1.0)
#: labels' size on screen (pixels: scale invariant)
LABEL_FONT_PX = 14.0
#: height of destination and base labels above the floor (metres)
LABEL_HEIGHT_M = 0.3


@dataclass(frozen=True)
class SceneFacts:
    """What the scene holds, for the file's metadata (replay prints it without protobuf)."""

    scenario: str
    triangles: int
    landmarks: int

    def as_metadata(self) -> dict[str, str]:
        return {
            "scenario": self.scenario,
            "triangles": str(self.triangles),
            "landmarks": str(self.landmarks),
        }


def _identity() -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)


def _triangles(vertices: np.ndarray, faces: np.ndarray, color: Color) -> TriangleListPrimitive:
    """One triangle list over the mesh's vertices (indexed: a vertex is written once)."""
    used = np.unique(faces)
    remap = np.full(len(vertices), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    points = [Point3(x=float(x), y=float(y), z=float(z)) for x, y, z in vertices[used]]
    return TriangleListPrimitive(
        pose=Pose(position=Vector3(x=0.0, y=0.0, z=0.0), orientation=_identity()),
        points=points,
        color=color,
        indices=[int(i) for i in remap[faces].ravel()],
    )


def _label(
    entity_id: str, text: str, at: tuple[float, float, float], color: Color, kind: str
) -> SceneEntity:
    return SceneEntity(
        frame_id=FRAME_ID,
        id=entity_id,
        metadata=[KeyValuePair(key="kind", value=kind), KeyValuePair(key="name", value=text)],
        texts=[
            TextPrimitive(
                pose=Pose(position=Vector3(x=at[0], y=at[1], z=at[2]), orientation=_identity()),
                billboard=True,
                font_size=LABEL_FONT_PX,
                scale_invariant=True,
                color=color,
                text=text,
            )
        ],
    )


def building_scene(scenario: Scenario) -> tuple[SceneUpdate, SceneFacts]:
    """The scenario's mesh, landmarks, destinations and base as one SceneUpdate.

    The scene (``foxglove.SceneUpdate``) is one entity ``building`` holding every face of the
    scenario's mesh, in the scenario frame: faces of no landmark grey, faces of a landmark orange
    (two triangle lists, so the triangle count is the mesh's), then one entity per landmark with
    its name over its centre, one per destination with its title at its position, and the base.
    """
    mesh = scenario.mesh
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces, dtype=np.int64)
    of_landmark = np.asarray(scenario.face_landmarks.face_group) >= 0
    primitives = [
        _triangles(vertices, part, color)
        for part, color in ((faces[~of_landmark], _WALL), (faces[of_landmark], _LANDMARK))
        if len(part)
    ]
    entities = [
        SceneEntity(
            frame_id=FRAME_ID,
            id="building",
            metadata=[KeyValuePair(key="scenario", value=scenario.name)],
            triangles=primitives,
        )
    ]
    for lm in scenario.landmarks:
        x, y, z = (float(v) for v in lm.center)
        entities.append(_label(f"landmark/{lm.name}", lm.name, (x, y, z), _LABEL, "landmark"))
    floor = scenario.floor_z + LABEL_HEIGHT_M
    for dest in scenario.spec.destinations:
        at = (float(dest.position[0]), float(dest.position[1]), floor)
        entities.append(
            _label(f"destination/{dest.name}", dest.spoken, at, _DESTINATION, "destination")
        )
    base = scenario.base
    entities.append(_label("base", "base", (base.x, base.y, floor), _DESTINATION, "base"))
    facts = SceneFacts(
        scenario=scenario.name, triangles=len(faces), landmarks=len(scenario.landmarks)
    )
    return SceneUpdate(entities=entities), facts


def pose_in_frame(
    *, x_m: float, y_m: float, z_m: float, yaw_rad: float, stamp_s: float
) -> PoseInFrame:
    """A pose on the floor, facing ``yaw_rad`` (counter-clockwise from +x)."""
    half = 0.5 * yaw_rad
    return PoseInFrame(
        timestamp=Timestamp.from_epoch_secs(stamp_s),
        frame_id=FRAME_ID,
        pose=Pose(
            position=Vector3(x=x_m, y=y_m, z=z_m),
            orientation=Quaternion(x=0.0, y=0.0, z=math.sin(half), w=math.cos(half)),
        ),
    )
