"""Where the tasks form's cycle goes: the README's weighted Panda cycle, part by part.

    python -m experiments.tasks_cycle_parts [--calls N] [--arm panda|panda_urdf]

The cycle of ``qpik bench``'s weighted tasks case (:func:`experiments.bench_step.tasks_form_cases`:
a ``PoseTask`` beside a ``PostureTask`` of weight :data:`~experiments.bench_step.
POSTURE_COST` ², ``λ`` = 1e-6 m, ``pose.set_target(T)`` then ``QPController.step(q, v, tasks=[pose,
posture], damping=λ)``)
on the bench's closed-loop states and pose targets, and its parts timed alone on the same
states, interleaved sample by sample (medians [µs]):

* ``cycle``: ``set_target`` + ``step``; ``set_target``; ``step`` (the target set untimed);
* ``program``: the task program's ``step`` (:class:`qpik.engine.tasks.TaskProgram`, what
  ``QPController.step`` calls): ``step − program`` is the controller's own Python;
* ``kernel``: the program's compiled call alone (:func:`qpik.compiled.tasks_kernels.tasks_daqp`
  on its buffers): ``program − kernel`` is the program's Python (gathering the tasks' live
  values, the output buffer, the result object);
* inside the kernel, each part called on its own from Python (so each includes one dispatch,
  listed apart as ``dispatch``: an empty compiled function of the kernel's ten arguments):
  ``kinematics`` (``tip_kinematics_packed``: pose, Jacobian, ∇w), ``rows`` (every task's rows,
  ``task_rows_kernel``), ``box`` (``joint_box_kernel``) and ``cascade`` (``levels_daqp_loop``:
  the QP's assembly, daqp and the polish), each at the state the kernel sees.

The parts read the program's private buffers: this is a profile, not an API.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from . import bench_step as bs


def parts_medians(arm: str = "panda", calls: int = 5000) -> dict[str, float]:
    """The medians [µs] of the module doc's parts on ``calls`` states."""
    import numba

    from qpik.compiled import tasks_kernels as tk
    from qpik.compiled.box import joint_box_kernel
    from qpik.compiled.kinematics import tip_kinematics_packed
    from qpik.compiled.levels_kernels import PHASE, START, levels_daqp_loop
    from qpik.controller import QPController
    from qpik.robots import BUILTIN
    from qpik.tasks import PoseTask, PostureTask

    rng = np.random.default_rng(bs.SEED)
    panda = BUILTIN["panda"]()
    robot = bs.panda_from_urdf(panda) if arm == "panda_urdf" else panda
    states = bs.closed_loop_states(panda, calls, rng)
    rotations = bs.pose_targets(panda, states, copy.deepcopy(rng))[0]
    targets = []
    for r, x in zip(rotations, states.X, strict=True):
        t = np.eye(4)
        t[:3, :3], t[:3, 3] = r, x
        targets.append(t)
    Q, V, _U = states.rows()
    ctrl = QPController(robot, bs._config("daqp"))
    pose = PoseTask(targets[0], gain=bs.GAIN)
    posture = PostureTask(states.Q[0], gain=bs.POSTURE_GAIN, weight=bs.POSTURE_COST**2)
    levels = [pose, posture]
    lam = 1e-6  # [m]: the bench's weighted case (the peers' QP)
    ctrl.step(Q[0], V[0], tasks=levels, damping=lam)
    prog = ctrl._program(levels)
    if prog is None:
        return {}
    space = prog._spaces[0]
    out = np.empty(prog._out_size)
    empty = np.zeros(0)
    G, h = prog._no_rows
    kernel, itab, fbuf, ws, handles = prog._kernel, prog._itab, prog._fbuf, space.ws, space.handles
    n = robot.n
    rows, rows0 = int(itab[tk.ROWS_]), int(itab[tk.ROWS0_])
    regions = tk.fbuf_regions.py_func(
        fbuf, n, rows, rows0, int(itab[tk.CONSTS_]), int(itab[tk.LIVE_]), int(itab[tk.ROBOT_])
    )
    c, live, rp, A, b, u_s, z, lim, kin, params, Jt, ut, st, W = regions[:14]
    pose_v = kin[:16].reshape((4, 4))
    jac = kin[16 : 16 + 6 * n].reshape((6, n))
    grad = kin[16 + 6 * n : 16 + 7 * n]
    levels_n = int(itab[tk.LEVELS_])
    at = int(itab[tk.OFFSETS_])
    offsets, wflags = itab[at : at + levels_n + 1], itab[at + levels_n + 1 : at + 2 * levels_n + 1]
    zz = z if itab[tk.HAS_Z] != 0 else empty
    lo, hi = out[n + 3 : 2 * n + 3], out[2 * n + 3 : 3 * n + 3]
    lo_src, hi_src = out[3 * n + 3 : 4 * n + 3], out[4 * n + 3 : 5 * n + 3]
    relaxed = out[5 * n + 3 : 6 * n + 3]
    params[0] = lam  # what the program's step sets before its kernel call
    lim_p = params[:4]
    kind = int(params[6])

    @numba.njit(cache=False)
    def nothing(a0, a1, a2, a3, a4, a5, a6, a7, a8, a9):  # type: ignore[no-untyped-def]
        return 0

    def at_state(i: int) -> None:  # the kernel's inputs at state i, untimed
        pose.set_target(targets[i])
        np.concatenate(prog._lives, out=prog._live)
        tip_kinematics_packed(Q[i], rp, kind, kin)
        tk.task_rows_kernel(Q[i], itab, c, live, pose_v, jac, grad, A, b, u_s, z, Jt, ut, st)
        box(i)

    def cascade(i: int) -> None:
        ws[PHASE] = START
        levels_daqp_loop(A, b, A, W, offsets, wflags, empty, zz, G, h, empty, lo, hi, lim_p, ws,
                         handles)  # fmt: skip

    def target(i: int) -> None:
        pose.set_target(targets[i])

    def step(i: int) -> None:
        ctrl.step(Q[i], V[i], tasks=levels, damping=lam)

    def cycle(i: int) -> None:
        target(i)
        step(i)

    args = (empty, itab, fbuf, ws, handles, out, G, h)

    def box(i: int) -> None:
        joint_box_kernel(Q[i], V[i], empty, params[4], params[5] != 0.0, lim, lo, hi, lo_src,
                         hi_src, relaxed)  # fmt: skip

    timed: dict[str, tuple[Callable[[int], Any] | None, Callable[[int], Any]]] = {
        "cycle": (None, cycle),
        "set_target": (None, target),
        "step": (target, step),
        "program": (target, lambda i: prog.step(Q[i], V[i], None, lam)),
        "kernel": (at_state, lambda i: kernel(Q[i], V[i], *args)),
        "dispatch": (None, lambda i: nothing(Q[i], V[i], *args)),
        "kinematics": (at_state, lambda i: tip_kinematics_packed(Q[i], rp, kind, kin)),
        "rows": (at_state, lambda i: tk.task_rows_kernel(Q[i], itab, c, live, pose_v, jac, grad, A,
                                                          b, u_s, z, Jt, ut, st)),
        "box": (at_state, box),
        "cascade": (at_state, cascade),
    }  # fmt: skip
    for setup, fn in timed.values():  # compile and warm up
        for i in range(3):
            if setup is not None:
                setup(i)
            fn(i)
    samples = {name: np.empty(calls) for name in timed}
    pc = time.perf_counter
    for i in range(calls):
        for name, (setup, fn) in timed.items():
            if setup is not None:
                setup(i)
            t0 = pc()
            fn(i)
            samples[name][i] = pc() - t0
    return {name: float(np.median(t) * 1e6) for name, t in samples.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m experiments.tasks_cycle_parts")
    parser.add_argument("--calls", type=int, default=5000, help="states timed (default 5000)")
    parser.add_argument("--arm", default="panda", choices=["panda", "panda_urdf"])
    args = parser.parse_args(argv)
    med = parts_medians(args.arm, args.calls)
    if not med:
        print("no task program here (numba or daqp's C routines missing)")
        return 1
    derived = {
        "controller_python": med["step"] - med["program"],
        "program_python": med["program"] - med["kernel"],
    }
    print(json.dumps({"arm": args.arm, "calls": args.calls, "medians_us": med,
                      "derived_us": derived}, indent=2))  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
