"""The agent's intake: requests accepted while the robot is busy wait here, in arrival order."""

from __future__ import annotations

from collections import deque

from guide_msgs.messages import GuidanceRequest


class RequestQueue:
    """Requests accepted while the robot is busy, served in arrival order.

    Policy (docs/interfaces.md): at most ``capacity`` requests wait beside the one in
    service; one more is rejected as ``busy`` by the agent at once. Nothing is ever dropped
    silently: every request either waits here or gets its TaskResult.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self._items: deque[GuidanceRequest] = deque()

    def __len__(self) -> int:
        return len(self._items)

    def full(self) -> bool:
        return len(self._items) >= self.capacity

    def push(self, request: GuidanceRequest) -> None:
        """Add a request; the caller applies the capacity policy (an idle robot's next request
        passes through the queue too)."""
        self._items.append(request)

    def pop(self) -> GuidanceRequest | None:
        return self._items.popleft() if self._items else None

    def drain(self) -> list[GuidanceRequest]:
        items = list(self._items)
        self._items.clear()
        return items
