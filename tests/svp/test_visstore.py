"""How the visibility grid is stored: per landmark over the window of cells where it is seen,
as 16-bit codes within a stated bound of the ray caster's float values, read per landmark on
demand (memory-mapped when stored uncompressed), and what the planner makes of it."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from svp import quantise
from svp.cache import CACHE_FORMAT_VERSION, Grids, load_grids, load_or_build_grids, save_grids
from svp.models import VISIBILITY_UNIT_SR, GuideModel, LandmarkRequest, PlanRequest, Point2
from svp.navgrid import NavGrid, build_navgrid
from svp.npzstore import LazyNpz, write_npz_atomic
from svp.planner import Planner
from svp.scenario import Scenario
from svp.visibility import VisibilityGrid, Window, build_visibility_grid

HEIGHTS = (1.1, 1.5, 1.9)


@pytest.fixture(scope="module")
def exact(wall_sign_scenario: Scenario) -> tuple[NavGrid, VisibilityGrid]:
    """The ray caster's float32 grid of a small scene, every cell within reach cast
    (min_score 0: small values too)."""
    nav = build_navgrid(wall_sign_scenario, resolution_m=0.4)
    vis = build_visibility_grid(
        wall_sign_scenario, nav, eye_heights_m=HEIGHTS, min_score=0.0, workers=1
    )
    return nav, vis


def test_codes_hold_every_score_within_the_stated_bound() -> None:
    scores = np.concatenate([[0.0], np.geomspace(1e-7, quantise.SCORE_MAX, 200_001)])
    sr = scores * VISIBILITY_UNIT_SR
    back = quantise.decode_sr(quantise.encode_sr(sr)).astype(np.float64) / VISIBILITY_UNIT_SR
    assert back[0] == 0.0
    big = scores >= quantise.SCORE_MIN
    rel = np.abs(back[big] / scores[big] - 1.0)
    assert rel.max() <= quantise.MAX_RELATIVE_ERROR < 1.2e-4
    small = ~big
    assert np.abs(back[small] - scores[small]).max() <= quantise.MAX_ABSOLUTE_ERROR_BELOW_MIN
    assert np.all(np.diff(back) >= 0)  # monotone: no threshold test changes order
    # decoding then encoding gives every code back (a re-saved cache file is the same)
    codes = np.arange(quantise.CODE_MAX + 1, dtype=np.uint16)
    np.testing.assert_array_equal(quantise.encode_sr(quantise.decode_sr(codes)), codes)
    assert quantise.encode_sr(np.array([-1.0, np.nan, 1e9])).tolist() == [0, 0, 65535]


def test_quantisation_error_against_the_dense_float_grid(
    tmp_path: Path, exact: tuple[NavGrid, VisibilityGrid]
) -> None:
    """Measured here: max 0.0116 %, median 0.006 % of the score; zeros stay zeros."""
    nav, vis = exact
    save_grids(tmp_path / "g.npz", Grids(navgrid=nav, visibility=vis))
    back = load_grids(tmp_path / "g.npz").visibility
    assert back.quantised and not vis.quantised
    dense, coded = vis.solid_angle_sr.astype(np.float64), back.solid_angle_sr.astype(np.float64)
    np.testing.assert_array_equal(coded == 0, dense < quantise.SCORE_MIN / 2 * VISIBILITY_UNIT_SR)
    big = dense >= quantise.SCORE_MIN * VISIBILITY_UNIT_SR
    assert big.sum() > 1000
    rel = np.abs(coded[big] / dense[big] - 1.0)
    assert rel.max() <= quantise.MAX_RELATIVE_ERROR
    assert np.median(rel) < 0.6 * quantise.MAX_RELATIVE_ERROR
    small = ~big
    assert np.abs(coded[small] - dense[small]).max() / VISIBILITY_UNIT_SR <= (
        quantise.MAX_ABSOLUTE_ERROR_BELOW_MIN
    )
    # interpolated heights too: the planner's layers
    for h in (1.1, 1.3, 1.75):
        a, b = vis.score("sign_a", h), back.score("sign_a", h)
        seen = a >= quantise.SCORE_MIN
        assert np.all(np.abs(b[seen] / a[seen] - 1.0) <= quantise.MAX_RELATIVE_ERROR)


def test_windows_hold_every_value_and_only_a_part_of_the_floor(
    wall_sign_scenario: Scenario,
) -> None:
    nav = build_navgrid(wall_sign_scenario, resolution_m=0.4)
    # a 1 x 0.6 m sign reaches a score of 0.5 within 6.3 m: half of this 12 x 8 m floor
    vis = build_visibility_grid(
        wall_sign_scenario, nav, eye_heights_m=HEIGHTS, min_score=0.5, workers=1
    )
    w = vis.window("sign_a")
    L, E = 1, len(HEIGHTS)
    assert w.values.dtype == np.float32 and w.values.shape[0] == E
    # the window is the bounding box of what is nonzero: nothing outside, something on each edge
    dense = vis.solid_angle_sr[0]
    outside = np.ones(nav.shape, dtype=bool)
    outside[w.rows, w.cols] = False
    assert not dense[:, outside].any()
    inside = (w.values != 0).any(axis=0)
    assert inside[0].any() and inside[-1].any() and inside[:, 0].any() and inside[:, -1].any()
    assert w.values.size < 0.7 * L * E * nav.shape[0] * nav.shape[1]
    # a landmark past every cell's reach keeps an empty window
    far = build_visibility_grid(
        wall_sign_scenario, nav, eye_heights_m=HEIGHTS, min_score=1e4, workers=1
    )
    assert far.window(0).values.shape == (E, 0, 0)
    assert not far.solid_angle_sr.any() and far.solid_angle_sr.shape == (1, E, *nav.shape)
    assert far.score(0, 1.5).shape == nav.shape


def test_a_dense_grid_becomes_windows_and_round_trips_exactly(tmp_path: Path) -> None:
    sr = np.zeros((2, 2, 5, 7), dtype=np.float32)
    sr[0, 0, 1:3, 2:4] = 0.01
    sr[0, 1, 4, 6] = 0.02
    grid = VisibilityGrid(
        landmark_names=("a", "b"),
        eye_heights_m=np.array([1.0, 2.0]),
        solid_angle_sr=sr,
        origin_xy=(0.5, -1.0),
        resolution_m=0.5,
        backend="ray",
    )
    assert (grid.window("a").iy0, grid.window("a").ix0) == (1, 2)
    assert grid.window("a").values.shape == (2, 4, 5)
    assert grid.window("b").values.shape == (2, 0, 0)
    np.testing.assert_array_equal(grid.solid_angle_sr, sr)
    for compress in (True, False):
        path = tmp_path / f"g{compress}.npz"
        grid.save(path, compress=compress)
        back = VisibilityGrid.load(path)
        np.testing.assert_array_equal(back.solid_angle_sr, sr)
        assert (back.shape, back.origin_xy, back.resolution_m) == ((5, 7), (0.5, -1.0), 0.5)
    with pytest.raises(ValueError, match="outside the grid"):
        VisibilityGrid(
            landmark_names=("a",),
            eye_heights_m=np.array([1.0]),
            windows=[Window(iy0=4, ix0=0, values=np.ones((1, 2, 2), dtype=np.float32))],
            shape=(5, 7),
            origin_xy=(0.0, 0.0),
            resolution_m=1.0,
            backend="ray",
        )


def test_loads_read_each_landmark_on_demand(
    tmp_path: Path, two_landmarks_scenario: Scenario
) -> None:
    nav = build_navgrid(two_landmarks_scenario, resolution_m=0.8)
    vis = build_visibility_grid(two_landmarks_scenario, nav, eye_heights_m=[1.5], workers=1)
    path = tmp_path / "two.npz"
    vis.save(path, quantise=True)
    z = LazyNpz(path)
    back = VisibilityGrid.from_arrays(z, lazy=True)
    assert z.read == {"meta", "eye_heights_m", "windows"}  # no landmark read yet
    back.score("back", 1.5)
    assert z.read == {"meta", "eye_heights_m", "windows", "lm00001"}
    assert not z.is_mapped("lm00001")  # deflated: read, not mapped
    # re-saving a quantised grid keeps its codes
    again = tmp_path / "again.npz"
    back.save(again, quantise=True)
    with np.load(path) as a, np.load(again) as b:
        for name in ("lm00000", "lm00001", "windows"):
            np.testing.assert_array_equal(a[name], b[name])
    z.close()


def test_stored_files_are_memory_mapped_and_outlive_a_replace(
    tmp_path: Path, two_landmarks_scenario: Scenario
) -> None:
    nav = build_navgrid(two_landmarks_scenario, resolution_m=0.8)
    vis = build_visibility_grid(two_landmarks_scenario, nav, eye_heights_m=[1.5], workers=1)
    path = tmp_path / "g.npz"
    save_grids(path, Grids(navgrid=nav, visibility=vis), compress=False)
    grids = load_grids(path)
    w = grids.visibility.window(0)
    assert isinstance(w.values, np.memmap) and not w.values.flags.writeable
    # another process rebuilds the file meanwhile: the grid being read keeps its own file
    write_npz_atomic(path, {"x": np.zeros(3)}, compress=False)
    back = grids.visibility.solid_angle_sr  # landmark 1 is read only now
    np.testing.assert_allclose(
        back,
        vis.solid_angle_sr,
        rtol=quantise.MAX_RELATIVE_ERROR,
        atol=quantise.MAX_ABSOLUTE_ERROR_BELOW_MIN * VISIBILITY_UNIT_SR,
    )
    assert back[1].any()


def test_old_dense_cache_files_are_rebuilt(tmp_path: Path, wall_sign_scenario: Scenario) -> None:
    first = load_or_build_grids(wall_sign_scenario, cache_dir=tmp_path, workers=1)
    (path,) = tmp_path.iterdir()
    ny, nx = first.navgrid.shape
    meta = {"format": 2, "origin_xy": [0, 0], "resolution_m": 0.4, "floor_z": 0.0}
    write_npz_atomic(
        path,
        {
            "nav_meta": np.array(json.dumps(meta)),
            "nav_free": first.navgrid.free,
            "vis_solid_angle_sr": np.zeros((1, 2, ny, nx), dtype=np.float32),
        },
    )
    assert CACHE_FORMAT_VERSION == 3
    with pytest.raises(ValueError, match="cache format 2 is not 3"):
        load_grids(path)
    stamp = os.stat(path).st_mtime_ns
    again = load_or_build_grids(wall_sign_scenario, cache_dir=tmp_path, workers=1)
    assert os.stat(path).st_mtime_ns != stamp
    np.testing.assert_array_equal(again.visibility.solid_angle_sr, first.visibility.solid_angle_sr)


def test_the_planner_decides_alike_on_exact_and_quantised_grids(
    tmp_path: Path, wall_sign_scenario: Scenario
) -> None:
    res = wall_sign_scenario.spec.grid.resolution_m
    nav = build_navgrid(wall_sign_scenario, resolution_m=res)
    vis = build_visibility_grid(wall_sign_scenario, nav, eye_heights_m=HEIGHTS, workers=1)
    request = PlanRequest(
        guide=Point2(x=3.0, y=6.0),
        visitor=Point2(x=3.75, y=6.0),
        destination=Point2(x=11.0, y=1.0),
        landmarks=[LandmarkRequest(name="sign_a", route_duration_s=5.0, route_complexity=1)],
        guide_model=GuideModel(max_range_m=8.0),
    )
    results = []
    for grid in (vis, vis.quantise()):
        planner = Planner(wall_sign_scenario, cache_dir=tmp_path, workers=1)
        planner._grids[res] = Grids(navgrid=nav, visibility=grid)
        results.append(planner.plan(request.model_copy(deep=True)))
    a, b = results
    assert a.status == b.status == "ok", (a.reason, b.reason)
    assert (a.guide, a.visitor, a.landmark) == (b.guide, b.visitor, b.landmark)
    assert b.cost == pytest.approx(a.cost, rel=1e-3)
    assert a.states_explored == b.states_explored
