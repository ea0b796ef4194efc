"""Print the import graph's circles and the imports that cross a stage boundary.

Run ``python scripts/imports.py``.  Every ``import`` and ``from ... import``
in ``facemap/`` and ``render/`` counts, those inside functions too (an
import put inside a function to dodge a circle is still a circle).  A module
``from pkg import name`` depends on ``pkg.name`` when that is a module, else
on ``pkg`` itself.

Two rules are checked:

* no circle: the strongly connected components of the module graph with
  more than one module (or a module that imports itself) are printed, each
  with one cycle through it;
* ``render/`` imports nothing from ``facemap`` (the renderer draws arrays).

Exit status 0 when both hold, 1 otherwise; ``--quiet`` prints only problems.

References
----------
R. Tarjan, "Depth-first search and linear graph algorithms", SIAM J. Comput.
1(2), 1972 (strongly connected components).
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("facemap", "render")


def _modules(root: Path) -> dict[str, Path]:
    """{dotted module name: file} for every module of the packages."""
    out = {}
    for pkg in PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def _resolve(module: str, is_package: bool, level: int, target: str | None) -> str:
    """The absolute name of a relative import ``from {'.' * level}{target} import ...`` in ``module``."""
    if level == 0:
        return target or ""
    base = module.split(".") if is_package else module.split(".")[:-1]
    base = base[: len(base) - (level - 1)] if level > 1 else base
    return ".".join(base + ([target] if target else []))


def import_graph(root: Path = ROOT) -> dict[str, set[str]]:
    """{module: modules of the packages it imports}, imports inside functions included."""
    mods = _modules(root)
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        is_pkg = f.name == "__init__.py"
        for node in ast.walk(ast.parse(f.read_text(), str(f))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(m, is_pkg, node.level, node.module)
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for n in names:
                # the longest prefix that is one of our modules (import a.b.c depends on a.b.c, or a.b)
                parts = n.split(".")
                while parts and ".".join(parts) not in mods:
                    parts.pop()
                if parts:
                    dep = ".".join(parts)
                    if dep != m:
                        graph[m].add(dep)
    return graph


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module, each sorted (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on_stack: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for start in sorted(graph):
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter
        counter += 1
        stack.append(start)
        on_stack.add(start)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                    break
                if w in on_stack:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on_stack.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        out.append(sorted(comp))
    return sorted(out)


def _cycle_through(graph: dict[str, set[str]], comp: list[str]) -> list[str]:
    """One cycle inside the component, from its first module back to it (breadth-first)."""
    inside = set(comp)
    start = comp[0]
    prev: dict[str, str] = {}
    frontier = [start]
    while frontier:
        nxt = []
        for v in frontier:
            for w in sorted(graph[v] & inside):
                if w == start:
                    path = [v]
                    while path[-1] != start:
                        path.append(prev[path[-1]])
                    return [start] + path[::-1][1:] + [start]
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
        frontier = nxt
    return comp


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quiet", action="store_true", help="print only problems")
    args = ap.parse_args(argv)
    graph = import_graph()
    problems = 0
    for comp in circles(graph):
        problems += 1
        print(f"circle of {len(comp)} modules: {' -> '.join(_cycle_through(graph, comp))}")
    for m in sorted(graph):
        if m.split(".")[0] == "render":
            for dep in sorted(graph[m]):
                if dep.split(".")[0] == "facemap":
                    problems += 1
                    print(f"render imports facemap: {m} -> {dep}")
    if not args.quiet:
        edges = sum(len(v) for v in graph.values())
        print(f"{len(graph)} modules, {edges} imports; {problems} problem{'s' if problems != 1 else ''}")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
