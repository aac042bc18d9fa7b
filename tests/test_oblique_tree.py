"""Oblique splits downstream of the solvers: a hand-built oblique tree in every export.

The tree is built from ``Split``/``Leaf`` nodes directly (no solver), put into a
fitted estimator, and every view of it (predict, apply, decision_path, text,
sympy, LaTeX, Python, C in double and float, CasADi, the policies, plots,
pickling) is checked against ``predict`` on 10^4 random states and on states
exactly on each hyperplane (where ``a'x == b`` in double arithmetic).
"""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import sympy
from _export_models import needs_cc

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic._tree import (
    TREE_OBLIQUE,
    Leaf,
    Split,
    SymbolicTree,
    leaf_boxes,
    leaf_paths,
    leaf_regions,
    linear_form,
    route,
)
from sktree_symbolic.export import compile_c, compile_python, to_c

# Normals of unit length with weights that are not exactly representable sums:
# rounding of a'x matters on the hyperplane.
N_ROOT = np.array([0.8, 0.6, 0.0])
N_RIGHT = np.array([0.48, -0.64, 0.6])  # three terms: the summation order matters


def _leaf(rng):
    return Leaf(samples=np.arange(1), coef=rng.normal(size=(1, 4)))


def _hand_tree(n_features=3):
    """root: 0.8 x0 + 0.6 x1 >= 0.31; left: x2 >= -0.2 (axis); right: 0.48 x0 - 0.64 x1 + 0.6 x2 >= -0.1."""
    rng = np.random.default_rng(3)
    root = Split(feature=0, threshold=0.31, normal=N_ROOT,
                 left=Split(feature=2, threshold=-0.2, left=_leaf(rng), right=_leaf(rng)),
                 right=Split(feature=0, threshold=-0.1, normal=N_RIGHT, left=_leaf(rng),
                             right=_leaf(rng)))
    return SymbolicTree(root, 1, 4, n_features=n_features)


@pytest.fixture(scope="module")
def model():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (40, 3))
    m = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, X[:, 0])
    m.tree_ = _hand_tree()
    m.tree_.set_node_samples(X, np.full(len(X), 1 / len(X)))
    return m


def _on_hyperplanes(tree, n, seed):
    """States with ``linear_form(a, x) == b`` exactly, for every oblique node."""
    rng = np.random.default_rng(seed)
    out = []
    for node in np.flatnonzero(tree.is_oblique):
        terms = tree.node_terms(node)
        b = tree.threshold[node]
        f_last, a_last = terms[-1]
        for x in rng.uniform(-1, 1, (n, tree.n_features)):
            x[f_last] = (b - linear_form(terms[:-1], x.__getitem__)) / a_last
            for _ in range(8):  # walk x_last by ulps until the form is exactly b
                v = linear_form(terms, x.__getitem__)
                if v == b:
                    out.append(x.copy())
                    break
                x[f_last] = np.nextafter(x[f_last], np.inf if (v < b) == (a_last > 0) else -np.inf)
    return np.array(out)


@pytest.fixture(scope="module")
def states(model):
    rng = np.random.default_rng(1)
    on = _on_hyperplanes(model.tree_, 400, 2)
    tree = model.tree_
    for node in (0, 4):  # both oblique nodes have many exact points
        assert (linear_form(tree.node_terms(node), lambda f: on[:, f]) == tree.threshold[node]).sum() > 100
    return np.vstack([rng.uniform(-1.5, 1.5, (10_000, 3)), on]), on


