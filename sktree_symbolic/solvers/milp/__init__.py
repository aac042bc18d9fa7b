"""The MILP solver: ``solve(problem, *, start=None) -> (root, report)``.

The model (:mod:`.formulation`, math in its docstring) is built from the
scaled :class:`~sktree_symbolic._problem.TreeProblem` and solved with HiGHS
directly through highspy (:mod:`.highs`), or written as a Pyomo model for
another solver (:mod:`.pyomo`). :func:`solve` adds what every backend shares:

* a known tree before the solve: the start, if given, or the root leaf,
  whichever is better. Its objective :math:`U` tightens the model's bounds
  (:func:`.formulation.tightened_bounds`) and it is the MIP start, mapped
  into the model's canonical form (:func:`.tree_ids.canonical_tree`) and
  checked against every row before HiGHS sees it;
* lazy prediction bounds: the model is solved without the rows (8); the rows
  of the samples where a reachable node's expression leaves the bounds are
  added and the model solved again (from the best tree so far), until there
  are none. Each model solved is a relaxation of the full one, so its bound is
  valid; every round's tree is made feasible by its leaf LPs;
* honest numbers: the returned tree's objective is recomputed by the leaf LPs
  of its partition (the same LPs as the estimator's polish; up to their
  tolerances never above the solver's incumbent), the bound is the solver's,
  and ``is_optimal`` holds only when the gap between the two is at most
  ``mip_gap`` (:func:`~sktree_symbolic.solvers.within_gap`, the rule of every
  solver and of the estimator); the report's
  :class:`~sktree_symbolic.solvers.Status` says how the solve ended and its
  ``message`` the solver's own words;
* loose coefficient bounds: when they make the error big-M huge against the
  (scaled) targets, so that HiGHS's integrality tolerance times the big-M can
  hide errors, a warning names ``coef_bound`` and the problem is first solved
  with the scaled coefficients within :data:`TRUSTED_COEF` for
  :data:`TRUSTED_SHARE` of the time left; its tree starts the full model,
  whose bound is the one reported (a sub-stage of this one solve: whether it
  runs depends on the model's big-M, known only once the model is built);
* one clock: building, every round and the leaf LPs read
  ``problem.deadline``.

A start tree is the caller's: the plan (:func:`sktree_symbolic.solvers.plan`)
starts the MILP from the exact search's tree under a time limit, and an
oblique model from the oblique greedy tree.
"""

from __future__ import annotations

import logging
import time
import warnings
from dataclasses import replace

import numpy as np

from ..._tree import Leaf, count_splits, leaves_of
from .._report import SolveReport, Status, relative_gap, within_gap
from .formulation import (
    build_model,
    effective_depth,
    infeasibilities,
    model_nonzeros,
    prediction_bound_rows,
    prediction_bound_violations,
)
from .highs import HIGHS_DEFAULTS, HighsSession, check_options
from .pyomo import available_solvers  # Pyomo itself is imported only when a solver is probed
from .tree_ids import canonical_tree, extract_tree, start_vector

__all__ = ["solve", "check_depth", "check_settings", "available_solvers", "HIGHS_DEFAULTS",
           "MAX_MODEL_NONZEROS", "TRUSTED_SHARE", "tree_objective", "MilpSolver", "SOLVER"]

MAX_MODEL_NONZEROS = 5_000_000
"""Largest model :func:`check_depth` lets :func:`solve` build, in nonzeros of the
constraint matrix (:func:`.formulation.model_nonzeros`): a few hundred MB while it
is built and passed to HiGHS, and seconds of building
(:data:`BUILD_SECONDS_PER_NONZERO`)."""

BUILD_SECONDS_PER_NONZERO = 1e-6
"""Time to build the model and pass it to HiGHS, per nonzero (measured in
docs/solver_plan.md): with less time left than that, :func:`solve` returns the
tree it has without building."""

LARGE_BIG_M = 1e6
"""Above this (scaled) big-M of (7), the integrality tolerance times the big-M
is no longer small against the scaled targets (of size 1): :func:`solve` warns."""

