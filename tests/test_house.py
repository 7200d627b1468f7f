"""The house rules of docs/design.md, checked on the source: no import circles (imports inside functions
included), no file over 700 lines, no function over 100 lines, and `import shoulder` loads nothing heavy.

The layer contract itself is import-linter's (pyproject.toml, `lint-imports` in `make test`)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "shoulder"
MAX_FILE_LINES = 700
MAX_FUNCTION_LINES = 100


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _sources() -> dict[str, Path]:
    return {_module_name(p): p for p in PACKAGE.rglob("*.py")}


def _imports(path: Path, modules: set[str]) -> set[str]:
    """The package's modules that ``path`` imports anywhere in it (module level, functions, TYPE_CHECKING)."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                root = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*root, base] if base else root)
            targets = [f"{base}.{a.name}" for a in node.names] + [base]
        else:
            continue
        for target in targets:
            while target and target not in modules:
                target = target.rpartition(".")[0]
            if target and target != name:
                found.add(target)
    return found


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def _graph() -> dict[str, set[str]]:
    sources = _sources()
    modules = set(sources)
    graph = {name: _imports(path, modules) for name, path in sources.items()}
    # A package's __init__ that re-exports its modules is not a circle with them when they import each other
    # directly; but a module that imports its own package's __init__ is one: keep every edge.
    return graph


def test_the_import_graph_has_no_circle():
    cycles = _cycles(_graph())
    assert not cycles, "import circles (counting imports inside functions): " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_cycle_finder_finds_a_circle():
    """The check above can fail: a made-up graph with a circle through three modules is caught."""
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(graph) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_file_over_700_lines_and_no_function_over_100():
    """The package, the tools (the importer among them) and the benchmarks."""
    long_files, long_functions = [], []
    root = PACKAGE.parent
    files = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    files.update({str(p.relative_to(root)): p for d in ("tools", "benchmarks") for p in (root / d).rglob("*.py")})
    for name, path in files.items():
        text = path.read_text()
        if text.count("\n") > MAX_FILE_LINES:
            long_files.append(f"{name} ({text.count(chr(10))} lines)")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    long_functions.append(f"{name}.{node.name} ({length} lines)")
    assert not long_files, f"files over {MAX_FILE_LINES} lines: {long_files}"
    assert not long_functions, f"functions over {MAX_FUNCTION_LINES} lines: {long_functions}"


def test_the_importer_never_imports_the_package():
    """tools/das4 and tools/import_das4.py read the data set on their own (the calibration tool may use the package)."""
    root = PACKAGE.parent / "tools"
    for path in [root / "import_das4.py", *(root / "das4").rglob("*.py")]:
        for node in ast.walk(ast.parse(path.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""] if isinstance(node, ast.ImportFrom) else []
            assert not any(n == "shoulder" or n.startswith("shoulder.") for n in names), f"{path} imports {names}"


def test_import_shoulder_is_lazy_and_load_model_needs_no_motion_layer():
    """`import shoulder` loads none of its layers; `shoulder.load_model()` loads the model layer without the
    motion, load-sharing, analysis, files or viewer layers."""
    probe = (
        "import sys, shoulder\n"
        "print(sorted(m for m in sys.modules if m.startswith('shoulder.')))\n"
        "shoulder.load_model()\n"
        "print(sorted({m.split('.')[1] for m in sys.modules if m.startswith('shoulder.')}))\n"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True).stdout.splitlines()
    assert out[0] == "[]"
    loaded = set(eval(out[1]))  # the subpackages and modules loaded by load_model
    assert "model" in loaded
    assert not loaded & {"kinematics", "muscles", "loadsharing", "analysis", "io", "studies", "viewer", "cli"}, loaded
