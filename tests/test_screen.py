"""The least-squares screen of candidate splits against a direct computation."""

import numpy as np
import pytest

from sktree_symbolic.methods import Greedy
from sktree_symbolic.solvers._screen import split_scores


def _weighted_sse(Phi, Y, w, ow, S):
    total = 0.0
    for o in range(Y.shape[1]):
        sw = np.sqrt(w[S])
        coef = np.linalg.lstsq(sw[:, None] * Phi[S], sw * Y[S, o], rcond=None)[0]
        total += ow[o] * (w[S] @ (Y[S, o] - Phi[S] @ coef) ** 2)
    return total


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_scores_are_the_two_least_squares_errors(seed):
    rng = np.random.default_rng(seed)
    n, K = 80, 4
    Phi = rng.normal(size=(n, K))
    Y = rng.normal(size=(n, 2))
    w = rng.uniform(0.1, 1.0, size=n)
    ow = np.array([1.0, 0.3])
    rows = rng.permutation(n)
    n_left = np.array([8, 30, 55, 72])
    expected = [_weighted_sse(Phi, Y, w, ow, rows[:j]) + _weighted_sse(Phi, Y, w, ow, rows[j:])
                for j in n_left]
    np.testing.assert_allclose(split_scores(Phi, Y, w, ow, rows, n_left), expected, rtol=1e-7)


def test_the_true_split_scores_best():
    x = np.linspace(0, 1, 60)
    Phi = np.column_stack([np.ones_like(x), x])
    Y = np.where(x < 0.4, 2 * x, 1 - x)[:, None]
    scores = split_scores(Phi, Y, np.full(60, 1 / 60), np.ones(1), np.arange(60),
                          np.arange(4, 56, 4))
    assert np.arange(4, 56, 4)[np.argmin(scores)] == np.searchsorted(x, 0.4)
    assert scores.min() == pytest.approx(0.0, abs=1e-7)  # the ridge only


def test_greedy_screens_large_nodes_and_keeps_the_split():
    from sktree_symbolic import SymbolicTreeRegressor

    rng = np.random.default_rng(4)
    X = rng.uniform(-1, 1, size=(1500, 3))
    y = np.where(X[:, 1] > 0.3, 1.0 + X[:, 0], -X[:, 2]) + 0.01 * rng.normal(size=1500)
    params = dict(max_depth=1, basis="linear", max_thresholds=16)
    full = SymbolicTreeRegressor(method=Greedy(screen_splits=None), **params).fit(X, y)
    screened = SymbolicTreeRegressor(method=Greedy(screen_splits=4), **params).fit(X, y)
    assert screened.tree_.feature[0] == full.tree_.feature[0] == 1
    assert screened.tree_.threshold[0] == full.tree_.threshold[0]
    assert screened.objective_ == pytest.approx(full.objective_, rel=1e-9)


def test_screening_scores_only_the_best_candidates():
    from sktree_symbolic._problem import SolverSettings, TreeProblem
    from sktree_symbolic.solvers import greedy

    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, size=(1200, 2))
    y = np.where(X[:, 0] > 0, 1.0, 0.0) + 0.01 * rng.normal(size=1200)
    Phi = np.column_stack([np.ones(1200), X])
    counts = {}
    for screen in (None, 3):
        problem = TreeProblem.from_user(
            X, Phi, y[:, None], np.full(1200, 1 / 1200), np.ones(1), 1, 0.0, 1e-4,
            (-10.0, 10.0), settings=SolverSettings(max_thresholds=8, screen_splits=screen))
        _, report = greedy.solve(problem)
        counts[screen] = report.stats["leaf_solves"]
    # root leaf, every left child, the right children that can still win
    assert counts[None] >= 1 + 2 * 8
    assert counts[3] <= 1 + 2 * 3


# --- the absolute-error screen with censored targets (issue 28, item 13) -------------------------

CLIP = (-1.0, 1.0)


def _saturated_law(n, seed=0, noise=0.0):
    """A saturated control law: a steep ramp in x1, a kink in x0, clipped (about 75 % at the bounds).

    Least squares sees the clipped ramp as the error to remove and ranks the
    splits on x1 first, while the clipped affine leaf fits the ramp exactly:
    only the kink at x0 = 0.2 costs anything.
    """
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n, 2))
    u = 4 * X[:, 1] + 0.3 * X[:, 0] + np.maximum(X[:, 0] - 0.2, 0) + noise * rng.normal(size=n)
    return X, np.clip(u, *CLIP)


def _sides(y):
    return (y >= CLIP[1]).astype(int) - (y <= CLIP[0]).astype(int)


