"""The presets: equilibria, right-hand sides against the formulas, stiffness, MPC settings."""

import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic.mpc import double_integrator, exothermic_cstr, van_de_vusse_cstr  # noqa: E402

XE = np.array([0.2632, 0.6519])


def exo_rhs(x, u):
    theta, k, M, xf, xc, alpha = 20.0, 300.0, 5.0, 0.3947, 0.3816, 0.117
    r = k * x[0] * np.exp(-M / x[1])
    return np.array([(1 - x[0]) / theta - r, (xf - x[1]) / theta + r - alpha * u * (x[1] - xc)])


def test_double_integrator_preset():
    case = double_integrator()
    mpc = case.controller
    assert case.system.is_discrete and case.system.sampling_period == 1.0
    np.testing.assert_array_equal(case.state_bounds, [[-5, 5], [-5, 5]])
    np.testing.assert_array_equal(case.system.input_bounds, [[-1, 1]])
    assert mpc.horizon - 1 == 5  # five moves
    np.testing.assert_array_equal(mpc.stage_weight, np.eye(2))
    np.testing.assert_array_equal(mpc.input_weight, [[1.0]])
    A, B = mpc.linearization()
    np.testing.assert_array_equal(A, [[1, 1], [0, 1]])
    np.testing.assert_array_equal(B, [[1], [0.5]])


@pytest.mark.filterwarnings("ignore:The iteration is not making good progress")
def test_exothermic_cstr_equilibrium_is_0_7583_not_0_7853():
    from scipy.optimize import fsolve

    case = exothermic_cstr()
    # the preset's dynamics are the formulas
    for x, u in ([XE, 0.7583], [[0.1, 0.5], 1.7], [[0.4, 0.8], 0.0]):
        np.testing.assert_allclose(case.system.evaluate(x, [u]), exo_rhs(np.array(x), u), rtol=1e-13)
    # u_e = 0.7583 makes x_e an equilibrium to the four digits given ...
    assert np.abs(exo_rhs(XE, 0.7583)).max() < 1e-5
    x_eq = fsolve(lambda x: exo_rhs(x, 0.7583), XE, xtol=1e-12)
    assert np.abs(x_eq - XE).max() < 2e-4
    # ... and the often quoted 0.7853 does not: dx2/dt = -8.5e-4, and its equilibrium is far away
    assert exo_rhs(XE, 0.7853)[1] == pytest.approx(-8.47e-4, rel=1e-2)
    x_bad = fsolve(lambda x: exo_rhs(x, 0.7853), XE, xtol=1e-12)
    assert np.abs(x_bad - XE).max() > 0.02
    # open-loop unstable at the set point
    A, _ = case.controller.linearization()
    assert np.abs(np.linalg.eigvals(A)).max() > 1.0
    mpc = case.controller
    np.testing.assert_array_equal(case.setpoint, XE)
    np.testing.assert_allclose(mpc.input_setpoint, [0.7583])
    np.testing.assert_allclose(case.state_bounds, np.column_stack([XE - 0.2, XE + 0.2]))
    assert (mpc.step, mpc.horizon - 1) == (2.0, 10)
    np.testing.assert_allclose(mpc.input_weight, [[1e-4]])


def vdv_rhs(x, u):
    Ca, Cb, TR, TK = x
    F, Q = u
    T = TR + 273.15
    k1 = k2 = 1.287e12 * np.exp(-9758.3 / T)
    k3 = 9.043e9 * np.exp(-8560.0 / T)
    rho, Cp, Cpk, AR, VR, mk, Tin, Kw, CA0 = 0.9342, 3.01, 2.0, 0.215, 10.01, 5.0, 130.0, 4032.0, 5.1
    return np.array([
        F * (CA0 - Ca) - k1 * Ca - k3 * Ca ** 2,
        -F * Cb + k1 * Ca - k2 * Cb,
        (k1 * Ca * 4.2 + k2 * Cb * -11.0 + k3 * Ca ** 2 * -41.85) / (-rho * Cp) + F * (Tin - TR)
        + Kw * AR * (TK - TR) / (rho * Cp * VR),
        (Q + Kw * AR * (TR - TK)) / (mk * Cpk),
    ])


def test_van_de_vusse_rhs_matches_the_formulas():
    case = van_de_vusse_cstr()
    x0 = np.array([0.8, 0.5, 134.14, 130.0])
    np.testing.assert_array_equal(case.x0, x0)
    np.testing.assert_array_equal(case.u_prev0, [5.0, 0.0])
    for u in ([5.0, 0.0], [60.0, -4000.0], [100.0, -8500.0]):
        np.testing.assert_allclose(case.system.evaluate(x0, u), vdv_rhs(x0, u), rtol=1e-12)
    # the stiffness the issue quotes: eigenvalues near x0 down to about -120 1/h
    import casadi as ca

    x, u = ca.SX.sym("x", 4), ca.SX.sym("u", 2)
    jac = ca.Function("jac_x", [x, u], [ca.jacobian(case.system.rhs(x, u), x)])
    eig = np.linalg.eigvals(np.asarray(jac(x0, [5.0, 0.0])))
    assert -125 < eig.real.min() < -115 and eig.real.max() < 0
    mpc = case.controller
    assert mpc.previous_input and mpc.n_law_inputs == 6 and mpc.horizon - 1 == 20 and mpc.step == 0.005
    np.testing.assert_allclose(np.diag(mpc.move_weight), [0.1 / 100 ** 2, 1e-3 / 2000 ** 2])


def test_van_de_vusse_integrator_is_accurate_at_the_sampling_period():
    from scipy.integrate import solve_ivp

    case = van_de_vusse_cstr()
    F = case.controller.model_step()
    rng = np.random.default_rng(0)
    box = case.initial_box
    starts = [case.x0] + [rng.uniform(box[:, 0], box[:, 1]) for _ in range(3)]
    for x0 in starts:
        for u in ([5.0, 0.0], [20.0, -2000.0]):
            ref = solve_ivp(lambda t, s, u=u: vdv_rhs(s, u), (0, 0.005), x0, method="Radau",
                            rtol=1e-12, atol=1e-12).y[:, -1]
            step = np.asarray(F(x0, u)).ravel()
            np.testing.assert_allclose(step, ref, rtol=1e-6, atol=0)


def test_presets_solve_from_their_initial_state():
    for make in (double_integrator, exothermic_cstr, van_de_vusse_cstr):
        case = make()
        res = case.controller.solve(case.x0, case.u_prev0)
        assert res.success and res.constraint_status == "satisfied", case.name
        lo, hi = case.system.input_bounds[:, 0], case.system.input_bounds[:, 1]
        assert np.all((res.u0 >= lo) & (res.u0 <= hi))
