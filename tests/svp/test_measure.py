"""The plan-time re-measurement on its own: where a body may stand, against walls placed by
hand, and the off-grid eye-height layers it keeps, counted by the rays it casts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from svp.measure import Remeasurer
from svp.scenario import load_scenario
from tests.svp.scenes import box, floor_box, make_scene, sign


@pytest.fixture
def room(tmp_path: Path) -> Remeasurer:
    """A floor raised to z = 2 m (a first floor), a wall at x = 3, a 0.3 m bench at y = 3 and
    a thin pole east of the wall."""
    root = make_scene(
        tmp_path,
        boxes=[
            floor_box(0.0, 0.0, 6.0, 6.0, top_z=2.0),
            box("Wall", (3.0, 0.0, 2.0), (3.1, 6.0, 4.5)),
            box("Bench", (0.0, 3.0, 2.0), (2.0, 3.4, 2.3)),
            box("Pole", (4.12, 4.12, 2.0), (4.16, 4.16, 3.5)),  # 4 cm wide, north-east
            sign("Sign", center=(5.9, 1.0, 3.5), size=(0.05, 1.0, 0.6)),
        ],
        landmarks={"sign": ["Sign"]},
        floor_z=2.0,
    )
    return Remeasurer(load_scenario(root), min_score=0.05)


def test_a_body_may_stand_only_where_it_touches_nothing(room: Remeasurer) -> None:
    spots = np.array(
        [
            [1.5, 1.5],  # the middle of the floor
            [2.85, 1.5],  # 0.15 m from the wall: a 0.25 m body touches it
            [2.70, 1.5],  # 0.30 m from it: clear
            [1.0, 2.85],  # 0.15 m from the low bench: touches it below the knees
            [1.0, 2.70],
            [4.0, 4.0],  # the thin pole 0.2 m away, exactly north-east: one ray finds it
        ]
    )
    clear = room.spots_clear(xy=spots, radius_m=0.25, floor_z=2.0, top_m=1.8)
    assert clear.tolist() == [True, False, True, False, True, False]


def test_an_off_grid_eye_height_is_measured_once_per_cell(
    room: Remeasurer, monkeypatch: pytest.MonkeyPatch
) -> None:
    cast: list[int] = []
    scores = room.scores

    def counting(**kw: object) -> np.ndarray:
        eyes = kw["eyes"]
        assert isinstance(eyes, np.ndarray)
        cast.append(len(eyes))
        return scores(**kw)  # type: ignore[arg-type]

    monkeypatch.setattr(room, "scores", counting)
    iy, ix = np.mgrid[0:15, 0:15]
    centres = np.stack([ix * 0.4, iy * 0.4], axis=-1).astype(float)
    needed = np.zeros((15, 15), dtype=bool)
    needed[2:4, 2:5] = True  # six cells west of the wall
    kw = {"landmark": 0, "eye_height_m": 1.3, "centres_xy": centres, "floor_z": 2.0}
    first = room.layer(needed=needed, resolution_m=0.4, rays=256, **kw)  # type: ignore[arg-type]
    assert sum(cast) == 6
    again = room.layer(needed=needed, resolution_m=0.4, rays=256, **kw)  # type: ignore[arg-type]
    assert sum(cast) == 6  # nothing new to measure
    assert np.array_equal(first, again)
    more = needed.copy()
    more[5, 5] = True
    room.layer(needed=more, resolution_m=0.4, rays=256, **kw)  # type: ignore[arg-type]
    assert sum(cast) == 7  # only the cell it adds


def test_a_batch_of_mixed_landmarks_measures_each_row_as_it_would_alone(tmp_path: Path) -> None:
    """A plan's re-measurements go to the ray caster in one batch (several landmarks, a body
    before each eye): each row must come out as that landmark measured alone from that eye,
    with its own body, and a body straight in front of an eye hides the sign from it."""
    from svp.bodies import Cylinders
    from svp.raycast import SceneRaycaster

    root = make_scene(
        tmp_path,
        boxes=[
            floor_box(0.0, 0.0, 8.0, 6.0),
            box("Wall", (4.0, 0.0, 0.0), (4.1, 3.0, 2.5)),
            sign("East", center=(7.9, 1.5, 1.6), size=(0.05, 1.0, 0.6)),
            sign("North", center=(2.0, 5.9, 1.6), size=(1.0, 0.05, 0.6)),
        ],
        landmarks={"east": ["East"], "north": ["North"]},
    )
    caster = SceneRaycaster(load_scenario(root))
    east, north = caster.landmark_names.index("east"), caster.landmark_names.index("north")
    eyes = np.array([[6.0, 1.5, 1.6], [2.0, 1.5, 1.6], [2.0, 4.0, 1.6], [6.0, 1.5, 1.6]])
    landmarks = np.array([east, east, north, east])
    bodies = Cylinders(
        axis_xy=np.array([[9.0, 5.0], [1.0, 0.5], [3.0, 4.0], [6.5, 1.5]]),  # the last: in front
        radius_m=np.full(4, 0.3),
        bottom_z=np.zeros(4),
        top_z=np.full(4, 1.9),
    )
    batch = caster.solid_angles(eyes, landmarks, rays=512, blockers=bodies)
    alone = [
        caster.landmark_solid_angles(
            eyes[[i]], int(landmarks[i]), rays=512, blockers=bodies.take(np.array([i]))
        )[0]
        for i in range(4)
    ]
    np.testing.assert_array_equal(batch, alone)
    # geometry: the east sign seen from 1.9 m face on is about its area over d squared; the
    # wall hides it from the west; the body 0.5 m in front hides it whole
    assert batch[0] == pytest.approx(0.6 * 1.0 / 1.9**2, rel=0.1)
    assert batch[1] == 0.0 and batch[2] > 0.1 and batch[3] == 0.0
    with pytest.raises(ValueError, match="one row per eye"):
        caster.solid_angles(eyes, landmarks[:3])
    with pytest.raises(IndexError):
        caster.solid_angles(eyes, np.array([0, 1, 2, 7]))
