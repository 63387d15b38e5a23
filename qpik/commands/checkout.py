"""The source checkout: where ``baselines/`` and ``experiments/`` come from.

The wheel installs only the library (``qpik/``); the repository's ``baselines/`` and
``experiments/`` are not installed as top-level packages. ``qpik reproduce`` and ``qpik bench``
run them from a source checkout, found in this order:

1. the folder that holds the imported ``qpik`` package (an editable install, or a checkout on
   ``PYTHONPATH``), so the experiments match the library they import;
2. the working directory (a clone whose library is installed non-editably).

A folder is a checkout when it has ``baselines/__init__.py`` and ``experiments/__init__.py``.
The one found is put first on ``sys.path``.
"""

from __future__ import annotations

import sys
from pathlib import Path

from ..errors import MissingDependencyError

#: the packages of a checkout that the wheel does not install
CHECKOUT_PACKAGES = ("baselines", "experiments")


def is_checkout(root: Path) -> bool:
    """Whether ``root`` holds the repository's ``baselines`` and ``experiments`` packages."""
    return all((root / name / "__init__.py").is_file() for name in CHECKOUT_PACKAGES)


def candidates() -> list[Path]:
    """The folders searched for a checkout, in order (module doc)."""
    import qpik

    return [Path(qpik.__file__).resolve().parents[1], Path.cwd().resolve()]


def find_checkout() -> Path | None:
    """The first of :func:`candidates` that is a checkout, or ``None``."""
    return next((root for root in candidates() if is_checkout(root)), None)


def use_checkout() -> Path | None:
    """Put the checkout (if any) first on ``sys.path``, so ``import experiments`` finds it;
    returns its root."""
    root = find_checkout()
    if root is not None and str(root) not in sys.path:
        sys.path.insert(0, str(root))
    return root


def require_checkout(command: str) -> Path:
    """:func:`use_checkout`, or a one-line error saying that ``qpik COMMAND`` needs one.

    Raises
    ------
    MissingDependencyError
        No checkout in any of :func:`candidates`; the message names the folders searched.
    """
    root = use_checkout()
    if root is None:
        searched = ", ".join(str(p) for p in dict.fromkeys(candidates()))
        raise MissingDependencyError(
            f"qpik {command} runs the experiments/ and baselines/ of a source checkout of qpik, "
            f"and none was found (searched {searched}): run it from the root of a clone, or "
            "install the clone with pip install -e ."
        )
    return root
