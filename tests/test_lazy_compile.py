"""A controller compiles only the kernels of the step it runs (the entry kernels are lazy).

Each check runs in a new process (the kernels compiled by other tests of this session would
hide what a first step compiles); the kernels load from numba's cache after the first run.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from qpik.compiled.jit import HAVE_NUMBA

pytestmark = pytest.mark.skipif(not HAVE_NUMBA, reason="the kernels are compiled with numba")
ROOT = Path(__file__).resolve().parents[1]

PROBE = r"""
import json, sys
import numpy as np
import qpik
from qpik.compiled import daqp_direct, levels_kernels, step_kernels, tasks_kernels
from qpik.tasks import PoseTask, PostureTask

ENTRIES = ["dls_hot_kernel", "qp_build_kernel", "qp_finish_kernel", "state_kernel"]


def compiled():
    return {
        "entries": [k for k in ENTRIES if k in vars(step_kernels)],
        "qp_daqp": "qp_daqp_kernel" in vars(daqp_direct),
        "advance": levels_kernels.levels_advance.cache_info().currsize,
        "levels_daqp": levels_kernels.levels_daqp.cache_info().currsize,
        "tasks_daqp": tasks_kernels.tasks_daqp.cache_info().currsize,
        "batch": "qpik.compiled.batch_kernels" in sys.modules,
    }


robot = qpik.robots.example_arm7()
cfg = qpik.ControllerConfig.from_dict({"solver": "daqp", "dt": 1e-3})
ctrl = qpik.QPController(robot, cfg)
after = {"construct": compiled()}
q = 0.5 * (robot.limits.q_min + robot.limits.q_max)
v = np.zeros(robot.n)
pose, posture = PoseTask(robot.pose(q), gain=10.0), PostureTask(q, gain=1.0)
res = ctrl.step(q, v, tasks=[[pose], [posture]])
after["tasks"] = compiled()
after["tasks_engine"] = ctrl.tasks_engine
after["tasks_v_finite"] = bool(np.all(np.isfinite(res.v)))
res = ctrl.step(q, v, np.array([0.01, 0.0, 0.0]))
after["u"] = compiled()
after["engine"] = ctrl.engine
qpik.DLSController(robot, qpik.ControllerConfig()).step(q, v, np.array([0.01, 0.0, 0.0]))
after["dls"] = compiled()
print(json.dumps(after))
"""


@pytest.fixture(scope="module")
def probe() -> dict:
    out = subprocess.run(
        [sys.executable, "-c", PROBE], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_constructing_a_controller_compiles_no_entry_kernel(probe: dict) -> None:
    assert probe["construct"] == {
        "entries": [], "qp_daqp": False, "advance": 0, "levels_daqp": 0, "tasks_daqp": 0,
        "batch": False,
    }  # fmt: skip


def test_the_tasks_form_compiles_its_program_kernel_only(probe: dict) -> None:
    """The strict tasks form of built-in tasks with daqp runs one kernel (``tasks_daqp``, the
    task program of qpik.engine.tasks): neither the u-form entries, nor the fused u-form daqp
    kernel, nor the cascade's own entries (``levels_daqp``, the Python-route stage kernel)
    compile."""
    assert probe["tasks_engine"] == "daqp-direct" and probe["tasks_v_finite"]
    assert probe["tasks"] == {
        "entries": [], "qp_daqp": False, "advance": 0, "levels_daqp": 0, "tasks_daqp": 1,
        "batch": False,
    }  # fmt: skip


def test_the_other_steps_still_compile_their_kernels_on_use(probe: dict) -> None:
    """The u-form step with daqp compiles the fused kernel (no build/finish entries, which
    only the other solvers call); the DLS controller its own entry."""
    assert probe["engine"] == "daqp-direct"
    assert probe["u"]["qp_daqp"] and probe["u"]["entries"] == []
    assert probe["dls"]["entries"] == ["dls_hot_kernel"]


def test_a_fused_daqp_kernel_that_does_not_compile_leaves_the_step_to_daqp_model(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The fused kernel is compiled on the first u-form step; where it does not compile
    (``qp_daqp_kernel`` None) that step and the next run daqp.Model between the build and
    finish kernels, with the velocity of the fused kernel (the same QP, daqp's self-checked
    bitwise agreement)."""
    import numpy as np

    import qpik
    from qpik.compiled import daqp_direct

    robot = qpik.robots.example_arm7()
    cfg = qpik.ControllerConfig.from_dict({"solver": "daqp", "dt": 1e-3})
    q = 0.5 * (robot.limits.q_min + robot.limits.q_max)
    v, u = np.zeros(robot.n), np.array([0.05, -0.02, 0.01])
    fused = qpik.QPController(robot, cfg)
    if fused.engine != "daqp-direct":
        pytest.skip("daqp's C routines are not bound here")
    ref = [fused.step(q, v, u).v, fused.step(q, v + 0.01, u).v]
    monkeypatch.setattr(daqp_direct, "qp_daqp_kernel", None, raising=False)
    ctrl = qpik.QPController(robot, cfg)
    got = [ctrl.step(q, v, u).v, ctrl.step(q, v + 0.01, u).v]
    assert ctrl.engine == "daqp-model"
    np.testing.assert_allclose(got, ref, rtol=0.0, atol=1e-12)
