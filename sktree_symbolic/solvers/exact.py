r"""An exact combinatorial solver: dynamic programming over nodes with bounds.

The problem
-----------
Every term of the objective is a sum over leaves: a leaf holding the samples
:math:`S` costs

.. math::

    \ell(S) = \min_c \sum_o \omega_o \Big(\sum_{i \in S} w_i |y_{io} - \Phi_i c_o|
        + \lambda_m \lVert c_o \rVert_1\Big)

(the leaf LP of :class:`~sktree_symbolic._leaf.LeafProblem`, within the
coefficient and prediction bounds), and each branching node costs
:math:`\lambda_c`. With axis-aligned splits the samples of a node are fixed by
the splits on its path, and only the midpoints between consecutive distinct
values of a feature among the node's samples give different partitions. So the
optimum is the dynamic program

.. math::

    T(S, 0) = \ell(S), \qquad
    T(S, d) = \min\Big(\ell(S),\; \lambda_c + \min_{f, t}
        \big[T(L_{ft}, d - 1) + T(R_{ft}, d - 1)\big]\Big)

with :math:`L_{ft} = \{i \in S: x_{if} < t\}`, :math:`R_{ft} = S \setminus
L_{ft}`, and the answer is :math:`T(\{1..n\}, D)`.

Bounds
------
All costs are non-negative and adding samples to a leaf never lowers its cost,
so :math:`T(\cdot, d)` is monotone: :math:`S' \subseteq S \Rightarrow T(S', d)
\le T(S, d)` (restrict the best tree of :math:`S` to :math:`S'`). Along the
thresholds of one feature, in increasing order, the left sets grow and the
right sets shrink, hence for :math:`t < t'`

.. math::

    T(L_t, d) \le T(L_{t'}, d), \qquad T(R_t, d) \ge T(R_{t'}, d).

The search is a depth-first branch and bound on this recursion. A node is
solved against an upper bound :math:`u` (the best tree found so far for it,
or what its parent can afford) and either returns :math:`T(S, d)` exactly, if
it is below :math:`u`, or a proven lower bound :math:`\ge u`.

* Iterative deepening: at depth :math:`d \ge 2` the node first solves
  :math:`T(S, d-1)` (a valid tree of depth :math:`d`) and then the root split
  of that tree with children of depth :math:`d-1`; both tighten :math:`u`
  before the thresholds are searched.
* For each feature the thresholds :math:`t_0 < \dots < t_{m-1}` are searched
  by bisection: the two ends first, then the middle of every gap between two
  evaluated thresholds :math:`t_a < t_b`. By monotonicity every threshold in
  the gap costs at least :math:`\lambda_c + \underline{T}(L_{t_a}) +
  \underline{T}(R_{t_b})` (:math:`\underline{T}` the exact cost or bound
  found for the set), and the whole gap is discarded once that reaches
  :math:`u`. A threshold is evaluated by solving the right child against
  :math:`u - \lambda_c - \underline{T}(L_{t_a})`, then the left one against
  :math:`u - \lambda_c - T(R_t)`.
* A node whose leaf costs at most :math:`\lambda_c` is a leaf (a split costs
  at least that).
* From depth 2 and 100 samples (:data:`SOLVE_DEPTH_ONE_FROM`) a depth-1
  subproblem below the root is searched to its optimum whatever its caller's
  bound, so it is searched once: its parents' sweeps query it again and again
  under growing bounds, and a bound "not below the last one" decides only
  the query it answered; and a gap bound made of optima closes more gaps.
  From depth 3 and 100 samples (:data:`SOLVE_DEPTH_TWO_FROM`) the same for
  the depth-2 subproblems below the root.

* Depth: a path meets at most :math:`u(S) - 1` splits on a set with
  :math:`u(S)` distinct inputs, so :math:`T(S, d) = T(S, \min(d, u(S) - 1))`
  and the search runs (and caches) every subproblem at that depth; the root's
  depth is ``max_depth`` clipped the same way (:func:`check_depth` refuses
  more than :data:`~sktree_symbolic.solvers._search.MAX_SEARCH_DEPTH`).

Ties are broken by the search order (leaf first, shallower tree first,
features in increasing order, each feature's thresholds in bisection order),
and costs are compared with a relative tolerance of ``1e-9``
(:func:`~sktree_symbolic.solvers._search.improves`): a tree replaces the
incumbent only when cheaper by more than that, so rounding (a sample of
weight 2 against the same sample twice) cannot decide between equal optima
and the same problem gives the same tree.

Leaf LPs are cached by sample set and subproblems by (sample set, depth), both
in least-recently-used caches of bounded size; an evicted entry is only
recomputed. Consecutive leaf LPs mostly differ by a few samples (neighbouring
thresholds, nested sets), which is what the warm-started HiGHS model of
``LeafProblem`` is fast at.
With one feature every node set is a contiguous run of the sorted samples, so
at most :math:`n(n+1)/2` leaf LPs are solved whatever the depth (while the
leaf cache holds them all).

Stopped by the deadline (``problem.deadline``, the fit's one wall clock:
every subproblem and every uncached leaf LP checks it, so the search stops
within one leaf LP of it), the result is the best tree the root has found
(the start tree, a shallower tree of the iterative deepening, or the root
leaf, always solved first), with the lower bound

.. math::

    \min\Big(\ell(S_{root}),\; \min_{f,t} \lambda_c + \underline{T}(L_{ft}, D-1)
        + \underline{T}(R_{ft}, D-1)\Big)

where :math:`\underline{T}` is the best bound proven for the set (its exact
value, a pruning bound, the monotone bound along the feature's thresholds, or
0), which is valid because every tree is either the root leaf or one root split
followed by two subtrees. Under a time limit the plan
(:func:`sktree_symbolic.solvers.plan`) first grows the greedy tree as a
fallback stage, kept when the search stops with nothing better.

The engine (:class:`~sktree_symbolic.solvers._search.Search`) is shared with
the greedy fit's lookahead and completion (:mod:`~sktree_symbolic.solvers.greedy`),
which run it over thinned candidates; this module runs it over all of them,
or, with ``max_thresholds``, over each feature's candidates thinned to that
many quantiles at every node: the recursion above with :math:`(f, t)` ranging
over the kept thresholds only, whose optimum :math:`T_K \ge T` is certified
over those candidates (``proven_over="candidate thresholds"``), not over all
trees.

With ``n_jobs > 1`` (``settings.n_jobs``), the root's last sweep, most of a
large search, runs in forked worker processes
(:mod:`~sktree_symbolic.solvers._parallel`): fixed pieces of the root's
candidates in the serial order, one shared incumbent, the workers' leaf
costs shared, the pieces' trees merged in the serial order, so the result is
the one-process tree; small searches stay in one process (its size rule).
"""

