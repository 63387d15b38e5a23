"""The seeded Monte Carlo gives the same numbers on a dask or Ray cluster as on loky."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import pytest

from experiments import monte_carlo
from experiments.common import parallel

# The smallest run that still goes through joblib: one home pose, two cheap methods (two tasks),
# two jobs, the quick settings. ``wall_time`` is the only field that may differ between runs.
SETTINGS: dict[str, Any] = {"n": 1, "methods": ("paper", "lm"), "jobs": 2}


def _numbers(result: dict[str, Any]) -> list[dict[str, Any]]:
    return [{k: v for k, v in run.items() if k != "wall_time"} for run in result["runs"]]


@pytest.fixture(scope="module")
def loky(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    out = tmp_path_factory.mktemp("loky")
    return _numbers(monte_carlo.run(out, True, backend="loky", **SETTINGS))


def test_dask_local_cluster_matches_loky(loky: list[dict[str, Any]], tmp_path: Path) -> None:
    from dask.distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1) as cluster, Client(cluster):
        pids = parallel([(os.getpid, ())] * 2, 2, "dask")
        result = monte_carlo.run(tmp_path, True, backend="dask", **SETTINGS)
    assert os.getpid() not in pids  # the tasks ran on the cluster's worker, not here
    # the same floating-point operations in another process: equal, not merely close
    assert _numbers(result) == loky


def test_ray_local_instance_matches_loky(loky: list[dict[str, Any]], tmp_path: Path) -> None:
    import ray

    ray.init(num_cpus=1, include_dashboard=False)
    try:
        pids = parallel([(os.getpid, ())] * 2, 2, "ray")
        result = monte_carlo.run(tmp_path, True, backend="ray", **SETTINGS)
    finally:
        ray.shutdown()
    assert os.getpid() not in pids
    assert _numbers(result) == loky
