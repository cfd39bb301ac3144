"""Bodies as solid cylinders: where a ray enters one, checked against hand-computed distances,
and what a body hides of a landmark, against the same body added to the mesh."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from svp.bodies import Cylinders, ray_cylinder_entry
from svp.models import VISIBILITY_UNIT_SR
from svp.raycast import SceneRaycaster
from svp.scenario import load_scenario
from tests.svp.scenes import caster_with_bodies, floor_box, make_scene, sign


def _one(x: float = 0.0, y: float = 0.0, r: float = 0.3, top: float = 1.4) -> Cylinders:
    return Cylinders(
        axis_xy=np.array([[x, y]]),
        radius_m=np.array([r]),
        bottom_z=np.array([0.0]),
        top_z=np.array([top]),
    )


@pytest.mark.parametrize(
    ("origin", "direction", "expected"),
    [
        ((-2.0, 0.0, 1.0), (1.0, 0.0, 0.0), 1.7),  # straight at the axis: the side at x = -0.3
        ((-2.0, 0.0, 1.6), (1.0, 0.0, 0.0), math.inf),  # level, above the top
        ((-2.0, 1.0, 1.0), (1.0, 0.0, 0.0), math.inf),  # level, beside it
        ((-2.0, 0.0, 1.0), (-1.0, 0.0, 0.0), math.inf),  # away from it
        ((0.0, 0.0, 3.0), (0.0, 0.0, -1.0), 1.6),  # down onto the top cap at z = 1.4
        ((0.0, 0.0, 1.0), (1.0, 0.0, 0.0), 0.0),  # starting inside
        # grazing: y = 0.2 gives a chord entry at x = -sqrt(0.09 - 0.04)
        ((-2.0, 0.2, 1.0), (1.0, 0.0, 0.0), 2.0 - math.sqrt(0.05)),
    ],
)
def test_ray_enters_the_cylinder_where_geometry_says(
    origin: tuple[float, float, float], direction: tuple[float, float, float], expected: float
) -> None:
    t = ray_cylinder_entry(np.array([origin]), np.array([[direction]]), _one())
    assert t.shape == (1, 1)
    if math.isinf(expected):
        assert math.isinf(float(t[0, 0]))
    else:
        assert float(t[0, 0]) == pytest.approx(expected, abs=1e-9)


def test_a_rising_ray_clears_the_head() -> None:
    # from 1.25 m, 2 m away, rising at 10 deg: at the body's far side (x = 0.3) it is at
    # 1.25 + 2.3 tan(10 deg) = 1.655 m, at the near side 1.25 + 1.7 tan(10 deg) = 1.55 m: over
    d = np.array([[[math.cos(math.radians(10)), 0.0, math.sin(math.radians(10))]]])
    assert math.isinf(float(ray_cylinder_entry(np.array([[-2.0, 0.0, 1.25]]), d, _one())[0, 0]))
    # the same ray against a taller body (1.6 m top) enters its side: 1.7 / cos(10 deg)
    t = ray_cylinder_entry(np.array([[-2.0, 0.0, 1.25]]), d, _one(top=1.6))
    assert float(t[0, 0]) == pytest.approx(1.7 / math.cos(math.radians(10)), abs=1e-9)


def test_a_body_hides_a_low_wide_landmark_whose_centre_line_is_clear(tmp_path: Path) -> None:
    """A 2 m wide desk front, 0.5..1.0 m high, 3 m in front of a child (eyes 1.1 m); the robot
    (radius 0.3 m, 1.4 m tall) stands 0.6 m ahead and 0.35 m to the side: the line from the
    eyes to the desk's centre passes beside the body, yet the body hides a good part of it.
    The analytic bodies and the same body as a mesh cylinder agree, and both differ from the
    landmark alone."""
    root = make_scene(
        tmp_path,
        boxes=[
            floor_box(0, -5, 8, 5),
            sign("Desk", center=(3.0, 0.0, 0.75), size=(0.05, 2.0, 0.5)),
        ],
        landmarks={"desk": ["Desk"]},
    )
    scenario = load_scenario(root)
    caster = SceneRaycaster(scenario)
    eye = np.array([[0.0, 0.0, 1.1]])
    body = (0.6, 0.35, 0.3, 1.4)
    # the centre line (0,0,1.1) -> (2.975,0,0.75) is at y = 0 everywhere: 0.35 m from the axis
    assert body[1] > body[2]
    blockers = _one(x=body[0], y=body[1], r=body[2], top=body[3])
    free = caster.landmark_solid_angles(eye, 0, rays=8192)[0]
    hidden = caster.landmark_solid_angles(eye, 0, rays=8192, blockers=blockers)[0]
    mesh_body = caster_with_bodies(scenario, [body])
    assert isinstance(mesh_body, SceneRaycaster)
    reference = mesh_body.landmark_solid_angle(eye[0], 0, rays=8192)
    assert hidden == pytest.approx(reference, rel=0.03)
    assert hidden < 0.8 * free  # a fifth of the desk or more is behind the robot
    # the body's angular width from the eye over the desk's: a rough independent bound
    body_width = 2 * math.asin(body[2] / math.hypot(body[0], body[1]))
    desk_width = 2 * math.atan(1.0 / 2.975)
    assert 1.0 - hidden / free <= body_width / desk_width + 0.05
    assert free / VISIBILITY_UNIT_SR > 1.0
