"""The on-disk grid cache: reused while nothing changes, rebuilt when anything it depends on
changes, never half-written, backends looked up (and imported) by name."""

from __future__ import annotations

import copy
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from svp import visibility
from svp.cache import (
    Grids,
    default_cache_dir,
    load_grids,
    load_or_build_grids,
    load_or_build_navgrid,
)
from svp.scenario import Scenario, load_scenario
from tests.svp.scenes import box, floor_box, make_scene, sign


def small_scene(tmp_path: Path, *, sign_z: float = 1.5, resolution_m: float = 0.8) -> Path:
    return make_scene(
        tmp_path,
        boxes=[
            floor_box(0.0, 0.0, 6.0, 4.0),
            box("Wall", (3.0, 0.0, 0.0), (3.1, 2.0, 2.5)),
            sign("SignA", center=(5.8, 1.0, sign_z), size=(0.05, 0.6, 0.4)),
        ],
        landmarks={"sign_a": ["SignA"]},
        name="cache_scene",
        resolution_m=resolution_m,
        eye_heights_m=(1.2, 1.6),
    )


class CountingBackend:
    """Wraps the real ray backend and counts the builds."""

    def __init__(self) -> None:
        self.calls: list[dict[str, Any]] = []

    def __call__(self, scenario: Scenario, navgrid: Any, **kwargs: Any) -> Any:
        self.calls.append(kwargs)
        return visibility.build_visibility_grid(scenario, navgrid, **kwargs)


@pytest.fixture()
def counting(monkeypatch: pytest.MonkeyPatch) -> CountingBackend:
    backend = CountingBackend()
    monkeypatch.setitem(visibility.BACKENDS, "ray", backend)
    return backend


def build(scenario: Scenario, cache_dir: Path, **kwargs: Any) -> Grids:
    return load_or_build_grids(scenario, cache_dir=cache_dir, workers=1, **kwargs)


