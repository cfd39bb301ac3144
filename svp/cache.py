"""On-disk cache of a scenario's navigation and visibility grids, so they are built once per
scenario, grid parameters and code, not once per process that plans.
"""

from __future__ import annotations

import ast
import contextlib
import fcntl
import functools
import hashlib
import importlib
import importlib.util
import json
import logging
import os
import re
import tempfile
import threading
import time
import zipfile
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from svp.navgrid import NavGrid, build_navgrid
from svp.npzstore import LazyNpz, write_npz_atomic
from svp.routes.graph import RouteGraph, build_route_graph
from svp.routes.store import route_graph_arrays, route_graph_from_arrays
from svp.scenario import Scenario
from svp.visibility import BACKENDS, VisibilityGrid

log = logging.getLogger(__name__)

#: Bump when the content of a cache file changes meaning (3: per-landmark windows of 16-bit
#: codes, read lazily; 2 held the dense float32 grid, and is rebuilt).
CACHE_FORMAT_VERSION = 3

#: Whether cache files are deflated (half the size; each landmark read on demand) or stored
#: (memory-mapped on load).
CACHE_COMPRESSED = True

#: Modules whose code decides what the grids hold (backend modules are added per backend).
_GRID_MODULES = ("svp.scenario", "svp.navgrid", "svp.raycast", "svp.visibility", "svp.quantise")

#: Grid parameters not in the scenario's [grid] table (documented defaults).
AGENT_RADIUS_M = 0.3
CLEARANCE_HEIGHT_M = 1.8
STEP_HEIGHT_M = 0.1
RAYS_PER_LANDMARK = 1024
MIN_SCORE = 0.05

#: Backends living in their own module, imported only when asked for.
_LAZY_BACKENDS = {"render": "svp.render"}
#: Modules beyond its own whose code decides a backend's grids (render: the GL context and
#: pinhole camera it shares with the pictures; never the picture modules themselves).
_BACKEND_HELPERS: dict[str, tuple[str, ...]] = {"render": ("svp.offscreen",)}


def default_cache_dir() -> Path:
    """``$SVP_CACHE_DIR``, else ``~/.cache/svp``."""
    env = os.environ.get("SVP_CACHE_DIR")
    return Path(env).expanduser() if env else Path.home() / ".cache" / "svp"


@dataclass(frozen=True)
class Grids:
    navgrid: NavGrid
    visibility: VisibilityGrid


def _backend(name: str) -> object:
    if name not in BACKENDS and name in _LAZY_BACKENDS:
        module = _LAZY_BACKENDS[name]
        try:
            importlib.import_module(module)  # registers itself in BACKENDS
        except ImportError as exc:
            raise ImportError(
                f"visibility backend {name!r} is unavailable ({module}): {exc}"
            ) from exc
    try:
        return BACKENDS[name]
    except KeyError:
        known = sorted(set(BACKENDS) | set(_LAZY_BACKENDS))
        raise ValueError(
            f"unknown visibility backend {name!r} (known: {', '.join(known)})"
        ) from None


#: CPython 3.11's ``ast`` is not safe to use from two threads at once (it can raise
#: "SystemError: AST constructor recursion depth mismatch"): fingerprints are taken one at a
#: time, and kept, since a module's code does not change while the process runs.
_FINGERPRINTS_LOCK = threading.Lock()


@functools.lru_cache(maxsize=256)
def code_fingerprint(source: str) -> bytes:
    """What a module computes, without what it says: its syntax tree with docstrings dropped
    (comments and layout are not in the tree), so editing prose keeps the grids."""
    with _FINGERPRINTS_LOCK:
        return _fingerprint(source)


def _fingerprint(source: str) -> bytes:
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (
            isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef)
            and body
            and isinstance(body[0], ast.Expr)
            and isinstance(body[0].value, ast.Constant)
            and isinstance(body[0].value.value, str)
        ):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree).encode()


def grid_code_version(backend: str) -> str:
    """Hash of the code of the modules that compute the grids with ``backend``: changed code
    never reuses grids an older version built (changed docstrings and comments do)."""
    modules = list(_GRID_MODULES)
    if backend in _LAZY_BACKENDS:
        modules.append(_LAZY_BACKENDS[backend])
    modules += _BACKEND_HELPERS.get(backend, ())
    h = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        origin = None if spec is None else spec.origin
        if origin is None:
            raise RuntimeError(f"cannot find the source of {name}")
        h.update(name.encode())
        h.update(code_fingerprint(Path(origin).read_text()))
    return h.hexdigest()[:16]