from __future__ import annotations

import time

import numpy as np

from .._tree import Leaf, Split
from . import _search
from ._parallel import PARALLEL_MIN_WORK, RootSweep, n_threads
from ._progress import Progress
from ._report import SolveReport, Status
from ._search import (
    DEFAULT_CACHE_SIZE,
    Search,
    SearchTimeout,
    build_tree,
    evaluate_start,
)
from ._size import (  # the size rule lives in a leaf module; re-exported here
    LEAF_LP_REFERENCE,
    estimated_leaf_lps,
    exact_search_fits,
    leaf_lp_price,
)

__all__ = ["solve", "check_depth", "estimated_leaf_lps", "leaf_lp_price", "exact_search_fits",
           "LEAF_LP_REFERENCE", "SOLVE_DEPTH_ONE_FROM", "SOLVE_DEPTH_TWO_FROM", "ExactSolver",
           "SOLVER"]


SOLVE_DEPTH_ONE_FROM = (2, 100)
"""``(depth, n_samples)``: from this searched depth and number of samples on,
:func:`solve` searches its depth-1 subproblems to their optimum by default
(``solve_depth_one=None``). From depth 3 they are queried again and again (a
depth-2 node's sweeps, under growing bounds); at a depth-2 root they are queried
mostly once, but the root's gap bound ``lambda_c + T(L_a, 1) + T(R_b, 1)`` closes
far more gaps when its ends are optima (2000 x 4: 3.3-5.5 times fewer leaf LPs,
docs/exact_scaling.md). On small problems searching them in full costs more leaf
LPs than the repeated searches it saves (the counts: docs/solver_plan.md)."""

