r"""The strict reader of a URDF document: the links and joints a chain needs, or one-line errors.

The document is parsed by the standard library's :mod:`xml.etree.ElementTree` (expat), which
only accepts well-formed XML: nothing is recovered or dropped, an unquoted attribute or a
truncated file is an error naming its line and column. The file must be UTF-8 (as TOML files
are): other bytes, or an XML declaration naming another encoding, are refused. A ``DOCTYPE`` is
refused too (a URDF has none; no entity is ever expanded). No parser output reaches stdout or
stderr. Line numbers come from a second, line-tracking expat pass made only for an error
message.

Read from the ``<robot>`` root: every ``<link name>`` and every ``<joint>`` with its ``name``,
``type``, ``<parent link>``, ``<child link>``, ``<origin xyz rpy>``, ``<axis xyz>``,
``<limit lower upper velocity>`` and ``<mimic joint>``; everything else (geometry, inertia,
transmissions, ``gazebo`` tags) is ignored. Each value is checked where it is read, and an
error names the file, the line, the element and what is valid. Origins get the physical bounds
of the DH chains: ``|xyz| <= 100`` m per axis (:data:`~qpik.robots.chain.MAX_LENGTH`) and
``|rpy| <= 1000`` rad (:data:`~qpik.robots.chain.MAX_ANGLE`).

A joint's ``<origin>`` is :math:`T = \mathrm{Trans}(xyz)\, R_z(y) R_y(p) R_x(r)` (URDF's
fixed-axis roll, pitch, yaw).
"""

from __future__ import annotations

import contextlib
import gc
import math
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any, NamedTuple
from xml.parsers import expat

import numpy as np

from ..errors import InvalidInputError
from .chain import MAX_ANGLE, MAX_LENGTH

#: every joint type of the URDF specification
JOINT_TYPES = ("revolute", "continuous", "prismatic", "fixed", "floating", "planar")
_DECLARED = re.compile(rb"""^\s*<\?xml[^>]*?encoding\s*=\s*["']([^"']*)["']""")
_UTF8 = ("utf-8", "utf8", "us-ascii", "ascii")


class UrdfError(InvalidInputError):
    """A URDF cannot be turned into a robot: malformed, or a link, joint or limit is missing or
    unsupported."""


class Limit(NamedTuple):
    """A joint's ``<limit>``: each attribute ``None`` when absent."""

    lower: float | None
    upper: float | None
    velocity: float | None


class Joint(NamedTuple):
    """One ``<joint>`` as read (``origin`` (4, 4), ``axis`` (3,) as written, not normalised;
    ``position`` its place among the root's children; a tuple: made once per joint, fast)."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    limit: Limit | None
    mimic: str | None
    position: int
    lines: _Lines

    @property
    def line(self) -> int:
        """The line of the ``<joint>`` element in the file."""
        return self.lines(self.position)


@dataclass(frozen=True)
class Model:
    """The ``<robot>``: its name, its link names (in file order) and its joints."""

    name: str
    links: tuple[str, ...]
    joints: tuple[Joint, ...]


class _Lines:
    """The lines of the root's children and of their children, from a second, line-tracking
    parse made only when an error message asks for one (the main parse keeps no lines)."""

    def __init__(self, data: bytes, label: str) -> None:
        self._data, self._label = data, label
        self._found: list[tuple[int, list[int]]] | None = None

    def __call__(self, i: int, j: int | None = None) -> int:
        """The line of root child ``i`` (of its child ``j`` if given)."""
        if self._found is None:
            self._found = _line_parse(self._data, self._label)
        line, children = self._found[i]
        return line if j is None else children[j]


def _line_parse(data: bytes, label: str) -> list[tuple[int, list[int]]]:
    """``[(line, [line of each child])]`` of the root's children; raises on a DOCTYPE."""
    parser = expat.ParserCreate()
    found: list[tuple[int, list[int]]] = []
    depth = [0]

    def start(_tag: str, _attrib: dict[str, str]) -> None:
        d = depth[0]
        if d == 1:
            found.append((parser.CurrentLineNumber, []))
        elif d == 2:
            found[-1][1].append(parser.CurrentLineNumber)
        depth[0] = d + 1

    def end(_tag: str) -> None:
        depth[0] -= 1

    def doctype(name: str, *_args: Any) -> None:
        raise UrdfError(
            f"URDF {label}, line {parser.CurrentLineNumber}: a <!DOCTYPE {name}> is not "
            "accepted (a URDF has none; entities are not expanded)"
        )

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.StartDoctypeDeclHandler = doctype
    parser.Parse(data, True)
    return found


