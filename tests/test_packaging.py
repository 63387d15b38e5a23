"""What a packager and a citing user see: license, changelog, citation, version, wheel contents,
and the source checkout that ``qpik reproduce`` / ``qpik bench`` need."""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
import tomllib
import yaml
from setuptools import find_namespace_packages

import qpik
from qpik.cli import main
from qpik.commands import checkout
from qpik.errors import MissingDependencyError

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PROJECT = PYPROJECT["project"]


def _source_version() -> str:
    """``__version__`` as written in ``qpik/__init__.py`` (read from the source, not imported)."""
    tree = ast.parse((ROOT / "qpik" / "__init__.py").read_text())
    (value,) = [
        node.value.value
        for node in tree.body
        if isinstance(node, ast.Assign)
        and [getattr(t, "id", None) for t in node.targets] == ["__version__"]
        and isinstance(node.value, ast.Constant)
    ]
    return value


def test_the_version_is_single_sourced_from_qpik_init() -> None:
    assert "version" not in PROJECT and "version" in PROJECT["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "qpik.__version__"}
    assert re.fullmatch(r"\d+\.\d+\.\d+", _source_version())
    assert qpik.__version__ == _source_version()


def test_citation_and_changelog_carry_the_package_version() -> None:
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert str(cff["version"]) == _source_version()
    changelog = (ROOT / "CHANGELOG.md").read_text()
    releases = re.findall(r"^## \[([^\]]+)\](?: - (\d{4}-\d{2}-\d{2}))?$", changelog, re.M)
    assert releases[0] == ("Unreleased", "")  # Keep a Changelog: Unreleased on top
    version, date = releases[1]  # the newest release is the current version, dated
    assert version == _source_version() and date
    assert str(cff["date-released"]) == date


def test_the_license_file_is_the_apache_2_text_the_metadata_names() -> None:
    text = (ROOT / "LICENSE").read_text()
    assert PROJECT["license"] == "Apache-2.0" and PROJECT["license-files"] == ["LICENSE"]
    assert text.split("\n", 2)[:2] == [
        " " * 33 + "Apache License",
        " " * 27 + "Version 2.0, January 2004",
    ]
    # the 9 sections of the terms, the end marker and the appendix of the standard text
    for n, title in enumerate(
        [
            "Definitions",
            "Grant of Copyright License",
            "Grant of Patent License",
            "Redistribution",
            "Submission of Contributions",
            "Trademarks",
            "Disclaimer of Warranty",
            "Limitation of Liability",
            "Accepting Warranty or Additional Liability",
        ],
        start=1,
    ):
        assert f"   {n}. {title}." in text
    assert "END OF TERMS AND CONDITIONS" in text and "APPENDIX: How to apply" in text
    assert len(text.splitlines()) == 201
    # SPDX license expressions and license-files need setuptools 77 (PEP 639)
    (req,) = PYPROJECT["build-system"]["requires"]
    assert req == "setuptools>=77"


def test_citation_cff_has_the_keys_cff_1_2_0_requires() -> None:
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["cff-version"] == "1.2.0"
    for key in ("message", "title", "authors"):
        assert cff[key], key
    assert cff["type"] == "software" and cff["license"] == PROJECT["license"]
    for person in cff["authors"]:
        assert person.get("name") or person.get("family-names"), person
    (paper,) = cff["references"]
    assert paper["type"] == "article" and paper["authors"]
    assert " ".join(paper["title"].split()) == (
        "Mitigation of initial kinematic transients in redundant 5-dof manipulators via a "
        "Cold-Start framework"
    )


def test_the_wheel_holds_the_qpik_package_only() -> None:
    """The packages setuptools selects with the project's own ``packages.find`` settings."""
    find = PYPROJECT["tool"]["setuptools"]["packages"]["find"]
    packages = find_namespace_packages(
        where=str(ROOT), include=find["include"], exclude=find.get("exclude", ())
    )
    assert "qpik" in packages and "qpik.commands" in packages
    assert [p for p in packages if p.split(".")[0] != "qpik"] == []
    # ... and every shipped data file is package data (qpik:NAME works after pip install .)
    globs = PYPROJECT["tool"]["setuptools"]["package-data"]["qpik"]
    data = sorted(p.name for p in (ROOT / "qpik" / "data").iterdir())
    assert data and all(any(Path("data", n).match(g) for g in globs) for n in data)


def test_the_checkout_is_found_beside_the_imported_package() -> None:
    assert checkout.find_checkout() == ROOT
    assert checkout.is_checkout(ROOT) and not checkout.is_checkout(ROOT / "qpik")


def test_without_a_checkout_reproduce_and_bench_fail_in_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(checkout, "candidates", lambda: [tmp_path])
    with pytest.raises(MissingDependencyError, match=r"qpik bench .*source checkout"):
        checkout.require_checkout("bench")
    for command in ("reproduce", "bench"):
        assert main([command, "--quick", "--out", str(tmp_path / "out")]) == 2
        out, err = capsys.readouterr()
        assert out == "" and err.count("\n") == 1
        assert f"qpik {command}: error: qpik {command} runs the experiments/" in err
        assert str(tmp_path) in err and "pip install -e ." in err
        assert not (tmp_path / "out").exists()  # failed before writing anything


def test_numba_is_a_core_dependency_and_fast_an_empty_alias() -> None:
    names = [re.split(r"[<>=!~;\[ ]", d, maxsplit=1)[0] for d in PROJECT["dependencies"]]
    assert "numba" in names
    extras = PROJECT["optional-dependencies"]
    assert extras["fast"] == [] and "fast" in extras["all"][0]


def test_import_qpik_loads_no_mujoco_nor_scipys_heavy_parts() -> None:
    """MuJoCo (an extra) loads only when a MuJoCo robot or plant is used; scipy's rotations,
    splines, optimisers and sparse matrices only when a function needs them (they are most of
    what ``import qpik`` used to cost)."""
    code = "import json, sys, qpik; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    modules = set(json.loads(out.stdout))
    loaded = {m.split(".")[0] for m in modules}
    assert "qpik" in loaded and "mujoco" not in loaded
    heavy = {"scipy.spatial", "scipy.interpolate", "scipy.optimize", "scipy.sparse"}
    assert not heavy & modules, sorted(heavy & modules)


def test_import_qpik_compiles_and_loads_no_kernel() -> None:
    """``import qpik`` imports none of the modules holding entry kernels (the hot step, the
    daqp binding, the cascade, the general forms, the batch kernels) and no numba dispatcher of
    the modules it imports has a compiled (or cache-loaded) specialisation."""
    code = (
        "import json, sys, qpik\n"
        "mods = sorted(m for m in sys.modules if m.startswith('qpik.'))\n"
        "done = sorted(f'{m}.{k}' for m in mods for k, v in vars(sys.modules[m]).items()\n"
        "              if hasattr(v, 'py_func') and getattr(v, 'overloads', None))\n"
        "print(json.dumps([mods, done]))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    modules, compiled = json.loads(out.stdout)
    entries = {
        f"qpik.compiled.{m}"
        for m in (
            "step_kernels",
            "daqp_direct",
            "daqp_binding",
            "levels_kernels",
            "general_kernels",
        )
    } | {"qpik.compiled.batch_kernels", "qpik.engine.hot", "qpik.hotpath"}
    assert "qpik.compiled.jit" in modules  # the probe saw the kernel modules
    assert not entries & set(modules), sorted(entries & set(modules))
    assert compiled == []
