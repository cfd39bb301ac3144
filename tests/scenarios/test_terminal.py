"""The airport terminal (tools/make_terminal.py) as built: its size, landmarks, destinations and
routes, signs at 2.5-3 m, every destination walkable from the robot's base on the navigation
grid, signs hidden behind structure from some places and seen from others, the smaller builds
a benchmark uses; and (slow) every destination of the committed terminal planned ``ok``."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from svp.models import PlannerParams, VisitorModel
from svp.navgrid import NavGrid
from svp.planner import Planner
from svp.scenario import Scenario, load_scenario
from tests.precompute import needs_terminal_grids, precomputed_planner

ROOT = Path(__file__).resolve().parents[2]
TOOLS = ROOT / "tools"
sys.path.insert(0, str(TOOLS))
from terminal_geometry import rect_minus  # noqa: E402

EYE_M = 1.6
#: first-hit node name -> kind of structure that hides a sign
OCCLUDER_KINDS = ("column", "lintel", "mezzanine edge", "partition")


def _kind(node: str) -> str | None:
    if node.startswith("Column_"):
        return "column"
    if "_lintel" in node or node.startswith("Lintel_"):
        return "lintel"
    if node == "Mezzanine_edge":
        return "mezzanine edge"
    if node.startswith("Partition_"):
        return "partition"
    return None


@pytest.fixture(scope="module")
def terminal() -> Scenario:
    return load_scenario("terminal")


@pytest.fixture(scope="module")
def terminal_planner() -> Planner:
    return precomputed_planner("terminal")


@pytest.fixture(scope="module")
def navgrid(terminal_planner: Planner) -> NavGrid:
    """The terminal's navigation grid at the scenario's resolution."""
    return terminal_planner.grids().navgrid


def _first_hit_nodes(scenario: Scenario, eyes: np.ndarray, target: np.ndarray) -> list[str]:
    """Mesh node of the first face each ray from ``eyes`` towards ``target`` hits."""
    names = list(scenario.node_meshes)
    ends = np.cumsum([len(m.faces) for m in scenario.node_meshes.values()])
    d = target[None, :] - eyes
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    tri = np.asarray(scenario.mesh.ray.intersects_first(eyes, d))
    return [names[int(np.searchsorted(ends, t, side="right"))] if t >= 0 else "" for t in tri]


def _floor_points(scenario: Scenario, *, spacing_m: float) -> np.ndarray:
    """[n, 2] points of a lattice where a person can stand: floor right under them and no
    geometry within 0.35 m between 0.2 and 1.75 m (cross-sections of the mesh, sampled every
    5 cm). Cheap, unlike the navigation grid; connectivity is that test's business."""
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    xs, ys = np.meshgrid(
        np.arange(xmin + spacing_m / 2, xmax, spacing_m),
        np.arange(ymin + spacing_m / 2, ymax, spacing_m),
    )
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
    z0 = scenario.floor_z
    origins = np.concatenate([pts, np.full((len(pts), 1), z0 + 0.05)], axis=1)
    down = np.tile([0.0, 0.0, -1.0], (len(pts), 1))
    on_floor = np.asarray(scenario.mesh.ray.intersects_first(origins, down)) >= 0
    samples = []
    for h in (0.2, 0.6, 1.0, 1.4, 1.75):
        lines = trimesh.intersections.mesh_plane(
            scenario.mesh, plane_normal=[0.0, 0.0, 1.0], plane_origin=[0.0, 0.0, z0 + h]
        )
        for a, b in np.asarray(lines)[:, :, :2]:
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / 0.05)) + 1)
            samples.append(a + (b - a) * np.linspace(0.0, 1.0, n)[:, None])
    clear = cKDTree(np.concatenate(samples)).query(pts)[0] > 0.35
    return pts[on_floor & clear]


def test_floor_plan_is_at_least_50000_square_metres(terminal: Scenario) -> None:
    xmin, ymin, xmax, ymax = terminal.bounds_xy
    assert (xmax - xmin) * (ymax - ymin) >= 50_000.0
    assert (xmax - xmin, ymax - ymin) == pytest.approx((300.0, 180.0), abs=0.5)


def test_mesh_is_light(terminal: Scenario) -> None:
    """Boxes only: a glb under 10 MB, a few thousand boxes at most (12 triangles each)."""
    assert terminal.mesh_path.stat().st_size <= 10_000_000
    faces = sum(len(m.faces) for m in terminal.node_meshes.values())
    assert faces <= 5_000 * 12


