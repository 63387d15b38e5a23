r"""Numerical stability of the MuJoCo plant: the integrator, and a divergence check every step.

Integrator
----------
A servo on a joint of inertia :math:`M` (``M_jj`` of :func:`~qpik.sim.plants.servo.joint_inertia`)
adds :math:`\tau = k_p (u - q) - k_v \dot q`. One physics step ``h`` of the free joint
(:math:`\omega^2 = k_p/M`, :math:`a = h k_v / M`), MuJoCo's semi-implicit Euler with the
actuator damping explicit (``Euler``; ``RK4`` treats it explicitly too) and with it implicit
(``implicitfast``, :math:`(M + h k_v)\,\Delta\dot q = h\,\tau`), is the linear map of
:math:`(q, \dot q)`

.. math::

    \text{explicit: } \dot q^+ = (1 - a)\,\dot q - h \omega^2 q, \qquad
    \text{implicit: } \dot q^+ = \frac{\dot q - h \omega^2 q}{1 + a}, \qquad q^+ = q + h \dot q^+.

Its eigenvalues lie inside the unit circle (Jury's test on the trace and determinant) iff

.. math::

    \text{explicit: } h^2 k_p + 2 h k_v < 4 M, \qquad
    \text{implicit: } h^2 k_p - 2 h k_v < 4 M.

The explicit bound fails for a light joint (small :math:`M`) under a gain designed for the
heaviest one: the paper arm as 4 mm capsules has :math:`h k_v / M = 6.8` on its last joint at
``h = 0.25 ms``, and diverges within 3 ms. The implicit bound holds for *every* inertia when
:math:`h k_p \le 2 k_v`, i.e. :math:`h \le 2 T` for the designed gains (:math:`k_v / k_p = T`;
velocity servos have :math:`k_p = 0`). Hence :func:`choose_integrator`: keep the model's
integrator where every controlled joint passes the explicit bound with a factor 2 margin
(:math:`h^2 k_p + 2 h k_v \le 2 M`), else switch to ``implicitfast``; and the servos qpik
designs use the time constant :math:`\max(T, h)` (:func:`design_time_constant`), so that
:math:`h \le T` always. The analysis is per joint and linear (the links' coupling and the
velocity-dependent torques are left out), so :class:`DivergenceGuard` still checks every step.

Divergence
----------
MuJoCo flags a non-finite or huge (``> 1e10``) ``qpos``, ``qvel`` or ``qacc`` with a warning
counter in ``mjData.warning`` and resets the state to ``qpos0``, so a run would go on from a
teleported arm. :class:`DivergenceGuard` compares those counters (and checks the controlled
joints' state for non-finite values) after every control step and raises
:class:`~qpik.errors.SimulationDivergedError` naming the joint and the simulated time.
While it steps, MuJoCo's warning text is captured instead of being printed and written to
``MUJOCO_LOG.TXT`` in the working directory (:func:`captured_warnings`). MuJoCo's warning
handler is process-wide: plants stepping at once in several threads share it, and then the text
may land in another plant's list; the counters, which decide, are per ``mjData``.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ...errors import SimulationDivergedError

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

    from ...robots.mujoco_chain import Chain
    from .servo import Servo

#: MuJoCo integrators that treat the actuator damping explicitly
EXPLICIT = ("mjINT_EULER", "mjINT_RK4")
#: the warnings that mean the state is no longer valid
BAD_STATE = ("mjWARN_BADQPOS", "mjWARN_BADQVEL", "mjWARN_BADQACC")


def explicit_margin(inertia: np.ndarray, kv: np.ndarray, kp: np.ndarray, h: float) -> np.ndarray:
    r"""``(h² k_p + 2 h k_v) / (4 M)`` (n,) [1] per joint: the explicit step is stable below 1
    (module doc); ``kv``, ``kp`` the effective gains (``gear² k``) [N·m·s/rad], [N·m/rad]."""
    return (h * h * kp + 2.0 * h * kv) / (4.0 * inertia)


def implicit_margin(inertia: np.ndarray, kv: np.ndarray, kp: np.ndarray, h: float) -> np.ndarray:
    r"""``(h² k_p − 2 h k_v) / (4 M)`` (n,) [1] per joint: ``implicitfast`` is stable below 1."""
    return (h * h * kp - 2.0 * h * kv) / (4.0 * inertia)


def design_time_constant(time_constant: float, h: float) -> float:
    """The servo time constant qpik designs its gains for: ``max(T, h)`` [s] (module doc)."""
    return max(float(time_constant), float(h))


def choose_integrator(
    model: mujoco.MjModel, servo: Servo, inertia: np.ndarray, joints: Sequence[str]
) -> tuple[int, str]:
    """``(integrator, reason)``: the model's own, or ``implicitfast`` where the explicit step of
    some joint lacks a factor 2 margin (module doc). ``inertia`` (n,) [kg·m²] of ``joints``."""
    from ...robots.mjcf_source import import_mujoco

    mj = import_mujoco()
    own = int(model.opt.integrator)
    if mj.mjtIntegrator(own).name not in EXPLICIT:
        return own, ""
    g2 = servo.gear**2
    margin = explicit_margin(inertia, g2 * servo.kv, g2 * servo.kp, float(model.opt.timestep))
    if np.all(margin <= 0.5):
        return own, ""
    j = int(np.argmax(margin))
    reason = (
        f"{mj.mjtIntegrator(own).name} is unstable for the servo of joint {joints[j]!r} "
        f"((h² k_p + 2 h k_v)/(4 M) = {margin[j]:.3g} > 0.5): implicitfast used"
    )
    return int(mj.mjtIntegrator.mjINT_IMPLICITFAST), reason


@contextlib.contextmanager
def captured_warnings(mj: Any, into: list[str]) -> Iterator[None]:
    """Within the block, MuJoCo's warnings are appended to ``into`` instead of being printed
    and logged to ``MUJOCO_LOG.TXT``; the previous handler is restored afterwards."""
    previous = mj.get_mju_user_warning()
    mj.set_mju_user_warning(into.append)
    try:
        yield
    finally:
        mj.set_mju_user_warning(previous)


class DivergenceGuard:
    """Raises :class:`SimulationDivergedError` when a step left the state invalid (module doc).

    Parameters
    ----------
    mj : module
        ``mujoco``.
    model : mujoco.MjModel
    chain : Chain
        The controlled joints (names, ``qpos`` and ``dof`` addresses).
    """

    def __init__(self, mj: Any, model: mujoco.MjModel, chain: Chain) -> None:
        self._model = model
        self._chain = chain
        self._kinds = [int(getattr(mj.mjtWarning, name)) for name in BAD_STATE]
        self.messages: list[str] = []

    def counts(self, data: mujoco.MjData) -> list[int]:
        """The bad-state warning counters of ``data``."""
        return [int(data.warning[k].number) for k in self._kinds]

    def check(self, data: mujoco.MjData, before: list[int], t0: float, dt: float) -> None:
        """Raise if ``data`` diverged in the control step ``[t0, t0 + dt]`` [s]; ``before`` the
        :meth:`counts` at ``t0``."""
        after = self.counts(data)
        m, c = self._model, self._chain
        jnt = None
        for name, k, b, a in zip(BAD_STATE, self._kinds, before, after, strict=True):
            if a > b:
                i = int(data.warning[k].lastinfo)  # a qpos address for BADQPOS, else a dof
                if name == "mjWARN_BADQPOS":
                    jnt = int(np.searchsorted(m.jnt_qposadr, i, side="right")) - 1
                else:
                    jnt = int(m.dof_jntid[i])
                break
        if jnt is None:
            bad = ~(
                np.isfinite(data.qpos[c.qpos])
                & np.isfinite(data.qvel[c.dof])
                & np.isfinite(data.qacc[c.dof])
            )
            if not bad.any():
                return
            jnt = int(c.jnt[int(np.argmax(bad))])
        joint = m.joint(jnt).name or f"joint #{jnt}"
        detail = self.messages[-1] if self.messages else "non-finite state"
        raise SimulationDivergedError(
            f"the MuJoCo simulation diverged at joint {joint!r} between t = {t0:.4f} s and "
            f"{t0 + dt:.4f} s ({detail}); the model is numerically unstable at the physics step "
            f"h = {self._model.opt.timestep:.3g} s: raise plant.substeps, or give the light "
            "links more inertia or armature",
            joint=joint,
            time=t0,
            detail=detail,
        )
