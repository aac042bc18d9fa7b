"""Case studies: systems with their MPC, ready to generate data and simulate."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .controller import NonlinearMPC
from .system import NonlinearSystem

__all__ = ["CaseStudy", "isothermal_cstr"]


@dataclass(frozen=True)
class CaseStudy:
    """A system, its MPC and the settings of a closed-loop experiment.

    Parameters
    ----------
    name : str
        Name of the case study.
    system : NonlinearSystem
        Plant: dynamics and bounds.
    controller : NonlinearMPC
        The MPC whose control law is to be learned.
    setpoint : ndarray of shape (n_states,)
        Set point of the MPC.
    state_bounds : ndarray of shape (n_states, 2)
        Box of states to sample training data from (the MPC's state bounds).
    x0 : ndarray of shape (n_states,)
        Initial state of the closed-loop experiment.
    description : str
        Where the case comes from and which choices were made.

    Examples
    --------
    >>> from sktree_symbolic.mpc import isothermal_cstr
    >>> case = isothermal_cstr()
    >>> case.x0, case.setpoint
    (array([0.75]), array([0.6]))
    """

    name: str
    system: NonlinearSystem
    controller: NonlinearMPC
    setpoint: np.ndarray
    state_bounds: np.ndarray
    x0: np.ndarray
    description: str = ""


def isothermal_cstr(*, input_bounds=(0.0, 75.0), discretization="euler", ipopt_options=None):
    """The isothermal CSTR of the paper, with its MPC.

    Case study of Mitrai, "Discovering interpretable piecewise nonlinear
    model predictive control laws via symbolic decision trees": a
    continuous stirred-tank reactor with a third-order reaction,

    .. math:: \\frac{dx}{dt} = \\frac{F}{V}(x_f - x) - k x^3,

    with concentration ``x`` (state), feed flow ``F`` in L/min (input),
    ``V = 50`` L, ``x_f = 1`` and ``k = 2``; time is in minutes. The MPC has
    ``T = 10`` points, step ``h = 0.5`` min, explicit Euler, stage weight 1,
    terminal weight ``P = 100``, set point ``x_sp = 0.6``, moves bounded by
    ``h * Ubar = 0.5 * 50 = 25`` L/min and ``x`` in ``[0.1, 0.9]``. The
    closed loop starts from ``x0 = 0.75``.

    The paper does not state the bounds on ``F``. We take ``F`` in
    ``[0, 75]`` L/min: the paper reports MPC labels saturated at 75 L/min for
    ``x >= 0.69``, and a feed cannot be negative. At the set point the
    steady-state feed is ``F = 54`` L/min.

    Parameters
    ----------
    input_bounds : tuple of float, default=(0.0, 75.0)
        Bounds on ``F`` in L/min (see above).
    discretization : {"euler", "rk4"}, default="euler"
        Discretisation of the MPC model; the paper's is explicit Euler.
    ipopt_options : dict, default=None
        Extra IPOPT options for the MPC.

    Returns
    -------
    case : CaseStudy
        ``.system``, ``.controller``, ``.setpoint``, ``.state_bounds``
        (``[[0.1, 0.9]]``) and ``.x0`` (``[0.75]``).

    Examples
    --------
    >>> from sktree_symbolic.mpc import isothermal_cstr
    >>> case = isothermal_cstr()
    >>> case.controller([0.8])
    array([75.])
    """
    V, xf, k = 50.0, 1.0, 2.0

    def reactor(x, u):
        return u[0] / V * (xf - x[0]) - k * x[0] ** 3

    system = NonlinearSystem(
        reactor,
        state_bounds=[(0.1, 0.9)],
        input_bounds=[tuple(input_bounds)],
        input_rate_bound=50.0,
        setpoint=0.6,
        state_names=["x"],
        input_names=["F"],
        name="isothermal_cstr",
    )
    controller = NonlinearMPC(
        system,
        horizon=10,
        step=0.5,
        stage_weight=1.0,
        terminal_weight=100.0,
        discretization=discretization,
        ipopt_options=ipopt_options,
    )
    return CaseStudy(
        name="isothermal_cstr",
        system=system,
        controller=controller,
        setpoint=controller.setpoint.copy(),
        state_bounds=system.state_bounds.copy(),
        x0=np.array([0.75]),
        description=(
            "Isothermal CSTR with a third-order reaction (Mitrai, 'Discovering "
            "interpretable piecewise nonlinear model predictive control laws via "
            "symbolic decision trees'); F in [0, 75] L/min assumed."
        ),
    )
