"""Plans kept through speed-ups: 510 seeded requests over the mall, the lab and the terminal
(``tools/golden_plans.py``), each planned again and compared with the answer the planner gave
when the file was written: the same status and reason, placements within a cell, the same
landmark, the cost within 1e-6 relative, the same landmarks seen by both, the same number of
states explored."""

from __future__ import annotations

import json
import math
import sys
from collections import Counter
from pathlib import Path

import pytest

from tests.precompute import needs_terminal_grids, precomputed_planner

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))
from golden_plans import OUT, answer, request_of  # noqa: E402

CASES = json.loads(OUT.read_text())["cases"]


@needs_terminal_grids
def test_every_golden_request_gets_the_same_plan() -> None:
    planners = {name: precomputed_planner(name) for name in sorted({c["scenario"] for c in CASES})}
    assert len(CASES) >= 500
    differences: list[str] = []
    for i, case in enumerate(CASES):
        planner = planners[case["scenario"]]
        got = answer(planner.plan(request_of(planner, case["inputs"])))
        want = case["answer"]
        cell_m = planner.grids().navgrid.resolution_m
        why = _difference(got, want, cell_m=cell_m)
        if why is not None:
            differences.append(
                f"case {i} ({case['scenario']}, {case['inputs']['destination']}): {why}"
            )
    assert not differences, f"{len(differences)} of {len(CASES)} plans changed:\n" + "\n".join(
        differences[:20]
    )


def _difference(got: dict, want: dict, *, cell_m: float) -> str | None:
    for field in ("status", "reason", "landmark", "visible", "states"):
        if got[field] != want[field]:
            return f"{field} {got[field]!r}, was {want[field]!r}"
    for who in ("guide", "visitor"):
        if (got[who] is None) != (want[who] is None):
            return f"{who} {got[who]}, was {want[who]}"
        if got[who] is not None and math.dist(got[who], want[who]) > cell_m + 1e-9:
            return f"{who} at {got[who]}, was {want[who]} (more than a cell away)"
    if (got["cost"] is None) != (want["cost"] is None):
        return f"cost {got['cost']}, was {want['cost']}"
    if got["cost"] is not None and not math.isclose(got["cost"], want["cost"], rel_tol=1e-6):
        return f"cost {got['cost']!r}, was {want['cost']!r}"
    return None


def test_the_golden_requests_span_what_a_robot_asks() -> None:
    """The file itself: every scenario, both searches, answers and refusals of each kind."""
    scenarios = Counter(c["scenario"] for c in CASES)
    assert set(scenarios) == {"mall", "lab", "terminal"} and min(scenarios.values()) >= 150
    assert {c["inputs"]["params"]["search"] for c in CASES} == {"exhaustive", "propagation"}
    statuses = Counter(c["answer"]["status"] for c in CASES)
    assert statuses["ok"] >= 300 and statuses["no_solution"] >= 30
    assert len({c["inputs"]["destination"] for c in CASES}) >= 40


@pytest.mark.parametrize("field", ["status", "landmark", "guide", "cost", "visible", "states"])
def test_a_changed_answer_is_caught(field: str) -> None:
    """The comparison itself, on a case altered by hand."""
    want = next(c["answer"] for c in CASES if c["answer"]["status"] == "ok")
    got = dict(want)
    got[field] = {
        "status": "no_solution",
        "landmark": "another",
        "guide": [want["guide"][0] + 0.81, want["guide"][1]],
        "cost": want["cost"] * (1 + 2e-6),
        "visible": want["visible"][:-1],
        "states": want["states"] + 1,
    }[field]
    assert _difference(got, want, cell_m=0.8) is not None
    assert _difference(dict(want), want, cell_m=0.8) is None
