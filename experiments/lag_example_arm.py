"""Where the shipped MJCF example arm's executed line deviation comes from, actuator model on.

    python -m experiments.lag_example_arm --out DIR

``qpik:example_arm.toml`` (its own velocity servos; ``cold_start.actuator_lag = "plant"``,
``reference_lag = 0``), noise off, 0.3 s of tracking, three feedback estimates: the shipped
fusion estimator (``τ_b`` = 0.1 s), the same with a faster bias filter (``τ_b`` = 0.03 s), and
the measurement itself (noise off: ``x̂`` is the true end effector). The last leaves only what
the compensation's model (the coupled lag ``diag(k_v)⁻¹ M(q_home)``, no Coriolis or gravity
change along the move) misses; the difference to the first is the estimator's prediction error.
Measured by :mod:`qpik.sim.metrics` on the executed plant: the largest distance of the actual
end effector from the segment (``max_path_deviation``), the actual (sample, joint) pairs over
the velocity, acceleration and jerk limits, the synchronisation time.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from qpik.sim.simulate import simulate

from .common import exit_main, metrics_dict, write_json
from .lag_cold_start import _shipped

NAME = "lag_example_arm"
ESTIMATES = {
    "fusion (shipped, tau_b 0.1 s)": {},
    "fusion, tau_b 0.03 s": {"estimator_time_constant": 0.03},
    "measurement (true x, noise off)": {"estimator": "measurement"},
}


def run(out: Path, quick: bool = False, **_: Any) -> dict[str, Any]:
    """The deviation with each feedback estimate (module doc)."""
    base = _shipped("example_arm.toml")
    result: dict[str, Any] = {"rows": {}, "summary": []}
    for name, plant in ESTIMATES.items():
        sc = base.replace(tracking={"duration": 0.3}, plant={"noise_std": 0.0, **plant})
        m = metrics_dict(simulate(sc), sc)
        over = [m["over_limits"][f"{q}_actual"] for q in ("velocity", "acceleration", "jerk")]
        row = {
            "deviation_m": m["max_path_deviation"],
            "over_actual": over,
            "sync_s": m["sync_time"],
        }
        result["rows"][name] = row
        result["summary"].append(
            f"example arm, noise off, {name}: deviation {row['deviation_m'] * 1e3:.4g} mm, "
            f"actual v/a/j over {over[0]}/{over[1]}/{over[2]}, sync {row['sync_s']} s"
        )
    write_json(Path(out) / f"{NAME}.json", result)
    return result


if __name__ == "__main__":
    exit_main(run, NAME)
