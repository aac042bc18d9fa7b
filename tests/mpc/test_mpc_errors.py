"""Every documented error, with its message."""

import re

import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic.mpc import (  # noqa: E402
    MPCSolveError,
    NonlinearMPC,
    NonlinearSystem,
    double_integrator,
    evaluate_closed_loop,
    feasible_initial_states,
    generate_dataset,
    grid_states,
    isothermal_cstr,
    simulate_closed_loop,
)


# ------------------------------------------------------------ state checks
def test_state_outside_bounds(case):
    with pytest.raises(ValueError, match=(
        r"`x0` is outside the state bounds .*x = 0\.95 is not in "
        r"\[0\.1, 0\.9\]"
    )):
        case.controller.solve([0.95])
    with pytest.raises(ValueError, match=(
        r"`states` has 2 row\(s\) outside the state bounds .*row 0: "
        r"\[0\.0\]"
    )):
        generate_dataset(case.controller, [0.0, 0.5, 1.0], progress=False)
    with pytest.raises(ValueError, match=r"`x0` is outside the state bounds"):
        simulate_closed_loop(case.system, case.controller, [0.05], dt=0.1, t_final=1.0)


def test_state_of_wrong_shape(case):
    with pytest.raises(ValueError, match=r"`x0` must have shape \(1,\) .*got shape \(2,\)"):
        case.controller([0.5, 0.6])
    with pytest.raises(ValueError, match=r"`states` must have shape \(n_samples, 1\) .*got shape \(3, 2\)"):
        generate_dataset(case.controller, np.full((3, 2), 0.5), progress=False)
    with pytest.raises(ValueError, match=r"`x0` must have shape \(1,\)"):
        simulate_closed_loop(case.system, case.controller, [[0.5, 0.6]], dt=0.1, t_final=1.0)
    with pytest.raises(ValueError, match=r"`x0` must be finite"):
        case.controller.solve([np.nan])


def test_mpc_leaving_its_bounds_in_closed_loop_names_time():
    # plant-model mismatch: the plant drifts up faster than the MPC's input can pull it back
    model = NonlinearSystem(lambda x, u: [u[0]], [(0, 1)], [(-1, 1)], setpoint=0.5)
    plant = NonlinearSystem(lambda x, u: [u[0] + 3.0], [(-10, 10)], [(-1, 1)])
    mpc = NonlinearMPC(model, horizon=3, step=0.1)
    with pytest.raises(ValueError, match=(
        r"The MPC could not be called at t = 0\.[0-9]+ .*outside the "
        r"state bounds"
    )):
        simulate_closed_loop(plant, mpc, [0.5], dt=0.05, t_final=1.0)


# ---------------------------------------------------------------- dynamics
def test_non_finite_dynamics():
    sys = NonlinearSystem(lambda x, u: [u[0] / (x[0] - 0.5)], [(0, 1)], [(0, 1)])
    with pytest.raises(FloatingPointError, match=r"not finite at x = \[0\.5\]"):
        sys.evaluate([0.5], [1.0])
    with pytest.raises(FloatingPointError, match=(
        r"Integration of the plant failed on \[0, 0\.1\] starting at "
        r"t = 0 .*not finite"
    )):
        simulate_closed_loop(sys, lambda x: [1.0], [0.5], dt=0.1, t_final=0.2)


def test_dynamics_of_wrong_size_or_untraceable():
    with pytest.raises(ValueError, match=r"`dynamics` returned 2 derivatives but the system has 1 states"):
        NonlinearSystem(lambda x, u: [x[0], u[0]], [(0, 1)], [(0, 1)])
    with pytest.raises(TypeError, match=r"`dynamics` failed when called with CasADi symbols"):
        NonlinearSystem(lambda x, u: [x[0] if x[0] > 0.5 else u[0]], [(0, 1)], [(0, 1)])
    with pytest.raises(ValueError, match=(
        r"`dynamics` is not finite anywhere in the bounds for "
        r"dx0/dt.*float\(\)"
    )):
        NonlinearSystem(lambda x, u: [float(x[0]) + u[0]], [(0, 1)], [(0, 1)])
    with pytest.raises(TypeError, match=r"`dynamics` must be a callable"):
        NonlinearSystem(3.0, [(0, 1)], [(0, 1)])


