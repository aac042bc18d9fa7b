"""The search's LP-free leaf bounds (``_search.DualBounds``) never exceed the leaf cost."""

import numpy as np
import pytest
from brute_force import best_tree_cost, tree_problem
from hypothesis import HealthCheck, given, settings
from test_exact import problems

from sktree_symbolic._leaf import LeafProblem
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import exact
from sktree_symbolic.solvers._search import DualBounds


def _leaf_problem(rng, n=40, K=4, n_out=1, coef_bound=5.0, prediction_bounds=None):
    X = rng.uniform(size=(n, K - 1))
    Phi = np.column_stack([np.ones(n), X])
    Y = np.column_stack([np.sin(3 * X[:, 0] + o) + 0.1 * rng.normal(size=n) for o in range(n_out)])
    w = rng.uniform(0.5, 2.0, size=n)
    w /= w.sum()
    penalty = rng.uniform(1e-4, 2e-2, size=K)
    return LeafProblem(Phi, Y, w, np.full(n_out, 1.0 / n_out) * rng.uniform(0.5, 1.5, n_out),
                       (-coef_bound, coef_bound), penalty, prediction_bounds)


def _point(bounds, leaf, mask):
    _, coef = leaf.solve(mask)
    return bounds.point(mask, coef, leaf.last_dual())


def _costs(leaf, base, seq, add):
    """The leaf cost after each prefix of the changes, each solved by HiGHS."""
    mask = base.copy()
    costs = [leaf.solve(mask)[0]]
    for i in seq:
        mask[i] = add
        costs.append(leaf.solve(mask)[0])
    return np.array(costs)


@pytest.mark.parametrize("n_out, coef_bound, prediction_bounds", [
    (1, 5.0, None), (1, np.inf, None), (2, 3.0, None), (1, 5.0, (-0.6, 0.6)),
])
def test_every_bound_is_below_the_leaf_cost(n_out, coef_bound, prediction_bounds):
    rng = np.random.default_rng(0)
    leaf = _leaf_problem(rng, n_out=n_out, coef_bound=coef_bound,
                         prediction_bounds=prediction_bounds)
    bounds = DualBounds(leaf)
    n = leaf.Phi.shape[0]
    informative = 0
    for trial in range(12):
        base = rng.uniform(size=n) < 0.5
        add = bool(trial % 2)
        pool = np.flatnonzero(~base if add else base)
        seq = rng.permutation(pool)[: min(8, pool.size)]
        point = _point(bounds, leaf, base)
        lb = bounds.along(point, seq, add)
        costs = _costs(leaf, base, seq, add)
        assert lb.shape == costs.shape
        # The bound never cuts the optimum (HiGHS's own tolerance aside).
        assert np.all(lb <= costs + 1e-9), (trial, lb - costs)
        # At no change it is the solved set's cost (the dual is optimal), unless
        # the prediction bounds are active: the bound leaves out their rows.
        if prediction_bounds is None:
            assert lb[0] == pytest.approx(costs[0], rel=1e-6, abs=1e-9)
        # Adding samples: it improves on the monotone bound l(S') at least once.
        if add and prediction_bounds is None:
            informative += int(np.any(lb[1:] > costs[0] + 1e-9))
    assert informative >= 1 or prediction_bounds is not None


def test_removing_basic_samples_keeps_the_bound_valid():
    # Remove exactly the basic samples of the solved set (the repair loses them).
    rng = np.random.default_rng(1)
    leaf = _leaf_problem(rng, n=30)
    bounds = DualBounds(leaf)
    base = np.ones(30, dtype=bool)
    point = _point(bounds, leaf, base)
    basic = point[0][1]
    assert basic.size > 0
    seq = np.concatenate([basic, rng.permutation(np.setdiff1d(np.arange(30), basic))[:4]])
    lb = bounds.along(point, seq, add=False)
    costs = _costs(leaf, base, seq, add=False)
    assert np.all(lb <= costs + 1e-9), lb - costs


def test_the_bound_decides_without_an_lp():
    # Adding far-off samples to a small leaf: the bound alone exceeds the
    # small leaf's cost by most of what the LP finds.
    rng = np.random.default_rng(2)
    leaf = _leaf_problem(rng, n=40)
    bounds = DualBounds(leaf)
    order = np.argsort(leaf.Phi[:, 1])
    base = np.zeros(40, dtype=bool)
    base[order[:15]] = True
    point = _point(bounds, leaf, base)
    seq = order[15:20]
    lb = bounds.along(point, seq, add=True)
    costs = _costs(leaf, base, seq, add=True)
    gain_bound, gain_lp = lb[-1] - costs[0], costs[-1] - costs[0]
    assert gain_lp > 0
    assert gain_bound > 0.3 * gain_lp


def _tree_signature(node):
    from sktree_symbolic._tree import Split

    if isinstance(node, Split):
        return (node.feature, node.threshold, _tree_signature(node.left), _tree_signature(node.right))
    return tuple(np.sort(node.samples))


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(max_samples=12, max_features=2, max_depth=2))
def test_search_with_dual_bounds_finds_the_brute_force_optimum(problem):
    X, y = problem["X"], problem["y"]
    w = problem["sample_weight"]
    w = np.ones(len(y)) if w is None else w
    coef_bound = problem["coef_bound"]
    coef_bounds = coef_bound if isinstance(coef_bound, tuple) else (-coef_bound, coef_bound)
    kw = dict(max_depth=problem["max_depth"], split_penalty=problem["split_penalty"],
              coef_penalty=problem["coef_penalty"], coef_bound=coef_bound,
              prediction_bounds=problem["prediction_bounds"], sample_weight=w)
    tp = tree_problem(X, y, **kw)
    root_on, on = exact.solve(tp, dual_bounds=True)
    root_off, off = exact.solve(tree_problem(X, y, **kw))
    # The same tree as without the bounds (ties included), and the brute-force optimum.
    assert _tree_signature(root_on) == _tree_signature(root_off)
    assert on.objective == pytest.approx(off.objective, rel=1e-9, abs=1e-12)
    Phi = np.asarray(make_basis("linear").fit(X).transform(X))
    ref = best_tree_cost(X, Phi, y, w, problem["max_depth"], problem["split_penalty"],
                         problem["coef_penalty"], coef_bounds, problem["prediction_bounds"])
    assert tp.scaling.objective_to_user(on.objective) == pytest.approx(ref, abs=1e-7)


def test_dual_bounds_decide_some_leaves_on_a_real_search():
    # Two features, depth 2, linear leaves: the bounds do discard gaps and
    # leaf LPs (that they are used at all), with the same optimum.
    rng = np.random.default_rng(3)
    X = rng.uniform(0.1, 0.9, size=(60, 2))
    y = np.clip(4.0 * (X[:, 0] - 0.5) + np.sin(6.0 * X[:, 1]), -1.0, 1.0)
    _, on = exact.solve(tree_problem(X, y, max_depth=2, split_penalty=2e-4, coef_penalty=2e-4),
                        dual_bounds=True)
    _, off = exact.solve(tree_problem(X, y, max_depth=2, split_penalty=2e-4, coef_penalty=2e-4))
    assert on.stats["gap_prunes"] + on.stats["leaf_skips"] > 0
    assert on.objective == pytest.approx(off.objective, rel=1e-9)
