"""The code stays lint-clean: ruff's pyflakes and bugbear rules (pyproject.toml) find nothing."""

import subprocess
import sys
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]


def test_ruff_finds_nothing():
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--output-format", "concise", "."],
                         cwd=ROOT, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr


def test_ruff_would_catch_an_unused_import(tmp_path):
    """The configuration is live: a file with an unused import and a late-binding lambda fails."""
    bad = tmp_path / "bad.py"
    bad.write_text("import os\n\nfns = []\nfor i in range(3):\n    fns.append(lambda: i)\n")
    out = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "--config", str(ROOT / "pyproject.toml"),
                          "--output-format", "concise", str(bad)], capture_output=True, text=True)
    assert out.returncode == 1 and "F401" in out.stdout and "B023" in out.stdout, out.stdout


def _module_imports() -> dict[str, set[str]]:
    """Each ist module's module-level imports of other ist modules (imports inside functions are deferred on purpose)."""
    import ast

    files = {".".join(f.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__"): f
             for f in (ROOT / "ist").rglob("*.py")}
    graph = {}
    for name, f in files.items():
        deps = set()
        for node in ast.parse(f.read_text()).body:
            if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "ist":
                deps.add(node.module)
                deps |= {f"{node.module}.{a.name}" for a in node.names if f"{node.module}.{a.name}" in files}
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name.split(".")[0] == "ist"}
        graph[name] = {d for d in deps if d in files and d != name}
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}

    def visit(m: str, path: list[str]) -> list[str] | None:
        if state.get(m) == 1:
            return path[path.index(m):] + [m]
        if state.get(m) == 2:
            return None
        state[m] = 1
        for d in sorted(graph[m]):
            found = visit(d, path + [m])
            if found:
                return found
        state[m] = 2
        return None

    for m in sorted(graph):
        found = visit(m, [])
        if found:
            return found
    return None


def test_ist_has_no_import_cycle_and_no_module_over_600_lines():
    graph = _module_imports()
    assert "ist.study.tables" in graph["ist.study"] and "ist.study.plan" in graph["ist.study.load"]  # the graph is read
    assert _cycle(graph) is None, _cycle(graph)
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]  # the check finds one
    long = {f.relative_to(ROOT).as_posix(): n for f in (ROOT / "ist").rglob("*.py")
            if (n := len(f.read_text().splitlines())) > 600}
    assert long == {}, long
