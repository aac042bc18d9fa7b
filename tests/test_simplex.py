"""The compiled leaf-LP dual simplex (sktree_symbolic._simplex) against HiGHS, the reference."""

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic import SymbolicTreeRegressor, _leaf, _simplex

pytestmark = pytest.mark.skipif(not _simplex.AVAILABLE, reason="numba not installed (extra [fast])")


def _pair(monkeypatch, *args):
    """The same LeafProblem with HiGHS and with the compiled kernel."""
    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "highs")
    ref = _leaf.LeafProblem(*args)
    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "auto")
    fast = _leaf.LeafProblem(*args)
    assert (ref.engine, fast.engine) == ("highs", "compiled")
    return ref, fast


def _random_leaf_problem(rng):
    n, K, n_out = int(rng.integers(5, 90)), int(rng.integers(1, 7)), int(rng.integers(1, 3))
    Phi = rng.normal(size=(n, K))
    Phi[:, 0] = 1.0
    Y = rng.normal(size=(n, n_out)) * rng.choice([0.1, 1.0, 10.0])
    w = rng.uniform(0.2, 1.0, size=n)
    cb = float(rng.choice([0.5, 3.0, 100.0]))
    pb = None if rng.random() < 0.3 else (float(-rng.uniform(0.2, 3)), float(rng.uniform(0.2, 3)))
    pen = float(rng.choice([0.0, 1e-4, 1e-2, 0.3]))
    return Phi, Y, w / w.sum(), np.ones(n_out), (-cb, cb), pen, pb


def _leaves(rng, n, count):
    for _ in range(count):
        if rng.random() < 0.7:  # the exact search's sets: runs of sorted samples
            a = int(rng.integers(0, n))
            yield np.arange(a, int(rng.integers(a, n)) + 1)
        else:
            yield np.flatnonzero(rng.random(n) < 0.5)


def _solve(lp, samples):
    try:
        return lp.solve(samples)
    except ValueError as exc:
        return str(exc), None


