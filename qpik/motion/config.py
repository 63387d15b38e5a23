"""The configuration of the cold start: the ``[cold_start]`` table of a scenario."""

from __future__ import annotations

from typing import ClassVar, Literal

from pydantic import Field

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