def test_arrays_mark_oblique_nodes_and_keep_axis_ones():
    tree = _hand_tree()
    assert tree.feature.tolist() == [TREE_OBLIQUE, 2, -2, -2, TREE_OBLIQUE, -2, -2]
    assert tree.is_oblique.tolist() == [True, False, False, False, True, False, False]
    np.testing.assert_array_equal(tree.split_normal[0], N_ROOT)
    np.testing.assert_array_equal(tree.split_normal[1], [0, 0, 1])  # axis: one-hot
    np.testing.assert_array_equal(tree.split_normal[2], 0)  # leaf
    assert tree.node_terms(4) == ((0, 0.48), (1, -0.64), (2, 0.6))
    with pytest.raises(ValueError, match="normal must be finite and not all zero"):
        Split(feature=0, threshold=0.0, left=None, right=None, normal=[0.0, 0.0])
    with pytest.raises(ValueError, match="node 0's normal has 3 weights, the tree 2 features"):
        SymbolicTree(Split(0, 0.1, _leaf(np.random.default_rng(0)), _leaf(np.random.default_rng(0)),
                           normal=N_ROOT), 1, 4, n_features=2)


def test_apply_follows_the_rule_on_and_off_the_hyperplanes(states):
    X, on = states
    tree = _hand_tree()
    leaf = tree.apply(X)
    # the rule by hand, one state at a time
    for x, got in zip(X[::37].tolist() + on.tolist(), np.concatenate([leaf[::37], tree.apply(on)]),
                      strict=True):
        if 0.8 * x[0] + 0.6 * x[1] >= 0.31:
            want = 6 if 0.48 * x[0] + -0.64 * x[1] + 0.6 * x[2] >= -0.1 else 5
        else:
            want = 3 if x[2] >= -0.2 else 2
        assert got == want
    # states on a hyperplane go right (a'x >= b)
    leaf_on = tree.apply(on)
    on_root = linear_form(tree.node_terms(0), lambda f: on[:, f]) == 0.31
    on_right = (linear_form(tree.node_terms(4), lambda f: on[:, f]) == -0.1) & ~on_root
    assert set(leaf_on[on_root].tolist()) <= {5, 6} and on_root.sum() > 100
    assert set(leaf_on[on_right].tolist()) <= {2, 3, 6} and (leaf_on[on_right] == 6).sum() > 20
    path = tree.decision_path_nodes(X)
    np.testing.assert_array_equal(path[np.arange(len(X)), leaf], True)
    assert (path.sum(axis=1) == 3).all()
    lists = tree.routing_lists()
    assert all(route(lists, x) == lf for x, lf in zip(X[:500].tolist(), leaf[:500], strict=True))
    paths = dict(leaf_paths(tree))
    for x, lf in zip(np.vstack([X[:300], on]), tree.apply(np.vstack([X[:300], on])), strict=True):
        assert all(c.holds(x) for c in paths[lf])


def test_text_sympy_latex(model):
    text = model.export_text(precision=3)
    assert text.splitlines()[0] == "|--- 0.8*x0 + 0.6*x1 <  0.31"
    assert "|   |--- 0.48*x0 - 0.64*x1 + 0.6*x2 >= -0.1" in text
    assert "|   |--- x2 <  -0.2" in text
    law = model.to_sympy(precision=3)
    assert [str(c) for _, c in law.args] == [
        "(x2 < -0.2) & (0.8*x0 + 0.6*x1 < 0.31)", "(x2 >= -0.2) & (0.8*x0 + 0.6*x1 < 0.31)",
        "(0.8*x0 + 0.6*x1 >= 0.31) & (0.48*x0 - 0.64*x1 + 0.6*x2 < -0.1)",
        "(0.8*x0 + 0.6*x1 >= 0.31) & (0.48*x0 - 0.64*x1 + 0.6*x2 >= -0.1)"]
    latex = model.to_latex(precision=3)
    assert "0.8 x_{0} + 0.6 x_{1} < 0.31" in latex and "x_{2} \\geq -0.2" in latex


def test_sympy_matches_predict(model, states):
    X, on = states
    syms = sympy.symbols("x0 x1 x2", real=True)
    f = sympy.lambdify([syms], model.to_sympy(), modules="numpy")
    got = np.array([f(x) for x in X[:2000]])
    np.testing.assert_allclose(got, model.predict(X[:2000]), rtol=1e-12, atol=1e-12)
    # on the two-term hyperplane (a sum of two terms rounds the same in any order)
    root_on = on[np.abs(0.8 * on[:, 0] + 0.6 * on[:, 1] - 0.31) == 0]
    assert len(root_on) > 50
    np.testing.assert_allclose(np.array([f(x) for x in root_on]), model.predict(root_on),
                               rtol=1e-12, atol=1e-12)