@pytest.mark.parametrize("seed", range(6))
def test_leaf_costs_match_highs_on_random_problems(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    for _ in range(12):
        args = _random_leaf_problem(rng)
        ref, fast = _pair(monkeypatch, *args)
        for samples in _leaves(rng, args[0].shape[0], 25):
            before = sum(lp.n_fallbacks for lp in fast._lps)
            (c_ref, coef_ref), (c_fast, coef_fast) = _solve(ref, samples), _solve(fast, samples)
            if coef_ref is None or coef_fast is None:  # infeasible: the same error, from HiGHS
                assert c_ref == c_fast
                continue
            # solved by the kernel itself, not by its HiGHS fallback
            assert sum(lp.n_fallbacks for lp in fast._lps) == before
            assert abs(c_fast - c_ref) <= 1e-8 * max(abs(c_ref), 1e-6)
            # the compiled optimum is feasible: coefficients within their bounds, predictions
            # within the prediction bounds on every training sample
            assert np.all(np.abs(coef_fast) <= args[4][1] + 1e-12)
            if args[6] is not None:
                pred = args[0] @ coef_fast.T
                assert pred.min() >= args[6][0] - 1e-7 and pred.max() <= args[6][1] + 1e-7


def test_weighted_median_is_the_known_optimum(monkeypatch):
    # one constant basis function: the L1 optimum is the weighted median
    Phi = np.ones((5, 1))
    Y = np.array([[1.0], [2.0], [7.0], [8.0], [30.0]])
    w = np.array([0.1, 0.1, 0.4, 0.2, 0.2])
    ref, fast = _pair(monkeypatch, Phi, Y, w, np.ones(1), (-100.0, 100.0), 0.0, None)
    cost, coef = fast.solve(np.arange(5))
    assert coef[0, 0] == pytest.approx(7.0, abs=1e-12)
    assert cost == pytest.approx(0.1 * 6 + 0.1 * 5 + 0.2 * 1 + 0.2 * 23, abs=1e-12)
    # a bound that binds: the best coefficient within [-5, 5] is 5
    ref, fast = _pair(monkeypatch, Phi, Y, w, np.ones(1), (-5.0, 5.0), 0.0, None)
    assert fast.solve(np.arange(5))[1][0, 0] == pytest.approx(5.0, abs=1e-12)


def test_infeasible_leaf_gives_the_highs_error(monkeypatch):
    # predictions must lie in [2, 3] but the coefficient is bounded by 1: no solution
    Phi = np.ones((4, 1))
    Y = np.arange(4.0).reshape(-1, 1)
    ref, fast = _pair(monkeypatch, Phi, Y, np.full(4, 0.25), np.ones(1), (-1.0, 1.0), 0.0, (2.0, 3.0))
    with pytest.raises(ValueError) as e_ref:
        ref.solve(np.arange(4))
    with pytest.raises(ValueError) as e_fast:
        fast.solve(np.arange(4))
    assert str(e_fast.value) == str(e_ref.value)
    assert "no coefficients within coef_bound keep every training prediction" in str(e_fast.value)


def test_a_failing_kernel_falls_back_to_highs(monkeypatch):
    rng = np.random.default_rng(3)
    args = _random_leaf_problem(rng)
    ref, fast = _pair(monkeypatch, *args)
    monkeypatch.setattr(_simplex, "leaf_step", lambda *a: (_simplex.FAILED, 0, False))
    for samples in _leaves(rng, args[0].shape[0], 10):
        c_ref, c_fast = _solve(ref, samples)[0], _solve(fast, samples)[0]
        assert c_fast == pytest.approx(c_ref, rel=1e-12, abs=1e-15)
    assert sum(lp.n_fallbacks for lp in fast._lps) == 10 * len(fast._lps)


def test_warm_start_saves_iterations(monkeypatch):
    """A sweep of neighbouring leaves re-solves from the previous basis."""
    rng = np.random.default_rng(0)
    X = np.sort(rng.uniform(size=200))
    Phi = np.column_stack([np.ones(200), X, X ** 2])
    Y = (np.sin(6 * X) + 0.1 * rng.normal(size=200)).reshape(-1, 1)
    w = np.full(200, 1 / 200)

    def sweep_iterations(cold):
        monkeypatch.setenv(_leaf.LEAF_LP_ENV, "auto")
        lp = _leaf.LeafProblem(Phi, Y, w, np.ones(1), (-100.0, 100.0), 1e-4, (-1000.0, 1000.0))
        costs = []
        for end in range(20, 200, 3):
            if cold:
                lp._lps[0]._cold()
            costs.append(lp.solve(np.arange(end))[0])
        return lp._lps[0].iterations, costs

    warm, warm_costs = sweep_iterations(cold=False)
    cold, cold_costs = sweep_iterations(cold=True)
    np.testing.assert_allclose(warm_costs, cold_costs, rtol=1e-10)
    assert warm < cold / 2, (warm, cold)


def test_a_model_the_kernel_keeps_failing_on_is_handed_to_highs(monkeypatch):
    rng = np.random.default_rng(3)
    args = _random_leaf_problem(rng)
    ref, fast = _pair(monkeypatch, *args)
    calls = []
    real = _simplex.leaf_step

    def failing(*a):
        calls.append(1)
        return (_simplex.FAILED, 0, False)

    monkeypatch.setattr(_simplex, "leaf_step", failing)
    leaves = list(_leaves(rng, args[0].shape[0], 20))
    for samples in leaves:
        assert _solve(fast, samples)[0] == pytest.approx(_solve(ref, samples)[0], rel=1e-12, abs=1e-15)
    lp = fast._lps[0]
    # two attempts (warm, cold) per solve until the hand-over after the 8th, none after it
    assert lp.handed_over and len(calls) == 2 * _leaf.HAND_OVER_AFTER * len(fast._lps)
    assert lp.n_fallbacks == len(leaves)
    monkeypatch.setattr(_simplex, "leaf_step", real)


def test_engine_choice(monkeypatch):
    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "highs")
    assert _leaf.leaf_lp_engine(3) == "highs"
    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "auto")
    assert _leaf.leaf_lp_engine(3) == "compiled"
    assert _leaf.leaf_lp_engine(_leaf.COMPILED_MAX_BASIS + 1) == "highs"
    # any model up to COMPILED_MAX_ROWS samples; beyond, while samples x functions <= COMPILED_MAX_WORK
    wide = _leaf.COMPILED_MAX_BASIS
    assert _leaf.leaf_lp_engine(wide, _leaf.COMPILED_MAX_ROWS) == "compiled"
    assert _leaf.COMPILED_MAX_ROWS * wide < _leaf.COMPILED_MAX_WORK
    for K in (1, 3, 7, 28, 56, wide):
        rows = _leaf.COMPILED_MAX_WORK // K
        assert rows > _leaf.COMPILED_MAX_ROWS
        assert _leaf.leaf_lp_engine(K, rows) == "compiled"
        assert _leaf.leaf_lp_engine(K, rows + 1) == "highs"
    assert _leaf.leaf_lp_engine(7, 10_000) == "compiled"  # the 10^4 x 6 cell, affine leaves
    # a model and its copies: each on the engine of its own size
    n = _leaf.COMPILED_MAX_WORK + 5
    Phi = np.ones((n, 1))
    big = _leaf.LeafProblem(Phi, np.zeros((n, 1)), np.full(n, 1 / n), np.ones(1), (-1.0, 1.0), 0.0)
    assert big.engine == "highs" and big.copy().engine == "highs"
    assert big.copy(np.arange(10)).engine == "compiled"
    monkeypatch.setattr(_simplex, "AVAILABLE", False)
    assert _leaf.leaf_lp_engine(3) == "highs"
    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "numba")
    with pytest.raises(ValueError, match=r"SKTREE_SYMBOLIC_LEAF_LP='numba': use 'auto'"):
        _leaf.leaf_lp_engine(3)


