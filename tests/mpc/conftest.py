"""Shared fixtures of the MPC tests (the modules skip themselves without casadi)."""

import pytest


@pytest.fixture(scope="module")
def case():
    from sktree_symbolic.mpc import isothermal_cstr

    return isothermal_cstr()


@pytest.fixture(scope="module")
def two_by_two():
    """A made-up system with two states and two inputs (coupled, nonlinear)."""
    import casadi as ca

    from sktree_symbolic.mpc import NonlinearSystem

    def f(x, u):
        return [
            -x[0] + x[0] * x[1] + u[0],
            -2.0 * x[1] - 0.5 * x[0] ** 2 + ca.sqrt(1.0 + u[1]),
        ]

    return NonlinearSystem(
        f,
        state_bounds=[(0.0, 2.0), (0.0, 2.0)],
        input_bounds=[(0.0, 3.0), (0.0, 8.0)],
        input_rate_bound=[4.0, 10.0],
        setpoint=[0.5, 0.5],
        state_names=["a", "b"],
        input_names=["p", "q"],
        name="two_by_two",
    )