def test_landmarks_destinations_and_routes(terminal: Scenario) -> None:
    """At least 100 landmarks and 20 destinations; 1-3 routes each, on distinct landmarks that
    exist, with a duration and a step count; gates (40 or more), toilets, shops, security and
    check-in among them."""
    spec = terminal.spec
    names = {lm.name for lm in terminal.landmarks}
    assert len(names) >= 100
    dests = spec.destinations
    assert len(dests) >= 20
    for d in dests:
        assert 1 <= len(d.routes) <= 3, d.name
        assert len({r.landmark for r in d.routes}) == len(d.routes), d.name
        for r in d.routes:
            assert r.landmark in names, (d.name, r.landmark)
            assert r.route_duration_s is not None and r.route_duration_s > 0.0
            assert r.route_complexity is not None and r.route_complexity >= 1
    assert len({d.name for d in dests}) == len(dests)
    kinds = [d.name.split("_")[0] for d in dests]
    assert kinds.count("gate") >= 40
    assert kinds.count("checkin") >= 2 and kinds.count("toilets") >= 2 and "security" in kinds
    shops = [d for d in dests if any(r.landmark.startswith("shop_") for r in d.routes)]
    assert len(shops) >= 5


def test_every_sign_hangs_between_2_5_and_3_m(terminal: Scenario) -> None:
    signs = [lm for lm in terminal.landmarks if lm.name.endswith("sign")]
    assert len(signs) == len(terminal.landmarks)
    gate_signs = [lm for lm in signs if lm.name.startswith("gate_")]
    assert len(gate_signs) >= 40
    for lm in signs:
        lo, hi = lm.mesh.bounds[0, 2], lm.mesh.bounds[1, 2]
        assert 2.5 - 1e-6 <= lo < hi <= 3.0 + 1e-6, (lm.name, lo, hi)
        assert np.sort(lm.mesh.extents)[0] <= 0.06, lm.name  # a thin board


def test_robot_base_is_near_the_information_desk(terminal: Scenario) -> None:
    desk = terminal.node_meshes["Info_Desk"].bounds
    base = terminal.base
    centre = desk.mean(axis=0)
    assert math.dist((base.x, base.y), (centre[0], centre[1])) <= 5.0


def test_visitor_presets_are_the_malls(terminal: Scenario) -> None:
    assert [p.name for p in terminal.spec.visitors] == [
        p.name for p in load_scenario("mall").spec.visitors
    ]
    for p in terminal.spec.visitors:
        VisitorModel(**p.model_dump(exclude={"name"}, exclude_none=True))


def test_security_sign_is_hidden_by_the_mezzanine_edge_from_the_base(terminal: Scenario) -> None:
    """The checkpoint's sign hangs under the mezzanine: its edge beam hides it from the
    information desk, 39 m away; 15 m in front of it nothing does."""
    sign = terminal.landmark("security_sign")
    c = sign.center
    base = terminal.base
    eyes = np.array([[base.x, base.y, EYE_M], [c[0], c[1] - 15.0, EYE_M]])
    hidden, seen = _first_hit_nodes(terminal, eyes, c)
    assert hidden == "Mezzanine_edge"
    assert seen == "Sign_Security"


def test_first_gate_sign_is_hidden_by_the_pier_lintel_from_the_hall(terminal: Scenario) -> None:
    """Gate A1's sign hangs just inside pier A: the mouth's lintel hides it from the south of
    the airside hall, not from 5 m in front of the mouth."""
    c = terminal.landmark("gate_a1_sign").center
    eyes = np.array([[c[0], 80.0, EYE_M], [c[0], 105.0, EYE_M]])
    hidden, seen = _first_hit_nodes(terminal, eyes, c)
    assert _kind(hidden) == "lintel", hidden
    assert seen == "Sign_Gate_A1"


def test_signs_hidden_behind_structure_from_some_walkable_places_seen_from_others(
    terminal: Scenario,
) -> None:
    """From the floor points within 20 m of each sign, at 1.6 m eyes, a ray to the sign's
    centre: columns, lintels, the mezzanine edge and partitions each hide some signs from
    some places, signs that are seen from other places."""
    floor = _floor_points(terminal, spacing_m=0.8)
    own_node = {ls.name: ls.nodes[0] for ls in terminal.spec.landmarks}
    hidden_by: dict[str, set[str]] = {k: set() for k in OCCLUDER_KINDS}
    for lm in terminal.landmarks:
        c = lm.center
        near = floor[np.hypot(floor[:, 0] - c[0], floor[:, 1] - c[1]) <= 20.0]
        eyes = np.concatenate([near, np.full((len(near), 1), terminal.floor_z + EYE_M)], axis=1)
        hits = _first_hit_nodes(terminal, eyes, c)
        if own_node[lm.name] not in hits:
            continue
        for h in hits:
            k = _kind(h)
            if k is not None:
                hidden_by[k].add(lm.name)
    for kind, signs in hidden_by.items():
        assert signs, f"no sign is hidden by a {kind}"
    assert len(set().union(*hidden_by.values())) >= 20


@needs_terminal_grids
def test_every_destination_is_walkable_from_the_base(terminal: Scenario, navgrid: NavGrid) -> None:
    """The base stands on free floor and every destination (and route exit) is reached from it
    on the navigation grid (a 0.3 m agent)."""
    base = terminal.base
    reach = navgrid.distances_from(base.x, base.y)
    assert np.isfinite(reach[navgrid.nearest_free(base.x, base.y)])
    for dest in terminal.spec.destinations:
        points = [dest.position] + [r.exit for r in dest.routes if r.exit is not None]
        for x, y in points:
            cell = navgrid.nearest_free(x, y)
            assert np.isfinite(reach[cell]), (dest.name, x, y)
    # the far end of the farthest pier is a long walk, but a walk
    assert float(np.nanmax(np.where(np.isfinite(reach), reach, np.nan))) > 250.0


