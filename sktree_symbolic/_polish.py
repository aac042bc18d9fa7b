"""After a solver: the leaves' LPs solved once more on their samples, and the checks.

Whichever solver produced the partition, every leaf's coefficients come
from one leaf LP (:class:`~sktree_symbolic._leaf.LeafProblem`) on the leaf's
samples, in the solver's scaled units, mapped back to the user's units; the
routing rule must reproduce the solver's assignment exactly, and the
polished objective may not exceed what the solver reported.
"""

from __future__ import annotations

import warnings

import numpy as np

from ._fit_warnings import BoundBindingWarning
from ._leaf import LeafProblem
from ._tree import SymbolicTree, leaves_of
from .solvers import OBJECTIVE_NOISE

__all__ = ["polish", "check_objective", "warn_binding_bounds"]


def polish(root, leaf_problem, scaling, X, w, n_outputs):
    """Re-solve each leaf's LP on its samples (scaled problem), map the
    coefficients to the user's units, and check the routing.

    Returns the :class:`~sktree_symbolic._tree.SymbolicTree` and the sum of
    the leaves' LP costs (scaled units)."""
    leaf_costs = 0.0
    second = None
    for leaf in leaves_of(root):
        reused = _solver_coefficients(leaf, leaf_problem)
        if reused is not None:
            leaf_costs += reused[0]
            leaf.coef = scaling.coef_to_user(reused[1])
            continue
        if leaf_problem.wants_own_rows(len(leaf.samples)):
            own = LeafProblem(*leaf_problem._args, rows=np.sort(leaf.samples), engine="highs")
            cost, coef = own.solve(leaf.samples)
        else:
            cost, coef = leaf_problem.solve(leaf.samples)
        if leaf.cost is not None and cost > leaf.cost * (1 + 1e-9) + 1e-15:
            # The solver reached a cheaper solution of this leaf LP (its cost is exact, from
            # coefficients) than the re-solve did: an ill-conditioned LP (e.g. a coef_bound of
            # 1e5 that binds) can stop in different places within tolerances. Solve it once
            # more from scratch with the other leaf-LP solver and keep the better.
            second = second or leaf_problem.other_engine()
            if second is not None:
                cost2, coef2 = second.solve(leaf.samples)
                if cost2 < cost:
                    cost, coef = cost2, coef2
        leaf_costs += cost
        leaf.coef = scaling.coef_to_user(coef)
    tree = SymbolicTree(root, n_outputs, leaf_problem.Phi.shape[1], n_features=X.shape[1])
    tree.set_node_samples(X, w)
    # The routing rule must reproduce the solver's assignment exactly.
    leaf_of = tree.apply(X)
    for node_id, leaf in zip(np.flatnonzero(tree.is_leaf), leaves_of(root), strict=True):
        if not np.array_equal(np.flatnonzero(leaf_of == node_id), np.sort(leaf.samples)):
            raise RuntimeError(
                "Internal error: routing the training data through the extracted tree "
                "does not reproduce the solver's assignment; please report this."
            )
    return tree, leaf_costs


def _solver_coefficients(leaf, leaf_problem):
    """``(cost, coef)`` of the solver's own coefficients of ``leaf`` (scaled units), or
    ``None`` to solve its LP here.

    A solver may hand over the coefficients of the leaf LP it solved on the leaf's
    samples (``leaf.coef`` with ``leaf.cost``; the greedy fit does on wide problems,
    :func:`~sktree_symbolic.solvers.greedy._known_coefficients`): they are kept when they
    are feasible for ``leaf_problem`` (coefficient and prediction bounds) and their exact
    cost on the leaf's samples is at most the solver's leaf cost (to the tolerance of the
    re-solve's check below), which makes them an optimum of this leaf LP as much as a
    re-solve's.
    """
    if leaf.coef is None or leaf.cost is None:
        return None
    coef = np.asarray(leaf.coef, dtype=np.float64)
    if coef.size != leaf_problem.n_outputs * leaf_problem.Phi.shape[1]:
        return None
    coef = coef.reshape(leaf_problem.n_outputs, leaf_problem.Phi.shape[1])
    if not leaf_problem.satisfies_bounds(coef):
        return None
    cost = leaf_problem.cost(np.sort(np.asarray(leaf.samples, dtype=np.intp)), coef)
    if cost > leaf.cost * (1 + 1e-9) + 1e-15:
        return None
    return cost, coef