def test_lad_scores_bound_the_leaf_lps_and_come_close():
    from brute_force import leaf_cost

    from sktree_symbolic.solvers._screen import lad_split_scores

    X, y = _saturated_law(400, seed=1, noise=0.05)
    Phi = np.column_stack([np.ones(len(y)), X])
    side = _sides(y)
    assert 0.5 < np.mean(side != 0) < 0.9
    w = np.full(len(y), 1 / len(y))
    rows = np.argsort(X[:, 0], kind="stable")
    n_left = np.array([60, 200, 240, 340])
    penalty = np.full(3, 1e-4)
    exact = np.array([
        sum(leaf_cost(Phi, y, w, part, (-100.0, 100.0), 1e-4, None, side)
            for part in (np.isin(np.arange(len(y)), rows[:j]), np.isin(np.arange(len(y)), rows[j:])))
        for j in n_left])
    for steps, rtol in ((0, 0.03), (4, 0.008), (40, 1e-3)):
        scores = lad_split_scores(Phi, y[:, None], w, np.ones(1), penalty, rows, n_left,
                                  side[:, None].astype(np.int8), steps=steps)
        # the objective at feasible coefficients: never below the leaf LPs
        assert np.all(scores >= exact - 1e-12)
        # and the majorizer's steps close in on it
        np.testing.assert_allclose(scores, exact, rtol=rtol)
    # the best split by the proxy is the best by the leaf LPs
    assert np.argmin(scores) == np.argmin(exact)


def test_a_target_at_its_bound_costs_nothing_beyond_it():
    from sktree_symbolic.solvers._screen import lad_split_scores, split_scores

    x = np.linspace(-1, 1, 200)
    Phi = np.column_stack([np.ones_like(x), x])
    y = np.clip(3 * x, -1, 1)
    side = ((y >= 1).astype(int) - (y <= -1).astype(int)).astype(np.int8)
    w = np.full(200, 1 / 200)
    n_left = np.array([50, 100, 150])
    lad = lad_split_scores(Phi, y[:, None], w, np.ones(1), np.zeros(2), np.arange(200), n_left,
                           side[:, None])
    # a clipped line fits each child exactly
    np.testing.assert_allclose(lad, 0.0, atol=1e-7)  # the ridge only
    # least squares counts the saturated targets as errors
    assert split_scores(Phi, y[:, None], w, np.ones(1), np.arange(200), n_left).min() > 1e-3


def _fit(X, y, screen, **params):
    from sktree_symbolic import SymbolicTreeRegressor

    params = {"split_penalty": 0.01, **params}
    return SymbolicTreeRegressor(basis="linear", method=Greedy(screen_splits=screen),
                                 clip_bounds=CLIP, **params).fit(X, y)


@pytest.mark.parametrize("noise", [0.0, 0.03])
def test_the_default_screen_finds_the_root_split_least_squares_missed(noise):
    # On the code before issue 28 the default fit stayed a single leaf (objective 0.0292 at
    # noise 0, 0.0296 at 0.03) while screen_splits=None split at the kink (0.0110, 0.0172).
    X, y = _saturated_law(3000, noise=noise)
    full = _fit(X, y, None, max_depth=4)
    default = _fit(X, y, 16, max_depth=4)
    assert full.n_leaves_ >= 2 and full.tree_.feature[0] == 0
    assert default.objective_ == pytest.approx(full.objective_, rel=1e-9)
    assert default.n_leaves_ == full.n_leaves_
    assert default.tree_.feature[0] == 0
    assert default.tree_.threshold[0] == pytest.approx(full.tree_.threshold[0])
    # the rounds are scored alike by threads
    assert _fit(X, y, 16, max_depth=4, n_jobs=2).objective_ == pytest.approx(default.objective_, rel=1e-9)


def test_the_first_round_holds_the_split():
    """The absolute-error ranking puts the kink's split among the screened ones: no widening."""
    from sktree_symbolic._leaf import censored_targets
    from sktree_symbolic._problem import SolverSettings, TreeProblem
    from sktree_symbolic.solvers import greedy

    X, y = _saturated_law(3000)
    n = len(y)
    Phi = np.column_stack([np.ones(n), X])
    censored = censored_targets(y[:, None], np.array([CLIP[0]]), np.array([CLIP[1]]))
    problem = TreeProblem.from_user(X, Phi, y[:, None], np.full(n, 1 / n), np.ones(1), 1, 0.01, 1e-4,
                                    (-100.0, 100.0), censored=censored,
                                    settings=SolverSettings(max_thresholds=32, screen_splits=16))
    root, report = greedy.solve(problem)
    assert root.feature == 0
    # the root leaf, 16 left children and at most 16 right ones
    assert report.stats["leaf_solves"] <= 1 + 2 * 16


def test_a_node_stays_a_leaf_only_when_no_candidate_improves(monkeypatch):
    """With the old least-squares ranking the first round misses; the next rounds find the split."""
    from sktree_symbolic.solvers import _screen

    def least_squares(Phi, Y, weight, output_weight, coef_penalty, rows, n_left, censored=None,
                      steps=None, fit_rows=None):
        return _screen.split_scores(Phi, Y, weight, output_weight, rows, n_left)

    X, y = _saturated_law(3000, noise=0.03)
    full = _fit(X, y, None, max_depth=2)
    monkeypatch.setattr(_screen, "lad_split_scores", least_squares)
    default = _fit(X, y, 16, max_depth=2)
    assert full.n_leaves_ >= 2
    assert default.objective_ == pytest.approx(full.objective_, rel=1e-9)


