"""The tick-timing ring: what a deque(maxlen=N) would hold, read against one."""

from __future__ import annotations

from collections import deque

import pytest

from guide_agent.task.timings import TimingRing


@pytest.mark.parametrize("n", [0, 1, 4, 5, 6, 13])
def test_the_ring_holds_the_last_values_in_order_as_a_bounded_deque_would(n: int) -> None:
    ring, oracle = TimingRing(5), deque[float](maxlen=5)
    for i in range(n):
        ring.append(i * 0.5)
        oracle.append(i * 0.5)
    assert list(ring) == list(oracle) and len(ring) == len(oracle)
    ring.clear()
    assert list(ring) == [] and len(ring) == 0
    ring.append(7.0)
    assert list(ring) == [7.0]


def test_a_ring_needs_room_for_one_value() -> None:
    with pytest.raises(ValueError, match="capacity"):
        TimingRing(0)
