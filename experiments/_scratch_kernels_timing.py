"""Scratch timing of the compiled hot path (not a test: timings depend on the machine and load).

    python experiments/_scratch_kernels_timing.py [--calls 20000] [--reps 30]

Per-call medians of ``time.perf_counter`` around each call, in one process, after warm-up:
``DHChain.kinematics`` (numpy) vs ``CompiledKinematics.update`` for paper_arm and panda, the
``dls_kernel`` alone, and ``batch_dls_step`` per arm at N = 10,000 for each backend (numba with
1 thread and with every thread). The empty-call floor (timer overhead) is printed too.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from qpik import _kernels
from qpik.batch import available_backends, batch_dls_step
from qpik.robots import panda, paper_arm


def per_call_median(fn, calls: int) -> float:
    """Median wall time of one ``fn()`` [µs] over ``calls`` timed calls."""
    times = np.empty(calls)
    for i in range(calls):
        start = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - start
    return float(np.median(times) * 1e6)


def per_arm_median(chain, backend: str, n_arms: int, reps: int) -> float:
    """Median of ``batch_dls_step`` wall time / ``n_arms`` [µs] over ``reps`` calls."""
    rng = np.random.default_rng(0)
    Q = rng.uniform(-2.0, 2.0, (n_arms, chain.n))  # [rad]
    U = rng.normal(scale=0.05, size=(n_arms, 3))  # [m/s]
    Z = rng.normal(scale=0.1, size=(n_arms, chain.n))  # [rad/s]
    batch_dls_step(chain, Q, U, 0.01, Z, backend=backend)  # warm-up / compile
    times = []
    for _ in range(reps):
        start = time.perf_counter()
        batch_dls_step(chain, Q, U, 0.01, Z, backend=backend)
        times.append(time.perf_counter() - start)
    return float(np.median(times) / n_arms * 1e6)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=20000)
    parser.add_argument("--reps", type=int, default=30)
    args = parser.parse_args()
    print(f"numba: {_kernels.HAVE_NUMBA}, load average: {os.getloadavg()}")
    print(f"timer floor (empty call): {per_call_median(lambda: None, args.calls):.3f} µs")
    for make in (paper_arm, panda):
        chain = make()
        kin = _kernels.CompiledKinematics(chain)
        print(f"\n{chain.name} (n={chain.n}), warm-up {kin.warmup():.2f} s")
        q = np.random.default_rng(1).uniform(-1.0, 1.0, chain.n)  # [rad]
        u, z, v = np.full(3, 0.01), np.zeros(chain.n), np.empty(chain.n)
        t_np = per_call_median(lambda q=q, chain=chain: chain.kinematics(q), args.calls)
        t_c = per_call_median(lambda q=q, kin=kin: kin.update(q), args.calls)
        t_dls = per_call_median(lambda kin=kin, u=u, z=z, v=v: kin.dls(u, 0.01, z, v), args.calls)
        print(f"  DHChain.kinematics          {t_np:8.2f} µs/call")
        print(f"  CompiledKinematics.update   {t_c:8.2f} µs/call   ({t_np / t_c:.0f}x)")
        print(f"  dls_kernel                  {t_dls:8.2f} µs/call")
        for backend in available_backends():
            threads = [None]
            if backend == "numba":
                import numba

                threads = [1, numba.config.NUMBA_NUM_THREADS]
            for nt in threads:
                if nt is not None:
                    numba.set_num_threads(nt)
                label = backend if nt is None else f"{backend}, {nt} thread(s)"
                t_arm = per_arm_median(chain, backend, 10_000, args.reps)
                print(f"  batch_dls_step N=10,000 [{label}] {t_arm:6.3f} µs/arm")


if __name__ == "__main__":
    main()