def test_exact_search_above_the_row_limit_on_the_kernel_same_tree_as_highs(monkeypatch):
    # 1500 x 2, linear leaves (K = 3): above COMPILED_MAX_ROWS, within COMPILED_MAX_WORK, so the
    # exact search's model is the kernel's; same optimum and LPs as HiGHS.
    from sktree_symbolic.solvers import exact, greedy

    rng = np.random.default_rng(3)
    X = rng.uniform(0.1, 0.9, size=(1500, 2))
    y = np.clip(3 * X[:, 0] - 1.5 + np.sin(6 * X[:, 1]), -1, 1)
    engines = []
    search = exact.Search

    def recording(X_, leaf_problem, *args, **kwargs):
        engines.append(leaf_problem.engine)
        return search(X_, leaf_problem, *args, **kwargs)

    monkeypatch.setattr(exact, "Search", recording)
    reports = {}
    for engine in ("highs", "auto"):
        monkeypatch.setenv(_leaf.LEAF_LP_ENV, engine)
        problem = tree_problem(X, y, max_depth=1, split_penalty=2e-4, coef_penalty=2e-4, coef_bound=100.0)
        reports[engine] = exact.solve(problem)
    assert engines == ["highs", "compiled"]
    (root_h, a), (root_c, b) = reports["highs"], reports["auto"]
    assert a.is_optimal and b.is_optimal
    assert b.objective == pytest.approx(a.objective, rel=1e-9)
    assert b.stats["leaf_solves"] == a.stats["leaf_solves"]
    assert (root_c.feature, root_c.threshold) == (root_h.feature, root_h.threshold)
    assert greedy.solve(problem)[1].objective >= b.objective - 1e-12


def test_exact_search_same_optimum_and_leaf_lps_with_either_engine(monkeypatch):
    rng = np.random.default_rng(5)
    X = rng.uniform(size=(60, 2))
    y = np.clip(3 * X[:, 0] - 1 + np.sin(5 * X[:, 1]), -1, 1)
    # The seeded depth-1 bounds exist in the compiled sweeps only (solvers/_kernels.py), so
    # the same LPs on either engine hold without them; the optimum holds either way.
    from sktree_symbolic.solvers import exact

    monkeypatch.setitem(exact.solve.__kwdefaults__, "seeds", False)
    fits = {}
    for engine in ("highs", "auto"):
        monkeypatch.setenv(_leaf.LEAF_LP_ENV, engine)
        model = SymbolicTreeRegressor(max_depth=2, basis="linear", method="exact",
                                      split_penalty=1e-3, coef_penalty=1e-3).fit(X, y)
        fits[engine] = model
    a, b = fits["highs"], fits["auto"]
    assert a.is_optimal_ and b.is_optimal_
    assert b.objective_ == pytest.approx(a.objective_, rel=1e-9)
    assert b.solver_stats_["leaf_solves"] == a.solver_stats_["leaf_solves"]
    np.testing.assert_array_equal(a.tree_.threshold, b.tree_.threshold)
    np.testing.assert_allclose(a.predict(X), b.predict(X), atol=1e-8)


