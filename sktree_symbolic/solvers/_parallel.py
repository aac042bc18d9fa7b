r"""Both cores for the exact search: the root's splits in parallel, with one shared incumbent.

What runs in parallel
---------------------
The exact search (:mod:`~sktree_symbolic.solvers.exact`) spends most of its
time in the root's last sweep: after iterative deepening has found the best
tree of depth ``D - 1`` (a small part of the time: docs/solver_plan.md),
every root split ``(f, t)`` is evaluated with
children of depth ``D - 1``. :class:`RootSweep` cuts that sweep into fixed
*pieces*, contiguous runs of the serial order of the root's candidates
(features in increasing index, each feature's thresholds in
:func:`~sktree_symbolic.solvers._search.bisection_order`), each feature cut
into :data:`RUNS_PER_FEATURE` runs (more when there are fewer features than
jobs). Worker processes (``fork``: they inherit the data, the leaf cache and
the subproblem memo built so far, and each has its own HiGHS model) take
the next piece not yet taken, the parent being one of them, and search it
with :meth:`~sktree_symbolic.solvers._search.Search.sweep` (``span``): a
piece in the middle of a feature first evaluates its anchors (the ends and
the midpoints of the gaps that contain it) for their bounds only. The leaf
costs one worker solves are read by the others (:class:`SharedCosts`): the
workers meet many of the same sample sets.

Processes, not threads: on small sets about a third of a leaf LP's time is
Python (masks, keys, the cache), which the GIL serialises;
greedy's threads (:mod:`~sktree_symbolic.solvers.greedy`) pay off only on
large nodes, where HiGHS's own time (which releases the GIL) dominates.
Only the last sweep: the shallower searches of iterative deepening are
short (above), and their caches are what the workers start from.

The shared incumbent
--------------------
Every piece publishes the cost of each tree it takes in its slot of a shared
array, and reads the others' slots before every candidate and gap of the
root: it prunes against ``min(its own incumbent, c + SLACK(c))`` over the
others' costs ``c``, with :data:`SHARED_SLACK`. The slack, far above the
search's tie tolerance (:data:`~sktree_symbolic.solvers._search.REL_TOL`),
is what makes the result independent of the timing: a piece still finds the
trees that tie with another piece's, so that the merge can prefer the first
in the serial order. (Pruning against ``c`` itself would lose the tie of an
earlier piece whenever a later piece happened to publish first.) Subtrees
deeper than the root are searched against the bound their root candidate was
given, so a new incumbent tightens the next candidate, not the current one.

The merge
---------
Each piece returns the trees it took, in its search order. The parent
replays them piece after piece, in the serial order, through the root's own
rule (a tree replaces the incumbent when it improves on it by more than the
tolerance, :func:`~sktree_symbolic.solvers._search.improves`). Every tree the
serial search would take is among them (its incumbent at that point is never
above the piece's, up to the slack), so the replay takes the same ones and
the result is the one-process tree: the same optimum always, and the same
tree wherever optima are not tied within the tolerance and on exact ties
(the same sets, e.g. a duplicated feature), whatever the timing.
(Distinct costs chained within ``1e-9`` of each other may resolve otherwise.)

Time, bounds and failures
-------------------------
Every worker reads the fit's one :class:`~sktree_symbolic._problem.Deadline`
(``time.perf_counter`` is the system's monotonic clock, the same in every
process) and stops within one leaf LP of it. Then the parent merges what
every piece took (the best tree found by any worker) and raises
:class:`~sktree_symbolic.solvers._search.SearchTimeout`, with
:attr:`RootSweep.lower_bound` valid for the whole problem: per root
candidate, the largest of the processes' cached bounds
(:meth:`~sktree_symbolic.solvers._search.Search.split_bounds`) and, on a
finished piece, the piece's own bound (the cheapest of its trees and of the
bounds of the splits it did not take); then the minimum over the candidates
and the root leaf. Workers are terminated in a ``finally`` (they never
outlive the fit), and one that raises or dies becomes a ``RuntimeError``
naming it, never a hang.

When it runs
------------
A process costs tens of milliseconds to start and to return its pieces, and
on a busy machine a second process may not get a core at all, so small
searches stay in one process. The rule (:data:`PARALLEL_MIN_WORK`) is
counted, not timed, so that whether a search runs in parallel depends on the
problem only: the sweep's size is estimated as the subproblems the root's
iterative deepening searched before it times the square root of the number
of root candidates (the ratios measured: docs/solver_plan.md). A depth-1 search (one
subproblem before its sweep, which bisection prunes to a few leaf LPs per
feature) stays serial. So does every search where processes cannot be
forked (:func:`can_fork`: Windows has no ``fork``, a daemon process may not
have children). The timings with the rule off, one process against two,
are in docs/solver_plan.md.
"""

