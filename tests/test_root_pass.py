"""Issue 23: the root pass of a depth-3 search (``solvers/_root_pass.py``).

Its bounds on the root's splits (a gap ``a..b`` of a feature's thresholds bounded by
``lambda_c + T(L_a, 2) + T(R_b, 2)`` from the children it searched) must hold against an
enumeration of every tree over HiGHS leaf costs (no pruning shared with the search), the
bound a stopped search reports must include them, and the returned tree must be the one
of the search without the pass.
"""

import numpy as np
import pytest
from brute_force import tree_problem
from test_exact_property import _enumerate, _leaf_costs

from sktree_symbolic._tree import leaves_of
from sktree_symbolic.solvers import _kernels, _root_pass, _search, exact
from sktree_symbolic.solvers._search import Search, SearchTimeout

pytestmark = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba is not installed")

LAM = 1e-3


def _problem(seed, n=18, p=3):
    rng = np.random.default_rng(300 + seed)
    X = np.round(rng.uniform(0, 1, size=(n, p)), 1)
    y = np.clip(4 * (X[:, 0] - 0.5) + np.sin(6 * X[:, 1]), -0.8, 0.8) + 0.1 * rng.normal(size=n)
    return tree_problem(X, y, basis="linear", max_depth=3, split_penalty=LAM, coef_penalty=1e-3)


@pytest.fixture
def every_root(monkeypatch):
    """The pass at every depth-3 root, however small; the passes run, in a list."""
    monkeypatch.setattr(_root_pass, "PASS_MIN_SAMPLES", 0)
    monkeypatch.setattr(_root_pass, "PASS_MIN_FEATURES", 0)
    passes = []
    real = _root_pass.run

    def kept(*args):
        found = real(*args)
        passes.append(found)
        return found

    monkeypatch.setattr(_root_pass, "run", kept)
    return passes


def _search_tree(tp, **kw):
    search = Search(tp.X, tp.leaf_problem(), tp.split_penalty, solve_depth_one=True, **kw)
    entry = search.solve(np.ones(tp.n_samples, dtype=bool), 3, np.inf, is_root=True)
    root = _search.build_tree(entry.tree, search.X, np.arange(tp.n_samples), search.leaves)
    return entry.cost, [tuple(leaf.samples) for leaf in leaves_of(root)], search


def _split_optima(tp, root_pass, leaf_cost):
    """``lambda_c + T(L_j, 2) + T(R_j, 2)`` of every root candidate, by enumeration."""
    out = []
    for _, rows, _, n_left, _, _ in root_pass.features:
        values = []
        for j in range(n_left.size):
            left = np.zeros(tp.n_samples, dtype=bool)
            left[rows[: n_left[j]]] = True
            right = np.zeros(tp.n_samples, dtype=bool)
            right[rows[n_left[j]:]] = True
            lam = tp.split_penalty
            values.append(lam + _enumerate(tp.X, leaf_cost, left, 2, lam)
                          + _enumerate(tp.X, leaf_cost, right, 2, lam))
        out.append(np.array(values))
    return out


@pytest.mark.parametrize("seed", range(4))
def test_the_pass_keeps_the_tree_and_its_bounds_hold_against_the_enumeration(seed, every_root,
                                                                             monkeypatch):
    tp = _problem(seed)
    # After every step of the pass: its bound and the bound a search stopped there reports.
    steps = []
    real = _root_pass.RootPass._evaluate

    def step(self, *args):
        real(self, *args)
        mask = np.ones(self.search.n, dtype=bool)
        steps.append((self.lower_bound, self.search.root_lower_bound(mask, 3, peek=True)))

    monkeypatch.setattr(_root_pass.RootPass, "_evaluate", step)
    cost, leaves, search = _search_tree(tp)
    (root_pass,) = every_root
    assert len(steps) == root_pass.n_evaluated
    assert root_pass is not None and root_pass.n_evaluated >= 3  # every feature's median, at least
    plain = _search_tree(tp, root_pass=False)
    assert plain[1] == leaves and plain[0] == pytest.approx(cost, rel=1e-9, abs=1e-12)
    leaf_cost = _leaf_costs(tp)
    mask = np.ones(tp.n_samples, dtype=bool)
    optimum = _enumerate(tp.X, leaf_cost, mask, 3, tp.split_penalty)
    assert cost == pytest.approx(optimum, rel=1e-7, abs=1e-9)
    assert max(max(bounds) for bounds in steps) <= optimum + 1e-9
    assert steps[-1][1] > tp.split_penalty + 1e-9  # the reported bound rose during the pass
    # Every gap the pass left bounds every split inside it (the enumerated optimum of each).
    optima = _split_optima(tp, root_pass, leaf_cost)
    raised = 0
    for (index, a, b), bound in root_pass.cover.items():
        assert bound <= optima[index][a:b + 1].min() + 1e-9, (index, a, b)
        raised += bound > tp.split_penalty + 1e-9
    assert raised > 0
    # Every child bound it stored: a solved one's cost, a bounded one's bound.
    for (key, depth), sub in search.memo_items():
        if depth != 2:
            continue
        sub_mask = np.unpackbits(np.frombuffer(key, dtype=np.uint8))[: tp.n_samples].astype(bool)
        optimum = _enumerate(tp.X, leaf_cost, sub_mask, 2, tp.split_penalty)
        if sub.cost is not None:
            assert sub.cost == pytest.approx(optimum, rel=1e-7, abs=1e-9)
        else:
            assert sub.lb <= optimum + 1e-9