def backend_settings(backend: str) -> dict[str, object]:
    """The settings of a backend that change its grids but are not arguments (render: cube
    face size, refinement, clipping)."""
    if backend != "render":
        return {}
    from svp import render

    return {
        "face_px": render.DEFAULT_FACE_PX,
        "znear_m": render.ZNEAR_M,
        "refine_below_px": render.REFINE_BELOW_PX,
        "refine_above_sr": render.REFINE_ABOVE_SR,
        "max_zoom": render.MAX_ZOOM,
    }


def cache_key(
    scenario: Scenario,
    *,
    resolution_m: float,
    eye_heights_m: Sequence[float],
    backend: str,
    rays_per_landmark: int = RAYS_PER_LANDMARK,
    min_score: float = MIN_SCORE,
    agent_radius_m: float = AGENT_RADIUS_M,
    clearance_height_m: float = CLEARANCE_HEIGHT_M,
    step_height_m: float = STEP_HEIGHT_M,
) -> str:
    """Hex digest naming the cache file of these grids.

    One npz file per (scenario content, grid parameters, code): the key hashes the mesh bytes
    and spec (``Scenario.content_hash``), the resolution, eye heights, rays, agent size, backend
    and its settings, a format version and a hash of the source of every module that computes
    the grids, so changing any of them (an edited ray caster included) builds a new file.
    """
    params = {
        "format": CACHE_FORMAT_VERSION,
        "content": scenario.content_hash,
        "resolution_m": float(resolution_m),
        "eye_heights_m": [float(h) for h in eye_heights_m],
        "backend": backend,
        "backend_settings": backend_settings(backend),
        "code": grid_code_version(backend),
        "rays_per_landmark": int(rays_per_landmark),
        "min_score": float(min_score),
        "agent_radius_m": float(agent_radius_m),
        "clearance_height_m": float(clearance_height_m),
        "step_height_m": float(step_height_m),
    }
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()


def cache_path(scenario: Scenario, key: str, cache_dir: Path) -> Path:
    safe = re.sub(r"[^A-Za-z0-9_.-]+", "_", scenario.name)[:64] or "scenario"
    return cache_dir / f"{safe}-{key[:24]}.npz"


def save_grids(path: Path, grids: Grids, *, compress: bool = CACHE_COMPRESSED) -> None:
    """The navigation grid and the visibility grid, quantised, in one npz file.

    The visibility grid is stored per landmark, over the window of cells where it is seen, as
    16-bit score codes (``svp.quantise``: within 0.012 % of the ray caster's values). The file
    is written through a temporary file and ``os.replace``: two processes never read half a
    file.
    """
    arrays = _nav_arrays(grids.navgrid)
    arrays.update(grids.visibility.to_arrays(prefix="vis_", quantise=True))
    write_npz_atomic(path, arrays, compress=compress)


def _nav_arrays(nav: NavGrid) -> dict[str, np.ndarray]:
    meta = {
        "format": CACHE_FORMAT_VERSION,
        "origin_xy": list(nav.origin_xy),
        "resolution_m": nav.resolution_m,
        "floor_z": nav.floor_z,
    }
    return {"nav_meta": np.array(json.dumps(meta)), "nav_free": nav.free}


def _read_navgrid(z: LazyNpz) -> NavGrid:
    meta = json.loads(str(z["nav_meta"]))
    if meta.get("format") != CACHE_FORMAT_VERSION:
        raise ValueError(f"cache format {meta.get('format')} is not {CACHE_FORMAT_VERSION}")
    return NavGrid(
        origin_xy=(float(meta["origin_xy"][0]), float(meta["origin_xy"][1])),
        resolution_m=float(meta["resolution_m"]),
        free=np.array(z["nav_free"], dtype=bool),
        floor_z=float(meta["floor_z"]),
    )


def _build_navgrid(scenario: Scenario, resolution_m: float) -> NavGrid:
    return build_navgrid(
        scenario,
        resolution_m=resolution_m,
        agent_radius_m=AGENT_RADIUS_M,
        clearance_height_m=CLEARANCE_HEIGHT_M,
        step_height_m=STEP_HEIGHT_M,
    )


