"""Certificates of sktree_symbolic.verify, each checked against brute force on a fine grid."""

import doctest
import importlib

import numpy as np
import pytest
from sklearn.preprocessing import PolynomialFeatures

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.verify import (
    AffineTreeLaw,
    LinearMPC,
    Polytope,
    QPError,
    check_invariance,
    dcdc_converter,
    double_integrator,
    explicit_mpc,
    max_invariant_set,
    nudge_into_leaf,
    worst_case_error,
)
from sktree_symbolic.verify._highs import solve_program
from sktree_symbolic.verify.law import MilpBuilder, encode_pieces


def _grid(poly, k):
    box = poly.bounding_box()
    axes = [np.linspace(lo, hi, k) for lo, hi in box]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, poly.n)
    return X[np.all(X @ poly.H.T <= poly.h + 1e-12, axis=1)]


def _explicit_law(explicit, X):
    """``u_MPC`` at every row of ``X`` from the critical regions (first region holding the row)."""
    out = np.full(len(X), np.nan)
    for p in explicit.pieces():
        inside = np.isnan(out) & np.all(X @ p.region.H.T <= p.region.h + 1e-9, axis=1)
        out[inside] = X[inside] @ p.C[0] + p.d[0]
    assert not np.isnan(out).any()
    return out


@pytest.fixture(scope="module")
def two_output_tree():
    rng = np.random.default_rng(0)
    X = rng.uniform(-1, 1, (150, 2))
    Y = np.column_stack([np.where(X[:, 0] + 0.5 * X[:, 1] > 0.1, 2 * X[:, 0] - X[:, 1], -X[:, 1]),
                         X[:, 0] * (X[:, 1] > 0)])
    return SymbolicTreeRegressor(max_depth=2, basis="linear", clip_bounds=[(-1, 1), (-0.5, 0.5)],
                                 split_type="oblique", method="greedy").fit(X, Y)


@pytest.fixture(scope="module")
def small_mpc():
    return double_integrator(horizon=3)


@pytest.fixture(scope="module")
def small_explicit(small_mpc):
    return explicit_mpc(small_mpc)


@pytest.fixture(scope="module")
def small_law(small_explicit):
    X = _grid(small_explicit.domain, 25)
    U = _explicit_law(small_explicit, X)
    return SymbolicTreeRegressor(max_depth=2, basis="linear", clip_bounds=(-1, 1),
                                 method="greedy").fit(X, U)


# ------------------------------------------------------------------ the tree
def test_pieces_are_the_tree(two_output_tree):
    """Oblique splits, two clipped outputs: every grid state lies in a piece whose affine
    output is the estimator's prediction, and only in pieces that agree."""
    law = AffineTreeLaw(two_output_tree)
    assert two_output_tree.tree_.is_oblique.any()
    box = Polytope.from_box([(-1, 1), (-1, 1)])
    pieces = law.pieces(box)
    X = _grid(box, 121)
    pred = law.predict(X)
    covered = np.zeros(len(X), dtype=bool)
    for p in pieces:
        inside = np.all(X @ p.region.H.T <= p.region.h + 1e-12, axis=1)
        interior = np.all(X @ p.region.H.T < p.region.h - 1e-9, axis=1)
        agree = np.all(np.abs(X @ p.C.T + p.d - pred) < 1e-9, axis=1)
        assert np.all(agree[interior & (law.leaf_of(X) == p.label[0])])
        covered |= inside & agree
    assert covered.all()


@pytest.mark.parametrize("sign", [1, -1])
@pytest.mark.parametrize("output", [0, 1])
def test_tree_milp_range_against_grid(two_output_tree, sign, output):
    """The hull MILP's max (and min) of each output over the box: never below the grid's,
    above it by at most the grid's resolution times the leaf gains, and attained at its state."""
    law = AffineTreeLaw(two_output_tree)
    box = Polytope.from_box([(-1, 1), (-1, 1)])
    model = MilpBuilder()
    x = model.add(2)
    y, z = encode_pieces(model, x, law.pieces(box))
    sol = solve_program(model.program([(y[output], sign)]))
    assert sol.optimal and sol.bound == pytest.approx(sol.value, abs=1e-9)
    X = _grid(box, 201)
    grid = sign * law.predict(X)[:, output]
    gain = max(np.abs(G[output]).sum() for _, _, G, _ in law.leaves)
    assert grid.max() <= sol.value + 1e-9
    assert sol.value - grid.max() <= gain * 0.01 + 1e-9
    xs = sol.x[x]
    leaf = law.pieces(box)[int(np.argmax(sol.x[z]))].label[0]
    replay = sign * law.predict(nudge_into_leaf(law, xs, leaf))[0, output]
    assert replay == pytest.approx(sol.value, abs=1e-6)