def test_a_fit_loads_the_kernel_before_its_time_limit_starts(monkeypatch):
    from sktree_symbolic import _estimator

    events = []
    real = _estimator.Deadline
    monkeypatch.setattr(_estimator, "Deadline", lambda limit: (events.append("deadline"), real(limit))[1])
    monkeypatch.setattr(_estimator, "load_kernels", lambda: events.append("load"))
    X = np.linspace(0, 1, 30).reshape(-1, 1)
    SymbolicTreeRegressor(max_depth=1, basis="linear", method="exact", time_limit=5.0).fit(X, X[:, 0] ** 2)
    assert events[:2] == ["load", "deadline"]


def test_the_loader_loads_the_kernel_in_a_fresh_process():
    import subprocess
    import sys

    code = ("from sktree_symbolic import _leaf, _simplex; assert not _simplex.is_loaded(); "
            "_leaf.load_compiled_kernel(); assert _simplex.is_loaded(); print('loaded')")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         env={**__import__("os").environ, _leaf.LEAF_LP_ENV: "auto"})
    assert out.returncode == 0 and out.stdout.strip() == "loaded", out.stderr


def test_the_polish_keeps_the_better_of_two_solvers_when_its_re_solve_is_worse(monkeypatch):
    """A re-solve that stops worse than the search's own leaf cost (an ill-conditioned leaf LP)
    is solved once more with the other solver; the better is kept."""
    from sktree_symbolic import _estimator

    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "auto")
    rng = np.random.default_rng(2)
    X = rng.uniform(size=(40, 1))
    y = np.sin(5 * X[:, 0])
    params = dict(max_depth=1, basis="linear", method="exact", split_penalty=1e-3, coef_penalty=1e-3)
    clean = SymbolicTreeRegressor(**params).fit(X, y)
    polishing = []
    real_polish, real_solve = _estimator.polish, _leaf.LeafProblem.solve

    def polish(*args):
        polishing.append(True)
        try:
            return real_polish(*args)
        finally:
            polishing.pop()

    def solve(self, samples):
        cost, coef = real_solve(self, samples)
        if polishing and self.engine == "compiled":  # the first re-solve stops 1 % worse
            return cost * 1.01, coef
        return cost, coef

    monkeypatch.setattr(_estimator, "polish", polish)
    monkeypatch.setattr(_leaf.LeafProblem, "solve", solve)
    model = SymbolicTreeRegressor(**params).fit(X, y)
    assert model.objective_ == pytest.approx(clean.objective_, rel=1e-9)


def test_a_leaf_starts_from_the_kept_basis_of_the_nearer_leaf():
    # _simplex._nearer_basis: two bases are kept with the leaves they last solved; a new leaf
    # starts from the nearer (ties: the current one), which then records it.
    rows = np.arange(6, dtype=np.int64)
    basis, spare_basis = np.array([0, 1], dtype=np.int64), np.array([4, 5], dtype=np.int64)
    pos, spare_pos = np.zeros(9, dtype=np.int8), np.ones(9, dtype=np.int8)
    last = np.array([[1, 1, 1, 0, 0, 0], [0, 0, 0, 1, 1, 1]], dtype=np.bool_)
    right = np.array([0, 0, 1, 1, 1, 1], dtype=np.bool_)  # 1 from the spare's leaf, 3 from the current
    _simplex._nearer_basis(right, rows, basis, pos, spare_basis, spare_pos, last)
    assert basis.tolist() == [4, 5] and spare_basis.tolist() == [0, 1]
    assert pos.tolist() == [1] * 9 and spare_pos.tolist() == [0] * 9
    assert last[0].tolist() == right.tolist() and last[1].tolist() == [1, 1, 1, 0, 0, 0]
    left = ~right  # 6 from the current leaf, 2 from the spare's: swap back
    _simplex._nearer_basis(left, rows, basis, pos, spare_basis, spare_pos, last)
    assert basis.tolist() == [0, 1] and last[0].tolist() == left.tolist()
    assert last[1].tolist() == right.tolist()
    _simplex._nearer_basis(left, rows, basis, pos, spare_basis, spare_pos, last)  # the same leaf: no swap
    assert basis.tolist() == [0, 1] and last[1].tolist() == right.tolist()


