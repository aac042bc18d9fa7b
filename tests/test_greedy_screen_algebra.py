"""The absolute-error proxy's linear algebra (solvers/_screen.py): prefix sums in place,
ridge solves by Cholesky factors, Grams as symmetric rank updates; the same values as the
plain numpy formulas they replaced, and an empty leaf needs no LP model (_leaf.py)."""

import numpy as np
import pytest

from sktree_symbolic import _leaf
from sktree_symbolic.solvers import _screen


def _grams(m, n, K, seed=0):
    rng = np.random.default_rng(seed)
    P = rng.standard_normal((n, K))
    a = rng.uniform(0.1, 2.0, (m, n))
    return P, a, rng.standard_normal((m, n))


def test_prefix_sums_are_numpys_cumsum_bit_for_bit():
    rng = np.random.default_rng(1)
    blocks = [rng.standard_normal((2, 7, 7)) * 10.0 ** rng.integers(-8, 8) for _ in range(9)]
    assert np.array_equal(_screen._prefix_sums(blocks), np.cumsum(np.stack(blocks), axis=0))


def test_ridge_solves_match_the_lu_solve():
    P, a, _ = _grams(6, 40, 12)
    A = np.einsum("mn,nk,nl->mkl", a, P, P)
    b = np.random.default_rng(2).standard_normal((6, 12))
    rho = np.full(6, 1e-6)
    expected = np.linalg.solve(A + rho[:, None, None] * np.eye(12), b[:, :, None])[:, :, 0]
    np.testing.assert_allclose(_screen._ridge_solve(A, b, rho), expected, rtol=1e-10, atol=1e-12)
    # Only the upper triangle is read when asked: a lower one of garbage changes nothing.
    garbage = A + np.tril(np.full((12, 12), 7.0), -1)
    np.testing.assert_allclose(_screen._ridge_solve(garbage, b, rho, upper_only=True), expected,
                               rtol=1e-10, atol=1e-12)


def test_a_matrix_without_a_cholesky_factor_is_solved_by_lu():
    A = -np.eye(4)[None] * 3.0  # negative definite: no Cholesky factor
    b = np.ones((1, 4))
    np.testing.assert_allclose(_screen._ridge_solve(A, b, np.zeros(1)), -b / 3.0)


def test_batched_fits_match_the_matrix_product_formula():
    P, a, z = _grams(5, 60, 9, seed=3)
    A = np.matmul(np.swapaxes(a[:, :, None] * P[None, :, :], 1, 2), P)
    rho = 1e-9 * np.trace(A, axis1=1, axis2=2) / 9
    expected = np.linalg.solve(A + rho[:, None, None] * np.eye(9), (z @ P)[:, :, None])[:, :, 0]
    np.testing.assert_allclose(_screen._batched_fits(P, a, z, 1e-9), expected, rtol=1e-9, atol=1e-12)


def test_an_empty_leaf_is_zero_without_building_a_model():
    rng = np.random.default_rng(4)
    Phi, Y = rng.standard_normal((30, 5)), rng.standard_normal((30, 1))
    Phi[0] = 0.0  # its prediction is 0, outside the bounds below
    w = np.full(30, 1 / 30)
    lp = _leaf.LeafProblem(Phi, Y, w, np.ones(1), (-10.0, 10.0), 1e-3)
    cost, coef = lp.solve(np.zeros(0, dtype=int))
    assert cost == 0.0 and not coef.any() and lp._models is None
    assert lp.solve(np.arange(10))[0] > 0 and lp._models is not None  # built at the first LP
    # With prediction bounds the empty LP is still solved (an infeasible bound shows there).
    bounded = _leaf.LeafProblem(Phi, Y, w, np.ones(1), (-10.0, 10.0), 1e-3, prediction_bounds=(1.0, 2.0))
    with pytest.raises(ValueError, match="no solution"):
        bounded.solve(np.zeros(0, dtype=int))
