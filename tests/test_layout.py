"""The package layout: the controller does not load the simulator, extras or the baselines."""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: top-level modules the controller must not load: the simulator, the optional extras
#: (plots, experiments) and the packages outside the library
FORBIDDEN = ("qpik.sim", "matplotlib", "joblib", "tqdm", "baselines", "experiments")


def _loaded_after(statement: str) -> list[str]:
    code = f"import json, sys; {statement}; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


@pytest.mark.parametrize(
    "statement",
    ["import qpik", "from qpik.controller import QPController", "from qpik import QPController"],
)
def test_the_controller_path_loads_no_simulator_and_no_extra(statement: str) -> None:
    loaded = _loaded_after(statement)
    bad = [m for m in loaded if m.split(".")[0] in FORBIDDEN or m.startswith("qpik.sim")]
    assert bad == []


def test_simulator_names_of_qpik_load_on_first_use() -> None:
    loaded = _loaded_after("import qpik; qpik.check_limits")
    assert "qpik.sim.metrics" in loaded


def _imported_top_levels(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


def test_only_the_cli_layer_imports_baselines_or_experiments() -> None:
    offenders = [
        str(p.relative_to(ROOT))
        for p in sorted((ROOT / "qpik").rglob("*.py"))
        if "commands" not in p.relative_to(ROOT / "qpik").parts
        and _imported_top_levels(p) & {"baselines", "experiments"}
    ]
    assert offenders == []


def _run_without(module: str, statement: str) -> subprocess.CompletedProcess[str]:
    """Run ``statement`` in a fresh interpreter where ``import module`` fails."""
    code = f"import sys; sys.modules[{module!r}] = None\n{statement}"
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)


def test_experiments_without_matplotlib_name_the_plots_extra() -> None:
    out = _run_without("matplotlib", "import experiments.common")
    assert out.returncode != 0
    assert "MissingDependencyError" in out.stderr and "qpik[plots]" in out.stderr


def test_run_progress_without_tqdm_is_a_no_op() -> None:
    statement = (
        "from qpik.commands.progress import NoProgress, progress_bar\n"
        "bar = progress_bar(desc='x', disable=False)\n"
        "assert isinstance(bar, NoProgress)\n"
        "with bar as b:\n    b.update(1)\n"
    )
    out = _run_without("tqdm", statement)
    assert out.returncode == 0, out.stderr


def _qpik_imports(path: Path) -> set[str]:
    """Every ``qpik`` module ``path`` imports (relative imports resolved; lazy ones too)."""
    module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
    package = module.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.split(".")[0] == "qpik")
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = ".".join(package[: len(package) - node.level + 1])
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module or ""
            if target.split(".")[0] == "qpik":
                found.update([target] + [f"{target}.{a.name}" for a in node.names])
    return found


def test_the_kernels_import_nothing_above_them() -> None:
    """``qpik/compiled/`` imports only itself (and the errors); its drivers live in
    ``qpik/engine/``."""
    allowed = ("qpik.compiled", "qpik.errors", "qpik._optional")
    offenders = {
        str(p.relative_to(ROOT)): sorted(
            m for m in _qpik_imports(p) if not m.startswith(allowed) and m != "qpik"
        )
        for p in sorted((ROOT / "qpik" / "compiled").glob("*.py"))
    }
    assert {p: m for p, m in offenders.items() if m} == {}
    # the check can fail: a driver imports from above
    assert any(
        not m.startswith(allowed) for m in _qpik_imports(ROOT / "qpik" / "engine" / "hot.py")
    )
