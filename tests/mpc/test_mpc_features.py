"""The generic MPC features: discrete models, substeps, tracking cost, DARE, u_prev, soft bounds, metrics."""

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from sktree_symbolic.mpc import (  # noqa: E402
    NonlinearMPC,
    NonlinearSystem,
    PolicyError,
    closed_loop_loss,
    double_integrator,
    evaluate_closed_loop,
    generate_dataset,
    simulate_closed_loop,
)

A = np.array([[1.0, 1.0], [0.0, 1.0]])
B = np.array([[1.0], [0.5]])


@pytest.fixture(scope="module")
def di():
    return double_integrator()


def scalar_system(**kwargs):
    """x+ = x + u, |x| <= 10, |u| <= 5, sampling period 1."""
    return NonlinearSystem(lambda x, u: [x[0] + u[0]], [(-10, 10)], [(-5, 5)], setpoint=0.0,
                           sampling_period=1.0, **kwargs)


# ------------------------------------------------------------ discrete-time models
def test_discrete_model_step_is_A_x_plus_B_u(di):
    rng = np.random.default_rng(0)
    F = di.controller.model_step()
    for _ in range(5):
        x, u = rng.uniform(-5, 5, 2), rng.uniform(-1, 1, 1)
        np.testing.assert_allclose(di.system.evaluate(x, u), A @ x + B @ u, rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.asarray(F(x, u)).ravel(), A @ x + B @ u, rtol=0, atol=1e-14)
    # the MPC's prediction is the model's: x_{t+1} = A x_t + B u_t
    res = di.controller.solve([-4.0, 2.0])
    for t in range(5):
        np.testing.assert_allclose(res.x[t + 1], A @ res.x[t] + B @ res.u[t], atol=1e-8)
    assert di.controller.step == 1.0 and di.system.is_discrete


def test_discrete_plant_in_closed_loop(di):
    sim = simulate_closed_loop(di.system, lambda x: [0.5], [1.0, -1.0], dt=1.0, t_final=3.0)
    x = np.array([1.0, -1.0])
    for k in range(3):
        x = A @ x + B @ [0.5]
        np.testing.assert_allclose(sim.x[k + 1], x, atol=1e-14)
    with pytest.raises(ValueError, match=r"`dt` \(0\.5\) must equal the sampling period 1\.0"):
        simulate_closed_loop(di.system, lambda x: [0.5], [1.0, -1.0], dt=0.5, t_final=3.0)


def test_rk4_substeps_converge_to_a_fine_reference():
    from scipy.integrate import solve_ivp

    sys = NonlinearSystem(lambda x, u: [-x[0] ** 3 + x[1] * u[0], -2.0 * x[1] + ca.sin(x[0])],
                          [(-3, 3), (-3, 3)], [(-2, 2)])
    x0, u, h = np.array([1.5, -1.0]), np.array([1.2]), 0.8
    ref = solve_ivp(lambda t, s: sys.evaluate(s, u), (0, h), x0, method="DOP853",
                    rtol=1e-13, atol=1e-13).y[:, -1]
    errors = [np.abs(np.asarray(sys.discretize(h, substeps=n)(x0, u)).ravel() - ref).max()
              for n in (8, 16, 32, 64)]
    assert errors[-1] < 5e-8
    ratios = np.array(errors[:-1]) / np.array(errors[1:])
    # fourth order: halving h divides the error by about 16 (23, 20, 18 here, approaching it)
    assert np.all((ratios > 14) & (ratios < 28)), ratios
    # Euler substeps converge at first order
    e1, e2 = (np.abs(np.asarray(sys.discretize(h, method="euler", substeps=n)(x0, u)).ravel() - ref).max()
              for n in (64, 128))
    assert 1.8 < e1 / e2 < 2.2
    # the MPC's model is the same map
    mpc = NonlinearMPC(sys, horizon=3, step=h, setpoint=[0, 0], discretization="rk4", substeps=8)
    np.testing.assert_allclose(np.asarray(mpc.model_step()(x0, u)).ravel(),
                               np.asarray(sys.discretize(h, substeps=8)(x0, u)).ravel(), rtol=0, atol=0)