def _make(tmp_path: Path, segments: int) -> Path:
    out = tmp_path / f"terminal_{segments}"
    subprocess.run(
        [sys.executable, str(TOOLS / "make_terminal.py"), str(out), "--segments", str(segments)],
        check=True,
        capture_output=True,
        timeout=120,
    )
    return out


@pytest.mark.parametrize("segments", [1, 2])
def test_smaller_builds_for_benchmarks(tmp_path: Path, segments: int) -> None:
    """``--segments N``: N x 75 m wide, 12 gates per segment, the same kinds of places."""
    s = load_scenario(_make(tmp_path, segments))
    xmin, ymin, xmax, ymax = s.bounds_xy
    assert (xmax - xmin, ymax - ymin) == pytest.approx((75.0 * segments, 180.0), abs=0.5)
    gates = [d for d in s.spec.destinations if d.name.startswith("gate_")]
    assert len(gates) == 12 * segments
    assert len(s.spec.destinations) >= 20
    assert s.name == f"terminal_{segments}"


def test_bad_segment_count_exits_2(tmp_path: Path) -> None:
    run = subprocess.run(
        [sys.executable, str(TOOLS / "make_terminal.py"), str(tmp_path), "--segments", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert run.returncode == 2
    assert run.stderr.count("\n") == 1 and "segments" in run.stderr


def test_floor_rectangles_cover_the_outer_rectangle_less_its_holes() -> None:
    outer = (0.0, 0.0, 10.0, 6.0)
    holes = [(2.0, 1.0, 4.0, 3.0), (3.0, 2.0, 5.0, 5.0), (8.0, -1.0, 11.0, 1.0)]
    rects = rect_minus(outer, holes)
    # sample a fine lattice: each point is in exactly one rectangle unless in a hole
    xs, ys = np.meshgrid(np.arange(0.05, 10.0, 0.1), np.arange(0.05, 6.0, 0.1))
    pts = np.stack([xs.ravel(), ys.ravel()], axis=1)
    count = np.zeros(len(pts), dtype=int)
    for x0, y0, x1, y1 in rects:
        count += (pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1)
    in_hole = np.zeros(len(pts), dtype=bool)
    for x0, y0, x1, y1 in holes:
        in_hole |= (pts[:, 0] > x0) & (pts[:, 0] < x1) & (pts[:, 1] > y0) & (pts[:, 1] < y1)
    assert np.all(count[in_hole] == 0)
    assert np.all(count[~in_hole] == 1)
    assert len(rects) <= 12


@needs_terminal_grids
def test_every_terminal_destination_plans_ok_from_the_base(terminal_planner: Planner) -> None:
    """The committed terminal (300 x 180 m, 134 landmarks, 72 destinations), its grids at the
    scenario's resolution: from the robot's base, an adult beside the robot, the default
    parameters, every destination plans ``ok``, and each plan's placements stand on free cells
    of the navigation grid within walking reach of the base."""
    base = terminal_planner.scenario.base
    nav = terminal_planner.grids().navgrid
    reach = nav.distances_from(base.x, base.y)
    failed = []
    destinations = terminal_planner.scenario.spec.destinations
    assert len(destinations) >= 20
    for dest in destinations:
        request = terminal_planner.request_for(
            dest.name,
            guide_xy=(base.x, base.y),
            visitor_xy=(base.x + 0.8, base.y),
            visitor_model=VisitorModel(),
            params=PlannerParams(),
        )
        result = terminal_planner.plan(request)
        if result.status != "ok":
            failed.append(f"{dest.name}: {result.reason}")
            continue
        for pose in (result.guide, result.visitor):
            assert pose is not None, dest.name
            cell = nav.cell_of(pose.x, pose.y)
            assert cell is not None and nav.free[cell], (dest.name, pose)
            assert np.isfinite(reach[cell]), (dest.name, pose)
    assert not failed, failed


@needs_terminal_grids
def test_every_terminal_destination_s_directions_hold_the_rules(
    terminal_planner: Planner,
) -> None:
    """The directions to each of the 72 destinations from beside the base, pointed at its
    first route's landmark: turns said only where the path turns 30 degrees or more, 2 m
    apart, each landmark named once, at most 6 steps and 60 words, titles, no identifier."""
    from tests.scenarios.test_directions import check_directions

    base = terminal_planner.scenario.base
    start = (base.x + 0.8, base.y)
    items = []
    for dest in terminal_planner.scenario.spec.destinations:
        pointed = dest.routes[0].landmark
        d = terminal_planner.directions(dest.name, start_xy=start, pointed=pointed)
        items.append((dest.name, pointed, d))
    assert len(items) == 72
    check_directions(terminal_planner, items)
