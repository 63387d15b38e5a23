r"""Run a whole scenario and return its :class:`~qpik.sim.log.SimLog` (docs/design.md §7).

One step ``k`` of every method, in this order:

1. measure ``x_meas,k`` on the plant (seeded generator) and update the estimate ``x̂_k``;
2. the method computes the command ``v_k`` (for the QP methods from
   ``u = ẋ_d + K (x_d − x̂)`` at the commanded joint position ``q_cmd,k``);
3. the plant applies ``v_k`` over ``dt``; the estimator predicts with it;
   ``q_cmd,k+1 = q_cmd,k + v_k dt``

(the loop: :class:`~qpik.sim.loop.ClosedLoop`, re-exported here).

The ``qpik`` method is the product: a ``motion`` cold start (:mod:`qpik.cold_start`) then
tracking of the time-warped trajectory with the QP controller of ``[controller]``. With
``cold_start.mode = "static"`` it runs the paper's static iterations first and jumps
(teleports) the commanded position to ``q*`` in one step, logged as such. Baselines
(:mod:`baselines`) run on the same :class:`Setup`, loop and log format.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np

from ..config import ControllerConfig
from ..errors import ConfigError
from ..motion import ColdStart, MotionPhase, MotionStep
from ..motion.config import ColdStartConfig
from ..motion.line import smoothstep
from ..motion.static import (
    ColdStartResult,
    cold_start_info,
    motion_result,
    static_cold_start,
)
from ..trajectory import TimeWarp, Trajectory
from .estimator import make_estimator
from .log import Phase, SimLog
from .loop import ClosedLoop
from .loop import manipulabilities as manipulabilities  # re-exported
from .plants import make_plant
from .plants.recording import RecordingPlant
from .scenario import Scenario

if TYPE_CHECKING:  # pragma: no cover
    from .scenario import ScenarioRobot


@dataclass(frozen=True)
class Setup:
    """Everything a method needs, built once from a validated :class:`Scenario`."""

    scenario: Scenario
    robot: ScenarioRobot
    controller: ControllerConfig
    trajectory: Trajectory
    q_home: np.ndarray
    x_home: np.ndarray
    x_start: np.ndarray

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self.controller.dt

    @property
    def gain(self) -> float:
        """Feedback gain ``K`` [1/s]."""
        return self.scenario.tracking.gain

    @classmethod
    def from_scenario(cls, scenario: Scenario) -> Setup:
        """Build robot, trajectory and home pose (``ConfigError`` on bad input)."""
        scenario.check()
        robot = scenario.build_robot()
        q_home = scenario.home(robot)
        traj = scenario.trajectory.build()
        return cls(
            scenario,
            robot,
            scenario.controller,
            traj,
            q_home,
            robot.position(q_home),
            traj.position(0.0),
        )

    def new_loop(self, progress: Any = None) -> ClosedLoop:
        """A fresh loop at ``q_home`` with the scenario's plant, estimator and seeded noise."""
        p = self.scenario.plant
        plant = make_plant(p, self.robot, self.dt)
        lag = self.actuator_lag(plant)
        # the estimator runs the actuator model if given; the plant's own: at its configuration
        model = p.lag if lag is None or isinstance(lag, str) else lag  # "identify": later
        if self.scenario.cold_start.actuator_lag == "plant" and hasattr(plant, "lag_matrix"):
            if getattr(plant, "actuator", None) == "velocity":
                model = plant.lag_matrix
        est = make_estimator(p.estimator, self.robot, self.dt, model, p.estimator_time_constant)
        rng = np.random.default_rng(self.scenario.seed)
        return ClosedLoop(self.robot, plant, est, rng, self.q_home, progress)

    def actuator_lag(self, plant: Any) -> Any:
        """``cold_start.actuator_lag`` resolved against ``plant`` (:func:`plant_lag`) [s]."""
        return plant_lag(self.scenario.cold_start.actuator_lag, plant, self.q_home)

    def options(self, method: str) -> dict[str, Any]:
        """The ``[methods.<method>]`` table (empty if absent)."""
        return dict(self.scenario.methods.get(method, {}))

    def steps(self, duration: float) -> int:
        """Number of control steps in ``duration`` [s]."""
        return math.ceil(duration / self.dt - 1e-9)