def test_bad_bounds_and_options():
    with pytest.raises(ValueError, match=r"`state_bounds`\[0\] has low > high"):
        NonlinearSystem(lambda x, u: [u[0]], [(1, 0)], [(0, 1)])
    with pytest.raises(ValueError, match=r"`input_bounds` must have shape \(n, 2\)"):
        NonlinearSystem(lambda x, u: [u[0]], [(0, 1)], [0, 1, 2])
    with pytest.raises(ValueError, match=r"`input_rate_bound` must be positive"):
        NonlinearSystem(lambda x, u: [u[0]], [(0, 1)], [(0, 1)], input_rate_bound=-1)
    sys = NonlinearSystem(lambda x, u: [u[0]], [(0, 1)], [(0, 1)])
    with pytest.raises(ValueError, match=r"`setpoint` is required"):
        NonlinearMPC(sys)
    with pytest.raises(ValueError, match=r"`horizon` must be an integer >= 2"):
        NonlinearMPC(sys, setpoint=0.5, horizon=1)
    with pytest.raises(ValueError, match=r"`discretization` must be 'euler' or 'rk4'"):
        NonlinearMPC(sys, setpoint=0.5, discretization="trapezoid")
    with pytest.raises(ValueError, match=r"`stage_weight` must be symmetric positive semidefinite"):
        NonlinearMPC(sys, setpoint=0.5, stage_weight=-1.0)
    with pytest.raises(ValueError, match=r"`bounds` must be finite"):
        grid_states([(0, np.inf)], 3)
    with pytest.raises(ValueError, match=r"`n_points` must be a positive integer"):
        grid_states([(0, 1)], 0)


# ------------------------------------------------------------------ policies
def test_policy_of_wrong_shape(case):
    with pytest.raises(ValueError, match=(
        r"`policy` returned an action of shape \(2,\) at t = 0 "
        r"\(state x = \[0\.75\]\); expected 1 value"
    )):
        simulate_closed_loop(case.system, lambda x: [1.0, 2.0], case.x0, dt=0.1, t_final=1.0)


def test_policy_returning_nan(case):
    def policy(x):
        return [np.nan] if x[0] < 0.7 else [75.0]

    with pytest.raises(ValueError, match=(
        r"`policy` returned a non-finite action \[nan\] at t = "
        r"0\.[0-9]+ \(state x = \[0\.6"
    )):
        simulate_closed_loop(case.system, policy, case.x0, dt=0.1, t_final=2.0)


def test_policy_of_wrong_type(case):
    with pytest.raises(TypeError, match=r"`policy` must be a NonlinearMPC, an estimator"):
        simulate_closed_loop(case.system, 3.0, case.x0, dt=0.1, t_final=1.0)


def test_time_grid_errors(case):
    with pytest.raises(ValueError, match=(
        r"`t_final` \(1\.05\) must be a positive whole multiple of "
        r"`dt` \(0\.1\)"
    )):
        simulate_closed_loop(case.system, lambda x: [54.0], case.x0, dt=0.1, t_final=1.05)
    with pytest.raises(ValueError, match=r"`dt` must be a positive finite number"):
        simulate_closed_loop(case.system, lambda x: [54.0], case.x0, dt=0.0, t_final=1.0)


@pytest.mark.parametrize("kwargs, match", [
    (dict(rtol=-1e-8), "`rtol` must be a positive finite number (a tolerance of solve_ivp); got -1e-08."),
    (dict(atol=np.nan), "`atol` must be a positive finite number (a tolerance of solve_ivp); got nan."),
    (dict(method="RK99"), "`method` must be one of ['RK45', 'RK23', 'DOP853', 'Radau', 'BDF', 'LSODA'] (an "
                          "integration method of scipy's solve_ivp) or an OdeSolver subclass; got 'RK99'."),
    (dict(dt="0.1"), "`dt` must be a positive finite number; got '0.1'."),
    (dict(u_prev0=[1.0, 2.0]), "`u_prev0` must be 1 finite number(s), one per input; got [1.0, 2.0]."),
])
def test_integration_arguments(case, kwargs, match):
    args = {"dt": 0.1, "t_final": 1.0, **kwargs}
    with pytest.raises(ValueError, match=f"^{re.escape(match)}$"):
        simulate_closed_loop(case.system, lambda x: [54.0], case.x0, **args)