def test_a_search_stopped_after_the_pass_reports_its_bound(every_root, monkeypatch):
    # The sweeps time out at once: what is proven is the pass's (and the deepening's), and
    # the tree returned is the best the pass offered, at its true cost.
    tp = _problem(0)
    leaf_cost = _leaf_costs(tp)
    mask = np.ones(tp.n_samples, dtype=bool)
    optimum = _enumerate(tp.X, leaf_cost, mask, 3, tp.split_penalty)

    real = Search.sweep

    def stop(self, mask, feature, depth, frame, span=None):
        if depth == 3:
            raise SearchTimeout
        return real(self, mask, feature, depth, frame, span)

    monkeypatch.setattr(Search, "sweep", stop)
    root, report = exact.solve(tp, n_jobs=1)
    (root_pass,) = every_root
    assert not report.is_optimal and root_pass.n_offered > 0
    leaves = leaves_of(root)
    masks = [np.isin(np.arange(tp.n_samples), leaf.samples) for leaf in leaves]
    true_cost = sum(leaf_cost(m) for m in masks) + tp.split_penalty * (len(leaves) - 1)
    assert report.objective == pytest.approx(true_cost, rel=1e-7, abs=1e-9)
    assert report.bound >= min(root_pass.lower_bound, report.objective) - 1e-12
    assert tp.split_penalty + 1e-9 < report.bound <= optimum + 1e-9


def test_features_the_pass_closes_are_not_swept(every_root, monkeypatch):
    # The pass rules a whole feature out (feature 2 here); the sweeps skip it, and the
    # tree is the search's without the pass.
    tp = _problem(0, n=24)
    swept = []
    real = Search.sweep

    def counted(self, mask, feature, depth, frame, span=None):
        if depth == 3:
            swept.append(feature)
        return real(self, mask, feature, depth, frame, span)

    monkeypatch.setattr(Search, "sweep", counted)
    cost, leaves, _ = _search_tree(tp)
    with_pass = list(swept)
    swept.clear()
    plain = _search_tree(tp, root_pass=False)
    assert plain[1] == leaves and plain[0] == pytest.approx(cost, rel=1e-9, abs=1e-12)
    assert len(with_pass) < len(swept) == tp.X.shape[1]


def test_where_the_pass_applies(monkeypatch):
    tp = _problem(0)
    search = Search(tp.X, tp.leaf_problem(), tp.split_penalty)
    mask = np.ones(tp.n_samples, dtype=bool)
    assert not _root_pass.applies(search, mask, 3)  # 18 samples: below PASS_MIN_SAMPLES
    monkeypatch.setattr(_root_pass, "PASS_MIN_SAMPLES", 0)
    assert not _root_pass.applies(search, mask, 3)  # 3 features: below PASS_MIN_FEATURES
    monkeypatch.setattr(_root_pass, "PASS_MIN_FEATURES", 3)
    assert _root_pass.applies(search, mask, 3)
    assert not _root_pass.applies(search, mask, 2)
    thinned = Search(tp.X, tp.leaf_problem(), tp.split_penalty, max_thresholds=3)
    assert not _root_pass.applies(thinned, mask, 3)  # thinned optima are not monotone
    wide = Search(tp.X, tp.leaf_problem(), tp.split_penalty, max_thresholds=32)
    assert _root_pass.applies(wide, mask, 3)
