"""The interval certificate of a sampled nonlinear closed loop (exothermic CSTR)."""

import numpy as np
import pytest
import scipy.linalg as sl
import sympy

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.verify.nonlinear import (
    _Dynamics,
    _image_affine,
    _law_affine,
    _law_interval,
    certify_invariant_box,
    exothermic_cstr_rhs,
    largest_invariant_box,
    simulate_sampled,
)

XE = np.array([0.2632, 0.6519])
UE = 0.7583
PERIOD = 2.0


@pytest.fixture(scope="module")
def cstr_law():
    """A clipped affine tree fitted to the LQR of the CSTR's sampled linearisation."""
    f, x, u = exothermic_cstr_rhs()
    J = sympy.lambdify(x + u, sympy.Matrix(f).jacobian(x + u))
    M = np.array(J(*XE, UE), dtype=float)
    Z = sl.expm(np.block([[M], [np.zeros((1, 3))]]) * PERIOD)
    Ad, Bd = Z[:2, :2], Z[:2, 2:]
    P = sl.solve_discrete_are(Ad, Bd, np.eye(2), 1e-4 * np.eye(1))
    K = np.linalg.solve(1e-4 * np.eye(1) + Bd.T @ P @ Bd, Bd.T @ P @ Ad)
    X = XE + np.random.default_rng(0).uniform(-0.2, 0.2, (300, 2))
    U = np.clip(UE - (X - XE) @ K.T, 0, 2)[:, 0]
    law = SymbolicTreeRegressor(max_depth=1, basis="linear", clip_bounds=(0, 2), method="greedy").fit(X, U)
    return law, f, x, u


def test_cstr_rhs_is_the_case_study():
    from sktree_symbolic.mpc import exothermic_cstr

    f, x, u = exothermic_cstr_rhs()
    fn = sympy.lambdify(x + u, f)
    system = exothermic_cstr().system
    for state, inp in [(XE, [UE]), ([0.2, 0.7], [1.5]), ([0.4, 0.5], [0.0])]:
        np.testing.assert_allclose(fn(*state, *inp), np.ravel(system.evaluate(state, inp)), rtol=1e-12)


def test_one_step_enclosure_holds_the_simulated_states(cstr_law):
    """Each sub-box's image encloses the simulated successors of 200 of its states (RK4, 64 substeps,
    whose own error is far below the enclosure's slack); the input interval holds the law's values."""
    law, f, x, u = cstr_law
    rng = np.random.default_rng(1)
    lo = XE + rng.uniform(-0.05, 0.045, (20, 2))
    hi = lo + rng.uniform(0.001, 0.005, (20, 2))
    ulo, uhi = _law_interval(law, lo, hi)
    ilo, ihi = _image_affine(_Dynamics(f, x, u), lo, hi, *_law_affine(law, lo, hi), PERIOD, 8)
    assert not np.isnan(ilo).any()
    for k in range(len(lo)):
        S = rng.uniform(lo[k], hi[k], (200, 2))
        S[:4] = [lo[k], hi[k], [lo[k, 0], hi[k, 1]], [hi[k, 0], lo[k, 1]]]
        us = np.clip(law.predict(S), 0, 2)
        assert np.all((us >= ulo[k, 0]) & (us <= uhi[k, 0]))
        nxt = simulate_sampled(law, f, x, u, S, PERIOD)
        assert np.all((nxt >= ilo[k]) & (nxt <= ihi[k]))
    # and the enclosure is not vacuous: a few times the simulated spread at most
    assert np.max(ihi - ilo) < 0.5


def test_invariant_box_certified_and_refuted(cstr_law):
    """The box x_e +- 0.02 certifies and no one of 2000 states sampled in it leaves it in simulation;
    x_e +- 0.05 is refuted with a state that simulation maps out of the box."""
    law, f, x, u = cstr_law
    box = np.column_stack([XE - 0.02, XE + 0.02])
    cert = certify_invariant_box(law, f, x, u, box, PERIOD)
    assert cert.certified and cert.counterexample is None
    S = np.random.default_rng(2).uniform(box[:, 0], box[:, 1], (2000, 2))
    nxt = simulate_sampled(law, f, x, u, S, PERIOD)
    assert np.all((nxt >= box[:, 0]) & (nxt <= box[:, 1]))
    wide = np.column_stack([XE - 0.05, XE + 0.05])
    bad = certify_invariant_box(law, f, x, u, wide, PERIOD)
    assert not bad.certified
    assert np.all((bad.counterexample >= wide[:, 0]) & (bad.counterexample <= wide[:, 1]))
    out = simulate_sampled(law, f, x, u, bad.counterexample[None], PERIOD)[0]
    assert np.any((out < wide[:, 0]) | (out > wide[:, 1]))