TRUSTED_COEF = 100.0
"""With a big-M above :data:`LARGE_BIG_M`, :func:`solve` first solves the problem
with every scaled coefficient within ``[-TRUSTED_COEF, TRUSTED_COEF]`` (scaled
columns and targets are of size 1, so this still allows predictions 100 times
the targets' range per column) for :data:`TRUSTED_SHARE` of the time left, and
starts the full model from its tree: the full model's bound is the one
reported, so the gap stays honest, and the tree is at least the restricted
optimum."""

TRUSTED_SHARE = 0.5
"""Share of the time left that the restricted model of :data:`TRUSTED_COEF` gets."""

_HIGHS_NAMES = ("highs", "appsi_highs")  # appsi_highs: an alias of the direct path

log = logging.getLogger(__name__)


def _nonzeros(problem, depth):
    return model_nonzeros(problem.n_samples, len(problem.splittable), depth, problem.n_basis,
                          problem.n_outputs)


def check_depth(problem):
    """Raise ``ValueError`` before anything is built if the model of ``problem`` is too large.

    The model's depth is :func:`.formulation.effective_depth` (``max_depth``
    capped by what the data can use); its size is limited by
    :data:`MAX_MODEL_NONZEROS` (an oblique model, :mod:`.oblique`, has the same
    routing rows and twice the split columns: the same estimate).
    """
    depth = effective_depth(problem)
    size = _nonzeros(problem, depth)
    if size <= MAX_MODEL_NONZEROS:
        return
    largest = 0
    while largest < depth and _nonzeros(problem, largest + 1) <= MAX_MODEL_NONZEROS:
        largest += 1
    raise ValueError(
        f"max_depth={problem.max_depth} is too deep for method='milp' on this data: its model "
        f"would have about {size:.3g} nonzeros (limit {MAX_MODEL_NONZEROS:.0e}). The MILP takes "
        f"max_depth <= {largest} for {problem.n_samples} samples; use a smaller max_depth, or "
        "method='exact' or 'greedy'."
    )


def tree_objective(root, problem, leaf_problem):
    """Objective of ``root``'s partition with every leaf's LP solved; sets ``coef`` and ``cost``.

    The same leaf LP as the estimator's polish, so the objective reported is
    the one the fitted tree has (solved to HiGHS's tolerances, so its
    coefficients can differ from the MILP's by those: docs/milp_fit.md).
    """
    total = problem.split_penalty * count_splits(root)
    for leaf in leaves_of(root):
        leaf.cost, leaf.coef = leaf_problem.solve(leaf.samples)
        total += leaf.cost
    return float(total)


def _oblique(problem):
    """Whether ``problem`` takes the oblique model (with one splittable feature an oblique
    split is an axis split, and the axis model is the same problem)."""
    return problem.settings.split_type == "oblique" and len(problem.splittable) >= 2


def _build_model(problem, upper_objective=None):
    if _oblique(problem):
        from . import oblique

        return oblique.build_model(problem, upper_objective=upper_objective)
    return build_model(problem, upper_objective=upper_objective)


def _session(model, settings, options):
    if settings.solver in _HIGHS_NAMES:
        return HighsSession(model, settings.mip_gap, settings.threads, options,
                            bool(settings.verbose))
    from .pyomo import PyomoSession

    return PyomoSession(model, settings.solver, settings.mip_gap, settings.threads, options,
                        bool(settings.verbose))


def check_settings(settings):
    """Raise ``ValueError`` on a MILP solver that is not reachable or a bad HiGHS option.

    Returns the options (a dict) :func:`solve` passes on.
    """
    options = dict(settings.solver_options or {})
    if settings.solver in _HIGHS_NAMES:
        check_options(options)
    else:
        from .pyomo import check_pyomo_solver

        check_pyomo_solver(settings.solver)
    return options


