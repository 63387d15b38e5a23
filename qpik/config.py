"""Controller configuration: validated, typed, loadable from a dict or a TOML file.

Every field is in SI units. Validation errors are raised as :class:`~qpik.errors.ConfigError`
naming the field, the offending value and what is valid; unknown keys list the valid keys.
Types are strict (:class:`StrictModel`): no bool or string is taken for a number or a flag.
"""

from __future__ import annotations

import stat
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from contextvars import ContextVar
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal, TypeVar

import numpy as np
import tomllib
from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from ._resources import resolve_shipped, shipped
from ._validation import short_repr
from .errors import ConfigError, LimitsError
from .robots.limits import JointLimits, limit_array, valid_range

#: valid control period ``dt`` [s]: 10 µs to 1 s (see :mod:`qpik.robots.limits` for why the
#: limits and ``dt`` are bounded)
DT_RANGE = (1e-5, 1.0)

LimitValue = float | list[float]
M = TypeVar("M", bound="StrictModel")


def _plain(value: Any) -> Any:
    """numpy scalars and arrays as Python numbers and lists (bools stay bools, and fail)."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, (list, tuple)):
        return type(value)(_plain(v) for v in value)
    return value


#: whether a :func:`config_errors` block is active (pydantic calls the constructor of each
#: nested table inside the validation of the outer one, which reports the error once)
_VALIDATING: ContextVar[bool] = ContextVar("qpik_config_validating", default=False)


@contextmanager
def config_errors(model: type[BaseModel], where: str) -> Iterator[None]:
    """Turn pydantic's ``ValidationError`` raised inside into one :class:`ConfigError` line
    naming ``where.field``, the value and what is valid."""
    if _VALIDATING.get():  # inside an outer validation (a nested table): that one reports
        yield
        return
    token = _VALIDATING.set(True)
    try:
        yield
    except ValidationError as exc:
        raise ConfigError(_format_errors(model, exc, where)) from None
    finally:
        _VALIDATING.reset(token)


class StrictModel(BaseModel):
    """Base of every configuration table: strict types, unknown keys rejected, frozen.

    Every way of making one (the constructor, ``model_validate``, ``model_validate_json``,
    :func:`validate_model`, a class's ``from_dict`` / ``from_toml``) raises the same one-line
    :class:`~qpik.errors.ConfigError` on invalid input, never pydantic's ``ValidationError``.

    Strict means no coercion: a bool is not a number (``dt = true`` is an error, not 1 s), a
    string is not a number or a flag (``"0.001"``, ``use_jerk = "off"``), a float is not an
    integer (``seed = 1.0``). One conversion is allowed on purpose: an integer where a float
    is meant (TOML writes ``1`` for ``1.0``). Floats must be finite unless a field says
    otherwise. numpy scalars and arrays are taken as the Python numbers and lists they hold.
    """

    model_config = ConfigDict(strict=True, extra="forbid", frozen=True, allow_inf_nan=False)

    #: the table the model is read from: the prefix of the field names in its error messages
    #: (``controller.dt=1000: ...``)
    table: ClassVar[str] = "config"

    if not TYPE_CHECKING:  # type checkers keep pydantic's field-typed constructor signature

        def __init__(self, /, **data: Any) -> None:
            """Validate keyword arguments; failures are one :class:`ConfigError` (class doc)."""
            with config_errors(type(self), type(self).table):
                super().__init__(**data)

    @classmethod
    def model_validate(cls: type[M], obj: Any, **options: Any) -> M:
        """pydantic's ``model_validate``, raising :class:`ConfigError` (one line) on failure."""
        return cls.validate_table(obj, cls.table, **options)

    @classmethod
    def model_validate_json(cls: type[M], json_data: Any, **options: Any) -> M:
        """pydantic's ``model_validate_json``, raising :class:`ConfigError` on failure."""
        with config_errors(cls, cls.table):
            return super().model_validate_json(json_data, **options)

    @classmethod
    def model_validate_strings(cls: type[M], obj: Any, **options: Any) -> M:
        """pydantic's ``model_validate_strings``, raising :class:`ConfigError` on failure."""
        with config_errors(cls, cls.table):
            return super().model_validate_strings(obj, **options)

    @classmethod
    def validate_table(cls: type[M], obj: Any, where: str, **options: Any) -> M:
        """Validate ``obj``; a failure is one :class:`ConfigError` naming ``where.field``."""
        with config_errors(cls, where):
            return super().model_validate(obj, **options)

    @model_validator(mode="before")
    @classmethod
    def _numpy_to_python(cls, data: Any) -> Any:
        if isinstance(data, Mapping):
            return {k: _plain(v) for k, v in data.items()}
        return data


def as_tuple(value: Any) -> Any:
    """A list (a TOML array) as a tuple, for fixed-length fields; anything else unchanged."""
    return tuple(value) if isinstance(value, list) else value


def as_list(value: Any) -> Any:
    """A tuple as a list, for variable-length fields; anything else unchanged."""
    return list(value) if isinstance(value, tuple) else value


#: a variable-length vector field (a TOML array or a tuple)
Vector = Annotated[list[float], BeforeValidator(as_list)]


class LimitsOverride(StrictModel):
    """Override some of a robot's joint limits (scalars apply to every joint).

    ``q_min``/``q_max`` [rad], ``v_max`` [rad/s], ``a_max`` [rad/s²], ``j_max`` [rad/s³], each
    in the range of :mod:`qpik.robots.limits` (checked here, entry by entry, and again against
    the robot's joint count when applied). Omitted fields keep the robot's own values.
    """

    model_config = ConfigDict(allow_inf_nan=True)  # q_min = -inf, q_max = +inf: continuous
    table: ClassVar[str] = "limits"

    q_min: LimitValue | None = None
    q_max: LimitValue | None = None
    v_max: LimitValue | None = None
    a_max: LimitValue | None = None
    j_max: LimitValue | None = None

    @field_validator("q_min", "q_max", "v_max", "a_max", "j_max", mode="before")
    @classmethod
    def _in_range(cls, value: Any, info: Any) -> Any:
        if value is None:
            return value
        if isinstance(value, (list, tuple)):  # per joint: the message names the joint
            return limit_array(info.field_name, list(value)).tolist()
        try:
            return float(limit_array(info.field_name, value)[0])
        except LimitsError:
            real = isinstance(value, (int, float)) and not isinstance(value, bool)
            kind = "" if real else "a number or a list of numbers (not a bool or a string), "
            raise ValueError(f"must be {kind}{valid_range(info.field_name)}") from None

    def apply(self, limits: JointLimits, *, where: str = "controller.limits") -> JointLimits:
        """``limits`` with these overrides, validated for the robot's ``n``.

        Raises
        ------
        LimitsError
            Naming ``where`` (the table of the overrides), the limit, the joint and the value.
        """
        try:
            return limits.with_overrides(**self.model_dump())
        except LimitsError as exc:
            raise LimitsError(f"{where}: {exc}") from None


class ControllerConfig(StrictModel):
    """Configuration of :class:`~qpik.controller.QPController` / ``DLSController``.

    Attributes
    ----------
    damping : float
        DLS damping ``λ`` [m] (units of ``J``), in ``[0, 1e3]``. Weight of ``½λ²‖v − z‖²``.
        With ``λ = 0`` the weighted QP's minimiser is not unique; the controller then solves it as
        the strict form does: the task first (regularised by ``strict_regularization``), then the
        ``v`` closest to ``z`` that keeps it, i.e. with no bound active ``J⁺u + (I − J⁺J) z``, the
        ``λ → 0`` limit of the closed form. ``OPTIMAL``'s 1e-6 rad/s agreement with
        ``dls_step`` is tested for ``1e-4 ≤ λ ≤ 1`` m.
    nullspace_gain : float
        ``k`` in ``z = k ∇w(q)`` [rad/s per m³ of manipulability gradient], in ``[0, 1e6]``.
        Used when ``step`` gets no ``z``.
    solver : str
        QP solver name (see :func:`qpik.available_solvers`), e.g. ``"daqp"``, ``"proxqp"``,
        ``"osqp"``, ``"quadprog"``, ``"clarabel"``, ``"piqp"``.
    priority : {"weighted", "strict"}
        ``weighted``: ``½‖Jv − u‖² + ½λ²‖v − z‖²`` (exact twin of ``dls_step``); ``strict``:
        task first, then the secondary objective without degrading the task.
    dt : float
        Control period [s], in ``[1e-5, 1]`` (:data:`DT_RANGE`).
    use_jerk : bool or None
        Apply the robot's jerk limit in the joint box (best effort, see :mod:`qpik.bounds`).
        Default (None, the field left out): on whenever the robot declares ``j_max`` and the
        step gets the previous acceleration ``a_prev`` (:func:`qpik.bounds.jerk_bound_on`;
        the online cold start and the simulator always pass it); ``false`` turns it off,
        ``true`` applies it also without ``a_prev`` (taken as zero).
    fast_path : bool
        Use a persistent, warm-started solver workspace where qpik has one (daqp, proxqp, osqp);
        otherwise go through ``qpsolvers.solve_problem`` every step.
    strict_regularization : float
        Stage-1 regularisation ``ε`` [m] of the strict form (``½ε²‖v‖²``), in ``[0, 1e3]``.
    scale_weight : float
        Weight ``μ`` [1] of ``½ μ ‖u_s‖² (1 − s)²`` in the task-scaling stage (relative to the
        squared norm of the scalable command), in ``(0, 1e3]``. At saturation the achieved task
        velocity misses the commanded direction by about ``μ ‖u_s‖`` [m/s]: small values make
        ``s`` drop to what the box allows instead of bending the direction.
    limits : LimitsOverride, optional
        Overrides of the robot's joint limits.
    solver_options : dict
        Extra keyword arguments for the solver (override qpik's accuracy settings).
    """

    table: ClassVar[str] = "controller"

    damping: float = Field(default=0.01, ge=0.0, le=1e3, json_schema_extra={"unit": "m"})
    nullspace_gain: float = Field(default=0.0, ge=0.0, le=1e6)  # [rad/s / (m³/rad)]
    solver: str = "daqp"
    priority: Literal["weighted", "strict"] = "weighted"
    dt: float = Field(default=1e-3, ge=DT_RANGE[0], le=DT_RANGE[1], json_schema_extra={"unit": "s"})
    use_jerk: bool | None = None
    fast_path: bool = True
    strict_regularization: float = Field(
        default=1e-5, ge=0.0, le=1e3, json_schema_extra={"unit": "m"}
    )
    scale_weight: float = Field(default=1e-5, gt=0.0, le=1e3)  # [1]
    limits: LimitsOverride | None = None
    solver_options: dict[str, Any] = Field(default_factory=dict)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "controller") -> ControllerConfig:
        """Validate a mapping into a config; errors name ``where.field``."""
        return validate_model(cls, data, where)

    @classmethod
    def from_toml(cls, path: str | Path, *, table: str | None = None) -> ControllerConfig:
        """Load from a TOML file (optionally from one ``[table]`` of it); ``"qpik:NAME"`` names
        a shipped scenario (:func:`load_toml`)."""
        data = load_toml(path)
        if table is not None:
            if table not in data:
                raise ConfigError(f"{path}: no [{table}] table (tables: {sorted(data)})")
            data = data[table]
        return cls.from_dict(data, where=table or str(path))


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file (UTF-8, as TOML requires); ``"qpik:NAME"`` names a shipped scenario
    (:mod:`qpik._resources`, e.g. ``"qpik:urdf_pose.toml"``).

    Raises
    ------
    ConfigError
        One line: the file does not exist, is not a regular file (a directory, a device such
        as ``/dev/null``, ...), cannot be read, is not UTF-8, or is malformed (with the line);
        ``qpik:NAME`` names no shipped file (the message lists the shipped ones).
    """
    p = resolve_shipped(path, field="config", suffix=".toml", error=ConfigError)
    try:
        mode = p.stat().st_mode
    except FileNotFoundError:
        hint = f" (qpik ships a {p.name}: give qpik:{p.name})" if p.name in shipped(".toml") else ""
        raise ConfigError(f"config file {str(p)!r} does not exist{hint}") from None
    except OSError as exc:
        raise ConfigError(f"config file {str(p)!r} cannot be read: {exc.strerror}") from None
    if not stat.S_ISREG(mode):
        raise ConfigError(
            f"config file {str(p)!r} is {_file_kind(mode)}, not a regular file (give a TOML file)"
        )
    try:
        with p.open("rb") as fh:
            return tomllib.load(fh)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: malformed TOML: {exc}") from None
    except UnicodeDecodeError as exc:
        line = exc.object[: exc.start].count(b"\n") + 1
        raise ConfigError(
            f"{p}: not UTF-8 text (TOML files are UTF-8): byte {exc.object[exc.start]:#04x} at "
            f"offset {exc.start} (line {line}) cannot be decoded"
        ) from None
    except OSError as exc:
        raise ConfigError(f"config file {str(p)!r} cannot be read: {exc.strerror}") from None


def _file_kind(mode: int) -> str:
    """What a non-regular file is, from its ``st_mode``."""
    kinds = (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISFIFO, "a named pipe"),
        (stat.S_ISSOCK, "a socket"),
    )
    return next((text for test, text in kinds if test(mode)), "not a regular file")


def validate_model(model: type[BaseModel], data: Any, where: str) -> Any:
    """``model.model_validate(data)`` with errors turned into one readable :class:`ConfigError`."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where} must be a table, got {type(data).__name__}")
    if issubclass(model, StrictModel):
        return model.validate_table(dict(data), where)
    try:
        return model.model_validate(dict(data))
    except ValidationError as exc:
        raise ConfigError(_format_errors(model, exc, where)) from None


