"""Where a visibility build's ray-casting tasks run: in this process, in a local pool of
processes, or on a dask.distributed cluster (``svp precompute --scheduler ADDRESS``), so a
large site's grids can be built on more machines than one.
"""

from __future__ import annotations

import hashlib
import importlib.metadata
import importlib.util
import logging
import multiprocessing
import threading
import uuid
from collections.abc import Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from svp.errors import SvpError
from svp.raycast import SceneRaycaster
from svp.scenario import Scenario

log = logging.getLogger(__name__)

#: Modules whose code a task executes: a worker with other code would cast other rays.
TASK_MODULES = ("svp.raycast", "svp.bodies", "svp.scenario", "svp.raypool")
#: How long a precompute waits for the cluster's first worker (s).
WAIT_FOR_WORKERS_S = 60.0
#: How long connecting to the scheduler may take (s).
CONNECT_TIMEOUT_S = 20.0
#: Tasks in flight per worker (local process or cluster thread): enough to keep each busy,
#: few enough that a large site's eyes are never all in memory at once.
TASKS_IN_FLIGHT_PER_WORKER = 4


class ClusterError(SvpError):
    """The cluster cannot run the build (dask missing, no workers, other code on them)."""


@dataclass(frozen=True, kw_only=True)
class RayTask:
    """One landmark's solid angles from a chunk of eyes.

    Its answer is a pure function of the scene and those eyes, so whichever runs it, the grids
    are the same byte for byte.
    """

    landmark: int
    eyes: np.ndarray  # float64 [m, 3]


def scene_arrays(scenario: Scenario) -> dict[str, Any]:
    """What a worker needs to rebuild the ray caster (``SceneRaycaster.from_arrays``)."""
    return {
        "vertices": np.asarray(scenario.mesh.vertices),
        "faces": np.asarray(scenario.mesh.faces),
        "face_group": np.asarray(scenario.face_landmarks.face_group),
        "groups": np.asarray(scenario.face_landmarks.groups),
        "landmark_names": tuple(lm.name for lm in scenario.landmarks),
        "landmark_vertices": [np.asarray(lm.mesh.vertices) for lm in scenario.landmarks],
    }


def run_ray_tasks(
    tasks: Iterable[RayTask],
    *,
    scenario: Scenario,
    rays: int,
    workers: int = 1,
    scheduler: str | None = None,
) -> Iterator[tuple[int, np.ndarray]]:
    """(task index, float64 solid angles [m]) of every task, in the order they finish; the
    tasks are taken from ``tasks`` as workers become free.

    ``scheduler``: a dask.distributed scheduler address (``tcp://host:8786``), connected to
    and checked now (a bad address or other code on the workers fails before any work); else
    ``workers`` > 1 spawns that many local processes, and 1 runs here.
    """
    if scheduler is not None:
        return _on_cluster(tasks, arrays=scene_arrays(scenario), rays=rays, address=scheduler)
    if workers > 1:
        return _in_pool(tasks, arrays=scene_arrays(scenario), rays=rays, workers=workers)
    return _here(tasks, scenario=scenario, rays=rays)


def _here(
    tasks: Iterable[RayTask], *, scenario: Scenario, rays: int
) -> Iterator[tuple[int, np.ndarray]]:
    caster = SceneRaycaster(scenario)
    for i, t in enumerate(tasks):
        yield i, caster.landmark_solid_angles(t.eyes, t.landmark, rays=rays)


# --- local processes ----------------------------------------------------------------------

_POOL_RAYCASTER: SceneRaycaster | None = None


def _pool_init(arrays: dict[str, Any]) -> None:
    global _POOL_RAYCASTER
    _POOL_RAYCASTER = SceneRaycaster.from_arrays(**arrays)


def _pool_task(task_id: int, eyes: np.ndarray, landmark: int, rays: int) -> tuple[int, np.ndarray]:
    assert _POOL_RAYCASTER is not None, "worker not initialised"
    return task_id, _POOL_RAYCASTER.landmark_solid_angles(eyes, landmark, rays=rays)


def _in_pool(
    tasks: Iterable[RayTask], *, arrays: dict[str, Any], rays: int, workers: int
) -> Iterator[tuple[int, np.ndarray]]:
    # spawn: a forked child would inherit Embree's threads in an unknown state
    ctx = multiprocessing.get_context("spawn")
    todo = enumerate(tasks)
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=_pool_init, initargs=(arrays,)
    ) as pool:
        running: set[Future[tuple[int, np.ndarray]]] = set()
        while True:
            while len(running) < TASKS_IN_FLIGHT_PER_WORKER * workers:
                nxt = next(todo, None)
                if nxt is None:
                    break
                i, t = nxt
                running.add(pool.submit(_pool_task, i, t.eyes, t.landmark, rays))
            if not running:
                return
            done, running = wait(running, return_when=FIRST_COMPLETED)
            for fut in done:
                yield fut.result()


# --- a dask.distributed cluster -----------------------------------------------------------