def _tree(data: bytes, label: str) -> ET.Element:
    """The element tree of a well-formed UTF-8 document, or a :class:`UrdfError`."""
    try:
        data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data.count(b"\n", 0, exc.start) + 1
        raise UrdfError(
            f"URDF {label}: not UTF-8 text (URDF files are read as UTF-8): byte "
            f"{data[exc.start]:#04x} at offset {exc.start} (line {line}) cannot be decoded"
        ) from None
    declared = _DECLARED.match(data)
    if declared and declared.group(1).decode("ascii", "replace").lower() not in _UTF8:
        raise UrdfError(
            f"URDF {label}, line 1: the XML declaration names encoding "
            f"{declared.group(1).decode('ascii', 'replace')!r}; URDF files are read as UTF-8"
        )
    if b"<!DOCTYPE" in data:
        try:
            _line_parse(data, label)  # raises on a DOCTYPE (not on the word in a comment)
        except expat.ExpatError:
            pass  # malformed: the parse below says where
    try:
        return ET.fromstring(data)
    except ET.ParseError as exc:
        line, column = exc.position
        reason = expat.errors.messages.get(exc.code, str(exc)) if exc.code else str(exc)
        if line == 1 and column == 0 and not data.strip():
            raise UrdfError(f"URDF {label}: empty file (no <robot> element)") from None
        raise UrdfError(
            f"URDF {label}, line {line}, column {column + 1}: not well-formed XML ({reason})"
        ) from None


def _triples(
    texts: list[str], where: Callable[[int], str], key: str, unit: str, bound: float
) -> np.ndarray:
    """``(m, 3)``: each of ``texts`` three finite numbers of magnitude ``<= bound``, converted
    all at once; the first that is not is named by ``where(its index)``."""
    m = len(texts)
    words = [text.split() for text in texts]
    out: np.ndarray | None = None
    if all(len(w) == 3 for w in words):  # three numbers each (not only three per joint on average)
        try:
            out = np.array(words, dtype=float).reshape(m, 3)
        except ValueError:
            out = None
    if out is not None:
        finite: np.ndarray = np.isfinite(out).all(axis=1)
        good = finite & (np.abs(np.where(finite[:, None], out, 0.0)).max(axis=1) <= bound)
        if good.all():
            return out
        first = int(np.flatnonzero(~good)[0])
    else:  # a count or a word is wrong somewhere: find it
        first = next(i for i, t in enumerate(texts) if not _three_numbers(t))
    text = texts[first]
    what = f"{where(first)}: {key}"
    if not _three_numbers(text):
        raise UrdfError(f"{what} must be three finite numbers [{unit}], got {text!r}")
    raise UrdfError(f"{what} must be within {bound:g} {unit} on each axis, got {text!r}")


def _three_numbers(text: str) -> bool:
    try:
        values = [float(v) for v in text.split()]
    except ValueError:
        return False
    return len(values) == 3 and all(math.isfinite(v) for v in values)


