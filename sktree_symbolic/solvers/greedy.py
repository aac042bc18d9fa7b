r"""A scalable heuristic: top-down greedy growth scored by the leaf LPs.

The algorithm
-------------
Like CART, the tree is grown from the root, one node at a time, but a
candidate split is scored by the objective it would give if both children
stayed leaves,

.. math::

    \lambda_c + \ell(L_{ft}) + \ell(R_{ft}),

with :math:`\ell` the same leaf LP as everywhere else
(:class:`~sktree_symbolic._leaf.LeafProblem`: all outputs, their weights, the
coefficient and prediction bounds). A node splits on the best candidate when
that is strictly below its own leaf cost :math:`\ell(S)` (so a split must pay
for :math:`\lambda_c`); a node whose leaf costs at most :math:`\lambda_c`, or
at depth ``max_depth``, stays a leaf. Nodes are grown breadth first, so a
time limit cuts the tree at a uniform depth rather than leaving one deep
branch.

Thinning
--------
The candidates of a feature at a node are the midpoints between consecutive
distinct values (:func:`~sktree_symbolic.solvers._search.candidate_splits`).
When there are more than ``max_thresholds`` of them only ``max_thresholds``
are kept, evenly spread over the candidates' ranks (the quantiles of the
node's distinct values, first and last always included;
:func:`~sktree_symbolic.solvers._search.thin_thresholds`). A node of ``m``
samples and ``p`` features then costs at most ``2 p max_thresholds`` leaf
LPs, whatever ``m``, and the whole tree at most ``(2^D - 1) 2 p
max_thresholds``. For each feature the left children are solved with growing
thresholds and then the right children, also with growing thresholds, so
that consecutive leaf LPs differ by a few samples and HiGHS re-solves them
from the previous basis (alternating left and right is about 2.5 times
slower). A node of at most :data:`NODE_MODEL_SHARE` of the samples solves its
candidates' LPs on models of its own samples, since the simplex prices every
column of a model, also the samples outside the leaf.

Screening (``screen_splits``)
-----------------------------
At a node of more than :data:`SCREEN_MIN_SAMPLES` samples, or whose leaf LPs
are dearer than :data:`SCREEN_MIN_PRICE` (many basis functions), the candidates of
all features are ranked by a proxy of their two leaf LPs, the leaf LP's
absolute error (one-sided at the clip bounds) after a few reweighted
least-squares steps (:func:`~sktree_symbolic.solvers._screen.lad_split_scores`),
and scored by the leaf LPs in rounds of the ``screen_splits`` best, the next
``2 screen_splits``, ``4 screen_splits``, ..., until a round holds a split
that improves on the node's leaf (:func:`_candidates`, :func:`_best_split`).
So a node stays a leaf only when no thinned candidate improves on it, as
without screening (unless the deadline stops the rounds), and a node that
splits costs the leaf LPs of its first improving round; a node that stays a
leaf costs every candidate's LPs plus the proxy. The split taken is the best
of its round, which need not be the best of all candidates. Where the leaf LPs
are dearer than :data:`DEAR_ROUND_PRICE` the first round holds a quarter of
``screen_splits`` (:func:`_first_round`), the later ones doubling as before.

Leaf certificate
----------------
A screened node whose leaf LPs cost more than :data:`CERTIFY_MIN_PRICE` first
proves, without its candidates' LPs, which candidates cannot improve on its
leaf (:func:`_leaf_certificate`): the leaf cost only grows with the sample
set, so a candidate whose left child contains a set ``T`` and whose right
child contains a set ``U`` costs at least ``split_penalty + l(T) + l(U)``.
``T`` and ``U`` are small subsets (:data:`CERTIFY_SAMPLES`) of the children of
a feature's first, last and bisecting candidates, solved on models of their
own rows. A leaf that fits its samples (noise-free data) is proven in a few
small LPs per feature, where the rounds would score every candidate by two
LPs of the node's size; proven candidates are left out of the rounds (which
are otherwise unchanged), so the split chosen is the same.

Scoring on a subsample
----------------------
A screened node of more than ``2 SCORE_SAMPLES`` samples whose leaf LPs are
dearer than :data:`SCORE_MIN_PRICE` (with the degree-2 basis of 20 features,
nodes of 4000 samples and more) scores its candidates on every ``k``-th of
its samples instead (at most :data:`SCORE_SAMPLES`, their weights scaled to
the node's; :func:`_subsample_split`): the subsample's candidates are
screened and scored by its leaf LPs as above, and only the best split is
solved on all the node's samples. It is taken when it improves on the node's
leaf there; otherwise the node is scored on all its samples, so a node still
stays a leaf only when no candidate improves on it. A depth-2 tree of 10^4
such samples then solves seven leaf LPs of its nodes' full sizes instead of
about ninety (docs/default_fit.md). On such wide problems the final leaves'
coefficients, remembered from those solves
(:meth:`~sktree_symbolic._leaf.LeafProblem.known_solution`), go to the
estimator's polish with the tree (:func:`_known_coefficients`), which then
solves none of them again.

Threads (``n_jobs``)
--------------------
A node's candidates, in the order features then thresholds, are cut into
one run per thread (:func:`_pieces`); each thread scores its run with its
own model (:class:`_Threads`) and the split is chosen afterwards by the same
rule, in the same order, as with one thread (:class:`_Choice`), so the tree
does not depend on the threads' timing. Memory grows by one model per
thread. The exact stages (``refine="exact"``) run in one thread.

Refinement by the exact search (``refine="exact"``)
---------------------------------------------------
Plain greedy growth is myopic: the best two-leaf split of a node need not be
the root of the best subtree (one feature with three regimes: the best
two-leaf cut lies inside the middle regime, while the best depth-2 tree cuts
at both kinks). The refinement replaces the two-leaf score by an exact
lookahead of ``r = refine_depth`` levels, a rolling horizon:

* A node at level :math:`l` with :math:`D - l` levels left solves the
  *thinned* dynamic program :math:`T_K(S, w)` with :math:`w = \min(r, D - l)`:
  the recursion of :mod:`~sktree_symbolic.solvers.exact` (the same
  engine, :class:`~sktree_symbolic.solvers._search.Search`: leaf LP, branch
  and bound, leaf and subproblem caches, shared by all nodes), but with each
  feature's candidates at each node thinned to the ``max_thresholds``
  quantiles as above.
* The node takes the root split :math:`(f, t)` of that subtree, moved to the
  best of the unthinned candidates of :math:`f` between the two kept
  quantiles around :math:`t`, scored by the same window objective
  :math:`\lambda_c + T_K(L, w-1) + T_K(R, w-1)` (coarse to fine:
  ``max_thresholds`` of them at a time, then the bracket around the best;
  :func:`_refine_split`). Both children are then treated the same way,
  breadth first; below a window that reaches the bottom the children's
  :math:`T_K(\cdot, w-1)` are cache hits of the same search.

So the bottom ``r`` levels are an exact thinned subtree (up to the moved
thresholds) and every node above them is split by the best depth-``r``
subtree instead of the best two leaves. With ``refine_depth >= max_depth``
(or ``None``) and without the moves (``polish=False``) this is exactly the
thinned dynamic program of the whole tree, :math:`T_K(\{1..n\}, D)`.

Then a *threshold polish* recovers part of what is left of the loss of
thinning: top-down, each split's threshold is moved among the
full-resolution candidates between the two kept quantiles around it (coarse
to fine as above), with the subtree below it fixed (same features and
thresholds, leaves re-solved on their new sample sets); a move is kept only
when it strictly lowers the subtree's cost. Neither step can recover a split
on another feature, or far from every kept quantile, that the thinned search
never saw.

The plain greedy tree is grown first (it is cheap) and the refined tree is
kept only when strictly cheaper, so ``refine="exact"`` never returns a worse
tree than ``refine=None``. If the time limit stops the lookahead the plain
greedy tree is returned; if it stops the polish, the thresholds moved so far
are kept.

Exact completion
----------------
Thinning can miss the optimum by far more than the gap between neighbouring
quantiles, and no move among the thinned search's trees recovers it: an
optimal root split may be one candidate whose neighbours root trees that
cost several percent more even with optimal subtrees, and a leaf of the
optimum may hold a handful of samples that no kept quantile isolates
(docs/greedy.md, "Why the exact completion"). Only a search over all
candidates below the root finds it.

So, last, ``refine="exact"`` runs the exact search itself (the same engine: the
branch and bound over *all* candidates, the same leaf LPs; those already
solved are reused) with the refined tree's cost as the root's upper bound,
for the rest of the time limit. If it finishes, the result is the optimum and
proven (``bound = objective``): a strictly cheaper tree if there is one, else
the search has proven that the refined tree is optimal. If the time limit
stops it, the better of the refined tree and the search's incumbent is
returned, with the search's proven root bound (as the exact search reports
it at a time-out), so a gap is reported. By default (``complete="auto"``)
the completion runs whenever there is a time limit: a ``refine="exact"`` fit
with a ``time_limit`` uses all of it unless the completion finishes first
(like ``refine="milp"``), and returns the best tree found with a proven gap.
Without a time limit it runs only on the problems ``method="auto"`` gives to
the exact search (:func:`~sktree_symbolic.solvers.exact.estimated_leaf_lps`
at most :data:`~sktree_symbolic.solvers.AUTO_EXACT_MAX_LEAF_LPS`), where it
is expected to finish; elsewhere it might never end. The estimate is coarse
both ways (docs/greedy.md); a ``time_limit`` decides by time instead. The
incumbent barely speeds the search up (its iterative deepening finds as good
a bound by itself), so the completion costs about what ``method="exact"``
costs.

What is exact and what is not: :math:`T_K` is the optimum over trees whose
thresholds are all kept quantiles of their node. It is *not* a lower bound
on the true optimum (the true optimum may use a threshold that is not kept,
so :math:`T_K \ge T`), and the rolling horizon above ``r`` levels is a
heuristic. The cost of a lookahead node is that of an exact search of depth
``r`` over ``p * max_thresholds`` candidates per node: about ``2 (2 p K)^r``
leaf LPs before pruning (K = ``max_thresholds``), each on the node's samples,
which is why refinement is not the default of ``method="greedy"``
(measurements in docs/greedy.md).

The MILP refinement (``method="greedy"`` with ``refine="milp"`` in the
estimator) is a time-limited MILP started from the greedy tree; it is done by
the estimator, which owns the MILP model.

Time and ties
-------------
Every stage (growth, lookahead, polish, completion) reads the fit's one
deadline (``problem.deadline``) and stops within one leaf LP of it; the root
leaf is always solved, and the leaves of a returned tree whose costs are not
cached (moved thresholds, evicted entries) are solved past it, so a fit
overshoots by at most a few leaf LPs. What was found is kept: the nodes not
yet split stay leaves, a stopped lookahead leaves the plain tree, a stopped
polish keeps the thresholds moved so far, a stopped completion its best tree.
Costs are compared with the tolerance of
:func:`~sktree_symbolic.solvers._search.improves` (relative ``1e-9``): a
split, a moved threshold or a refined tree replaces the current one only when
cheaper by more than that, and equal candidates keep the first feature and,
within a feature, the smallest threshold, so rounding never decides.

Lower bound
-----------
A greedy tree is not optimal in general, and the only bounds reported are the
ones this module can prove: when no node's candidates were thinned, the
greedy tree is optimal for ``max_depth <= 1`` (it compares every split with
the leaf), and so is a finished exact refinement of the whole tree
(``refine_depth >= max_depth``: then it is the exact search itself); a
finished exact completion proves its tree optimal, thinned or not; a root
leaf costing at most :math:`\lambda_c` is optimal at any depth (every split
costs at least that). Then ``bound = objective``. A completion stopped by the
time limit reports the exact search's root bound. Otherwise (in particular
whenever some node's thresholds were thinned and no completion ran)
``bound`` is ``None`` and no gap is claimed.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from functools import partial

import numpy as np

from .._tree import Leaf, Split, goes_right, leaves_of, tree_cost
from . import _search
from ._parallel import n_threads
from ._progress import Progress
from ._report import SolveReport
from ._search import (
    DEFAULT_CACHE_SIZE,
    Search,
    SearchTimeout,
    build_tree,
    evaluate_start,
    improves,
    thin_thresholds,
)
from ._size import leaf_lp_price

__all__ = ["solve", "check_depth", "greedy_tree", "grow", "DEFAULT_MAX_THRESHOLDS", "GreedySolver",
           "SOLVER", "OBLIQUE_SOLVER", "REFINE_EXACT_REFUSED"]

DEFAULT_MAX_THRESHOLDS = 32
"""Default number of candidate thresholds per feature and node of the greedy
fit: a root of ``p`` features costs at most ``2 p 32`` leaf LPs, and 32
quantiles put a threshold within about 1.5 % of the samples' ranks of the
best one."""


SCREEN_MIN_SAMPLES = 1000
"""Nodes with more samples than this are screened when ``screen_splits`` is set
(:mod:`sktree_symbolic.solvers._screen`): below it, the leaf LPs of every
candidate cost less than a second."""

SCREEN_MIN_PRICE = 150.0
"""Nodes whose leaf LP costs more than this many reference leaf LPs
(:func:`~sktree_symbolic.solvers.exact.leaf_lp_price`; about a leaf LP of
1000 samples and 67 basis functions) are screened too, whatever their number
of samples: with the default degree-2 basis of 20 features (231 functions)
a node of 85 samples already is."""


def screens(n_samples, n_basis, n_outputs=1):
    """Whether a node of ``n_samples`` has its candidates screened (when
    ``screen_splits`` is set): more than :data:`SCREEN_MIN_SAMPLES` samples,
    or leaf LPs dearer than :data:`SCREEN_MIN_PRICE`."""
    return (n_samples > SCREEN_MIN_SAMPLES
            or leaf_lp_price(n_samples, n_basis, n_outputs) > SCREEN_MIN_PRICE)


def _node_candidates(search, mask):
    """Every (thinned) candidate of the node ``mask``: ``[(feature, rows, thresholds, n_left, js)]``."""
    found = []
    for feature in search.splittable:
        rows, thresholds, n_left = search.candidates(mask, feature)
        if thresholds.size:
            found.append((feature, rows, thresholds, n_left, np.arange(thresholds.size)))
    return found


def _candidates(search, mask, screen, found=None):
    """Rounds of candidates for the leaf LPs: ``[[(feature, rows, thresholds, n_left, js)]]``.

    ``js`` indexes the feature's (thinned) candidates, in increasing order.
    One round of all of them, or, at a node that :func:`screens` with
    ``screen`` set, the candidates of
    all features ranked by the absolute-error proxy
    (:func:`~sktree_symbolic.solvers._screen.rank_splits`, its ``2 screen``
    best re-ranked after a few reweighting steps; ties by feature, then
    threshold) and cut into widening rounds: the ``screen``
    best, then the next ``2 screen``, ``4 screen``, ... until every candidate
    is in one (:func:`_best_split` stops at the first round that holds a
    split improving on the leaf). ``found``: the node's
    :func:`_node_candidates`, if the caller has them already.
    """
    if found is None:
        found = _node_candidates(search, mask)
    lp = search.leaves.leaf_problem
    if screen is None or not found or not screens(int(mask.sum()), lp.Phi.shape[1], lp.n_outputs):
        return [found]
    from ._screen import rank_splits

    ranked = rank_splits(lp, [(rows, n_left) for _, rows, _, n_left, _ in found],
                         np.flatnonzero(mask), 2 * int(screen))
    rounds, start, size = [], 0, _first_round(int(screen), leaf_lp_price(int(mask.sum()), lp.Phi.shape[1],
                                                                        lp.n_outputs))
    while start < len(ranked):
        keep = ranked[start:start + size]
        rounds.append([(f, rows, thr, nl, np.array(sorted(j for i, j in keep if i == index), dtype=int))
                       for index, (f, rows, thr, nl, _) in enumerate(found)
                       if any(i == index for i, _ in keep)])
        start, size = start + size, 2 * size
    return rounds


DEAR_ROUND_PRICE = 2500.0
"""A screened node whose leaf LPs cost more than this many reference leaf LPs
(:func:`~sktree_symbolic.solvers.exact.leaf_lp_price`; with the 231 functions of
20 features, nodes of more than 1400 samples, the subsample of
:func:`_scoring_rows` among them) scores a first round of ``screen_splits // 4``
candidates (:func:`_first_round`)."""


def _first_round(screen, price):
    """Candidates in the first round of a screened node whose leaf LP costs ``price``.

    ``screen`` (``screen_splits``), or a quarter of it (at least 2) where the
    leaf LPs are dearer than :data:`DEAR_ROUND_PRICE`: the proxy's best few
    get LPs first; the rounds still widen (doubling) until one improves on
    the leaf, so a node stays a leaf only when no candidate improves on it.
    """
    return screen if price <= DEAR_ROUND_PRICE else max(2, screen // 4)


class _Choice:
    """The rule that picks a node's split among scored candidates.

    Candidates are offered features in index order and, within a feature,
    with falling thresholds; a later feature wins only when it improves, a
    tie within a feature moves to the smaller threshold, so the result is
    deterministic. ``can_win(lower)``: a candidate whose cost is at least
    ``lower`` can still win or tie (otherwise its right LP is not solved).
    """

    def __init__(self, cost):
        self.cost, self.feature, self.item = cost, None, None

    def can_win(self, lower):
        return not improves(self.cost, lower)

    def offer(self, total, feature, item):
        tie = self.item is not None and self.feature == feature and not improves(self.cost, total)
        if improves(total, self.cost) or tie:
            self.cost, self.feature, self.item = total, feature, item


def _score(leaves, deadline, lam, mask, found, piece, leaf_cost):
    """Leaf LPs of the candidates ``piece``: ``([(index, j, l_L, l_R)], stopped)``.

    ``piece`` is ``[(index, js)]`` into ``found`` (:func:`_candidates`).
    Left and right children are both solved with growing thresholds: each
    LP is a warm start from a neighbouring sample set, and the step from the
    largest left set to the largest right set changes only the samples
    outside the thresholds' range (falling thresholds on the right would
    start from the whole node's complement). A
    right LP is skipped when the left cost alone loses to the best candidate
    of this piece (:class:`_Choice`), so a piece scores a superset of what
    the one-piece scan would have: replaying the choice over all pieces gives
    the one-piece result.
    """
    choice = _Choice(leaf_cost)
    scored = []
    n = mask.size
    try:
        for index, js in piece:
            feature, rows, _, n_left, _ = found[index]
            lefts = []
            for j in js:
                left = np.zeros(n, dtype=bool)
                left[rows[: n_left[j]]] = True
                lefts.append(left)
            left_cost = [leaves.cost(left, deadline=deadline) for left in lefts]
            for k in range(len(js)):
                if not choice.can_win(lam + left_cost[k]):
                    continue
                right_cost = leaves.cost(mask & ~lefts[k], deadline=deadline)
                scored.append((index, int(js[k]), left_cost[k], right_cost))
                choice.offer(lam + left_cost[k] + right_cost, feature, True)
    except SearchTimeout:
        return scored, True
    return scored, False


def _pieces(found, n_pieces):
    """The candidates of ``found`` cut into ``n_pieces`` runs of (almost) equal length.

    In the order features, then growing thresholds, so that consecutive LPs
    of a piece stay neighbours; a run is ``[(index, js)]``.
    """
    items = [(index, int(j)) for index, (*_, js) in enumerate(found) for j in js]
    n_pieces = max(1, min(n_pieces, len(items)))
    runs = []
    for part in np.array_split(np.arange(len(items)), n_pieces):
        run = []
        for i in part:
            index, j = items[i]
            if run and run[-1][0] == index:
                run[-1][1].append(j)
            else:
                run.append((index, [j]))
        runs.append([(index, np.asarray(js)) for index, js in run])
    return runs


class _Watch:
    """A deadline that has also expired once ``event`` is set (a cancelled threaded fit)."""

    def __init__(self, deadline, event):
        self.deadline, self.event = deadline, event

    def expired(self):
        return self.event.is_set() or (self.deadline is not None and self.deadline.expired())


class _Threads:
    """Leaf caches, one per thread, that score a node's candidates in parallel.

    Threads rather than processes: HiGHS releases the GIL while it solves
    (about all of a large node's time), so threads share the data, the
    sample masks and the cost table instead of copying them, and memory grows
    by one HiGHS model per extra thread only (linear in the data). Each
    thread scores a fixed run of the candidates (:func:`_pieces`) with its
    own model, so the warm starts, hence the result, depend on the number of
    threads only, never on their timing. ``n=1`` scores in the caller's
    thread with the search's own cache.
    """

    def __init__(self, leaves, n):
        self.leaves = leaves
        self.caches = [leaves] + [leaves.for_thread() for _ in range(n - 1)]
        self.executor = ThreadPoolExecutor(n - 1, thread_name_prefix="greedy") if n > 1 else None
        self._lock = threading.Lock()
        self.cancelled = threading.Event()

    def __len__(self):
        return len(self.caches)

    def for_node(self, mask):
        """The caches that score the candidates of the node ``mask``, one per thread.

        A node of at most :data:`NODE_MODEL_SHARE` of the training samples
        (and at least :data:`NODE_MODEL_MIN_SAMPLES`) gets models of its own
        samples only (:meth:`LeafProblem.copy` with ``rows``), since every
        leaf LP of its candidates lies within it; :meth:`release` adds
        their counts to the search's cache when the node is done, so that
        its ``n_solves`` and ``n_hits`` count every LP solved on its table.
        """
        size = int(np.count_nonzero(mask))
        if size > NODE_MODEL_SHARE * mask.size or size < NODE_MODEL_MIN_SAMPLES:
            return self.caches
        rows = np.flatnonzero(mask)
        return [self.leaves.for_thread(rows) for _ in self.caches]

    def release(self, caches):
        if caches is not self.caches:
            with self._lock:
                self.leaves.n_solves += sum(cache.n_solves for cache in caches)
                self.leaves.n_hits += sum(cache.n_hits for cache in caches)

    def run(self, fn, tasks):
        """``[fn(task) for task in tasks]``, the tasks taken in turn by every thread (this one too).

        For tasks whose results do not depend on the thread that runs them.
        """
        results = [None] * len(tasks)
        lock = threading.Lock()
        next_task = iter(range(len(tasks)))

        def work():
            while not self.cancelled.is_set():
                with lock:
                    i = next(next_task, None)
                if i is None:
                    return
                results[i] = fn(tasks[i])

        futures = [self.executor.submit(work) for _ in range(len(self.caches) - 1)]
        try:
            work()
            for f in futures:
                f.result()
        except BaseException:
            self._cancel(futures)
            raise
        return results

    def map(self, fn, pieces, caches):
        """``[fn(caches[i], pieces[i])]``, piece 0 in this thread."""
        futures = [self.executor.submit(fn, caches[i], piece)
                   for i, piece in enumerate(pieces[1:], start=1)]
        try:
            first = fn(caches[0], pieces[0])
            return [first] + [f.result() for f in futures]
        except BaseException:
            self._cancel(futures)
            raise

    def watch(self, deadline):
        """``deadline`` (or none) that also expires when the fit is cancelled (:meth:`_cancel`)."""
        return _Watch(deadline, self.cancelled)

    def _cancel(self, futures):
        # An error or Ctrl-C in one thread stops the others at their next leaf LP instead of
        # letting them finish their runs (minutes at 10^5 samples) before it is raised.
        self.cancelled.set()
        for f in futures:
            try:
                f.result()
            except BaseException:  # the first error is the one raised
                pass

    @property
    def n_solves(self):
        return sum(cache.n_solves for cache in self.caches)

    @property
    def n_hits(self):
        return sum(cache.n_hits for cache in self.caches)

    def close(self):
        if self.executor is not None:
            self.executor.shutdown(wait=True)
            self.executor = None


NODE_MODEL_SHARE = 0.75
"""Nodes holding at most this share of the training samples score their
candidates on leaf-LP models of their own samples (:meth:`_Threads.for_node`).
A simplex iteration of the leaf LP prices every column of the model, fixed
or not, so on a node of ``m`` of ``n`` samples the node's model makes each
LP about ``n / m`` times cheaper, at the price of one cold start per node
and thread (measured in docs/scaling.md, "Threads")."""

NODE_MODEL_MIN_SAMPLES = 200
"""Smaller nodes keep the shared models: their LPs are cheap either way, and
building and cold-starting a model per node and thread would cost about as
much as it saves (measured in docs/greedy.md, "Node models")."""


def _best_split(search, mask, leaf_cost, screen=None, threads=None, cache=None, deadline=None):
    """The cheapest two-leaf split of ``mask``: ``((cost, feature, threshold, left, l_L, l_R), stopped)``.

    The split is ``None`` when none improves on ``leaf_cost``; ties are
    broken by :class:`_Choice`. ``stopped``: the deadline passed; the split
    is then the best evaluated so far (every cost it holds was computed).
    ``screen``: see :func:`_candidates`; the rounds are scored in turn until
    one holds a split that improves on ``leaf_cost``, so a node stays a leaf
    only once every candidate was scored by its leaf LPs. ``threads``: a
    :class:`_Threads` whose threads share the node's candidates; ``cache``:
    score them all with this leaf cache, in this thread; neither: with the
    search's own. ``deadline``: instead of the search's (a :class:`_Watch` of it).
    """
    if deadline is None:
        deadline = search.deadline if threads is None else threads.watch(search.deadline)
    proven = candidates = None
    lp = search.leaves.leaf_problem
    size = int(np.count_nonzero(mask))
    if (screen is not None and CERTIFY_SAMPLES and screens(size, lp.Phi.shape[1], lp.n_outputs)
            and leaf_lp_price(size, lp.Phi.shape[1], lp.n_outputs) > CERTIFY_MIN_PRICE):
        # A screened node of dear LPs proves first which candidates cannot improve on its leaf.
        candidates = _node_candidates(search, mask)
        try:
            proven = _leaf_certificate(search, mask, leaf_cost, candidates,
                                       search.leaves if cache is None else cache, deadline)
        except SearchTimeout:
            return None, True
        if proven is not None and all(done.all() for done in proven.values()):
            return None, False
    rows = _scoring_rows(search, mask, screen)
    if rows is not None:
        split, stopped = _subsample_split(search, mask, leaf_cost, rows, screen, cache, deadline)
        if split is not None or stopped:
            return split, stopped
    rounds = _candidates(search, mask, screen, candidates)
    if not rounds[0]:
        return None, False
    if threads is None:
        caches = [search.leaves if cache is None else cache]
    else:
        caches = threads.for_node(mask)  # one set of node models for all the rounds
    try:
        for found in rounds:
            if proven is not None:
                found = _unproven(found, proven)
                if not found:
                    continue
            split, stopped = _best_of(search, mask, leaf_cost, found, threads, caches, deadline)
            if split is not None or stopped:
                return split, stopped
    finally:
        if threads is not None:
            threads.release(caches)
    return None, False


CERTIFY_SAMPLES = 128
"""Samples of each subset whose leaf LP bounds a child's cost in :func:`_leaf_certificate`
(fewer are kept evenly spaced along the feature); ``None`` or 0: no certificate."""

CERTIFY_MIN_PRICE = 150.0
"""A screened node tries :func:`_leaf_certificate` when its leaf LPs cost more than
this many reference leaf LPs (:func:`~sktree_symbolic.solvers.exact.leaf_lp_price`;
with the 231 functions of 20 features, every node of more than 84 samples): where
they are cheaper, scoring every candidate of a leaf costs little anyway."""

CERTIFY_LEVELS = 2
"""Bisections of a feature's candidates in :func:`_leaf_certificate`: at most
``2^(CERTIFY_LEVELS + 1)`` subset LPs per feature."""

CERTIFY_PROMISE = 0.5
""":func:`_leaf_certificate` gives up after its first bisection of the first
feature when every subset LP so far cost less than this share of the leaf's
cost: the leaf does not fit its samples, its children's costs add up to about
the leaf's, and subsets of :data:`CERTIFY_SAMPLES` samples cost far less (they
prove nothing)."""


def _subset(rows, size):
    """At most ``size`` of ``rows``, evenly spaced (a choice by sizes only)."""
    return rows[:: -(-rows.size // size)] if rows.size > size else rows


def _leaf_certificate(search, mask, leaf_cost, found, leaves, deadline):
    """The candidates proven unable to improve on the node's leaf: ``{feature: bool array}``.

    The leaf cost is monotone in the sample set (a subset's LP drops error
    terms and keeps every constraint), so every candidate ``j`` of a feature
    with ``a <= j <= b`` has children ``L_j`` containing ``L_a`` and ``R_j``
    containing ``R_b``, hence costs at least ``split_penalty + l(T) + l(U)``
    for any ``T`` within ``L_a`` and ``U`` within ``R_b``. ``T`` and ``U``
    are at most :data:`CERTIFY_SAMPLES` samples of those sets (evenly spaced
    in the feature's order), each solved on a model of its own rows, so a
    bound costs two small LPs. Where that bound does not reach the leaf's
    cost (:func:`~sktree_symbolic.solvers._search.improves`), the interval is
    cut in two at its middle candidate, :data:`CERTIFY_LEVELS` times. A
    proven candidate's own LPs are never solved: a node whose leaf fits its
    samples (noise-free data) proves its candidates with a few subset LPs per
    feature instead of two LPs of each candidate's children.

    ``found``: :func:`_node_candidates`. Returns ``None`` (nothing proven)
    when the first feature's subset LPs promise nothing
    (:data:`CERTIFY_PROMISE`). The LPs are counted in ``leaves.n_solves``.
    """
    lp = search.leaves.leaf_problem
    lam = search.split_penalty
    n = mask.size
    proven = {}

    def cost(samples):
        if deadline is not None and deadline.expired():
            raise SearchTimeout
        sub = np.zeros(n, dtype=bool)
        sub[samples] = True
        leaves.n_solves += 1
        return lp.copy(rows=samples).solve_cost(sub)

    for number, (feature, rows, thresholds, n_left, _) in enumerate(found):
        m = thresholds.size
        done = np.zeros(m, dtype=bool)
        left_cost = {0: cost(_subset(rows[: n_left[0]], CERTIFY_SAMPLES))}
        right_cost = {m - 1: cost(_subset(rows[n_left[m - 1]:], CERTIFY_SAMPLES))}
        todo = [(0, m - 1)]
        for level in range(CERTIFY_LEVELS + 1):
            if number == 0 and level == 1 and todo and (
                    max(*left_cost.values(), *right_cost.values()) < CERTIFY_PROMISE * leaf_cost):
                return None
            cut = []
            for a, b in todo:
                if not improves(lam + left_cost[a] + right_cost[b], leaf_cost):
                    done[a:b + 1] = True
                elif level < CERTIFY_LEVELS and b - a > 1:
                    c = (a + b) // 2
                    left_cost[c] = cost(_subset(rows[: n_left[c]], CERTIFY_SAMPLES))
                    right_cost[c] = cost(_subset(rows[n_left[c]:], CERTIFY_SAMPLES))
                    cut += [(a, c), (c, b)]
            todo = cut
        proven[feature] = done
    return proven


def _unproven(found, proven):
    """The round ``found`` without the candidates :func:`_leaf_certificate` proved."""
    kept = []
    for feature, rows, thresholds, n_left, js in found:
        js = js[~proven[feature][js]]
        if js.size:
            kept.append((feature, rows, thresholds, n_left, js))
    return kept


SCORE_SAMPLES = 2000
"""Samples a dear node scores its candidate splits on (:func:`_scoring_rows`);
``None``: every node scores them on all its samples."""

SCORE_FROM = 2
"""A node is scored on a subsample only when it has more than ``SCORE_FROM * SCORE_SAMPLES``
samples (and :data:`SCORE_MIN_PRICE`): the subsample then keeps at most every second sample."""

SCORE_MIN_PRICE = 5000.0
"""A screened node of more than ``SCORE_FROM * SCORE_SAMPLES`` samples whose leaf LP costs more
than this many reference leaf LPs (:func:`~sktree_symbolic.solvers.exact.leaf_lp_price`;
about a leaf LP of 4000 samples and 200 basis functions) scores its candidates on a
subsample (:func:`_subsample_split`)."""


def _scoring_rows(search, mask, screen):
    """The samples on which the node ``mask`` scores its candidate splits, or ``None`` for all.

    With ``screen`` set, a node of more than ``SCORE_FROM * SCORE_SAMPLES`` samples whose
    leaf LPs cost more than :data:`SCORE_MIN_PRICE` keeps every ``k``-th of
    its samples in index order (``k`` the smallest stride leaving at most
    :data:`SCORE_SAMPLES`): a choice by sizes only, so the fit stays
    deterministic.
    """
    if screen is None or SCORE_SAMPLES is None:
        return None
    size = int(np.count_nonzero(mask))
    lp = search.leaves.leaf_problem
    if (size <= SCORE_FROM * SCORE_SAMPLES
            or leaf_lp_price(size, lp.Phi.shape[1], lp.n_outputs) <= SCORE_MIN_PRICE):
        return None
    return np.flatnonzero(mask)[:: -(-size // SCORE_SAMPLES)]


def _subsample_split(search, mask, leaf_cost, rows, screen, cache, deadline):
    """:func:`_best_split` of the node ``mask`` scored on its samples ``rows``, checked on all.

    The candidates (their thresholds the subsample's) are screened and scored
    as at any node, by the leaf LPs of the subsample, its weights scaled to
    the node's total weight so that a cost estimates the node's (the
    coefficient penalty keeps its weight against the errors). The best split
    is then solved on all the node's samples, its two leaf LPs the only ones
    of the node's size; it is returned when it improves on ``leaf_cost``
    there. Otherwise ``(None, False)``: the caller scores the node on all its
    samples, so a node stays a leaf only when no candidate improves on it, as
    without the subsample.
    """
    from .._leaf import LeafProblem

    lp = search.leaves.leaf_problem
    Phi, Y, weight, output_weight, coef_bounds, coef_penalty, bounds, bound_Phi, censored = lp._args
    scale = float(weight[mask].sum() / weight[rows].sum())
    sub_lp = LeafProblem(Phi[rows], Y[rows], weight[rows] * scale, output_weight, coef_bounds,
                         coef_penalty, bounds, bound_Phi,
                         None if censored is None else np.asarray(censored)[rows])
    sub = Search(search.X[rows], sub_lp, search.split_penalty, max_thresholds=search.max_thresholds,
                 deadline=deadline)
    leaves = search.leaves if cache is None else cache
    try:
        split, stopped = _best_split(sub, np.ones(rows.size, dtype=bool),
                                     sub.leaf_cost(np.ones(rows.size, dtype=bool)), screen)
    except SearchTimeout:
        split, stopped = None, True
    finally:
        leaves.n_solves += sub.leaves.n_solves  # counted with the node's LPs
        leaves.n_hits += sub.leaves.n_hits
    search.thinned = True  # not every candidate of the node was scored on its samples
    if split is None:
        return None, stopped
    _, feature, threshold, *_ = split
    left = mask & ~goes_right(search.X[:, feature], threshold)
    try:
        cost_l = _cold_cost(leaves, left, deadline)
        cost_r = _cold_cost(leaves, mask & ~left, deadline)
    except SearchTimeout:
        return None, True
    total = search.split_penalty + cost_l + cost_r
    if not improves(total, leaf_cost):
        return None, stopped
    return (total, feature, float(threshold), left, float(cost_l), float(cost_r)), stopped


def _cold_cost(leaves, mask, deadline):
    """``leaves.cost(mask)`` of a set far from the model's last one (no warm start to lose).

    Where :meth:`~sktree_symbolic._leaf.LeafProblem.wants_own_rows` (a wide
    model holding more than the set's samples), the LP is solved on a model of
    the set's own samples (:meth:`LeafCache.for_thread`, the same cost table).
    """
    if not leaves.leaf_problem.wants_own_rows(int(np.count_nonzero(mask))):
        return leaves.cost(mask, deadline=deadline)
    own = leaves.for_thread(np.flatnonzero(mask))
    try:
        return own.cost(mask, deadline=deadline)
    finally:
        leaves.n_solves += own.n_solves
        leaves.n_hits += own.n_hits


def _best_of(search, mask, leaf_cost, found, threads, caches, deadline):
    """:func:`_best_split` among the candidates ``found`` (one round of :func:`_candidates`).

    ``caches``: the leaf caches that score them, one per piece (:func:`_pieces`).
    """
    lam = search.split_penalty
    pieces = _pieces(found, 1 if threads is None else len(threads))

    def score(leaves, piece):
        return _score(leaves, deadline, lam, mask, found, piece, leaf_cost)

    if len(pieces) == 1:
        results = [score(caches[0], pieces[0])]
    else:
        results = threads.map(score, pieces, caches)
    scored = [row for rows, _ in results for row in rows]
    stopped = any(stop for _, stop in results)
    # The one-piece order: features, then falling thresholds.
    scored.sort(key=lambda row: (row[0], -row[1]))
    choice = _Choice(leaf_cost)
    for row in scored:
        index, _, cost_l, cost_r = row
        choice.offer(lam + cost_l + cost_r, found[index][0], row)
    if choice.item is None:
        return None, stopped
    index, j, cost_l, cost_r = choice.item
    feature, rows, thresholds, n_left, _ = found[index]
    return (choice.cost, feature, float(thresholds[j]), search.mask(rows[: n_left[j]]),
            float(cost_l), float(cost_r)), stopped


def grow(root, max_depth, split_penalty, find, *, find_level=None, progress=None):
    """The one greedy growth loop: breadth first, each leaf replaced by the split ``find`` finds.

    Parameters
    ----------
    root : Leaf
        The root leaf, with its samples and cost.
    max_depth : int
    split_penalty : float
    find : callable ``(leaf, level) -> (split, grow_children, stopped)``
        The split finder (axis splits :func:`_axis_finder`, oblique ones
        :class:`~sktree_symbolic.solvers._oblique.ObliqueSplits`, the exact
        lookahead :func:`_window_finder`): a ``Split`` whose children are
        leaves with their samples and costs, or ``None`` to keep the leaf;
        ``grow_children=False`` when the split is a finished subtree;
        ``stopped`` when the deadline stopped the search (the split is then
        the best one scored so far).
    find_level : callable ``(leaves) -> [find's results]``, optional
        Splits a level of two or more leaves at once (several threads).
    progress : Progress, optional
        Told of every tree grown (a tree of the problem at every step).

    Returns
    -------
    root : Split or Leaf
    stopped : bool
        The deadline stopped the growth; the leaves not split yet stay leaves.
    """
    tree = [root]
    level = [(root, 0, partial(tree.__setitem__, 0))]
    stopped = False
    while level and not stopped:
        todo = [(leaf, depth, put) for leaf, depth, put in level
                if not (depth == max_depth or leaf.cost <= split_penalty or len(leaf.samples) < 2)]
        if find_level is not None and len(todo) > 1:
            results = find_level([leaf for leaf, _, _ in todo])
        else:
            results = []
            for leaf, depth, _ in todo:
                results.append(find(leaf, depth))
                if results[-1][2]:
                    break
        level = []
        # results stop at a time-out
        for (_, depth, put), (split, more, stop) in zip(todo, results, strict=False):
            stopped = stopped or stop
            if split is None:
                continue
            put(split)
            if more:
                level += [(split.left, depth + 1, partial(setattr, split, "left")),
                          (split.right, depth + 1, partial(setattr, split, "right"))]
            if progress is not None:  # verbose: the tree so far is a tree of the problem
                progress.incumbent(tree_cost(tree[0], split_penalty))
    return tree[0], stopped


def _axis_split(search, leaf, found):
    """The ``Split`` of ``leaf`` that :func:`_best_split` found (``None`` for none)."""
    if found is None:
        return None
    _, feature, threshold, left, cost_l, cost_r = found
    right = search.mask(leaf.samples) & ~left
    return Split(feature=feature, threshold=threshold, samples=leaf.samples,
                 left=Leaf(samples=np.flatnonzero(left), cost=cost_l),
                 right=Leaf(samples=np.flatnonzero(right), cost=cost_r))


def _axis_finder(search, screen=None, threads=None):
    """``(find, find_level)`` of :func:`grow` for axis splits scored as two leaves.

    With several ``threads`` a level of two or more nodes is split node by
    node in parallel, each node scored in one thread on a new model of its
    own samples (the nodes of a level are disjoint, so these models hold at
    most ``n_samples`` columns in all, and a node's result does not depend on
    which thread scored it); a level of one node shares its candidates
    between the threads (:func:`_best_split`).
    """

    def find(leaf, level):
        found, stopped = _best_split(search, search.mask(leaf.samples), leaf.cost, screen, threads)
        return _axis_split(search, leaf, found), True, stopped

    def find_level(leaves):
        results = threads.run(lambda leaf: _split_alone(search, leaf, screen, threads), leaves)
        return [(_axis_split(search, leaf, found), True, stop)
                for leaf, (found, stop) in zip(leaves, results, strict=True)]

    return find, (find_level if threads is not None and len(threads) > 1 else None)


def _split_alone(search, leaf, screen, threads):
    """:func:`_best_split` of one node in this thread, on a new model of its samples."""
    cache = threads.leaves.for_thread(leaf.samples)
    try:
        return _best_split(search, search.mask(leaf.samples), leaf.cost, screen, cache=cache,
                           deadline=threads.watch(search.deadline))
    finally:
        threads.release([cache])


def _bracket(thresholds, threshold, keep):
    """Indices ``(lo, hi)`` of the kept candidates just below and above ``threshold``.

    ``-1`` / ``len(thresholds)`` at the ends; the unkept candidates strictly
    between them are the ones thinning skipped next to ``threshold``.
    """
    m = thresholds.size
    j = int(np.clip(np.searchsorted(thresholds, threshold), 0, m - 1))
    below, above = keep[keep < j], keep[keep > j]
    return (int(below.max()) if below.size else -1), (int(above.min()) if above.size else m)


def _refine_split(search, mask, depth, cost, tree, max_thresholds):
    """The window's root split moved among the unthinned candidates next to it.

    ``(cost, tree)`` is ``T_K(S, depth)`` and its tree. The candidates of the
    root split's feature between the two kept quantiles around its threshold
    are scored by the same window objective, ``lambda_c + T_K(L, depth-1) +
    T_K(R, depth-1)`` (:meth:`~sktree_symbolic.solvers._search.Search.split_at`,
    bounded by the best so far), ``max_thresholds`` at a time and then the
    bracket around the best (coarse to fine). Returns the best ``(cost,
    tree)``, the input if none improves on it.
    """
    feature = tree[0]
    rows, thresholds, n_left = search.candidates(mask, feature, thin=False)
    m = thresholds.size
    keep = thin_thresholds(m, max_thresholds)
    if keep.size == m:
        return cost, tree
    lo, hi = _bracket(thresholds, tree[1], keep)
    left, right = np.full(m, np.nan), np.full(m, np.nan)
    while hi - lo > 1:
        inner = np.arange(lo + 1, hi)
        final = inner.size <= max_thresholds
        idx = inner if final else inner[thin_thresholds(inner.size, max_thresholds)]
        for c in idx:
            found = search.split_at(mask, rows, feature, thresholds, n_left, int(c), 0.0, 0.0,
                                    depth, cost, left, right)
            if found is not None:
                cost, tree = found
        if final:
            break
        b = int(np.clip(np.searchsorted(thresholds, tree[1]), 0, m - 1))
        lo = int(idx[idx < b].max()) if (idx < b).any() else lo
        hi = int(idx[idx > b].min()) if (idx > b).any() else hi
    return cost, tree


def _window_finder(search, max_depth, refine_depth, max_thresholds, polish):
    """:func:`grow`'s finder of ``refine="exact"``: the rolling horizon (module docstring).

    Every node takes the root split of its window's best thinned subtree,
    moved by :func:`_refine_split` when ``polish``; without ``polish`` a
    window reaching the bottom is taken whole (so that with
    ``refine_depth >= max_depth`` the result is exactly ``T_K``). The
    deadline stops the growth (``stopped``) when it stops a window's search.
    """

    def find(leaf, level):
        mask = search.mask(leaf.samples)
        remaining = max_depth - level
        window = min(refine_depth, remaining)
        try:
            entry = search.solve(mask, window)
            tree = entry.tree
            if tree is None:
                return None, True, False
            if not polish and window == remaining:  # the window reaches the bottom: take it all
                return build_tree(tree, search.X, leaf.samples, search.leaves), False, False
            if polish and max_thresholds is not None:
                _, tree = _refine_split(search, mask, window, entry.cost, tree, max_thresholds)
            feature, threshold = tree[0], tree[1]
            right = mask & goes_right(search.X[:, feature], threshold)
            left = mask & ~right
            return Split(feature=feature, threshold=threshold, samples=leaf.samples,
                         left=Leaf(samples=np.flatnonzero(left), cost=search.leaf_cost(left)),
                         right=Leaf(samples=np.flatnonzero(right), cost=search.leaf_cost(right))
                         ), True, False
        except SearchTimeout:
            return None, True, True

    return find


def _fixed_cost(search, node, mask):
    """Cost of the structure of ``node`` (its tests, not its samples) on the samples ``mask``
    (inf if a leaf is empty)."""
    if isinstance(node, Leaf):
        return search.leaf_cost(mask) if mask.any() else np.inf
    right_side = mask & goes_right(search.X[:, node.feature], node.threshold)
    cost_r = _fixed_cost(search, node.right, right_side)
    if not np.isfinite(cost_r):
        return np.inf
    return search.split_penalty + _fixed_cost(search, node.left, mask & ~right_side) + cost_r


def _polish(search, root, max_thresholds):
    """Threshold polish (module docstring): ``(tree with its thresholds moved, stopped)``.

    Top-down, each split tries the full-resolution candidates between the
    kept quantiles around its threshold, with the subtree below fixed, and
    keeps one that improves on the current cost. At the deadline it stops
    moving thresholds (``stopped``); what was moved is kept. The returned
    tree's nodes hold the samples its thresholds route, its leaves their costs.
    """
    stopped = False

    def visit(node, mask):
        nonlocal stopped
        if isinstance(node, Leaf):
            return Leaf(samples=np.flatnonzero(mask))
        feature, threshold = node.feature, node.threshold
        rows, thresholds, n_left = search.candidates(mask, feature, thin=False)
        m = thresholds.size
        keep = thin_thresholds(m, max_thresholds)
        if keep.size < m and not stopped:
            lo, hi = _bracket(thresholds, threshold, keep)

            def cost_at(c):
                left_mask = search.mask(rows[: n_left[c]])
                return (search.split_penalty + _fixed_cost(search, node.left, left_mask)
                        + _fixed_cost(search, node.right, mask & ~left_mask))

            try:
                best_cost = _fixed_cost(search, node, mask)
                while hi - lo > 1:
                    inner = np.arange(lo + 1, hi)
                    final = inner.size <= max_thresholds
                    idx = inner if final else inner[thin_thresholds(inner.size, max_thresholds)]
                    costs = np.array([cost_at(c) for c in idx])
                    k = int(np.argmin(costs))
                    if improves(costs[k], best_cost):
                        best_cost, threshold = float(costs[k]), float(thresholds[idx[k]])
                    if final:
                        break
                    lo = int(idx[k - 1]) if k > 0 else lo
                    hi = int(idx[k + 1]) if k + 1 < idx.size else hi
            except SearchTimeout:
                stopped = True
        right_side = mask & goes_right(search.X[:, feature], threshold)
        return Split(feature=feature, threshold=threshold, samples=np.flatnonzero(mask),
                     left=visit(node.left, mask & ~right_side), right=visit(node.right, right_side))

    tree = visit(root, search.mask(root.samples))
    for leaf in leaves_of(tree):  # solved past the deadline if evicted: the tree is returned
        leaf.cost = search.leaf_cost(search.mask(leaf.samples), timed=False)
    return tree, stopped


def _complete(search, mask, max_depth, incumbent, deadline):
    """The exact completion (module docstring): the unthinned search below ``incumbent``.

    Runs the exact search's dynamic program over *all* candidates with the
    cost ``incumbent`` as the root's upper bound, sharing the leaf costs
    ``search`` has already solved (same leaf LP, same keys), until
    ``deadline`` (a :class:`~sktree_symbolic._problem.Deadline` or ``None``).

    Returns
    -------
    node : Split or Leaf or None
        A tree improving on ``incumbent``, ``None`` if none was found.
    finished : bool
        The search finished: ``node`` is then optimal, or, if ``None``, the
        incumbent is.
    bound : float
        A proven lower bound on the optimum (``min`` with ``incumbent``).
    """
    full = Search(search.X, search.leaves.leaf_problem, search.split_penalty,
                  deadline=deadline, cache_size=search.memo.maxsize, leaves=search.leaves)
    samples = np.flatnonzero(mask)
    try:
        entry = full.solve(mask, max_depth, incumbent, is_root=True)
    except SearchTimeout:
        best = full.root_best
        node = None
        if best is not None and improves(best[0], incumbent):
            node = build_tree(best[1], full.X, samples, full.leaves)
        bound = min(full.root_lower_bound(mask, max_depth), incumbent)
        return node, False, bound if node is None else min(bound, tree_cost(node, full.split_penalty))
    if entry.cost is not None:  # it improves on the incumbent: the optimum
        node = build_tree(entry.tree, full.X, samples, full.leaves)
        return node, True, tree_cost(node, full.split_penalty)
    # Otherwise the search proved that nothing improves on the incumbent: it is optimal.
    return None, True, min(entry.lb, incumbent)


def greedy_tree(leaves, X, split_penalty, max_depth, max_thresholds, deadline, screen=None):
    """The plain greedy tree (no refinement) on a shared leaf cache.

    What the exact search keeps as its fallback under a deadline
    (:func:`sktree_symbolic.solvers.exact.solve`): grown until ``deadline``,
    its LPs are cached for the search that follows.

    Parameters
    ----------
    leaves : LeafCache
    X : ndarray of shape (n_samples, n_features)
    split_penalty : float
    max_depth : int
    max_thresholds : int or None
    deadline : Deadline or None
    screen : int or None, default=None
        ``settings.screen_splits`` (:func:`_candidates`).

    Returns
    -------
    cost : float
    root : Split or Leaf
        Every node with its samples, every leaf with its cost.
    """
    search = Search(X, leaves.leaf_problem, split_penalty, max_thresholds=max_thresholds,
                    deadline=deadline, leaves=leaves)
    # One thread, with node models (their LPs are counted in ``leaves``, see _Threads.release).
    find, _ = _axis_finder(search, screen, _Threads(leaves, 1))
    root, _ = grow(_root_leaf(search), max_depth, search.split_penalty, find,
                   progress=search.progress)
    return tree_cost(root, search.split_penalty), root


def _known_coefficients(root, leaf_problem):
    """Give each leaf of ``root`` the coefficients of its own leaf LP's solve, where
    ``leaf_problem`` remembers them (:meth:`~sktree_symbolic._leaf.LeafProblem.known_solution`:
    wide problems) at the leaf's cost: the polish then takes them instead of solving the
    leaf LP once more (at 10^4 x 231, four leaf LPs of a depth-2 tree, about a tenth of the
    fit). The leaf LP's optimum either way; no leaf without a remembered solve changes."""
    for leaf in leaves_of(root):
        if leaf.coef is not None or leaf.cost is None:
            continue
        known = leaf_problem.known_solution(leaf.samples)
        if known is not None and not improves(leaf.cost, known[0]) and not improves(known[0], leaf.cost):
            leaf.coef = known[1]


def _root_leaf(search):
    """The root leaf, solved whatever the deadline, so that a tree exists."""
    return Leaf(samples=np.arange(search.n),
                cost=search.leaf_cost(np.ones(search.n, dtype=bool), timed=False))


def check_depth(problem):
    """Raise ``ValueError`` if the greedy fit cannot take ``problem.max_depth``.

    As for the exact search (:func:`~sktree_symbolic.solvers._search.check_depth`):
    the fit runs at ``max_depth`` clipped to the distinct inputs minus one,
    at most :data:`~sktree_symbolic.solvers._search.MAX_SEARCH_DEPTH` levels.
    Returns the depth the fit runs at.
    """
    return _search.check_depth(problem, "greedy")



REFINE_EXACT_REFUSED = (
    "refine='exact' runs the exact search, which enumerates axis-aligned splits only; "
    "with split_type='oblique' use method=Greedy() (refine=None, the oblique greedy fit) or "
    "method='milp'.")

def solve(problem, *, start=None, polish=True, complete="auto", cache_size=DEFAULT_CACHE_SIZE):
    """Greedy top-down symbolic tree, optionally refined by the exact search.

    See the module docstring for the algorithm, the thinning, the time and
    when a bound is reported. ``problem.settings`` gives

    * ``max_thresholds``: candidate thresholds per feature and node
      (quantiles of the node's distinct values); ``None`` tries every
      midpoint;
    * ``refine``: ``"exact"``: the exact lookahead of ``refine_depth`` levels
      over the same thinned candidates, then the threshold polish, kept
      only when it improves on the plain greedy tree; then, as ``complete``
      says, the exact completion. ``None`` or ``"milp"``: the plain greedy
      tree (the MILP refinement is composed in :mod:`sktree_symbolic.solvers`);
    * ``refine_depth``: levels of the lookahead (clipped to ``max_depth``);
      ``None`` or ``>= max_depth``: the thinned exact search of the whole tree.

    Parameters
    ----------
    problem : TreeProblem
    start : Split or Leaf, optional
        A tree with samples on every node (leaf costs solved if missing). It
        is returned unless the fit finds a tree cheaper by more than the
        tolerance of :func:`~sktree_symbolic.solvers._search.improves`; the
        exact completion starts from the better of the two.
    polish : bool, default=True
        ``refine="exact"`` only: polish the lookahead tree's thresholds.
        ``False`` returns the lookahead tree itself, e.g. :math:`T_K` of the
        whole tree with ``refine_depth=None``.
    complete : {"auto", True, False}, default="auto"
        ``refine="exact"`` only: finish with the exact completion for the
        rest of the deadline. ``"auto"``: whenever the deadline has an end;
        without one only when
        :func:`~sktree_symbolic.solvers.exact.exact_search_fits` (the
        problems ``method="auto"`` gives to the exact search). ``True``:
        always; ``False``: never.
    cache_size : int, default=DEFAULT_CACHE_SIZE
        Entries of the leaf-cost and subproblem caches.

    Returns
    -------
    root : Split or Leaf
        Every node with its training samples and every leaf with its cost
        (thresholds in scaled units).
    report : SolveReport
        ``solver="greedy"``; objective and (when proven) bound in scaled
        units; ``stats``: ``leaf_solves``, ``cache_hits``, ``thinned``,
        ``refined`` (a search of the whole tree finished: the thinned one
        with ``refine_depth >= max_depth``, or the completion),
        ``completed`` (``None`` if the completion did not run, else whether
        it finished), ``start_kept`` and ``depth``.
    """
    if complete not in ("auto", True, False):
        raise ValueError(f"complete must be 'auto', True or False; got {complete!r}.")
    settings = problem.settings
    oblique = settings.split_type == "oblique"
    if oblique and settings.refine == "exact":
        raise ValueError(REFINE_EXACT_REFUSED)
    t0 = time.perf_counter()
    max_depth = check_depth(problem)
    refine = "exact" if settings.refine == "exact" else None
    max_thresholds = settings.max_thresholds
    deadline = problem.deadline
    progress = Progress.for_problem(problem, "greedy, oblique splits" if oblique else
                                    "greedy" if refine is None else "greedy, refine='exact'")
    search = Search(problem.X, problem.leaf_problem(), problem.split_penalty, progress=progress,
                    max_thresholds=max_thresholds, deadline=deadline, cache_size=cache_size)
    lam = search.split_penalty
    mask = np.ones(search.n, dtype=bool)
    start_cost = np.inf
    if start is not None:
        start_cost, start = evaluate_start(start, search.leaves, lam)
        if progress is not None:
            progress.incumbent(start_cost)
    root = _root_leaf(search)
    root_leaf_cost = root.cost
    threads = _Threads(search.leaves, 1 if oblique else n_threads(settings.n_jobs))
    if oblique:
        from ._oblique import ObliqueSplits

        find, find_level = ObliqueSplits(problem, search.leaves), None
    else:
        find, find_level = _axis_finder(search, settings.screen_splits, threads)
    try:
        root, stopped = grow(root, max_depth, lam, find, find_level=find_level,
                             progress=search.progress)
    finally:
        threads.close()
    if oblique and not stopped:
        # a hyperplane chosen for two leaves is revisited once the subtrees below it are grown
        root, stopped = find.refine(root)
    refined = False
    if refine == "exact" and not stopped and max_depth > 0:
        depth = (max_depth if settings.refine_depth is None
                 else min(int(settings.refine_depth), max_depth))
        if progress is not None:
            progress.phase(f"lookahead of {depth} levels")
        try:
            ahead = Leaf(samples=np.arange(search.n), cost=search.leaf_cost(mask))
        except SearchTimeout:
            stopped = True
        else:
            ahead, stopped = grow(ahead, max_depth, lam,
                                  _window_finder(search, max_depth, depth, max_thresholds, polish))
        if not stopped:
            # Only a finished search of the whole tree proves anything.
            refined = depth == max_depth
            if polish and max_thresholds is not None and search.thinned:
                ahead, stopped = _polish(search, ahead, max_thresholds)
            if improves(tree_cost(ahead, lam), tree_cost(root, lam)):
                root = ahead
                if progress is not None:
                    progress.incumbent(tree_cost(root, lam))
    completed, bound = None, None
    if refine == "exact" and complete == "auto":
        # With a deadline, the rest of it; without one, only where the
        # exact search is expected to finish (the plan's rule).
        from . import exact_completion

        complete = exact_completion(problem)
    # The completion only adds something where the thinned search was not already exact.
    if (refine == "exact" and complete and not stopped and max_depth > 0
            and not (refined and not search.thinned)):
        incumbent = min(tree_cost(root, lam), start_cost)
        if progress is not None:
            progress.phase("exact completion")
        node, completed, bound = _complete(search, mask, max_depth, incumbent, deadline)
        if node is not None:
            root = node
        refined = refined or completed
        stopped = not completed
    objective = tree_cost(root, lam)
    # The oblique directions are heuristics: only a root leaf within the penalty is proven.
    proven = (not oblique and not stopped and (completed or not search.thinned)
              and (max_depth <= 1 or refined)) or root_leaf_cost <= lam
    if proven:
        bound = objective if bound is None else min(bound, objective)
    start_kept = start is not None and not improves(objective, start_cost)
    if start_kept:
        objective = start_cost
        if bound is not None:
            bound = min(bound, start_cost)
        root = start
    else:
        _known_coefficients(root, search.leaves.leaf_problem)
    report = SolveReport(
        solver="greedy",
        status="time_limit" if stopped else ("optimal" if proven else "heuristic"),
        is_optimal=bool(proven),
        has_solution=True,
        objective=float(objective),
        bound=None if bound is None else float(bound),
        solve_time=time.perf_counter() - t0,
        time_limit_reached=bool(stopped),
        stats=dict(leaf_solves=threads.n_solves, cache_hits=threads.n_hits, threads=len(threads),
                   thinned=search.thinned, refined=refined, completed=completed,
                   start_kept=start_kept, depth=max_depth, split_type=settings.split_type),
    )
    if progress is not None:
        progress.finish(report)
    return root, report


class GreedySolver:
    """The greedy fit as a registered solver (:data:`sktree_symbolic.solvers.SOLVERS`): one
    growth loop (:func:`grow`), registered twice, as ``"greedy"`` for axis-aligned splits
    and as ``"oblique_greedy"`` (:data:`OBLIQUE_SOLVER`) for oblique ones."""

    def __init__(self, name, split_type):
        self.name = name
        self.split_type = split_type

    def available(self):
        """Always: the fit needs only the package, HiGHS and SciPy."""
        return True

    def supports(self, problem):
        """Why this greedy fit cannot take ``problem``, or ``None``."""
        settings = problem.settings
        if settings.split_type != self.split_type:
            other = "oblique_greedy" if self.split_type == "axis" else "greedy"
            return (f"the {self.name!r} fit grows split_type={self.split_type!r} trees "
                    f"(split_type={settings.split_type!r}: {other!r})")
        if settings.split_type == "oblique" and settings.refine == "exact":
            return REFINE_EXACT_REFUSED
        try:
            check_depth(problem)
        except ValueError as err:
            return str(err)
        return None

    def solve(self, problem, *, start=None, **options):
        """:func:`solve` with the plan's ``options`` (``complete``)."""
        return solve(problem, start=start, **options)


SOLVER = GreedySolver("greedy", "axis")
OBLIQUE_SOLVER = GreedySolver("oblique_greedy", "oblique")
