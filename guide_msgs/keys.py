"""Zenoh key expressions, all under the robot's own prefix ``guide/{robot}/``."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Keys:
    """Key expressions of one robot. Build with ``Keys("guide")``."""

    robot: str = "guide"

    def __post_init__(self) -> None:
        if not self.robot or any(c in self.robot for c in "/*$?#"):
            raise ValueError(f"invalid robot id {self.robot!r}: must be one key chunk")

    @property
    def prefix(self) -> str:
        return f"guide/{self.robot}"

    # docs/interfaces.md
    @property
    def dialogue_request(self) -> str:
        return f"{self.prefix}/dialogue/request"

    @property
    def dialogue_say(self) -> str:
        return f"{self.prefix}/dialogue/say"

    @property
    def dialogue_answer(self) -> str:
        return f"{self.prefix}/dialogue/answer"

    def human(self, visitor_id: str) -> str:
        return f"{self.prefix}/perception/human/{visitor_id}"

    @property
    def humans(self) -> str:
        return f"{self.prefix}/perception/human/*"

    @property
    def task_status(self) -> str:
        return f"{self.prefix}/task/status"

    @property
    def task_result(self) -> str:
        return f"{self.prefix}/task/result"

    @property
    def task_plan(self) -> str:
        return f"{self.prefix}/task/plan"

    @property
    def task_tree(self) -> str:
        return f"{self.prefix}/task/tree"

    @property
    def svp_plan(self) -> str:
        return f"{self.prefix}/svp/plan"

    def alive(self, component: str) -> str:
        return f"{self.prefix}/alive/{component}"

    @property
    def alive_any(self) -> str:
        return f"{self.prefix}/alive/*"

    # this project's additions
    @property
    def nav_goal(self) -> str:
        return f"{self.prefix}/nav/goal"

    @property
    def nav_cancel(self) -> str:
        return f"{self.prefix}/nav/cancel"

    @property
    def nav_state(self) -> str:
        return f"{self.prefix}/nav/state"

    @property
    def gesture_point(self) -> str:
        return f"{self.prefix}/gesture/point"

    @property
    def gesture_cancel(self) -> str:
        return f"{self.prefix}/gesture/cancel"

    @property
    def gesture_state(self) -> str:
        return f"{self.prefix}/gesture/state"


#: Component names of the liveliness tokens ``guide/{r}/alive/{component}``.
AGENT, SIM, DIALOGUE = "agent", "sim", "dialogue"
#: The visitor kiosk's own token (it also holds ``DIALOGUE``: it plays the dialogue's part).
KIOSK = "kiosk"