@pytest.mark.parametrize("keep_spare", [True, False])
def test_right_and_left_leaves_along_the_thresholds_need_fewer_iterations(monkeypatch, keep_spare):
    # The searches' order: a split's right leaf, then its left one, threshold after threshold.
    # Each side starts from its own last basis (the spare): the same costs as HiGHS in
    # fewer simplex iterations than from the other side's basis (keep_spare=False).
    rng = np.random.default_rng(3)
    n = 400
    x = np.sort(rng.uniform(0, 1, size=n))
    Phi = np.column_stack([np.ones(n), x, rng.uniform(0, 1, size=n)])
    Y = (np.clip(4 * (x - 0.5), -1, 1) + 0.1 * rng.normal(size=n))[:, None]
    ref, fast = _pair(monkeypatch, Phi, Y, np.full(n, 1 / n), np.ones(1), (-100.0, 100.0), 1e-4, None)
    lp = fast._lps[0]
    for k in range(20, n - 20, 9):
        for samples in (np.arange(k, n), np.arange(k)):
            if not keep_spare:  # the spare's leaf as far as can be: never nearer
                mask = np.zeros(n, dtype=bool)
                mask[samples] = True
                lp.last_sets[1] = ~mask
            assert fast.solve(samples)[0] == pytest.approx(ref.solve(samples)[0], rel=1e-9, abs=1e-12)
    assert lp.n_fallbacks == 0
    per_lp = lp.iterations / lp.n_calls
    # measured (deterministic): 5.2 iterations per LP with the spare, 10.2 without
    assert per_lp < 7.0 if keep_spare else per_lp > 8.5


