"""The navigation grid derived from meshes: free space, Dijkstra path lengths, snapping, exits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from svp.errors import RequestError
from svp.navgrid import NavGrid, build_navgrid
from svp.scenario import Scenario

RES = 0.4


@pytest.fixture(scope="module")
def door_grid(door_scenario: Scenario) -> NavGrid:
    return build_navgrid(door_scenario, resolution_m=RES)


@pytest.fixture(scope="module")
def hole_grid(hole_scenario: Scenario) -> NavGrid:
    return build_navgrid(hole_scenario, resolution_m=RES)


def free_at(grid: NavGrid, x: float, y: float) -> bool:
    cell = grid.cell_of(x, y)
    assert cell is not None, f"({x}, {y}) off the grid"
    return bool(grid.free[cell])


def test_grid_covers_the_mesh_bounds(door_grid: NavGrid) -> None:
    assert door_grid.shape == (20, 25)  # 8 m x 10 m at 0.4 m
    assert door_grid.origin_xy == pytest.approx((0.2, 0.2))
    assert door_grid.center_of(0, 0) == pytest.approx((0.2, 0.2))
    assert door_grid.cell_of(9.9, 7.9) == (19, 24)
    X, Y = door_grid.centers()
    assert X.shape == Y.shape == door_grid.shape
    assert (X[3, 7], Y[3, 7]) == pytest.approx(door_grid.center_of(3, 7))


def test_wall_blocks_and_door_is_free(door_grid: NavGrid) -> None:
    # the wall (x 4.95..5.05) and the cells within the agent's radius of it are blocked
    for y in (1.0, 2.2, 5.8, 7.0):
        assert not free_at(door_grid, 5.0, y)
    # the door opening (y 3.4..4.6, less the radius on each side) is free, lintel or not
    assert free_at(door_grid, 5.0, 3.8)
    assert free_at(door_grid, 5.0, 4.2)
    # the door's edges are too close to the jambs for a 0.3 m body
    assert not free_at(door_grid, 5.0, 3.4)
    assert not free_at(door_grid, 5.0, 4.6)
    # open floor on both sides
    assert free_at(door_grid, 2.0, 2.0) and free_at(door_grid, 8.0, 6.0)
    # the sign hangs from 1.9 m, above head height: it blocks nothing under it
    assert free_at(door_grid, 9.8, 4.0)


def test_path_goes_through_the_door(door_grid: NavGrid) -> None:
    d = door_grid.distances_from(2.2, 1.0)
    goal = door_grid.cell_of(7.8, 1.0)
    assert goal is not None
    # the wall forces a detour through the door: longer than the straight line
    via_door = math.hypot(5.0 - 2.2, 4.0 - 1.0) + math.hypot(7.8 - 5.0, 4.0 - 1.0)
    assert d[goal] >= via_door - 2 * RES
    assert d[goal] > math.hypot(7.8 - 2.2, 0.0) + 2.0
    path = door_grid.path((2.2, 1.0), (7.8, 1.0))
    assert path[0] == pytest.approx(door_grid.center_of(*door_grid.nearest_free(2.2, 1.0)))
    assert path[-1] == pytest.approx(door_grid.center_of(*goal))
    steps = np.linalg.norm(np.diff(path, axis=0), axis=1)
    # neighbouring cells only, and the path is as long as Dijkstra says
    assert np.all(steps <= RES * math.sqrt(2) + 1e-9)
    assert steps.sum() == pytest.approx(d[goal])
    for x, y in path:
        assert free_at(door_grid, x, y)
    # it crosses x = 5 inside the door opening
    crossing = path[np.argmin(np.abs(path[:, 0] - 5.0))]
    assert 3.4 < crossing[1] < 4.6


def test_hole_in_the_floor_is_not_free(hole_grid: NavGrid) -> None:
    assert not free_at(hole_grid, 5.0, 4.0)  # the middle of the hole
    assert not free_at(hole_grid, 4.2, 3.4)  # inside, near a corner
    # a body must keep its radius from the edge
    assert not free_at(hole_grid, 3.8, 4.0)
    assert free_at(hole_grid, 3.4, 4.0)
    assert free_at(hole_grid, 5.0, 2.2) and free_at(hole_grid, 5.0, 5.8)


def test_obstacles_in_the_band_block_and_low_or_high_ones_do_not(hole_grid: NavGrid) -> None:
    assert not free_at(hole_grid, 1.4, 6.6)  # under/over the 0.75 m table
    assert free_at(hole_grid, 8.2, 1.4)  # on the 5 cm mat: a step, not an obstacle
    assert free_at(hole_grid, 8.2, 6.0)  # under the sign hanging from 2.0 m


def test_inside_of_a_solid_block_is_not_free(hole_grid: NavGrid) -> None:
    # 0.8 m and more from the block's walls: only its volume, not its outline, rules it out
    for x, y in ((8.2, 4.2), (7.8, 3.4), (8.6, 4.6)):
        assert not free_at(hole_grid, x, y)
    # around it, the floor is free again
    assert free_at(hole_grid, 6.6, 4.2) and free_at(hole_grid, 8.2, 6.2)
    assert free_at(hole_grid, 8.2, 2.2)


def test_distances_in_open_space_are_exact_along_axes_and_diagonals() -> None:
    free = np.ones((30, 40), dtype=bool)
    grid = NavGrid(origin_xy=(0.0, 0.0), resolution_m=0.5, free=free, floor_z=0.0)
    d = grid.distances_from(5.0, 5.0)  # cell (10, 10)
    assert d[10, 10] == 0.0
    assert d[10, 30] == pytest.approx(10.0)  # 20 cells along x
    assert d[25, 10] == pytest.approx(7.5)  # 15 cells along y
    assert d[20, 20] == pytest.approx(10 * 0.5 * math.sqrt(2.0))  # pure diagonal
    # anywhere: at least the straight line, at most the octile bound above it
    X, Y = grid.centers()
    euclid = np.hypot(X - 5.0, Y - 5.0)
    assert np.all(d >= euclid - 1e-9)
    assert np.all(d <= euclid * 1.0824 + 1e-9)  # 1/cos(22.5 deg)
    # knight's move: one diagonal and one straight step
    assert d[12, 11] == pytest.approx(0.5 + 0.5 * math.sqrt(2.0))


def test_no_corner_cutting_past_a_blocked_cell() -> None:
    free = np.ones((3, 3), dtype=bool)
    free[0, 1] = False
    grid = NavGrid(origin_xy=(0.0, 0.0), resolution_m=1.0, free=free, floor_z=0.0)
    d = grid.distances_from(0.0, 0.0)
    # (0,0) -> (1,1) would cut the corner of the blocked (0,1): go round by (1,0)
    assert d[1, 1] == pytest.approx(2.0)
    assert d[1, 0] == pytest.approx(1.0)
    # (0,0) -> (0,2): both diagonals past the block are refused, four straight steps remain
    assert d[0, 2] == pytest.approx(4.0)
    assert d[0, 1] == math.inf


def test_unreachable_cells_are_inf(closed_room_scenario: Scenario) -> None:
    grid = build_navgrid(closed_room_scenario, resolution_m=RES)
    inside = grid.cell_of(9.4, 4.2)
    assert inside is not None and grid.free[inside]
    d = grid.distances_from(2.0, 2.0)
    assert d[inside] == math.inf
    assert np.isinf(d[~grid.free]).all()
    assert np.isfinite(d[grid.cell_of(6.0, 7.0)])
    with pytest.raises(RequestError, match="no path"):
        grid.path((2.0, 2.0), (9.4, 4.2))


def test_bad_points_are_request_errors_naming_them(door_grid: NavGrid) -> None:
    with pytest.raises(RequestError, match=r"\(25\.00, 3\.00\).*off the map"):
        door_grid.nearest_free(25.0, 3.0)
    with pytest.raises(RequestError, match="off the map"):
        door_grid.distances_from(-1.0, 3.0)
    with pytest.raises(RequestError, match="not a finite"):
        door_grid.nearest_free(float("nan"), 3.0)
    # finite, but so far off that its cell index overflows: off the map all the same (no
    # OverflowError from the planner on a request the message models accept)
    for far in (-1.7976931348623157e308, 1e308):
        assert door_grid.cell_of(far, 3.0) is None and door_grid.cell_of(3.0, far) is None
        with pytest.raises(RequestError, match="off the map"):
            door_grid.nearest_free(far, 3.0)
        with pytest.raises(RequestError, match="off the map"):
            door_grid.distances_from(3.0, far)
    # in the wall: the free cells of either side are 0.4 m away; a tighter snap refuses
    with pytest.raises(RequestError, match=r"\(5\.00, 1\.00\).*not on free floor"):
        door_grid.nearest_free(5.0, 1.0, max_snap_m=0.3)
    iy, ix = door_grid.nearest_free(5.0, 1.0)
    assert door_grid.free[iy, ix]
    assert abs(door_grid.center_of(iy, ix)[0] - 5.0) == pytest.approx(0.4)


def test_exit_point_of_a_destination_off_the_grid(
    door_grid: NavGrid, closed_room_scenario: Scenario
) -> None:
    # on free floor: unchanged
    assert door_grid.exit_point(8.1, 6.3, from_xy=(1.0, 1.0)) == (8.1, 6.3)
    # off the east edge: the nearest free cell of the edge, reachable through the door
    ex, ey = door_grid.exit_point(14.0, 6.1, from_xy=(1.0, 1.0))
    assert (ex, ey) == pytest.approx((9.8, 6.2))
    # inside a closed room: the nearest cell outside it, not the unreachable ones inside
    room = build_navgrid(closed_room_scenario, resolution_m=RES)
    ex, ey = room.exit_point(9.4, 4.2, from_xy=(2.0, 2.0))
    assert not (8.0 <= ex <= 11.0 and 2.0 <= ey <= 6.0)
    assert math.isfinite(room.distances_from(2.0, 2.0)[room.cell_of(ex, ey)])
    assert math.hypot(ex - 9.4, ey - 4.2) < 2.3


def _dense_reference(
    scenario: Scenario, *, resolution_m: float, agent_radius_m: float
) -> np.ndarray:
    """build_navgrid's free-cell rule decided on EVERY sub-cell at once and grown by scipy's
    exact Euclidean distance transform, then sampled at the cell centres: the straightforward
    (and memory-hungry) build the banded one must equal, cell for cell."""
    import trimesh
    from scipy import ndimage

    from svp.navgrid import SUBGRID_SPACING_M, _enclosed, _first_hit_z

    mesh, z0 = scenario.mesh, scenario.floor_z
    xmin, ymin, xmax, ymax = scenario.bounds_xy
    nx = max(1, math.ceil((xmax - xmin) / resolution_m - 1e-9))
    ny = max(1, math.ceil((ymax - ymin) / resolution_m - 1e-9))
    k = max(1, math.ceil(resolution_m / min(SUBGRID_SPACING_M, agent_radius_m / 3.0) - 1e-9))
    k += 1 - k % 2
    sp = resolution_m / k
    sx, sy = np.meshgrid(
        xmin + (np.arange(nx * k) + 0.5) * sp, ymin + (np.arange(ny * k) + 0.5) * sp
    )

    def at(z: float) -> np.ndarray:
        return np.stack([sx.ravel(), sy.ravel(), np.full(sx.size, z)], axis=1)

    down = np.tile([0.0, 0.0, -1.0], (sx.size, 1))
    bad = ~(np.abs(_first_hit_z(mesh, at(z0 + 0.101), down) - z0) <= 0.1)
    bad |= _first_hit_z(mesh, at(z0 + 1.8), down) > z0 + 0.101
    bad |= _enclosed(mesh, at(z0 + 0.95))
    bad = bad.reshape(sx.shape)
    for h in z0 + np.linspace(0.12, 1.79, max(3, math.ceil(1.7 / 0.25) + 1)):
        for a, b in np.asarray(
            trimesh.intersections.mesh_plane(mesh, plane_normal=[0, 0, 1], plane_origin=[0, 0, h])
        )[:, :, :2]:
            n = int(np.ceil(np.linalg.norm(b - a) / (0.5 * sp))) + 1
            p = a + (b - a) * np.linspace(0.0, 1.0, n)[:, None]
            ix, iy = (
                np.floor((p[:, 0] - xmin) / sp).astype(int),
                np.floor((p[:, 1] - ymin) / sp).astype(int),
            )
            ok = (ix >= 0) & (ix < nx * k) & (iy >= 0) & (iy < ny * k)
            bad[iy[ok], ix[ok]] = True
    grown = ndimage.distance_transform_edt(~bad) * sp <= agent_radius_m
    return ~grown[k // 2 :: k, k // 2 :: k][:ny, :nx]


@pytest.mark.parametrize("scene", ["door_scenario", "hole_scenario"])
@pytest.mark.parametrize(("resolution_m", "agent_radius_m"), [(0.4, 0.3), (0.25, 0.3), (0.5, 0.45)])
def test_banded_build_equals_the_dense_sub_grid_across_band_edges(
    request: pytest.FixtureRequest,
    monkeypatch: pytest.MonkeyPatch,
    scene: str,
    resolution_m: float,
    agent_radius_m: float,
) -> None:
    """Decided a few cell rows at a time (bands forced small here, so a wall, the door, the
    hole and the block all straddle band edges), with only the sub-cells within the agent's
    radius of a centre: the same free cells as the dense sub-grid and its distance transform."""
    import svp.navgrid

    scenario: Scenario = request.getfixturevalue(scene)
    monkeypatch.setattr(svp.navgrid, "SUBCELLS_PER_BAND", 4000)
    grid = build_navgrid(scenario, resolution_m=resolution_m, agent_radius_m=agent_radius_m)
    reference = _dense_reference(scenario, resolution_m=resolution_m, agent_radius_m=agent_radius_m)
    assert grid.free.shape == reference.shape
    assert 0 < grid.free.sum() < grid.free.size  # something blocked, something free
    np.testing.assert_array_equal(grid.free, reference)


def _two_rooms() -> NavGrid:
    """A 20 x 30 floor of 0.5 m cells split by a wall with a door at one end, and a closed
    room (an island) in one corner: far cells, a detour and an unreachable part."""
    free = np.ones((20, 30), dtype=bool)
    free[:17, 15] = False  # the wall, the door in rows 17-19
    free[0:5, 0:5] = False
    free[1:4, 1:4] = True  # the island inside its walls
    return NavGrid(origin_xy=(0.0, 0.0), resolution_m=0.5, free=free, floor_z=0.0)


@pytest.mark.parametrize("limit_m", [0.0, 2.0, 6.5, 12.0, 100.0])
def test_a_search_to_a_limit_is_the_full_search_cut_there(limit_m: float) -> None:
    grid = _two_rooms()
    full = grid.distances_from(12.0, 2.0)
    cut = grid.distances_from(12.0, 2.0, limit_m=limit_m)
    near = full <= limit_m
    np.testing.assert_array_equal(cut[near], full[near])  # exact within the limit
    assert np.all(np.isinf(cut[~near]))  # nothing beyond it
    # a limit that keeps "reachable": the bound where the full search is finite but farther
    within = grid.distances_within(12.0, 2.0, limit_m=limit_m)
    np.testing.assert_array_equal(np.isfinite(within), np.isfinite(full))
    np.testing.assert_array_equal(within[near], full[near])
    far = np.isfinite(full) & ~near
    assert np.all(within[far] == limit_m)
    if limit_m == 6.5:  # the far side of the wall is reached through the door only
        assert far.any() and np.isinf(full[2, 2])  # the island stays unreachable