def test_nonaffine_leaves_refused():
    rng = np.random.default_rng(1)
    X = rng.uniform(-1, 1, (60, 2))
    quad = SymbolicTreeRegressor(max_depth=1, basis="polynomial", method="greedy").fit(X, X[:, 0] ** 2)
    with pytest.raises(ValueError, match=r"basis function 'x0\*\*2', which is not affine"):
        AffineTreeLaw(quad)
    sk = SymbolicTreeRegressor(max_depth=1, basis=PolynomialFeatures(1), method="greedy").fit(X, X[:, 0])
    with pytest.raises(ValueError, match="has no symbolic expressions"):
        AffineTreeLaw(sk)
    lin = SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy").fit(X, X[:, 0])
    with pytest.raises(ValueError, match="the MPC has 2 states and 1 inputs"):
        worst_case_error(SymbolicTreeRegressor(basis="linear", method="greedy").fit(X, np.c_[X, X]),
                         double_integrator(horizon=2))
    AffineTreeLaw(lin)  # an affine law is accepted


# ------------------------------------------------------------------- the MPC
def test_linear_mpc_is_the_casadi_case():
    """The condensed QP on HiGHS gives the CasADi/IPOPT double integrator's law."""
    pytest.importorskip("casadi")
    from sktree_symbolic.mpc import double_integrator as casadi_case

    case = casadi_case()
    mpc = double_integrator()
    for x in ([-4.0, 2.0], [3.0, 1.0], [1.0, -2.5], [4.9, -3.0], [0.05, -0.02]):
        assert mpc.control(x) == pytest.approx(case.controller(np.array(x)), abs=1e-6)
    with pytest.raises(QPError, match="outside the MPC's feasible set"):
        mpc.control([5.0, 5.0])


def test_feasible_set_and_terminal_set():
    """The feasible set's vertices are feasible and states just outside are not; the LQR's
    maximal invariant set keeps the LQR loop inside the constraints, and states just outside
    it leave them."""
    mpc = dcdc_converter()
    K = mpc.feasible_set()
    for v in K.vertices():
        mpc.solve(v)
        for a, b in zip(K.H, K.h, strict=True):
            if abs(a @ v - b) < 1e-9:
                out = v + 1e-5 * a / np.linalg.norm(a)
                if mpc.state_constraints.contains(out, 0):
                    with pytest.raises(QPError):
                        mpc.solve(out)
    Xf = mpc.terminal_set
    X, U = mpc.state_constraints, mpc.input_constraints

    def lqr_run(x, steps=300):
        for _ in range(steps):
            u = mpc.u_ref - mpc.K @ (x - mpc.x_ref)
            if not (X.contains(x, 1e-12) and U.contains(u, 1e-12)):
                return False
            x = mpc.A @ x + mpc.B @ u
        return True

    for v in Xf.vertices():
        assert lqr_run(v)
        centre = Xf.chebyshev()[0]
        assert not lqr_run(centre + (1 + 1e-4) * (v - centre))


def test_max_invariant_set_of_a_rotation():
    """x+ = 0.9 R x (R a 45-degree rotation) within |x_i| <= 1: a grid state is in the set exactly
    when its simulated orbit keeps the constraints (the corners do not: they map outside)."""
    c = np.cos(np.pi / 4)
    A = 0.9 * np.array([[c, -c], [c, c]])
    inv = max_invariant_set(A, Polytope.from_box([(-1, 1), (-1, 1)]))
    assert not inv.contains([1.0, 1.0])
    X = _grid(Polytope.from_box([(-1, 1), (-1, 1)]), 81)
    ok, Y = np.ones(len(X), dtype=bool), X.copy()
    for _ in range(60):
        Y = Y @ A.T
        ok &= np.all(np.abs(Y) <= 1 + 1e-12, axis=1)
    slack = (X @ inv.H.T - inv.h).max(axis=1)
    assert np.all(ok[slack <= 0])  # invariant and admissible
    assert np.all(slack[ok] <= 1e-9)  # maximal


def test_explicit_cover(small_mpc, small_explicit):
    """The critical regions tile the feasible set (areas add up) and give the QP's law."""
    ex = small_explicit
    assert ex.max_uncovered_radius < 1e-6
    assert sum(r.region.volume() for r in ex.regions) == pytest.approx(ex.domain.volume(), rel=1e-9)
    for x in _grid(ex.domain, 15):
        assert ex.control(x) == pytest.approx(small_mpc.control(x), abs=1e-6)
    M = ex.multiplier_bounds()
    assert np.all(M >= 0) and np.all(np.isfinite(M))


