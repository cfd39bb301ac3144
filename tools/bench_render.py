"""Benchmark of the two visibility backends: time per viewpoint and agreement, on one scenario.

Both backends measure every landmark within reach from the same viewpoints (free cells of the
navigation grid at the scenario's eye heights, or a random sample of them); the ray backend
with as many rays as asked is the reference for the agreement figures.

    python3 tools/bench_render.py [SCENARIO] [--viewpoints 300] [--face-px 128 256]
                                  [--rays 1024 4096] [--json]

SCENARIO is a built-in name or a folder (default: mall).
"""

from __future__ import annotations

import argparse
import itertools
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from svp.errors import SvpError  # noqa: E402
from svp.models import VISIBILITY_UNIT_SR  # noqa: E402
from svp.navgrid import NavGrid, build_navgrid  # noqa: E402
from svp.offscreen import RenderUnavailableError, egl_status  # noqa: E402
from svp.raycast import SceneRaycaster  # noqa: E402
from svp.render import REFINE_BELOW_PX, CubeMapRenderer, SceneArrays  # noqa: E402
from svp.scenario import Scenario, load_scenario  # noqa: E402
from svp.visibility import landmark_reach_m  # noqa: E402


def viewpoints(
    scenario: Scenario, nav: NavGrid, *, count: int, seed: int = 0
) -> tuple[np.ndarray, np.ndarray]:
    """(eyes [n, 3], measure bool[n, L]): a random sample of free cells at the grid heights."""
    X, Y = nav.centers()
    iy, ix = np.nonzero(nav.free)
    heights = scenario.spec.grid.eye_heights_m
    rng = np.random.default_rng(seed)
    pick = rng.choice(
        len(iy) * len(heights), size=min(count, len(iy) * len(heights)), replace=False
    )
    cell, layer = pick % len(iy), pick // len(iy)
    eyes = np.column_stack(
        [X[iy[cell], ix[cell]], Y[iy[cell], ix[cell]], nav.floor_z + np.asarray(heights)[layer]]
    )
    reach = np.array([landmark_reach_m(lm.mesh, min_score=0.05) for lm in scenario.landmarks])
    lo = np.array([lm.mesh.bounds[0] for lm in scenario.landmarks])
    hi = np.array([lm.mesh.bounds[1] for lm in scenario.landmarks])
    gap = np.maximum(np.maximum(lo[None] - eyes[:, None], eyes[:, None] - hi[None]), 0.0)
    return eyes, np.linalg.norm(gap, axis=2) <= reach[None, :]


def ray_backend(
    scenario: Scenario, eyes: np.ndarray, measure: np.ndarray, rays: int
) -> tuple[np.ndarray, float]:
    caster = SceneRaycaster(scenario)
    out = np.zeros(measure.shape)
    t0 = time.perf_counter()
    for li in range(measure.shape[1]):
        sel = np.flatnonzero(measure[:, li])
        if len(sel):
            out[sel, li] = caster.landmark_solid_angles(eyes[sel], li, rays=rays)
    return out, time.perf_counter() - t0


def render_backend(
    scenario: Scenario, eyes: np.ndarray, measure: np.ndarray, face_px: int, refine_below_px: int
) -> tuple[np.ndarray, float, float]:
    arrays = SceneArrays.from_scenario(scenario)
    renderer = CubeMapRenderer(arrays=arrays, face_px=face_px, refine_below_px=refine_below_px)
    renderer.solid_angles_sr(eyes[0])  # compile the shaders outside the timing
    renderer.views_rendered = 0
    out = np.zeros(measure.shape)
    t0 = time.perf_counter()
    for i in range(len(eyes)):
        out[i] = renderer.solid_angles_sr(eyes[i], measure=measure[i])
    return out, time.perf_counter() - t0, renderer.views_rendered / len(eyes)