def test_python_matches_predict_exactly(model, states):
    X, _ = states
    law = compile_python(model.to_python())
    assert "if 0.8*x0 + 0.6*x1 >= 0.31:" in law.__source__
    assert "0.48*x0 - 0.64*x1 + 0.6*x2 >= -0.1" in law.__source__
    np.testing.assert_array_equal(np.array([law(x) for x in X.tolist()]), model.predict(X))


def test_policies_match_predict(model, states):
    X, _ = states
    expected = model.predict(X)
    for backend in ("python", "numpy"):
        policy = model.as_policy(backend)
        got = np.array([policy(x) for x in X[:3000]])
        np.testing.assert_allclose(got, expected[:3000], rtol=1e-13, atol=1e-13)
        policy = pickle.loads(pickle.dumps(policy))
        np.testing.assert_allclose(np.array([policy(x) for x in X[-300:]]), expected[-300:],
                                   rtol=1e-13, atol=1e-13)


@needs_cc
def test_c_double_and_float_route_as_predict(model, states):
    X, on = states
    law = compile_c(to_c(model))
    np.testing.assert_allclose(law.predict(X), model.predict(X), rtol=1e-13, atol=1e-13)
    # float: the oblique forms are computed in double, so a float state takes the
    # branch predict gives it, also on the hyperplane of the float state
    code = to_c(model, dtype="float")
    assert "0.8*(double)x0 + 0.6*(double)x1 >= 0.31" in code.source
    flaw = compile_c(code)
    X32 = X.astype(np.float32).astype(np.float64)
    on32 = _on_hyperplanes(model.tree_, 100, 5).astype(np.float32).astype(np.float64)
    both = np.vstack([X32, on32])
    np.testing.assert_allclose(flaw.predict(both), model.predict(both), rtol=2e-5, atol=2e-5)


def test_casadi_matches_predict(model, states):
    ca = pytest.importorskip("casadi")
    X, _ = states
    f = model.to_casadi()
    got = np.asarray(f(ca.DM(X.T))).reshape(-1)
    np.testing.assert_allclose(got, model.predict(X), rtol=1e-13, atol=1e-13)


def test_pickled_model_predicts_the_same(model, states):
    X, _ = states
    again = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(again.predict(X), model.predict(X))
    np.testing.assert_array_equal(again.tree_.split_normal, model.tree_.split_normal)


def test_regions_are_the_polygons_apply_gives():
    rng = np.random.default_rng(0)
    # a 2-feature oblique tree: root oblique, right child oblique, left child axis
    root = Split(feature=0, threshold=0.31, normal=[0.8, 0.6],
                 left=Split(feature=1, threshold=-0.2, left=_leaf(rng), right=_leaf(rng)),
                 right=Split(feature=0, threshold=0.1, normal=[0.6, -0.8], left=_leaf(rng),
                             right=_leaf(rng)))
    tree = SymbolicTree(root, 1, 4, n_features=2)
    limits = {0: (-1.0, 1.0), 1: (-1.0, 1.0)}
    regions = leaf_regions(tree, limits)
    assert [leaf for leaf, _ in regions] == [2, 3, 5, 6]
    area = sum(0.5 * abs(p[:, 0] @ np.roll(p[:, 1], -1) - p[:, 1] @ np.roll(p[:, 0], -1))
               for _, p in regions)
    assert area == pytest.approx(4.0)
    from matplotlib.path import Path

    pts = rng.uniform(-1, 1, (2000, 2))
    leaf = tree.apply(pts)
    for lf, poly in regions:
        inside = Path(poly).contains_points(pts[leaf == lf], radius=1e-9)
        assert inside.mean() > 0.99  # all but points within rounding of an edge
    with pytest.raises(ValueError, match="split 0 is oblique .* not boxes; use leaf_regions"):
        leaf_boxes(tree, limits)
    # 1-D: the other feature at the reference
    one = leaf_regions(tree, {0: (-1.0, 1.0)}, reference=[0.0, 0.5])
    assert [leaf for leaf, _ in one] == [3, 5, 6]
    np.testing.assert_allclose(one[0][1], [-1.0, (0.31 - 0.3) / 0.8])