from __future__ import annotations

import mmap
import multiprocessing
import time
import traceback
from multiprocessing.connection import wait

import numpy as np

from ._search import Frame, SearchTimeout, bisection_order, improves

__all__ = ["RootSweep", "SharedCosts", "can_fork", "n_threads", "PARALLEL_MIN_WORK", "SHARED_SLACK",
           "SHARED_ABS_SLACK", "RESULT_GRACE", "SHARED_TABLE_BYTES"]


def n_threads(n_jobs):
    """Workers (processes of the exact search, threads of the greedy growth) for ``n_jobs``.

    joblib's convention: ``None`` is one, ``-1`` all cores, ``-2`` all but one.
    """
    from joblib import effective_n_jobs

    return max(1, int(effective_n_jobs(1 if n_jobs is None else n_jobs)))


PARALLEL_MIN_WORK = 2000
"""Least estimated size of the root's last sweep, in subproblems, for which
it runs in several processes (module docstring, "When it runs"): a sweep of
this size takes far longer than starting the workers and collecting their
pieces (docs/solver_plan.md)."""

SHARED_SLACK = 1e-6
"""Relative margin added to the other pieces' incumbents before a piece
prunes against them (module docstring): far above the tie tolerance ``1e-9``,
so ties are still found, and far below any gain of pruning."""

SHARED_ABS_SLACK = 1e-9
"""Absolute floor of that margin, in the scaled units of the search (the root
leaf costs at most 1): far above the search's absolute tolerance
(:data:`~sktree_symbolic.solvers._search.ABS_TOL`, ``1e-12``). Without it the
margin of a cost near zero (leaves that fit their samples exactly, whose costs
are rounding residues of ``1e-16``) would cancel against that tolerance, and a
piece would prune the tie of an earlier piece whenever a later one published a
smaller residue first."""

RESULT_GRACE = 60.0
"""Seconds past the fit's deadline after which the parent stops waiting for a
worker's result (a worker stops within one leaf LP of the deadline, then
computes its bounds) and raises instead of hanging."""


SHARED_TABLE_BYTES = 64 * 2**20
"""Bytes of each worker's table of solved leaf costs (:class:`SharedCosts`):
at most ``2**18`` sets, fewer when a set's key (``n_samples / 8`` bytes) is
long."""


class SharedCosts:
    """Leaf costs solved by the worker processes, readable by all of them.

    Within one feature's sweep, and even more between features, the workers
    meet the same sample sets (200 x 2 at depth 3: 2820 of the 7126 and 6061
    LPs of the two workers were the same sets); a cost one worker solved is
    a cache hit for the others. One open-addressing table per worker in
    shared memory, written by its owner only (no lock): the key, the value,
    then the flag that makes the slot visible, in that order. A reader that
    sees the flag sees the rest on x86-64, whose stores are not reordered
    (:meth:`for_machine` gives ``None`` elsewhere: no sharing). A full table
    (half its slots) takes no more sets; the worker's own cache still does.

    Parameters
    ----------
    n_tables : int
        Worker processes.
    key_bytes : int
        Length of a set's key (``ceil(n_samples / 8)``).
    """

    MAX_SLOTS = 2**18

    def __init__(self, n_tables, key_bytes):
        slots = SHARED_TABLE_BYTES // (key_bytes + 9)
        self.slots = int(min(self.MAX_SLOTS, 2 ** int(np.log2(max(slots, 2)))))

        def array(shape, dtype):
            # Anonymous shared memory: inherited by the forked workers, and
            # its zero pages are only allocated once written.
            size = int(np.prod(shape)) * np.dtype(dtype).itemsize
            return np.frombuffer(mmap.mmap(-1, size), dtype=dtype).reshape(shape)

        self.keys = array((n_tables, self.slots, key_bytes), np.uint8)
        self.values = array((n_tables, self.slots), np.float64)
        self.full = array((n_tables, self.slots), np.uint8)
        self.n_tables = n_tables
        self.own = 0  # the table this process writes (set in each worker after the fork)
        self.count = 0

    @classmethod
    def for_machine(cls, n_tables, key_bytes):
        """A :class:`SharedCosts`, or ``None`` where the store order it relies on is not given."""
        import platform

        if platform.machine().lower() not in ("x86_64", "amd64"):
            return None
        return cls(n_tables, key_bytes)

    def get(self, key):
        """The cost of the set ``key`` if another worker solved it, else ``None``."""
        mask = self.slots - 1
        start = hash(key) & mask
        for t in range(self.n_tables):
            if t == self.own:
                continue
            full, keys = self.full[t], self.keys[t]
            slot = start
            while full[slot]:
                if keys[slot].tobytes() == key:
                    return float(self.values[t, slot])
                slot = (slot + 1) & mask
        return None

    def put(self, key, value):
        """Publish the cost ``value`` of the set ``key`` in this worker's table."""
        if 2 * self.count >= self.slots:
            return
        mask = self.slots - 1
        full, keys = self.full[self.own], self.keys[self.own]
        slot = hash(key) & mask
        while full[slot]:
            if keys[slot].tobytes() == key:
                return
            slot = (slot + 1) & mask
        keys[slot] = np.frombuffer(key, dtype=np.uint8)
        self.values[self.own, slot] = value
        full[slot] = 1  # last: the slot becomes visible to the readers
        self.count += 1