def agreement(reference: np.ndarray, other: np.ndarray) -> dict[str, float]:
    """Relative errors against the reference: total, and per (viewpoint, landmark) where the
    reference score exceeds 0.2."""
    seen = reference / VISIBILITY_UNIT_SR > 0.2
    rel = np.abs(other[seen] - reference[seen]) / reference[seen]
    total = float(abs(other.sum() - reference.sum()) / max(reference.sum(), 1e-12))
    if not len(rel):
        return {"total": total, "pairs": 0}
    return {
        "total": total,
        "pairs": int(seen.sum()),
        "median": float(np.median(rel)),
        "p95": float(np.percentile(rel, 95)),
        "max": float(rel.max()),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("scenario", nargs="?", default="mall")
    parser.add_argument("--viewpoints", type=int, default=300)
    parser.add_argument("--face-px", type=int, nargs="+", default=[128, 256])
    parser.add_argument("--rays", type=int, nargs="+", default=[1024, 4096])
    parser.add_argument(
        "--refine-below-px",
        type=int,
        nargs="+",
        default=[0, REFINE_BELOW_PX],
        help="landmarks under this many pixels of a face are measured on a magnified tile "
        "(0: never)",
    )
    parser.add_argument("--reference-rays", type=int, default=16384)
    parser.add_argument("--resolution-m", type=float, default=None)
    parser.add_argument("--json", action="store_true", help="one JSON object instead of text")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    problem = egl_status()
    if problem is not None:
        print(f"bench_render: {problem}", file=sys.stderr)
        return 2
    try:
        scenario = load_scenario(args.scenario)
    except SvpError as exc:
        print(f"bench_render: {exc}", file=sys.stderr)
        return 2
    res = args.resolution_m or scenario.spec.grid.resolution_m
    nav = build_navgrid(scenario, resolution_m=res)
    eyes, measure = viewpoints(scenario, nav, count=args.viewpoints)
    n = len(eyes)
    reference, t_ref = ray_backend(scenario, eyes, measure, args.reference_rays)
    rows: list[dict[str, Any]] = []
    for rays in args.rays:
        sr, dt = ray_backend(scenario, eyes, measure, rays)
        rows.append(
            {
                "backend": f"ray {rays} rays",
                "ms_per_viewpoint": 1e3 * dt / n,
                "agreement": agreement(reference, sr),
            }
        )
    try:
        for px, refine in itertools.product(args.face_px, args.refine_below_px):
            sr, dt, views_per_vp = render_backend(scenario, eyes, measure, px, refine)
            rows.append(
                {
                    "backend": f"render {px} px, tiles <{refine} px",
                    "ms_per_viewpoint": 1e3 * dt / n,
                    "views_per_viewpoint": views_per_vp,
                    "agreement": agreement(reference, sr),
                }
            )
    except RenderUnavailableError as exc:
        print(f"bench_render: {exc}", file=sys.stderr)
        return 2
    summary = {
        "scenario": scenario.name,
        "faces": int(len(scenario.mesh.faces)),
        "landmarks": len(scenario.landmarks),
        "viewpoints": n,
        "landmarks_in_reach_per_viewpoint": float(measure.sum(axis=1).mean()),
        "reference": f"ray {args.reference_rays} rays ({1e3 * t_ref / n:.1f} ms per viewpoint)",
        "rows": rows,
    }
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(
        f"{scenario.name}: {summary['faces']} faces, {summary['landmarks']} landmarks, {n} "
        f"viewpoints ({summary['landmarks_in_reach_per_viewpoint']:.1f} landmarks in reach "
        f"each); reference {summary['reference']}"
    )
    print("errors relative to the reference, per (viewpoint, landmark) with score > 0.2:")
    for row in rows:
        a = row["agreement"]
        faces = f", {row['views_per_viewpoint']:.1f} views" if "views_per_viewpoint" in row else ""
        errors = (
            f"total {100 * a['total']:.2f} %, median {100 * a.get('median', 0):.2f} %, "
            f"p95 {100 * a.get('p95', 0):.1f} %, max {100 * a.get('max', 0):.1f} % "
            f"over {a['pairs']} pairs"
        )
        print(
            f"  {row['backend']:<18} {row['ms_per_viewpoint']:7.2f} ms/viewpoint{faces}; {errors}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
