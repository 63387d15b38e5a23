"""proxqp warm-started step after step stays at a handful of iterations.

Left to itself, proxqp carries the proximal parameters of the last solve into the next one; on
the bench's closed loop of the paper arm, after a hard step at state ~3714 they stayed small
and every later solve took 1,400–2,400 iterations (~6 ms instead of ~30 µs). qpik resets them
to proxqp's defaults before each warm-started solve (``qpik.solvers.backends.fresh_proximal``):
the answers are the same (polished onto the active set), the iteration counts stay small.
"""

from __future__ import annotations

import numpy as np
import pytest

from experiments.bench_step import _config, closed_loop_states, with_hot_path
from qpik.controller import QPController
from qpik.robots import paper_arm

pytest.importorskip("proxsuite")

ROBOT = paper_arm()
STATES = 4000  # past the hard step of the sequence (seed 8)


def _iterations(ctrl: QPController, hot: bool) -> np.ndarray:
    states = closed_loop_states(ROBOT, STATES, np.random.default_rng(8))
    Q, V, U = states.rows()
    ref = QPController(ROBOT, _config("daqp"))
    out = np.empty(STATES, dtype=int)
    for i in range(STATES):
        res = ctrl.step(Q[i], V[i], U[i])
        qp = ctrl._hot.solver._qp if hot else ctrl.solver._qp
        out[i] = qp.results.info.iter
        if i % 50 == 0:  # the same polished answer as the exact active-set solver
            np.testing.assert_allclose(res.v, ref.step(Q[i], V[i], U[i]).v, atol=1e-9)
    return out


def test_hot_path_proxqp_iterations_stay_small() -> None:
    ctrl = QPController(ROBOT, _config("proxqp"))
    assert ctrl.engine != "numpy"
    iters = _iterations(ctrl, hot=True)
    # a warm-started solve of this 5-variable box QP takes a few iterations; the carried-over
    # parameters made every solve after the hard step take over 1,000
    assert np.max(iters) < 300, (int(np.argmax(iters)), int(np.max(iters)))


def test_general_path_proxqp_iterations_stay_small() -> None:
    ctrl = with_hot_path(False, lambda: QPController(ROBOT, _config("proxqp")))
    assert ctrl.engine == "numpy"
    iters = _iterations(ctrl, hot=False)
    assert np.max(iters) < 300, (int(np.argmax(iters)), int(np.max(iters)))