# ------------------------------------------------------------ tracking cost, DARE
def test_mpc_without_active_constraints_is_the_lqr(di):
    from scipy.linalg import solve_discrete_are

    P = solve_discrete_are(A, B, np.eye(2), np.eye(1))
    K = np.linalg.solve(np.eye(1) + B.T @ P @ B, B.T @ P @ A)
    np.testing.assert_allclose(di.controller.terminal_matrix, P, rtol=1e-12)
    np.testing.assert_allclose(di.controller.lqr_gain(), K, rtol=1e-12)
    for x in ([0.3, -0.2], [-0.5, 0.1], [0.05, 0.4]):
        res = di.controller.solve(x, warm_start=False)
        assert np.abs(res.u).max() < 1  # no input bound active
        np.testing.assert_allclose(res.u0, -K @ x, atol=1e-7)
        # the whole plan is the LQR's closed loop
        np.testing.assert_allclose(res.u[2], -K @ res.x[2], atol=1e-7)
    # and the saturated law differs from it where the input bound is active
    assert di.controller([3.0, 0.0])[0] == pytest.approx(-1.0, abs=1e-7)


def test_input_reference_shifts_the_input_cost():
    # x+ = x + u, 1 move: min x0^2 + r (u - u_sp)^2 + (x0 + u)^2  =>  u = (r u_sp - x0) / (1 + r)
    mpc = NonlinearMPC(scalar_system(), horizon=2, input_weight=3.0, input_setpoint=2.0)
    assert mpc(1.0)[0] == pytest.approx((3.0 * 2.0 - 1.0) / 4.0, abs=1e-7)
    assert mpc.stage_cost([1.0], [0.5]) == pytest.approx(1.0 + 3.0 * 1.5 ** 2)


def test_dare_needs_a_positive_definite_input_weight():
    with pytest.raises(ValueError, match=r"needs a positive definite `input_weight`"):
        NonlinearMPC(scalar_system(), horizon=3, terminal_weight="dare")
    with pytest.raises(ValueError, match=r"`terminal_weight` must be a weight or 'dare'; got 'lqr'"):
        NonlinearMPC(scalar_system(), horizon=3, input_weight=1.0, terminal_weight="lqr")


# ------------------------------------------------------------ move penalty from u_prev
def test_move_penalty_from_the_previous_input_by_hand():
    # 1 move: min x0^2 + (x0 + u)^2 + s (u - u_prev)^2  =>  u = (s u_prev - x0) / (1 + s)
    mpc = NonlinearMPC(scalar_system(), horizon=2, move_weight=1.0, previous_input=True)
    assert mpc(1.0, [0.5])[0] == pytest.approx(-0.25, abs=1e-7)
    assert mpc(1.0, [-3.0])[0] == pytest.approx(-2.0, abs=1e-7)
    plain = NonlinearMPC(scalar_system(), horizon=2, move_weight=1.0)  # no u_prev: u = -x0
    assert plain(1.0)[0] == pytest.approx(-1.0, abs=1e-7)
    assert mpc.n_law_inputs == 2 and plain.n_law_inputs == 1
    assert mpc.stage_cost([1.0], [-0.25], [0.5]) == pytest.approx(1.0 + 0.75 ** 2)
    # the rate bound applies to the first move too: |u - u_prev| <= 1 * 0.2
    rated = NonlinearMPC(scalar_system(input_rate_bound=0.2), horizon=2, move_weight=1.0,
                         previous_input=True)
    assert rated(1.0, [0.5])[0] == pytest.approx(0.3, abs=1e-7)


def test_u_prev_is_required_or_refused():
    mpc = NonlinearMPC(scalar_system(), horizon=2, move_weight=1.0, previous_input=True)
    with pytest.raises(ValueError, match=r"`u_prev` is required: this MPC has previous_input=True"):
        mpc(1.0)
    with pytest.raises(ValueError, match=r"`u_prev` must be 1 finite number\(s\), one per input \(u0\)"):
        mpc(1.0, [np.nan])
    with pytest.raises(ValueError, match=r"`u_prev` was given but this MPC has previous_input=False"):
        NonlinearMPC(scalar_system(), horizon=2)(1.0, [0.0])


