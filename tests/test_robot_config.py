"""Robots from config tables: ``qpik.robots.from_table``."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import BUILTIN_ARMS, random_q

from qpik.errors import ConfigError, QPIKError
from qpik.robots import BUILTIN, DHChain, from_table, panda, paper_arm
from qpik.robots.library import PAPER_LINKS_M

LIMITS = {"q_min": -3.0, "q_max": 3.0, "v_max": 1.0, "a_max": 10.0}  # [rad], [rad/s], [rad/s²]


def _same_kinematics(a: DHChain, b: DHChain, seed: int) -> None:
    rng = np.random.default_rng(seed)
    for _ in range(5):
        q = random_q(a, rng)
        np.testing.assert_allclose(a.transform(q), b.transform(q), rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", BUILTIN_ARMS)
def test_builtin_by_name(name: str) -> None:
    robot = from_table({"name": name})
    reference = BUILTIN[name]()
    assert robot.name == name
    assert robot.n == reference.n
    assert robot.convention == reference.convention
    assert robot.limits == reference.limits
    _same_kinematics(robot, reference, seed=10)


def test_builtin_with_limit_overrides() -> None:
    v_max = [1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0]  # [rad/s]
    robot = from_table({"name": "panda", "limits": {"v_max": v_max, "a_max": 5.0}})
    reference = panda()
    np.testing.assert_array_equal(robot.limits.v_max, v_max)
    np.testing.assert_array_equal(robot.limits.a_max, np.full(7, 5.0))
    np.testing.assert_array_equal(robot.limits.q_min, reference.limits.q_min)  # untouched
    np.testing.assert_array_equal(robot.limits.q_max, reference.limits.q_max)
    np.testing.assert_array_equal(robot.limits.j_max, reference.limits.j_max)
    _same_kinematics(robot, reference, seed=11)


def test_custom_standard_table_reproduces_the_paper_arm() -> None:
    dh = [[0.0, 0.0, np.pi / 2]] + [[0.0, length, 0.0, 0.0] for length in PAPER_LINKS_M]
    limits = {"q_min": -np.pi, "q_max": np.pi, "v_max": 1.0, "a_max": 10.0, "j_max": 1000.0}
    robot = from_table({"name": "mine", "convention": "standard", "dh": dh, "limits": limits})
    assert robot.name == "mine"
    assert robot.convention == "standard"
    assert robot.limits == paper_arm().limits
    _same_kinematics(robot, paper_arm(), seed=12)


def test_custom_modified_table_reproduces_the_panda() -> None:
    rows = [(r.d, r.a, r.alpha, r.offset) for r in panda().rows]
    lim = panda().limits
    limits = {k: getattr(lim, k).tolist() for k in ("q_min", "q_max", "v_max", "a_max", "j_max")}
    spec = {"convention": "modified", "dh": [list(r) for r in rows], "limits": limits}
    robot = from_table({**spec, "tool_z": 0.107})  # [m], the flange
    assert robot.name == "custom"
    assert robot.convention == "modified"
    assert robot.limits == lim
    _same_kinematics(robot, panda(), seed=13)


def test_custom_table_uses_offsets_and_tool_z() -> None:
    # planar 2-link arm, offsets +π/2 and -π/2: q = 0 points the first link along y and the
    # second back along x; tool_z moves along the last z (= world z, α = 0).
    dh = [[0.0, 0.2, 0.0, np.pi / 2], [0.0, 0.1, 0.0, -np.pi / 2]]
    robot = from_table({"dh": dh, "limits": LIMITS, "tool_z": 0.05})
    np.testing.assert_allclose(robot.position([0.0, 0.0]), [0.1, 0.2, 0.05], atol=1e-15)
    assert robot.limits.j_max is None  # optional, not given


# ------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("spec", "message"),
    [
        (
            {"name": "ur5", "colour": "blue"},
            r"unknown key\(s\) \['colour'\]; valid keys are "
            r"\['convention', 'dh', 'limits', 'name', 'tool_z'\]",
        ),
        (
            {"name": "ur5", "limits": {"vmax": 1.0}},
            r"robot.limits: unknown key\(s\) \['vmax'\]; valid keys are "
            r"\['a_max', 'j_max', 'q_max', 'q_min', 'v_max'\]",
        ),
        (
            {"dh": [[0, 0.1, 0]], "limits": {"q_min": -1, "q_max": 1}},
            r"robot.limits is missing \['a_max', 'v_max'\]",
        ),
        ({"dh": [[0, 0.1, 0]]}, r"robot.limits is missing \['a_max', 'q_max', 'q_min', 'v_max'\]"),
        ({"dh": [[0, 0.1, 0]], "limits": LIMITS, "convention": "craig"}, "robot.convention must"),
        ({"name": "kuka"}, r"robot.name='kuka' is not a built-in arm \(\['panda', 'paper_arm'"),
        ({"dh": [], "limits": LIMITS}, "robot.dh must have at least one"),
        ({"dh": "0 0.1 0", "limits": LIMITS}, "robot.dh must be a list"),
        ({"dh": [[0, 0.1]], "limits": LIMITS}, r"DH row 0 must be \(d, a, alpha\[, offset\]\)"),
        ({"dh": [[0, np.nan, 0]], "limits": LIMITS}, "DH row 0 must be finite"),
        ({"dh": [[0, 0.1, 0]], "limits": LIMITS | {"q_max": [1, 2]}}, r"q_max must be .*\(1,\)"),
        ({"name": "ur5", "limits": {"v_max": -1.0}}, "v_max must be finite and > 0"),
        ({"name": "ur5", "limits": {"q_min": 7.0}}, "q_min must be <= q_max"),
        ({"name": "ur5", "limits": 3}, "robot.limits must be a table, got int"),
        ({"dh": [[0, 0.1, 0]], "limits": LIMITS, "tool_z": "long"}, "tool_z must be a finite"),
        ({"dh": [[0, 0.1, 0]], "limits": LIMITS, "tool_z": np.inf}, "tool_z must be a finite"),
    ],
)
def test_bad_tables_raise_config_errors_naming_the_key(spec: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as info:
        from_table(spec)
    assert isinstance(info.value, QPIKError)


def test_spec_must_be_a_table() -> None:
    with pytest.raises(ConfigError, match="robot must be a table, got list"):
        from_table(["ur5"])  # type: ignore[arg-type]