def solve(problem, *, start=None):
    """Solve the MILP of ``problem``; see the module docstring.

    Parameters
    ----------
    problem : TreeProblem
    start : Split or Leaf, optional
        A tree with samples on every node; the result is at least as good.

    Returns
    -------
    root : Split or Leaf
        Every node with ``samples``, every leaf with ``coef`` and ``cost``
        (scaled units).
    report : SolveReport
        ``stats`` holds ``gap``, ``rounds``, ``start_accepted`` (HiGHS took
        the MIP start as its first incumbent; ``None`` without one),
        ``start_infeasible`` (row families the mapped start violated, normally
        empty), ``rerouted`` (the solver's assignment leaked through a big-M
        and samples were routed by its thresholds), ``depth`` (the model's
        depth), ``solver_seconds`` (time inside the solver) and ``max_big_m``
        (see :data:`LARGE_BIG_M`).
    """
    t0 = time.perf_counter()
    settings = problem.settings
    check_depth(problem)
    options = check_settings(settings)
    deadline = problem.deadline
    leaf_problem = problem.leaf_problem()

    best = Leaf(samples=np.arange(problem.n_samples))
    best_obj = tree_objective(best, problem, leaf_problem)
    if start is not None:
        start_obj = tree_objective(start, problem, leaf_problem)
        if start_obj < best_obj:
            best, best_obj = start, start_obj
    stats = {"rounds": 0, "start_accepted": None, "start_infeasible": [], "rerouted": False,
             "solver_seconds": 0.0}
    report = SolveReport(solver=settings.solver, status=Status.HEURISTIC, message="not started",
                         is_optimal=False, has_solution=True, objective=best_obj, bound=None,
                         solve_time=0.0, time_limit_reached=False, stats=stats)
    if problem.max_depth == 0 or not problem.splittable or effective_depth(problem) == 0:
        # One leaf is the only tree: its LP is the proof.
        stats["depth"] = 0
        return _finish(report, best, best_obj, best_obj, settings.mip_gap, t0, "single leaf")
    remaining = deadline.remaining()
    if remaining is not None and remaining < BUILD_SECONDS_PER_NONZERO * _nonzeros(
            problem, effective_depth(problem)):
        report.time_limit_reached = True
        return _finish(report, best, best_obj, None, settings.mip_gap, t0,
                       "time limit: no time left to build the model")

    incumbent = {"tree": best, "objective": best_obj}
    model = _build_model(problem, upper_objective=best_obj)
    stats["depth"] = model.depth
    stats["max_big_m"] = float(max(np.max(m) for m in model.big_m))
    if stats["max_big_m"] > LARGE_BIG_M:
        warnings.warn(
            f"The MILP's error big-M is {stats['max_big_m']:.3g} times the largest |y|: "
            "coef_bound lets a leaf predict that far from the targets, and HiGHS's integrality "
            "tolerance times it can hide errors, so the MILP may not prove the optimum (its "
            "gap says so). Narrow coef_bound or set prediction_bounds.", RuntimeWarning,
            stacklevel=2)
        # First the trusted region: the same problem with |c'| <= TRUSTED_COEF, whose
        # trees are trees of the full problem (their leaves re-solved with its bounds).
        trusted = replace(problem, coef_lower=np.maximum(problem.coef_lower, -TRUSTED_COEF),
                          coef_upper=np.minimum(problem.coef_upper, TRUSTED_COEF))
        small = _build_model(trusted)
        stats["trusted_rounds"] = _rounds(small, _session(small, settings, options),
                                          deadline.fraction(TRUSTED_SHARE), incumbent, problem,
                                          leaf_problem, report, settings.mip_gap)[0]
    rounds, bound = _rounds(model, _session(model, settings, options), deadline, incumbent,
                            problem, leaf_problem, report, settings.mip_gap)
    report.model_size = model.size()
    if getattr(model, "oblique", False):
        # the model holds the hyperplanes that separate their two sides by split_margin only
        report.proven_over = "oblique splits with split_margin"
    return _finish(report, incumbent["tree"], incumbent["objective"], bound, settings.mip_gap, t0)


