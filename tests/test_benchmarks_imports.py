"""The benchmark scripts' imports: no circle among them, and none of ``tests/``.

Read from the source (``ast``), so no script runs: a script imports another by
its file name (``from _common import ...``, also inside a function or a
``try``); an import of ``tests`` or of a module of ``tests/`` (``_clock``,
``brute_force``, ...), or a ``sys.path`` entry naming the tests folder, is a
benchmark depending on the tests.
"""

import ast
from pathlib import Path

import pytest
from _imports import import_cycles

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / "benchmarks"
TEST_MODULES = {p.stem for p in (ROOT / "tests").rglob("*.py")} | {"tests"}


def imported_names(source):
    """Top-level module names ``source`` imports (``benchmarks.x`` counts as ``x``)."""
    names = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            modules = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            modules = [node.module]
        else:
            continue
        for module in modules:
            parts = module.split(".")
            names.add(parts[1] if parts[0] == "benchmarks" and len(parts) > 1 else parts[0])
    return names


def path_entries_into_tests(source):
    """The ``sys.path.insert``/``append`` calls of ``source`` whose argument names ``tests``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr in {"insert", "append"}
                and ast.unparse(node.func.value) == "sys.path"
                and '"tests"' in ast.unparse(node).replace("'", '"')):
            found.append(ast.unparse(node))
    return found


def import_graph(folder):
    """``{script: set of scripts of folder it imports}``."""
    sources = {p.stem: p.read_text() for p in sorted(folder.glob("*.py"))}
    return {name: imported_names(src) & (set(sources) - {name}) for name, src in sources.items()}


def test_the_cycle_finder_finds_a_circle_and_only_a_circle():
    assert import_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert import_cycles({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []
    assert imported_names("def f():\n    try:\n        from benchmarks.peers import snap\n"
                          "    except ImportError:\n        import peers\n") == {"peers"}


def test_no_import_circle_among_the_benchmarks():
    graph = import_graph(BENCHMARKS)
    assert "_common" in graph and graph["_common"] == set()  # the shared module imports no script
    cycles = import_cycles(graph)
    assert cycles == [], f"benchmarks import each other in a circle: {cycles}"


@pytest.mark.parametrize("script", sorted(p.name for p in BENCHMARKS.glob("*.py")))
def test_no_benchmark_imports_the_tests(script):
    source = (BENCHMARKS / script).read_text()
    assert not imported_names(source) & TEST_MODULES, f"{script} imports from tests/"
    assert not path_entries_into_tests(source), f"{script} puts tests/ on sys.path"
