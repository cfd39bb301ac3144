"""Pointing at a landmark and holding the gesture (``gesture/point`` out, ``gesture/state`` in).

Defaults from the authors' supervisor (docs/sources.md): the pointing is held 2.5 s.
"""

from __future__ import annotations

import logging
import uuid
from collections.abc import Mapping

from py_trees.common import Status

from behaviours.base import FAILS, TaskBehaviour
from behaviours.port import Outbound
from guide_msgs.messages import GestureCancel, GestureState, PointGesture
from svp.errors import ScenarioError

log = logging.getLogger(__name__)

#: How long the arm holds the pointing (world seconds; the gesture peer scales it itself).
POINT_HOLD_S = 2.5
#: Slack on top of the hold before the gesture counts as lost (world seconds; the Timeout
#: around a PointAt is ``hold_s + GESTURE_MARGIN_S``).
GESTURE_MARGIN_S = 5.0


class PointAt(TaskBehaviour):
    """Point at the blackboard's ``landmark`` (or ``key``: e.g. a second landmark along the
    way), at its bounding-box centre (paper Fig. 2), and wait until the gesture peer reports
    ``succeeded`` (after ``hold_s``). Fails on ``aborted``; pre-empted (or stopped by the
    Timeout around it, ``hold_s + GESTURE_MARGIN_S``), it publishes a GestureCancel."""

    READS = ("gestures",)
    WRITES = FAILS

    def __init__(
        self,
        name: str,
        *,
        hold_s: float = POINT_HOLD_S,
        key: str = "landmark",
    ) -> None:
        super().__init__(name, reads=(key,))
        self.key = key
        self.hold_s = hold_s
        self.gesture_id: str | None = None
        self._error: str | None = None

    def initialise(self) -> None:
        self.gesture_id, self._error = None, None
        name: str | None = self.get(self.key)
        if name is None:
            self._error = "no landmark to point at"
            return
        try:
            center = self.ctx.scenario.landmark(name).center
        except ScenarioError as exc:
            self._error = str(exc)
            return
        self.gesture_id = f"point-{uuid.uuid4().hex[:12]}"
        gesture = PointGesture(
            gesture_id=self.gesture_id,
            landmark=name,
            x=float(center[0]),
            y=float(center[1]),
            z=float(center[2]),
            hold_s=self.hold_s,
        )
        self.ctx.port.publish(Outbound.GESTURE_POINT, gesture)
        self.feedback_message = f"pointing at {name}"

    def update(self) -> Status:
        if self._error is not None:
            return self.fail(self._error)
        assert self.gesture_id is not None
        gestures: Mapping[str, GestureState] = self.get("gestures") or {}
        state = gestures.get(self.gesture_id)
        if state is not None and state.status == "succeeded":
            self.feedback_message = "pointing held"
            return Status.SUCCESS
        if state is not None and state.status == "aborted":
            return self.fail(f"pointing aborted: {state.detail or 'no detail'}")
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.was_running(new_status) and self.gesture_id is not None:
            # pre-empted (a peer died, the agent stops): drop the arm now, not after hold_s
            self.ctx.port.publish(
                Outbound.GESTURE_CANCEL, GestureCancel(gesture_id=self.gesture_id)
            )
            log.info("pointing %s pre-empted: gesture canceled", self.gesture_id)
        self.gesture_id = None
