"""Fixtures of the behaviour tests (the helpers live in ``support.py``)."""

from __future__ import annotations

import uuid
from collections.abc import Iterator

import pytest

from guide_msgs.keys import Keys
from tests.behaviours.support import Desk, FakePeers, Harness, Net, shared_desk


@pytest.fixture
def net() -> Iterator[Net]:
    n = Net()
    try:
        yield n
    finally:
        n.close()


@pytest.fixture
def keys() -> Keys:
    return Keys(f"bt{uuid.uuid4().hex[:6]}")


@pytest.fixture(scope="session")
def desk(tmp_path_factory: pytest.TempPathFactory) -> Desk:
    return shared_desk(tmp_path_factory)


@pytest.fixture
def harness(net: Net, keys: Keys, desk: Desk) -> Iterator[Harness]:
    h = Harness(session=net.peer(), keys=keys, desk=desk, time_scale=20.0)
    try:
        yield h
    finally:
        h.close()


@pytest.fixture
def peers(net: Net, keys: Keys, harness: Harness) -> Iterator[FakePeers]:
    p = FakePeers(session=net.peer(), keys=keys).start()
    try:
        assert harness.wait_connected(), "the fake peers never connected"
        yield p
    finally:
        p.stop()
