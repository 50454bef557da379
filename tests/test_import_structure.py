"""The package's import structure: no import cycles between modules, and no project imports hidden inside
functions except in the command-line front ends and for optional file formats (their dependencies are
heavy or absent on some machines)."""

from __future__ import annotations

import ast
from pathlib import Path

import legged_tendon

ROOT = Path(legged_tendon.__file__).parent
# modules allowed to import project modules inside functions, and why
LAZY_OK = {
    "legged_tendon.measurements.io": "file-format modules load their optional dependency (h5py, pyarrow, mcap)",
    "legged_tendon.rl.play": "the USD animation needs usd-core, optional on machines that run play.py --no_usd",
    "legged_tendon.sysid.cli": "command-line front end (fast --help)",
    "legged_tendon.sysid.newton.cli": "command-line front end (fast --help)",
}


def _modules() -> dict[str, Path]:
    out = {}
    for p in ROOT.rglob("*.py"):
        parts = ("legged_tendon",) + p.relative_to(ROOT).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = p
    return out


def _targets(node: ast.AST, mods: dict[str, Path]) -> list[str]:
    """Project modules an import statement loads (a `from pkg import submodule` loads the submodule)."""
    names = []
    if isinstance(node, ast.Import):
        names = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in mods else node.module for a in node.names]
    return [n for n in names if n in mods]


def _type_checking(node: ast.AST) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


def _graph(mods: dict[str, Path]) -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    top, inner = {m: set() for m in mods}, {m: set() for m in mods}

    def visit(m: str, body: list[ast.stmt]) -> None:
        for node in body:
            if _type_checking(node):
                continue
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                top[m].update(_targets(node, mods))
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                for sub in ast.walk(node):
                    if isinstance(sub, (ast.Import, ast.ImportFrom)):
                        (inner if not isinstance(node, ast.ClassDef) else top)[m].update(_targets(sub, mods))
            elif isinstance(node, (ast.If, ast.Try, ast.With)):
                for field in ("body", "orelse", "finalbody", "handlers"):
                    for child in getattr(node, field, []):
                        visit(m, [child] if not isinstance(child, ast.ExceptHandler) else child.body)

    for m, p in mods.items():
        visit(m, ast.parse(p.read_text()).body)
    return top, inner


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}
    stack: list[str] = []

    def dfs(v: str) -> list[str] | None:
        state[v] = 1
        stack.append(v)
        for w in sorted(graph[v]):
            if w == v:
                continue
            if state.get(w) == 1:
                return stack[stack.index(w):] + [w]
            if w not in state and (c := dfs(w)):
                return c
        stack.pop()
        state[v] = 2
        return None

    for v in sorted(graph):
        if v not in state and (c := dfs(v)):
            return c
    return None


def test_no_import_cycles():
    mods = _modules()
    top, _ = _graph(mods)
    # an import of a submodule also runs its package's __init__, which is already importing at that point:
    # Python allows that, so edges into a package's own __init__ from inside the package are not cycles
    cyc = _cycle({m: {t for t in ts if not m.startswith(t + ".")} for m, ts in top.items()})
    assert cyc is None, "import cycle: " + " -> ".join(cyc)


def test_no_project_imports_hidden_in_functions():
    mods = _modules()
    _, inner = _graph(mods)
    hidden = {m: sorted(ts) for m, ts in inner.items() if ts and not m.startswith("legged_tendon.scripts.")
              and m not in LAZY_OK}
    assert not hidden, f"function-level project imports (move them to the top or fix the cycle): {hidden}"


def test_the_checks_can_fail():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