def test_plot_partition_draws_polygons(model):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.patches import Polygon

    from sktree_symbolic.plotting import plot_partition, plot_tree

    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (50, 3))
    ax = plot_partition(model, X, features=[0, 1], reference=[0.0, 0.0, 0.5])
    polys = [p for p in ax.patches if isinstance(p, Polygon) and (p.get_gid() or "").startswith("leaf")]
    # x2 = 0.5 at the reference: the axis split x2 >= -0.2 keeps leaf 3 only on its side
    assert sorted(p.get_gid() for p in polys) == ["leaf-3", "leaf-5", "leaf-6"]
    ax = plot_tree(model)
    labels = [t.get_text() for t in ax.texts if t.get_gid() == "split-0"]
    assert labels == ["$0.8 x_{0} + 0.6 x_{1} < 0.31$"]


def test_one_feature_partition(model):
    pytest.importorskip("matplotlib")
    import matplotlib

    matplotlib.use("Agg")
    from sktree_symbolic.plotting import plot_partition

    X = np.random.default_rng(0).uniform(-1, 1, (50, 3))
    ax = plot_partition(model, X, features=[0], reference=[0.0, 0.2, 0.5])
    # x1 = 0.2, x2 = 0.5: root 0.8 x0 + 0.12 >= 0.31 at x0 >= 0.2375; then node 4 at
    # 0.48 x0 - 0.128 + 0.3 >= -0.1, true on [0.2375, 1]: leaves 3 and 6
    assert sorted(t.get_text() for t in ax.texts) == ["leaf 3", "leaf 6"]


def test_output_range_over_polytopes_contains_a_dense_sampling(model):
    """Leaves cut by hyperplanes are polytopes: the certified range of each leaf
    contains every sampled value of that leaf, and the extremes are attained."""
    box = np.array([(-1.0, 1.0)] * 3)
    ranges = {r.leaf: r for r in model.output_range(box, tol=1e-7)}
    P = np.random.default_rng(3).uniform(-1, 1, (200_000, 3))
    leaf_of = model.apply(P)
    pred = model.predict(P).reshape(len(P), -1)
    assert set(np.unique(leaf_of)) <= set(ranges)
    for leaf, r in ranges.items():
        for o, out in enumerate(r.outputs):
            values = pred[leaf_of == leaf, o]
            if values.size:
                assert out.lower <= values.min() + 1e-12 and out.upper >= values.max() - 1e-12
                assert out.min_value <= values.min() + 1e-7
                assert out.max_value >= values.max() - 1e-7
                # ... and are the leaf's own: within the sampling's resolution of it
                assert out.min_value >= values.min() - 0.1
                assert out.max_value <= values.max() + 0.1
            for state in (out.argmin, out.argmax):  # inside the leaf's (closed) polytope
                assert np.all(state >= box[:, 0]) and np.all(state <= box[:, 1])


def test_trees_pickled_before_split_normals_still_route():
    """A SymbolicTree pickled by a version without split_normal: every split is axis."""
    rng = np.random.default_rng(0)
    tree = SymbolicTree(Split(1, 0.25, _leaf(rng), _leaf(rng)), 1, 4, n_features=3)
    old = tree.__dict__.copy()
    for name in ("split_normal", "is_oblique", "n_features"):
        del old[name]
    again = SymbolicTree.__new__(SymbolicTree)
    again.__setstate__(old)
    X = rng.uniform(-1, 1, (200, 3))
    np.testing.assert_array_equal(again.apply(X), tree.apply(X))
    assert not again.is_oblique.any() and again.split_normal[0].tolist() == [0.0, 1.0]