def _rounds(model, session, deadline, incumbent, problem, leaf_problem, report, mip_gap):
    """Solve ``model`` from the incumbent, adding rows (8) where they are violated, until
    none are, the gap closes or the deadline passes. Updates ``incumbent`` (a dict with
    ``tree`` and ``objective``) and ``report``; returns ``(rounds, bound)``, the bound
    valid for ``model``'s problem."""
    stats = report.stats
    bound, rounds = None, 0
    while True:
        remaining = deadline.remaining()
        if remaining is not None and remaining <= 0:
            report.time_limit_reached = True
            break
        canon = canonical_tree(model, incumbent["tree"])
        x0, _ = start_vector(model, canon, leaf_problem)
        bad = infeasibilities(model, x0)
        if bad:  # a bug in the mapping; HiGHS would drop the start
            log.warning("the MIP start violates %s; HiGHS will not use it", bad)
            stats["start_infeasible"] = bad
        run = session.solve(remaining, x0)
        rounds += 1
        stats["rounds"] += 1
        stats["solver_seconds"] += run.seconds
        if stats["start_accepted"] is None:
            stats["start_accepted"] = run.start_accepted
        report.status, report.message = run.status, run.message
        report.time_limit_reached = run.time_limit_reached
        if run.bound is not None:
            bound = run.bound if bound is None else max(bound, run.bound)
        if run.x is None:
            break
        tree = extract_tree(model, run.x)
        stats["rerouted"] |= model.rerouted
        obj = tree_objective(tree, problem, leaf_problem)
        if obj < incumbent["objective"]:
            incumbent["tree"], incumbent["objective"] = tree, obj
        violated = prediction_bound_violations(model, run.x)
        if violated.size == 0 or within_gap(incumbent["objective"], bound, mip_gap):
            break
        if run.time_limit_reached:
            report.message += " (prediction bounds violated at the time limit)"
            break
        rows = prediction_bound_rows(model, violated)
        log.debug("prediction bounds violated at %d samples; solving again", violated.size)
        if not rows.n_rows:  # pragma: no cover - the solver ignored its own rows
            raise RuntimeError("The solver's solution violates prediction bounds already in the "
                               "model; tighten its feasibility tolerance via solver_options.")
        model.rows.append(rows)
        session.add_rows(rows)
    return rounds, bound


def _finish(report, best, best_obj, bound, mip_gap, t0, message=None):
    """Fill the report from the best tree and the best bound; ``is_optimal`` from the gap.

    The status is the package's verdict: :attr:`~Status.OPTIMAL` exactly when
    the gap is closed by :func:`~sktree_symbolic.solvers.within_gap` (a solver
    that called its solution optimal with a wider gap is
    :attr:`~Status.HEURISTIC`), else :attr:`~Status.TIME_LIMIT` at the
    deadline, else the solver's own (a work limit, infeasible, an error).
    """
    report.objective = best_obj
    report.bound = None if bound is None else min(bound, best_obj)
    report.stats["gap"] = relative_gap(best_obj, bound)
    report.is_optimal = within_gap(best_obj, bound, mip_gap)
    if message is not None:
        report.message = message
    if report.is_optimal:
        report.status = Status.OPTIMAL
    elif report.time_limit_reached:
        report.status = Status.TIME_LIMIT
    elif report.status is Status.OPTIMAL:
        report.status = Status.HEURISTIC
    report.stats["message"] = report.message
    report.solve_time = time.perf_counter() - t0
    return best, report


class MilpSolver:
    """The MILP as a registered solver (:data:`sktree_symbolic.solvers.SOLVERS`)."""

    name = "milp"

    def available(self):
        """Whether HiGHS (``highspy``, the default backend) imports; other backends
        are checked by :func:`check_settings`."""
        try:
            import highspy  # noqa: F401
        except ImportError:  # pragma: no cover - a dependency of the package
            return False
        return True

    def supports(self, problem):
        """Why the MILP cannot take ``problem``, or ``None``: a model too large
        (:func:`check_depth`), an unreachable solver or a bad option
        (:func:`check_settings`)."""
        try:
            check_settings(problem.settings)
            check_depth(problem)
        except ValueError as err:
            return str(err)
        return None

    def check_settings(self, settings):
        """:func:`check_settings`."""
        return check_settings(settings)

    def solve(self, problem, *, start=None):
        """:func:`solve`."""
        return solve(problem, start=start)


SOLVER = MilpSolver()

