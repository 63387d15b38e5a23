"""The configuration of the cold start: the ``[cold_start]`` table of a scenario."""

from __future__ import annotations

import math
from typing import Any, ClassVar, Literal

from pydantic import Field, field_validator

from ..config import StrictModel, Vector

__all__ = ["ColdStartConfig"]


class ColdStartConfig(StrictModel):
    """Cold start (docs/design.md §6). See :mod:`qpik.cold_start` for the meaning of each field."""

    table: ClassVar[str] = "cold_start"

    mode: Literal["motion", "static"] = "motion"
    q_home: Vector | None = None  # [rad]; None: 0.5 rad on every joint
    tolerance: float = Field(default=1e-4, gt=0.0)  # ε [m]
    max_iterations: int = Field(default=20, ge=1)  # static mode hard cap
    static_damping: float = Field(default=0.01, ge=0.0)  # λ of the static iterations [m]
    static_nullspace_gain: float = Field(default=0.05, ge=0.0)  # k per iteration [rad / (m³/rad)]
    damping: float = Field(default=1e-3, ge=0.0)  # λ during the motion [m]
    nullspace_gain: float = Field(default=300.0, ge=0.0)  # k during the motion [rad/s / (m³/rad)]
    speed_fraction: float = Field(
        default=1.0, gt=0.0, le=1.0
    )  # η, share of the joint limits planned
    scale_weight: float = Field(default=0.01, gt=0.0)  # μ of the QP's task scaling [1]
    time_cap: float = Field(default=10.0, gt=0.0)  # hard cap on the motion [s]
    handover: Literal["smooth", "linear"] = "smooth"
    blend_time: float = Field(default=0.05, ge=0.0)  # [s] of the λ, k interpolation at the handover
    # the joints' first-order lag T_j [s] (qpik.motion.actuator): a number, one per joint, or
    # "plant" (the plant's own: plant.lag, or the MuJoCo servos' time constants), "identify"
    # (identified before the move from the measured joints, qpik.motion.identify_phase);
    # None: off
    actuator_lag: float | list[float] | Literal["plant", "identify"] | None = None
    reference_lag: float | None = Field(default=None, ge=0.0, le=10.0)  # T_r [s]

    @field_validator("actuator_lag", mode="before")
    @classmethod
    def _lag_values(cls, value: Any) -> Any:
        if value is None or value in ("plant", "identify"):
            return value
        items = list(value) if isinstance(value, (list, tuple)) else [value]
        for i, x in enumerate(items):
            real = isinstance(x, (int, float)) and not isinstance(x, bool)
            if not real or not math.isfinite(x) or not 0.0 <= x <= 10.0:
                where = "" if not isinstance(value, (list, tuple)) else f"[{i}]"
                raise ValueError(
                    f"actuator_lag{where}={x!r} must be a time constant in [0, 10] s, a list of "
                    "them (one per joint), 'plant' or 'identify'"
                )
        return value
