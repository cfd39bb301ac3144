"""The generators' helpers (tools/scenegen.py): openings, y-up export, the TOML writer."""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from svp.scenario import load_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import scenegen  # noqa: E402


def _write(tmp_path: Path, sb: scenegen.SceneBuilder, landmarks: dict[str, list[str]]) -> Path:
    sb.write_glb(tmp_path / "scene.glb")
    doc: dict[str, object] = {
        "name": "t",
        "mesh": "scene.glb",
        "up": "y",
        "landmarks": [{"name": k, "nodes": v} for k, v in landmarks.items()],
    }
    (tmp_path / "scenario.toml").write_text(scenegen.toml_text(doc, comment="test"))
    return tmp_path


def test_wall_openings_give_lintels_and_sills_where_they_belong(tmp_path: Path) -> None:
    """A wall along x with a door and a window, written y-up and loaded back z-up: the
    lintels and the sill sit at the heights and spans asked for."""
    sb = scenegen.SceneBuilder()
    sb.floor("Floor", x_m=(0.0, 10.0), y_m=(0.0, 4.0))
    sb.wall(
        "W",
        along="x",
        at_m=2.0,
        span_m=(0.0, 10.0),
        height_m=3.0,
        openings=[
            scenegen.Opening(start_m=6.0, end_m=8.0, bottom_m=1.2, top_m=2.1),
            scenegen.Opening(start_m=1.0, end_m=2.0),
        ],
    )
    sb.panel("Sign", center_m=(1.5, 2.5, 2.4), width_m=1.0, height_m=0.3, normal="y")
    s = load_scenario(_write(tmp_path, sb, {"sign": ["Sign"]}))
    door_lintel = s.node_meshes["W_lintel0"].bounds
    assert door_lintel[:, 0] == pytest.approx([1.0, 2.0])
    assert door_lintel[:, 2] == pytest.approx([2.1, 3.0])
    sill = s.node_meshes["W_sill1"].bounds
    assert sill[:, 0] == pytest.approx([6.0, 8.0])
    assert sill[:, 2] == pytest.approx([0.0, 1.2])
    assert "W_sill0" not in s.node_meshes  # a door has no sill
    solid = s.node_meshes["W"].bounds
    assert solid[:, 1] == pytest.approx([1.9, 2.1])
    assert solid[:, 2] == pytest.approx([0.0, 3.0])
    sign = s.landmark("sign").mesh.bounds
    assert sign[:, 1] == pytest.approx([2.475, 2.525])
    assert sign[:, 2] == pytest.approx([2.25, 2.55])
    assert s.node_meshes["Floor"].bounds[1, 2] == pytest.approx(0.0)


def test_overlapping_openings_are_refused() -> None:
    sb = scenegen.SceneBuilder()
    with pytest.raises(ValueError, match="overlaps"):
        sb.wall(
            "W",
            along="y",
            at_m=0.0,
            span_m=(0.0, 5.0),
            openings=[
                scenegen.Opening(start_m=1.0, end_m=3.0),
                scenegen.Opening(start_m=2.0, end_m=4.0),
            ],
        )


def test_open_bottom_box_has_no_underside() -> None:
    closed = scenegen.box((0, 0, 0), (1, 1, 1))
    open_ = scenegen.box((0, 0, 0), (1, 1, 1), open_bottom=True)
    assert len(open_.faces) == len(closed.faces) - 2
    assert np.all(open_.face_normals[:, 2] > -0.5)


def test_toml_writer_round_trips_tables_lists_and_quotes() -> None:
    doc: dict[str, object] = {
        "name": 'say "hi"\\',
        "grid": {"resolution_m": 0.4, "eye_heights_m": [1.1, 1.5]},
        "destinations": [
            {"name": "a", "position": [1.0, 2.5], "routes": [{"landmark": "x", "exit": [3, 4]}]},
            {"name": "b", "position": [0.0, 0.0], "routes": [{"landmark": "y", "ok": True}]},
        ],
    }
    text = scenegen.toml_text(doc, comment="two\nlines")
    assert text.startswith("# two\n# lines\n")
    assert tomllib.loads(text) == doc
