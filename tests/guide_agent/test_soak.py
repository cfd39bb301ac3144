"""The chaos soak (``tools/soak.py --chaos``) for two minutes: the agent, the world, the kiosk,
the router and dialogues killed and started again at seeded random instants, malformed
payloads, the visitor behind a lossy link; every request seen on the wire gets exactly one
result, by an oracle of its own (every request and result counted by id)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

#: one worker, sent first (tests/conftest.py): its processes then overlap the rest of the suite
pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("chaos"), pytest.mark.timeout(600)]


def test_two_minutes_of_chaos_lose_and_duplicate_nothing() -> None:
    """A fault every 12-24 s (about seven): the soak's restarts are bursts of CPU beside the
    rest of the suite, whose timing-sensitive tests share the two cores."""
    run = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "soak.py"), "--chaos", "--minutes", "2"]
        + ["--scenario", "lab", "--seed", "25", "--chaos-every-s", "12", "24"],
        capture_output=True,
        text=True,
        timeout=540,
    )
    report = run.stdout + run.stderr[-3000:]
    assert run.returncode == 0, report
    asked = re.search(
        r"requests asked (\d+) .* results received (\d+), lost (\d+), duplicated (\d+)", run.stdout
    )
    assert asked is not None, report
    n_asked, n_results, lost, duplicated = map(int, asked.groups())
    assert (lost, duplicated) == (0, 0) and n_results == n_asked >= 10, report
    faults = re.search(r"faults: (.*)", run.stdout)
    assert faults is not None and "agent" in faults[1], report  # the agent was killed at least once
    assert "Traceback" not in run.stderr, report