def code_identity() -> dict[str, str]:
    """This installation's package version and the hash of the modules a task executes."""
    try:
        version = importlib.metadata.version("svp-guide")
    except importlib.metadata.PackageNotFoundError:
        version = "not installed"
    h = hashlib.sha256()
    for name in TASK_MODULES:
        spec = importlib.util.find_spec(name)
        if spec is None or spec.origin is None:
            raise RuntimeError(f"cannot find the source of {name}")
        h.update(name.encode())
        h.update(Path(spec.origin).read_bytes())
    return {"version": version, "code": h.hexdigest()[:16]}


@dataclass
class _Cached:
    caster: SceneRaycaster
    lock: threading.Lock


#: Ray casters a cluster worker built, by scene token (a worker serves one build at a time,
#: a nightly run many sites in turn: the last two are kept).
_CLUSTER_CASTERS: dict[str, _Cached] = {}
_CLUSTER_LOCK = threading.Lock()


def _scene_token(arrays: dict[str, Any]) -> str:
    h = hashlib.sha256()
    for key in ("vertices", "faces", "face_group", "groups"):
        a = np.ascontiguousarray(arrays[key])
        h.update(f"{key}{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    h.update(repr(arrays["landmark_names"]).encode())
    for v in arrays["landmark_vertices"]:
        h.update(np.ascontiguousarray(v).tobytes())
    return h.hexdigest()[:24]


def _cluster_task(
    arrays: dict[str, Any], token: str, eyes: np.ndarray, landmark: int, rays: int
) -> np.ndarray:
    """Runs on a cluster worker: the ray caster of the scene is built once per worker."""
    with _CLUSTER_LOCK:
        cached = _CLUSTER_CASTERS.get(token)
        if cached is None:
            while len(_CLUSTER_CASTERS) >= 2:
                _CLUSTER_CASTERS.pop(next(iter(_CLUSTER_CASTERS)))
            cached = _Cached(caster=SceneRaycaster.from_arrays(**arrays), lock=threading.Lock())
            _CLUSTER_CASTERS[token] = cached
    with cached.lock:  # a worker's threads share it; one casts at a time
        return cached.caster.landmark_solid_angles(eyes, landmark, rays=rays)


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise ClusterError(
            "--scheduler needs dask.distributed: pip install 'svp-guide[cluster]' "
            f"(or dask and distributed) ({exc})"
        ) from None
    return distributed


def check_workers(client: Any) -> int:
    """How many workers the cluster has, once they all run our code (else ClusterError).

    Cluster workers must run the same code: their package version and a hash of the modules a
    task executes are checked against ours before anything is sent (docs/CLUSTER.md).
    """
    try:
        client.wait_for_workers(1, timeout=WAIT_FOR_WORKERS_S)
    except TimeoutError:
        raise ClusterError(
            f"the scheduler has no workers after {WAIT_FOR_WORKERS_S:g} s: start some with "
            "'dask worker ADDRESS' (docs/CLUSTER.md)"
        ) from None
    ours = code_identity()
    theirs: dict[str, dict[str, str]] = client.run(code_identity)
    wrong = sorted(w for w, ident in theirs.items() if ident != ours)
    if wrong:
        first = theirs[wrong[0]]
        raise ClusterError(
            f"{len(wrong)} of {len(theirs)} workers run other code than this precompute "
            f"(svp-guide {ours['version']}, task code {ours['code']}): {wrong[0]} has "
            f"{first['version']}, {first['code']}; install the same version on every worker"
        )
    return len(theirs)


def _on_cluster(
    tasks: Iterable[RayTask], *, arrays: dict[str, Any], rays: int, address: str
) -> Iterator[tuple[int, np.ndarray]]:
    distributed = _import_distributed()
    try:
        client = distributed.Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise OSError(f"cannot reach the dask scheduler at {address}: {exc}") from None
    try:
        n = check_workers(client)
    except BaseException:
        client.close()
        raise
    log.info("ray tasks on the cluster at %s: %d workers", address, n)
    return _cluster_results(distributed, client, tasks, arrays=arrays, rays=rays)


def _cluster_results(
    distributed: Any, client: Any, tasks: Iterable[RayTask], *, arrays: dict[str, Any], rays: int
) -> Iterator[tuple[int, np.ndarray]]:
    with client:
        token = _scene_token(arrays)
        [scene] = client.scatter([arrays], broadcast=True, hash=False)
        build = uuid.uuid4().hex[:8]
        todo = enumerate(tasks)
        index: dict[Any, int] = {}

        def submit() -> Any:
            nxt = next(todo, None)
            if nxt is None:
                return None
            i, t = nxt
            fut = client.submit(
                _cluster_task, scene, token, t.eyes, t.landmark, rays, key=f"svp-rays-{build}-{i}"
            )
            index[fut] = i
            return fut

        threads = sum(client.nthreads().values())
        first = [submit() for _ in range(TASKS_IN_FLIGHT_PER_WORKER * max(1, threads))]
        first = [f for f in first if f is not None]
        done = distributed.as_completed(first, loop=client.loop, with_results=True)
        try:
            for fut, values in done:
                yield index.pop(fut), np.asarray(values)
                nxt = submit()
                if nxt is not None:
                    done.add(nxt)
        finally:
            client.cancel(list(index))