#: messages of pydantic's strict type errors, in the words of a TOML file
_TYPE_MESSAGES = {
    "float_type": "must be a number (an integer or a float, not a bool or a string)",
    "int_type": "must be an integer (not a bool, a float or a string)",
    "bool_type": "must be true or false (a boolean, not a string or a number)",
    "string_type": "must be a string",
    "finite_number": "must be finite (no NaN or inf)",
    "list_type": "must be an array",
    "tuple_type": "must be an array",
    "dict_type": "must be a table",
    "model_type": "must be a table",
}


def _sub_model(model: Any, key: Any) -> Any:
    """The model class of field ``key`` of ``model`` (``None`` if it is not a model)."""
    field = model.model_fields.get(key) if hasattr(model, "model_fields") else None
    ann = getattr(field, "annotation", None)
    return next((a for a in getattr(ann, "__args__", (ann,)) if hasattr(a, "model_fields")), None)


def _field_range(model: Any, loc: tuple[Any, ...]) -> str:
    """The ``Field(ge=..., le=...)`` range of the field at ``loc``, e.g. ``"[0, 1000]"``."""
    for key in loc[:-1]:
        model = _sub_model(model, key)
    field = model.model_fields.get(loc[-1]) if hasattr(model, "model_fields") else None
    if field is None:
        return ""
    lo, hi = "(-inf", "inf)"
    for m in field.metadata:
        for attr, text in (("ge", "[{:g}"), ("gt", "({:g}")):
            if getattr(m, attr, None) is not None:
                lo = text.format(getattr(m, attr))
        for attr, text in (("le", "{:g}]"), ("lt", "{:g})")):
            if getattr(m, attr, None) is not None:
                hi = text.format(getattr(m, attr))
    if (lo, hi) == ("(-inf", "inf)"):
        return ""
    unit = (
        (field.json_schema_extra or {}).get("unit")
        if isinstance(field.json_schema_extra, dict)
        else None
    )
    return f"{lo}, {hi}" + (f" {unit}" if unit else "")


def _format_errors(model: type[BaseModel], exc: ValidationError, where: str) -> str:
    parts = []
    for err in exc.errors():
        loc = ".".join(str(x) for x in (where, *err["loc"]))
        if err["type"] == "extra_forbidden":
            sub: Any = model
            for key in err["loc"][:-1]:
                sub = _sub_model(sub, key)
            keys = sorted(sub.model_fields) if sub is not None else []
            parts.append(f"{loc}: unknown key; valid keys are {keys}")
            continue
        msg = _TYPE_MESSAGES.get(err["type"], err["msg"].removeprefix("Value error, "))
        valid = _field_range(model, err["loc"]) if err["loc"] else ""
        if valid and valid not in msg:
            msg += f" (valid: {valid})"
        parts.append(f"{loc}={short_repr(err.get('input'))}: {msg}")
    return " ".join("; ".join(parts).split())
