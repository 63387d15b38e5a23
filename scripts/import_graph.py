"""The import graph of the ``qpik`` package: cycles, layering and the largest modules.

Usage: ``python scripts/import_graph.py [PACKAGE_DIR] [--rooms]`` (default ``qpik``). Imports
are read from the source (``ast``), not executed. ``eager`` edges are module-level imports
(outside functions; ``TYPE_CHECKING`` blocks left out); ``lazy`` edges also count imports inside
functions. A cycle is a strongly connected component of more than one module.

The file/folder view: a **room** is a top-level module or subpackage of the package
(``qpik.bounds``, ``qpik.compiled``; the package's ``__init__`` is the room ``qpik``), an
**arrow** a room → room edge of the eager + lazy graph (one per pair, however many module
edges make it), and an arrow **backs up** when it imports from a room higher in
:data:`LAYERS` than its own. A room is a **knot** when it reaches itself through other rooms
(a strongly connected component of the room graph). ``compiled`` must import only itself.
``--rooms`` lists every arrow (the module edges behind each arrow that backs up are printed
in any case).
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
    "qpik.engine.hot",
    "qpik.engine.levels",
    "qpik.compiled.dh_kernels",
)


#: the layer order, lowest first: a room may import from its own layer and those below
LAYERS: tuple[tuple[str, ...], ...] = (
    ("errors", "_optional", "_resources", "_validation"),  # foundations
    ("compiled",),  # the kernels: numba or plain Python, each formula once
    ("robots", "trajectory", "collision"),  # kinematics, references, geometry
    ("bounds", "tasks", "solvers", "dls"),  # the joint box, task rows, QP solvers, closed form
    ("limits", "qp", "step"),  # row limits, the QP's assembly, a step's result
    ("hierarchy", "config"),  # the cascade of levels; the controller's configuration
    ("engine", "hotpath"),  # the compiled steps' drivers and their choice
    ("controller", "batch", "testing"),  # the controllers; batched closed form; test hooks
    ("motion",),  # online motions on top of a controller
    ("cold_start",),
    ("sim",),  # the simulator, scenarios, metrics
    ("viz",),
    ("commands",),
    ("cli",),
    ("",),  # the package's __init__: the public names
)

#: rooms that may import only themselves (and the standard library, numpy, numba...)
SEALED = ("compiled",)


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


def room(package: str, mod: str) -> str:
    """The room of ``mod``: its top-level module or subpackage (``""`` for the package)."""
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == package else ""


def rooms(package: str, g: dict[str, set[str]]) -> dict[tuple[str, str], list[tuple[str, str]]]:
    """Room → room arrows, each with the module edges behind it."""
    out: dict[tuple[str, str], list[tuple[str, str]]] = {}
    for a, targets in g.items():
        for b in targets:
            ra, rb = room(package, a), room(package, b)
            if ra != rb:
                out.setdefault((ra, rb), []).append((a, b))
    return out


def layer_of(name: str) -> int:
    """Index of ``name``'s layer in :data:`LAYERS` (-1: not placed, reported)."""
    for i, layer in enumerate(LAYERS):
        if name in layer:
            return i
    return -1


def room_report(package: str, g: dict[str, set[str]], show_all: bool) -> None:
    """Print the file/folder view (module doc)."""
    arrows = rooms(package, g)
    names = sorted({r for pair in arrows for r in pair} | {room(package, m) for m in g})
    unplaced = [r or package for r in names if layer_of(r) < 0]
    back = sorted(p for p in arrows if layer_of(p[1]) > layer_of(p[0]) >= 0)
    graph_r = {r: {b for (a, b) in arrows if a == r} for r in names}
    knots = cycles(graph_r)
    sealed = {r: sorted({b for (a, b) in arrows if a == r}) for r in SEALED if r in names}

    def label(r: str) -> str:
        return r or package

    print(f"rooms: {len(names)}, arrows: {len(arrows)}, back up: {len(back)}")
    if unplaced:
        print(f"  rooms not in LAYERS: {', '.join(unplaced)}")
    for a, b in back:
        edges = ", ".join(f"{x} -> {y}" for x, y in sorted(arrows[(a, b)]))
        print(f"  backs up: {label(a)} -> {label(b)}  ({edges})")
    print(f"room knots: {len(knots)}")
    for k in knots:
        print("  " + " <-> ".join(label(r) for r in k))
    for r, targets in sealed.items():
        print(f"{r} imports: {', '.join(label(t) for t in targets) if targets else 'only itself'}")
    if show_all:
        for a, b in sorted(arrows):
            print(f"  {label(a)} -> {label(b)}  ({len(arrows[(a, b)])} module edges)")


def main(argv: list[str] | None = None) -> int:
    """Print the report (module doc)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("package", nargs="?", default="qpik")
    parser.add_argument("--rooms", action="store_true", help="list every room arrow")
    args = parser.parse_args(argv)
    root = Path(args.package).resolve()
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
    room_report(root.name, lazy, args.rooms)
    print("largest modules (lines):")
    for mod, n in sorted(lines.items(), key=lambda kv: -kv[1])[:8]:
        print(f"  {n:5d}  {mod}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
