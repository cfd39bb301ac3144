"""What a recording holds, on which channel and with which schema (docs/interfaces.md,
"Recording"): pure names and models, shared by the writer (recorder.py) and the reader (replay.py).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field

from guide_msgs.keys import Keys
from guide_msgs.messages import (
    GestureCancel,
    GestureState,
    GuidanceRequest,
    HumanState,
    Message,
    NavCancel,
    NavGoal,
    NavState,
    PointGesture,
    TaskPlan,
    TaskResult,
    TaskStatus,
    Utterance,
    VisitorAnswer,
)

#: key suffix after ``guide/{r}/`` -> the model of its payloads
MODELS: dict[str, type[Message]] = {
    "dialogue/request": GuidanceRequest,
    "dialogue/say": Utterance,
    "dialogue/answer": VisitorAnswer,
    "task/status": TaskStatus,
    "task/result": TaskResult,
    "task/plan": TaskPlan,
    "nav/goal": NavGoal,
    "nav/cancel": NavCancel,
    "nav/state": NavState,
    "gesture/point": PointGesture,
    "gesture/cancel": GestureCancel,
    "gesture/state": GestureState,
}
HUMAN_PREFIX = "perception/human/"

#: schema names of the Foxglove channels (foxglove-sdk's typed channels, protobuf)
POSE_SCHEMA = "foxglove.PoseInFrame"
SCENE_SCHEMA = "foxglove.SceneUpdate"
#: the frame poses and the scene are in: the scenario frame (z up, metres)
FRAME_ID = "map"
#: longest piece of a malformed payload kept (characters)
MALFORMED_PAYLOAD_CHARS = 1000


def model_for(suffix: str) -> type[Message] | None:
    """The model of a key suffix; None for keys this project does not define (recorded as
    schemaless JSON)."""
    if suffix.startswith(HUMAN_PREFIX) and len(suffix) > len(HUMAN_PREFIX):
        return HumanState
    return MODELS.get(suffix)


class MalformedSample(BaseModel):
    """A payload that was no valid message of its key, kept for the engineer who replays."""

    model_config = ConfigDict(frozen=True)

    key: str
    error: str
    payload: str = Field(description="the payload's start, decoded as UTF-8 with replacement")


def schema_name(model: type[BaseModel]) -> str:
    return f"guide_msgs.{model.__name__}"


def json_schema_bytes(model: type[BaseModel]) -> bytes:
    """The model's JSON Schema, as the channel's schema data."""
    return json.dumps(model.model_json_schema()).encode()


@dataclass(frozen=True)
class Topics:
    """Channel names of one robot's recordings.

    Every Zenoh message is recorded on a channel named after its key, as the JSON it came in, with
    its pydantic model's JSON Schema (schema name ``guide_msgs.<Model>``). Beside them, Foxglove's
    well-known schemas, protobuf-encoded as foxglove-sdk writes them: the robot's and the task's
    visitor's poses (``foxglove.PoseInFrame`` on ``pose/robot`` and ``pose/visitor``) and the
    building (``foxglove.SceneUpdate`` on ``scene/building``). A payload that fails its model is
    kept on ``recording/malformed`` (what went wrong may be exactly that payload).
    """

    keys: Keys

    @property
    def robot_pose(self) -> str:
        return f"{self.keys.prefix}/pose/robot"

    @property
    def visitor_pose(self) -> str:
        return f"{self.keys.prefix}/pose/visitor"

    @property
    def scene(self) -> str:
        return f"{self.keys.prefix}/scene/building"

    @property
    def malformed(self) -> str:
        return f"{self.keys.prefix}/recording/malformed"

    def suffix(self, topic: str) -> str:
        """``topic`` after ``guide/{r}/`` (the topic itself when it is not under it)."""
        prefix = self.keys.prefix + "/"
        return topic[len(prefix) :] if topic.startswith(prefix) else topic


def suffix_of(topic: str) -> str:
    """A recorded topic after its ``guide/{robot}/`` prefix, whatever the robot."""
    parts = topic.split("/", 2)
    return parts[2] if len(parts) == 3 and parts[0] == "guide" else topic