def track(
    loop: ClosedLoop,
    controller: Any,
    trajectory: Trajectory,
    steps: int,
    *,
    gain: float,
    blend: Callable[[float], tuple[float | None, float | None]] | None = None,
) -> None:
    """Track ``trajectory`` (its time 0 = now) for ``steps`` steps with ``u = ẋ_d + K (x_d − x̂)``.

    ``blend(t) -> (damping, nullspace_gain)`` gives per-step overrides (``None``: the
    controller's own), ``t`` [s] since the start of tracking.
    """
    k0 = loop.k
    for _ in range(steps):
        t = (loop.k - k0) * loop.dt
        ref = trajectory.sample(t)
        x_hat = loop.observe()
        u = ref.velocity + gain * (ref.position - x_hat)
        lam, kns = blend(t) if blend is not None else (None, None)
        res = controller.step(
            loop.q_cmd, loop.v_prev, u, a_prev=loop.a_prev, damping=lam, nullspace_gain=kns
        )
        loop.apply(
            res.v,
            x_ref=ref.position,
            x_target=ref.position,
            phase=Phase.TRACKING,
            status=res.status.value,
            scale=res.scale,
            compute_time=res.solve_time,
        )


def handover_blend(
    setup: Setup, result: ColdStartResult | None = None
) -> Callable[[float], tuple[float | None, float | None]] | None:
    """``λ(t), k(t)`` from the cold-start values to the tracking controller's (module doc of
    :mod:`qpik.cold_start`); None when there is nothing to blend."""
    cs = setup.scenario.cold_start
    T = cs.blend_time
    lam1, k1 = setup.controller.damping, setup.controller.nullspace_gain
    if T <= 0.0:
        return None
    lam0 = cs.damping
    k0 = cs.nullspace_gain if cs.handover == "linear" else 0.0
    shape = smoothstep if cs.handover == "smooth" else (lambda u: min(max(u, 0.0), 1.0))

    def blend(t: float) -> tuple[float | None, float | None]:
        if t >= T:
            return None, None
        h = shape(t / T)
        return lam0 + (lam1 - lam0) * h, k0 + (k1 - k0) * h

    return blend


def tracking_reference(setup: Setup) -> TimeWarp:
    """The trajectory with its clock ramped in from rest (``tracking.ramp_time``)."""
    return TimeWarp(setup.trajectory, setup.scenario.tracking.ramp_time)


def drive_motion(
    loop: ClosedLoop, motion: ColdStart, tracking_steps: int
) -> tuple[ColdStartResult, int, MotionStep]:
    """Drive the online controller ``motion`` on ``loop``: its move, then ``tracking_steps``.

    Each step observes ``x̂``, calls ``motion.step(q_cmd, v_prev, x̂, a_prev)`` (with the
    plant's joint positions ``q_measured`` while it identifies the actuator lag) and applies
    its command. Returns the move's result, the handover index (first sample after the move)
    and the last (unapplied) cycle's output, whose reference is the final sample's.
    """
    t_wall = time.perf_counter()
    handover = -1
    errors: list[float] = []
    result: ColdStartResult | None = None
    while True:
        x_hat = loop.observe()
        q_meas = loop.plant.q if motion.identifying else None  # the joint encoders
        out = motion.step(loop.q_cmd, loop.v_prev, x_hat, a_prev=loop.a_prev, q_measured=q_meas)
        if result is None:
            errors.append(float(np.linalg.norm(motion.target - loop.plant.ee_position())))
            if out.phase is not MotionPhase.COLD_START:
                handover = loop.k
                result = motion_result(motion, errors, loop.q_cmd, time.perf_counter() - t_wall)
        if result is not None and loop.k - handover >= tracking_steps:
            return result, handover, out
        loop.apply(
            out.v,
            x_ref=out.reference,
            x_target=out.target,
            phase=Phase.COLD_START if result is None else Phase.TRACKING,
            status=out.step.status.value if out.step is not None else out.kind.value,
            scale=out.scale,
            compute_time=out.solve_time,
        )


def motion_cold_start(
    loop: ClosedLoop,
    controller: Any,
    x_start: np.ndarray,
    options: ColdStartConfig,
    *,
    gain: float,
) -> ColdStartResult:
    """The move of :class:`~qpik.motion.ColdStart` on ``loop`` (left at the handover)."""
    motion = ColdStart.from_config(controller, x_start, options, gain=gain, q=loop.q_cmd)
    return drive_motion(loop, motion, 0)[0]


def plant_lag(value: object, plant: Any, q: np.ndarray) -> object:
    """``cold_start.actuator_lag`` resolved: ``"plant"`` is the plant's own model [s], the
    MuJoCo velocity servos' coupled lag at ``q`` (``lag_matrix``), the position servos' ramp
    lag ``k_v/k_p``, another plant's ``time_constants``, or the kinematic plant's ``lag`` on
    every joint."""
    if value != "plant":
        return value
    while isinstance(plant, RecordingPlant):  # the recorder's plant is the model
        plant = plant.plant
    if getattr(plant, "actuator", None) == "velocity" and hasattr(plant, "lag_matrix"):
        return plant.lag_matrix(q)
    if getattr(plant, "actuator", None) == "position":  # a ramp's lag k_v/k_p (servo module)
        return plant.servo.kv / plant.servo.kp
    constants = getattr(plant, "time_constants", None)
    if constants is not None:
        return np.asarray(constants, dtype=float)
    lag = getattr(plant, "lag", None)
    if lag is None:
        raise ConfigError(
            f"cold_start.actuator_lag = 'plant': the plant {type(plant).__name__} states no "
            "lag (no time_constants or lag); give the time constants [s] instead"
        )
    return np.full(q.shape[0], float(lag))