def _thinned_cuts(x, max_thresholds):
    """Left sets (as masks over ``x``) of a node's thinned candidates, computed from scratch."""
    from sktree_symbolic.solvers._search import thin_thresholds

    values = np.unique(x)
    mids = (values[:-1] + values[1:]) / 2
    return [x < mids[k] for k in thin_thresholds(mids.size, max_thresholds)]


@pytest.mark.parametrize("proxy", ["absolute error", "least squares"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_no_leaf_keeps_an_improving_split_brute_force(monkeypatch, seed, proxy):
    """Every leaf that could split has no thinned candidate lowering the objective (linprog)."""
    from brute_force import leaf_cost

    from sktree_symbolic.solvers import _screen, greedy

    def least_squares(Phi, Y, weight, output_weight, coef_penalty, rows, n_left, censored=None,
                      steps=None, fit_rows=None):
        return _screen.split_scores(Phi, Y, weight, output_weight, rows, n_left)

    # screen small nodes, one candidate a round (and with least squares a poor ranking),
    # so that the rounds matter
    monkeypatch.setattr(greedy, "SCREEN_MIN_SAMPLES", 50)
    if proxy == "least squares":
        monkeypatch.setattr(_screen, "lad_split_scores", least_squares)
    X, y = _saturated_law(300, seed=seed, noise=0.1)
    lam, depth, max_thresholds = 0.005, 2, 8
    model = _fit(X, y, 1, max_depth=depth, max_thresholds=max_thresholds, split_penalty=lam)
    Phi = model.basis_.transform(X)
    side = _sides(y)
    w = np.full(len(y), 1 / len(y))

    def cost(rows):
        return leaf_cost(Phi, y, w, rows, (-100.0, 100.0), 1e-4, None, side)

    tree = model.tree_
    leaves = model.apply(X)
    depths = tree.node_depths()
    checked = 0
    for node in np.flatnonzero(tree.is_leaf):
        rows = leaves == node
        own = cost(rows)
        if depths[node] == depth or own <= lam:
            continue
        idx = np.flatnonzero(rows)
        for f in range(X.shape[1]):
            for cut in _thinned_cuts(X[idx, f], max_thresholds):
                left = np.zeros(len(y), dtype=bool)
                left[idx[cut]] = True
                assert lam + cost(left) + cost(rows & ~left) >= own - 1e-7 * max(own, 1e-3)
                checked += 1
    assert not tree.is_leaf[0]
    assert checked > 0


def test_the_steps_never_score_a_child_worse_than_its_start():
    """On a sparse fitting subsample a small child's steps can overfit: the start is kept then."""
    from sktree_symbolic.solvers._screen import lad_split_scores

    X, y = _saturated_law(400, seed=2, noise=0.05)
    Phi = np.column_stack([np.ones(len(y)), X, X ** 2])
    side = _sides(y)[:, None].astype(np.int8)
    w = np.full(len(y), 1 / len(y))
    rows = np.argsort(X[:, 1], kind="stable")
    n_left = np.array([6, 12, 100, 388, 394])
    args = (Phi, y[:, None], w, np.ones(1), np.full(5, 1e-4), rows, n_left, side)
    start = lad_split_scores(*args)
    sparse = lad_split_scores(*args, steps=4, fit_rows=np.arange(0, 400, 40))
    assert np.all(sparse <= start)
    # and with all samples the steps improve on the start
    assert np.all(lad_split_scores(*args, steps=4) < start)


def test_a_node_of_few_samples_and_many_basis_functions_is_screened():
    from sktree_symbolic.solvers import greedy

    # leaf_lp_price(85, 231) = 151 > SCREEN_MIN_PRICE: the default basis of 20 features
    assert greedy.screens(85, 231) and not greedy.screens(84, 231)
    assert not greedy.screens(1000, 10) and greedy.screens(1001, 10)  # the sample rule as before
    assert greedy.screens(300, 50, n_outputs=8)  # each output has its own LP


def test_the_price_rule_screens_a_small_node(monkeypatch):
    from sktree_symbolic._problem import SolverSettings, TreeProblem
    from sktree_symbolic.solvers import greedy

    rng = np.random.default_rng(5)
    X = rng.uniform(-1, 1, size=(300, 2))
    y = np.where(X[:, 0] > 0, 1.0, 0.0) + 0.01 * rng.normal(size=300)
    Phi = np.column_stack([np.ones(300), X])
    counts, default = {}, greedy.SCREEN_MIN_PRICE
    for price in (default, 0.5):  # a 300 x 3 leaf LP costs 1 reference LP
        monkeypatch.setattr(greedy, "SCREEN_MIN_PRICE", price)
        problem = TreeProblem.from_user(
            X, Phi, y[:, None], np.full(300, 1 / 300), np.ones(1), 1, 0.0, 1e-4,
            (-10.0, 10.0), settings=SolverSettings(max_thresholds=8, screen_splits=3))
        root, report = greedy.solve(problem)
        assert root.feature == 0
        counts[price] = report.stats["leaf_solves"]
    assert counts[default] >= 1 + 2 * 8  # 300 samples: every candidate
    assert counts[0.5] <= 1 + 2 * 3  # priced above the rule: screened
