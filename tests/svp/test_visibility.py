"""Ray-cast visibility: accuracy against exact and brute-force references, occlusion by walls,
window sills and other landmarks, reach, interpolation between eye heights, storage."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from svp.errors import RequestError
from svp.models import VISIBILITY_UNIT_SR
from svp.navgrid import NavGrid, build_navgrid
from svp.raycast import NOTHING, OTHER_GEOMETRY, SceneRaycaster
from svp.scenario import Scenario, load_scenario
from svp.visibility import (
    BACKENDS,
    VisibilityGrid,
    build_visibility_grid,
    landmark_reach_m,
    views_within_reach,
)
from tests.svp.scenes import box, floor_box, make_scene, quad

HEIGHTS = (1.1, 1.5, 1.9)
SIGN_M = 0.15  # the smallest landmark the accuracy requirement names
SIGN_X, SIGN_Z = 10.0, 1.5


def triangles_solid_angle(eye: np.ndarray, triangles: np.ndarray) -> float:
    """Exact solid angle of triangles seen from eye (Van Oosterom & Strackee), summed."""
    a, b, c = (triangles[:, i] - eye for i in range(3))
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    num = np.einsum("ij,ij->i", a, np.cross(b, c))
    den = (
        la * lb * lc
        + np.einsum("ij,ij->i", a, b) * lc
        + np.einsum("ij,ij->i", a, c) * lb
        + np.einsum("ij,ij->i", b, c) * la
    )
    return float(np.abs(2.0 * np.arctan2(num, den)).sum())


def convex_solid_angle(eye: np.ndarray, mesh: trimesh.Trimesh) -> float:
    """Exact solid angle of a closed convex mesh: its faces turned towards the eye."""
    front = np.einsum("ij,ij->i", mesh.face_normals, mesh.triangles_center - eye) < 0
    return triangles_solid_angle(eye, mesh.triangles[front])


def surface_integral(
    caster: SceneRaycaster, eye: np.ndarray, sheet: trimesh.Trimesh, landmark: int, n: int = 400
) -> float:
    """Brute force over the landmark's surface instead of over directions: sum of
    dA cos / r^2 over an n x n sampling of a flat quad, each sample kept when a shadow ray from
    the eye reaches the landmark first."""
    p0, p1, _, p3 = np.asarray(sheet.vertices)
    t = (np.arange(n) + 0.5) / n
    U, V = np.meshgrid(t, t)
    pts = p0 + U.reshape(-1, 1) * (p1 - p0) + V.reshape(-1, 1) * (p3 - p0)
    normal = np.cross(p1 - p0, p3 - p0)
    area = float(np.linalg.norm(normal))
    normal /= area
    v = pts - eye
    r = np.linalg.norm(v, axis=1)
    seen = caster.first_hit_landmarks(np.repeat(eye[None], len(pts), axis=0), v / r[:, None])
    w = np.abs(v @ normal) / r**3 * (area / (n * n))
    return float(w[seen[:, landmark]].sum())


@pytest.fixture(scope="module")
def sign_scene(tmp_path_factory: pytest.TempPathFactory) -> Scenario:
    """A flat 0.15 m square sign at x = 10 facing -x, a post at x = 5 whose edge is y = 0, and
    a 7 x 3 m shop front at x = 10 beside them."""
    h = SIGN_M / 2.0
    sheet = quad(
        [
            (SIGN_X, -h, SIGN_Z - h),
            (SIGN_X, h, SIGN_Z - h),
            (SIGN_X, h, SIGN_Z + h),
            (SIGN_X, -h, SIGN_Z + h),
        ]
    )
    root = make_scene(
        tmp_path_factory.mktemp("sign"),
        boxes=[
            floor_box(-1.0, -12.0, 12.0, 12.0),
            box("Post", (4.98, -1.0, 0.0), (5.02, 0.0, 2.5)),
            box("Shop", (10.0, 3.0, 0.0), (10.3, 10.0, 3.0)),
        ],
        meshes={"Sign": sheet},
        landmarks={"sign": ["Sign"], "shop": ["Shop"]},
        name="sign",
    )
    return load_scenario(root)


@pytest.fixture(scope="module")
def sign_caster(sign_scene: Scenario) -> SceneRaycaster:
    return SceneRaycaster(sign_scene)


@pytest.mark.parametrize("rays", [1024, 2048])
def test_small_sign_from_10m_within_3_percent_of_exact(
    sign_scene: Scenario, sign_caster: SceneRaycaster, rays: int
) -> None:
    tris = sign_scene.landmark("sign").mesh.triangles
    worst = 0.0
    for angle_deg in np.linspace(-70.0, 70.0, 15):
        a = math.radians(angle_deg)
        for eye_z in HEIGHTS:
            # from the east side of the post: nothing in the way
            eye = np.array([SIGN_X - 10.0 * math.cos(a), 10.0 * abs(math.sin(a)) + 0.2, eye_z])
            exact = triangles_solid_angle(eye, tris)
            got = sign_caster.landmark_solid_angle(eye, 0, rays=rays)
            worst = max(worst, abs(got / exact - 1.0))
    assert worst < 0.03


def test_partly_hidden_sign_within_3_percent_of_brute_force(
    sign_scene: Scenario, sign_caster: SceneRaycaster
) -> None:
    sheet = sign_scene.landmark("sign").mesh
    exact_unoccluded = triangles_solid_angle(np.array([0.0, 0.0, SIGN_Z]), sheet.triangles)
    for eye_y, hidden in ((0.05, 1 / 6), (0.0, 1 / 2), (-0.05, 5 / 6)):
        eye = np.array([0.0, eye_y, SIGN_Z])
        reference = surface_integral(sign_caster, eye, sheet, 0)
        # the post hides the expected share of the sign
        assert reference / exact_unoccluded == pytest.approx(1.0 - hidden, abs=0.02)
        for rays in (1024, 2048):
            got = sign_caster.landmark_solid_angle(eye, 0, rays=rays)
            assert got == pytest.approx(reference, rel=0.03)
        dense = sign_caster.landmark_solid_angle(eye, 0, rays=65536)
        assert dense == pytest.approx(reference, rel=0.01)


def test_shop_front_within_3_percent_of_exact(
    sign_scene: Scenario, sign_caster: SceneRaycaster
) -> None:
    shop = sign_scene.landmark("shop").mesh
    for eye in ([5.0, 6.5, 1.5], [2.0, 0.5, 1.1], [9.0, 2.0, 1.9], [0.0, 11.0, 1.5]):
        e = np.asarray(eye)
        exact = convex_solid_angle(e, shop)
        assert sign_caster.landmark_solid_angle(e, 1, rays=1024) == pytest.approx(exact, rel=0.03)


def test_eye_inside_the_bounding_sphere_uses_the_whole_sphere(
    sign_scene: Scenario, sign_caster: SceneRaycaster
) -> None:
    shop = sign_scene.landmark("shop").mesh
    eye = np.array([9.5, 6.5, 1.5])  # 0.5 m in front of the shop front, inside its sphere
    exact = convex_solid_angle(eye, shop)
    assert exact > 2.0  # most of a hemisphere
    assert sign_caster.landmark_solid_angle(eye, 1, rays=8192) == pytest.approx(exact, rel=0.03)


def test_first_hit_group_codes(sign_caster: SceneRaycaster) -> None:
    eye = np.array([[0.0, 0.05, SIGN_Z]] * 4)
    dirs = np.array(
        [
            [1.0, 0.0, 0.0],  # the sign, past the post's edge
            [1.0, -0.2, 0.0],  # the post
            [0.0, 0.0, 1.0],  # the sky
            [0.0, 0.0, -1.0],  # the floor
        ]
    )
    groups = sign_caster.first_hit_group(eye, dirs)
    assert groups[1:].tolist() == [OTHER_GEOMETRY, NOTHING, OTHER_GEOMETRY]
    # the sign's faces form a group of the sign alone
    assert (
        sign_caster.members(groups).tolist()
        == [[True, False], [False, False]] + [[False, False]] * 2
    )


def test_grid_values_are_the_ray_casters(sign_scene: Scenario, sign_caster: SceneRaycaster) -> None:
    nav = build_navgrid(sign_scene, resolution_m=0.8)
    vis = build_visibility_grid(sign_scene, nav, eye_heights_m=[1.5], min_score=0.0, workers=1)
    X, Y = nav.centers()
    iys, ixs = np.nonzero(nav.free)
    pick = np.linspace(0, len(iys) - 1, 25).astype(int)
    eyes = np.stack([X[iys[pick], ixs[pick]], Y[iys[pick], ixs[pick]], np.full(25, 1.5)], axis=1)
    for lm in (0, 1):
        expected = sign_caster.landmark_solid_angles(eyes, lm, rays=1024)
        got = vis.solid_angle(lm, 1.5)[iys[pick], ixs[pick]]
        np.testing.assert_allclose(got, expected, rtol=1e-6, atol=1e-9)
    assert vis.backend == "ray"
    assert vis.origin_xy == nav.origin_xy and vis.resolution_m == nav.resolution_m


def _grid(scenario: Scenario, **kwargs: object) -> tuple[NavGrid, VisibilityGrid]:
    nav = build_navgrid(scenario, resolution_m=0.4)
    vis = build_visibility_grid(scenario, nav, eye_heights_m=HEIGHTS, workers=1, **kwargs)  # type: ignore[arg-type]
    return nav, vis


@pytest.fixture(scope="module")
def wall_sign_grids(wall_sign_scenario: Scenario) -> tuple[NavGrid, VisibilityGrid]:
    return _grid(wall_sign_scenario)


def test_wall_hides_the_sign(wall_sign_grids: tuple[NavGrid, VisibilityGrid]) -> None:
    nav, vis = wall_sign_grids
    score = vis.score("sign_a", 1.5)
    behind = nav.cell_of(2.2, 1.4)
    in_front = nav.cell_of(9.0, 1.4)
    past_the_wall_end = nav.cell_of(2.2, 6.6)
    assert score[behind] == 0.0
    assert score[in_front] > 1.0
    assert score[past_the_wall_end] > 0.05
    # every cell west of the wall and south of its line of sight is hidden
    X, Y = nav.centers()
    shadow = nav.free & (X < 5.5) & (Y < 2.5)
    assert shadow.sum() > 20 and np.all(score[shadow] == 0.0)
    # blocked cells hold nothing
    assert np.all(vis.solid_angle_sr[:, :, ~nav.free] == 0.0)


def test_window_sill_hides_from_a_child_not_from_an_adult(window_scenario: Scenario) -> None:
    nav, vis = _grid(window_scenario)
    eye = nav.cell_of(3.0, 4.2)
    assert eye is not None and nav.free[eye]
    assert vis.score("bed", 1.1)[eye] == 0.0
    assert vis.score("bed", 1.5)[eye] > 0.1
    assert vis.score("bed", 1.9)[eye] > vis.score("bed", 1.5)[eye]
    # interpolated eye heights: linear between the two layers around them, refused outside
    # (a 0.5 m eye sees less than a 1.1 m one here: clamping would claim it sees as much)
    s11, s15, s19 = (vis.solid_angle("bed", h)[eye] for h in HEIGHTS)
    assert vis.solid_angle("bed", 1.3)[eye] == pytest.approx(0.5 * (s11 + s15))
    assert vis.solid_angle("bed", 1.8)[eye] == pytest.approx(0.25 * s15 + 0.75 * s19)
    for outside in (0.5, 2.4):
        assert not vis.covers(outside)
        with pytest.raises(RequestError, match=f"eye height {outside:g} m is outside"):
            vis.solid_angle("bed", outside)
    whole = vis.solid_angle(0, 1.6)
    assert whole.shape == nav.shape
    assert vis.score(0, 1.6) == pytest.approx(whole / VISIBILITY_UNIT_SR)


def test_other_landmarks_occlude(two_landmarks_scenario: Scenario) -> None:
    nav, vis = _grid(two_landmarks_scenario)
    front = two_landmarks_scenario.landmark("front").mesh
    back = two_landmarks_scenario.landmark("back").mesh
    cell = nav.cell_of(3.0, 4.2)
    assert cell is not None
    eye = np.array([*nav.center_of(*cell), 1.5])
    unoccluded_back = convex_solid_angle(eye, back)
    got_back = vis.solid_angle("back", 1.5)[cell]
    # from the west only the back box's x = 9 face shows; brute force over it, shadow rays
    # letting the front cube hide what it covers
    face = quad([(9.0, 3.0, 0.5), (9.0, 5.0, 0.5), (9.0, 5.0, 2.5), (9.0, 3.0, 2.5)])
    caster = SceneRaycaster(two_landmarks_scenario)
    reference = surface_integral(caster, eye, face, 1)
    assert got_back == pytest.approx(reference, rel=0.03)
    assert got_back < 0.8 * unoccluded_back
    assert vis.solid_angle("front", 1.5)[cell] == pytest.approx(
        convex_solid_angle(eye, front), rel=0.03
    )
    # seen from the side, nothing stands in front of the back box
    side = nav.cell_of(9.2, 7.0)
    assert side is not None
    side_eye = np.array([*nav.center_of(*side), 1.5])
    assert vis.solid_angle("back", 1.5)[side] == pytest.approx(
        convex_solid_angle(side_eye, back), rel=0.03
    )


def test_cells_beyond_a_landmarks_reach_hold_zero(wall_sign_scenario: Scenario) -> None:
    nav, vis = _grid(wall_sign_scenario, min_score=0.5)
    sign = wall_sign_scenario.landmark("sign_a").mesh
    reach = landmark_reach_m(sign, min_score=0.5)
    assert 5.0 < reach < 8.0  # a 1 x 0.6 m sign
    X, Y = nav.centers()
    lo, hi = sign.bounds
    dx = np.maximum(np.maximum(lo[0] - X, X - hi[0]), 0.0)
    dy = np.maximum(np.maximum(lo[1] - Y, Y - hi[1]), 0.0)
    far = nav.free & (np.hypot(dx, dy) > reach + 0.5)
    near = nav.free & (np.hypot(dx, dy) < reach - 1.0) & (X > 6.5)
    assert far.any() and near.any()
    sa = vis.solid_angle("sign_a", 1.5)
    assert np.all(sa[far] == 0.0)
    assert np.all(sa[near] > 0.0)
    # nothing cut off could have reached the threshold: the bound holds on every cell
    full_nav, full = _grid(wall_sign_scenario, min_score=0.0)
    assert np.all(full.score("sign_a", 1.5)[far] < 0.5)
    # the views cast are those within reach
    cast = views_within_reach(wall_sign_scenario, nav, eye_heights_m=HEIGHTS, min_score=0.5)
    every = views_within_reach(wall_sign_scenario, nav, eye_heights_m=HEIGHTS, min_score=0.0)
    assert every == len(HEIGHTS) * int(nav.free.sum())
    assert int((vis.solid_angle_sr > 0).sum()) <= cast < every - len(HEIGHTS) * int(far.sum()) + 1


def test_reach_bound_exceeds_every_solid_angle(sign_scene: Scenario) -> None:
    """A/d^2 with A the largest projected area bounds what the ray caster measures."""
    caster = SceneRaycaster(sign_scene)
    shop = sign_scene.landmark("shop").mesh
    area = landmark_reach_m(shop, min_score=1.0) ** 2 * VISIBILITY_UNIT_SR
    assert 21.0 <= area <= 21.0 * 1.1  # 7 x 3 m is its largest face
    lo, hi = shop.bounds
    rng = np.random.default_rng(3)
    eyes = np.column_stack(
        [rng.uniform(-1, 9.5, 40), rng.uniform(-12, 12, 40), rng.uniform(1.0, 2.0, 40)]
    )
    d = np.linalg.norm(np.maximum(np.maximum(lo - eyes, eyes - hi), 0.0), axis=1)
    sa = caster.landmark_solid_angles(eyes, 1, rays=1024)
    assert np.all(sa <= area / d**2)


def test_two_workers_give_the_same_grid(
    wall_sign_scenario: Scenario, wall_sign_grids: tuple[NavGrid, VisibilityGrid]
) -> None:
    nav, one = wall_sign_grids
    two = build_visibility_grid(wall_sign_scenario, nav, eye_heights_m=HEIGHTS, workers=2)
    np.testing.assert_array_equal(two.solid_angle_sr, one.solid_angle_sr)


def test_save_load_round_trip(
    tmp_path: Path, wall_sign_grids: tuple[NavGrid, VisibilityGrid]
) -> None:
    _, vis = wall_sign_grids
    path = tmp_path / "vis.npz"
    vis.save(path)
    back = VisibilityGrid.load(path)
    assert back.landmark_names == vis.landmark_names
    np.testing.assert_array_equal(back.eye_heights_m, vis.eye_heights_m)
    np.testing.assert_array_equal(back.solid_angle_sr, vis.solid_angle_sr)
    assert back.solid_angle_sr.dtype == np.float32
    assert (back.origin_xy, back.resolution_m, back.backend) == (
        vis.origin_xy,
        vis.resolution_m,
        vis.backend,
    )
    assert [p.name for p in tmp_path.iterdir()] == ["vis.npz"]  # no temporary left behind


def test_unknown_landmarks_are_request_errors(
    wall_sign_grids: tuple[NavGrid, VisibilityGrid],
) -> None:
    _, vis = wall_sign_grids
    assert vis.index("sign_a") == 0
    with pytest.raises(RequestError, match="'shop_z'"):
        vis.index("shop_z")
    with pytest.raises(RequestError, match="'shop_z'"):
        vis.score("shop_z", 1.5)
    with pytest.raises(RequestError, match="index 3"):
        vis.solid_angle(3, 1.5)
    with pytest.raises(RequestError, match="eye height"):
        vis.solid_angle(0, float("nan"))


def test_bad_build_arguments(wall_sign_scenario: Scenario, wall_sign_grids: tuple) -> None:
    nav, _ = wall_sign_grids
    with pytest.raises(ValueError, match="increasing"):
        build_visibility_grid(wall_sign_scenario, nav, eye_heights_m=[1.5, 1.1])
    with pytest.raises(ValueError, match="non-empty"):
        build_visibility_grid(wall_sign_scenario, nav, eye_heights_m=[])


def test_ray_backend_is_registered() -> None:
    assert BACKENDS["ray"] is build_visibility_grid
