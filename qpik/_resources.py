"""Files shipped with qpik (``qpik/data``), named ``"qpik:NAME"`` wherever a file is accepted.

``qpik run --config qpik:urdf_pose.toml``, ``[robot] urdf = "qpik:example_arm7.urdf"`` and
``[robot] mjcf = "qpik:example_arm.xml"`` name files of the installed package, so a scenario
or a command works the same from a source checkout and after ``pip install``. Any other text is
a path (absolute, or relative to the working directory), returned unchanged for the caller to
check.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from .errors import QPIKError

#: prefix of a file shipped in ``qpik/data``: ``"qpik:NAME"``
PACKAGE_PREFIX = "qpik:"
#: the kinds of shipped files by suffix, in the words of messages and ``qpik info``
KINDS = {".toml": "scenarios", ".urdf": "URDF", ".xml": "MJCF"}


def data_dir() -> Path:
    """The folder of the shipped files (``qpik/data`` of the imported package)."""
    return Path(str(resources.files("qpik") / "data"))


def shipped(suffix: str) -> list[str]:
    """Names of the shipped files ending in ``suffix`` (``".toml"``, ``".urdf"``, ``".xml"``),
    sorted."""
    return sorted(p.name for p in data_dir().glob(f"*{suffix}") if p.is_file())


def resolve_shipped(path: str | Path, *, field: str, suffix: str, error: type[QPIKError]) -> Path:
    """The file a user named: ``"qpik:NAME"`` is ``NAME`` in :func:`data_dir`.

    Parameters
    ----------
    path : str or Path
        ``"qpik:NAME"``, or a path (returned as ``Path(path)``, unchecked).
    field : str
        What the value was given as, for the message (``"config"``, ``"urdf"``, ``"mjcf"``).
    suffix : str
        Suffix of the files of this kind; the message lists the shipped ones.
    error : type of QPIKError
        Raised when ``NAME`` is not shipped.

    Raises
    ------
    QPIKError
        ``error``, one line naming the field, the value and the shipped names of this kind.
    """
    text = str(path)
    if not text.startswith(PACKAGE_PREFIX):
        return Path(text)
    name = text[len(PACKAGE_PREFIX) :]
    found = data_dir() / name
    if name and "/" not in name and "\\" not in name and found.is_file():
        return found
    names = [PACKAGE_PREFIX + n for n in shipped(suffix)]
    raise error(f"{field}={text!r}: qpik ships no file {name!r}; shipped {KINDS[suffix]}: {names}")
