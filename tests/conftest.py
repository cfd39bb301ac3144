"""Fixtures shared by the behaviour and tree tests: the desk scene, a harness on an in-memory port
and its scripted peers (the helpers live in ``tests/behaviours/support.py``)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tests.behaviours.support import Desk, FakePeers, Harness, shared_desk


@pytest.fixture(scope="session")
def desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    return shared_desk(tmp_path_factory)


@pytest.fixture
def harness(desk: Desk) -> Iterator[Harness]:
    h = Harness(desk=desk, time_scale=20.0)
    try:
        yield h
    finally:
        h.close()


@pytest.fixture
def peers(harness: Harness) -> Iterator[FakePeers]:
    p = FakePeers(port=harness.port).start()
    harness.peers = p
    try:
        yield p
    finally:
        p.stop()


#: xdist groups sent to a worker before anything else: the chaos soak (two minutes of its own
#: processes) and long set-ups (the terminal's grids,
#: built at the lowest CPU priority; the clinic's) then overlaps the rest of the suite instead
#: of following it.
FIRST_GROUPS = ("chaos", "terminal", "clinic")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    def first(item: pytest.Item) -> bool:
        mark = item.get_closest_marker("xdist_group")
        return mark is not None and bool(mark.args) and mark.args[0] in FIRST_GROUPS

    items.sort(key=lambda item: not first(item))  # stable: otherwise collection order
