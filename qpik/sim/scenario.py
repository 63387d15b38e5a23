"""Scenario configuration: one TOML file (or dict) describing a whole run.

Tables (every number in SI units; the packaged default is ``qpik/data/default.toml``)::

    method = "qpik"        # or a baseline: lm, lm_loop, quintic, ruckig, mink, paper, paper_motion
    seed = 0               # seed of the sensor-noise generator
    [robot]                # qpik.robots.from_table: a built-in name plus [robot.limits] overrides
    [controller]           # qpik.config.ControllerConfig (tracking controller)
    [trajectory]           # TrajectoryConfig
    [plant]                # PlantConfig
    [tracking]             # TrackingConfig
    [cold_start]           # ColdStartConfig
    [metrics]              # MetricsConfig
    [methods.<name>]       # options of one baseline (validated by that baseline)

Validation happens before anything runs; every failure is a :class:`~qpik.errors.ConfigError`
naming the field, the value and what is valid, so a run never crashes half-way on bad input.
Types are strict (:class:`~qpik.config.StrictModel`): every number finite, no bool or string
taken for a number or a flag, an integer accepted where a float is meant.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import BeforeValidator, Field, field_validator, model_validator

from .._resources import data_dir
from ..config import ControllerConfig, StrictModel, as_tuple, load_toml, validate_model
from ..errors import ConfigError, LimitsError, QPIKError
from ..motion.config import ColdStartConfig
from ..robots import DHChain, from_table
from ..trajectory import Ellipse, Segment, Trajectory

if TYPE_CHECKING:  # pragma: no cover
    from ..robots.mujoco import MujocoRobot
    from ..robots.urdf import UrdfRobot

    #: the robots a ``[robot]`` table builds (DH, URDF, MJCF)
    ScenarioRobot = DHChain | UrdfRobot | MujocoRobot

Vec3 = Annotated[tuple[float, float, float], BeforeValidator(as_tuple)]
Vec2 = Annotated[tuple[float, float], BeforeValidator(as_tuple)]


class TrajectoryConfig(StrictModel):
    """The reference to track.

    ``kind = "ellipse"``: the paper's ellipse through ``start`` with ``semi_axes`` along
    ``major_axis``/``minor_axis``, ``period`` [s], start ``phase`` [rad].
    ``kind = "segment"``: a straight minimum-jerk line from ``start`` to ``end`` in
    ``segment_duration`` [s], then at rest.
    ``kind = "pose_hold"``: the tip's pose, held at rest: position ``start`` [m] and orientation
    ``rotvec`` [rad] (a rotation vector, world frame; required for this kind only). The
    ``qpik`` method moves to it by the pose cold start (:mod:`qpik.sim.pose_run`).
    """

    table: ClassVar[str] = "trajectory"

    kind: Literal["ellipse", "segment", "pose_hold"] = "ellipse"
    start: Vec3 = (0.070, 0.030, 0.060)  # [m]
    semi_axes: Vec2 = (0.020, 0.010)  # [m]
    major_axis: Vec3 = (1.0, 0.0, 0.0)  # [1]
    minor_axis: Vec3 = (0.0, 1.0, 0.0)  # [1]
    period: float = Field(default=5.0, gt=0.0)  # [s]
    phase: float = 0.0  # [rad]
    end: Vec3 | None = None  # [m]
    segment_duration: float = Field(default=2.0, gt=0.0)  # [s]
    rotvec: Vec3 | None = None  # [rad], kind = "pose_hold"

    @model_validator(mode="after")
    def _pose_fields(self) -> TrajectoryConfig:
        if self.kind == "pose_hold" and self.rotvec is None:
            raise ValueError("trajectory.rotvec is required when trajectory.kind = 'pose_hold'")
        if self.kind != "pose_hold" and self.rotvec is not None:
            raise ValueError(
                f"trajectory.rotvec is used only with trajectory.kind = 'pose_hold', got "
                f"kind = {self.kind!r}"
            )
        return self

    @property
    def is_pose(self) -> bool:
        """True for a pose scenario (``kind = "pose_hold"``)."""
        return self.kind == "pose_hold"

    def pose(self) -> np.ndarray:
        """The held pose ``[R(rotvec) start; 0 1]`` (4, 4) of a ``pose_hold`` trajectory."""
        from scipy.spatial.transform import Rotation

        out = np.eye(4)
        out[:3, :3] = Rotation.from_rotvec(np.asarray(self.rotvec, dtype=float)).as_matrix()
        out[:3, 3] = self.start
        return out

    def build(self) -> Trajectory:
        """The trajectory object (errors re-raised as ConfigError naming ``trajectory``)."""
        try:
            if self.kind == "ellipse":
                return Ellipse(
                    self.start,
                    self.semi_axes,
                    self.major_axis,
                    self.minor_axis,
                    self.period,
                    self.phase,
                )
            if self.kind == "pose_hold":  # the position part, at rest
                return Segment(self.start, self.start, self.segment_duration)
            if self.end is None:
                raise ConfigError("trajectory.end is required when trajectory.kind = 'segment'")
            return Segment(self.start, self.end, self.segment_duration)
        except ConfigError:
            raise
        except QPIKError as exc:
            raise ConfigError(f"trajectory: {exc}") from exc

    def horizon(self) -> float:
        """Time over which the trajectory moves [s] (one period, or the segment duration)."""
        return self.period if self.kind == "ellipse" else self.segment_duration


class PlantConfig(StrictModel):
    """The simulated arm (docs/design.md §7) and the feedback estimator."""

    table: ClassVar[str] = "plant"

    kind: Literal["kinematic", "mujoco"] = "kinematic"
    lag: float = Field(default=0.005, ge=0.0)  # T_d [s]
    noise_std: float = Field(default=0.0005, ge=0.0)  # σ per axis [m]
    estimator: Literal["fusion", "measurement"] = "fusion"
    estimator_time_constant: float = Field(default=0.5, gt=0.0)  # τ_b [s]
    # kind = "mujoco" (qpik.sim.plants.MujocoPlant); lag is then also the servo time constant
    actuator: Literal["velocity", "position"] = "velocity"  # servo kind
    substeps: int = Field(default=4, ge=1)  # physics steps per control period [1]
    gravity: bool = True
    gravity_compensation: bool = True  # MuJoCo gravcomp on every body


class TrackingConfig(StrictModel):
    """Tracking phase: ``u = ẋ_d + K (x_d − x̂)`` on the time-warped trajectory."""

    table: ClassVar[str] = "tracking"

    duration: float = Field(default=3.0, gt=0.0)  # [s] of tracking after the handover
    gain: float = Field(default=50.0, ge=0.0)  # K [1/s]
    ramp_time: float = Field(default=0.5, ge=0.0)  # [s] ramp-in of the trajectory clock


class MetricsConfig(StrictModel):
    """Parameters of the metrics (docs/design.md §8)."""

    table: ClassVar[str] = "metrics"

    sync_tolerance: float = Field(default=1e-4, gt=0.0, le=1.0)  # [m]
    window_skip: float = Field(default=0.5, ge=0.0)  # [s] after the handover


class Scenario(StrictModel):
    """A whole run: method, robot, controller, trajectory, plant, cold start, seed."""

    table: ClassVar[str] = "scenario"

    method: str = "qpik"
    seed: int = Field(default=0, ge=0)
    robot: dict[str, Any] = Field(default_factory=lambda: {"name": "paper_arm"})
    controller: ControllerConfig = Field(default_factory=ControllerConfig)
    trajectory: TrajectoryConfig = Field(default_factory=TrajectoryConfig)
    plant: PlantConfig = Field(default_factory=PlantConfig)
    tracking: TrackingConfig = Field(default_factory=TrackingConfig)
    cold_start: ColdStartConfig = Field(default_factory=ColdStartConfig)
    metrics: MetricsConfig = Field(default_factory=MetricsConfig)
    methods: dict[str, dict[str, Any]] = Field(default_factory=dict)

    @field_validator("plant", mode="before")
    @classmethod
    def _plant_kind(cls, value: Any) -> Any:
        return {"kind": value} if isinstance(value, str) else value  # plant = "mujoco"

    # ---------------------------------------------------------------- loading
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, where: str = "scenario") -> Scenario:
        """Validate a mapping; errors name the offending field."""
        scenario = validate_model(cls, data, where)
        scenario.check()
        return scenario

    @classmethod
    def from_toml(cls, path: str | Path) -> Scenario:
        """Load and validate a TOML scenario file."""
        return cls.from_dict(load_toml(path), where=str(Path(path).name))

    def replace(self, **tables: Any) -> Scenario:
        """A validated copy with some fields or tables updated (tables are merged).

        For example::

            scenario.replace(method="lm", tracking={"duration": 0.5}, plant={"noise_std": 0.0})
        """
        data = self.model_dump()
        for key, value in tables.items():
            if isinstance(value, Mapping) and isinstance(data.get(key), dict):
                data[key] = {**data[key], **value}
            else:
                data[key] = value
        return Scenario.from_dict(data)

    # --------------------------------------------------------------- building
    def build_robot(self) -> ScenarioRobot:
        """The arm, from the ``[robot]`` table (``ConfigError`` naming ``robot``)."""
        if "mjcf" in self.robot:  # a user's MuJoCo model (qpik.robots.mujoco.robot_from_table)
            from ..robots.mujoco import robot_from_table

            return robot_from_table(self.robot)
        return from_table(self.robot)

    def home(self, robot: ScenarioRobot) -> np.ndarray:
        """``q_home`` [rad]: the configured one, or 0.5 rad on every joint (the paper)."""
        if self.cold_start.q_home is None:
            return np.full(robot.n, 0.5)
        q = np.asarray(self.cold_start.q_home, dtype=float)
        if q.shape != (robot.n,):
            raise ConfigError(
                f"cold_start.q_home must have {robot.n} entries (one per joint of "
                f"{robot.name}), got {q.shape[0]}: {self.cold_start.q_home!r}"
            )
        lim = robot.limits
        bad = np.flatnonzero((q < lim.q_min) | (q > lim.q_max))
        if bad.size:
            i = int(bad[0])
            raise ConfigError(
                f"cold_start.q_home[{i}]={float(q[i])!r} rad is outside the joint range "
                f"[{float(lim.q_min[i])!r}, {float(lim.q_max[i])!r}] rad"
            )
        return q

    def check(self) -> None:
        """Cross-field checks that need the robot: reach of the trajectory, ``q_home``."""
        robot = self.build_robot()
        if self.controller.limits is not None:
            try:
                self.controller.limits.apply(robot.limits)
            except LimitsError as exc:
                raise ConfigError(str(exc)) from None
        self.home(robot)
        lag = self.cold_start.actuator_lag
        if isinstance(lag, list) and len(lag) != robot.n:
            raise ConfigError(
                f"cold_start.actuator_lag must have {robot.n} entries (one per joint of "
                f"{robot.name}), got {len(lag)}: {lag!r}"
            )
        if self.cold_start.reference_lag is not None and lag is None:
            raise ConfigError(
                f"cold_start.reference_lag={self.cold_start.reference_lag!r} s needs "
                "cold_start.actuator_lag (the joints' lags)"
            )
        traj = self.trajectory.build()
        reach = chain_reach(robot)
        base = robot.base[:3, 3]
        times = np.linspace(0.0, self.trajectory.horizon(), 257)
        dist = np.linalg.norm(traj.positions(times) - base, axis=1)
        k = int(np.argmax(dist))
        if dist[k] > reach:
            where = "trajectory.start" if k == 0 else f"trajectory point at t={times[k]:.3g} s"
            raise ConfigError(
                f"{where} {np.round(traj.positions(times[k : k + 1])[0], 6).tolist()} m is "
                f"{dist[k]:.4g} m from the base of {robot.name}, beyond its reach "
                f"{reach:.4g} m (unreachable)"
            )
        if not math.isfinite(self.controller.dt) or self.controller.dt > self.tracking.duration:
            raise ConfigError(
                f"controller.dt={self.controller.dt!r} s must be <= tracking.duration="
                f"{self.tracking.duration!r} s"
            )


def chain_reach(robot: ScenarioRobot) -> float:
    """Upper bound of the distance from the base to the end effector [m]: the sum of the link
    translations ``Σ sqrt(a_i² + d_i²)`` plus the tool offset."""
    if not isinstance(robot, DHChain):  # e.g. qpik.robots.mujoco.MujocoRobot
        return float(robot.reach())
    links = sum(math.hypot(r.a, r.d) for r in robot.rows)
    return float(links + np.linalg.norm(robot.tool[:3, 3]))


def default_scenario_path() -> Path:
    """Path of the packaged default scenario, ``qpik/data/default.toml``."""
    return data_dir() / "default.toml"


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Load a scenario file, or the packaged default when ``path`` is None."""
    return Scenario.from_toml(default_scenario_path() if path is None else path)
