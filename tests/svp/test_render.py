"""The render backend: exact pixel solid angles, occlusion, face culling, agreement with rays."""

from __future__ import annotations

import math
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import trimesh

from svp import offscreen, render
from svp.cache import load_or_build_grids
from svp.errors import SvpError
from svp.models import (
    VISIBILITY_UNIT_SR,
    LandmarkRequest,
    PlannerParams,
    PlanRequest,
    Point2,
)
from svp.navgrid import build_navgrid
from svp.offscreen import RenderUnavailableError
from svp.planner import Planner
from svp.raycast import SceneRaycaster
from svp.render import (
    CubeMapRenderer,
    SceneArrays,
    build_render_visibility_grid,
    face_solid_angles_sr,
)
from svp.scenario import FaceLandmarks, load_scenario
from svp.visibility import BACKENDS, build_visibility_grid
from tests.svp.egl import needs_egl
from tests.svp.scenes import box, floor_box, make_scene, sign, wall_with_door


def _arrays(occluders: list[trimesh.Trimesh], landmarks: list[trimesh.Trimesh]) -> SceneArrays:
    """A scene from occluder meshes and landmark meshes (landmark i is the i-th)."""
    meshes = occluders + landmarks
    owner = [np.full(len(m.faces), -1) for m in occluders]
    owner += [np.full(len(m.faces), i) for i, m in enumerate(landmarks)]
    merged = trimesh.util.concatenate(meshes)
    assert isinstance(merged, trimesh.Trimesh)
    return SceneArrays.from_mesh(
        mesh=merged, face_landmarks=FaceLandmarks.single(np.concatenate(owner), len(landmarks))
    )


def _room() -> trimesh.Trimesh:
    return trimesh.creation.box(bounds=[[-12.0, -12.0, -1.0], [12.0, 12.0, 6.0]])


def _panel(center: tuple[float, float, float], size: tuple[float, float, float]) -> trimesh.Trimesh:
    c, s = np.asarray(center, dtype=float), np.asarray(size, dtype=float) / 2.0
    return trimesh.creation.box(bounds=[c - s, c + s])


def test_pixel_solid_angles_cover_the_whole_sphere() -> None:
    for px in (2, 16, 256):
        w = face_solid_angles_sr(px)
        assert w.shape == (px, px)
        assert (w > 0).all()
        assert 6.0 * w.sum() == pytest.approx(4.0 * math.pi, rel=1e-12)
        assert np.allclose(w, w[::-1, :]) and np.allclose(w, w.T)
    # 24 equal quarter-faces; and the centre pixels subtend more than the corner ones
    assert face_solid_angles_sr(2) == pytest.approx(np.full((2, 2), math.pi / 6.0))
    w = face_solid_angles_sr(16)
    assert w[8, 8] > 4.0 * w[0, 0]


@needs_egl
def test_sphere_measures_its_exact_cone() -> None:
    """A sphere of radius r at distance d subtends 2π(1 − √(1 − r²/d²)), in any direction."""
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.5)
    eye = np.array([0.0, 0.0, 1.5])
    # on a face axis, on a face edge and near a cube corner: several faces share the sphere
    for offset in ((3.0, 0.0, 0.0), (2.2, 2.2, 0.0), (1.8, -1.8, 1.8)):
        s = sphere.copy()
        s.apply_translation(eye + np.asarray(offset))
        renderer = CubeMapRenderer(arrays=_arrays([_room()], [s]), face_px=256)
        d = float(np.linalg.norm(offset))
        exact = 2.0 * math.pi * (1.0 - math.sqrt(1.0 - 0.25 / d**2))
        # the icosphere is inscribed in the sphere: slightly smaller (0.3 % at 4 subdivisions)
        assert renderer.solid_angles_sr(eye)[0] == pytest.approx(exact, rel=0.01)


@needs_egl
def test_small_distant_landmarks_are_measured_on_magnified_tiles() -> None:
    """A 0.6 m ball at 6 m (a score of 0.26) covers some 30 pixels of a 128 px face: the
    magnified tile measures it within 0.5 % (a plain face: 5 % off in the first case)."""
    eye = np.array([0.0, 0.0, 1.5])
    ball = trimesh.creation.icosphere(subdivisions=4, radius=0.3)
    # off a face's axis, and across the edge between two faces (a tile on each)
    for direction in ((1.0, 0.13, 0.07), (1.0, 1.0, 0.05)):
        d = np.asarray(direction) / np.linalg.norm(direction)
        b = ball.copy()
        b.apply_translation(eye + 6.0 * d)
        renderer = CubeMapRenderer(arrays=_arrays([_room()], [b]), face_px=128)
        exact = 2.0 * math.pi * (1.0 - math.sqrt(1.0 - 0.3**2 / 6.0**2))
        assert renderer.solid_angles_sr(eye)[0] == pytest.approx(exact, rel=0.005)
        assert renderer.tiles_rendered >= 1


