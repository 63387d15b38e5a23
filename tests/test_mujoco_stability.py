"""The MuJoCo plant stays stable on light user models, and stops with an error when it cannot."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from qpik.cli import main
from qpik.errors import SimulationDivergedError
from qpik.robots import paper_arm
from qpik.robots.mjcf import to_mjcf
from qpik.sim.plants import MujocoPlant
from qpik.sim.plants.stability import explicit_margin, implicit_margin

LINK_RADIUS = 0.004  # [m] capsules of the paper arm: its last link weighs ~1 g
V = 0.5  # [rad/s] commanded joint speed, inside the paper arm's v_max of 1 rad/s


def _user_mjcf(path: Path, **options: object) -> Path:
    """The paper arm as light capsules, written as a user would: MuJoCo's default integrator
    (Euler), no ``integrator`` attribute."""
    xml = to_mjcf(paper_arm(), link_radius=LINK_RADIUS, **options)  # type: ignore[arg-type]
    path.write_text(xml.replace(' integrator="implicitfast"', ""))
    return path


def _step_map(h: float, kp: float, kv: float, m: float, implicit: bool) -> np.ndarray:
    """One semi-implicit Euler step of ``m q̈ = −kp q − kv q̇`` on ``(q, q̇)``, written from
    the integrators' definitions (not from the stability module)."""
    if implicit:  # (m + h kv) Δq̇ = h (−kp q − kv q̇)
        dv = np.array([-h * kp, -h * kv]) / (m + h * kv)
    else:  # m Δq̇ = h (−kp q − kv q̇)
        dv = np.array([-h * kp, -h * kv]) / m
    v_row = np.array([0.0, 1.0]) + dv
    return np.array([np.array([1.0, 0.0]) + h * v_row, v_row])


def test_stability_margins_match_the_spectral_radius_of_the_step() -> None:
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(2000):
        h = 10 ** rng.uniform(-5, -2)  # [s]
        m = 10 ** rng.uniform(-7, -2)  # [kg m²]
        kv = 10 ** rng.uniform(-4, 1)  # [N m s/rad]
        kp = 0.0 if rng.random() < 0.3 else 10 ** rng.uniform(-1, 4)  # [N m/rad]
        for implicit, margin in ((False, explicit_margin), (True, implicit_margin)):
            mu = float(margin(np.array([m]), np.array([kv]), np.array([kp]), h)[0])
            if abs(mu - 1.0) < 1e-3:  # on the boundary the radius is 1 up to rounding
                continue
            step = _step_map(h, kp, kv, m, implicit)
            # without kp the position is a neutral integrator (eigenvalue 1): the servo's
            # stability is that of the velocity, the (q̇ → q̇) entry
            rho = abs(step[1, 1]) if kp == 0.0 else max(abs(np.linalg.eigvals(step)))
            assert (rho < 1.0) == (mu < 1.0), (h, m, kv, kp, implicit, mu, rho)
            checked += 1
    assert checked > 3000


@pytest.mark.parametrize("actuator", ["velocity", "position"])
def test_light_user_model_without_actuators_is_stable(tmp_path: Path, actuator: str) -> None:
    plant = MujocoPlant(_user_mjcf(tmp_path / "arm.xml"), actuator=actuator, noise_std=0.0)
    assert plant.describe()["integrator"] == "mjINT_IMPLICITFAST"
    assert "joint5" in plant.describe()["integrator_note"]  # the lightest joint needs it
    plant.reset(np.full(5, 0.5))
    peak = 0.0
    for k in range(200):  # 0.2 s of ±V steps on every joint
        plant.step(np.full(5, V if (k // 50) % 2 == 0 else -V))
        assert np.all(np.isfinite(plant.qvel))
        peak = max(peak, float(np.max(np.abs(plant.qvel))))
    # the servos follow the commands: on the default (heavier) paper arm the measured speed
    # exceeds the command by < 2 % (inertial coupling, test_mujoco_plant); 1.5 V is a loose
    # stability bound, which a diverging run (1e5 rad/s, reset to qpos0) misses by far
    assert V * 0.9 < peak < 1.5 * V


def _stiff_mjcf(path: Path) -> Path:
    """Own position servos far too stiff for the 1 g last link at h = 0.25 ms:
    ``(h² kp − 2 h kv)/(4 M) ≈ 16 > 1``, unstable under any MuJoCo integrator."""
    return _user_mjcf(path, actuator="position", kp=1e3, kv=1e-3)


def test_divergence_raises_naming_the_joint_and_time(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    plant = MujocoPlant(_stiff_mjcf(tmp_path / "stiff.xml"), actuator="position", noise_std=0.0)
    plant.reset(np.full(5, 0.5))
    with pytest.raises(SimulationDivergedError, match="diverged at joint 'joint") as info:
        for _ in range(100):
            plant.step(np.full(5, V))
    assert info.value.joint in plant.joint_names
    assert 0.0 <= info.value.time < 0.1  # [s] a fast instability: within the first steps
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_run_on_a_diverging_model_exits_2_with_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.chdir(tmp_path)
    _stiff_mjcf(tmp_path / "stiff.xml")
    (tmp_path / "stiff.toml").write_text(
        'method = "qpik"\n[robot]\nmjcf = "stiff.xml"\n[robot.limits]\nv_max = 1.0\n'
        'a_max = 10.0\n[plant]\nkind = "mujoco"\nactuator = "position"\n'
        '[cold_start]\nmode = "static"\n[tracking]\nduration = 0.05\n'
    )
    assert main(["run", "--config", "stiff.toml", "--quiet"]) == 2
    out, err = capsys.readouterr()
    assert out == ""  # no metrics table
    assert len(err.strip().splitlines()) == 1 and "diverged at joint" in err
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()
