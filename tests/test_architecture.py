"""Facts of the package's structure (issue 27): no import circle, one registered solver per method.

The import graph is read from the source (``ast``), every ``import`` and
``from ... import`` statement counted, at module level and inside functions
alike: an import deferred into a function is still a dependency, and a circle
of them is still a circle (it only fails later, at the first call).
"""

import importlib
import inspect
from pathlib import Path

import numpy as np
import pytest
from _imports import import_cycles, import_graph
from brute_force import tree_problem

from sktree_symbolic import solvers
from sktree_symbolic.solvers import METHODS, SOLVERS, Solver

PACKAGE = Path(solvers.__file__).resolve().parents[1]


def test_no_import_cycle_in_the_package():
    assert import_cycles(import_graph(PACKAGE)) == []


def test_no_import_circle_in_mpc_and_its_records_are_shared():
    # the label records and fingerprints are the floor data, adapters and store stand on
    graph = import_graph(PACKAGE)
    mpc = {m: {d for d in deps if d.startswith("sktree_symbolic.mpc.")}
           for m, deps in graph.items() if m.startswith("sktree_symbolic.mpc.")}
    assert import_cycles(mpc) == []
    for module in ("data", "adapters", "store"):
        assert "sktree_symbolic.mpc.records" in graph[f"sktree_symbolic.mpc.{module}"], module
    assert graph["sktree_symbolic.mpc.records"] == set()  # it imports nothing of the package


def test_the_graph_sees_a_circle_through_a_function_level_import(tmp_path):
    # the checker itself: a circle closed only inside a function is found
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("from ._report import Report\n")
    (pkg / "sub" / "_report.py").write_text("class Report: ...\n")
    (pkg / "sub" / "a.py").write_text("from . import _report\nfrom .b import g\n")
    (pkg / "sub" / "b.py").write_text("import numpy\n\ndef g():\n    from .a import f\n")
    (pkg / "c.py").write_text("from .sub import Report\n")
    graph = import_graph(pkg)
    assert graph["pkg.sub.a"] == {"pkg.sub._report", "pkg.sub.b"}
    assert graph["pkg.c"] == {"pkg.sub"}
    assert import_cycles(graph) == [["pkg.sub.a", "pkg.sub.b"]]


def test_the_solvers_circle_is_cut():
    graph = import_graph(PACKAGE)
    name = "sktree_symbolic.solvers.{}".format
    # the plan composes the solvers; greedy's one growth loop uses the oblique split
    # finder, which (like the exact search) imports no other solver
    assert not graph[name("exact")] & {name("greedy"), name("_oblique")}
    assert not graph[name("_oblique")] & {name("greedy"), name("exact")}
    assert not graph[name("greedy")] & {name("exact")}
    # the leaf modules everybody reads import nothing of the package
    for leaf in ("_report", "_size"):
        assert graph[f"sktree_symbolic.solvers.{leaf}"] == set(), leaf


def test_one_registry_entry_per_method():
    assert sorted(SOLVERS) == ["exact", "greedy", "milp", "oblique_greedy"]
    objects = [SOLVERS[name] for name in SOLVERS]
    assert len({id(s) for s in objects}) == len(objects)
    for name, solver in zip(SOLVERS, objects, strict=True):
        assert solver.name == name
        assert isinstance(solver, Solver)
        for method in ("available", "supports", "solve"):
            assert callable(getattr(solver, method)), (name, method)
        assert "start" in inspect.signature(solver.solve).parameters
        assert solver.available()
        # each solver's module registers exactly one object, the one SOLVERS returns
        module = importlib.import_module(type(solver).__module__)
        registered = [v for v in vars(module).values() if isinstance(v, Solver) and not inspect.isclass(v)]
        # (greedy's one growth loop is registered twice: axis and oblique split finders)
        assert solver in registered and all(r in objects for r in registered), name
    # every method's plan is made of registered solvers only
    X = np.linspace(0, 1, 12).reshape(-1, 1)
    problem = tree_problem(X, np.abs(X[:, 0] - 0.5), max_depth=1)
    for method in METHODS:
        assert set(solvers.plan(problem, method).solvers) <= set(SOLVERS)


def test_unknown_solver_and_method_are_named():
    with pytest.raises(ValueError, match=r"'simplex' is not a solver; the solvers are \['exact', "):
        solvers.get_solver("simplex")
    X = np.linspace(0, 1, 12).reshape(-1, 1)
    problem = tree_problem(X, X[:, 0], max_depth=1)
    with pytest.raises(ValueError, match=r"method='cart' is not a method; choose one of \['auto', "):
        solvers.plan(problem, "cart")
