"""Controller configuration: validated, typed, loadable from a dict or a TOML file.

Every field is in SI units. Validation errors are raised as :class:`~qpik.errors.ConfigError`
naming the field, the offending value and what is valid; unknown keys list the valid keys.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np
import tomllib
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from .errors import ConfigError
from .robots.limits import JointLimits

LimitValue = float | list[float]


def _finite(name: str, value: float) -> float:
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


class LimitsOverride(BaseModel):
    """Override some of a robot's joint limits (scalars apply to every joint).

    ``q_min``/``q_max`` [rad], ``v_max`` [rad/s] > 0, ``a_max`` [rad/s²] > 0,
    ``j_max`` [rad/s³] > 0. Omitted fields keep the robot's own values.
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    q_min: LimitValue | None = None
    q_max: LimitValue | None = None
    v_max: LimitValue | None = None
    a_max: LimitValue | None = None
    j_max: LimitValue | None = None

    @field_validator("v_max", "a_max", "j_max")
    @classmethod
    def _positive(cls, value: LimitValue | None) -> LimitValue | None:
        if value is None:
            return value
        vals = np.atleast_1d(np.asarray(value, dtype=float))
        if not np.all(np.isfinite(vals)) or np.any(vals <= 0):
            raise ValueError(f"must be finite and > 0, got {value!r}")
        return value

    @field_validator("q_min", "q_max")
    @classmethod
    def _not_nan(cls, value: LimitValue | None) -> LimitValue | None:
        if value is not None and np.any(np.isnan(np.asarray(value, dtype=float))):
            raise ValueError(f"must not be NaN, got {value!r}")
        return value

    def apply(self, limits: JointLimits) -> JointLimits:
        """``limits`` with these overrides, validated for the robot's ``n``."""
        return limits.with_overrides(**self.model_dump())


class ControllerConfig(BaseModel):
    """Configuration of :class:`~qpik.controller.QPController` / ``DLSController``.

    Attributes
    ----------
    damping : float
        DLS damping ``λ`` [m] (units of ``J``), ``>= 0``. Weight of ``½λ²‖v − z‖²``.
    nullspace_gain : float
        ``k`` in ``z = k ∇w(q)`` [rad/s per m³ of manipulability gradient], ``>= 0``. Used when
        ``step`` gets no ``z``.
    solver : str
        QP solver name (see :func:`qpik.available_solvers`), e.g. ``"daqp"``, ``"proxqp"``,
        ``"osqp"``, ``"quadprog"``, ``"clarabel"``, ``"piqp"``.
    priority : {"weighted", "strict"}
        ``weighted``: ``½‖Jv − u‖² + ½λ²‖v − z‖²`` (exact twin of ``dls_step``); ``strict``:
        task first, then the secondary objective without degrading the task.
    dt : float
        Control period [s], ``> 0``.
    use_jerk : bool
        Apply the robot's jerk limit in the joint box (best effort, see :mod:`qpik.bounds`).
    fast_path : bool
        Use a persistent, warm-started solver workspace where qpik has one (daqp, proxqp, osqp);
        otherwise go through ``qpsolvers.solve_problem`` every step.
    strict_regularization : float
        Stage-1 regularisation ``ε`` [m] of the strict form (``½ε²‖v‖²``), ``>= 0``.
    scale_weight : float
        Weight ``μ`` [1] of ``½ μ ‖u_s‖² (1 − s)²`` in the task-scaling stage (relative to the
        squared norm of the scalable command), ``> 0``. At saturation the achieved task velocity
        misses the commanded direction by about ``μ ‖u_s‖`` [m/s]: small values make ``s`` drop to
        what the box allows instead of bending the direction.
    limits : LimitsOverride, optional
        Overrides of the robot's joint limits.
    solver_options : dict
        Extra keyword arguments for the solver (override qpik's accuracy settings).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    damping: float = Field(0.01, ge=0.0)  # [m]
    nullspace_gain: float = Field(0.0, ge=0.0)  # [rad/s / (m³/rad)]
    solver: str = "daqp"
    priority: Literal["weighted", "strict"] = "weighted"
    dt: float = Field(1e-3, gt=0.0, le=1.0)  # [s]
    use_jerk: bool = False
    fast_path: bool = True
    strict_regularization: float = Field(1e-5, ge=0.0)  # [m]
    scale_weight: float = Field(1e-5, gt=0.0)  # [1]
    limits: LimitsOverride | None = None
    solver_options: dict[str, Any] = Field(default_factory=dict)

    @field_validator("damping", "nullspace_gain", "dt", "strict_regularization", "scale_weight")
    @classmethod
    def _is_finite(cls, value: float, info: Any) -> float:
        return _finite(info.field_name, value)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "controller") -> ControllerConfig:
        """Validate a mapping into a config; errors name ``where.field``."""
        return validate_model(cls, data, where)

    @classmethod
    def from_toml(cls, path: str | Path, *, table: str | None = None) -> ControllerConfig:
        """Load from a TOML file (optionally from one ``[table]`` of it)."""
        data = load_toml(path)
        if table is not None:
            if table not in data:
                raise ConfigError(f"{path}: no [{table}] table (tables: {sorted(data)})")
            data = data[table]
        return cls.from_dict(data, where=table or str(path))


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file, raising :class:`ConfigError` with the file and line on a syntax error."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError(f"config file {str(p)!r} does not exist")
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: malformed TOML: {exc}") from exc


def validate_model(model: type[BaseModel], data: Any, where: str) -> Any:
    """``model.model_validate(data)`` with errors turned into one readable :class:`ConfigError`."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where} must be a table, got {type(data).__name__}")
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(_format_errors(model, exc, where)) from None


def _format_errors(model: type[BaseModel], exc: ValidationError, where: str) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(x) for x in (where, *err["loc"]))
        if err["type"] == "extra_forbidden":
            sub: Any = model
            for key in err["loc"][:-1]:
                field = sub.model_fields.get(key) if hasattr(sub, "model_fields") else None
                ann = getattr(field, "annotation", None)
                sub = next(
                    (a for a in getattr(ann, "__args__", (ann,)) if hasattr(a, "model_fields")),
                    None,
                )
            valid = sorted(sub.model_fields) if sub is not None else []
            parts.append(f"{loc}: unknown key; valid keys are {valid}")
        else:
            msg = err["msg"].removeprefix("Value error, ")
            parts.append(f"{loc}={err.get('input')!r}: {msg}")
    return "; ".join(parts)
