"""An animated GIF of a run: the arm's links moving, the straight line, the path, the target.

The packaged URDF pose scenario (the 7-joint example arm moves its tool 172 mm and 30° to a
pose and holds it) is simulated, and ``qpik.viz.animate_log`` draws the log's actual joint
positions frame by frame with matplotlib and pillow (the ``qpik[plots]`` extra). The same
picture from the command line: ``qpik run --config FILE --animate motion.gif``.
Headless; writes ``motion.gif`` (or ``$QPIK_EXAMPLE_OUT``) and prints its frame count.
Run: ``python examples/animate_run.py`` (``QPIK_EXAMPLE_QUICK=1``: fewer frames).
"""

import os
from importlib import resources

from PIL import Image

from qpik.sim.scenario import load_scenario
from qpik.sim.simulate import simulate
from qpik.viz import animate_log

QUICK = bool(os.environ.get("QPIK_EXAMPLE_QUICK"))
OUT = os.environ.get("QPIK_EXAMPLE_OUT", "motion.gif")


def main() -> None:
    path = resources.files("qpik") / "data" / "urdf_pose.toml"  # a shipped scenario
    scenario = load_scenario(str(path)).replace(tracking={"duration": 0.2 if QUICK else 0.5})
    log = simulate(scenario)  # q_act (N+1, n) [rad], x_act, x_target (N+1, 3) [m], ...
    robot = scenario.build_robot()
    animate_log(log, robot, OUT, fps=20, max_frames=12 if QUICK else 60)  # fps [1/s]
    with Image.open(OUT) as gif:
        print(f"wrote: {OUT}")
        print(f"frames: {gif.n_frames}")
        print(f"size: {gif.size[0]} x {gif.size[1]} px")
    print(f"run: {log.t[-1]:.2f} s, handover at {log.handover_time:.3f} s")


if __name__ == "__main__":
    main()