def test_largest_box_and_bad_inputs(cstr_law):
    law, f, x, u = cstr_law
    s, cert, failed = largest_invariant_box(law, f, x, u, XE, [0.2, 0.2], PERIOD, steps=5)
    assert cert.certified and failed is not None and not failed.certified
    assert 0.02 / 0.2 <= s < 0.05 / 0.2 + 1e-12
    with pytest.raises(ValueError, match=r"box must be finite .* of shape \(2, 2\)"):
        certify_invariant_box(law, f, x, u, [[0.3, 0.2], [0.6, 0.7]], PERIOD)
    with pytest.raises(ValueError, match="period must be positive"):
        certify_invariant_box(law, f, x, u, [[0.2, 0.3], [0.6, 0.7]], 0.0)


def test_parallelotope_shape(cstr_law):
    """shape = I (z = x - x_e) certifies the box too, and 2000 sampled states stay in it; the square
    rotated by 0.5 rad is refuted, with a state (in x) that simulation maps out of it (in z)."""
    law, f, x, u = cstr_law
    z = np.array([[-0.02, 0.02], [-0.02, 0.02]])
    same = certify_invariant_box(law, f, x, u, z, PERIOD, shape=np.eye(2), origin=XE)
    assert same.certified
    Z = np.random.default_rng(3).uniform(-0.02, 0.02, (2000, 2))
    assert np.all(np.abs(simulate_sampled(law, f, x, u, XE + Z, PERIOD) - XE) <= 0.02)
    V = np.array([[np.cos(0.5), -np.sin(0.5)], [np.sin(0.5), np.cos(0.5)]])
    cert = certify_invariant_box(law, f, x, u, z / 2, PERIOD, shape=V, origin=XE)
    assert not cert.certified
    start = (cert.counterexample - XE) @ V  # V orthogonal: z = V' (x - x_e)
    nxt = (simulate_sampled(law, f, x, u, cert.counterexample[None], PERIOD)[0] - XE) @ V
    assert np.all(np.abs(start) <= 0.01) and np.any(np.abs(nxt) > 0.01)
    with pytest.raises(ValueError, match="shape must be an invertible"):
        certify_invariant_box(law, f, x, u, z, PERIOD, shape=np.zeros((2, 2)), origin=XE)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_law_affine_form_holds_the_law(sign):
    """The affine form of the law on a box (oblique split, one coefficient of either sign) holds
    ``predict`` at 300 states of each of 300 boxes, corners included."""
    rng = np.random.default_rng(0)
    X = rng.uniform(0, 1, (300, 2))
    test = X[:, 0] + sign * X[:, 1] > (1 if sign > 0 else 0)
    y = np.where(test, 3 * X[:, 0] - X[:, 1], -2 * X[:, 1] + 0.5)
    law = SymbolicTreeRegressor(max_depth=1, basis="linear", split_type="oblique", method="greedy",
                                clip_bounds=(-1.2, 2.5)).fit(X, y)
    lo = rng.uniform(0, 0.95, (300, 2))
    hi = lo + rng.uniform(0.001, 0.05, (300, 2))
    b, Gu, w = _law_affine(law, lo, hi)
    tied = 0
    for k in range(len(lo)):
        S = rng.uniform(lo[k], hi[k], (300, 2))
        S[:4] = [lo[k], hi[k], [lo[k, 0], hi[k, 1]], [hi[k, 0], lo[k, 1]]]
        eps = (S - 0.5 * (lo[k] + hi[k])) / (0.5 * (hi[k] - lo[k]))
        assert np.all(np.abs(law.predict(S) - (b[k, 0] + eps @ Gu[k, 0])) <= w[k, 0] + 1e-12)
        tied += bool(np.any(Gu[k, 0] != 0))
    assert tied > 200  # most boxes lie in one leaf, clip inactive: the input follows the state