def run_qpik(setup: Setup, progress: Any = None) -> SimLog:
    """The product: :class:`~qpik.motion.ColdStart` (``motion``: the move, the handover and
    the tracking), or the static cold start, a teleport and QP tracking (``static``)."""
    from ..controller import QPController

    sc = setup.scenario
    if sc.trajectory.is_pose:
        from .pose_run import run_qpik_pose

        return run_qpik_pose(setup, progress)
    cs = sc.cold_start
    loop = setup.new_loop(progress)
    steps = setup.steps(sc.tracking.duration)
    if cs.mode == "motion":
        cfg = setup.controller.model_copy(update={"scale_weight": cs.scale_weight})
        motion = ColdStart.from_config(
            QPController(setup.robot, cfg),
            setup.x_start,
            cs,
            trajectory=setup.trajectory,
            gain=setup.gain,
            ramp_time=sc.tracking.ramp_time,
            q=setup.q_home,  # planned before the loop starts, from the known home at rest
            actuator_lag=setup.actuator_lag(loop.plant),
        )
        result, handover, last = drive_motion(loop, motion, steps)
        return loop.build_log(
            method="qpik",
            x_home=setup.x_home,
            x_start=setup.x_start,
            handover_index=handover,
            x_ref=last.reference,
            x_target=last.target,
            phase=Phase.TRACKING,
            info=cold_start_info(result),
        )
    result = static_cold_start(
        setup.robot,
        setup.q_home,
        setup.x_start,
        damping=cs.static_damping,
        nullspace_gain=cs.static_nullspace_gain,
        tolerance=cs.tolerance,
        max_iterations=cs.max_iterations,
    )
    loop.observe()
    loop.apply(
        (result.q_star - setup.q_home) / setup.dt,
        x_ref=setup.x_start,
        x_target=setup.x_start,
        phase=Phase.COLD_START,
        status="teleport",
    )
    handover = loop.k
    track(
        loop,
        QPController(setup.robot, setup.controller),
        tracking_reference(setup),
        steps,
        gain=setup.gain,
        blend=handover_blend(setup, result),
    )
    end = tracking_reference(setup).position((loop.k - handover) * setup.dt)
    return loop.build_log(
        method="qpik_static",
        x_home=setup.x_home,
        x_start=setup.x_start,
        handover_index=handover,
        x_ref=end,
        x_target=end,
        phase=Phase.TRACKING,
        cold_start_time=result.compute_time,
        info=cold_start_info(result),
        notes=("static cold start: q_cmd jumps from q_home to q* in one step (teleport)",),
    )


#: A method: ``run(setup: Setup, progress) -> SimLog``.
Method = Callable[..., SimLog]

#: qpik's own methods. The baselines (:mod:`baselines`) are outside the library: the CLI passes
#: them in (:func:`qpik.commands.methods.method_registry`).
OWN_METHODS: Mapping[str, Method] = MappingProxyType({"qpik": run_qpik})


def find_method(name: str, methods: Mapping[str, Method]) -> Method:
    """``methods[name]``, or :class:`ConfigError` naming the known methods."""
    if name not in methods:
        raise ConfigError(f"method={name!r} is not a known method; choose one of {sorted(methods)}")
    return methods[name]


def simulate(
    scenario: Scenario,
    method: str | None = None,
    *,
    methods: Mapping[str, Method] = OWN_METHODS,
    progress: Any = None,
) -> SimLog:
    """Run ``scenario`` with ``method`` (default ``scenario.method``) and return the log.

    ``methods`` maps the accepted names to their runs (default :data:`OWN_METHODS`).

    Raises
    ------
    ConfigError
        Unknown method or invalid scenario (checked before anything runs).
    """
    name = scenario.method if method is None else method
    run = find_method(name, methods)
    if scenario.trajectory.is_pose and run is not run_qpik:
        raise ConfigError(
            f"method={name!r} runs position scenarios only; a pose scenario "
            "(trajectory.kind = 'pose_hold') runs with method = 'qpik'"
        )
    setup = Setup.from_scenario(scenario)
    return run(setup, progress)
