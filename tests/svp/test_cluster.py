"""The visibility grid built on a dask.distributed cluster (``svp precompute --scheduler``):
the same grids as the local pool, byte for byte; workers with other code refused; a missing
dask or an unreachable scheduler said in one line.

The cluster is a ``distributed.LocalCluster`` of 2 worker processes (not threads: the
scene and the tasks really cross a process boundary, as they would to another machine)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import distributed
import numpy as np
import pytest

from svp import raypool, visibility
from svp.cli import main
from svp.navgrid import build_navgrid
from svp.raypool import ClusterError
from svp.scenario import Scenario
from svp.visibility import build_visibility_grid

HEIGHTS = (1.1, 1.5, 1.9)


@pytest.fixture(scope="module")
def scheduler() -> Iterator[str]:
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        yield str(cluster.scheduler_address)


def saved_arrays(path: Path) -> dict[str, tuple[str, tuple[int, ...], bytes]]:
    with np.load(path, allow_pickle=False) as z:
        return {k: (str(z[k].dtype), z[k].shape, z[k].tobytes()) for k in z.files}


def test_the_cluster_gives_the_local_pools_grid_byte_for_byte(
    tmp_path: Path, wall_sign_scenario: Scenario, scheduler: str
) -> None:
    nav = build_navgrid(wall_sign_scenario, resolution_m=0.4)
    kwargs = {"eye_heights_m": HEIGHTS, "min_score": 0.0}
    # enough rays for the local pool to engage (6 tasks of at most 512 eyes)
    assert visibility.views_within_reach(wall_sign_scenario, nav, **kwargs) * 1024 > (
        2 * visibility._RAYS_PER_TASK
    )
    pool = build_visibility_grid(wall_sign_scenario, nav, workers=2, **kwargs)  # type: ignore[arg-type]
    cluster = build_visibility_grid(wall_sign_scenario, nav, scheduler=scheduler, **kwargs)  # type: ignore[arg-type]
    for quantise in (False, True):
        pool.save(tmp_path / "pool.npz", quantise=quantise)
        cluster.save(tmp_path / "cluster.npz", quantise=quantise)
        a, b = saved_arrays(tmp_path / "pool.npz"), saved_arrays(tmp_path / "cluster.npz")
        assert a == b
    assert pool.solid_angle_sr.any()


def test_precompute_with_a_scheduler(
    tmp_path: Path,
    wall_sign_scenario: Scenario,
    scheduler: str,
    capsys: pytest.CaptureFixture[str],
) -> None:
    root = str(wall_sign_scenario.root)
    local, remote = tmp_path / "local", tmp_path / "remote"
    assert main(["precompute", root, "--cache-dir", str(local), "--workers", "1"]) == 0
    assert main(["precompute", root, "--cache-dir", str(remote), "--scheduler", scheduler]) == 0
    out = capsys.readouterr().out
    assert f"on the cluster at {scheduler}" in out
    (a,), (b,) = list(local.iterdir()), list(remote.iterdir())
    assert a.name == b.name  # the same cache key: where it ran is not part of it
    assert saved_arrays(a) == saved_arrays(b)


def test_workers_with_other_code_are_refused(
    tmp_path: Path,
    wall_sign_scenario: Scenario,
    scheduler: str,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    nav = build_navgrid(wall_sign_scenario, resolution_m=1.0)
    # this process now hashes other task code than the workers' processes do
    monkeypatch.setattr(raypool, "TASK_MODULES", raypool.TASK_MODULES[:-1])
    with pytest.raises(ClusterError, match="2 of 2 workers run other code"):
        build_visibility_grid(wall_sign_scenario, nav, eye_heights_m=[1.5], scheduler=scheduler)


def test_without_dask_or_a_scheduler_one_line(
    tmp_path: Path,
    wall_sign_scenario: Scenario,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    root = str(wall_sign_scenario.root)
    cache = str(tmp_path / "c")
    argv = ["precompute", root, "--cache-dir", cache, "--resolution-m", "1.0", "--scheduler"]
    monkeypatch.setattr(raypool, "CONNECT_TIMEOUT_S", 0.5)
    assert main([*argv, "tcp://127.0.0.1:9"]) == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith("svp precompute: cannot reach the dask scheduler at tcp://127.0.0.1:9")
    assert "\n" not in err
    assert main([*argv, "tcp://127.0.0.1:9", "--backend", "render"]) == 2
    assert "ray backend only" in capsys.readouterr().err
    with monkeypatch.context() as m:
        m.setitem(sys.modules, "distributed", None)
        assert main([*argv, "tcp://127.0.0.1:9"]) == 2
    err = capsys.readouterr().err.strip()
    assert "needs dask.distributed: pip install 'svp-guide[cluster]'" in err
    assert "\n" not in err