def test_dataset_and_closed_loop_with_the_previous_input():
    mpc = NonlinearMPC(scalar_system(), horizon=2, move_weight=1.0, previous_input=True)
    Z = np.array([[1.0, 0.5], [1.0, -3.0], [-2.0, 0.0]])
    data = generate_dataset(mpc, Z, progress=False)
    np.testing.assert_allclose(data.U[:, 0], (Z[:, 1] - Z[:, 0]) / 2, atol=1e-7)
    with pytest.raises(ValueError, match=r"`states` must have shape \(n_samples, 2\) .*state, then u_prev"):
        generate_dataset(mpc, [[1.0], [2.0]], progress=False)
    with pytest.raises(ValueError, match=r"outside the input bounds \(u_prev\)"):
        generate_dataset(mpc, [[1.0, 7.0]], progress=False)
    # closed loop: the MPC gets (x, u_prev); a law gets the vector [x, u_prev]
    sim = simulate_closed_loop(mpc.system, mpc, [1.0], dt=1.0, t_final=3.0, u_prev0=[0.5])
    u_prev, x = 0.5, 1.0
    for k in range(3):
        u = (u_prev - x) / 2
        assert sim.u[k, 0] == pytest.approx(u, abs=1e-7)
        x, u_prev = x + u, u
    seen = []

    def law(z):
        seen.append(z.copy())
        return [(z[1] - z[0]) / 2]

    law_sim = simulate_closed_loop(mpc.system, law, [1.0], dt=1.0, t_final=3.0, u_prev0=[0.5], cost=mpc)
    np.testing.assert_allclose(law_sim.u, sim.u, atol=1e-7)
    np.testing.assert_allclose(seen[1], [sim.x[1, 0], sim.u[0, 0]], atol=1e-7)
    np.testing.assert_allclose(law_sim.cost, sim.cost, rtol=1e-6)
    with pytest.raises(ValueError, match=r"`u_prev0` is required: the MPC has previous_input=True"):
        simulate_closed_loop(mpc.system, mpc, [1.0], dt=1.0, t_final=3.0)


# ------------------------------------------------------------ soft state constraints
def test_soft_constraints_label_an_infeasible_state(di):
    # from (5, 5): x1+ = 10 + u >= 9 > 5 whatever u: no move keeps the state bounds
    hard = di.controller.solve([5.0, 5.0], warm_start=False)
    assert not hard.success and hard.status == "Infeasible_Problem_Detected"
    assert hard.constraint_status == "failed"
    soft_mpc = NonlinearMPC(di.system, horizon=6, input_weight=1.0, terminal_weight="dare",
                            soft_penalty=1e3)
    soft = soft_mpc.solve([5.0, 5.0])
    assert soft.success and soft.constraint_status == "violated"
    assert soft.u0[0] == pytest.approx(-1.0, abs=1e-7)  # brakes as hard as it can
    # the largest excess of a predicted state over |x_i| <= 5 (x1 of the first step alone is 9)
    assert soft.violation == pytest.approx(np.max(np.abs(soft.x[1:]) - 5.0), rel=1e-9)
    assert soft.x[1, 0] == pytest.approx(9.0, abs=1e-7) and soft.violation >= 4.0
    # inside the feasible set the exact penalty changes nothing
    for x in ([-4.0, 2.0], [3.0, -1.0], [0.2, 0.1]):
        h, s = di.controller.solve(x, warm_start=False), soft_mpc.solve(x, warm_start=False)
        assert s.constraint_status == "satisfied" and h.constraint_status == "satisfied"
        np.testing.assert_allclose(s.u0, h.u0, atol=1e-6)
    data = generate_dataset(soft_mpc, [[5.0, 5.0], [0.2, 0.1]], progress=False)
    assert data.n_failed == 0 and data.violated.tolist() == [True, False] and data.n_violated == 1
    # a soft MPC also labels states outside the bounds (the status is about x_1..x_N:
    # from (6, 0) the move u = -1 brings x1 back to 5)
    out = soft_mpc.solve([6.0, 0.0])
    assert out.success and out.u0[0] == pytest.approx(-1.0, abs=1e-7)
    with pytest.raises(ValueError, match=r"`x0` is outside the state bounds"):
        di.controller.solve([6.0, 0.0])
    with pytest.raises(ValueError, match=r"`soft_penalty` must be positive"):
        NonlinearMPC(di.system, horizon=3, soft_penalty=0.0)


def test_tightened_constraints_hold_the_margin_and_leave_the_original_alone(di):
    # a set point beyond the bound x0 <= 5: the MPC drives x0 onto 5, the tightened one onto 4.5
    x = [4.0, 0.0]
    mpc = NonlinearMPC(di.system, horizon=8, input_weight=1.0, setpoint=[6.0, 0.0])
    tight = mpc.tightened([0.5, 0.0])
    assert tight.system.state_bounds.tolist() == [[-4.5, 4.5], [-5.0, 5.0]]
    assert di.system.state_bounds.tolist() == [[-5.0, 5.0], [-5.0, 5.0]] and tight.system is not di.system
    full, held = mpc.solve(x), tight.solve(x)
    assert full.success and held.success
    assert full.x[1:, 0].max() == pytest.approx(5.0, abs=1e-6)  # the bound is active
    assert held.x[1:, 0].max() == pytest.approx(4.5, abs=1e-6)
    assert mpc.solve(x).x[1:, 0].max() == pytest.approx(5.0, abs=1e-6)  # the original is unchanged
    with pytest.raises(ValueError, match=r"`state_margin` must be a nonnegative finite number or 2"):
        mpc.tightened([-0.1, 0.0])
    with pytest.raises(ValueError, match=r"`state_margin` 6.0 closes the bounds \[-5.0, 5.0\] of state"):
        mpc.tightened(6.0)


