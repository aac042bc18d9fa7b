"""Every documented error, with its message."""

import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic.mpc import (  # noqa: E402
    MPCSolveError,
    NonlinearMPC,
    NonlinearSystem,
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