def check_objective(report, polished, scaling):
    """The polish re-solves the solver's leaves, so (in the solver's own, scaled
    units) it can only lower the objective, up to LP tolerances; more means the
    solver's solution leaked through its tolerances.

    After a MILP, raise. After the exact or greedy search, which solve the
    same leaf LPs as the polish, two solves of one leaf's samples disagree:
    the leaf LPs are ill-conditioned. A greedy tree claims no optimum, so it
    is kept, with a warning; the exact search's certificate rests on those
    LPs, so it raises.
    """
    reported = report.objective
    if reported is None or polished <= (
            reported + 1e-6 * max(abs(polished), abs(reported)) + OBJECTIVE_NOISE):
        return
    found = (f"The extracted tree's objective {scaling.objective_to_user(polished)!r} exceeds "
             f"the objective {scaling.objective_to_user(reported)!r} the {report.solver!r} "
             "solver reported for the same partition")
    if report.solver not in ("exact", "greedy"):
        raise RuntimeError(
            f"{found}: the MILP solver's solution leaks through its tolerances. Tighten "
            "them, e.g. method=MILP(options={'mip_feasibility_tolerance': 1e-10}) for HiGHS, "
            "or narrow coef_bound / prediction_bounds."
        )
    message = (
        f"{found}: solved twice on the same samples, a leaf LP stopped at different "
        "costs, so the leaf LPs are ill-conditioned (basis functions almost collinear on "
        "the data, e.g. of features far from 0 against their spread, or a wide coef_bound "
        "that binds). Centre and scale the features, narrow coef_bound, or choose a basis "
        "whose functions differ more on the data."
    )
    if report.solver == "exact":
        raise RuntimeError(message)
    warnings.warn(f"{message} The greedy tree is returned with its polished objective.",
                  RuntimeWarning, stacklevel=5)


def warn_binding_bounds(tree, problem, X, coef_bounds, prediction_bounds, basis_names):
    """Warn when ``coef_bound`` or ``prediction_bounds`` changes the optimum."""
    lo, hi = coef_bounds
    coef = tree.coef3[tree.is_leaf]
    atol = 1e-9 * max(abs(lo), abs(hi))
    at_bound = np.isclose(coef, hi, rtol=1e-7, atol=atol) | np.isclose(
        coef, lo, rtol=1e-7, atol=atol)
    at_bound &= coef != 0
    if at_bound.any():
        leaf, o, k = (int(v) for v in np.argwhere(at_bound)[0])
        node = int(np.flatnonzero(tree.is_leaf)[leaf])
        warnings.warn(
            f"coef_bound=({lo:g}, {hi:g}) binds: {int(at_bound.sum())} coefficient(s) of "
            f"the optimum sit at the bound (e.g. leaf {node}, output {o}, basis function "
            f"{basis_names[k]!r} = {coef[leaf, o, k]:g}), so the fit is limited by "
            "it. Widen coef_bound (or rescale the inputs).",
            BoundBindingWarning,
            stacklevel=5,
        )
    if prediction_bounds is None:
        return
    # Binding means the leaves would be cheaper without the bounds.
    free = LeafProblem(problem.Phi, problem.Y, problem.sample_weight,
                       problem.output_weight, (problem.coef_lower, problem.coef_upper),
                       problem.coef_penalty, None, censored=problem.censored)
    leaf_of = tree.apply(X)
    bounded = problem.leaf_problem()
    for node in np.flatnonzero(tree.is_leaf):
        samples = np.flatnonzero(leaf_of == node)
        with_bounds, _ = bounded.solve(samples)
        without, _ = free.solve(samples)
        if without < with_bounds - 1e-7 * max(with_bounds, 1e-12):
            p_lo, p_hi = prediction_bounds
            warnings.warn(
                f"prediction_bounds=({p_lo:g}, {p_hi:g}) bind: leaf {int(node)} would "
                f"fit its samples better without them (objective term "
                f"{with_bounds * problem.scaling.objective_scale:.6g} instead of "
                f"{without * problem.scaling.objective_scale:.6g}). Widen them if the "
                "law need not stay within them.",
                BoundBindingWarning,
                stacklevel=5,
            )
            return
