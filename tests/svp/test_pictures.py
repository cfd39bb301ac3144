"""Pictures of plans (``svp render``): written, readable, and bad input refused in one line."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

import numpy as np
import pytest
from matplotlib import colors as mcolors
from matplotlib import image as mimage

from svp import pictures, render
from svp.cli import main as svp_main
from svp.errors import RequestError
from svp.models import LandmarkRequest, PlanRequest, PlanResult, Point2
from svp.pictures import ViewRenderer, slice_scores, write_plan_pictures
from svp.planner import Planner
from svp.render import egl_status
from svp.scenario import Scenario, load_scenario
from svp.visibility import VisibilityGrid
from tests.svp.scenes import box, floor_box, make_scene, sign, wall_with_door

EGL_PROBLEM = egl_status()
needs_egl = pytest.mark.skipif(EGL_PROBLEM is not None, reason=EGL_PROBLEM or "")

REQUEST = {
    "guide": {"x": 1.0, "y": 1.0},
    "visitor": {"x": 1.5, "y": 1.6},
    "destination": {"x": 9.0, "y": 1.0},
    "landmarks": [
        {"name": "sign_a", "route_duration_s": 5.0, "route_complexity": 1},
        {"name": "sign_b", "route_duration_s": 9.0, "route_complexity": 3},
    ],
    "guide_model": {"max_range_m": 8.0},
}


@pytest.fixture(scope="module")
def scene(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(scenario folder, grid cache folder): two rooms joined by a door, a pillar, two signs."""
    tmp = tmp_path_factory.mktemp("pictures")
    root = make_scene(
        tmp,
        boxes=[
            floor_box(0.0, 0.0, 10.0, 8.0),
            *wall_with_door("Wall", x=5.0, y0=0.0, y1=8.0, door_y0=3.0, door_y1=4.2),
            sign("SignA", center=(9.5, 4.0, 2.0), size=(0.05, 0.8, 0.6)),
            sign("SignB", center=(3.0, 7.8, 1.6), size=(1.5, 0.05, 0.8)),
            box("Pillar", (2.0, 3.0, 0.0), (2.4, 3.4, 2.5)),
        ],
        landmarks={"sign_a": ["SignA"], "sign_b": ["SignB"]},
        resolution_m=0.5,
        eye_heights_m=(1.1, 1.5, 1.9),
    )
    return root, tmp / "cache"


def _pixels_like(png: np.ndarray, colour: str, *, tol: float = 0.06) -> np.ndarray:
    """bool[h, w]: pixels of an RGBA float image close to a named colour."""
    rgb = np.asarray(mcolors.to_rgb(colour))
    return np.asarray(np.abs(png[..., :3] - rgb).max(axis=-1) < tol)


