"""PointAt: the arm points at the landmark's centre and the behaviour waits for the hold."""

from __future__ import annotations

import numpy as np
from py_trees.common import Status

from behaviours.gestures import PointAt
from behaviours.port import Outbound
from tests.behaviours.support import Desk, FakePeers, Harness


def test_points_at_the_landmark_centre_and_waits_for_the_hold(
    harness: Harness, peers: FakePeers, desk: Desk
) -> None:
    harness.set("landmark", "office_sign")
    point = PointAt("Point", hold_s=2.5)
    assert harness.run(point) == Status.SUCCESS
    (gesture,) = peers.gestures
    assert gesture.landmark == "office_sign" and gesture.hold_s == 2.5
    centre = desk.scenario.landmark("office_sign").center
    np.testing.assert_allclose((gesture.x, gesture.y, gesture.z), centre, atol=1e-6)


def test_unknown_landmark_fails_without_moving_the_arm(harness: Harness, peers: FakePeers) -> None:
    harness.set("landmark", "no_such_sign")
    assert harness.run(PointAt("Point")) == Status.FAILURE
    assert "unknown landmark 'no_such_sign'" in harness.get("failure")
    assert peers.gestures == []


def test_a_gesture_that_never_ends_fails_after_hold_and_margin(
    harness: Harness, peers: FakePeers
) -> None:
    peers.gesture_mode = "hang"
    harness.set("landmark", "hall_sign")
    point = PointAt("Point", hold_s=1.0)
    bounded = harness.within(point, 2.0, "the pointing gesture did not finish within 2 s")
    assert harness.run(bounded) == Status.FAILURE
    assert "did not finish within 2 s" in harness.get("failure")
    # the arm is dropped, not left pointing: the gesture peer got a cancel for that gesture
    (gesture,) = peers.gestures
    cancels = harness.port.sent(Outbound.GESTURE_CANCEL)
    assert [c.gesture_id for c in cancels] == [gesture.gesture_id]  # type: ignore[attr-defined]
