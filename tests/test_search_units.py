"""Issue 12 item 1, the searches' part: the tree and coefficients do not depend on the units of y.

Before, the exact search zeroed every coefficient once ``y`` was below about
1e-10 (an absolute zero tolerance in the leaf LP). Now the leaf LP's zero rule
is relative, and the searches see the scaled problem of
:class:`~sktree_symbolic._problem.TreeProblem`.
"""

import numpy as np
import pytest
from brute_force import tree_problem

from sktree_symbolic._leaf import LeafProblem
from sktree_symbolic._tree import leaves_of
from sktree_symbolic.basis import make_basis
from sktree_symbolic.solvers import exact, greedy


def _data():
    rng = np.random.default_rng(21)
    X = rng.uniform(-1, 1, (36, 2))
    y = np.where(X[:, 0] < 0.2, 0.3 + 2.0 * X[:, 1], 1.5 - X[:, 0]) + 0.01 * rng.normal(size=36)
    return X, y


def _leaves_and_coefficients(problem, root):
    """Each leaf's samples and its coefficients in the user's units."""
    lp = problem.leaf_problem()
    out = []
    for leaf in leaves_of(root):
        _, coef = lp.solve(leaf.samples)
        out.append((tuple(np.sort(leaf.samples)), problem.scaling.coef_to_user(coef)))
    return out


@pytest.mark.parametrize("module", [exact, greedy], ids=["exact", "greedy"])
@pytest.mark.parametrize("factor", [1e-12, 1e9])
def test_scaled_targets_give_the_same_tree_and_scaled_coefficients(module, factor):
    X, y = _data()
    # The same problem in other units: the split penalty and the coefficient
    # bound scale with y; the coefficient penalty multiplies |c|, which
    # already does.
    kw = dict(basis="linear", max_depth=2, coef_penalty=1e-3)
    ref_problem = tree_problem(X, y, split_penalty=1e-3, coef_bound=1e3, **kw)
    problem = tree_problem(X, factor * y, split_penalty=factor * 1e-3,
                           coef_bound=factor * 1e3, **kw)
    ref_root, ref = module.solve(ref_problem)
    root, report = module.solve(problem)
    assert report.objective == pytest.approx(ref.objective, rel=1e-7)
    expected = _leaves_and_coefficients(ref_problem, ref_root)
    got = _leaves_and_coefficients(problem, root)
    assert [s for s, _ in got] == [s for s, _ in expected]
    for (_, c), (_, c_ref) in zip(got, expected, strict=True):
        assert np.count_nonzero(c) == np.count_nonzero(c_ref) > 0
        np.testing.assert_allclose(c, factor * c_ref, rtol=1e-6, atol=1e-9 * factor)


def test_leaf_lp_keeps_coefficients_of_tiny_targets():
    # The leaf LP on unscaled data: the zero rule is relative to max |y|, so
    # it no longer zeroes them all (their values are only as good as HiGHS's
    # absolute tolerances on such a problem: accurate ones come from the
    # scaled problem, as above).
    X, y = _data()
    Phi = np.asarray(make_basis("linear").fit(X).transform(X))
    n = len(y)

    def coef(target):
        lp = LeafProblem(Phi, target[:, None], np.full(n, 1 / n), np.ones(1), (-1e3, 1e3), 0.0)
        return lp.solve(np.arange(n))[1]

    tiny, ref = coef(1e-12 * y), coef(y)
    assert np.count_nonzero(tiny) == np.count_nonzero(ref) > 0


def test_paper_problem_keeps_its_optimum_on_the_scaled_problem():
    # Scaled to max |y| = 1 the leaf costs are 75 times smaller, below what
    # HiGHS's absolute tolerances resolve unless the leaf LP rescales its
    # objective: without that, a 3-sample leaf stopped 0.06 % above its
    # optimum and the tree cost 0.1302834 instead of the paper's 0.1302713.
    pytest.importorskip("casadi")
    from sktree_symbolic._problem import Deadline, TreeProblem
    from sktree_symbolic.mpc import generate_dataset, grid_states, isothermal_cstr

    case = isothermal_cstr()
    data = generate_dataset(case.controller, grid_states(case.state_bounds, 50), progress=False)
    X, y = np.asarray(data.X, dtype=float), np.asarray(data.U[:, 0], dtype=float)
    Phi = np.asarray(make_basis("paper").fit(X).transform(X))
    n = len(y)
    problem = TreeProblem.from_user(X, Phi, y[:, None], np.full(n, 1 / n), np.ones(1), 2, 2e-4,
                                    2e-4, (-100.0, 100.0), (-1000.0, 1000.0), Deadline(None))
    _, report = exact.solve(problem)
    assert report.is_optimal
    assert problem.scaling.objective_to_user(report.objective) == pytest.approx(0.1302713,
                                                                                abs=5e-8)
