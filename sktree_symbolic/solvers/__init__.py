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

__all__ = ["SolveReport", "SOLVERS", "get_solver", "choose_method", "run",
           "AUTO_EXACT_MAX_LEAF_LPS", "MILP_SEED_SHARE", "OBJECTIVE_NOISE", "relative_gap",
           "within_gap"]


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


OBJECTIVE_NOISE = 1e-9
"""Differences of scaled objectives (of order 1: :mod:`sktree_symbolic._problem`)
at most this large are solver noise: the leaf LPs that recompute a tree's
objective and the MILP solver's bound both carry tolerances of about this
size, so such a gap is closed (:func:`relative_gap`)."""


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


AUTO_EXACT_MAX_LEAF_LPS = 2_000_000
"""``method="auto"`` runs the exact search when its worst-case leaf-LP count
(:func:`~sktree_symbolic.solvers.exact.estimated_leaf_lps`) is at most this,
the greedy fit otherwise. 300 samples of 3 features at depth 2 (an estimate
of 1.6e6) took 10.6 s with the exact search, 1000 samples of 5 features (5e7)
did not finish in 290 s (one run each on this 2-core machine, loaded,
2026-12-16, ``python benchmarks/default_fit.py``)."""


AUTO_OBLIQUE_MAX_MILP_SIZE = 120
"""With ``split_type="oblique"`` (which the exact search does not take),
``method="auto"`` runs the MILP when ``n_samples * 2**max_depth`` is at most
this, the greedy fit otherwise. The oblique MILP's relaxation is weak: on 60
samples it proved depth 1 in 3 to 15 s on four of five problems and depth 2
on none within 30 s (gaps of 56 to 99.7 %, docs/oblique.md), so 120 is depth 1
on 60 samples."""


def choose_method(problem):
    """The method ``method="auto"`` runs on ``problem``.

    ``"exact"`` unless its worst-case number of leaf LPs
    (:func:`~sktree_symbolic.solvers.exact.estimated_leaf_lps`), each priced
    by its size (:func:`~sktree_symbolic.solvers.exact.leaf_lp_price`: many
    basis functions make every LP dearer), exceeds
    :data:`AUTO_EXACT_MAX_LEAF_LPS` (:func:`~sktree_symbolic.solvers.exact.exact_search_fits`);
    then ``"greedy"`` (whose cost is bounded
    by its thinned candidates: at most ``(2^D - 1) 2 p max_thresholds`` leaf
    LPs). The MILP is never chosen: where the exact search is too large, the
    MILP did not close its gap within minutes either (docs/scaling.md). The
    rule reads the data's size only, never the clock, so it is deterministic.
    """
    from .exact import exact_search_fits

    if problem.settings.split_type == "oblique":
        small = problem.n_samples * 2**problem.max_depth <= AUTO_OBLIQUE_MAX_MILP_SIZE
        return "milp" if small else "greedy"
    fits = exact_search_fits(problem.X, problem.max_depth, problem.n_basis, problem.n_outputs)
    return "exact" if fits else "greedy"


MILP_SEED_SHARE = 0.2
"""Share of the time left that ``method="milp"`` under a ``time_limit`` gives
the exact search to find the MILP's start: HiGHS then returns at least that
tree, where unseeded it stopped with trees 4 to 12 times worse
(docs/exact_vs_milp.md). Without a time limit the start did not shorten the
solve, so it is not used."""


def run(problem, method):
    """Solve ``problem`` with ``method`` (not ``"auto"``), composite methods included.

    * ``"exact"``, ``"greedy"``: the solver itself; ``"greedy"`` with
      ``settings.refine="milp"`` then starts the MILP from the greedy tree
      for the rest of the time.
    * ``"milp"``: with a time limit, depth above 0, HiGHS and axis-aligned
      splits, the exact search runs first for :data:`MILP_SEED_SHARE` of the time and its tree
      starts the MILP; otherwise the MILP alone.

    Returns
    -------
    root : Split or Leaf or None
    report : SolveReport
        The last stage's report; ``stats["stages"]`` lists every stage's
        ``(solver, status, solve_time)``.
    """
    from dataclasses import replace

    stages = []

    def stage(name, prob, start=None):
        root, report = get_solver(name)(prob, start=start)
        stages.append((report.solver, report.status, report.solve_time))
        return root, report

    settings = problem.settings
    if method == "greedy":
        root, report = stage("greedy", problem)
        if settings.refine == "milp" and problem.max_depth > 0 and not report.is_optimal:
            root, report = stage("milp", problem, start=root)
    elif method == "milp":
        seeded = (problem.deadline.end is not None and problem.max_depth > 0
                  and settings.solver == "highs" and settings.split_type == "axis")
        start = None
        if seeded:
            seed_problem = replace(problem, deadline=problem.deadline.fraction(MILP_SEED_SHARE))
            start, _ = stage("exact", seed_problem)
        root, report = stage("milp", problem, start=start)
    else:
        root, report = stage(method, problem)
    if report.solver not in ("exact", "greedy") and root is not None:
        root, report = _canonical(problem, root, report, stage)
    report.stats["stages"] = stages
    return root, report


TIE_TOLERANCE = 1e-9
"""Relative difference of two objectives below which they are a tie."""


def _canonical(problem, root, report, stage):
    """The tie-break applied after the MILP: the exact search's tree, where it fits.

    Equal-cost optima are common (mirror-image subtrees, thresholds between
    the same samples on two features) and which one a MILP solver returns
    depends on its path (threads, the start, the machine's speed under a time
    limit). Where ``method="auto"`` would run the exact search, it runs now
    for the time left; when it finishes (or finds a tree as cheap as the
    MILP's within :data:`TIE_TOLERANCE`), its tree is returned: among the
    optimal trees, the first in the exact search's order (a leaf before a
    split, shallower trees first, features increasing, thresholds in its
    bisection order), so
    the tree is a function of the data alone. Otherwise the MILP's tree
    stays. The exact search's proven bound is kept when it finished (the
    MILP's bound is only as good as its tolerances).
    """
    if choose_method(problem) != "exact" or problem.deadline.expired() or (
            problem.settings.split_type != "axis"):
        return root, report
    exact_root, exact_report = stage("exact", problem)
    if exact_root is None or exact_report.objective is None:
        return root, report
    objective = report.objective
    ties = objective is None or exact_report.objective <= objective + TIE_TOLERANCE * max(
        abs(objective), 1.0)
    if not (exact_report.is_optimal or ties):
        return root, report
    exact_report.model_size = report.model_size
    exact_report.solver = report.solver
    if not exact_report.is_optimal and report.bound is not None:
        exact_report.bound = max(report.bound, exact_report.bound or 0.0)
        exact_report.is_optimal = report.is_optimal
    exact_report.status = report.status
    exact_report.time_limit_reached = report.time_limit_reached and not exact_report.is_optimal
    return exact_root, exact_report
