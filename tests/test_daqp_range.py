"""The direct daqp binding's supported release range, and the warning outside it."""

from __future__ import annotations

import importlib.metadata
import re
import warnings
from collections.abc import Iterator
from pathlib import Path

import pytest
import tomllib

from qpik.compiled import daqp_binding, daqp_direct
from qpik.compiled.jit import HAVE_NUMBA
from qpik.errors import QPIKWarning, SlowPathWarning

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize(
    ("version", "supported"),
    [
        ("0.11.0", True),  # the lowest supported release, included
        ("0.11", True),  # the same release written short
        ("0.11.0.post1", True),  # a rebuild of the same source
        ("0.10.9", False),  # just below
        ("0.11.1", False),  # the first release above, excluded
        ("0.12.0", False),
        ("1.0.0", False),
        ("0.5", False),  # what pyproject allowed before
        ("unknown", False),
    ],
)
def test_the_supported_range_bounds(version: str, supported: bool) -> None:
    assert daqp_direct.DAQP_SUPPORTED == ("0.11.0", "0.11.1")
    assert daqp_direct.direct_supported(version) is supported


def test_pyproject_allows_the_supported_range_and_nothing_below_it() -> None:
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    (spec,) = [d for d in deps if re.match(r"daqp\b", d)]
    low = re.search(r">=\s*([\d.]+)", spec)
    high = re.search(r"<\s*([\d.]+)", spec)
    assert low is not None and high is not None, spec
    release = daqp_direct.release
    assert release(low.group(1)) == release(daqp_direct.DAQP_SUPPORTED[0])
    assert release(daqp_direct.DAQP_SUPPORTED[1]) <= release(high.group(1))


@pytest.fixture
def fresh_checks() -> Iterator[None]:
    """Re-arm the once-per-process checks, and leave them re-armed for the real version."""
    daqp_direct.daqp_library.cache_clear()
    daqp_direct.warn_slow_path.cache_clear()
    yield
    daqp_direct.daqp_library.cache_clear()
    daqp_direct.warn_slow_path.cache_clear()


@pytest.mark.skipif(not HAVE_NUMBA, reason="the direct binding exists only with numba")
@pytest.mark.parametrize("version", ["0.10.9", "0.11.1", "0.12.0"])
def test_a_release_outside_the_range_warns_once_and_names_the_slow_path(
    version: str, monkeypatch: pytest.MonkeyPatch, fresh_checks: None
) -> None:
    # patched where daqp_library looks it up (daqp_direct re-exports it)
    monkeypatch.setattr(daqp_binding, "daqp_version", lambda: version)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert daqp_direct.daqp_library() is None
        daqp_direct.daqp_library.cache_clear()  # asked again: no second warning
        assert daqp_direct.daqp_library() is None
    slow = [w for w in caught if issubclass(w.category, SlowPathWarning)]
    assert len(slow) == 1 and issubclass(slow[0].category, QPIKWarning)
    text = str(slow[0].message)
    assert f"daqp {version} is outside" in text and "daqp.Model" in text
    assert "install daqp==0.11.0" in text


@pytest.mark.skipif(not HAVE_NUMBA, reason="the direct binding exists only with numba")
def test_the_installed_release_is_supported_and_binds_without_a_warning(
    fresh_checks: None,
) -> None:
    assert daqp_direct.direct_supported(importlib.metadata.version("daqp"))  # the pin holds
    with warnings.catch_warnings():
        warnings.simplefilter("error", SlowPathWarning)
        assert daqp_direct.daqp_library() is not None
