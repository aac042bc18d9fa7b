"""Nonlinear MPC data module: CasADi + IPOPT, the paper's reactor, data and closed loop.

This subpackage produces the MPC solutions that the symbolic tree estimators
learn control laws from, as in Mitrai, "Discovering interpretable piecewise
nonlinear model predictive control laws via symbolic decision trees". It
needs the optional ``mpc`` extra (``pip install sktree-symbolic[mpc]``:
casadi, joblib, tqdm); the estimators never import it.

- :class:`NonlinearSystem`: continuous dynamics ``dx/dt = f(x, u)`` written
  with CasADi operations, with state, input and input-rate bounds.
- :class:`NonlinearMPC`: the paper's MPC (explicit Euler, or RK4), built once
  and solved by IPOPT at each state; ``controller(x)`` is the first move.
- :func:`isothermal_cstr`: the paper's reactor case study, a
  :class:`CaseStudy`.
- :func:`generate_dataset` with the samplers :func:`grid_states`,
  :func:`uniform_states`, :func:`latin_hypercube_states`: labelled states,
  in parallel through joblib, as an :class:`MPCDataset`.
- :func:`simulate_closed_loop`: any policy on the true plant
  (``solve_ivp``, zero-order hold), as a :class:`ClosedLoopResult`.

Examples
--------
>>> from sktree_symbolic.mpc import (isothermal_cstr, generate_dataset,
...                                  grid_states, simulate_closed_loop)
>>> case = isothermal_cstr()
>>> data = generate_dataset(case.controller, grid_states(case.state_bounds, 50),
...                         progress=False)
>>> data.X.shape, data.U.shape
((50, 1), (50, 1))
>>> sim = simulate_closed_loop(case.system, case.controller, case.x0,
...                            dt=0.1, t_final=5.0)
>>> round(float(sim.x[-1, 0]), 3)
0.6
"""

from .cases import CaseStudy, isothermal_cstr
from .controller import MPCResult, MPCSolveError, NonlinearMPC
from .data import (
    MPCDataset,
    generate_dataset,
    grid_states,
    latin_hypercube_states,
    uniform_states,
)
from .simulate import ClosedLoopResult, simulate_closed_loop
from .system import NonlinearSystem

__all__ = [
    "NonlinearSystem",
    "NonlinearMPC",
    "MPCResult",
    "MPCSolveError",
    "CaseStudy",
    "isothermal_cstr",
    "MPCDataset",
    "generate_dataset",
    "grid_states",
    "uniform_states",
    "latin_hypercube_states",
    "ClosedLoopResult",
    "simulate_closed_loop",
]
