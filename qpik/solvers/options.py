"""Solver options: qpik's accurate defaults, and validation before the first step.

:func:`check_options` compares each user option with the solver's own settings (its name, and
a type compatible with the solver's default value) and then, with all options applied, solves
a 2-variable test QP (no bound active): an option the solver rejects, or one that makes it
fail (``max_iter = -5``), raises :class:`~qpik.errors.ConfigError` naming the option, its value
and why — at construction, never in the middle of a control loop.
"""

from __future__ import annotations

import enum
import functools
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from ..errors import ConfigError

#: qpsolvers keyword options that make each solver accurate on the IK QP.
ACCURATE_OPTIONS: dict[str, dict[str, Any]] = {
    "daqp": {"primal_tol": 1e-12, "dual_tol": 1e-12},
    "osqp": {
        "eps_abs": 1e-13,
        "eps_rel": 1e-13,
        "polishing": False,  # osqp 1.x prints a line per solve when polishing finds nothing
        "max_iter": 20000,
        "verbose": False,
    },
    "proxqp": {"eps_abs": 1e-14, "eps_rel": 0.0},
    "clarabel": {
        "tol_gap_abs": 1e-11,
        "tol_gap_rel": 1e-11,
        "tol_feas": 1e-11,
        "tol_ktratio": 1e-9,
        "verbose": False,
    },
    "piqp": {
        "eps_abs": 1e-12,
        "eps_rel": 1e-12,
        "eps_duality_gap_abs": 1e-12,
        "eps_duality_gap_rel": 1e-12,
        "verbose": False,
    },
    "quadprog": {},
}

#: the test QP of the probe, as easy as they come: ``x* = (0.5, −0.15)``, no bound active
_PROBE = (np.diag([1.0, 2.0]), np.array([-0.5, 0.3]), -np.ones(2), np.ones(2))
_PROBE_X = np.array([0.5, -0.15])


def check_options(
    name: str,
    options: object,
    fast: bool,
    build: Callable[[dict[str, Any]], Any],
) -> dict[str, Any]:
    """The user's ``options`` for solver ``name``, validated (module doc).

    Parameters
    ----------
    name : str
        Solver name.
    options : mapping or None
        User options (``solver_options``).
    fast : bool
        Whether the fast path (qpik's own settings object) or qpsolvers receives them.
    build : callable
        ``build(options)`` returns a solver with those options, for the probe solve.

    Raises
    ------
    ConfigError
        One line naming the option, its value and why it is rejected.
    """
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ConfigError(f"solver_options must be a table of options, got {options!r}")
    opts = dict(options)
    schema = _schema(name, fast)
    for key, value in opts.items():
        if not isinstance(key, str):
            raise ConfigError(f"solver_options: option names must be strings, got {key!r}")
        if schema is not None and key not in schema:
            valid = ", ".join(sorted(schema)) or "none"
            raise ConfigError(
                f"solver_options.{key} = {value!r}: not an option of {name} (valid: {valid})"
            )
        if schema is not None:
            _check_type(name, key, value, schema[key])
    if opts:
        _probe(name, opts, build)
    return opts


def _check_type(name: str, key: str, value: object, default: object) -> None:
    """Raise if ``value`` cannot stand for ``default`` (same kind: bool, int, float, enum...)."""
    where = f"solver_options.{key} = {value!r}"
    if isinstance(default, bool):
        ok, kind = isinstance(value, bool), "true or false"
    elif isinstance(default, enum.Enum) or type(default).__module__.startswith("proxsuite"):
        ok, kind = isinstance(value, type(default)), f"a {type(default).__name__}"
    elif isinstance(default, int):
        ok, kind = isinstance(value, int) and not isinstance(value, bool), "an integer"
    elif isinstance(default, float):
        ok = (
            isinstance(value, (int, float))
            and not isinstance(value, bool)
            and not math.isnan(value)
        )
        kind = "a number"
    elif isinstance(default, str):
        ok, kind = isinstance(value, str), "a string"
    else:
        return
    if not ok:
        raise ConfigError(f"{where}: {name} expects {kind} (its default is {default!r})")


def _probe(name: str, opts: dict[str, Any], build: Callable[[dict[str, Any]], Any]) -> None:
    """Solve the test QP with ``opts``; on failure find the option that causes it and raise."""
    why = _probe_failure(build, opts)
    if why is None:
        return
    for key, value in opts.items():
        alone = _probe_failure(build, {key: value})
        if alone is not None:
            raise ConfigError(f"solver_options.{key} = {value!r}: {name} {alone}")
    listed = ", ".join(f"{k} = {v!r}" for k, v in opts.items())
    raise ConfigError(f"solver_options ({listed}): together they make {name} {why}")


def _probe_failure(build: Callable[[dict[str, Any]], Any], opts: dict[str, Any]) -> str | None:
    """Why the solver built with ``opts`` fails the test QP, or None if it solves it."""
    from .problem import QP

    try:
        solver = build(opts)
        out = solver.solve(QP(*_PROBE))
    except Exception as exc:  # the solver's own complaint is the message
        text = " ".join(str(exc).split())[:200]
        return f"rejects it: {type(exc).__name__}: {text}"
    if not out.found or out.x is None or out.message:
        return f"fails a 2-variable test QP with it ({out.message or 'not found'})"
    err = float(np.max(np.abs(np.asarray(out.x) - _PROBE_X)))
    if not err <= 1e-6:
        return f"solves a 2-variable test QP only to {err:.1e} with it"
    return None


@functools.cache
def _schema(name: str, fast: bool) -> dict[str, Any] | None:
    """Option names of solver ``name`` with their default values, or None if unknown here."""
    try:
        if name == "daqp":
            import daqp

            return dict(daqp.Model().settings)
        if name == "proxqp":
            from proxsuite import proxqp

            names = _attributes(proxqp.dense.QP(1, 0, 0, True).settings)
            return names if fast else {**names, "verbose": False}
        if name == "clarabel":
            import clarabel

            return {**_attributes(clarabel.DefaultSettings()), "verbose": False}
        if name == "piqp":
            import piqp

            return {**_attributes(piqp.DenseSolver().settings), "backend": "dense"}
        if name == "quadprog":
            return {"verbose": False}
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - another release
        return None
    return None  # osqp: its setup rejects unknown names and wrong types (the probe)


def _attributes(settings: object) -> dict[str, Any]:
    """Public data attributes of a settings object, with their values."""
    out = {}
    for key in dir(settings):
        if key.startswith("_"):
            continue
        value = getattr(settings, key)
        if not callable(value) or isinstance(value, enum.Enum):
            out[key] = value
    return out