# ------------------------------------------------------- many closed loops
def test_evaluate_closed_loop_checks_what_every_run_shares(case, monkeypatch):
    import dataclasses

    import sktree_symbolic.mpc.simulate as simulate

    def no_run(*args, **kwargs):
        raise AssertionError("a closed loop was started before the arguments were checked")

    monkeypatch.setattr(simulate, "_one_run", no_run)
    law = lambda x: [54.0]  # noqa: E731
    for kwargs, match in [
        (dict(initial_states=[[0.7], [np.nan]]), "`initial_states` must be finite; row 1 is [nan] (1 "
                                                 "non-finite row(s) in all). Drop or replace those rows."),
        (dict(initial_states=[[0.7, 0.1]]), "`initial_states` must have shape (n, 1), one state per row, "
                                            "n >= 1; got (1, 2)."),
        (dict(n_steps=0), "`n_steps` must be a positive integer (control actions per run); got 0."),
        (dict(n_steps=2.5), "`n_steps` must be a positive integer (control actions per run); got 2.5 (a "
                            "float); pass a whole number as an int."),
    ]:
        args = {"initial_states": [[0.7]], **kwargs}
        with pytest.raises(ValueError, match=f"^{re.escape(match)}$"):
            evaluate_closed_loop(case, law, **args)
    # an argument error of the case would have made every run fail with the same message
    for changes, match in [
        (dict(n_steps=None), "The case 'isothermal_cstr' has no `n_steps`; pass `n_steps` (control actions "
                             "per run)."),
        (dict(dt=None), "The case 'isothermal_cstr' has no sampling period `dt`; set `case.dt`."),
        (dict(dt=-1.0), "`case.dt` must be a positive finite number; got -1.0."),
        (dict(sim_method="rk4"), "`case.sim_method` must be one of ['RK45', 'RK23', 'DOP853', 'Radau', "
                                 "'BDF', 'LSODA'] (an integration method of scipy's solve_ivp) or an "
                                 "OdeSolver subclass; got 'rk4'."),
        (dict(u_prev0=np.array([np.nan])), "`case.u_prev0` must be 1 finite number(s), one per input; got "
                                           "[nan]."),
    ]:
        with pytest.raises(ValueError, match=f"^{re.escape(match)}$"):
            evaluate_closed_loop(dataclasses.replace(case, **changes), law, [[0.7]])
    other = double_integrator().controller  # an MPC of 2 states for a 1-state plant
    with pytest.raises(ValueError, match=r"^`policy` is an MPC for 2 states and 1 inputs but `system` has 1"):
        evaluate_closed_loop(case, other, [[0.7]])
    with pytest.raises(TypeError, match=r"^`cost` must be a NonlinearMPC \(its stage cost\), a callable"):
        evaluate_closed_loop(case, law, [[0.7]], cost=3.0)


def test_evaluate_closed_loop_takes_a_vector_of_one_state_states(case):
    ev = evaluate_closed_loop(case, lambda x: [54.0], [0.7, 0.5], n_steps=2)
    assert ev.initial_states.tolist() == [[0.7], [0.5]] and ev.n_failed == 0


def test_feasible_initial_states_box():
    di = double_integrator()
    with pytest.raises(ValueError, match=r"^`box` has 3 \(low, high\) pairs but 2 were expected\.$"):
        feasible_initial_states(di, 2, random_state=0, box=[(-1, 1)] * 3)
    # drawn outside the hard state bounds, a state made the MPC raise "`x0` is outside ..." mid-way
    with pytest.raises(ValueError, match="^" + re.escape(
            "`box` must lie inside the state bounds of 'double_integrator': x1 in [-10.0, 10.0] is not "
            "inside [-5.0, 5.0]. Pass a box inside `case.system.state_bounds`.") + "$"):
        feasible_initial_states(di, 2, random_state=0, box=[(-10, 10), (-1, 1)])
    with pytest.raises(ValueError, match=r"^`n_states` must be a positive integer; got 2\.0 \(a float\)"):
        feasible_initial_states(di, 2.0, random_state=0)


def test_trajectory_states_checks_the_runs_before_sampling(monkeypatch):
    import sktree_symbolic.mpc.data as data

    monkeypatch.setattr(data, "feasible_initial_states", None)  # sampling first would be a TypeError
    import dataclasses

    case = dataclasses.replace(double_integrator(), sim_method="Euler")
    with pytest.raises(ValueError, match=r"^`case.sim_method` must be one of \['RK45', "):
        data.trajectory_states(case, 2, random_state=0)


# -------------------------------------------------------------- failed IPOPT
def test_failed_ipopt_solve_in_closed_loop_names_time_and_state():
    case = isothermal_cstr(ipopt_options={"max_iter": 2})
    with pytest.raises(MPCSolveError, match=(
        r"IPOPT failed in the closed loop at t = 0 \(state x = "
        r"\[0\.75\]\) with status 'Maximum_Iterations_Exceeded'"
    )) as info:
        simulate_closed_loop(case.system, case.controller, case.x0, dt=0.1, t_final=1.0)
    assert info.value.result is not None and not info.value.result.success


def test_failed_ipopt_solve_when_called_as_policy():
    mpc = isothermal_cstr(ipopt_options={"max_iter": 2}).controller
    with pytest.raises(MPCSolveError, match=(
        r"IPOPT failed at x = \[0\.75\] with status "
        r"'Maximum_Iterations_Exceeded'"
    )):
        mpc([0.75])
    res = mpc.solve([0.75])  # solve() reports instead of raising
    assert not res.success and res.status == "Maximum_Iterations_Exceeded"