# -------------------------------------------------------------- certificates
def test_worst_case_error_against_grid(small_mpc, small_explicit, small_law):
    """Exact worst case: both MILPs (hull, KKT) agree with the LPs, a fine grid never exceeds it, and the
    returned state replays (tree predict vs the MPC's QP at that state) to the value."""
    cert = worst_case_error(small_law, small_mpc, explicit=small_explicit)
    milp = worst_case_error(small_law, small_mpc, explicit=small_explicit, method="milp")
    kkt = worst_case_error(small_law, small_mpc, explicit=small_explicit, method="kkt")
    assert cert.gap == 0.0
    assert milp.value == pytest.approx(cert.value, abs=1e-7)
    assert kkt.value == pytest.approx(cert.value, abs=1e-7)
    assert kkt.per_output == pytest.approx(cert.per_output, abs=1e-7)
    X = _grid(small_explicit.domain, 301)
    err = np.abs(small_law.predict(X) - _explicit_law(small_explicit, X))
    assert err.max() <= cert.value + 1e-9
    assert cert.value - err.max() < 0.05  # the grid's step is 0.033 and the gains are about 1
    x = nudge_into_leaf(small_law, cert.state, cert.leaf)
    replay = small_law.predict(x[None])[0] - small_mpc.control(x)[0]
    assert cert.direction * replay == pytest.approx(cert.value, abs=1e-6)
    assert cert.per_output[0, 1] == pytest.approx(cert.value) or cert.per_output[0, 0] == -cert.value


def test_worst_case_error_on_a_polytope(small_mpc, small_law):
    """Over a given polytope: the cover of its feasible part, the grid below the value."""
    box = Polytope.from_box([(-1, 2), (-1, 1)])
    ex = explicit_mpc(small_mpc, box)
    cert = worst_case_error(small_law, small_mpc, explicit=ex)
    assert box.contains(cert.state)
    X = _grid(box, 201)
    err = np.abs(small_law.predict(X) - _explicit_law(ex, X))
    assert err.max() <= cert.value + 1e-9
    x = nudge_into_leaf(small_law, cert.state, cert.leaf)
    assert abs(small_law.predict(x[None])[0] - small_mpc.control(x)[0]) == pytest.approx(cert.value, abs=1e-6)


@pytest.fixture(scope="module")
def saturated_lqr():
    """A tree law that is the saturated LQR of the double integrator (one leaf, clipped)."""
    mpc = double_integrator(horizon=2)
    rng = np.random.default_rng(3)
    X = rng.uniform(-3, 3, (200, 2))
    U = np.clip(-(X @ mpc.K.T)[:, 0], -1, 1)
    law = SymbolicTreeRegressor(max_depth=1, basis="linear", clip_bounds=(-1, 1), coef_penalty=0.0,
                                split_penalty=1.0, method="greedy").fit(X, U)
    return mpc, law


def test_invariance_certified_and_refuted(saturated_lqr):
    """The LQR's maximal invariant set is invariant for the saturated LQR tree; with the leaf's
    gain scaled by 1.5 it is not, and the counterexample leaves the set in simulation."""
    mpc, law = saturated_lqr
    inv = mpc.lqr_invariant_set()
    cert = check_invariance(law, mpc.A, mpc.B, inv, state_constraints=mpc.state_constraints, tol=1e-7)
    assert cert.invariant and cert.states_ok
    X = _grid(inv, 101)
    step = X @ mpc.A.T + law.predict(X)[:, None] @ mpc.B.T
    assert np.all(step @ inv.H.T <= inv.h + 1e-9)
    bad = AffineTreeLaw(law).scaled_leaf(0, 1.5)
    refuted = check_invariance(bad, mpc.A, mpc.B, inv, tol=1e-7)
    assert not refuted.invariant
    x = nudge_into_leaf(bad, refuted.counterexample, refuted.leaf)
    nxt = mpc.A @ x + mpc.B @ bad.predict(x[None])
    i = refuted.facet
    distance = (inv.H[i] @ nxt - inv.h[i]) / np.linalg.norm(inv.H[i])
    assert distance == pytest.approx(refuted.violations[i], abs=1e-6)
    assert not inv.contains(nxt, 1e-9)