def _code_hash(modules: Sequence[str]) -> hashlib._Hash:
    """A SHA-256 fed with what ``modules`` compute (:func:`code_fingerprint`)."""
    h = hashlib.sha256()
    for name in modules:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise RuntimeError(f"cannot find the source of {name}")
        h.update(code_fingerprint(Path(spec.origin).read_text()))
    return h


def navgrid_key(scenario: Scenario, *, resolution_m: float) -> str:
    """Hex digest naming the cache file of a navigation grid alone: the scenario's content,
    the resolution, the agent's size and the code that builds it."""
    h = _code_hash(("svp.scenario", "svp.navgrid"))
    params = {
        "format": CACHE_FORMAT_VERSION,
        "content": scenario.content_hash,
        "resolution_m": float(resolution_m),
        "agent_radius_m": AGENT_RADIUS_M,
        "clearance_height_m": CLEARANCE_HEIGHT_M,
        "step_height_m": STEP_HEIGHT_M,
        "code": h.hexdigest()[:16],
    }
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()


def load_or_build_navgrid(
    scenario: Scenario, *, resolution_m: float | None = None, cache_dir: Path | None = None
) -> NavGrid:
    """The scenario's navigation grid alone, for processes that never plan (the simulated
    world, the kiosk's map): read from the planner's cache file of the scenario's own grid
    settings when there is one, else from its own small file, built and cached when missing.
    Never builds a visibility grid (minutes on a large site)."""
    res = float(resolution_m if resolution_m is not None else scenario.spec.grid.resolution_m)
    if not res > 0.0:
        raise ValueError(f"resolution_m must be positive, not {res}")
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    heights = [float(h) for h in scenario.spec.grid.eye_heights_m]
    full = cache_path(
        scenario,
        cache_key(scenario, resolution_m=res, eye_heights_m=heights, backend="ray"),
        directory,
    )
    own = cache_path(scenario, "nav-" + navgrid_key(scenario, resolution_m=res), directory)
    for path in (full, own):
        if not path.is_file():
            continue
        try:
            with LazyNpz(path) as z:
                nav = _read_navgrid(z)
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
            log.warning("cache file %s is unreadable (%s): not using it", path, exc)
        else:
            log.info("navigation grid of %s loaded from %s", scenario.name, path)
            return nav
    t0 = time.perf_counter()
    nav = _build_navgrid(scenario, res)
    try:
        write_npz_atomic(own, _nav_arrays(nav))
    except OSError as exc:  # a read-only or full cache: the grid still serves this process
        log.warning("navigation grid of %s not cached (%s)", scenario.name, exc)
    log.info("navigation grid of %s built in %.1f s", scenario.name, time.perf_counter() - t0)
    return nav


def route_graph_key(navgrid: NavGrid) -> str:
    """Hex digest naming the route graph's cache file: the navigation grid it is built on
    (cells, origin, resolution) and the code that builds and stores it."""
    h = _code_hash(("svp.routes.graph", "svp.routes.store"))
    h.update(
        json.dumps(
            [
                CACHE_FORMAT_VERSION,
                list(navgrid.origin_xy),
                navgrid.resolution_m,
                navgrid.floor_z,
                list(navgrid.shape),
            ]
        ).encode()
    )
    h.update(np.packbits(navgrid.free).tobytes())
    return h.hexdigest()


def load_or_build_route_graph(
    scenario: Scenario, navgrid: NavGrid, *, cache_dir: Path | None = None
) -> RouteGraph:
    """The route model of a navigation grid (``svp.routes.graph``), read from the cache when it
    was built before, else built and cached: a process that serves visitors starts without
    building it (85 ms on the terminal)."""
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    path = cache_path(scenario, "routes-" + route_graph_key(navgrid), directory)
    if path.is_file():
        try:
            with LazyNpz(path) as z:
                graph = route_graph_from_arrays(z)
            if graph.skeleton.shape != navgrid.shape:
                raise ValueError("the route graph's grid is not this one")
        except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
            log.warning("cache file %s is unreadable (%s): rebuilding it", path, exc)
        else:
            log.info("route graph of %s loaded from %s", scenario.name, path)
            return graph
    graph = build_route_graph(navgrid)
    try:
        write_npz_atomic(path, route_graph_arrays(graph))
    except OSError as exc:  # a read-only or full cache: the graph still serves this process
        log.warning("route graph of %s not cached (%s)", scenario.name, exc)
    return graph


