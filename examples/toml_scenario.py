"""A TOML scenario through the Python API: load, change, simulate, measure, check the limits.

``qpik.sim.scenario`` validates a scenario file (the packaged default here: the paper's arm,
its cold start and the ellipse, a 5 ms actuator lag and 0.5 mm sensor noise) into typed
tables; ``replace`` changes a few fields; ``simulate`` runs one method in the closed loop and
returns its log; ``compute_metrics`` and ``qpik.check_limits`` read the log.
Headless; prints the handover, the line deviation, the tracking error and the limit check.
Run: ``python examples/toml_scenario.py`` (``QPIK_EXAMPLE_QUICK=1``: a shorter run).
"""

import os

import qpik
from qpik.sim.metrics import compute_metrics
from qpik.sim.scenario import load_scenario
from qpik.sim.simulate import simulate

TRACKING = 1.0 if os.environ.get("QPIK_EXAMPLE_QUICK") else 3.0  # [s]


def main() -> None:
    scenario = load_scenario()  # or load_scenario("my.toml"), or Scenario.from_dict({...})
    robot = scenario.build_robot()
    for noise in (0.0, 0.0005):  # sensor noise σ per axis [m]
        run = scenario.replace(tracking={"duration": TRACKING}, plant={"noise_std": noise})
        log = simulate(run, "qpik")  # SimLog: every sample of the run, SI units
        m = compute_metrics(log, robot, window_skip=run.metrics.window_skip)
        limits = qpik.check_limits(log, robot)
        name = f"noise {noise * 1e3:g} mm"
        print(f"{name} handover: {m.handover_time:.3f} s")
        print(f"{name} line deviation: {m.max_path_deviation * 1e3:.4f} mm")
        print(f"{name} tracking RMS: {m.tracking_rms_true * 1e3:.4f} mm")
        print(f"{name} samples over limits: {limits.total}")


if __name__ == "__main__":
    main()