def test_invariance_violations_against_grid(small_law):
    """Each facet's certified violation bounds the grid's and is attained at its state."""
    mpc = double_integrator(horizon=3)
    box = Polytope.from_box([(-2, 2), (-2, 2)])
    cert = check_invariance(small_law, mpc.A, mpc.B, box)
    X = _grid(box, 201)
    nxt = X @ mpc.A.T + small_law.predict(X)[:, None] @ mpc.B.T
    grid = ((nxt @ box.H.T - box.h) / np.linalg.norm(box.H, axis=1)).max(axis=0)
    assert np.all(grid <= cert.violations + 1e-9)
    assert np.all(cert.violations - grid < 0.1)
    assert not cert.invariant
    x = nudge_into_leaf(small_law, cert.counterexample, cert.leaf)
    x1 = mpc.A @ x + mpc.B @ small_law.predict(x[None])
    i = cert.facet
    assert box.H[i] @ x1 - box.h[i] == pytest.approx(cert.violations[i], abs=1e-6)


@pytest.mark.parametrize("name", ["cases", "mpc", "polytope"])
def test_docstring_examples(name):
    module = importlib.import_module(f"sktree_symbolic.verify.{name}")
    assert doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE).failed == 0


# ------------------------------------------------------- region of attraction
@pytest.fixture(scope="module")
def contractive_core(saturated_lqr):
    from sktree_symbolic.verify.region import contractive_set

    mpc, law = saturated_lqr
    X, U = mpc.state_constraints, mpc.input_constraints
    Acl = mpc.A - mpc.B @ mpc.K
    C = Polytope(np.vstack([X.H, -U.H @ mpc.K]), np.concatenate([X.h, U.h]))
    return contractive_set(Acl, C, 0.9)


def test_contraction_certified_and_refuted(saturated_lqr, contractive_core):
    """V(x+) <= 0.9 V(x) on the contractive set of the saturated LQR tree, checked on a grid; with
    the gain scaled by 1.5 the certificate fails and its counterexample fails in simulation."""
    from sktree_symbolic.verify.region import check_contraction, closed_loop_equilibrium, gauge

    mpc, law = saturated_lqr
    S = contractive_core
    (centre, _), = closed_loop_equilibrium(law, mpc.A, mpc.B, mpc.state_constraints)
    assert centre == pytest.approx([0.0, 0.0], abs=1e-12)
    cert = check_contraction(law, mpc.A, mpc.B, S, centre, 0.9, state_constraints=mpc.state_constraints,
                             tol=1e-7)
    assert cert.certified and cert.states_ok
    X = _grid(S, 101)
    nxt = X @ mpc.A.T + law.predict(X)[:, None] @ mpc.B.T
    assert np.all(gauge(S, centre, nxt) <= 0.9 * gauge(S, centre, X) + 1e-9)
    bad = AffineTreeLaw(law).scaled_leaf(0, 1.5)
    refuted = check_contraction(bad, mpc.A, mpc.B, S, centre, 0.9)
    assert not refuted.certified
    x = nudge_into_leaf(bad, refuted.counterexample, refuted.leaf)
    x1 = mpc.A @ x + mpc.B @ bad.predict(x[None])
    excess = gauge(S, centre, x1)[0] - 0.9 * gauge(S, centre, x)[0]
    assert excess == pytest.approx(refuted.margins.max(), abs=1e-6) and excess > 0
    # the grid never beats the certified margins
    nbad = X @ mpc.A.T + bad.predict(X)[:, None] @ mpc.B.T
    assert np.max(gauge(S, centre, nbad) - 0.9 * gauge(S, centre, X)) <= refuted.margins.max() + 1e-9


def test_backward_reachable_states_reach_the_core(saturated_lqr, contractive_core):
    """Every state sampled from a backward-reachable polytope of step k keeps the constraints and
    is in the core after k steps of the simulated closed loop."""
    from sktree_symbolic.verify.region import backward_reachable, certify_region

    mpc, law = saturated_lqr
    core = certify_region(law, mpc.A, mpc.B, contractive_core, np.zeros(2), 0.9, mpc.state_constraints)
    assert core is not None and core.certificate.certified
    union = backward_reachable(law, mpc.A, mpc.B, core.region, mpc.state_constraints, steps=3)
    assert union.polytopes and union.complete
    rng = np.random.default_rng(0)
    for P, k in zip(union.polytopes, union.steps, strict=True):
        box = P.bounding_box()
        Z = rng.uniform(box[:, 0], box[:, 1], (200, 2))
        Z = Z[np.all(Z @ P.H.T <= P.h, axis=1)]
        for _ in range(k):
            assert np.all(np.abs(Z) <= 5 + 1e-9)
            Z = Z @ mpc.A.T + law.predict(Z)[:, None] @ mpc.B.T
        assert np.all(Z @ core.region.H.T <= core.region.h + 1e-9)