def origin_matrices(xyz: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    """``Trans(xyz) R_z(y) R_y(p) R_x(r)`` (m, 4, 4) of ``xyz``, ``rpy`` (m, 3) (module doc)."""
    cr, cp, cy = np.cos(rpy).T
    sr, sp, sy = np.sin(rpy).T
    out = np.zeros((xyz.shape[0], 4, 4))
    out[:, 0, 0] = cy * cp
    out[:, 0, 1] = cy * sp * sr - sy * cr
    out[:, 0, 2] = cy * sp * cr + sy * sr
    out[:, 1, 0] = sy * cp
    out[:, 1, 1] = sy * sp * sr + cy * cr
    out[:, 1, 2] = sy * sp * cr - cy * sr
    out[:, 2, 0] = -sp
    out[:, 2, 1] = cp * sr
    out[:, 2, 2] = cp * cr
    out[:, :3, 3] = xyz
    out[:, 3, 3] = 1.0
    return out


_PARTS = ("parent", "child", "origin", "axis", "limit", "mimic")


@dataclass
class _Raw:
    """The joints' values as read, before their numbers are converted (all at once)."""

    lines: _Lines
    joints: list[tuple[str, str, str, str, int, Limit | None, str | None]] = field(
        default_factory=list
    )
    xyz: list[str] = field(default_factory=list)
    rpy: list[str] = field(default_factory=list)
    axis: list[str] = field(default_factory=list)
    origin_at: list[tuple[str, int, int | None]] = field(default_factory=list)
    axis_at: list[tuple[str, int, int | None]] = field(default_factory=list)

    def where(self, at: tuple[str, int, int | None], label: str) -> str:
        """``joint NAME of URDF LABEL, line L`` of a sub-element (or of the joint)."""
        name, i, j = at
        return f"joint {name!r} of URDF {label}, line {self.lines(i, j)}"


def _parts(where: Any, element: ET.Element) -> dict[str, tuple[int, ET.Element]]:
    """A joint's sub-elements by tag, with their positions (at most one of each that is read);
    ``where(j)`` names the joint (or its sub-element ``j``) in a message."""
    found: dict[str, tuple[int, ET.Element]] = {}
    for j, child in enumerate(element):
        tag = child.tag
        if tag in found and tag in _PARTS:
            raise UrdfError(f"{where(j)}: a second <{tag}>; at most one is valid")
        found[tag] = (j, child)
    for tag in ("parent", "child"):
        item = found.get(tag)
        if item is None:
            raise UrdfError(f"{where(None)} has no <{tag} link=...> element (one is required)")
        if not item[1].get("link"):
            raise UrdfError(f"{where(item[0])}: <{tag}> has no link=... attribute")
    return found


def _limit(where: Callable[[], str], element: ET.Element) -> Limit:
    values = []
    for key in ("lower", "upper", "velocity"):
        text = element.get(key)
        try:
            values.append(None if text is None else float(text))
        except ValueError:
            raise UrdfError(f"{where()}: <limit {key}> must be a number, got {text!r}") from None
    return Limit(*values)


def _joint(i: int, element: ET.Element, label: str, raw: _Raw) -> None:
    """Read root child ``i``, a ``<joint>``, into ``raw``."""
    name = element.get("name", "")
    lines = raw.lines
    if not name:
        raise UrdfError(f"URDF {label}, line {lines(i)}: a <joint> has no name attribute")

    def where(j: int | None) -> str:
        return raw.where((name, i, j), label)

    kind = element.get("type", "")
    if kind not in JOINT_TYPES:
        raise UrdfError(
            f"{where(None)}: type={kind!r} is not a URDF joint type {list(JOINT_TYPES)}"
        )
    parts = _parts(where, element)
    j, origin = parts.get("origin", (None, None))
    raw.xyz.append("0 0 0" if origin is None else origin.get("xyz", "0 0 0"))
    raw.rpy.append("0 0 0" if origin is None else origin.get("rpy", "0 0 0"))
    raw.origin_at.append((name, i, j))
    j, axis = parts.get("axis", (None, None))
    raw.axis.append("1 0 0" if axis is None else axis.get("xyz", "1 0 0"))
    raw.axis_at.append((name, i, j))
    j, lim = parts.get("limit", (None, None))
    limit = None if lim is None else _limit(lambda: where(j), lim)
    _, mimic = parts.get("mimic", (None, None))
    parent, child = parts["parent"][1].get("link", ""), parts["child"][1].get("link", "")
    raw.joints.append(
        (name, kind, parent, child, i, limit, None if mimic is None else mimic.get("joint", "?"))
    )


@contextlib.contextmanager
def paused_gc() -> Iterator[None]:
    """Pause the cyclic garbage collector while a URDF is read and its chain built: the reader
    makes only acyclic objects, and the collector's passes over the growing tree would make
    the time grow faster than the file."""
    enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if enabled:
            gc.enable()


def read_urdf(data: bytes, label: str) -> Model:
    """The :class:`Model` of a URDF document (module doc), or a one-line :class:`UrdfError`
    naming ``label`` (the file), the line, the element and what is valid."""
    with paused_gc():
        return _read(data, label)


def _read(data: bytes, label: str) -> Model:
    root = _tree(data, label)
    lines = _Lines(data, label)
    if root.tag != "robot":
        raise UrdfError(
            f"URDF {label}: the root element is <{root.tag}>; a URDF's root is <robot name=...>"
        )
    robot_name = root.get("name", "")
    if not robot_name:
        raise UrdfError(f"URDF {label}: <robot> has no name attribute")
    links: dict[str, int] = {}
    seen: dict[str, int] = {}
    raw = _Raw(lines)
    for i, element in enumerate(root):
        tag = element.tag
        if tag == "link":
            name = element.get("name", "")
            if not name:
                raise UrdfError(f"URDF {label}, line {lines(i)}: a <link> has no name")
            if name in links:
                raise UrdfError(
                    f"URDF {label}, line {lines(i)}: link {name!r} is defined twice (first on "
                    f"line {lines(links[name])}); link names must be unique"
                )
            links[name] = i
        elif tag == "joint":
            _joint(i, element, label, raw)
            name = raw.joints[-1][0]
            if name in seen:
                raise UrdfError(
                    f"URDF {label}, line {lines(i)}: joint {name!r} is defined twice (first on "
                    f"line {lines(seen[name])}); joint names must be unique"
                )
            seen[name] = i

    def at(places: list[tuple[str, int, int | None]]) -> Callable[[int], str]:
        return lambda k: raw.where(places[k], label)

    xyz = _triples(raw.xyz, at(raw.origin_at), "<origin xyz>", "m", MAX_LENGTH)
    rpy = _triples(raw.rpy, at(raw.origin_at), "<origin rpy>", "rad", MAX_ANGLE)
    axes = _triples(raw.axis, at(raw.axis_at), "<axis xyz>", "-", math.inf)
    origins = origin_matrices(xyz, rpy)
    joints = []
    for k, (name, kind, parent, child, i, limit, mimic) in enumerate(raw.joints):
        for role, link in (("parent", parent), ("child", child)):
            if link not in links:
                raise UrdfError(
                    f"joint {name!r} of URDF {label}, line {lines(i)}: its {role} link {link!r} "
                    "is not a <link> of the file"
                )
        joints.append(Joint(name, kind, parent, child, origins[k], axes[k], limit, mimic, i, lines))
    return Model(robot_name, tuple(links), tuple(joints))