def load_grids(path: Path) -> Grids:
    """The grids of a cache file: the navigation grid now, each landmark's visibility window
    when first asked for (the file stays open while the grid lives).

    A load reads the navigation grid and the windows' table at once, and each landmark's
    window when the planner first asks for it.
    """
    z = LazyNpz(path)
    try:
        nav = _read_navgrid(z)
        vis = VisibilityGrid.from_arrays(z, prefix="vis_", lazy=True)
        if vis.shape != nav.shape:
            raise ValueError("visibility and navigation grids differ in shape")
    except BaseException:
        z.close()
        raise
    return Grids(navgrid=nav, visibility=vis)


def load_or_build_grids(
    scenario: Scenario,
    *,
    resolution_m: float | None = None,
    eye_heights_m: Sequence[float] | None = None,
    backend: str = "ray",
    cache_dir: Path | None = None,
    progress: bool = False,
    workers: int = 2,
    rebuild: bool = False,
    scheduler: str | None = None,
) -> Grids:
    """The scenario's grids from the cache, built (and cached) when missing or stale.

    Defaults come from the scenario's ``[grid]`` table. ``rebuild`` ignores a cached file.
    ``scheduler``: build the visibility grid on that dask.distributed cluster (same grids).
    A fresh build gives back what the file holds (it is saved, then loaded), so the first plan
    and every later one see the same values.
    """
    build_vis = _backend(backend)
    res = float(resolution_m if resolution_m is not None else scenario.spec.grid.resolution_m)
    heights = [
        float(h)
        for h in (eye_heights_m if eye_heights_m is not None else scenario.spec.grid.eye_heights_m)
    ]
    if not res > 0.0:
        raise ValueError(f"resolution_m must be positive, not {res}")
    directory = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    key = cache_key(scenario, resolution_m=res, eye_heights_m=heights, backend=backend)
    path = cache_path(scenario, key, directory)
    if not rebuild:
        grids = _cached_grids(scenario, path)
        if grids is not None:
            return grids
    with _building(path):  # one process builds a file; the others wait, then read it
        if not rebuild:
            grids = _cached_grids(scenario, path, quiet=True)
            if grids is not None:
                return grids
        return _build_grids(
            scenario,
            path,
            res=res,
            heights=heights,
            build_vis=build_vis,
            workers=workers,
            progress=progress,
            scheduler=scheduler,
        )


def _cached_grids(scenario: Scenario, path: Path, *, quiet: bool = False) -> Grids | None:
    if not path.is_file():
        return None
    try:
        grids = load_grids(path)
    except (OSError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        if not quiet:
            log.warning("cache file %s is unreadable (%s): rebuilding it", path, exc)
        return None
    log.info("grids of %s loaded from %s", scenario.name, path)
    return grids


@contextlib.contextmanager
def _building(path: Path) -> Iterator[None]:
    """Hold the lock of a cache file while it is built (an flock on a file named after its
    path in the machine's temporary folder, released when the process ends however it ends),
    so processes starting together on a new site build its grids once. Without a lockable
    folder, builds go unlocked."""
    name = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:32]
    try:
        folder = Path(tempfile.gettempdir()) / "svp-cache-locks"
        folder.mkdir(exist_ok=True)
        lock = open(folder / f"{name}.lock", "a+b")  # noqa: SIM115 - closed below
    except OSError as exc:
        log.debug("no lock for %s: %s", path, exc)
        yield
        return
    try:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield
    finally:
        lock.close()  # releases the lock


def _build_grids(
    scenario: Scenario,
    path: Path,
    *,
    res: float,
    heights: list[float],
    build_vis: object,
    workers: int,
    progress: bool,
    scheduler: str | None,
) -> Grids:
    t0 = time.perf_counter()
    nav = _build_navgrid(scenario, res)
    vis = build_vis(  # type: ignore[operator]
        scenario,
        nav,
        eye_heights_m=heights,
        rays_per_landmark=RAYS_PER_LANDMARK,
        min_score=MIN_SCORE,
        workers=workers,
        progress=progress,
        **({} if scheduler is None else {"scheduler": scheduler}),
    )
    save_grids(path, Grids(navgrid=nav, visibility=vis))
    grids = load_grids(path)
    log.info(
        "grids of %s built in %.1f s and cached in %s",
        scenario.name,
        time.perf_counter() - t0,
        path,
    )
    return grids
