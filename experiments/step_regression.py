"""The default scenario's cycle time on two checkouts of qpik, measured side by side.

    python -m experiments.step_regression --old DIR [--new DIR] [--rounds R] [--block B]

``DIR`` is the root of a checkout (``git worktree add /tmp/old <commit>``); ``--new``
defaults to this checkout. Each checkout runs in its own long-lived worker process
(``PYTHONPATH=DIR``, the same Python), built once: the ``qpik:default.toml`` scenario's
controller, the online cold start (:class:`~qpik.motion.ColdStart`, planned at construction as
``qpik run`` does) and its closed loop (:meth:`~qpik.sim.simulate.Setup.new_loop`), driven
through the move, the handover and :data:`SETTLE` cycles of tracking. The parent then asks
the workers for blocks in turn, alternating which goes first each round, so that both see the
same machine load; a block is timed with ``time.perf_counter`` around each call:

* ``cycle``: ``B`` tracking cycles ``ColdStart.step(q_cmd, v_prev, x̂, a_prev)`` on the
  closed loop (the loop's ``observe``/``apply`` are outside the timed call) — what
  ``qpik run`` reports as ``step_time_median`` for most of its steps;
* ``controller``: ``B`` calls of the controller's ``step(q, v_prev, u, a_prev=...)`` at the
  loop's last state with a fixed ``u``: the QP step alone;
* ``run``: one whole ``simulate`` of the scenario (cold start + tracking): the median of its
  logged ``compute_time`` — ``qpik run --config qpik:default.toml --json``'s
  ``step_time_median`` — and of its cold-start and tracking parts.

Reported per quantity and checkout: the median over rounds of the block medians [µs], and the
ratio new / old of those medians (same rounds, same load). JIT compilation and the numba cache
of a fresh checkout are done before the first round (a warm-up block each).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
#: tracking cycles driven before timing (past the handover blend and the clock's ramp-in)
SETTLE = 600
#: the fixed task velocity of the ``controller`` block [m/s]
U = (0.01, 0.005, -0.002)
QUANTITIES = ("cycle", "controller", "run_all", "run_cold", "run_tracking")


# ----------------------------------------------------------------------------- worker
class _Worker:
    """The scenario's motion on its closed loop, built in the worker process."""

    def __init__(self) -> None:
        from qpik.controller import QPController
        from qpik.motion import ColdStart
        from qpik.sim.scenario import load_scenario
        from qpik.sim.simulate import Setup, drive_motion

        self.scenario = load_scenario()
        setup = Setup.from_scenario(self.scenario)
        cs = self.scenario.cold_start
        self.loop = setup.new_loop(None)
        cfg = setup.controller.model_copy(update={"scale_weight": cs.scale_weight})
        self.motion = ColdStart.from_config(
            QPController(setup.robot, cfg),
            setup.x_start,
            cs,
            trajectory=setup.trajectory,
            gain=setup.gain,
            ramp_time=self.scenario.tracking.ramp_time,
            q=setup.q_home,
        )
        drive_motion(self.loop, self.motion, SETTLE)
        self.u = np.array(U)

    def cycle(self, block: int) -> dict[str, float]:
        loop, motion, pc = self.loop, self.motion, time.perf_counter
        ts = np.empty(block)
        for i in range(block):
            x_hat = loop.observe()
            t0 = pc()
            out = motion.step(loop.q_cmd, loop.v_prev, x_hat, a_prev=loop.a_prev)
            ts[i] = pc() - t0
            loop.apply(
                out.v,
                x_ref=out.reference,
                x_target=out.target,
                phase=2,
                status=out.step.status.value,
                scale=out.scale,
                compute_time=out.solve_time,
            )
        return {"cycle": float(np.median(ts))}

    def controller(self, block: int) -> dict[str, float]:
        ctl, pc = self.motion.controller, time.perf_counter
        q, v, a, u = (
            self.loop.q_cmd.copy(),
            self.loop.v_prev.copy(),
            self.loop.a_prev.copy(),
            self.u,
        )
        ts = np.empty(block)
        for i in range(block):
            t0 = pc()
            ctl.step(q, v, u, a_prev=a)
            ts[i] = pc() - t0
        return {"controller": float(np.median(ts))}

    def run(self, _block: int) -> dict[str, float]:
        from qpik.sim.simulate import simulate

        log = simulate(self.scenario)
        ct, h = log.compute_time, log.handover_index
        return {
            "run_all": float(np.median(ct)),
            "run_cold": float(np.median(ct[:h])),
            "run_tracking": float(np.median(ct[h:])),
        }


