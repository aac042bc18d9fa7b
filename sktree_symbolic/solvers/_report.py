"""What a solver returns besides the tree: :class:`SolveReport` and its :class:`Status`.

A leaf module (it imports nothing of the package), so that every solver, the
plan (:mod:`sktree_symbolic.solvers`) and the estimator read one definition
without importing each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import StrEnum

__all__ = ["Status", "SolveReport", "OBJECTIVE_NOISE", "relative_gap", "within_gap"]


class Status(StrEnum):
    """How a solver (or a whole plan) ended: the termination condition.

    In the manner of ``pyomo.contrib.appsi``'s ``TerminationCondition``, one
    vocabulary for every solver; the solver's own words (HiGHS's
    ``"Solution limit reached"``, a Pyomo termination condition) are
    :attr:`SolveReport.message`. A member is a ``str`` (``str(Status.OPTIMAL)
    == "optimal"``), so it prints, compares and serialises as its value.
    """

    OPTIMAL = "optimal"
    """The tree is proven optimal within ``mip_gap`` (over the candidates the
    report's ``proven_over`` names)."""
    TIME_LIMIT = "time_limit"
    """Stopped by the fit's deadline; the best tree found is returned."""
    WORK_LIMIT = "work_limit"
    """Stopped by a limit other than time (HiGHS's node, iteration or
    solution limit, set through ``solver_options``); the best tree found is
    returned."""
    HEURISTIC = "heuristic"
    """Finished without a proof of optimality: the greedy fit's normal end,
    or a MILP solver that stopped for another reason with its gap open."""
    INFEASIBLE = "infeasible"
    """The solver proved that its model has no solution (it returns no tree
    of its own)."""
    ERROR = "error"
    """The solver failed (a model, presolve or solve error)."""


OBJECTIVE_NOISE = 1e-9
"""Differences of scaled objectives (of order 1: :mod:`sktree_symbolic._problem`)
at most this large are solver noise: the leaf LPs that recompute a tree's
objective and the MILP solver's bound both carry tolerances of about this
size, so such a gap is closed (:func:`relative_gap`)."""


@dataclass
class SolveReport:
    """What a solver reports about its search.

    Attributes
    ----------
    solver : str
        Name of the solver that produced the tree (``"highs"``, ``"gurobi"``,
        ``"exact"``, ``"greedy"``).
    status : Status
        How the search ended.
    is_optimal : bool
        Optimality was proved (within the requested gap).
    has_solution : bool
        A feasible tree was found.
    objective : float or None
        Objective of the solver's incumbent, as the solver computed it.
    bound : float or None
        Proven lower bound on the optimum.
    solve_time : float
        Seconds spent in the search.
    time_limit_reached : bool
        The search stopped at ``time_limit``.
    model_size : tuple of int or None
        ``(n_variables, n_constraints, n_binary)`` of the MILP as last solved;
        ``None`` when no MILP was solved.
    proven_over : str
        What ``bound`` is a bound over: ``"all splits"``, or
        ``"candidate thresholds"`` when the candidates were thinned.
    stats : dict
        Solver-specific counters (leaf LPs solved, cache hits, ...).
    message : str or None
        The solver's own words for how it ended (``None``: ``str(status)``).
    stage : str or None
        The stage of the plan (:func:`sktree_symbolic.solvers.plan`) whose
        tree this is; set by :func:`sktree_symbolic.solvers.run`.
    """

    solver: str
    status: Status
    is_optimal: bool
    has_solution: bool
    objective: float | None
    bound: float | None
    solve_time: float
    time_limit_reached: bool
    model_size: tuple | None = None
    proven_over: str = "all splits"
    stats: dict = field(default_factory=dict)
    message: str | None = None
    stage: str | None = None

    def __post_init__(self):
        self.status = Status(self.status)
        if self.message is None:
            self.message = str(self.status)


def relative_gap(objective, bound):
    """The relative gap ``(objective - bound) / |objective|`` of scaled objectives.

    It is 0 when the difference is at most :data:`OBJECTIVE_NOISE` (the
    absolute part of the rule: a proven optimum recomputed by the leaf LPs
    lies a few ulps above the solver's bound, and a zero objective has no
    relative gap), infinite without a bound or with a zero objective above
    its bound. With :func:`within_gap` this is the rule of every solver and
    of the estimator's ``mip_gap_`` and ``is_optimal_``; it has the form of
    HiGHS's own stopping rule (closed when the absolute gap is at most
    ``mip_abs_gap`` or the relative one at most ``mip_rel_gap``), with the
    absolute tolerance the package's noise floor, not HiGHS's option.
    """
    if objective is None or bound is None:
        return float("inf")
    diff = objective - bound
    if diff <= OBJECTIVE_NOISE:
        return 0.0
    return diff / abs(objective) if objective != 0 else float("inf")


def within_gap(objective, bound, mip_gap):
    """Whether ``bound`` proves ``objective`` optimal within the relative gap ``mip_gap``.

    :func:`relative_gap` at most ``mip_gap`` (with a relative ``1e-9`` for
    the rounding of the division): with ``mip_gap=0``, a gap closed up to
    :data:`OBJECTIVE_NOISE`.
    """
    return relative_gap(objective, bound) <= mip_gap * (1 + 1e-9)
