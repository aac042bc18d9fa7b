"""One tree shape at every solver boundary (issue 27 item 2).

* The greedy growth (axis and oblique splits, the exact lookahead) returns the
  very trees it returned before its ``_Node`` and oblique dicts were replaced by
  ``Split``/``Leaf``: ``tree_shape_main.json`` holds the trees of main at
  f63cea8 on a few seeded problems (``python tests/test_tree_shape.py
  --record`` wrote it, on that code).
* Every registered solver returns ``Split``/``Leaf`` nodes only, and no solver
  module defines a tree class of its own.
"""

import ast
import json
import pathlib
import sys

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic import solvers
from sktree_symbolic._tree import Leaf, Split
from sktree_symbolic.solvers import _oblique, exact, greedy, milp

RECORD = pathlib.Path(__file__).with_name("tree_shape_main.json")
SOLVERS = pathlib.Path(solvers.__file__).parent


def _data(seed, n, p, kind):
    rng = np.random.RandomState(seed)
    X = rng.uniform(-1, 1, (n, p))
    if kind == "pieces":
        y = np.where(X[:, 0] + 0.5 * X[:, 1 % p] > 0.1, 2 * X[:, -1], -X[:, 0]) + X[:, 0] ** 2
    else:
        y = np.clip(2 * X[:, 0] + X[:, -1] ** 2, -1, 1)
    return X, y + 0.05 * rng.standard_normal(n)


CASES = {
    # name: (seed, n, p, kind, depth, basis, settings)
    "axis_thinned": (0, 300, 3, "pieces", 3, "linear", dict(max_thresholds=8)),
    "axis_all": (1, 120, 2, "smooth", 3, "linear", dict(max_thresholds=None)),
    "axis_poly": (2, 200, 3, "pieces", 2, "poly2", dict(max_thresholds=16)),
    "axis_screened": (3, 1300, 2, "pieces", 2, "linear", dict(max_thresholds=16, screen_splits=2)),
    "axis_two_threads": (4, 400, 3, "pieces", 3, "linear", dict(max_thresholds=8, n_jobs=2)),
    "axis_refined": (5, 60, 2, "pieces", 2, "linear",
                     dict(max_thresholds=6, refine="exact", refine_depth=1)),
    "oblique_2": (6, 120, 2, "pieces", 2, "linear", dict(split_type="oblique", max_thresholds=8)),
    "oblique_3": (7, 150, 3, "pieces", 2, "linear", dict(split_type="oblique", max_thresholds=8)),
}


def _problem(name):
    seed, n, p, kind, depth, basis, settings = CASES[name]
    X, y = _data(seed, n, p, kind)
    if basis == "poly2":
        from sktree_symbolic.basis import PolynomialBasis

        basis = PolynomialBasis(degree=2)
    return tree_problem(X, y, basis=basis, max_depth=depth, split_penalty=1e-3,
                        coef_penalty=1e-4, coef_bound=100.0, **settings)


def _describe(node):
    """A JSON form of a ``Split``/``Leaf`` tree: tests, thresholds and each leaf's samples."""
    if isinstance(node, Leaf):
        return {"samples": np.asarray(node.samples).tolist()}
    return {"feature": int(node.feature), "threshold": float(node.threshold),
            "normal": None if node.normal is None else np.asarray(node.normal).tolist(),
            "left": _describe(node.left), "right": _describe(node.right)}


def _fit(name):
    root, report = greedy.solve(_problem(name))
    return {"tree": _describe(root), "objective": float(report.objective)}


@pytest.mark.parametrize("name", sorted(CASES))
def test_greedy_trees_are_those_of_main(name, monkeypatch):
    recorded = json.loads(RECORD.read_text())[name]
    refined = _fit(name)
    # the oblique growth ends with a refinement of its hyperplanes (added after the record):
    # the growth before it is the recorded one, and the refinement never costs more
    monkeypatch.setattr(_oblique.ObliqueSplits, "refine", lambda self, root: (root, False))
    got = _fit(name)
    assert got["tree"] == recorded["tree"]
    assert got["objective"] == pytest.approx(recorded["objective"], rel=1e-12, abs=1e-15)
    assert refined["objective"] <= recorded["objective"] * (1 + 1e-12)
    if not name.startswith("oblique"):
        assert refined == got


TREE_FIELDS = {"children", "left", "right", "split"}


def _tree_classes(path):
    """Classes of a module whose instances link to children: a field, slot or ``self.`` attribute
    named like :data:`TREE_FIELDS` (``Split``/``Leaf`` in ``_tree.py`` are the only such nodes)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if not isinstance(node, ast.ClassDef):
            continue
        fields = {item.target.id for item in node.body
                  if isinstance(item, ast.AnnAssign) and isinstance(item.target, ast.Name)}
        for item in ast.walk(node):
            if (isinstance(item, ast.Attribute) and isinstance(item.ctx, ast.Store)
                    and isinstance(item.value, ast.Name) and item.value.id == "self"):
                fields.add(item.attr)
            if (isinstance(item, ast.Assign) and any(getattr(t, "id", None) == "__slots__"
                                                     for t in item.targets)):
                fields |= {c.value for c in ast.walk(item.value) if isinstance(c, ast.Constant)}
        if fields & TREE_FIELDS or node.name == "_Node":
            found.append(f"{path.name}:{node.lineno} {node.name}")
    return found


def test_no_solver_module_defines_a_tree_of_its_own():
    modules = sorted(SOLVERS.rglob("*.py"))
    assert len(modules) > 10
    assert [c for path in modules for c in _tree_classes(path)] == []


def _check_shape(node, n_samples):
    """Every node a ``Split`` or a ``Leaf`` with integer samples; a split's samples its children's."""
    assert type(node) in (Split, Leaf), type(node)
    samples = np.asarray(node.samples)
    assert samples.dtype.kind == "i" and samples.size and samples.max() < n_samples
    if isinstance(node, Split):
        both = np.sort(np.concatenate([node.left.samples, node.right.samples]))
        assert np.array_equal(both, np.sort(samples))
        _check_shape(node.left, n_samples)
        _check_shape(node.right, n_samples)


@pytest.mark.parametrize("solve, settings", [
    (exact.solve, {}),
    (greedy.solve, dict(max_thresholds=4)),
    (greedy.solve, dict(max_thresholds=4, refine="exact", refine_depth=1)),
    (greedy.solve, dict(split_type="oblique", max_thresholds=4)),
    (milp.solve, dict(mip_gap=1e-3)),
    # the shape, not the proof: the oblique MILP stops at 10 s (it took 31 s to prove the 1e-3 gap)
    (milp.solve, dict(split_type="oblique", mip_gap=1e-3, time_limit=10.0)),
], ids=["exact", "greedy", "greedy-refined", "greedy-oblique", "milp", "milp-oblique"])
def test_every_solver_returns_split_and_leaf_nodes(solve, settings):
    X, y = _data(8, 24, 2, "pieces")
    problem = tree_problem(X, y, max_depth=2, split_penalty=1e-3, coef_penalty=1e-4,
                           coef_bound=100.0, **{"time_limit": 60.0, **settings})
    root, report = solve(problem)
    assert report.has_solution and isinstance(root, Split)
    _check_shape(root, len(X))


if __name__ == "__main__" and "--record" in sys.argv:
    RECORD.write_text(json.dumps({name: _fit(name) for name in sorted(CASES)}, indent=1) + "\n")