@pytest.mark.parametrize("n, attempts", [(_leaf.COLD_RETRY_MAX_WORK // 3, 2),
                                         (_leaf.COLD_RETRY_MAX_WORK // 3 + 1, 1)])
def test_a_failed_warm_start_is_retried_cold_on_small_models_only(monkeypatch, n, attempts):
    # Above COLD_RETRY_MAX_WORK (samples x functions) a cold start needs more iterations than
    # the kernel's limit: a failed warm start goes to HiGHS at once, with the same cost.
    rng = np.random.default_rng(0)
    x = rng.uniform(0, 1, size=n)
    Phi = np.column_stack([np.ones(n), x, rng.uniform(0, 1, size=n)])
    Y = np.abs(x - 0.4)[:, None]
    args = (Phi, Y, np.full(n, 1 / n), np.ones(1), (-100.0, 100.0), 1e-4, None)
    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "highs")
    ref = _leaf.LeafProblem(*args)
    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "auto")
    fast = _leaf.LeafProblem(*args, engine="compiled")
    calls = []

    def failing(*a):
        calls.append(1)
        return (_simplex.FAILED, 0, False)

    monkeypatch.setattr(_simplex, "leaf_step", failing)
    samples = np.flatnonzero(x < 0.7)
    assert fast.solve(samples)[0] == pytest.approx(ref.solve(samples)[0], rel=1e-12, abs=1e-15)
    assert len(calls) == attempts and fast._lps[0].n_fallbacks == 1


def _flips_in_order(ratio, step, slope):
    """The bound-flipping pass the way its definition reads: the breakpoints sorted, each
    flipping while the slope stays positive; ``(flipped columns, entering column or -1)``."""
    order = np.argsort(ratio, kind="stable")
    for used, k in enumerate(order):
        if slope - step[k] > 0.0:
            slope -= step[k]
            continue
        return order[:used], k
    return order, -1


@pytest.mark.parametrize("seed", range(4))
def test_the_partitioned_ratio_test_passes_the_breakpoints_in_order(seed):
    rng = np.random.default_rng(seed)
    for _ in range(300):
        n = int(rng.integers(1, 400))
        ratio = rng.exponential(1.0, n)
        if rng.random() < 0.5:  # degenerate columns: many breakpoints tied at 0 or at one value
            ratio[rng.random(n) < rng.uniform(0.1, 0.9)] = float(rng.choice([0.0, 0.5]))
        step = rng.uniform(0.0, 1.0, n)
        step[rng.random(n) < 0.02] = np.inf  # one-sided columns: they enter once reached
        slope = float(rng.uniform(0.0, 1.2) * np.sum(step[np.isfinite(step)]))
        cand = np.arange(n, dtype=np.int64)
        r, s = ratio.copy(), step.copy()
        used = _simplex._bound_flips(cand, r, s, n, slope, np.empty((3, n), dtype=np.int64),
                                     np.empty((2, 3, n)))
        assert sorted(cand) == list(range(n)) and np.array_equal(r, ratio[cand])
        flips, entering = _flips_in_order(ratio, step, slope)
        if np.unique(ratio).size == n:  # distinct breakpoints: one answer
            assert set(cand[:used]) == set(flips)
            assert (cand[used] if used < n else -1) == entering
            continue
        # tied breakpoints: any order among the ties, so check what defines the pass
        flipped = cand[:used]
        assert np.sum(step[flipped]) < slope * (1 + 1e-12)
        if used == n:
            assert entering == -1 or np.isclose(np.sum(step[flipped]), slope)
            continue
        q = cand[used]
        assert np.all(ratio[flipped] <= ratio[q])
        assert np.all(ratio[cand[used + 1:]] >= ratio[q])
        assert np.sum(step[flipped]) + step[q] >= slope * (1 - 1e-12)


@pytest.mark.parametrize("seed", range(4))
def test_the_dual_simplex_with_fixed_nonzero_columns_matches_highs(seed):
    """Columns with equal bounds never enter and are left out of the loops; those fixed at a
    value other than 0 (none in the leaf LP) still count in the basic solution."""
    from scipy.optimize import linprog

    rng = np.random.default_rng(seed)
    for _ in range(40):
        K, m = int(rng.integers(1, 6)), int(rng.integers(2, 40))
        A = np.hstack([rng.normal(size=(K, m)), np.eye(K)])
        c = np.concatenate([rng.normal(size=m), np.zeros(K)])
        u = rng.uniform(0.1, 2.0, size=m)
        lower = np.concatenate([-u, -np.ones(K)])
        upper = np.concatenate([u, np.ones(K)])
        fixed = rng.random(m) < 0.3
        value = rng.uniform(-0.3, 0.3, size=m)
        lower[:m][fixed] = upper[:m][fixed] = value[fixed]
        basis = np.arange(m, m + K, dtype=np.int64)
        pos = np.full(m + K, _simplex.AT_LOWER, dtype=np.int8)
        pos[basis] = _simplex.BASIC
        x, y = np.zeros(m + K), np.zeros(K)
        status, _ = _simplex.dual_simplex(np.ascontiguousarray(A.T), c, lower, upper, basis, pos, x, y, 500)
        ref = linprog(c, A_eq=A, b_eq=np.zeros(K), bounds=np.column_stack([lower, upper]),
                      method="highs")
        if ref.status == 2:
            assert status == _simplex.INFEASIBLE
            continue
        assert ref.status == 0 and status == _simplex.OPTIMAL
        assert np.allclose(A @ x, 0.0, atol=1e-9) and np.all(x >= lower - 1e-9) and np.all(x <= upper + 1e-9)
        assert c @ x == pytest.approx(ref.fun, rel=1e-9, abs=1e-12)


@pytest.mark.skipif(not _simplex.AVAILABLE, reason="numba is not installed")
def test_kernels_cached_with_another_leaf_lp_are_deleted(tmp_path):
    # numba checks a cached function against its own file only, and the search's kernels
    # compile _simplex's leaf LP into themselves: a changed _simplex.py must drop them.
    import hashlib
    from types import SimpleNamespace

    from sktree_symbolic.solvers import _kernels

    fake = SimpleNamespace(_cache=SimpleNamespace(_cache_path=str(tmp_path)))
    cached = [tmp_path / "_kernels.depth_two_sweep-957.py311.nbi",
              tmp_path / "_kernels.depth_two_sweep-957.py311.1.nbc"]
    other = tmp_path / "_simplex.leaf_step-502.py311.nbi"
    for path in cached + [other]:
        path.write_bytes(b"old")
    assert _kernels.drop_stale_cache(fake)  # no digest yet: whatever is cached is of unknown age
    assert not any(path.exists() for path in cached) and other.exists()
    digest = hashlib.sha256(open(_simplex.__file__, "rb").read()).hexdigest()
    assert (tmp_path / "_kernels.simplex-digest").read_text() == digest
    for path in cached:
        path.write_bytes(b"new")
    assert not _kernels.drop_stale_cache(fake)  # the same leaf LP: kept
    assert all(path.exists() for path in cached)
    (tmp_path / "_kernels.simplex-digest").write_text("an older _simplex.py")
    assert _kernels.drop_stale_cache(fake)
    assert not any(path.exists() for path in cached) and other.exists()



def _saturated_leaves(n=2000, seed=102):
    """A noisy law clipped at -1 and 1 (half of the samples exactly at a bound;
    ``benchmarks/exact_scaling.py``'s family problem 102 of 2000 x 4) and leaves along its first
    feature that add one sample to a leaf: a leaf mostly in the saturated part is fitted
    exactly by the constant, its hundreds of zero residuals tie the dual simplex's ratio test
    at a zero step."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0.1, 0.9, size=(n, 4))
    w = rng.uniform(-1.0, 1.0, size=4)
    w[0] = np.sign(w[0]) * (2.0 + 2.0 * abs(w[0]))
    drive = (X - rng.uniform(0.3, 0.7, size=4)) @ w
    drive = drive + np.sin(rng.uniform(3.0, 8.0) * X[:, 1] + rng.uniform(0, np.pi))
    y = np.clip(drive + rng.normal(0.0, 0.05, size=n), -1.0, 1.0)
    order = np.argsort(X[:, 0])
    pick = np.random.default_rng(0)
    leaves = []
    for _ in range(30):
        t0 = int(pick.integers(300, 1700))
        leaves += [order[:t0], order[:t0], order[:t0 + 1]]
    return np.column_stack([np.ones(n), X]), y[:, None], leaves


def test_degenerate_leaves_are_solved_by_perturbed_costs_not_handed_to_highs(monkeypatch):
    # Without the perturbation (_simplex._perturb) the warm-started dual simplex cycles among
    # zero-step pivots on some of these leaves until its iteration limit, and the leaf goes
    # cold and then to HiGHS (measured: STALL_PIVOTS = 10**9 fails this test).
    Phi, Y, leaves = _saturated_leaves()
    n = Phi.shape[0]
    assert np.mean(np.abs(Y) == 1.0) > 0.5
    args = (Phi, Y, np.full(n, 1 / n), np.ones(1), (-100.0, 100.0), 2e-4, None)
    monkeypatch.setenv(_leaf.LEAF_LP_ENV, "highs")
    ref = _leaf.LeafProblem(*args)
    fast = _leaf.LeafProblem(*args, engine="compiled")
    lp = fast._lps[0]
    steps = []
    for i, samples in enumerate(leaves):
        before = lp.iterations
        c_fast = fast.solve(samples)[0]
        if i % 3 == 2:
            steps.append(lp.iterations - before)
            assert c_fast == pytest.approx(ref.solve(samples)[0], rel=1e-10, abs=1e-13)
    assert lp.n_fallbacks == 0
    # one sample more: a few pivots (measured: median 4, at most 37; the limit is 200 + 50 K)
    assert max(steps) < 60, steps
