"""A live 3-D view of the arm in the browser while your own loop runs (viser).

``qpik.viz.live(robot)`` starts a viser server (the ``qpik[viz]`` extra) and returns a view;
open ``view.url`` in a browser and the arm moves as the loop calls ``view.update(q)``. The loop
here is the online cold start of the paper's arm to the start of an ellipse, then tracking.
Headless on its own (the page is served; nothing opens a window).
Run: ``python examples/live_view.py`` and open the printed address (port ``$QPIK_VIEW_PORT``,
default 8080; ``QPIK_EXAMPLE_QUICK=1``: a short run that does not wait for a viewer).
"""

import os
import time

import numpy as np

import qpik
import qpik.viz
from qpik.motion import ColdStart
from qpik.trajectory import Ellipse

QUICK = bool(os.environ.get("QPIK_EXAMPLE_QUICK"))
DT, DURATION = 1e-3, 1.0 if QUICK else 8.0  # control period [s], run [s]
DRAW_EVERY = 20  # cycles between redraws [1] (50 Hz)


def main() -> None:
    arm = qpik.robots.paper_arm()
    ellipse = Ellipse([0.070, 0.030, 0.060], [0.020, 0.010], [1, 0, 0], [0, 1, 0], period=5.0)
    ctrl = qpik.QPController(arm, qpik.ControllerConfig(dt=DT))
    q, v = np.full(arm.n, 0.5), np.zeros(arm.n)  # [rad], [rad/s]
    motion = ColdStart(ctrl, ellipse.position(0.0), trajectory=ellipse, q=q)
    view = qpik.viz.live(arm, q=q, port=int(os.environ.get("QPIK_VIEW_PORT", "8080")))
    print(f"view: {view.url}")
    if not QUICK:
        time.sleep(3.0)  # time to open the page [s]
    for k in range(round(DURATION / DT)):
        out = motion.step(q, v)
        v, q = out.v, q + out.v * DT
        if k % DRAW_EVERY == 0:
            view.update(q, target=out.target)  # q [rad], target [m]
            if not QUICK:
                time.sleep(DRAW_EVERY * DT)  # about real time
    print(f"phase: {motion.phase.value}")
    print(f"final error: {out.error * 1e3:.4f} mm")
    view.close()


if __name__ == "__main__":
    main()
