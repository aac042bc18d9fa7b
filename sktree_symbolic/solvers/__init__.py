"""Solvers of the symbolic decision tree problem: one interface, a registry.

Every solver is a function

``solve(problem, *, start=None) -> (root, report)``

taking a :class:`~sktree_symbolic._problem.TreeProblem` (scaled data,
penalties, bounds, depth, the fit's :class:`~sktree_symbolic._problem.Deadline`
and the method's settings) and, optionally, a start tree (``Split``/``Leaf``
nodes with the training samples of every node, e.g. another solver's result),
and returning the tree's structure as ``Split``/``Leaf`` nodes, every node
with its training samples (``None`` if no tree was found), and a
:class:`SolveReport` whose objective and bound are in the problem's (scaled)
units. A solver honours ``problem.deadline``: it returns by its end with the
best tree it has, or the start tree if it found none better.

The estimator then maps thresholds back to the user's units, re-solves every
leaf's LP on its samples (``sktree_symbolic._leaf``) and checks the result,
whichever solver produced the structure. :data:`SOLVERS` maps each method
name to its solve function, and :func:`choose_method` is the one rule of
``method="auto"``.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field

__all__ = ["SolveReport", "SOLVERS", "get_solver", "choose_method"]


@dataclass
class SolveReport:
    """What a solver reports about its search.

    Attributes
    ----------
    solver : str
        Name of the solver (``"highs"``, ``"gurobi"``, ``"exact"``, ...).
    status : str
        The solver's own termination condition, as text.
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
    """

    solver: str
    status: str
    is_optimal: bool
    has_solution: bool
    objective: float | None
    bound: float | None
    solve_time: float
    time_limit_reached: bool
    model_size: tuple | None = None
    proven_over: str = "all splits"
    stats: dict = field(default_factory=dict)


# Method name -> module whose ``solve(problem, *, start=None)`` implements it.
# Imported on first use: Pyomo takes seconds to import.
SOLVERS = {
    "milp": ".milp",
    "exact": ".exact",
    "greedy": ".greedy",
}


def get_solver(method):
    """The ``solve`` function of ``method`` (a key of :data:`SOLVERS`)."""
    try:
        module = SOLVERS[method]
    except KeyError:
        raise ValueError(
            f"method={method!r} is not a solver; choose one of {sorted(SOLVERS)} or 'auto'."
        ) from None
    return importlib.import_module(module, __name__).solve


def choose_method(problem):
    """The method ``method="auto"`` runs on ``problem``.

    ``"exact"`` unless its worst-case number of leaf LPs
    (:func:`~sktree_symbolic.solvers.exact.estimated_leaf_lps`) exceeds
    :data:`~sktree_symbolic.solvers.exact.AUTO_MAX_LEAF_LPS`; then ``"greedy"``
    (whose cost is bounded by its thinned candidates). The MILP is never
    chosen: where the exact search is too large, the MILP did not close its
    gap within minutes either (docs/scaling.md), and the greedy fit returns a
    tree in a time that grows linearly with the data.
    """
    from .exact import exact_search_fits

    return "exact" if exact_search_fits(problem.X, problem.max_depth) else "greedy"