@needs_egl
def test_walls_occlude_from_both_sides_and_in_part() -> None:
    eye = np.array([0.0, 0.0, 1.5])
    panel = _panel((4.0, 0.0, 1.5), (0.02, 1.0, 1.0))
    free_view = CubeMapRenderer(arrays=_arrays([_room()], [panel]))
    seen = free_view.solid_angles_sr(eye)[0]
    assert seen == pytest.approx(1.0 / 16.0, rel=0.03)  # about A / d² for a small panel

    wall = trimesh.creation.box(bounds=[[2.0, -3.0, 0.0], [2.1, 3.0, 3.0]])
    wall.invert()  # normals facing away from the eye: back faces must occlude too
    hidden = CubeMapRenderer(arrays=_arrays([_room(), wall], [panel]))
    assert hidden.solid_angles_sr(eye)[0] == 0.0

    # a low wall whose top is at eye height hides the panel's lower half
    low = trimesh.creation.box(bounds=[[2.0, -3.0, 0.0], [2.1, 3.0, 1.5]])
    half = CubeMapRenderer(arrays=_arrays([_room(), low], [panel]))
    assert half.solid_angles_sr(eye)[0] == pytest.approx(seen / 2.0, rel=0.05)


@needs_egl
def test_other_landmarks_occlude_and_only_touched_faces_are_rendered() -> None:
    eye = np.array([0.0, 0.0, 1.5])
    far = _panel((6.0, 0.0, 1.5), (0.02, 0.6, 0.6))
    near = _panel((3.0, 0.0, 1.5), (0.02, 1.2, 1.2))  # covers the far one entirely
    diagonal = _panel((3.0, 3.0, 1.5), (0.3, 0.3, 0.3))
    renderer = CubeMapRenderer(
        arrays=_arrays([_room()], [far, near, diagonal]), face_px=64, refine_below_px=0
    )
    sr = renderer.solid_angles_sr(eye, measure=np.array([True, True, False]))
    assert sr[0] == 0.0 and sr[1] > 0.1 and sr[2] == 0.0
    assert renderer.views_rendered == 1  # both measured panels lie on the +x face only
    renderer.views_rendered = 0
    renderer.solid_angles_sr(eye, measure=np.array([False, False, True]))
    assert renderer.views_rendered == 2  # on the edge between the +x and +y faces
    renderer.views_rendered = 0
    assert not renderer.solid_angles_sr(eye, measure=np.zeros(3, dtype=bool)).any()
    assert renderer.views_rendered == 0


def _scene(tmp_path: Path, *, eye_heights_m: tuple[float, ...] = (1.1, 1.5, 1.9)) -> Path:
    return make_scene(
        tmp_path,
        boxes=[
            floor_box(0.0, 0.0, 10.0, 8.0),
            *wall_with_door("Wall", x=5.0, y0=0.0, y1=8.0, door_y0=3.0, door_y1=4.2),
            sign("SignA", center=(9.5, 4.0, 2.0), size=(0.05, 0.8, 0.6)),
            sign("SignB", center=(3.0, 7.8, 1.6), size=(1.5, 0.05, 0.8)),
            box("Pillar", (2.0, 3.0, 0.0), (2.4, 3.4, 2.5)),
        ],
        landmarks={"sign_a": ["SignA"], "sign_b": ["SignB"]},
        resolution_m=0.6,
        eye_heights_m=eye_heights_m,
    )