RUNS_PER_FEATURE = 2
"""Each feature's thresholds are cut into at least this many runs of their
order (pieces): a worker that is done takes the next run, which balances the
work better than whole features, while each run in the middle of a feature
first evaluates its anchors (the leaf LPs of the longest worker, whole
features against runs: docs/solver_plan.md)."""

RUN_LENGTH = 50
"""... and into runs of at most about this many thresholds: a long run's
anchors (about ``log2`` of its length) are a small part of it
(docs/solver_plan.md)."""


def can_fork():
    """Whether this process can fork workers: a ``fork`` start method (not on
    Windows) and not a daemon process (which may not have children)."""
    return ("fork" in multiprocessing.get_all_start_methods()
            and not multiprocessing.current_process().daemon)


def _slack(cost):
    return cost + SHARED_SLACK * abs(cost) + SHARED_ABS_SLACK


class _PieceFrame(Frame):
    """The incumbent of one piece: its own trees, and the others' costs from the shared array."""

    def __init__(self, search, ub, index, shared):
        self.index, self.shared, self.chain = index, shared, []
        super().__init__(search, ub, np.inf, is_root=False)

    @property
    def bound(self):
        others = self.shared.copy()
        others[self.index] = np.inf
        best = float(others.min())
        return self._bound if best == np.inf else min(self._bound, _slack(best))

    @bound.setter
    def bound(self, value):
        self._bound = value

    def take(self, cost, tree):
        super().take(cost, tree)
        self.chain.append((cost, tree))
        self.shared[self.index] = cost
        if self.search.progress is not None:  # the parent's log
            self.search.progress.incumbent(cost)


