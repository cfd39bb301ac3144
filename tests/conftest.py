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
#: processes) and long set-ups (the terminal's grids, built at the lowest CPU priority; the
#: clinic's), so they overlap the rest of the suite instead of following it. The stop test is
#: not among them: started with them it made the browser tests' start a heavy time (the kiosk
#: route test was rerun once, the one run it was tried).
FIRST_GROUPS = ("chaos", "terminal", "clinic")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    def rank(item: pytest.Item) -> int:
        mark = item.get_closest_marker("xdist_group")
        group = mark.args[0] if mark is not None and mark.args else None
        return FIRST_GROUPS.index(group) if group in FIRST_GROUPS else len(FIRST_GROUPS)

    items.sort(key=rank)  # stable: otherwise collection order
