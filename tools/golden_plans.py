#!/usr/bin/env python3
"""Write the plans a speed-up must keep: seeded random requests over the mall, the lab and the
terminal, each with the answer the planner gives now (``tests/scenarios/data/golden_plans.json``).

``tests/scenarios/test_plan_equivalence.py`` plans every request again and compares: the same
status, placements within a cell, the same landmark, the cost within 1e-6 relative. Run this
only when a change is meant to change plans (and say why in the commit); a change that is only
meant to be faster must pass against the file as it is.

    python3 tools/golden_plans.py [--requests 510] [--seed 24] [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import logging
import random
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from svp.errors import RequestError  # noqa: E402
from svp.models import GuideModel, PlannerParams, PlanRequest, VisitorModel  # noqa: E402
from svp.planner import Planner  # noqa: E402

SCENARIOS = ("mall", "lab", "terminal")
OUT = ROOT / "tests" / "scenarios" / "data" / "golden_plans.json"


def random_inputs(planner: Planner, rng: random.Random) -> dict[str, Any] | None:
    """A request a robot could send, as ``Planner.request_for``'s arguments: the guide on free
    floor (at its base half the time), the visitor a few metres from it, any destination,
    varied models and searches."""
    nav = planner.grids().navgrid
    free = [(int(iy), int(ix)) for iy, ix in zip(*nav.free.nonzero(), strict=True)]
    base = planner.scenario.base
    if rng.random() < 0.5:
        guide = [base.x, base.y]
    else:
        guide = [float(v) for v in nav.center_of(*rng.choice(free))]
    for _ in range(50):
        visitor = [guide[0] + rng.uniform(-3.0, 3.0), guide[1] + rng.uniform(-3.0, 3.0)]
        cell = nav.cell_of(*visitor)
        if cell is not None and nav.free[cell]:
            break
    else:
        return None
    return {
        "destination": rng.choice(planner.scenario.spec.destinations).name,
        "guide_xy": guide,
        "visitor_xy": visitor,
        "base_xy": [base.x, base.y] if rng.random() < 0.7 else None,
        "visitor_model": {
            "eye_height_m": rng.choice([1.1, 1.35, 1.6, 1.75]),
            "speed_mps": round(rng.uniform(0.5, 1.4), 3),
            "urgency": rng.choice([0.0, 0.5, 1.0]),
            "acuity": rng.choice([0.7, 1.0, 1.0]),
        },
        "guide_model": {"max_range_m": rng.choice([3.0, 8.0, 20.0])},
        "params": {
            "search": rng.choice(["exhaustive", "propagation"]),
            "t_max_s": rng.choice([30.0, 60.0, 120.0]),
        },
    }


def request_of(planner: Planner, inputs: dict[str, Any]) -> PlanRequest:
    """The PlanRequest of ``random_inputs``' arguments."""
    base = inputs["base_xy"]
    return planner.request_for(
        inputs["destination"],
        guide_xy=(inputs["guide_xy"][0], inputs["guide_xy"][1]),
        visitor_xy=(inputs["visitor_xy"][0], inputs["visitor_xy"][1]),
        base_xy=None if base is None else (base[0], base[1]),
        visitor_model=VisitorModel(**inputs["visitor_model"]),
        guide_model=GuideModel(**inputs["guide_model"]),
        params=PlannerParams(**inputs["params"]),
    )


def answer(result: Any) -> dict[str, Any]:
    """What must not change: status, reason, placements, landmark, cost, the landmarks both
    see, the states explored."""
    return {
        "status": result.status,
        "reason": result.reason,
        "guide": None if result.guide is None else [result.guide.x, result.guide.y],
        "visitor": None if result.visitor is None else [result.visitor.x, result.visitor.y],
        "landmark": result.landmark,
        "cost": result.cost,
        "visible": result.visible_landmarks,
        "states": result.states_explored,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=510)
    parser.add_argument("--seed", type=int, default=24)
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args()
    logging.basicConfig(level=logging.WARNING)
    rng = random.Random(args.seed)
    planners = {name: Planner.from_scenario(name) for name in SCENARIOS}
    cases: list[dict[str, Any]] = []
    while len(cases) < args.requests:
        name = SCENARIOS[len(cases) % len(SCENARIOS)]
        planner = planners[name]
        inputs = random_inputs(planner, rng)
        if inputs is None:
            continue
        try:
            result = planner.plan(request_of(planner, inputs))
        except RequestError as exc:  # e.g. a base out of the guide's reach: kept as such
            cases.append({"scenario": name, "inputs": inputs, "error": str(exc)})
            continue
        cases.append({"scenario": name, "inputs": inputs, "answer": answer(result)})
        if len(cases) % 50 == 0:
            print(f"{len(cases)} of {args.requests}", file=sys.stderr, flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps({"seed": args.seed, "cases": cases}, separators=(",", ":")) + "\n"
    )
    ok = sum(1 for c in cases if c.get("answer", {}).get("status") == "ok")
    errors = sum(1 for c in cases if "error" in c)
    print(
        f"{len(cases)} requests ({ok} ok, {len(cases) - ok - errors} no solution, {errors} "
        f"refused) written to {args.out}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