def test_with_horizon_solves_the_same_problem_over_more_moves(di):
    # the 5-move MPC of the double integrator and its 12-move copy: the copy's plan has 12 moves,
    # the objective over 12 moves; over the original's 5 moves from a state where no bound is
    # active both are the LQR (the DARE terminal cost is exact there)
    mpc = di.controller
    long = mpc.with_horizon(13)
    assert (long.horizon, mpc.horizon) == (13, 6) and long.step == mpc.step
    np.testing.assert_array_equal(long.terminal_matrix, mpc.terminal_matrix)
    x = np.array([0.05, -0.02])
    a, b = mpc.solve(x, warm_start=False), long.solve(x, warm_start=False)
    assert a.u.shape == (5, 1) and b.u.shape == (12, 1)
    np.testing.assert_allclose(b.u[:5], a.u, atol=1e-7)
    assert mpc.solve(x).u.shape == (5, 1)  # the original is unchanged
    # a unit mass at -9 moving at 3.7 towards its wall x0 <= 1: one move sees no wall (the mass is
    # at -5.2 after it) and speeds up; ten moves brake at once and keep the wall
    sys = NonlinearSystem(lambda x, u: [x[0] + x[1] + 0.5 * u[0], x[1] + u[0]], [(-10, 1), (-5, 5)],
                          [(-1, 1)], setpoint=[0.0, 0.0], sampling_period=1.0)
    one = NonlinearMPC(sys, horizon=2, input_weight=1.0, terminal_weight="dare")
    ten = one.with_horizon(11).solve([-9.0, 3.7], warm_start=False)
    assert one.solve([-9.0, 3.7]).u0[0] > 0.1
    assert ten.u0[0] < -0.3 and ten.x[:, 0].max() <= 1.0 + 1e-7
    np.testing.assert_allclose(ten.u[1:4, 0], -1.0, atol=1e-7)
    with pytest.raises(ValueError, match=r"`horizon` must be an integer >= 2 \(points, x0 included\); got 1"):
        mpc.with_horizon(1)


def test_the_l1_penalty_is_exact_above_the_multiplier():
    # x+ = x + u, x <= 2, set point 3, 1 move from 0: hard optimum x1 = 2 (multiplier 2 (x1 - 3) = -2);
    # soft, min (x1 - 3)^2 + w s: x1 = 3 - w / 2 for w < 2, and exactly 2 for w > 2
    sys = NonlinearSystem(lambda x, u: [x[0] + u[0]], [(-10, 2)], [(-5, 5)], sampling_period=1.0)
    hard = NonlinearMPC(sys, horizon=2, setpoint=3.0).solve([0.0])
    assert hard.u0[0] == pytest.approx(2.0, abs=1e-7) and hard.constraint_status == "satisfied"
    weak = NonlinearMPC(sys, horizon=2, setpoint=3.0, soft_penalty=1.0).solve([0.0])
    assert weak.u0[0] == pytest.approx(2.5, abs=1e-7)
    assert weak.constraint_status == "violated" and weak.violation == pytest.approx(0.5, abs=1e-7)
    exact = NonlinearMPC(sys, horizon=2, setpoint=3.0, soft_penalty=10.0).solve([0.0])
    assert exact.u0[0] == pytest.approx(2.0, abs=1e-6) and exact.constraint_status == "satisfied"


