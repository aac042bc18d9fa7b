"""Linear MPC presets for the certificates: the DC-DC converter and the double integrator."""

from __future__ import annotations

import numpy as np

from .mpc import LinearMPC

__all__ = ["dcdc_converter", "double_integrator", "DCDC_A", "DCDC_B"]

DCDC_A = np.array([[0.971356387900839, -0.009766890567613], [1.731870774203751, 0.970462385352837]])
DCDC_B = np.array([[0.148778899882612], [0.180827260808426]])


def dcdc_converter(horizon=10):
    """The DC-DC converter of evanqp's benchmark (Schwan, Jones and Kuhn), as a :class:`LinearMPC`.

    ``x+ = A x + B u`` with the matrices :data:`DCDC_A`, :data:`DCDC_B`;
    ``x in [0, 0.2] x [0, 7]``, ``u in [0, 1]``; the output ``x2`` tracks 5,
    so the MPC regulates to the steady state ``(x_ref, u_ref)`` with
    ``x_ref[1] = 5`` (``(I - A) x_ref = B u_ref``); ``Q = diag(90, 1)``,
    ``R = 1``, ``P`` from the DARE and the maximal invariant set of the LQR
    law within the constraints as terminal set.

    Parameters
    ----------
    horizon : int, default=10
        Moves ``N``.

    Returns
    -------
    LinearMPC

    Examples
    --------
    >>> from sktree_symbolic.verify import dcdc_converter
    >>> mpc = dcdc_converter()
    >>> mpc.x_ref.round(4).tolist(), mpc.u_ref.round(4).tolist()
    ([0.05, 5.0], [0.3379])
    """
    A, B = DCDC_A, DCDC_B
    # steady state with x2 = 5: (I - A) x = B u and e_2' x = 5
    M = np.vstack([np.hstack([np.eye(2) - A, -B]), [[0.0, 1.0, 0.0]]])
    sol = np.linalg.solve(M, [0.0, 0.0, 5.0])
    return LinearMPC(A, B, np.diag([90.0, 1.0]), [[1.0]], horizon=horizon,
                     state_constraints=[(0.0, 0.2), (0.0, 7.0)], input_constraints=[(0.0, 1.0)],
                     P="dare", terminal_set="lqr", x_ref=sol[:2], u_ref=sol[2:])


def double_integrator(horizon=5):
    """The double integrator of :func:`sktree_symbolic.mpc.double_integrator`, as a :class:`LinearMPC`.

    ``A = [[1, 1], [0, 1]]``, ``B = [[1], [0.5]]``, ``|x_i| <= 5``, ``|u| <=
    1``, ``Q = I``, ``R = 1``, ``P`` from the DARE, 5 moves and no terminal
    set: the same QP as the CasADi case's (``horizon=6`` points there).

    Parameters
    ----------
    horizon : int, default=5
        Moves ``N``.

    Returns
    -------
    LinearMPC
    """
    return LinearMPC([[1.0, 1.0], [0.0, 1.0]], [[1.0], [0.5]], np.eye(2), [[1.0]], horizon=horizon,
                     state_constraints=[(-5.0, 5.0), (-5.0, 5.0)], input_constraints=[(-1.0, 1.0)])