@needs_egl
def test_render_and_ray_backends_agree(tmp_path: Path) -> None:
    """Measured on this scene (0.6 m cells, 256 px faces with magnified tiles, 4096 rays):
    total within 0.05 %; per cell where the score > 0.2, median 0.5 %, 95th percentile 2.4 %,
    worst 3.5 % (the rays' own noise is about 1 %). The bounds below leave a margin."""
    scenario = load_scenario(_scene(tmp_path))
    nav = build_navgrid(scenario, resolution_m=0.6)
    heights = [1.2, 1.7]
    ray = build_visibility_grid(
        scenario, nav, eye_heights_m=heights, rays_per_landmark=4096, workers=1
    )
    ren = build_render_visibility_grid(scenario, nav, eye_heights_m=heights, workers=1)
    assert ren.backend == "render" and ren.landmark_names == ray.landmark_names
    assert ren.solid_angle_sr.shape == ray.solid_angle_sr.shape
    assert ren.solid_angle_sr.dtype == np.float32
    assert (ren.solid_angle_sr[:, :, ~nav.free] == 0).all()
    a = ray.solid_angle_sr.astype(np.float64)
    b = ren.solid_angle_sr.astype(np.float64)
    for li in range(len(scenario.landmarks)):
        assert abs(b[li].sum() - a[li].sum()) / a[li].sum() < 0.01
        seen = a[li] / VISIBILITY_UNIT_SR > 0.2
        assert seen.sum() > 50
        rel = np.abs(b[li][seen] - a[li][seen]) / a[li][seen]
        assert np.median(rel) < 0.015
        assert np.percentile(rel, 95) < 0.05
        assert rel.max() < 0.08
        # both see the same cells: the door and the pillar cast the same shadows
        assert not ((b[li] == 0) & seen).any()


@needs_egl
def test_cache_and_planner_take_the_render_backend(tmp_path: Path) -> None:
    scenario = load_scenario(_scene(tmp_path, eye_heights_m=(1.5,)))
    request = PlanRequest(
        guide=Point2(x=6.5, y=1.0),
        visitor=Point2(x=7.1, y=1.6),
        destination=Point2(x=9.0, y=7.0),
        landmarks=[
            LandmarkRequest(name="sign_a", route_duration_s=5.0),
            LandmarkRequest(name="sign_b", route_duration_s=5.0),
        ],
        params=PlannerParams(resolution_m=0.6),
    )
    result = Planner(scenario, backend="render", cache_dir=tmp_path).plan(request)
    assert result.status == "ok", result.reason
    assert result.landmark == "sign_a"  # sign_b is behind the wall

    assert BACKENDS["render"] is build_render_visibility_grid
    grids = load_or_build_grids(scenario, resolution_m=0.6, backend="render", cache_dir=tmp_path)
    assert grids.visibility.backend == "render"
    # sign_a (on the far wall) is seen from everywhere in its room, and from the other room
    # only through the door
    score = grids.visibility.score("sign_a", 1.5)
    nav = grids.navgrid
    X, _ = nav.centers()
    assert (score[(X > 6.0) & nav.free] > 0.05).all()
    assert score[nav.cell_of(1.5, 7.5)] == 0.0
    assert score[nav.cell_of(1.5, 3.6)] > 0.05