def test_default_cache_dir(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("SVP_CACHE_DIR", str(tmp_path / "here"))
    assert default_cache_dir() == tmp_path / "here"
    monkeypatch.delenv("SVP_CACHE_DIR")
    monkeypatch.setenv("HOME", str(tmp_path))
    assert default_cache_dir() == tmp_path / ".cache" / "svp"


def test_second_load_comes_from_the_cache(tmp_path: Path, counting: CountingBackend) -> None:
    scenario = load_scenario(small_scene(tmp_path))
    cache = tmp_path / "cache"
    first = build(scenario, cache)
    assert len(counting.calls) == 1
    # defaults from the scenario's [grid] table
    assert first.navgrid.resolution_m == 0.8
    assert first.visibility.eye_heights_m.tolist() == [1.2, 1.6]
    files = list(cache.iterdir())
    assert len(files) == 1 and files[0].suffix == ".npz"
    # a new process would reload the scenario from disk: same content, same file
    again = build(load_scenario(small_scene(tmp_path)), cache)
    assert len(counting.calls) == 1
    np.testing.assert_array_equal(again.navgrid.free, first.navgrid.free)
    np.testing.assert_array_equal(again.visibility.solid_angle_sr, first.visibility.solid_angle_sr)
    assert again.navgrid.origin_xy == first.navgrid.origin_xy
    assert again.navgrid.floor_z == first.navgrid.floor_z
    assert again.visibility.landmark_names == ("sign_a",)
    # the score a planner asks for survives the round trip
    assert again.visibility.score("sign_a", 1.4).max() > 0.5


@pytest.mark.parametrize(
    "change",
    [
        pytest.param(lambda sc, d: build(sc, d, resolution_m=0.4), id="resolution"),
        pytest.param(lambda sc, d: build(sc, d, eye_heights_m=[1.2, 1.9]), id="eye_heights"),
        pytest.param(lambda sc, d: build(sc, d, rebuild=True), id="rebuild"),
    ],
)
def test_changed_parameters_rebuild(
    tmp_path: Path, counting: CountingBackend, change: Callable[[Scenario, Path], Grids]
) -> None:
    scenario = load_scenario(small_scene(tmp_path))
    cache = tmp_path / "cache"
    build(scenario, cache)
    grids = change(scenario, cache)
    assert len(counting.calls) == 2
    assert grids.navgrid.shape == grids.visibility.shape


def test_changed_mesh_or_spec_rebuilds(tmp_path: Path, counting: CountingBackend) -> None:
    cache = tmp_path / "cache"
    root = small_scene(tmp_path)
    build(load_scenario(root), cache)
    # the mesh changes: the sign moves up
    small_scene(tmp_path, sign_z=1.9)
    moved = build(load_scenario(root), cache)
    assert len(counting.calls) == 2
    # the spec changes but not the mesh: a different default resolution
    small_scene(tmp_path, sign_z=1.9, resolution_m=0.4)
    finer = build(load_scenario(root), cache)
    assert len(counting.calls) == 3
    assert finer.navgrid.resolution_m == 0.4 and moved.navgrid.resolution_m == 0.8
    # back to an earlier content: that file is still there
    small_scene(tmp_path, sign_z=1.9)
    build(load_scenario(root), cache)
    assert len(counting.calls) == 3


def test_unreadable_cache_file_is_rebuilt(tmp_path: Path, counting: CountingBackend) -> None:
    scenario = load_scenario(small_scene(tmp_path))
    cache = tmp_path / "cache"
    build(scenario, cache)
    (path,) = cache.iterdir()
    path.write_bytes(b"not a zip file")
    grids = build(scenario, cache)
    assert len(counting.calls) == 2
    assert grids.visibility.solid_angle_sr.shape[0] == 1
    # and the rewritten file is good again
    build(scenario, cache)
    assert len(counting.calls) == 2


def test_writes_leave_no_temporary_files(tmp_path: Path) -> None:
    scenario = load_scenario(small_scene(tmp_path))
    cache = tmp_path / "cache"
    build(scenario, cache)
    build(scenario, cache, rebuild=True)
    assert [p.suffix for p in cache.iterdir()] == [".npz"]


def test_unknown_backend_is_a_value_error_naming_it(tmp_path: Path) -> None:
    scenario = load_scenario(small_scene(tmp_path))
    with pytest.raises(ValueError, match="'raytrace'"):
        build(scenario, tmp_path / "cache", backend="raytrace")
    assert not (tmp_path / "cache").exists()


def test_a_lazy_backend_is_imported_on_demand(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The "render" backend lives in svp.render, imported only when asked for; the same
    mechanism is exercised here with a module that registers a backend when imported."""
    from svp import cache as cache_module

    module_dir = tmp_path / "mods"
    module_dir.mkdir()
    (module_dir / "svp_lazy_backend_for_test.py").write_text(
        "from svp import visibility\n"
        "def build(scenario, navgrid, **kwargs):\n"
        "    grid = visibility.build_visibility_grid(scenario, navgrid, **kwargs)\n"
        "    return visibility.VisibilityGrid(landmark_names=grid.landmark_names,\n"
        "        eye_heights_m=grid.eye_heights_m, solid_angle_sr=grid.solid_angle_sr,\n"
        "        origin_xy=grid.origin_xy, resolution_m=grid.resolution_m, backend='lazy')\n"
        "visibility.BACKENDS['lazy'] = build\n"
    )
    monkeypatch.syspath_prepend(str(module_dir))
    monkeypatch.setitem(cache_module._LAZY_BACKENDS, "lazy", "svp_lazy_backend_for_test")
    monkeypatch.delitem(sys.modules, "svp_lazy_backend_for_test", raising=False)
    assert "lazy" not in visibility.BACKENDS
    scenario = load_scenario(small_scene(tmp_path))
    try:
        grids = build(scenario, tmp_path / "cache", backend="lazy")
    finally:
        registered = visibility.BACKENDS.pop("lazy", None)
    assert registered is not None and "svp_lazy_backend_for_test" in sys.modules
    assert grids.visibility.backend == "lazy"
    # a different backend is a different cache file
    build(scenario, tmp_path / "cache", backend="ray")
    assert len(list((tmp_path / "cache").iterdir())) == 2
    assert cache_module._LAZY_BACKENDS["render"] == "svp.render"


def test_route_edits_keep_the_grids_landmark_edits_rebuild(
    tmp_path: Path, counting: CountingBackend
) -> None:
    cache = tmp_path / "cache"
    root = small_scene(tmp_path)
    toml = root / "scenario.toml"
    build(load_scenario(root), cache)
    # a new destination and its route text: nothing the grids are made of
    toml.write_text(
        toml.read_text()
        + '\n[[destinations]]\nname = "desk"\nposition = [1.0, 1.0]\n'
        + '[[destinations.routes]]\nlandmark = "sign_a"\nroute_duration_s = 3.0\n'
        + 'text = "It is just there."\n'
    )
    build(load_scenario(root), cache)
    assert len(counting.calls) == 1
    # the same landmark now also takes in the wall: its visibility changes
    toml.write_text(toml.read_text().replace('nodes = ["SignA"]', 'nodes = ["SignA", "Wall"]'))
    assert load_scenario(root).landmark("sign_a").mesh.bounds[0][0] < 3.5
    build(load_scenario(root), cache)
    assert len(counting.calls) == 2


def test_changed_grid_code_rebuilds(
    tmp_path: Path, counting: CountingBackend, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Grids an older version of the ray caster built are not reused: the key holds a hash of
    the code of every module that computes them."""
    from svp import cache

    scenario = load_scenario(small_scene(tmp_path))
    store = tmp_path / "cache"
    build(scenario, store)
    build(scenario, store)
    assert len(counting.calls) == 1
    real = cache.grid_code_version("ray")
    # the same source gives the same version; an edited module a new one
    assert cache.grid_code_version("ray") == real
    edited = tmp_path / "raycast_edited.py"
    edited.write_bytes(
        Path(sys.modules["svp.raycast"].__file__ or "").read_bytes() + b"\n_EDITED = 1\n"
    )
    original_find_spec = cache.importlib.util.find_spec

    def find_spec(name: str, *args: Any) -> Any:
        spec = original_find_spec(name, *args)
        if name == "svp.raycast" and spec is not None:
            # a copy: find_spec hands out the imported module's own __spec__
            spec = copy.copy(spec)
            spec.origin = str(edited)
        return spec

    monkeypatch.setattr(cache.importlib.util, "find_spec", find_spec)
    assert cache.grid_code_version("ray") != real
    build(scenario, store)
    assert len(counting.calls) == 2


def test_render_settings_are_part_of_the_key(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from svp import cache, render

    scenario = load_scenario(small_scene(tmp_path))
    key = cache.cache_key(scenario, resolution_m=0.8, eye_heights_m=[1.2, 1.6], backend="render")
    assert cache.backend_settings("render")["face_px"] == render.DEFAULT_FACE_PX
    monkeypatch.setattr(render, "DEFAULT_FACE_PX", 128)
    assert cache.backend_settings("render")["face_px"] == 128
    changed = cache.cache_key(
        scenario, resolution_m=0.8, eye_heights_m=[1.2, 1.6], backend="render"
    )
    assert changed != key
    assert cache.backend_settings("ray") == {}


def test_the_code_version_changes_with_the_code_not_with_its_prose() -> None:
    """Editing a docstring or a comment of a grid module keeps every cached grid; changing
    what it computes does not."""
    from svp.cache import code_fingerprint

    source = (
        '"""Module prose."""\n'
        "def score(d):\n"
        '    """How well it is seen."""\n'
        "    return 1.0 / d  # inverse\n"
    )
    reworded = source.replace("Module prose.", "Other words.").replace("# inverse", "# 1/d")
    relaid = source.replace("1.0 / d", "1.0/d")
    changed = source.replace("1.0 / d", "1.0 / (d * d)")
    assert code_fingerprint(reworded) == code_fingerprint(source)
    assert code_fingerprint(relaid) == code_fingerprint(source)
    assert code_fingerprint(changed) != code_fingerprint(source)


# --- the navigation grid alone (the simulated world, the kiosk's map) ---------------------------


def test_the_navigation_grid_alone_never_builds_visibility(
    tmp_path: Path, counting: CountingBackend, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A process that only walks (the world, the kiosk's map) builds the navigation grid once,
    cell for cell the planner's, and never the minutes of visibility."""
    from svp import cache as cache_module
    from svp.navgrid import build_navgrid

    scenario = load_scenario(small_scene(tmp_path))
    cache = tmp_path / "cache"
    nav = load_or_build_navgrid(scenario, cache_dir=cache)
    assert counting.calls == []
    expected = build_navgrid(scenario, resolution_m=0.8)
    np.testing.assert_array_equal(nav.free, expected.free)
    assert nav.origin_xy == expected.origin_xy and nav.floor_z == expected.floor_z
    assert [p.name.split("-")[1] for p in cache.iterdir()] == ["nav"]
    # the next process reads it: building again would fail
    monkeypatch.setattr(cache_module, "build_navgrid", _must_not_build)
    again = load_or_build_navgrid(load_scenario(small_scene(tmp_path)), cache_dir=cache)
    np.testing.assert_array_equal(again.free, nav.free)
    # another resolution is another grid
    monkeypatch.undo()
    finer = load_or_build_navgrid(scenario, resolution_m=0.4, cache_dir=cache)
    assert finer.resolution_m == 0.4 and finer.shape != nav.shape


def test_the_navigation_grid_comes_from_the_planners_file_when_there_is_one(
    tmp_path: Path, counting: CountingBackend, monkeypatch: pytest.MonkeyPatch
) -> None:
    from svp import cache as cache_module

    scenario = load_scenario(small_scene(tmp_path))
    cache = tmp_path / "cache"
    grids = build(scenario, cache)
    monkeypatch.setattr(cache_module, "build_navgrid", _must_not_build)
    nav = load_or_build_navgrid(scenario, cache_dir=cache)
    np.testing.assert_array_equal(nav.free, grids.navgrid.free)
    assert len(list(cache.iterdir())) == 1  # no second file


def test_an_unreadable_navigation_grid_file_is_built_again(tmp_path: Path) -> None:
    scenario = load_scenario(small_scene(tmp_path))
    cache = tmp_path / "cache"
    nav = load_or_build_navgrid(scenario, cache_dir=cache)
    (path,) = cache.iterdir()
    path.write_bytes(path.read_bytes()[:100])  # cut short
    again = load_or_build_navgrid(scenario, cache_dir=cache)
    np.testing.assert_array_equal(again.free, nav.free)
    with np.load(path) as z:  # and the file is whole again
        np.testing.assert_array_equal(z["nav_free"], nav.free)


def _must_not_build(*args: object, **kwargs: object) -> None:
    raise AssertionError("built again instead of read from the cache")


# --- a cache file that is not the one written -----------------------------------------------


def test_a_cache_file_damaged_inside_is_refused_at_load_and_rebuilt(
    tmp_path: Path, counting: CountingBackend, caplog: pytest.LogCaptureFixture
) -> None:
    """One byte changed in the middle of a landmark's block: zip's own check would notice only
    when that landmark is first read, mid-plan; the file's seal refuses it at load."""
    import logging

    scenario = load_scenario(small_scene(tmp_path))
    cache = tmp_path / "cache"
    first = build(scenario, cache)
    (path,) = cache.iterdir()
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x40
    path.write_bytes(bytes(data))
    with pytest.raises(ValueError, match="does not match its seal"):
        load_grids(path)
    with caplog.at_level(logging.WARNING, logger="svp.cache"):
        again = build(scenario, cache)
    assert len(counting.calls) == 2
    assert "does not match its seal" in caplog.text and "rebuilding" in caplog.text
    np.testing.assert_array_equal(again.visibility.solid_angle_sr, first.visibility.solid_angle_sr)
    # a file cut short, or one from before the seal, is refused the same way
    path.write_bytes(path.read_bytes()[:-40])
    with pytest.raises(ValueError, match="no seal"):
        load_grids(path)


def test_a_cache_file_overwritten_in_place_after_load_is_never_half_used(tmp_path: Path) -> None:
    """The grids of a loaded file are that file's, whole, even when something writes over it
    in place (the same inode, not os.replace) before a landmark is first read."""
    scenario = load_scenario(small_scene(tmp_path))
    cache = tmp_path / "cache"
    expected = build(scenario, cache).visibility.solid_angle_sr
    (path,) = cache.iterdir()
    grids = load_grids(path)
    with open(path, "r+b") as f:  # every byte after the first 64 replaced
        f.seek(64)
        f.write(b"\0" * (path.stat().st_size - 64))
    # the landmark is read only now, from the copy checked at load
    np.testing.assert_array_equal(grids.visibility.solid_angle_sr, expected)


# --- the route model ---------------------------------------------------------------------------


def test_the_route_graph_is_read_back_exactly_as_built_and_not_built_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The mall's route graph through the cache: the same places, every place's ways in the
    same order (directions read them in that order), the same passages and grids; and the
    directions given on it are word for word those of the graph as built."""
    from svp import cache as cache_module
    from svp.cache import load_or_build_route_graph
    from svp.navgrid import build_navgrid
    from svp.routes.graph import build_route_graph
    from svp.routes.service import DirectionsService

    mall = load_scenario("mall")
    nav = build_navgrid(mall, resolution_m=0.8)
    built = build_route_graph(nav)
    first = load_or_build_route_graph(mall, nav, cache_dir=tmp_path)  # builds and caches it
    monkeypatch.setattr(cache_module, "build_route_graph", _must_not_build)
    again = load_or_build_route_graph(mall, nav, cache_dir=tmp_path)
    for got in (first, again):
        assert list(got.graph.nodes) == list(built.graph.nodes)
        for n in built.graph.nodes:
            assert list(got.graph.adj[n]) == list(built.graph.adj[n]), n
        for u, v, data in built.graph.edges(data=True):
            assert got.graph.edges[u, v]["length_m"] == data["length_m"]
            np.testing.assert_array_equal(got.graph.edges[u, v]["polyline"], data["polyline"])
        assert got.places == built.places
        for name in ("skeleton", "nearest_skeleton", "clearance_m"):
            np.testing.assert_array_equal(getattr(got, name), getattr(built, name))
    assert len(built.junctions) >= 3  # a graph with choices to keep in order
    told = [
        DirectionsService(mall, nav, route_graph=lambda _, g=g: g).directions(
            destination=d.name, start_xy=(mall.base.x, mall.base.y), pointed=None
        )
        for g in (built, again)
        for d in mall.spec.destinations
    ]
    half = len(told) // 2
    assert [t.text for t in told[:half]] == [t.text for t in told[half:]]
    # another grid is another graph
    monkeypatch.undo()
    finer = load_or_build_route_graph(
        mall, build_navgrid(mall, resolution_m=0.4), cache_dir=tmp_path
    )
    assert finer.skeleton.shape != built.skeleton.shape
    assert len([p for p in tmp_path.iterdir() if "-routes-" in p.name]) == 2


def test_processes_starting_together_on_a_new_site_build_its_grids_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Two builders at once on an empty cache (threads here: each holds its own open lock
    file, as two processes would): the second waits for the first's file and reads it."""
    import threading
    import time

    scenario = load_scenario(small_scene(tmp_path))
    calls: list[float] = []

    def slow(scenario: Scenario, navgrid: Any, **kwargs: Any) -> Any:
        calls.append(time.monotonic())
        time.sleep(0.5)  # long enough for the other to arrive meanwhile
        return visibility.build_visibility_grid(scenario, navgrid, **kwargs)

    monkeypatch.setitem(visibility.BACKENDS, "ray", slow)
    got: list[Grids] = []
    builders = [
        threading.Thread(target=lambda: got.append(build(scenario, tmp_path / "cache")))
        for _ in range(2)
    ]
    for t in builders:
        t.start()
    for t in builders:
        t.join(timeout=30)
    assert len(got) == 2 and len(calls) == 1
    np.testing.assert_array_equal(
        got[0].visibility.solid_angle_sr, got[1].visibility.solid_angle_sr
    )
