"""The import graph of the ``qpik`` package: cycles, layering and the largest modules.

Usage: ``python scripts/import_graph.py [PACKAGE_DIR]`` (default ``qpik``). Imports are read from
the source (``ast``), not executed. ``eager`` edges are module-level imports (outside functions;
``TYPE_CHECKING`` blocks left out); ``lazy`` edges also count imports inside functions. A cycle is
a strongly connected component of more than one module.
"""

from __future__ import annotations

import argparse
import ast
from pathlib import Path

#: modules the controller path consists of; none may reach ``qpik.sim`` eagerly or lazily
CONTROLLER = (
    "qpik.controller",
    "qpik.qp",
    "qpik.bounds",
    "qpik.solvers",
    "qpik.dls",
    "qpik.hotpath",
    "qpik._kernels",
)


def module_name(root: Path, path: Path) -> str:
    """Dotted module name of ``path`` under the package directory ``root``."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _resolve(mod: str, is_pkg: bool, node: ast.ImportFrom) -> list[str]:
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    if node.level:
        base = base[: len(base) - (node.level - 1)]
        target = ".".join(base + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    subs = [f"{target}.{a.name}" for a in node.names]
    # ``from . import x`` imports the submodule x (the package itself is already importing)
    return subs if node.module is None else [target, *subs]


def _is_type_checking(node: ast.If) -> bool:
    return "TYPE_CHECKING" in ast.unparse(node.test)


def imports(root: Path, path: Path) -> tuple[set[str], set[str]]:
    """``(eager, lazy)`` imported names of one file (lazy includes eager)."""
    mod = module_name(root, path)
    is_pkg = path.name == "__init__.py"
    eager: set[str] = set()
    lazy: set[str] = set()

    def visit(node: ast.AST, in_func: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and _is_type_checking(child):
                continue
            func = in_func or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef))
            names: list[str] = []
            if isinstance(child, ast.Import):
                names = [a.name for a in child.names]
            elif isinstance(child, ast.ImportFrom):
                names = _resolve(mod, is_pkg, child)
            (lazy if func else eager).update(names)
            visit(child, func)

    visit(ast.parse(path.read_text()), False)
    return eager, lazy | eager


def graph(root: Path) -> tuple[dict[str, set[str]], dict[str, set[str]], dict[str, int]]:
    """Eager and lazy edges between the package's own modules, and line counts."""
    files = {module_name(root, p): p for p in sorted(root.rglob("*.py"))}
    eager_g: dict[str, set[str]] = {}
    lazy_g: dict[str, set[str]] = {}
    lines = {}
    for mod, path in files.items():
        eager, lazy = imports(root, path)
        eager_g[mod] = {m for m in eager if m in files and m != mod}
        lazy_g[mod] = {m for m in lazy if m in files and m != mod}
        # importing a.b.c runs the __init__ of a.b first, unless a.b is a package this module
        # is itself in (then that __init__ is already running)
        own = {".".join(mod.split(".")[:i]) for i in range(1, mod.count(".") + 2)}
        for g in (eager_g, lazy_g):
            for m in list(g[mod]):
                parts = m.split(".")
                parents = {".".join(parts[:i]) for i in range(1, len(parts))}
                g[mod].update(p for p in parents if p in files and p not in own)
            g[mod] -= own
        lines[mod] = len(path.read_text().splitlines())
    return eager_g, lazy_g, lines


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(g[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            strong(v)
    return out


def reach(g: dict[str, set[str]], start: str) -> set[str]:
    """Every module reachable from ``start``."""
    seen, todo = set(), [start]
    while todo:
        for w in g.get(todo.pop(), ()):
            if w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def main(argv: list[str] | None = None) -> int:
    """Print the report (module doc)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("package", nargs="?", default="qpik")
    root = Path(parser.parse_args(argv).package).resolve()
    eager, lazy, lines = graph(root)
    print(f"{len(lines)} modules, {sum(lines.values())} lines")
    for kind, g in (("eager", eager), ("eager + lazy", lazy)):
        found = cycles(g)
        print(f"cycles ({kind} imports): {len(found)}")
        for c in found:
            print("  " + " <-> ".join(c))
    sims = {m for m in lines if m.startswith(("qpik.sim", "qpik.simulate", "qpik.plant"))}
    for mod in CONTROLLER:
        if mod in lazy:
            bad = sorted(reach(lazy, mod) & sims)
            print(f"{mod} reaches the simulator: {bad if bad else 'no'}")
    print("largest modules (lines):")
    for mod, n in sorted(lines.items(), key=lambda kv: -kv[1])[:8]:
        print(f"  {n:5d}  {mod}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