@needs_egl
def test_worker_processes_give_the_same_grid(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = load_scenario(_scene(tmp_path))
    nav = build_navgrid(scenario, resolution_m=1.0)
    alone = build_render_visibility_grid(scenario, nav, eye_heights_m=[1.5], workers=1, face_px=64)
    monkeypatch.setattr(render, "MIN_VIEWPOINTS_PER_WORKER", 10)  # a pool even for 50 cells
    pooled = build_render_visibility_grid(scenario, nav, eye_heights_m=[1.5], workers=2, face_px=64)
    assert alone.solid_angle_sr.any()
    assert np.array_equal(alone.solid_angle_sr, pooled.solid_angle_sr)
    # and both equal a renderer in this process, eye by eye
    renderer = CubeMapRenderer(arrays=SceneArrays.from_scenario(scenario), face_px=64)
    X, Y = nav.centers()
    iy, ix = np.nonzero(nav.free)
    for k in range(0, len(iy), 7):
        eye = np.array([X[iy[k], ix[k]], Y[iy[k], ix[k]], nav.floor_z + 1.5])
        here = renderer.solid_angles_sr(eye, measure=alone.solid_angle_sr[:, 0, iy[k], ix[k]] > 0)
        assert np.allclose(here, alone.solid_angle_sr[:, 0, iy[k], ix[k]], rtol=1e-6, atol=0.0)


@needs_egl
def test_building_a_render_grid_leaves_no_gl_in_the_caller(tmp_path: Path) -> None:
    """The planner's process (the guide agent's) never hosts OpenGL: workers render."""
    scene = _scene(tmp_path)
    script = (
        "import sys\n"
        "from svp.cache import load_or_build_grids\n"
        "from svp.scenario import load_scenario\n"
        f"grids = load_or_build_grids(load_scenario({str(scene)!r}), resolution_m=1.5, "
        f"backend='render', cache_dir={str(tmp_path / 'cache')!r})\n"
        "assert grids.visibility.solid_angle_sr.any()\n"
        "print(sorted(m for m in ('OpenGL', 'pyrender') if m in sys.modules))\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip().splitlines()[-1] == "[]"


def _die_in_chunk(job: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    os._exit(3)  # as a GL driver's abort would end the worker


@needs_egl
def test_a_render_worker_that_dies_fails_the_build_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario = load_scenario(_scene(tmp_path))
    nav = build_navgrid(scenario, resolution_m=1.5)
    monkeypatch.setattr(render, "_worker_chunk", _die_in_chunk)
    with pytest.raises(render.RenderWorkerDiedError) as err:
        build_render_visibility_grid(scenario, nav, eye_heights_m=[1.5], face_px=16)
    assert "\n" not in str(err.value)
    assert str(err.value).startswith("a render worker process died while rendering visibility")
    assert isinstance(err.value, SvpError)  # the planner's callers answer it as an error


@pytest.fixture
def without_egl(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The EGL probe's interpreter finds a pyrender that cannot load libEGL, as on a machine
    without the EGL packages; the real answer is asked again afterwards."""
    fake = tmp_path / "no_egl"
    (fake / "pyrender").mkdir(parents=True)
    (fake / "pyrender" / "__init__.py").write_text(
        "raise ImportError('libEGL.so.1: cannot open shared object file')\n"
    )
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(fake), *sys.path]))
    offscreen.egl_status.cache_clear()
    yield
    offscreen.egl_status.cache_clear()


def test_missing_egl_is_one_clear_line_and_rays_still_work(
    tmp_path: Path, without_egl: None
) -> None:
    problem = offscreen.egl_status()
    assert problem is not None and "libEGL.so.1" in problem
    scenario = load_scenario(_scene(tmp_path))
    with pytest.raises(RenderUnavailableError) as err:
        load_or_build_grids(scenario, resolution_m=1.5, backend="render", cache_dir=tmp_path)
    message = str(err.value)
    assert message.startswith("render backend needs EGL: apt-get install libegl1 libegl-mesa0")
    assert "\n" not in message
    grids = load_or_build_grids(scenario, resolution_m=1.5, backend="ray", cache_dir=tmp_path)
    assert grids.visibility.backend == "ray"


def test_bad_arguments_are_refused(tmp_path: Path) -> None:
    scenario = load_scenario(_scene(tmp_path))
    nav = build_navgrid(scenario, resolution_m=1.5)
    with pytest.raises(ValueError, match="strictly increasing"):
        build_render_visibility_grid(scenario, nav, eye_heights_m=[1.5, 1.2])
    with pytest.raises(ValueError, match="face_px"):
        build_render_visibility_grid(scenario, nav, eye_heights_m=[1.5], face_px=1)
    with pytest.raises(ValueError, match="workers"):
        build_render_visibility_grid(scenario, nav, eye_heights_m=[1.5], workers=0)


def _rectangle_sr(depth_m: float, y: tuple[float, float], z: tuple[float, float]) -> float:
    """Exact solid angle of a rectangle [y0, y1] x [z0, z1] in a plane ``depth_m`` ahead of the
    eye, facing it (the eye at y = z = 0): atan(ab / (d·√(d² + a² + b²))) for a corner at the
    foot of the perpendicular, signed sums for the others."""

    def corner(a: float, b: float) -> float:
        return math.atan2(a * b, depth_m * math.sqrt(depth_m**2 + a * a + b * b))

    (y0, y1), (z0, z1) = y, z
    return corner(y1, z1) - corner(y0, z1) - corner(y1, z0) + corner(y0, z0)


def _shared_panels_scene(tmp_path: Path) -> Path:
    """Two door panels 6 m east of the eyes (y 0..5, z 1.5) at x 6: ``door_1`` and ``door_2``,
    the group landmark ``door_?`` naming both (by pattern) and ``door_1_and_sign`` sharing
    door 1 with a sign above it: every panel belongs to two or three landmarks."""
    return make_scene(
        tmp_path,
        boxes=[
            floor_box(-1.0, -3.0, 8.0, 3.0),
            sign("Door1", center=(6.0, -0.35, 1.5), size=(0.02, 0.5, 0.6)),
            sign("Door2", center=(6.0, 0.35, 1.5), size=(0.02, 0.5, 0.6)),
            sign("Sign", center=(6.0, -0.35, 2.1), size=(0.02, 0.5, 0.3)),
            box("Post", (2.9, -2.0, 0.0), (3.1, -1.8, 2.5)),  # an occluder nobody names
        ],
        landmarks={
            "door_1": ["Door1"],
            "door_2": ["Door2"],
            "door_?": ["Door?"],
            "door_1_and_sign": ["Door1", "Sign"],
        },
        name="shared",
    )


@needs_egl
@pytest.mark.parametrize(
    ("face_px", "refine_below_px", "rel"),
    # measured: plain 256 px faces 3.6 % off at worst, 128 px ones with tiles 0.9 %
    [(256, 0, 0.05), (128, render.REFINE_BELOW_PX, 0.015)],
)
def test_a_face_shared_by_several_landmarks_counts_for_each(
    tmp_path: Path, face_px: int, refine_below_px: int, rel: float
) -> None:
    """docs/interfaces.md: a pixel on a face of several landmarks counts for every one of them. A
    group landmark measures the sum of its members, and each member its exact rectangle (with
    one owner per face, the members read 0: the last landmark took the faces)."""
    scenario = load_scenario(_shared_panels_scene(tmp_path))
    names = [lm.name for lm in scenario.landmarks]
    d1, d2, group, d1_sign = (
        names.index(n) for n in ("door_1", "door_2", "door_?", "door_1_and_sign")
    )
    assert scenario.face_landmarks.groups.shape == (3, 4)  # {d1, ?, d1_sign}, {d2, ?}, {d1_sign}
    renderer = CubeMapRenderer(
        arrays=SceneArrays.from_scenario(scenario),
        face_px=face_px,
        refine_below_px=refine_below_px,
    )
    caster = SceneRaycaster(scenario)
    eyes = np.array([[0.0, 0.0, 1.5], [0.5, 0.9, 1.2]])
    for eye in eyes:
        sr = renderer.solid_angles_sr(eye)
        depth = 6.0 - 0.01 - eye[0]  # the panels' front faces
        rect = {
            "door_1": ((-0.6, -0.1), (1.2, 1.8)),
            "door_2": ((0.1, 0.6), (1.2, 1.8)),
            "sign": ((-0.6, -0.1), (1.95, 2.25)),
        }
        exact = {
            k: _rectangle_sr(depth, (y0 - eye[1], y1 - eye[1]), (z0 - eye[2], z1 - eye[2]))
            for k, ((y0, y1), (z0, z1)) in rect.items()
        }
        assert sr[d1] == pytest.approx(exact["door_1"], rel=rel)
        assert sr[d2] == pytest.approx(exact["door_2"], rel=rel)
        # the same pixels (without tiles), or each on its own tile
        assert sr[group] == pytest.approx(
            sr[d1] + sr[d2], rel=1e-9 if not refine_below_px else 0.01
        )
        assert sr[d1_sign] == pytest.approx(exact["door_1"] + exact["sign"], rel=rel)
        # the ray backend counts the shared faces the same way
        for li in (d1, d2, group, d1_sign):
            rays = caster.landmark_solid_angles(eye[None], li, rays=16384)[0]
            assert sr[li] == pytest.approx(rays, rel=rel + 0.01)
    if refine_below_px:
        assert renderer.tiles_rendered >= 4  # each landmark, shared faces and all, on a tile


@needs_egl
def test_landmark_mask_holds_the_landmark_s_own_faces_whatever_their_group(
    tmp_path: Path,
) -> None:
    scenario = load_scenario(_shared_panels_scene(tmp_path))
    names = [lm.name for lm in scenario.landmarks]
    seg = render.SegmentationRenderer(
        arrays=SceneArrays.from_scenario(scenario), width_px=96, height_px=64, yfov_rad=0.4
    )
    pose = offscreen.camera_pose(
        np.array([0.0, 0.0, 1.65]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    )
    masks = {n: seg.render_landmark_mask(pose, names.index(n)) for n in names}
    codes = seg.render_groups(pose)
    members = seg.members(codes)
    for n in names:
        assert masks[n].any()
        assert np.array_equal(masks[n], members[..., names.index(n)])  # solo and full map agree
    assert not (masks["door_1"] & masks["door_2"]).any()
    assert np.array_equal(masks["door_?"], masks["door_1"] | masks["door_2"])
    assert (masks["door_1_and_sign"] & ~masks["door_1"]).any()  # the sign above
    assert np.array_equal(masks["door_1_and_sign"] & masks["door_?"], masks["door_1"])
    # a body in front hides the landmark in that render only
    body = trimesh.creation.cylinder(radius=0.3, height=2.0)
    body.apply_translation([3.0, -0.35, 1.0])
    hidden = seg.render_landmark_mask(pose, names.index("door_1"), occluders=[body])
    assert hidden.sum() < 0.5 * masks["door_1"].sum()
    assert np.array_equal(seg.render_landmark_mask(pose, names.index("door_1")), masks["door_1"])
