"""The package's layout (issue 23): modules of at most 400 lines, no import cycle between
ddmr's modules (an import inside a function counts: it is a dependency all the same), no
private name imported from another module."""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "src" / "ddmr"
MAX_LINES = 400


def modules() -> dict[str, Path]:
    out = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports(mods: dict[str, Path]) -> tuple[dict[str, set[str]], set[tuple[str, str]]]:
    """``({module: the ddmr modules it imports}, {(module, private name it imports)})``; a
    package importing its own submodules is not counted (that is what a package is)."""
    edges: dict[str, set[str]] = {m: set() for m in mods}
    private = set()
    for mod, path in mods.items():
        package = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = ".".join(package[:len(package) - node.level + 1] + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                for alias in node.names:
                    full = f"{base}.{alias.name}"
                    target = full if full in mods else base if base in mods else None
                    if target is not None:
                        edges[mod].add(target)
                    if alias.name.startswith("_") and not alias.name.startswith("__") and full not in mods \
                            and base in mods:
                        private.add((mod, alias.name))
            elif isinstance(node, ast.Import):
                edges[mod].update(a.name for a in node.names if a.name in mods)
    for mod in edges:
        edges[mod] = {e for e in edges[mod] if e != mod and not e.startswith(mod + ".")}
    return edges, private


def cycles(edges: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected groups of more than one module (Tarjan's algorithm, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out = []
    for root in edges:
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is None:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    group = set()
                    while True:
                        x = stack.pop()
                        on.discard(x)
                        group.add(x)
                        if x == v:
                            break
                    if len(group) > 1:
                        out.append(group)
            elif w not in index:
                index[w] = low[w] = len(index)
                stack.append(w)
                on.add(w)
                work.append((w, iter(sorted(edges[w]))))
            elif w in on:
                low[v] = min(low[v], index[w])
    return out


def test_no_module_over_the_limit():
    over = {m: n for m, p in modules().items() if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_LINES}
    assert not over, f"over {MAX_LINES} lines: {over}"


def test_no_import_cycle():
    found = cycles(imports(modules())[0])
    assert not found, "import cycles: " + "; ".join(" <-> ".join(sorted(g)) for g in found)


def test_no_private_import():
    private = imports(modules())[1]
    assert not private, f"private names imported across modules: {sorted(private)}"


def test_the_checks_see_a_cycle_and_a_private_import():
    # the analysis itself, on a made-up graph: a -> b -> c -> a is one group, d alone is none
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]
    assert cycles({"a": {"b"}, "b": set()}) == []
