"""Tests on a committed scenario's grids in the ordinary cache: built once, by ``svp
precompute`` at the lowest CPU priority, on the one xdist worker their tests share."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from typing import TypeVar

import pytest

from svp.cache import cache_key, cache_path, default_cache_dir
from svp.planner import Planner

F = TypeVar("F", bound=Callable[..., None])


def needs_terminal_grids(test: F) -> F:
    """Marks a test that needs the committed terminal's grids: they run on one xdist worker,
    sent first (tests/conftest.py), which builds the grids once while the rest of the suite
    runs."""
    for mark in (pytest.mark.slow, pytest.mark.xdist_group("terminal"), pytest.mark.timeout(900)):
        test = mark(test)
    return test


def _lowest_priority() -> None:
    os.nice(19)


def precomputed_planner(scenario: str) -> Planner:
    """A planner on a committed scenario with its grids (default resolution and heights) in
    the ordinary cache. On a machine that has not built them, ``svp precompute`` does, at the
    lowest CPU priority (the terminal: about 70 s of two cores that the rest of the suite, which
    mostly waits on clocks, sockets and a browser, leaves idle; it keeps the cores it needs).
    Grids already there are read here: a process at the lowest priority on a busy machine
    would take minutes even to read them."""
    planner = Planner.from_scenario(scenario)
    spec = planner.scenario.spec.grid
    key = cache_key(
        planner.scenario,
        resolution_m=spec.resolution_m,
        eye_heights_m=spec.eye_heights_m,
        backend="ray",
    )
    if cache_path(planner.scenario, key, default_cache_dir()).is_file():
        planner.grids()
        return planner
    run = subprocess.run(
        [sys.executable, "-m", "svp.cli", "precompute", scenario],
        preexec_fn=_lowest_priority,
        capture_output=True,
        text=True,
        timeout=880,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    planner.grids()  # read from the cache just filled
    return planner
