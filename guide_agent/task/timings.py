"""Tick timings kept for benchmarks in memory that is taken once: a ring of floats."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np


class TimingRing:
    """The last ``capacity`` values appended (seconds), oldest first when read.

    A ``deque`` of floats grows by a Python object per tick until it is full, over an hour at
    the agent's tick rate, which reads as a leak in a soak; this array is allocated and written
    once, at start, so the process's memory does not change as it fills."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self._values = np.full(capacity, np.nan)  # written now: its pages are resident at start
        self._next = 0
        self._count = 0

    def append(self, value: float) -> None:
        self._values[self._next] = value
        self._next = (self._next + 1) % len(self._values)
        self._count = min(self._count + 1, len(self._values))

    def clear(self) -> None:
        self._next = 0
        self._count = 0

    def __len__(self) -> int:
        return self._count

    def __iter__(self) -> Iterator[float]:
        start = (self._next - self._count) % len(self._values)
        idx = (start + np.arange(self._count)) % len(self._values)
        return iter(self._values[idx].tolist())
