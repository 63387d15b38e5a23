"""CI-sized soak of :mod:`experiments.long_run` (the full one is 10⁶ steps).

2·10⁴ closed-loop steps (20 s simulated) with sensor noise, random target switches (some
unreachable) and NaN sensor dropouts: no non-finite command, no sample over a limit, no drift of
the commanded position, a bounded estimate; then a traced run whose Python allocations must not
grow with the number of steps.
"""

from __future__ import annotations

import numpy as np

from experiments.long_run import soak


def test_soak_2e4_steps_no_nan_no_violation_no_drift() -> None:
    res = soak(20_000, seed=0, trace_memory=False)
    assert res.non_finite_commands == 0
    assert res.total_violations == 0, (res.violations, res.max_excess)
    assert res.target_switches >= 10 and res.dropouts >= 5  # the stressors really happened
    assert res.statuses.get("unreachable", 0) > 0  # some targets were out of reach
    # q_cmd integrated here and by the plant: the same additions, bit for bit
    assert res.max_cmd_drift == 0.0
    # the fusion estimate tracks the truth: the bias filter's noise (~0.02 mm per axis at
    # σ = 0.5 mm) and model-free transients stay far below 1 mm
    assert res.max_estimate_error < 1e-3


def test_soak_python_allocations_do_not_grow() -> None:
    """tracemalloc over 2000 steps, sampled every 40: a leak of one small array per step
    (≥ 100 B) would show as a slope of ≥ 100 B/step; allow 10 B/step for allocator noise."""
    res = soak(2000, seed=2, memory_samples=50, trace_memory=True)
    assert res.total_violations == 0
    assert np.isfinite(res.tracemalloc_slope)
    assert res.tracemalloc_slope < 10.0, res.tracemalloc_slope
    assert max(res.tracemalloc_bytes) < 5e6  # [B]: a few MB at most for the whole loop
