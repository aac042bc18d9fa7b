"""The import graph of sktree_symbolic.mpc has no circle (issue 27 item 4).

Every import counts, those inside functions too: a lazy import hides a circle from Python's loader,
not from the reader who has to understand one module before the other.
"""

import ast
from pathlib import Path

import pytest

MPC = Path(__file__).resolve().parents[2] / "sktree_symbolic" / "mpc"


def mpc_import_graph(folder=MPC):
    """``{module: {modules of the same package it imports}}`` from the sources, by ``ast``."""
    names = {p.stem for p in folder.glob("*.py")}
    graph = {}
    for path in folder.glob("*.py"):
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level == 1:  # from .x import y / from . import x
                    targets = [node.module] if node.module else [a.name for a in node.names]
                elif node.level == 0 and (node.module or "").startswith("sktree_symbolic.mpc."):
                    targets = [node.module.split(".")[2]]
                else:
                    continue
                deps.update(t.split(".")[0] for t in targets if t and t.split(".")[0] in names)
            elif isinstance(node, ast.Import):
                deps.update(a.name.split(".")[2] for a in node.names
                            if a.name.startswith("sktree_symbolic.mpc.") and a.name.split(".")[2] in names)
        deps.discard(path.stem)
        graph[path.stem] = deps
    return graph


def find_cycle(graph):
    """One import circle as a list ``[a, b, ..., a]``, or None."""
    state = {}

    def visit(node, stack):
        state[node] = "open"
        stack.append(node)
        for dep in sorted(graph.get(node, ())):
            if state.get(dep) == "open":
                return stack[stack.index(dep):] + [dep]
            if dep not in state:
                found = visit(dep, stack)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node, [])
            if found:
                return found
    return None


def test_find_cycle_finds_a_circle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_no_import_circle_in_mpc():
    graph = mpc_import_graph()
    assert {"data", "adapters", "store", "records"} <= set(graph)
    assert find_cycle(graph) is None, f"import circle in sktree_symbolic/mpc: {find_cycle(graph)}"


@pytest.mark.parametrize("module", ["data", "adapters", "store"])
def test_records_shared_by_data_adapters_store(module):
    graph = mpc_import_graph()
    assert "records" in graph[module]
    assert graph["records"] == set()  # the shared floor imports nothing of the package


def test_check_states_is_the_controllers():
    from sktree_symbolic.mpc import double_integrator

    mpc = double_integrator().controller
    with pytest.raises(ValueError, match=r"outside the state bounds \[\[-5.0, 5.0\], \[-5.0, 5.0\]\]"):
        mpc.check_states([[6.0, 0.0]])
