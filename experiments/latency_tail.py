"""Where the per-step latency tail (p99 / median) of the compiled steps comes from.

    python -m experiments.latency_tail --out DIR [--quick] [--steps N]

In one process, interleaved as ``qpik bench`` does (rounds of :data:`BLOCK` consecutive calls,
workloads in a shuffled order per round, GC off while timing), each call timed alone with
``time.perf_counter``:

* ``timer``: an empty timed call (the timer's floor and its own tail);
* ``machine floor, <t> µs``: a compiled kernel of fixed work and no allocation (a fixed number
  of multiply-adds on a preallocated (n,) buffer), its length calibrated to each of
  :data:`FLOOR_US` (about the closed-form and the QP step's): whatever tail it shows is the
  machine's, not the code's;
* ``allocation``: ``np.empty(n)`` and a small frozen dataclass, what every step allocates;
* ``closed form, preallocated``: :meth:`CompiledKinematics.update` and
  :meth:`CompiledKinematics.dls` into a preallocated ``v``: the closed form's compiled work with
  no allocation;
* ``dls step``, ``qp daqp step``: :class:`DLSController.step`, :class:`QPController.step`, the
  bench's ``dls`` and ``qp daqp fast`` cases (one array and one result object per step);
* ``dls step, cold``, ``qp daqp step, cold``: the same, each call preceded (untimed) by one
  step of the qpsolvers path (``fast_path=False``, ~0.4 ms of numpy, scipy and solver code):
  what the first call of a block meets in ``qpik bench``, whose other cases ran in between.

Each runs under three CPU affinities, alternating by round: any CPU (the scheduler's choice),
and pinned to each CPU in turn (``os.sched_setaffinity(0, {cpu})``). Reported per workload and
affinity: median, p99, p99.9 [µs], p99 / median, and the share of calls slower than three
medians; and for the machine floor, how the slow calls cluster in time (runs of consecutive
slow calls: one long preemption stalls several calls, a timer interrupt one).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qpik.compiled.chain_arrays import CompiledKinematics
from qpik.compiled.jit import jit
from qpik.config import ControllerConfig
from qpik.controller import DLSController, QPController
from qpik.errors import InvalidInputError
from qpik.robots import BUILTIN

NAME = "latency_tail"
SEED = 14
ARM = "paper_arm"
FLOOR_US = (3.0, 5.0)  # medians of the fixed compiled workloads [µs] (closed form, QP step)
FULL_STEPS = 20_000  # timed calls per workload and affinity
QUICK_STEPS = 600
BLOCK = 100  # consecutive calls per workload and round


@jit()
def fixed_work(reps, buf):
    """``reps`` sweeps of ``buf ← 0.999 buf + 1e-3`` over the (n,) buffer: fixed work, no
    allocation; returns ``buf[0]``."""
    for _ in range(reps):
        for k in range(buf.shape[0]):
            buf[k] = 0.999 * buf[k] + 1e-3
    return buf[0]


@dataclass(frozen=True)
class _Result:
    """The shape of a step result (an array and a few scalars)."""

    v: np.ndarray
    status: int
    ratio: float


Call = Callable[[int], Any]
Workload = tuple[Call, Call | None]
"""``(fn, before)``: ``fn(i)`` is timed; ``before(i)``, if any, runs untimed just before it."""


def calibrate(target_us: float, buf: np.ndarray) -> int:
    """The ``reps`` for which :func:`fixed_work` takes ``target_us`` [µs] (median of 200)."""
    fixed_work(1, buf)
    reps = 16
    while True:
        t = np.empty(200)
        for i in range(t.size):
            t0 = time.perf_counter()
            fixed_work(reps, buf)
            t[i] = time.perf_counter() - t0
        med = float(np.median(t) * 1e6)
        if med >= target_us or reps > 1 << 20:
            return max(1, round(reps * target_us / med))
        reps *= 2


def workloads(rng: np.random.Generator) -> dict[str, Workload]:
    """The timed calls, each ``fn(i)`` for state index ``i`` (module doc)."""
    robot = BUILTIN[ARM]()
    n = robot.n
    lim = robot.limits
    Q = rng.uniform(np.maximum(lim.q_min, -np.pi) + 0.1, np.minimum(lim.q_max, np.pi) - 0.1,
                    (512, n))  # fmt: skip
    V = np.zeros((512, n))
    U = rng.normal(scale=0.05, size=(512, 3))  # [m/s]
    Qr, Vr, Ur = list(Q), list(V), list(U)
    settings = {"solver": "daqp", "damping": 0.01, "nullspace_gain": 50.0, "dt": 1e-3}
    config = ControllerConfig(**settings)
    dls, qp = DLSController(robot, config), QPController(robot, config)
    slow = QPController(robot, ControllerConfig(**settings, fast_path=False))
    kin, v_out, z = CompiledKinematics(robot), np.empty(n), np.zeros(n)
    buf = np.full(n, 0.5)
    floors: dict[str, Workload] = {}
    for us in FLOOR_US:
        reps = calibrate(us, buf)
        floors[f"machine floor, {us:g} µs"] = (lambda i, r=reps: fixed_work(r, buf), None)
    empty = np.empty

    def closed_form(i: int) -> Any:
        kin.update(Qr[i % 512])
        return kin.dls(Ur[i % 512], 0.01, z, v_out)

    def dls_step(i: int) -> Any:
        return dls.step(Qr[i % 512], Vr[i % 512], Ur[i % 512])

    def qp_step(i: int) -> Any:
        return qp.step(Qr[i % 512], Vr[i % 512], Ur[i % 512])

    def other(i: int) -> Any:
        return slow.step(Qr[(i + 7) % 512], Vr[(i + 7) % 512], Ur[(i + 7) % 512])

    return {
        "timer": (lambda i: None, None),
        **floors,
        "allocation": (lambda i: _Result(empty(n), 0, 1.0), None),
        "closed form, preallocated": (closed_form, None),
        "dls step": (dls_step, None),
        "qp daqp step": (qp_step, None),
        "dls step, cold": (dls_step, other),
        "qp daqp step, cold": (qp_step, other),
    }


def affinities() -> dict[str, set[int] | None]:
    """``"any"`` (every allowed CPU) and ``"cpu k"`` for each allowed CPU; only ``"any"``
    (``None``: left alone) where the OS has no ``sched_setaffinity`` (not Linux)."""
    if not hasattr(os, "sched_setaffinity"):
        return {"any": None}
    allowed = os.sched_getaffinity(0)
    return {"any": set(allowed), **{f"cpu {c}": {c} for c in sorted(allowed)}}


def measure(
    calls: dict[str, Workload],
    masks: dict[str, set[int] | None],
    steps: int,
    rng: np.random.Generator,
) -> dict[tuple[str, str], np.ndarray]:
    """Per-call times [s] of every workload under every affinity (module doc)."""
    keys = [(w, a) for a in masks for w in calls]
    times = {k: np.empty(steps) for k in keys}
    pc = time.perf_counter
    rounds = -(-steps // BLOCK)
    saved = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    gc.collect()
    gc.disable()
    try:
        for r in range(rounds):
            count = min(BLOCK, steps - r * BLOCK)
            for a in rng.permutation(list(masks)):
                if masks[a] is not None:
                    os.sched_setaffinity(0, masks[a])
                for w in rng.permutation(list(calls)):
                    (fn, before), out, pos = calls[w], times[(w, a)], r * BLOCK
                    fn(0)  # after a migration and the other workloads: one untimed call
                    for i in range(count):
                        if before is not None:
                            before(i)
                        t0 = pc()
                        fn(i)
                        out[pos + i] = pc() - t0
            gc.collect()
    finally:
        gc.enable()
        if saved is not None:
            os.sched_setaffinity(0, saved)
    return times


def summary(t: np.ndarray) -> dict[str, float]:
    """Median, p99, p99.9 [µs], p99 / median and the share of calls above 3 medians."""
    us = t * 1e6
    med = float(np.median(us))
    p99 = float(np.percentile(us, 99))
    slow = us > 3 * med
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[0], slow.astype(int), [0]]))))[::2]
    return {
        "median_us": med,
        "p99_us": p99,
        "p999_us": float(np.percentile(us, 99.9)),
        "p99_over_median": p99 / med,
        "share_above_3_medians": float(slow.mean()),
        "slow_runs": int(runs.size),
        "longest_slow_run": int(runs.max()) if runs.size else 0,
    }


def tables(result: dict[str, Any]) -> str:
    """The markdown report."""
    lines = [
        f"Per-call latency [µs] on {result['arm']} ({result['steps']} calls per row; GC off; "
        f"timer resolution {result['timer_resolution_s']:.0e} s; load average "
        f"{result['load_average']})",
        "",
        "| workload | affinity | median | p99 | p99.9 | p99 / median | > 3 medians | slow runs "
        "(longest) |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    for key, s in result["rows"].items():
        w, a = key.split(" @ ")
        lines.append(
            f"| {w} | {a} | {s['median_us']:.3g} | {s['p99_us']:.3g} | {s['p999_us']:.3g} | "
            f"{s['p99_over_median']:.2f} | {100 * s['share_above_3_medians']:.2f} % | "
            f"{s['slow_runs']} ({s['longest_slow_run']}) |"
        )
    return "\n".join(lines) + "\n"


def run(out_dir: str | Path, quick: bool = False, steps: int | None = None) -> dict[str, Any]:
    """Measure and write ``OUT/latency_tail.json`` and ``OUT/latency_tail.md``."""
    steps = int(steps) if steps is not None else (QUICK_STEPS if quick else FULL_STEPS)
    if steps < 1:
        raise InvalidInputError(f"steps must be an integer >= 1, got {steps}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    calls = workloads(rng)
    masks = affinities()
    for fn, before in calls.values():  # warm-up: compile, load caches
        for i in range(50):
            if before is not None:
                before(i)
            fn(i)
    times = measure(calls, masks, steps, rng)
    result: dict[str, Any] = {
        "arm": ARM,
        "steps": steps,
        "timer_resolution_s": time.get_clock_info("perf_counter").resolution,
        "load_average": [round(x, 2) for x in os.getloadavg()],
        "rows": {f"{w} @ {a}": summary(t) for (w, a), t in times.items()},
    }
    table = tables(result)
    result["table"] = table
    (out / f"{NAME}.json").write_text(json.dumps(result, indent=2) + "\n")
    (out / f"{NAME}.md").write_text(table)
    return result


def main(argv: list[str] | None = None) -> int:
    """``python -m experiments.latency_tail --out DIR [--quick] [--steps N]``."""
    parser = argparse.ArgumentParser(prog=f"python -m experiments.{NAME}", description=__doc__)
    parser.add_argument("--out", default=f"results/{NAME}", metavar="DIR", help="output folder")
    parser.add_argument("--quick", action="store_true", help=f"{QUICK_STEPS} calls per row")
    parser.add_argument("--steps", type=int, default=None, metavar="N", help="calls per row")
    args = parser.parse_args(argv)
    print(run(args.out, args.quick, args.steps)["table"])
    return 0


if __name__ == "__main__":
    sys.exit(main())
