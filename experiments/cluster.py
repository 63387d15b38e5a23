"""Running the experiments' parallel work on a cluster: dask.distributed or Ray, directly.

``joblib.Parallel(backend="dask")`` fails unless the backend was registered first, and both
joblib cluster backends run the tasks *in the calling process* whenever the cluster has a single
worker thread or CPU (joblib then takes ``n_jobs = 1`` and goes sequential). So the tasks are
submitted to the cluster itself, one per call, and gathered in order:

* ``dask``: the current default client if there is one (e.g. one the caller created), else a
  client of the scheduler at ``$DASK_SCHEDULER_ADDRESS`` (``tcp://host:8786``), else a local
  cluster of ``jobs`` single-threaded worker processes (every core for ``jobs = -1``), closed
  afterwards; ``client.submit``, then the futures ``as_completed``;
* ``ray``: the running Ray instance if there is one, else ``ray.init(address=$RAY_ADDRESS)``
  (a local instance when unset), shut down afterwards if it was started here; one
  ``ray.remote`` task per call, collected with ``ray.wait`` as they finish.

The tasks are pickled to the workers, so the workers need the same ``qpik`` (and this
repository's ``experiments`` and ``baselines``) importable; see ``docs/cluster.md``. Results do
not depend on the backend: every task seeds its own generators.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from typing import Any

from qpik.errors import MissingDependencyError

Task = tuple[Callable[..., Any], tuple[Any, ...]]

#: pip requirement of each cluster backend (the ``qpik[cluster]`` extra has both)
REQUIREMENTS = {"dask": "dask[distributed]", "ray": "ray"}
#: the environment variable naming each backend's running cluster (module doc)
ADDRESS_VARIABLES = {"dask": "DASK_SCHEDULER_ADDRESS", "ray": "RAY_ADDRESS"}


def _missing(backend: str, exc: ImportError) -> MissingDependencyError:
    return MissingDependencyError(
        f"backend={backend!r} needs {REQUIREMENTS[backend]}: pip install 'qpik[cluster]' "
        f"(or '{REQUIREMENTS[backend]}'); {exc}"
    )


def call(f: Callable[..., Any], args: tuple[Any, ...]) -> Any:
    """``f(*args)``: one task, as the workers run it."""
    return f(*args)


OnResult = Callable[[int, Any], None]


def _ignore(i: int, value: Any) -> None:
    del i, value


def _gather(pairs: Any, n: int, on_result: OnResult) -> list[Any]:
    """Results in task order from ``(index, outcome)`` pairs in completion order; ``outcome`` is
    ``(True, value)`` or ``(False, exception)``. Every success is reported to ``on_result``
    (also those after a failure), then the first failure is raised."""
    results: list[Any] = [None] * n
    error: BaseException | None = None
    for i, (ok, value) in pairs:
        if ok:
            results[i] = value
            on_result(i, value)
        elif error is None:
            error = value
    if error is not None:
        raise error
    return results


def _on_dask(tasks: Sequence[Task], jobs: int, on_result: OnResult = _ignore) -> list[Any]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed, default_client
    except ImportError as exc:
        raise _missing("dask", exc) from exc

    def gather(client: Any) -> list[Any]:
        futures = [client.submit(call, f, args, pure=False) for f, args in tasks]
        index = {f.key: i for i, f in enumerate(futures)}

        def pairs() -> Any:
            for fut in as_completed(futures):
                try:
                    yield index[fut.key], (True, fut.result())
                except Exception as exc:  # a task raised, or its worker died
                    yield index[fut.key], (False, exc)

        return _gather(pairs(), len(tasks), on_result)

    try:
        client = default_client()
    except ValueError:  # no client yet
        client = None
    if client is not None:
        return gather(client)
    address = os.environ.get(ADDRESS_VARIABLES["dask"])
    if address:
        with Client(address) as client:
            return gather(client)
    workers = None if jobs < 1 else jobs
    with (
        LocalCluster(n_workers=workers, threads_per_worker=1, processes=True) as cluster,
        Client(cluster) as client,
    ):
        return gather(client)


def _on_ray(tasks: Sequence[Task], jobs: int, on_result: OnResult = _ignore) -> list[Any]:
    del jobs  # a Ray instance schedules over its own CPUs
    try:
        import ray
    except ImportError as exc:
        raise _missing("ray", exc) from exc
    started = not ray.is_initialized()
    if started:
        ray.init(address=os.environ.get(ADDRESS_VARIABLES["ray"]))
    try:
        remote = ray.remote(call)
        refs = [remote.remote(f, args) for f, args in tasks]
        index = {ref: i for i, ref in enumerate(refs)}

        def pairs() -> Any:
            pending = list(refs)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                try:
                    yield index[ready[0]], (True, ray.get(ready[0]))
                except Exception as exc:  # a task raised, or its worker or node died
                    yield index[ready[0]], (False, exc)

        return _gather(pairs(), len(tasks), on_result)
    finally:
        if started:
            ray.shutdown()


#: ``(tasks, jobs, on_result) -> results`` by backend name
CLUSTERS: dict[str, Callable[..., list[Any]]] = {
    "dask": _on_dask,
    "ray": _on_ray,
}


def run_on_cluster(
    backend: str, tasks: Sequence[Task], jobs: int, on_result: OnResult = _ignore
) -> list[Any]:
    """``[f(*args) for f, args in tasks]`` on the ``backend`` cluster (module doc), in order.

    ``jobs`` [1] (``-1`` every core) sizes a local dask cluster; an existing cluster keeps its
    size. ``on_result(i, value)`` is called as each task finishes (in completion order); when
    tasks fail, the others still finish and are reported, then the first failure is raised.
    """
    return CLUSTERS[backend](tasks, jobs, on_result)
