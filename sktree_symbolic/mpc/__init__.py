"""Nonlinear MPC data module: CasADi + IPOPT, the paper's reactor, data and closed loop.

This subpackage produces the MPC solutions that the symbolic tree estimators
learn control laws from, as in Mitrai, "Discovering interpretable piecewise
nonlinear model predictive control laws via symbolic decision trees". It
needs the optional ``mpc`` extra (``pip install sktree-symbolic[mpc]``:
casadi, joblib, tqdm); the estimators never import it.

- :class:`NonlinearSystem`: continuous dynamics ``dx/dt = f(x, u)`` or
  discrete-time ones ``x+ = f(x, u)`` written with CasADi operations, with
  state, input and input-rate bounds.
- :class:`NonlinearMPC`: a tracking MPC (the paper's, and more: input
  reference, DARE terminal weight, move penalty from the last applied input,
  soft state constraints, RK4 substeps), built once and solved by IPOPT at
  each state; ``controller(x)`` (or ``controller(x, u_prev)``) is the first
  move.
- The case studies, each a :class:`CaseStudy`: :func:`isothermal_cstr` (the
  paper's reactor), :func:`double_integrator`, :func:`exothermic_cstr`,
  :func:`van_de_vusse_cstr`, :func:`quadcopter`.
- :func:`generate_dataset` with the samplers :func:`grid_states`,
  :func:`uniform_states`, :func:`latin_hypercube_states`: labelled states,
  in parallel through joblib, as an :class:`MPCDataset`.
- :func:`simulate_closed_loop`: any policy on the true plant
  (``solve_ivp``, zero-order hold), as a :class:`ClosedLoopResult` with the
  closed-loop cost, violations and settling time;
  :func:`evaluate_closed_loop` runs it from many initial states (drawn by
  :func:`feasible_initial_states`) in parallel and :func:`closed_loop_loss`
  compares two such runs; :func:`validate_policy` bounds a policy's
  closed-loop success probability from sampled initial states.
- :func:`learn_law`: the whole pipeline from an MPC to a law (labels,
  selection by validation closed loops, on-policy rounds, final validation,
  resumable through a label store), its stages in :class:`Imitation`.
- :class:`SafetyAugmentedPolicy`: a learned law checked at every step on the
  MPC's model against a stored fallback plan (Hose et al.'s safety
  augmentation).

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

from .adapters import CallableController, DoMPCController, as_labeller
from .cases import (
    CaseStudy,
    double_integrator,
    exothermic_cstr,
    isothermal_cstr,
    quadcopter,
    van_de_vusse_cstr,
)
from .certify import certify_law
from .channels import ChannelTrees
from .controller import MPCResult, MPCSolveError, NonlinearMPC
from .data import (
    MPCDataset,
    active_states,
    feasible_initial_states,
    generate_dataset,
    grid_states,
    latin_hypercube_states,
    trajectory_states,
    uniform_states,
)
from .imitate import (
    Imitation,
    ImitationReport,
    Seeds,
    as_case,
    closed_loop_metrics,
    excess_rank,
    law_of,
    learn_law,
)
from .safety import SafetyAugmentedPolicy
from .simulate import (
    ClosedLoopEvaluation,
    ClosedLoopResult,
    PolicyError,
    closed_loop_loss,
    concatenate_evaluations,
    continuous_excess,
    continuous_max_violation,
    evaluate_closed_loop,
    simulate_closed_loop,
)
from .system import NonlinearSystem
from .validate import ValidationResult, clopper_pearson_upper, validate_policy

__all__ = [
    "ChannelTrees",
    "NonlinearSystem",
    "NonlinearMPC",
    "MPCResult",
    "MPCSolveError",
    "CaseStudy",
    "isothermal_cstr",
    "double_integrator",
    "exothermic_cstr",
    "van_de_vusse_cstr",
    "quadcopter",
    "MPCDataset",
    "generate_dataset",
    "grid_states",
    "uniform_states",
    "latin_hypercube_states",
    "ClosedLoopResult",
    "simulate_closed_loop",
    "PolicyError",
    "ClosedLoopEvaluation",
    "evaluate_closed_loop",
    "closed_loop_loss",
    "concatenate_evaluations",
    "continuous_excess",
    "continuous_max_violation",
    "clopper_pearson_upper",
    "feasible_initial_states",
    "validate_policy",
    "ValidationResult",
    "DoMPCController",
    "CallableController",
    "as_labeller",
    "trajectory_states",
    "active_states",
    "learn_law",
    "Imitation",
    "ImitationReport",
    "Seeds",
    "as_case",
    "law_of",
    "closed_loop_metrics",
    "excess_rank",
    "certify_law",
    "SafetyAugmentedPolicy",
]