class RootSweep:
    """The root's last sweep in ``n_jobs`` processes (module docstring).

    Set as :attr:`Search.root_sweep <sktree_symbolic.solvers._search.Search>`;
    the root frame of :meth:`~sktree_symbolic.solvers._search.Search.solve`
    at ``depth`` calls :meth:`sweep` instead of its own loop over the features.

    Parameters
    ----------
    n_jobs : int
        Processes, the parent included (at least 1).
    depth : int
        The depth of the whole search (iterative deepening's shallower root
        searches stay serial).
    min_work : int, default=PARALLEL_MIN_WORK
        The size rule; below it the sweep runs in the parent alone.
    order : sequence of int or None, default=None
        For tests: run the pieces in this order in the parent alone (no
        process), to check that the result does not depend on which piece
        finishes first.

    Attributes
    ----------
    jobs : int
        Processes the sweep ran in (1: serial).
    stats : dict
        The workers' counters (``leaf_solves``, ``cache_hits``,
        ``subproblems``, ``leaf_cache_evictions``, ``memo_evictions``,
        ``gap_prunes``, ``leaf_skips``), the parent's excluded.
    lower_bound : float or None
        After a time-out in the sweep, a lower bound of the whole problem.
    work : int or None
        The size rule's estimate of the sweep's subproblems
        (``report.stats["sweep_estimate"]``; ``None`` if the search stopped
        before the sweep).
    cpu : list of float
        CPU seconds of each process in the sweep, the parent's first
        (``report.stats["sweep_cpu"]``): on an idle machine the sweep takes
        about the largest.
    """

    def __init__(self, n_jobs, depth, min_work=PARALLEL_MIN_WORK, order=None):
        self.n_jobs = max(1, int(n_jobs))
        self.depth = int(depth)
        self.min_work = min_work
        self.order = order
        self.jobs = 1
        self.work = None
        self.cpu = []
        self.stats = dict.fromkeys(_COUNTERS, 0)
        self.lower_bound = None

    def takes(self, depth):
        """Whether the root frame at ``depth`` runs its sweep here."""
        return depth == self.depth

    def plan(self, search, mask):
        """The pieces in the serial order, and the number of root candidates.

        A piece is a list of ``(feature, lo, hi)``: the positions ``lo..hi-1``
        of the feature's :func:`bisection_order`. Each feature of ``m``
        thresholds is cut into ``max(RUNS_PER_FEATURE, ceil(jobs / features),
        ceil(m / RUN_LENGTH))`` runs of about the same length (at most ``m``).
        """
        sizes = [search.candidates(mask, f)[1].size for f in search.splittable]
        parts = max(RUNS_PER_FEATURE, -(-self.n_jobs // max(len(sizes), 1)))
        pieces = []
        for f, m in zip(search.splittable, sizes, strict=True):
            runs = min(max(parts, -(-m // RUN_LENGTH)), m)
            cuts = np.linspace(0, m, runs + 1).round().astype(int)
            pieces += [[(f, int(lo), int(hi))] for lo, hi in zip(cuts[:-1], cuts[1:], strict=True)
                       if lo < hi]
        return pieces, sum(sizes)

    def sweep(self, search, mask, depth, frame):
        """The root's sweep of every feature, offering the merged trees to ``frame``."""
        pieces, total = self.plan(search, mask)
        jobs = min(self.n_jobs, len(pieces))
        self.work = int(round(search.n_subproblems * np.sqrt(total)))  # the size rule's estimate
        if self.order is None and (jobs < 2 or self.work < self.min_work or not can_fork()):
            for feature in search.splittable:
                search.sweep(mask, feature, depth, frame)
            return
        shared = np.frombuffer(multiprocessing.get_context("fork").RawArray("d", len(pieces)))
        shared[:] = np.inf
        run = _Run(search, mask, depth, pieces, shared, frame.bound)
        if self.order is not None:
            results = [run.work(iter(self.order))]
        else:
            self.jobs = jobs
            if search.progress is not None:
                search.progress.phase(f"the root's last sweep: {len(pieces)} pieces in {jobs} processes")
            results = run.in_processes(jobs)
        self.cpu = [own["cpu"] for own in results]
        for own in results[1:]:
            for key in _COUNTERS:
                self.stats[key] += own["counts"][key]
            search.thinned = search.thinned or own["thinned"]
        if search.progress is not None:
            with search.progress.lock:
                search.progress.n_solves += self.stats["leaf_solves"]
                search.progress.n_hits += self.stats["cache_hits"]
        # The merge, in the serial order (module docstring).
        found = {}
        for own in results:
            found.update(own["pieces"])
        complete = True
        for k in range(len(pieces)):
            chain, split_lb, done = found.get(k, ((), np.inf, False))
            for cost, tree in chain:
                if improves(cost, frame.bound):
                    frame.take(cost, tree)
            frame.split_lb = min(frame.split_lb, split_lb)
            complete = complete and done
        if not complete:
            self.lower_bound = self._bound(search, mask, depth, pieces, found, results)
            raise SearchTimeout

    def _bound(self, search, mask, depth, pieces, found, results):
        """:attr:`lower_bound` after a time-out (module docstring)."""
        arrays = [own["bounds"] for own in results if own["bounds"] is not None]
        bounds = [np.max(np.vstack(col), axis=0) if col[0].size else col[0]
                  for col in zip(*arrays, search.split_bounds(mask, depth), strict=True)]
        index = {f: i for i, f in enumerate(search.splittable)}
        for k, spans in enumerate(pieces):
            chain, split_lb, done = found.get(k, ((), np.inf, False))
            if not done:
                continue
            # Every candidate of a finished piece costs at least this.
            piece_lb = min([split_lb] + [cost for cost, _ in chain])
            for f, lo, hi in spans:
                at = bisection_order(bounds[index[f]].size)[lo:hi]
                bounds[index[f]][at] = np.maximum(bounds[index[f]][at], piece_lb)
        leaf = search.leaf_cost(mask, timed=False)
        return float(min([leaf] + [float(b.min()) for b in bounds if b.size]))


_COUNTERS = ("leaf_solves", "cache_hits", "subproblems", "leaf_cache_evictions", "memo_evictions",
             "gap_prunes", "leaf_skips")


def _counts(search):
    return dict(leaf_solves=search.leaves.n_solves, cache_hits=search.leaves.n_hits,
                subproblems=search.n_subproblems, leaf_cache_evictions=search.leaves.cache.evictions,
                memo_evictions=search.memo.evictions, gap_prunes=search.n_gap_prunes,
                leaf_skips=search.n_leaf_skips)


class _Run:
    """One parallel sweep: the pieces, the shared array, the next-piece counter."""

    def __init__(self, search, mask, depth, pieces, shared, bound):
        self.search, self.mask, self.depth = search, mask, depth
        self.pieces, self.shared, self.bound = pieces, shared, bound
        ctx = multiprocessing.get_context("fork")
        self.next = ctx.RawValue("i", 0)
        self.lock = ctx.Lock()
        self.shared_costs = None

    def _taken(self):
        """The pieces this process takes: the next one not yet taken, until none is left."""
        while True:
            with self.lock:
                i = self.next.value
                self.next.value += 1
            if i >= len(self.pieces):
                return
            yield i

    def work(self, indices):
        """Search the pieces ``indices`` in this process; its results (picklable)."""
        search = self.search
        before, cpu = _counts(search), time.process_time()
        results = {}
        stopped = False
        for k in indices:
            frame = _PieceFrame(search, self.bound, k, self.shared)
            try:
                for feature, lo, hi in self.pieces[k]:
                    search.sweep(self.mask, feature, self.depth, frame, span=(lo, hi))
            except SearchTimeout:
                stopped = True
            results[k] = (frame.chain, frame.split_lb, not stopped)
            if stopped:
                break
        expired = stopped or (search.deadline is not None and search.deadline.expired())
        after = _counts(search)
        return dict(pieces=results, thinned=search.thinned, cpu=time.process_time() - cpu,
                    counts={key: after[key] - before[key] for key in _COUNTERS},
                    bounds=search.split_bounds(self.mask, self.depth) if expired else None)

    def _child(self, index, send):
        # In the worker: the parent's log is not printed from here (its last
        # line gets the summed counts).
        self.search.leaves.progress = None
        if self.shared_costs is not None:
            self.shared_costs.own = index
        try:
            send.send(("ok", self.work(self._taken())))
        except BaseException:  # noqa: BLE001 - reported to the parent, which raises
            send.send(("error", traceback.format_exc()))
        finally:
            send.close()

    def in_processes(self, jobs):
        """The parent's results and those of ``jobs - 1`` forked workers, in that order."""
        ctx = multiprocessing.get_context("fork")
        children = []
        leaves = self.search.leaves
        self.shared_costs = SharedCosts.for_machine(jobs, (self.search.n + 7) // 8)
        leaves.shared = self.shared_costs
        try:
            for index in range(1, jobs):
                recv, send = ctx.Pipe(duplex=False)
                process = ctx.Process(target=self._child, args=(index, send), daemon=True,
                                      name="sktree-exact-worker")
                process.start()
                send.close()
                children.append((process, recv))
            results = [self.work(self._taken())]
            for i, (process, recv) in enumerate(children, start=1):
                results.append(self._collect(i, process, recv))
            return results
        finally:
            leaves.shared = None
            for process, recv in children:
                if process.is_alive():
                    process.terminate()
                process.join()
                recv.close()

    def _collect(self, i, process, recv):
        """Worker ``i``'s results, or a ``RuntimeError`` if it failed, died or does not answer."""
        deadline = self.search.deadline
        while True:
            timeout = None
            if deadline is not None and deadline.end is not None:
                timeout = deadline.remaining() + RESULT_GRACE
            ready = wait([recv, process.sentinel], timeout)
            if not ready:
                raise RuntimeError(
                    f"worker {i} of the exact search (process {process.pid}) sent no result "
                    f"{RESULT_GRACE:.0f} s after the fit's deadline; it was terminated.")
            if recv in ready:
                try:
                    status, payload = recv.recv()
                except EOFError:  # closed without a result: the worker died
                    process.join(RESULT_GRACE)
                else:
                    if status == "ok":
                        return payload
                    raise RuntimeError(f"worker {i} of the exact search failed:\n{payload}")
            if not process.is_alive():
                raise RuntimeError(
                    f"worker {i} of the exact search (process {process.pid}) ended with exit "
                    f"code {process.exitcode} without sending its result (killed, or out of "
                    f"memory?); run with n_jobs=1 to search in one process.")
