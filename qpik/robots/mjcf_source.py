"""Where a MuJoCo model comes from: an MJCF file (or one shipped as ``qpik:NAME``) or string.

``mujoco`` (the ``qpik[mujoco]`` extra) is imported only when a model is parsed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

from .._resources import PACKAGE_PREFIX, resolve_shipped
from ..errors import InvalidInputError, MissingDependencyError

if TYPE_CHECKING:  # pragma: no cover
    import mujoco

#: MuJoCo version that has ``MjSpec`` (model editing), needed by the MuJoCo plant
MIN_MUJOCO = "3.2"


def import_mujoco() -> ModuleType:
    """``import mujoco``, or :class:`~qpik.robots.mjcf.MissingDependencyError` with the fix."""
    try:
        import mujoco
    except ImportError as exc:
        raise MissingDependencyError(
            "mujoco is required for the MuJoCo robot and plant but is not installed; install "
            f"it with `pip install 'qpik[mujoco]'` (mujoco>={MIN_MUJOCO})"
        ) from exc
    if not hasattr(mujoco, "MjSpec"):
        raise MissingDependencyError(
            f"mujoco {getattr(mujoco, '__version__', '?')} is too old for qpik's MuJoCo plant "
            f"(needs MjSpec, mujoco>={MIN_MUJOCO}); upgrade with `pip install -U 'qpik[mujoco]'`"
        )
    return mujoco


@dataclass(frozen=True)
class MjcfSource:
    """Where a model comes from, so a plant can parse and edit its own copy.

    ``kind`` is ``"file"`` (``text`` is a path; includes and meshes resolve next to it) or
    ``"xml"`` (``text`` is the MJCF document).
    """

    kind: str
    text: str

    @classmethod
    def file(cls, path: str | Path) -> MjcfSource:
        """A file source; ``"qpik:NAME"`` names a file shipped in ``qpik/data``."""
        return cls("file", str(resolve_path(path)))

    @classmethod
    def xml(cls, xml: str) -> MjcfSource:
        """An MJCF document held in memory."""
        return cls("xml", str(xml))

    def spec(self) -> mujoco.MjSpec:
        """A fresh, editable ``mujoco.MjSpec`` of the model."""
        mj = import_mujoco()
        try:
            if self.kind == "file":
                return mj.MjSpec.from_file(self.text)
            return mj.MjSpec.from_string(self.text)
        except Exception as exc:  # MuJoCo raises ValueError with the parser's message
            where = self.text if self.kind == "file" else "the MJCF string"
            raise InvalidInputError(f"could not load MJCF from {where}: {exc}") from exc

    def compile(self) -> mujoco.MjModel:
        """The compiled model."""
        return compile_spec(self.spec(), self)

    @property
    def label(self) -> str:
        """File path or ``"<xml>"``, for messages."""
        return self.text if self.kind == "file" else "<xml>"


def compile_spec(spec: mujoco.MjSpec, source: MjcfSource) -> mujoco.MjModel:
    """``spec.compile()`` with MuJoCo's error re-raised as :class:`InvalidInputError`."""
    try:
        return spec.compile()
    except Exception as exc:
        raise InvalidInputError(f"could not compile MJCF {source.label}: {exc}") from exc


def resolve_path(path: str | Path) -> Path:
    """An existing MJCF path: absolute, relative to the working directory, or ``qpik:NAME``."""
    text = str(path)
    if text.startswith(PACKAGE_PREFIX):
        return resolve_shipped(text, field="mjcf", suffix=".xml", error=InvalidInputError)
    p = Path(text).expanduser()
    if not p.is_file():
        raise InvalidInputError(
            f"mjcf={text!r}: no such file (resolved to {p.resolve()}; relative paths are taken "
            f"from the working directory, and 'qpik:NAME' names a file shipped with qpik)"
        )
    return p.resolve()