SOLVE_DEPTH_TWO_FROM = (3, 100)
"""``(depth, n_samples)``: the same rule for the depth-2 subproblems below the root
(``solve_depth_two=None``; ``Search``'s option of that name): a depth-3 root's gap
bound ``lambda_c + T(L_a, 2) + T(R_b, 2)`` made of optima (docs/exact_scaling.md)."""


def _searched_in_full(option, rule, depth, problem):
    """``Search``'s ``solve_depth_one``/``solve_depth_two``: ``option``, or where ``None``,
    whether the searched ``depth`` and the number of samples reach ``rule``."""
    if option is not None:
        return bool(option)
    return depth >= rule[0] and problem.n_samples >= rule[1]


def check_depth(problem):
    """Raise ``ValueError`` if the exact search cannot take ``problem.max_depth``.

    The search runs at :func:`~sktree_symbolic.solvers._search.usable_depth`
    (``max_depth`` clipped to the number of distinct inputs minus one, an
    exact reduction) and refuses more than
    :data:`~sktree_symbolic.solvers._search.MAX_SEARCH_DEPTH` levels, before
    building anything. Returns the depth the search runs at.
    """
    return _search.check_depth(problem, "exact")


def solve(problem, *, start=None, cache_size=DEFAULT_CACHE_SIZE, max_thresholds="settings",
          dual_bounds=False, solve_depth_one=None, solve_depth_two=None, n_jobs=None,
          parallel_min_work=PARALLEL_MIN_WORK, compiled=True, hints=True, seeds=True, depth_two=True):
    """Globally optimal symbolic tree of a :class:`~sktree_symbolic._problem.TreeProblem`.

    Parameters
    ----------
    problem : TreeProblem
        Scaled data, penalties, bounds, ``max_depth`` and the fit's deadline.
    start : Split or Leaf, optional
        A tree with samples on every node (leaf costs are solved if missing).
        Its cost is the root's initial incumbent: the search returns it
        unless it finds a tree cheaper by more than the tolerance of
        :func:`~sktree_symbolic.solvers._search.improves`, and a finished
        search then proves it optimal.
    cache_size : int, default=DEFAULT_CACHE_SIZE
        Entries of each of the two caches (leaf costs; subproblems).
    max_thresholds : int, None or "settings", default="settings"
        ``None``: every candidate threshold (the optimum over all splits).
        An int: each feature's candidates at each node thinned to that many
        quantiles (:func:`~sktree_symbolic.solvers._search.thin_thresholds`,
        the greedy fit's rule), and the search certifies the optimum over
        those candidates only: ``report.proven_over`` is then ``"candidate
        thresholds"`` (when some node had more candidates than that) and the
        bound is a bound over the thinned trees, not over all trees.
        ``"settings"``: ``problem.settings.exact_max_thresholds`` (the
        estimator's candidate set for the exact search; ``None`` where the
        settings have no such field). ``settings.max_thresholds`` is the
        greedy fit's (its fallback's here).
    dual_bounds : bool, default=False
        LP-free dual bounds on the leaves of depth-1 subproblems
        (:class:`~sktree_symbolic.solvers._search.Search`'s option of that
        name): the same optimum; off by default because it was measured to
        cost more leaf LPs and time, not less (docs/solver_plan.md).
    solve_depth_one : bool or None, default=None
        Every depth-1 subproblem below the root is searched to its optimum
        whatever its parent's bound, so it is searched once (``Search``'s
        option of that name); ``None``: when the depth searched and the
        number of samples reach :data:`SOLVE_DEPTH_ONE_FROM`. The same optimum
        either way; fewer leaf LPs on large searches, more on small ones
        (docs/solver_plan.md, docs/exact_scaling.md).
    solve_depth_two : bool or None, default=None
        The same for every depth-2 subproblem below the root (``Search``'s option of
        that name); ``None``: by :data:`SOLVE_DEPTH_TWO_FROM`. The same optimum either
        way.
    n_jobs : int or None, default=None
        Processes of the root's last sweep
        (:mod:`~sktree_symbolic.solvers._parallel`: the root's candidate
        splits cut into fixed pieces, one shared incumbent, the trees merged
        in the serial order); ``None``: ``problem.settings.n_jobs`` (joblib's
        convention, ``None`` is 1 and ``-1`` all cores). The same optimum as
        one process, and the same tree also on exact ties, whatever the
        timing.
    parallel_min_work : int, default=PARALLEL_MIN_WORK
        The size rule: the root's last sweep runs in processes only when its
        estimated size reaches this many subproblems (the subproblems
        searched before it times the square root of the root's candidates;
        a process costs tens of milliseconds), so small searches, and every
        depth-1 search, stay in one process
        (:data:`~sktree_symbolic.solvers._parallel.PARALLEL_MIN_WORK`).

    compiled : bool, default=True
        Depth-1 subproblems in compiled code where the leaf LP is the compiled
        kernel's (``Search``'s option of that name); ``False``: the Python
        sweeps (benchmarks/exact_scaling.py compares the two). The same tree.
    depth_two : bool, default=True
        With ``compiled``, every depth-2 subproblem in compiled calls as well
        (``Search``'s option of that name); ``False``: depth-1 ones only, the
        engine before it (benchmarks/exact_scaling.py ``--methods depth-one``).
        The same tree.
    hints, seeds : bool, default=True
        Depth-1 subproblems prune against the cost of a neighbouring set's split
        (``hints``) and bound their leaves from a subset's sweep (``seeds``), the
        ``Search`` options of those names; with ``seeds`` and every candidate, depth-2
        subproblems below a depth-3 node bound their depth-1 children from a subset's
        depth-2 search too; ``False``: without (benchmarks/exact_scaling.py
        ``--methods plain`` runs both off). The same tree.

    Returns
    -------
    root : Split or Leaf
        Every node with its training samples (thresholds in scaled units,
        leaves with their cost).
    report : SolveReport
        ``solver="exact"``; objective and bound in the problem's scaled
        units; ``is_optimal`` when the search finished; ``stats`` with
        ``leaf_solves``, ``cache_hits``, ``subproblems``,
        ``leaf_cache_evictions``, ``memo_evictions``, ``depth`` (the
        depth searched), ``thinned``, ``hints`` (hinted splits that lowered a
        depth-1 subproblem's pruning bound, this process's), ``depth_two_seeded`` and
        ``depth_two_seed_decided`` (depth-2 searches seeded by a subset's record, and
        of them those the seeds alone decided, this process's), and with ``dual_bounds``
        ``gap_prunes`` (gaps discarded by dual bounds) and ``leaf_skips``
        (leaf LPs a dual bound made unnecessary), and ``jobs``, the
        processes the root's last sweep ran in (1 when serial); the counts
        are summed over them; with several, ``sweep_cpu``, the CPU seconds
        of each in that sweep (the parent's first); with ``n_jobs > 1``,
        ``sweep_estimate``, what the size rule compared with
        ``parallel_min_work``.
    """
    t0 = time.perf_counter()
    depth = check_depth(problem)
    if isinstance(max_thresholds, str) and max_thresholds == "settings":
        max_thresholds = getattr(problem.settings, "exact_max_thresholds", None)
    # verbose: a line every few seconds (solvers/_progress.py); else None.
    progress = Progress.for_problem(problem, "exact search")
    search = Search(problem.X, problem.leaf_problem(), problem.split_penalty,
                    progress=progress,
                    max_thresholds=max_thresholds, deadline=problem.deadline,
                    cache_size=cache_size, dual_bounds=dual_bounds, compiled=compiled, hints=hints,
                    seeds=seeds, depth_two=depth_two,
                    solve_depth_one=_searched_in_full(solve_depth_one, SOLVE_DEPTH_ONE_FROM, depth, problem),
                    solve_depth_two=_searched_in_full(solve_depth_two, SOLVE_DEPTH_TWO_FROM, depth, problem))
    n_jobs = n_threads(problem.settings.n_jobs if n_jobs is None else n_jobs)
    if n_jobs > 1 and depth > 0:
        search.root_sweep = RootSweep(n_jobs, depth, parallel_min_work)
        if progress is not None:
            progress.phase(f"up to {n_jobs} processes for the root's last sweep (n_jobs)")
    mask = np.ones(search.n, dtype=bool)
    ub = np.inf
    if start is not None:
        ub, start = evaluate_start(start, search.leaves, search.split_penalty)
        search.root_best = (ub, start)
        if progress is not None:
            progress.incumbent(ub)
    # The root leaf is solved whatever the deadline (one LP), so there is a
    # tree; it replaces the start only when it improves on it.
    search.offer_root(search.leaf_cost(mask, timed=False), None)
    try:
        entry = search.solve(mask, depth, ub, is_root=True)
    except SearchTimeout:
        finished = False
        objective, tree = search.root_best
        sweep = search.root_sweep
        if sweep is not None and sweep.lower_bound is not None:  # stopped in the parallel sweep
            bound = min(sweep.lower_bound, objective)
        else:
            bound = min(search.root_lower_bound(mask, depth), objective)
    else:
        finished = True
        if entry.cost is not None:
            objective, tree, bound = entry.cost, entry.tree, entry.cost
        else:  # nothing improves on the start: it is optimal (within the tolerance)
            objective, tree = search.root_best
            bound = min(entry.lb, objective)
    if isinstance(tree, (Leaf, Split)):
        root = tree  # the start, unbeaten
    else:
        root = build_tree(tree, search.X, np.arange(search.n), search.leaves)
    report = SolveReport(
        solver="exact",
        status=Status.OPTIMAL if finished else Status.TIME_LIMIT,
        is_optimal=finished,
        has_solution=True,
        objective=float(objective),
        bound=float(bound),
        solve_time=time.perf_counter() - t0,
        time_limit_reached=not finished,
        proven_over="candidate thresholds" if search.thinned else "all splits",
        stats=_stats(search, depth),
    )
    if progress is not None:
        progress.finish(report)
    return root, report


