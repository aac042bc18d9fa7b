"""Solvers of the symbolic decision tree problem.

Each solver takes the training arrays and returns the tree's structure (a
``Split``/``Leaf`` root, see ``sktree_symbolic._tree``) with the training
samples of every leaf, plus a :class:`SolveReport`. The estimator then
re-solves every leaf's LP on its samples (``sktree_symbolic._leaf``) and checks
the result, whichever solver produced the structure.
"""

from dataclasses import dataclass

__all__ = ["SolveReport"]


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
    """

    solver: str
    status: str
    is_optimal: bool
    has_solution: bool
    objective: float | None
    bound: float | None
    solve_time: float
    time_limit_reached: bool