# ------------------------------------------------------------ closed-loop metrics
def test_closed_loop_metrics_by_hand():
    # x+ = x + u with u = -1.5 x from x0 = 1: x = 1, -0.5, 0.25, -0.125; bounds x >= -0.4
    sys = NonlinearSystem(lambda x, u: [x[0] + u[0]], [(-0.4, 2.0)], [(-5, 5)], setpoint=0.0,
                          sampling_period=1.0)
    mpc = NonlinearMPC(sys, horizon=2, input_weight=1.0)
    sim = simulate_closed_loop(sys, lambda x: [-1.5 * x[0]], [1.0], dt=1.0, t_final=3.0, cost=mpc)
    np.testing.assert_allclose(sim.x[:, 0], [1.0, -0.5, 0.25, -0.125])
    # l = x^2 + u^2 = 3.25 x^2 over k = 0, 1, 2
    assert sim.cost == pytest.approx(3.25 * (1 + 0.25 + 0.0625))
    np.testing.assert_allclose(sim.stage_costs, 3.25 * np.array([1, 0.25, 0.0625]))
    assert sim.n_violations == 1 and sim.max_violation == pytest.approx(0.1)
    assert sim.settling_time(0.3) == 2.0 and sim.settling_time(0.6) == 1.0
    assert sim.settling_time(0.1) == np.inf
    # many initial states, the loss against a reference law
    X0 = [[1.0], [0.5]]
    law = evaluate_closed_loop_case(sys, mpc, lambda x: [-1.5 * x[0]], X0)
    ref = evaluate_closed_loop_case(sys, mpc, lambda x: [-0.5 * x[0]], X0)
    # reference: x = 1, 0.5, 0.25 with u = -0.5 x: l = 1.25 x^2
    np.testing.assert_allclose(ref.cost, 1.25 * (1 + 0.25 + 0.0625) * np.array([1.0, 0.25]))
    np.testing.assert_allclose(closed_loop_loss(law, ref), 3.25 / 1.25 - 1)
    np.testing.assert_array_equal(law.n_violations, [1, 0])
    np.testing.assert_allclose(law.max_violation, [0.1, 0.0])  # 0.5 -> -0.25 stays inside


def evaluate_closed_loop_case(sys, mpc, policy, X0, n_jobs=None):
    from sktree_symbolic.mpc import CaseStudy

    case = CaseStudy(name="scalar", system=sys, controller=mpc, setpoint=np.zeros(1),
                     state_bounds=sys.state_bounds, x0=np.ones(1), dt=1.0, n_steps=3,
                     settle_band=np.array([0.3]))
    return evaluate_closed_loop(case, policy, X0, n_jobs=n_jobs)


def test_parallel_evaluation_equals_serial(di):
    from sktree_symbolic.mpc import feasible_initial_states

    X0 = feasible_initial_states(di, 4, random_state=1)
    np.testing.assert_array_equal(X0, feasible_initial_states(di, 4, random_state=1))
    serial = evaluate_closed_loop(di, di.controller, X0, n_steps=10)
    parallel = evaluate_closed_loop(di, di.controller, X0, n_steps=10, n_jobs=2)
    np.testing.assert_allclose(parallel.cost, serial.cost, rtol=1e-9)
    assert serial.n_failed == 0 and np.all(serial.n_violations == 0)
    assert np.all(serial.action_time > 0)


# ------------------------------------------------------------ errors raised by a policy
def test_a_policy_that_raises_names_step_time_and_state():
    sys = scalar_system()

    def policy(x):  # x = 1, 0.75, 0.5: raises at the third sample
        return [-0.25 + 0.0 / (float(x[0]) - 0.5)]

    with pytest.raises(PolicyError, match=(
        r"^The policy raised ZeroDivisionError at step 2, t = 2 \(state \[0\.5\]\): "
        r"float division by zero$"
    )) as info:
        simulate_closed_loop(sys, policy, [1.0], dt=1.0, t_final=4.0)
    assert isinstance(info.value.__cause__, ZeroDivisionError)
    assert info.value.step == 2 and info.value.t == 2.0 and info.value.state.tolist() == [0.5]

    class Estimator:
        def predict(self, X):
            raise KeyError("missing column")

    with pytest.raises(PolicyError, match=(
        r"^The policy raised KeyError at step 0, t = 0 \(state and previous input \[1\.0, 0\.0\]\): "
        r"'missing column'$"
    )):
        simulate_closed_loop(sys, Estimator(), [1.0], dt=1.0, t_final=1.0, u_prev0=[0.0])


def test_a_failing_run_is_recorded_not_raised(di):
    from sktree_symbolic.mpc import feasible_initial_states

    def law(x):
        if x[0] > 0.5:
            raise RuntimeError("out of the training range")
        return [0.0]

    ev = evaluate_closed_loop(di, law, [[0.0, 0.0], [1.0, 0.0]], n_steps=3)
    assert ev.n_failed == 1 and ev.results[1] is None and ev.errors[0] is None
    assert ev.errors[1] == (
        "PolicyError: The policy raised RuntimeError at step 0, t = 0 (state [1.0, 0.0]): "
        "out of the training range"
    )
    assert ev.cost[0] == 0.0 and np.isnan(ev.cost[1])
    with pytest.raises(RuntimeError, match=r"Only 0 of 2 feasible initial states found in 3 draws"):
        feasible_initial_states(di, 2, random_state=0, box=[(4.9, 5.0), (4.9, 5.0)], max_draws=3)
