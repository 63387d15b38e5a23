"""Malformed robots never load, accepted inputs stay bounded, and every input goes through the
same checks: one test (or a group) per failure found by the adversarial round.

URDF files
----------
A URDF that is not well-formed XML is an error naming the file, the line and the column (an
XML parser that recovers drops the broken element and loads a different arm); so is a file
that is not UTF-8, one whose root is not ``<robot>``, and a directory given as the file. A NaN
or a 1e200 m origin names the joint, the line and the attribute. Nothing is printed.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from qpik.errors import InvalidInputError
from qpik.robots import TreeChain, UrdfError, from_urdf, from_urdf_string
from qpik.robots.limits import JointLimits

LIM = '<limit lower="-2" upper="2" velocity="1"/>'


def _urdf(origin: str = 'xyz="0 0 0.3" rpy="0 0 0"', axis: str = "0 0 1") -> str:
    """A two-joint arm; the second joint's ``<origin>`` attributes and axis are the
    arguments (line 5)."""
    return "\n".join(
        [
            '<?xml version="1.0"?>',
            '<robot name="two">',
            '<link name="base"/><link name="l1"/><link name="tip"/>',
            f'<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>{LIM}'
            '<axis xyz="0 0 1"/><origin xyz="0 0 0.1"/></joint>',
            f'<joint name="j2" type="revolute"><parent link="l1"/><child link="tip"/>{LIM}'
            f'<origin {origin}/><axis xyz="{axis}"/></joint>',
            "</robot>",
        ]
    )


def _load(text: str | bytes, tmp_path: Path) -> object:
    path = tmp_path / "arm.urdf"
    path.write_bytes(text if isinstance(text, bytes) else text.encode())
    return from_urdf(path, "tip", a_max=1.0)


def test_a_well_formed_urdf_loads(tmp_path: Path) -> None:
    robot = _load(_urdf(), tmp_path)
    assert robot.n == 2  # type: ignore[attr-defined]
    q = np.zeros(2)
    assert np.allclose(robot.position(q), [0.0, 0.0, 0.4], atol=1e-15)  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (_urdf('xyz=0 0 0.3 rpy="0 0 0"'), r"arm\.urdf, line 5, column \d+: not well-formed XML"),
        (_urdf()[:-40], r"arm\.urdf, line \d+, column \d+: not well-formed XML"),  # truncated
        ("hello, not a URDF", r"arm\.urdf, line 1, column 1: not well-formed XML"),
        ("", r"arm\.urdf: empty file"),
        ('<sdf version="1.6"><model name="m"/></sdf>', r"root element is <sdf>; a URDF's root"),
        ("<robot><link name='a'/></robot>", r"<robot> has no name attribute"),
        (
            _urdf().replace("?>", "?><!DOCTYPE robot [<!ENTITY a 'b'>]>", 1),
            r"line 1: a <!DOCTYPE robot> is not accepted",
        ),
        (
            _urdf('xyz="nan 0 0.3"'),
            r"joint 'j2' of URDF .*arm\.urdf, line 5: <origin xyz> must be three finite numbers "
            r"\[m\], got 'nan 0 0.3'",
        ),
        (
            _urdf('xyz="1e200 0 0"'),
            r"joint 'j2' of URDF .*, line 5: <origin xyz> must be within 100 m on each axis",
        ),
        (_urdf('rpy="0 0"'), r"joint 'j2' .*line 5: <origin rpy> must be three finite numbers"),
        (_urdf(axis="0 0 0"), r"joint 'j2' .*line 5: <axis xyz> must be a non-zero 3-vector"),
        (_urdf(axis="0 inf 0"), r"joint 'j2' .*line 5: <axis xyz> must be three finite numbers"),
        (
            _urdf().replace('type="revolute"><parent link="l1"', 'type="hinge"><parent link="l1"'),
            r"joint 'j2' .*line 5: type='hinge' is not a URDF joint type \['revolute'",
        ),
        (
            _urdf().replace('<child link="tip"/>', '<child link="top"/>'),
            r"joint 'j2' .*line 5: its child link 'top' is not a <link> of the file",
        ),
        (
            _urdf().replace('<link name="tip"/>', '<link name="tip"/><link name="l1"/>'),
            r"line 3: link 'l1' is defined twice",
        ),
    ],
    ids=[
        "unquoted attribute",
        "truncated",
        "not XML",
        "empty",
        "wrong root",
        "robot without name",
        "doctype",
        "nan origin",
        "1e200 origin",
        "two rpy values",
        "zero axis",
        "infinite axis",
        "unknown joint type",
        "undefined link",
        "link twice",
    ],
)
def test_malformed_urdf_is_one_line_naming_file_line_and_element(
    text: str, message: str, tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    with pytest.raises(UrdfError, match=message) as info:
        _load(text, tmp_path)
    assert "\n" not in str(info.value)
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # no parser chatter


def test_non_utf8_urdf_is_refused(tmp_path: Path) -> None:
    latin = _urdf().replace('name="two"', 'name="bras_\u00e9"').encode("latin-1")
    with pytest.raises(UrdfError, match=r"not UTF-8 text .*byte 0xe9 at offset \d+ \(line 2\)"):
        _load(latin, tmp_path)
    declared = _urdf().replace('version="1.0"', 'version="1.0" encoding="ISO-8859-1"')
    with pytest.raises(UrdfError, match=r"names encoding 'ISO-8859-1'; URDF files are read as"):
        _load(declared, tmp_path)
    utf8 = _urdf().replace('name="two"', 'name="bras_\u00e9"')
    assert _load(utf8.encode("utf-8"), tmp_path).name == "bras_\u00e9"  # type: ignore[attr-defined]


def test_a_directory_is_not_called_missing(tmp_path: Path) -> None:
    with pytest.raises(UrdfError, match=r"urdf='.*': a directory, not a file"):
        from_urdf(tmp_path, "tip", a_max=1.0)


def test_a_tiny_axis_is_a_direction() -> None:
    """``(0, 1e-300, 0)`` is the y axis (its norm underflows, its direction does not)."""
    tiny = from_urdf_string(_urdf(axis="0 1e-300 0"), "tip", a_max=1.0)
    unit = from_urdf_string(_urdf(axis="0 1 0"), "tip", a_max=1.0)
    assert np.array_equal(tiny.axis, unit.axis)
    q = np.array([0.3, -0.7])
    assert np.array_equal(tiny.pose(q), unit.pose(q))
    direct = TreeChain(np.tile(np.eye(4), (2, 1, 1)), [[0.0, 1e-300, 0.0]], [False], _limits(1))
    assert np.array_equal(direct.axis, [[0.0, 1.0, 0.0]])


def _limits(n: int) -> JointLimits:
    return JointLimits.create(n, -2.0, 2.0, 1.0, 1.0)


@pytest.mark.parametrize(
    ("fixed", "message"),
    [
        (np.full((2, 4, 4), np.nan), r"fixed\[0\] \(the transform before joint 1\) must be finite"),
        (
            np.array([np.eye(4), np.eye(4) + np.eye(4, k=3) * 1e200]),
            r"fixed\[1\] translation must be within 100 m on each axis",
        ),
    ],
    ids=["nan", "1e200 m"],
)
def test_tree_chain_transforms_are_finite_and_bounded(fixed: np.ndarray, message: str) -> None:
    with pytest.raises(InvalidInputError, match=message):
        TreeChain(fixed, [[0.0, 0.0, 1.0]], [False], _limits(1))


def test_a_long_chain_loads_the_right_arm(tmp_path: Path) -> None:
    """10,000 revolute joints about y, each 1 mm above the previous one: with every joint at
    ``α`` the tip is ``l Σ_{k<N} (sin kα, 0, cos kα)`` (joint ``k`` turns the links after it),
    a closed form (the sums of sines and cosines of an arithmetic progression)."""
    n, length, alpha = 10_000, 1e-3, 2e-4
    parts = ['<robot name="long">', '<link name="l0"/>']
    for i in range(n):
        parts.append(f'<link name="l{i + 1}"/>')
        parts.append(
            f'<joint name="j{i}" type="revolute"><parent link="l{i}"/><child link="l{i + 1}"/>'
            f'<origin xyz="0 0 {length}"/><axis xyz="0 1 0"/>{LIM}</joint>'
        )
    parts.append("</robot>")
    path = tmp_path / "long.urdf"
    path.write_text("\n".join(parts), encoding="utf-8")
    robot = from_urdf(path, f"l{n}", a_max=1.0)
    assert robot.n == n and robot.joint_names[0] == "j0" and robot.joint_names[-1] == f"j{n - 1}"
    half = math.sin(n * alpha / 2) / math.sin(alpha / 2)
    expected = (
        length
        * half
        * np.array([math.sin((n - 1) * alpha / 2), 0.0, math.cos((n - 1) * alpha / 2)])
    )
    got = robot.position(np.full(n, alpha))
    # 10,000 rotations composed in double precision: ~n ε relative
    assert np.allclose(got, expected, rtol=0.0, atol=n * 1e-16 * n * length)