@needs_egl
def test_svp_render_draws_the_plan_and_both_agents_views(
    scene: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root, cache = scene
    request_file = tmp_path / "request.json"
    request_file.write_text(json.dumps(REQUEST))
    out = tmp_path / "out"
    argv = ["render", str(root), "--request", str(request_file), "--out", str(out)]
    rc = svp_main([*argv, "--cache-dir", str(cache)])
    printed = capsys.readouterr().out.split()
    assert rc == 0
    assert [Path(p).name for p in printed] == ["plan.png", "visitor_views.png", "guide_views.png"]
    for p in printed:
        assert Path(p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    plan = mimage.imread(printed[0])
    assert _pixels_like(plan, pictures.POINTED_COLOUR).sum() > 200  # pointed landmark, triangle
    assert _pixels_like(plan, pictures.GUIDE_COLOUR).sum() > 200  # guide path and markers
    assert _pixels_like(plan, pictures.VISITOR_COLOUR).sum() > 200

    for views in printed[1:]:
        img = mimage.imread(views)
        outline = _pixels_like(img, pictures.OUTLINE_COLOUR, tol=0.1)
        half = img.shape[1] // 2
        # both the initial and the planned view show the landmark outlined
        assert outline[:, :half].sum() > 150 and outline[:, half:].sum() > 150


@needs_egl
def test_outline_covers_the_landmark_and_vanishes_behind_a_wall(scene: tuple[Path, Path]) -> None:
    scenario = load_scenario(scene[0])
    views = ViewRenderer(scenario, width_px=160, height_px=120)
    sign_a = scenario.landmark("sign_a").index
    rgb, mask, _ = views.render(eye=np.array([7.0, 4.0, 1.6]), target_index=sign_a, bodies=())
    assert rgb.shape == (120, 160, 3) and mask.shape == (120, 160)
    rows, cols = np.nonzero(mask)
    assert 100 < len(rows) < 120 * 160 // 2
    # the camera looks at the landmark: its silhouette sits in the middle of the picture
    assert abs(cols.mean() - 80) < 8 and abs(rows.mean() - 60) < 8
    # the landmark's pixels are drawn in its own colour, unlike the sky around it
    assert np.abs(rgb[mask].mean(axis=0) - rgb[~mask].mean(axis=0)).max() > 20
    _, hidden, _ = views.render(eye=np.array([2.0, 7.0, 1.6]), target_index=sign_a, bodies=())
    assert not hidden.any()  # behind the wall


def test_slice_is_drawn_for_a_landmark_and_height(
    scene: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    root, cache = scene
    out = tmp_path / "slice"
    rc = svp_main(
        [
            "render",
            str(root),
            "--slice",
            "sign_b",
            "--eye-height-m",
            "1.6",
            "--out",
            str(out),
            "--cache-dir",
            str(cache),
        ]
    )
    printed = capsys.readouterr().out.split()
    assert rc == 0
    assert len(printed) == 1 and Path(printed[0]).name == "slice_sign_b_1.60m.png"
    img = mimage.imread(printed[0])
    assert img.shape[0] > 400 and img.shape[1] > 500
    # the visible cells are coloured (viridis), the others left transparent (white)
    viridis = np.abs(img[..., 0] - img[..., 2]) > 0.25
    assert viridis.mean() > 0.05


def test_slice_scores_interpolate_between_layers_and_refuse_outside() -> None:
    sr = np.zeros((1, 2, 1, 2), dtype=np.float32)
    sr[0, 0] = [[0.01, 0.0]]
    sr[0, 1] = [[0.03, 0.0]]
    grid = VisibilityGrid(
        landmark_names=("sign",),
        eye_heights_m=np.array([1.0, 2.0]),
        solid_angle_sr=sr,
        origin_xy=(0.0, 0.0),
        resolution_m=1.0,
        backend="ray",
    )
    scores, how = slice_scores(grid, "sign", 1.25)
    assert scores[0, 0] * pictures.VISIBILITY_UNIT_SR == pytest.approx(0.015, rel=1e-6)
    assert scores[0, 1] == 0.0
    assert "between the 1 and 2 m layers" in how
    exact, _ = slice_scores(grid, "sign", 2.0)
    assert exact[0, 0] * pictures.VISIBILITY_UNIT_SR == pytest.approx(0.03, rel=1e-6)
    with pytest.raises(RequestError, match="outside the grid's layers"):
        slice_scores(grid, "sign", 2.5)
    with pytest.raises(RequestError, match="unknown landmark"):
        slice_scores(grid, "door", 1.5)


@pytest.mark.parametrize(
    ("extra", "request_text", "expected"),
    [
        (["--request", "{missing}"], None, "cannot read request"),
        (["--request", "{file}"], "{not json", "request"),
        (["--request", "{file}"], json.dumps({**REQUEST, "landmarks": []}), "landmarks"),
        (["--slice", "no_such_sign"], None, "unknown landmark 'no_such_sign'"),
        (["--slice", "sign_a", "--eye-height-m", "3.0"], None, "outside the grid's layers"),
    ],
)
def test_bad_input_exits_2_with_one_line(
    scene: tuple[Path, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    extra: list[str],
    request_text: str | None,
    expected: str,
) -> None:
    root, cache = scene
    file = tmp_path / "request.json"
    if request_text is not None:
        file.write_text(request_text)
    args = [a.format(missing=tmp_path / "nope.json", file=file) for a in extra]
    rc = svp_main(["render", str(root), *args, "--out", str(tmp_path), "--cache-dir", str(cache)])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and expected in err and "Traceback" not in err


def _no_solution(scenario: Scenario) -> tuple[PlanRequest, PlanResult]:
    request = PlanRequest(
        guide=Point2(x=1.0, y=1.0),
        visitor=Point2(x=1.5, y=1.6),
        destination=Point2(x=9.0, y=1.0),
        landmarks=[LandmarkRequest(name="sign_a", route_duration_s=5.0)],
    )
    return request, PlanResult(status="no_solution", reason="no state sees sign_a")


def test_without_egl_the_plan_is_drawn_and_the_views_say_why(
    scene: tuple[Path, Path],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    caplog: pytest.LogCaptureFixture,
) -> None:
    scenario = load_scenario(scene[0])
    navgrid = Planner(scenario, cache_dir=scene[1]).grids().navgrid
    request, result = _no_solution(scenario)
    monkeypatch.setitem(sys.modules, "pyrender", None)  # as on a machine without EGL
    monkeypatch.setattr(render, "_shared_offscreen", None)
    with caplog.at_level(logging.WARNING, logger="svp.pictures"):
        written = write_plan_pictures(scenario, request, result, tmp_path, navgrid=navgrid)
    assert written == [tmp_path / "plan.png"] and written[0].stat().st_size > 10_000
    assert any("render backend needs EGL: apt-get install" in r.message for r in caplog.records)


@needs_egl
def test_a_plan_without_solution_shows_the_initial_views(
    scene: tuple[Path, Path], tmp_path: Path
) -> None:
    scenario = load_scenario(scene[0])
    navgrid = Planner(scenario, cache_dir=scene[1]).grids().navgrid
    request, result = _no_solution(scenario)
    written = write_plan_pictures(scenario, request, result, tmp_path, navgrid=navgrid)
    assert [p.name for p in written] == ["plan.png", "visitor_views.png", "guide_views.png"]
    one_panel = mimage.imread(written[1])
    two_panels = mimage.imread(written[2])
    assert one_panel.shape[1] < 800 and two_panels.shape[1] < 800  # initial view only