def test_bad_inputs_get_clear_errors(small_mpc, small_law):
    with pytest.raises(ValueError, match="R must be positive definite"):
        LinearMPC([[1.0]], [[1.0]], [[1.0]], [[0.0]], horizon=2, state_constraints=[(-1, 1)],
                  input_constraints=[(-1, 1)])
    with pytest.raises(ValueError, match="is not a steady state"):
        LinearMPC([[1.0]], [[1.0]], [[1.0]], [[1.0]], horizon=2, state_constraints=[(-1, 1)],
                  input_constraints=[(-1, 1)], x_ref=[0.5], u_ref=[0.5])
    with pytest.raises(ValueError, match="horizon must be a positive integer"):
        LinearMPC([[1.0]], [[1.0]], [[1.0]], [[1.0]], horizon=0, state_constraints=[(-1, 1)],
                  input_constraints=[(-1, 1)])
    with pytest.raises(ValueError, match="method must be 'enumerate', 'milp' or 'kkt'"):
        worst_case_error(small_law, small_mpc, method="bnb")
    with pytest.raises(TimeoutError, match="time limit of 1e-09 s"):
        explicit_mpc(small_mpc, time_limit=1e-9)
    with pytest.raises(TimeoutError, match="time limit of 1e-09 s"):
        worst_case_error(small_law, small_mpc, time_limit=1e-9)
    half_plane = Polytope([[1.0, 0.0]], [1.0])
    with pytest.raises(ValueError, match="check_invariance: the region .* is not bounded"):
        check_invariance(small_law, small_mpc.A, small_mpc.B, half_plane)
    empty = Polytope([[1.0, 0.0], [-1.0, 0.0]], [-1.0, -1.0])
    with pytest.raises(ValueError, match="check_invariance: the region .* is empty"):
        check_invariance(small_law, small_mpc.A, small_mpc.B, empty)


def test_round_off_rows_are_cleaned():
    """A row 1e-17 x0 <= -2e-17 (round-off) is dropped, not normalised into x0 <= -2; 0 x <= -1
    (a real contradiction) stays."""
    box = Polytope.from_box([(0, 1), (0, 1)])
    P = Polytope(np.vstack([box.H, [[1e-17, 0.0]]]), np.concatenate([box.h, [-2e-17]]))
    assert P.cleaned().H.shape == (4, 2)
    assert P.minimal().volume() == pytest.approx(1.0)
    R = Polytope([[0.0, 0.0], [1.0, 0.0]], [-1.0, 1.0]).cleaned()
    assert R.is_empty()


def test_two_inputs_worst_case_error_against_grid():
    """Two inputs, a two-output tree: each input's error is certified and the grid agrees."""
    mpc = LinearMPC([[1.0, 0.5], [0.0, 1.0]], [[1.0, 0.0], [0.0, 0.5]], np.eye(2), np.eye(2), horizon=2,
                    state_constraints=[(-3, 3), (-3, 3)], input_constraints=[(-1, 1), (-1, 1)])
    ex = explicit_mpc(mpc)
    X = _grid(ex.domain, 21)
    U = np.array([ex.control(x) for x in X])
    law = SymbolicTreeRegressor(max_depth=1, basis="linear", clip_bounds=(-1, 1), method="greedy").fit(X, U)
    cert = worst_case_error(law, mpc, explicit=ex)
    G = _grid(ex.domain, 121)
    UG = np.array([ex.control(x) for x in G])
    err = law.predict(G) - UG
    for o in range(2):
        assert cert.per_output[o, 1] >= err[:, o].max() - 1e-9
        assert cert.per_output[o, 0] <= err[:, o].min() + 1e-9
    assert cert.value == pytest.approx(np.abs(cert.per_output).max())
    x = nudge_into_leaf(law, cert.state, cert.leaf)
    replay = (law.predict(x[None])[0] - mpc.control(x))[cert.output]
    assert cert.direction * replay == pytest.approx(cert.value, abs=1e-6)


def test_certificates_solve_after_a_milp_fit_in_the_same_process():
    # HiGHS keeps one thread pool per process: a program whose "threads" differs from
    # it is refused (status "Not Set"), as the certificates' LPs were after a MILP fit.
    from sktree_symbolic import SymbolicTreeRegressor
    from sktree_symbolic.verify.polytope import Polytope

    X = np.linspace(0, 1, 12).reshape(-1, 1)
    SymbolicTreeRegressor(method="milp", max_depth=1, basis="linear", n_jobs=2).fit(X, X[:, 0])
    box = Polytope.from_box([[0.0, 2.0], [-1.0, 3.0]])
    value, where = box.support(np.array([1.0, 1.0]))
    assert value == pytest.approx(5.0) and where.tolist() == [2.0, 3.0]