def worker() -> int:
    """Answer ``KIND BLOCK`` lines on stdin with one JSON line each (module doc)."""
    import qpik

    w = _Worker()
    print(json.dumps({"ready": str(Path(qpik.__file__).parents[1])}), flush=True)
    for line in sys.stdin:
        kind, block = line.split()
        print(json.dumps(getattr(w, kind)(int(block))), flush=True)
    return 0


# ----------------------------------------------------------------------------- parent
class _Checkout:
    def __init__(self, name: str, root: Path) -> None:
        env = {**os.environ, "PYTHONPATH": str(root)}
        self.name = name
        self.proc = subprocess.Popen(
            [sys.executable, str(Path(__file__).resolve()), "--worker"],
            cwd=root,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        self.root = json.loads(self._line())["ready"]

    def _line(self) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError(f"the {self.name} worker exited (code {self.proc.wait()})")
        return line

    def ask(self, kind: str, block: int) -> dict[str, float]:
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"{kind} {block}\n")
        self.proc.stdin.flush()
        out: dict[str, float] = json.loads(self._line())
        return out

    def close(self) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.close()
        self.proc.wait()


def compare(old: Path, new: Path, rounds: int, block: int, runs: int) -> dict[str, Any]:
    """Alternate the two workers for ``rounds`` rounds (module doc)."""
    sides = [_Checkout("old", old), _Checkout("new", new)]
    samples: dict[str, dict[str, list[float]]] = {
        s.name: {q: [] for q in QUANTITIES} for s in sides
    }
    try:
        for s in sides:  # warm-up
            s.ask("cycle", block)
            s.ask("controller", block)
        for r in range(rounds):
            order = sides if r % 2 == 0 else sides[::-1]
            kinds = ["cycle", "controller"] + (["run"] if r < runs else [])
            for kind in kinds:
                for s in order:
                    for key, value in s.ask(kind, block).items():
                        samples[s.name][key].append(value)
    finally:
        for s in sides:
            s.close()
    medians = {
        name: {q: float(np.median(v)) * 1e6 for q, v in per.items() if v}
        for name, per in samples.items()
    }
    ratio = {q: medians["new"][q] / medians["old"][q] for q in medians["new"]}
    return {
        "old": sides[0].root,
        "new": sides[1].root,
        "rounds": rounds,
        "block": block,
        "runs": runs,
        "median_us": medians,
        "ratio_new_over_old": ratio,
    }


def main(argv: list[str] | None = None) -> int:
    """Parse the arguments, compare, print the table and the JSON (module doc)."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--old", type=Path, help="root of the reference checkout")
    p.add_argument("--new", type=Path, default=ROOT, help="root of the checkout to compare")
    p.add_argument("--rounds", type=int, default=30, help="alternations (default 30)")
    p.add_argument("--block", type=int, default=400, help="timed calls per block (default 400)")
    p.add_argument("--runs", type=int, default=6, help="rounds with a whole run (default 6)")
    p.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.worker:
        return worker()
    if args.old is None:
        p.error("--old DIR is required")
    res = compare(args.old.resolve(), args.new.resolve(), args.rounds, args.block, args.runs)
    print(f"old: {res['old']}\nnew: {res['new']}")
    print(f"{'quantity':14s} {'old [µs]':>9s} {'new [µs]':>9s} {'new/old':>8s}")
    for q, r in res["ratio_new_over_old"].items():
        o, n = res["median_us"]["old"][q], res["median_us"]["new"][q]
        print(f"{q:14s} {o:9.2f} {n:9.2f} {r:8.3f}")
    print(json.dumps(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
