"""Fixtures of the planner's tests: the synthetic scenes of tests/svp/scenes.py, loaded once per
session, and a private grid cache so no test writes to ~/.cache."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from svp.scenario import Scenario, load_scenario
from tests.svp import scenes


@pytest.fixture(autouse=True, scope="session")
def _private_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    path = tmp_path_factory.mktemp("svp-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("SVP_CACHE_DIR", str(path))
        yield path


@pytest.fixture(scope="session")
def door_scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    """scenes.door_scene, loaded."""
    return load_scenario(scenes.door_scene(tmp_path_factory.mktemp("door")))


@pytest.fixture(scope="session")
def hole_scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    """scenes.hole_scene, loaded."""
    return load_scenario(scenes.hole_scene(tmp_path_factory.mktemp("hole")))


@pytest.fixture(scope="session")
def closed_room_scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    """scenes.closed_room_scene, loaded."""
    return load_scenario(scenes.closed_room_scene(tmp_path_factory.mktemp("closed_room")))


@pytest.fixture(scope="session")
def window_scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    """scenes.window_scene, loaded."""
    return load_scenario(scenes.window_scene(tmp_path_factory.mktemp("window")))


@pytest.fixture(scope="session")
def wall_sign_scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    """scenes.wall_hides_sign_scene, loaded."""
    return load_scenario(scenes.wall_hides_sign_scene(tmp_path_factory.mktemp("wall_sign")))


@pytest.fixture(scope="session")
def two_landmarks_scenario(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    """scenes.two_landmarks_scene, loaded."""
    return load_scenario(scenes.two_landmarks_scene(tmp_path_factory.mktemp("two_landmarks")))