def _stats(search, depth):
    """``report.stats``: the search's counters plus its workers' (:class:`RootSweep`)."""
    sweep = search.root_sweep
    extra = sweep.stats if sweep is not None else {}
    stats = dict(thinned=search.thinned, leaf_solves=search.leaves.n_solves,
                 cache_hits=search.leaves.n_hits, subproblems=search.n_subproblems,
                 leaf_cache_evictions=search.leaves.cache.evictions,
                 memo_evictions=search.memo.evictions, depth=depth,
                 gap_prunes=search.n_gap_prunes, leaf_skips=search.n_leaf_skips,
                 hints=search.n_hints, depth_two_seeded=search.n_seeded_two,
                 depth_two_seed_decided=search.n_seed_decided)
    for key, value in extra.items():
        stats[key] += value
    stats["jobs"] = sweep.jobs if sweep is not None else 1
    if sweep is not None:
        stats["sweep_estimate"] = sweep.work
    if sweep is not None and sweep.jobs > 1:
        stats["sweep_cpu"] = [round(seconds, 3) for seconds in sweep.cpu]
    return stats


class ExactSolver:
    """The exact search as a registered solver (:data:`sktree_symbolic.solvers.SOLVERS`)."""

    name = "exact"

    def available(self):
        """Always: the search needs only the package and HiGHS."""
        return True

    def supports(self, problem):
        """Why the exact search cannot take ``problem``, or ``None``.

        It enumerates axis-aligned splits only, and refuses more depth than
        :func:`check_depth` allows.
        """
        if problem.settings.split_type != "axis":
            return ("split_type='oblique' is solved by method='milp' (certified) or "
                    "method='greedy'; the exact search enumerates axis-aligned splits only. "
                    "Use method='milp', 'greedy' or 'auto'.")
        try:
            check_depth(problem)
        except ValueError as err:
            return str(err)
        return None

    def solve(self, problem, *, start=None):
        """:func:`solve` with the problem's settings."""
        return solve(problem, start=start)


SOLVER = ExactSolver()
