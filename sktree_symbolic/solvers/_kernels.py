"""Compiled parts of the exact search (numba, cached on disk), beside the Python engine of ``_search``.

:func:`depth_one_sweep` is a whole depth-1 subproblem of
:meth:`~sktree_symbolic.solvers._search.Search.solve` (one split, two leaves)
in one compiled call: for every feature the thresholds in bisection order,
each gap discarded by the monotone bound ``lambda_c + l(L_a) + l(R_b)``, the
right leaf and then the left one solved by the leaf LP's compiled dual
simplex (:func:`sktree_symbolic._simplex.leaf_solve_cost`) warm-started from
the previous leaf. It is a transcription of ``Search.sweep`` and
``Search.split_at`` at depth 1 (same order, same comparisons, same bounds),
so it returns the tree the Python sweeps return; what it saves is the Python
work around each leaf LP (the subproblem cache, the masks and their keys),
which was most of the search's time on small leaves.

:func:`depth_two_sweep` does the same one level up: a whole depth-2 subproblem
(its iterative deepening, every feature's thresholds in bisection order, each
gap discarded by ``lambda_c + T(L_a, 1) + T(R_b, 1)``, since a depth-1
subtree's optimum is monotone in its sample set too), each child a depth-1
subproblem searched by :func:`depth_one_sweep` called from compiled code, with
the hints of ``Search._hint`` and the seeds of its own sweep's records; the
depth-1 subproblems' entries live in a :class:`SubproblemTable` shared with
``Search.solve``. It cannot read the clock: under a deadline each call stops
after a budget of leaf LPs (:data:`STOPPED`) and is resumed by the caller,
which reads the clock in between (``_search.KERNEL_LP_BUDGET``).

Without numba the functions are plain Python and ``_search`` does not call
them (:data:`AVAILABLE`).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from .. import _simplex

__all__ = ["AVAILABLE", "is_loaded", "LeafTable", "SubproblemTable", "depth_one_sweep", "depth_two_sweep",
           "depth_two_layout",
           "table_get_mask", "table_put_mask", "entry_get_mask", "entry_put_mask", "entry_side_bounds",
           "thin_count", "SWEPT", "NEEDS_PYTHON", "STOPPED", "GROW"]

AVAILABLE = _simplex.AVAILABLE
"""Whether the kernels are compiled (numba importable)."""

SWEPT, NEEDS_PYTHON, STOPPED = 0, 1, 2
"""Statuses of :func:`depth_one_sweep`: done; a leaf LP it cannot finish (a prediction
bound to add, a failure or infeasibility for HiGHS to decide), so the caller runs the
Python sweeps; the LP budget is spent (the caller reads the clock and runs the Python
sweeps, which read it before every LP)."""


def _jit(fn):
    if _simplex._numba is None:
        return fn
    return _simplex._numba.njit(cache=True, nogil=True)(fn)


@_jit
def _cutoff(incumbent, rel_tol, abs_tol):
    if incumbent == np.inf:
        return np.inf
    return incumbent - (rel_tol * abs(incumbent) + abs_tol)


# ------------------------------------------------------------------ the leaf-cost table
# An open-addressing hash table of leaf costs whose keys are the sample sets themselves (one
# bit per training sample, ``words`` uint64 each), compared in full on every probe: a lookup
# answers only for the very set, never for a set that merely hashes alike.


TABLE_INITIAL_SLOTS = 4096
"""Slots a :class:`LeafTable` starts with; it doubles up to its capacity as it fills.

A table of its full capacity (about 21 MB for 200 samples) cost a fresh
process up to 0.1 s of page faults on its first fit (docs/first_fit.md),
where a greedy fit stores a few hundred sets."""


class LeafTable:
    """Leaf costs by sample set, for compiled code and Python alike (``_search.LeafCache``).

    ``capacity`` slots at most (a power of two at least that). The table starts
    with :data:`TABLE_INITIAL_SLOTS` and doubles, keeping every entry, whenever
    an insertion would fill half of it (:meth:`reserve`: before a compiled
    sweep, for all the sets the sweep may store); at its capacity, half full,
    it is cleared instead (an evicted cost is only solved again; :attr:`dropped`
    counts the entries cleared), so the entries it holds are those a table of
    the full capacity would hold. One thread at a time: ``LeafCache.for_thread``
    views do not share it.
    """

    def __init__(self, n_samples, capacity):
        self.n_samples = int(n_samples)
        self.words = max(1, (int(n_samples) + 63) // 64)
        cap = 1
        while cap < capacity:
            cap *= 2
        self.capacity = cap
        self._allocate(min(cap, TABLE_INITIAL_SLOTS))
        self.state = np.zeros(2, dtype=np.int64)  # entries, entries dropped by clears
        self.buf = np.zeros(self.words, dtype=np.uint64)

    def _allocate(self, slots):
        self.keys = np.zeros((slots, self.words), dtype=np.uint64)
        self.values = np.zeros(slots)
        self.used = np.zeros(slots, dtype=np.uint8)

    @property
    def slots(self):
        return self.keys.shape[0]

    @property
    def arrays(self):
        return self.keys, self.values, self.used, self.state, self.buf

    def reserve(self, n_new):
        """Grow so that ``n_new`` more entries fit below half of the slots (up to the capacity)."""
        needed = 2 * (int(self.state[0]) + int(n_new))
        if needed <= self.slots or self.slots >= self.capacity:
            return
        slots = self.slots
        while slots < needed and slots < self.capacity:
            slots *= 2
        keys, values, used = self.keys, self.values, self.used
        self._allocate(slots)
        _table_rehash(keys, values, used, self.keys, self.values, self.used)

    def get(self, mask):
        """The cost of the set ``mask`` (bool, one per training sample), or ``None``."""
        value = table_get_mask(*self.arrays, mask)
        return None if value != value else float(value)

    def put(self, mask, value):
        self.reserve(1)
        table_put_mask(*self.arrays, mask, value)

    @property
    def dropped(self):
        return int(self.state[1])


@_jit
def _hash(words):
    h = np.uint64(0x9E3779B97F4A7C15)
    for k in range(words.shape[0]):
        h ^= words[k]
        h ^= h >> np.uint64(30)
        h *= np.uint64(0xBF58476D1CE4E5B9)
        h ^= h >> np.uint64(27)
        h *= np.uint64(0x94D049BB133111EB)
        h ^= h >> np.uint64(31)
    return h


@_jit
def _pack_mask(mask, buf):
    buf[:] = 0
    for i in range(mask.shape[0]):
        if mask[i]:
            buf[i >> 6] |= np.uint64(1) << np.uint64(i & 63)


@_jit
def _pack_rows(rows, lo, hi, buf):
    buf[:] = 0
    for i in range(lo, hi):
        r = rows[i]
        buf[r >> 6] |= np.uint64(1) << np.uint64(r & 63)


@_jit
def _table_slot(keys, used, buf):
    """The slot holding the set ``buf`` (linear probing from its hash), else the free slot
    that ends its probe sequence; and whether the set was found."""
    mask = keys.shape[0] - 1
    slot = np.int64(_hash(buf) & np.uint64(mask))
    words = buf.shape[0]
    while used[slot]:
        same = True
        for k in range(words):
            if keys[slot, k] != buf[k]:
                same = False
                break
        if same:
            return slot, True
        slot = (slot + 1) & mask
    return slot, False


@_jit
def _table_rehash(keys, values, used, new_keys, new_values, new_used):
    """Every entry of the old arrays into the new, larger ones (all free)."""
    for slot in range(keys.shape[0]):
        if used[slot]:
            at, _ = _table_slot(new_keys, new_used, keys[slot])
            new_used[at] = 1
            new_keys[at, :] = keys[slot]
            new_values[at] = values[slot]


@_jit
def _table_get(keys, values, used, buf):
    slot, found = _table_slot(keys, used, buf)
    return values[slot] if found else np.nan


@_jit
def _table_put(keys, values, used, state, buf, value):
    if 2 * (state[0] + 1) > keys.shape[0]:
        used[:] = 0
        state[1] += state[0]
        state[0] = 0
    slot, found = _table_slot(keys, used, buf)
    if not found:
        used[slot] = 1
        keys[slot, :] = buf
        state[0] += 1
    values[slot] = value


@_jit
def table_get_mask(keys, values, used, state, buf, mask):
    """The cost stored for the set ``mask``, NaN if none."""
    _pack_mask(mask, buf)
    return _table_get(keys, values, used, buf)


@_jit
def table_put_mask(keys, values, used, state, buf, mask, value):
    """Store the cost of the set ``mask``."""
    _pack_mask(mask, buf)
    _table_put(keys, values, used, state, buf, value)


@_jit
def _push_halves(stack_a, stack_b, n_stack, a, j, b):
    """Push the gaps ``(j, b)`` and ``(a, j)`` of a bisected gap, the lower one on top (so it is
    searched first), doubling the stacks when full; the stacks and their new height."""
    if n_stack + 2 > stack_a.shape[0]:
        grown_a = np.empty(2 * stack_a.shape[0], dtype=np.int64)
        grown_b = np.empty(2 * stack_a.shape[0], dtype=np.int64)
        grown_a[:n_stack] = stack_a[:n_stack]
        grown_b[:n_stack] = stack_b[:n_stack]
        stack_a, stack_b = grown_a, grown_b
    stack_a[n_stack] = j
    stack_b[n_stack] = b
    stack_a[n_stack + 1] = a
    stack_b[n_stack + 1] = j
    return stack_a, stack_b, n_stack + 2


@_jit
def _split_costs(rows, k, costs, lp_arrays, cost_arrays, zero_tol, table, mask_buf):
    """The leaf costs of the split of ``rows`` (a node's samples in one feature's order)
    after its first ``k``: ``costs[0]`` the right leaf's, ``costs[1]`` the left one's, each
    read from ``table`` or solved (right first) and stored there. Returns ``(ok, LPs
    solved, table hits, simplex iterations)``; ``ok`` False: an LP not solved here."""
    keys, values, used, state, buf = table
    size = rows.shape[0]
    n_lps = 0
    n_hits = 0
    iterations = 0
    for side_index in range(2):  # the right leaf first, then the left one
        lo_r, hi_r = (k, size) if side_index == 0 else (0, k)
        _pack_rows(rows, lo_r, hi_r, buf)
        cost = _table_get(keys, values, used, buf)
        if cost == cost:
            n_hits += 1
            costs[side_index] = cost
            continue
        ok, cost, it = _range_cost(rows, lo_r, hi_r, lp_arrays, cost_arrays, zero_tol, mask_buf)
        iterations += it
        if not ok:
            return False, n_lps, n_hits, iterations
        n_lps += 1
        costs[side_index] = cost
        _table_put(keys, values, used, state, buf, cost)
    return True, n_lps, n_hits, iterations


@_jit
def _range_cost(rows, lo, hi, lp_arrays, cost_arrays, zero_tol, mask_buf):
    """The leaf LP of the samples ``rows[lo:hi]`` by the compiled simplex: ``(ok, cost,
    iterations)``. ``ok`` False (an LP not finished here): ``mask_buf`` is left holding
    that set, for the caller to hand it to the leaf cache (``_search``); else it is left
    all False as it was."""
    (AT, c, lower, upper, basis, pos, x, y, max_iter, weight, rows_lp, side, coef_lb, coef_ub, coef,
     bound_Phi, ylb, yub, has_upper, has_lower, spare_basis, spare_pos, last_sets) = lp_arrays
    Phi, Y, censored, sample_weight, coef_penalty, output_weight, phi_scale, y_scale = cost_arrays
    for i in range(lo, hi):
        mask_buf[rows[i]] = True
    status, it, violated, cost = _simplex.leaf_solve_cost(
        AT, c, lower, upper, basis, pos, x, y, max_iter, mask_buf, weight, rows_lp, side,
        coef_lb, coef_ub, coef, bound_Phi, ylb, yub, has_upper, has_lower, spare_basis, spare_pos,
        last_sets, Phi, Y, censored, sample_weight, coef_penalty, output_weight, phi_scale, y_scale,
        zero_tol)
    if cost != cost:  # NaN: not solved here
        return False, cost, it
    for i in range(lo, hi):
        mask_buf[rows[i]] = False
    return True, cost, it


@_jit
def depth_one_sweep(lp_arrays, cost_arrays, zero_tol, table, mask_buf, feat_rows, feat_off, n_left_all,
                    thr_off, lam, bound, prune, X, features, hint_f, hint_t, hint_rel, hint_abs, seed_left,
                    seed_right,
                    has_seed, rec_left, rec_right, rel_tol, abs_tol, max_lps):
    """Search the splits of one depth-1 subproblem against ``bound`` (``Search.sweep``, depth 1).

    Parameters
    ----------
    lp_arrays : tuple
        ``_leaf._CompiledOutputLP.kernel_arrays``: the arguments of
        :func:`~sktree_symbolic._simplex.leaf_step` but ``mask``, ``(AT, c, lower, upper,
        basis, pos, x, y, max_iter, weight, rows, side, coef_lb, coef_ub, coef, bound_Phi,
        ylb, yub, has_upper, has_lower, spare_basis, spare_pos, last_sets)``.
    cost_arrays : tuple
        ``(Phi, Y, censored, sample_weight, coef_penalty, output_weight, phi_scale,
        y_scale)``, the cost's data.
    table : tuple
        :attr:`LeafTable.arrays`: leaf costs are read there first and every LP's cost
        is stored there.
    mask_buf : ndarray of bool, shape (n_samples,)
        Scratch (all False on entry and on return, except after :data:`NEEDS_PYTHON`:
        then it holds the set whose leaf LP was not finished here).
    feat_rows, feat_off : ndarray of int64
        The node's samples in each feature's order, feature ``f`` at
        ``feat_rows[feat_off[f]:feat_off[f + 1]]``.
    n_left_all, thr_off : ndarray of int64
        Each feature's candidates as left sizes (``Search.candidates``), feature
        ``f`` at ``n_left_all[thr_off[f]:thr_off[f + 1]]``.
    lam, bound : float
        ``lambda_c`` and what a split must improve on (``Frame.bound``: the node's
        leaf or its caller's bound).
    prune : float
        What a gap's or a threshold's lower bound must improve on not to be discarded
        (``Frame.prune``: at most ``bound``).
    X, features : ndarray
        The training inputs and the features the node's layout is of (``feat_rows``'s
        feature ``f`` is ``features[f]``).
    hint_f, hint_t : ndarray
        Hinted splits (``Search.solve``'s ``hint``), as a feature's position and a
        threshold: the node's candidate that splits it alike (if any: not when the
        threshold does not split the node, or is not among thinned candidates) is
        evaluated first; its cost, plus ``hint_rel * |cost| + hint_abs``
        (``_search.hint_margin``), lowers ``prune`` when it improves on it.
    seed_left, seed_right : ndarray of float, shape (n_candidates,)
        Lower bounds of each candidate's left and right leaf costs known before the
        sweep (:func:`subset_seeds`; read only when ``has_seed``), laid out as
        ``n_left_all``: every threshold and every gap is bounded with them too.
    rec_left, rec_right : ndarray of float, shape (n_candidates,)
        Filled with what the sweep knows of each candidate's leaves: its cost where
        it solved them, a lower bound where it pruned the candidate, NaN where it
        discarded its gap (the record :func:`subset_seeds` reads for a superset).
    max_lps : int
        Leaf LPs after which the sweep stops with :data:`STOPPED` (``-1``: no limit).

    Returns
    -------
    status : int
        :data:`SWEPT`, :data:`NEEDS_PYTHON` or :data:`STOPPED`.
    best : float
        The cheapest split found that improves on ``bound`` (``inf``: none).
    best_feature, best_j : int
        Its feature's position in the order given and its candidate's index (-1: none).
    split_lb : float
        ``Frame.split_lb``: the smallest bound of the splits not taken.
    n_lps, iterations, n_hits : int
        Leaf LPs solved, their simplex iterations, and leaf costs found in ``table``.
    n_hinted : int
        Hinted splits that lowered ``prune``.
    """
    n_hits = 0
    n_features = feat_off.shape[0] - 1
    best = np.inf
    best_feature = -1
    best_j = -1
    split_lb = np.inf
    n_lps = 0
    iterations = 0
    costs = np.empty(2)
    n_hinted = 0
    # The hinted splits (Search.solve's ``hint``): their cost bounds the optimum, so the
    # sweeps prune against it plus the margin (Frame.prune); they are not taken here.
    for h in range(hint_f.shape[0]):
        f = hint_f[h]
        rows = feat_rows[feat_off[f]:feat_off[f + 1]]
        column = features[f]
        lo_k, hi_k = 0, rows.shape[0]  # k: the node's samples below the threshold
        while lo_k < hi_k:
            mid = (lo_k + hi_k) // 2
            if X[rows[mid], column] < hint_t[h]:
                lo_k = mid + 1
            else:
                hi_k = mid
        n_left = n_left_all[thr_off[f]:thr_off[f + 1]]
        j = np.searchsorted(n_left, lo_k)
        if j >= n_left.shape[0] or n_left[j] != lo_k:
            continue
        if max_lps >= 0 and n_lps + 2 > max_lps:
            return STOPPED, best, best_feature, best_j, split_lb, n_lps, iterations, n_hits, n_hinted
        ok, lps, hits, it = _split_costs(rows, lo_k, costs, lp_arrays, cost_arrays, zero_tol, table,
                                         mask_buf)
        n_lps += lps
        n_hits += hits
        iterations += it
        if not ok:
            return NEEDS_PYTHON, best, best_feature, best_j, split_lb, n_lps, iterations, n_hits, n_hinted
        total = lam + costs[0] + costs[1]
        if total < _cutoff(min(bound, prune), rel_tol, abs_tol):
            prune = total + hint_rel * abs(total) + hint_abs
            n_hinted += 1
    stack_a = np.empty(64, dtype=np.int64)
    stack_b = np.empty(64, dtype=np.int64)
    for f in range(n_features):
        rows = feat_rows[feat_off[f]:feat_off[f + 1]]
        n_left = n_left_all[thr_off[f]:thr_off[f + 1]]
        m = n_left.shape[0]
        if m == 0:
            continue
        left = np.full(m, np.nan)
        right = np.full(m, np.nan)
        seed_l = seed_left[thr_off[f]:thr_off[f + 1]]
        seed_r = seed_right[thr_off[f]:thr_off[f + 1]]
        # the ends (0, m - 1), then the gaps by bisection, lower gap first
        n_stack = 0
        n_ends = 2 if m > 1 else 1
        step = 0
        while True:
            if step < n_ends:
                j = 0 if step == 0 else m - 1
                left_lb = 0.0
                right_lb = 0.0
                step += 1
            else:
                if step == n_ends:
                    stack_a[0] = 0
                    stack_b[0] = m - 1
                    n_stack = 1
                    step += 1
                found_gap = False
                while n_stack > 0:
                    n_stack -= 1
                    a = stack_a[n_stack]
                    b = stack_b[n_stack]
                    if b - a < 2:
                        continue
                    lb = lam + left[a] + right[b]
                    if not lb < _cutoff(min(bound, prune), rel_tol, abs_tol):
                        split_lb = min(split_lb, lb)
                        continue
                    if has_seed:
                        # every threshold of the gap, each with its own seeds
                        lb = np.inf
                        for jj in range(a + 1, b):
                            lb = min(lb, lam + max(left[a], seed_l[jj]) + max(right[b], seed_r[jj]))
                        if not lb < _cutoff(min(bound, prune), rel_tol, abs_tol):
                            split_lb = min(split_lb, lb)
                            continue
                    j = (a + b) // 2
                    left_lb = left[a]
                    right_lb = right[b]
                    stack_a, stack_b, n_stack = _push_halves(stack_a, stack_b, n_stack, a, j, b)
                    found_gap = True
                    break
                if not found_gap:
                    break
            # split_at(j) at depth 1
            if has_seed:
                left_lb = max(left_lb, seed_l[j])
                right_lb = max(right_lb, seed_r[j])
            left[j] = left_lb
            right[j] = right_lb
            if not lam + left_lb + right_lb < _cutoff(min(bound, prune), rel_tol, abs_tol):
                continue
            if max_lps >= 0 and n_lps + 2 > max_lps:
                return STOPPED, best, best_feature, best_j, split_lb, n_lps, iterations, n_hits, n_hinted
            ok, lps, hits, it = _split_costs(rows, n_left[j], costs, lp_arrays, cost_arrays, zero_tol,
                                             table, mask_buf)
            n_lps += lps
            n_hits += hits
            iterations += it
            if not ok:
                return NEEDS_PYTHON, best, best_feature, best_j, split_lb, n_lps, iterations, n_hits, n_hinted
            right[j] = costs[0]
            left[j] = costs[1]
            total = lam + costs[1] + costs[0]
            if total < _cutoff(bound, rel_tol, abs_tol):
                best = total
                best_feature = f
                best_j = j
                bound = total  # Frame.take: bound = min(ub, cost), and cost < bound
        rec_left[thr_off[f]:thr_off[f + 1]] = left
        rec_right[thr_off[f]:thr_off[f + 1]] = right
        # the evaluated thresholds that did not improve: their bounds
        cut = _cutoff(bound, rel_tol, abs_tol)
        for j in range(m):
            if left[j] == left[j]:
                total = lam + left[j] + right[j]
                if total >= cut and total < split_lb:
                    split_lb = total
    return SWEPT, best, best_feature, best_j, split_lb, n_lps, iterations, n_hits, n_hinted


@_jit
def node_layout(mask, order, X, features):
    """A node's samples in each feature's order and its candidates, as
    :func:`depth_one_sweep` takes them (``_search.candidate_splits``, every candidate).

    ``order[f]`` is the training samples sorted by feature ``f`` (stable);
    ``features`` the features to lay out. Returns ``(feat_rows, feat_off, n_left_all,
    thr_off)``.
    """
    n_features = features.shape[0]
    size = 0
    for i in range(mask.shape[0]):
        if mask[i]:
            size += 1
    feat_rows = np.empty(n_features * size, dtype=np.int64)
    feat_off = np.zeros(n_features + 1, dtype=np.int64)
    n_left_all = np.empty(n_features * max(size - 1, 0), dtype=np.int64)
    thr_off = np.zeros(n_features + 1, dtype=np.int64)
    p = 0
    q = 0
    for a in range(n_features):
        f = features[a]
        start = p
        for i in range(order.shape[1]):
            r = order[f, i]
            if mask[r]:
                feat_rows[p] = r
                p += 1
        feat_off[a + 1] = p
        for i in range(start + 1, p):
            if X[feat_rows[i], f] > X[feat_rows[i - 1], f]:
                n_left_all[q] = i - start
                q += 1
        thr_off[a + 1] = q
    return feat_rows, feat_off, n_left_all[:q], thr_off


@_jit
def subset_seeds(feat_rows, feat_off, n_left_all, thr_off, sub_rows, sub_off, sub_n_left, sub_thr_off,
                 sub_left, sub_right, member, seed_left, seed_right):
    """Lower bounds of a depth-1 subproblem's leaf costs from a subset's sweep record.

    Leaf costs are monotone in the sample set. For a set ``S`` and a subset ``A`` (both
    laid out as :func:`depth_one_sweep` takes them: each feature's samples in order, each
    candidate's left size) and ``A``'s record (``rec_left``/``rec_right`` of its sweep),
    the left leaf of ``S`` at a candidate holds the first ``k`` samples of ``A`` in that
    feature's order, so it costs at least every ``A`` left leaf of at most ``k`` samples,
    and its right leaf at least every ``A`` right leaf of at least ``k``. Fills
    ``seed_left``/``seed_right`` (0 where nothing is known); ``member`` is scratch (one
    bool per training sample, all False on entry and on return).
    """
    n_features = feat_off.shape[0] - 1
    for f in range(n_features):
        rows = feat_rows[feat_off[f]:feat_off[f + 1]]
        n_left = n_left_all[thr_off[f]:thr_off[f + 1]]
        m = n_left.shape[0]
        seed_l = seed_left[thr_off[f]:thr_off[f + 1]]
        seed_r = seed_right[thr_off[f]:thr_off[f + 1]]
        seed_l[:] = 0.0
        seed_r[:] = 0.0
        sub = sub_rows[sub_off[f]:sub_off[f + 1]]
        sub_nl = sub_n_left[sub_thr_off[f]:sub_thr_off[f + 1]]
        ms = sub_nl.shape[0]
        if m == 0 or ms == 0:
            continue
        sub_l = sub_left[sub_thr_off[f]:sub_thr_off[f + 1]]
        sub_r = sub_right[sub_thr_off[f]:sub_thr_off[f + 1]]
        suffix = np.zeros(ms + 1)  # suffix[i]: the largest known right bound from i on
        for i in range(ms - 1, -1, -1):
            v = sub_r[i]
            suffix[i] = max(suffix[i + 1], v if v == v else 0.0)
        for i in range(sub.shape[0]):
            member[sub[i]] = True
        count = 0  # samples of the subset among the first ``pos`` of ``rows``
        pos = 0
        i = 0  # the subset's candidates with at most ``count`` samples on the left: ``:i``
        prefix = 0.0
        for j in range(m):
            while pos < n_left[j]:
                if member[rows[pos]]:
                    count += 1
                pos += 1
            while i < ms and sub_nl[i] <= count:
                v = sub_l[i]
                if v == v and v > prefix:
                    prefix = v
                i += 1
            seed_l[j] = prefix
            seed_r[j] = suffix[i - 1] if i > 0 and sub_nl[i - 1] == count else suffix[i]
        for i in range(sub.shape[0]):
            member[sub[i]] = False


# ------------------------------------------------------------------ the depth-2 sweep
# A depth-2 subproblem of ``Search.solve`` in one compiled call: iterative deepening (its
# depth-1 tree, then that tree's root split with depth-1 children), then every feature's
# thresholds in bisection order, each gap discarded by ``lambda_c + T(L_a, 1) + T(R_b, 1)``
# (a depth-1 subtree's optimum is monotone in its sample set too), each child a depth-1
# subproblem of ``Search.solve`` (:func:`_solve_one`: the subproblem table, its leaf, then
# :func:`depth_one_sweep`), with the hints of ``Search._hint``. A transcription of
# ``Search.solve``/``sweep``/``split_at`` at depth 2 (same order, same comparisons, same
# bounds passed down), so it returns the tree the Python recursion returns.

GROW = 3
"""Status of :func:`depth_two_sweep`: a table (leaf costs, subproblems) must grow before the
next child (``counts[C_NEED]`` entries); the caller grows it and resumes."""

C_LPS, C_ITERATIONS, C_HITS, C_HINTED, C_SUBPROBLEMS, C_THINNED, C_NEED, C_RECORD, C_DECIDED = range(9)
"""Indices of the ``counts`` array of :func:`depth_two_sweep` (added to, never reset;
``C_DECIDED``: 1 when the seeds alone decided the node)."""

N_COUNTS = C_DECIDED + 1
"""Length of the ``counts`` array of :func:`depth_two_sweep`."""

ENTRY_WIDTH = 4
"""A :class:`SubproblemTable` entry: ``(lb, cost or NaN, feature position or -1, threshold)``."""


class SubproblemTable(LeafTable):
    """Depth-1 subproblems by sample set (``Search``'s memo of ``T(S, 1)``), for compiled
    code and Python alike: the same open addressing, exact keys, growth and clearing as
    :class:`LeafTable`; an entry is ``Entry(lb, cost, tree)`` of ``_search`` with the tree
    ``(feature, threshold, None, None)`` as the feature's position in ``Search.splittable``
    (-1: a leaf) and the threshold."""

    def _allocate(self, slots):
        self.keys = np.zeros((slots, self.words), dtype=np.uint64)
        self.values = np.zeros((slots, ENTRY_WIDTH))
        self.used = np.zeros(slots, dtype=np.uint8)

    def reserve(self, n_new):
        needed = 2 * (int(self.state[0]) + int(n_new))
        if needed <= self.slots or self.slots >= self.capacity:
            return
        slots = self.slots
        while slots < needed and slots < self.capacity:
            slots *= 2
        keys, values, used = self.keys, self.values, self.used
        self._allocate(slots)
        _entry_rehash(keys, values, used, self.keys, self.values, self.used)

    def get(self, mask):
        """The entry of the set ``mask`` as a length-4 array, or ``None``."""
        out = np.empty(ENTRY_WIDTH)
        return out if entry_get_mask(*self.arrays, mask, out) else None

    def put(self, mask, value):
        """Store the entry ``value`` (four numbers) of the set ``mask``."""
        self.reserve(1)
        entry_put_mask(*self.arrays, mask, np.asarray(value, dtype=np.float64))

    def entries(self):
        """Every stored ``(mask, entry)`` (a test's view; ``n_samples`` bits per mask)."""
        n = self.n_samples
        for slot in np.flatnonzero(self.used):
            bits = np.unpackbits(self.keys[slot].view(np.uint8), bitorder="little")[:n]
            yield bits.astype(bool), self.values[slot].copy()


@_jit
def _entry_rehash(keys, values, used, new_keys, new_values, new_used):
    for slot in range(keys.shape[0]):
        if used[slot]:
            at, _ = _table_slot(new_keys, new_used, keys[slot])
            new_used[at] = 1
            new_keys[at, :] = keys[slot]
            new_values[at, :] = values[slot, :]


@_jit
def _entry_put(keys, values, used, state, buf, value):
    if 2 * (state[0] + 1) > keys.shape[0]:
        used[:] = 0
        state[1] += state[0]
        state[0] = 0
    slot, found = _table_slot(keys, used, buf)
    if not found:
        used[slot] = 1
        keys[slot, :] = buf
        state[0] += 1
    values[slot, :] = value


@_jit
def entry_get_mask(keys, values, used, state, buf, mask, out):
    """Copy the entry stored for the set ``mask`` into ``out``; whether there is one."""
    _pack_mask(mask, buf)
    slot, found = _table_slot(keys, used, buf)
    if found:
        out[:] = values[slot, :]
    return found


@_jit
def entry_put_mask(keys, values, used, state, buf, mask, value):
    """Store the entry ``value`` of the set ``mask``."""
    _pack_mask(mask, buf)
    _entry_put(keys, values, used, state, buf, value)


@_jit
def entry_side_bounds(keys, values, used, buf, rows, n_left, left, right):
    """The stored lower bounds of ``T(L_j, 1)`` and ``T(R_j, 1)`` at each candidate ``j``
    (``rows`` a node's samples in one feature's order, ``n_left`` the candidates' left
    sizes; 0 where nothing is stored): ``Search._side_bounds`` at depth 1."""
    size = rows.shape[0]
    for j in range(n_left.shape[0]):
        for lo, hi, out in ((0, n_left[j], left), (n_left[j], size, right)):
            _pack_rows(rows, lo, hi, buf)
            slot, found = _table_slot(keys, used, buf)
            out[j] = values[slot, 0] if found else 0.0


@_jit
def _threshold(lo, hi):
    """``_tree.split_threshold`` of two training values ``lo < hi``."""
    mid = 0.5 * (lo + hi)
    return mid if mid > lo else hi


@_jit
def thin_count(n_left, start, count, max_thresholds):
    """Keep, in place from ``n_left[start]`` on, the ``count`` candidates there thinned as
    ``_search.thin_thresholds(count, max_thresholds)`` keeps them (``round(linspace(0,
    count - 1, max_thresholds))``, the same float operations as numpy's); returns how many
    are kept. ``max_thresholds < 0``: all of them."""
    if max_thresholds < 0 or count <= max_thresholds:
        return count
    if max_thresholds == 0:
        return 0
    if max_thresholds == 1:
        return 1
    stop = float(count - 1)
    step = stop / float(max_thresholds - 1)
    kept = 0
    last = -1
    for i in range(max_thresholds):
        v = stop if i == max_thresholds - 1 else float(i) * step
        r = int(np.rint(v))
        if r != last:
            n_left[start + kept] = n_left[start + r]
            kept += 1
            last = r
    return kept


@_jit
def _thin_layout(n_left_all, thr_off, max_thresholds, counts):
    """A layout's candidates thinned per feature (:func:`thin_count`); marks ``counts``."""
    if max_thresholds < 0:
        return n_left_all, thr_off
    new_off = np.zeros_like(thr_off)
    q = 0
    for f in range(thr_off.shape[0] - 1):
        count = thr_off[f + 1] - thr_off[f]
        for i in range(count):
            n_left_all[q + i] = n_left_all[thr_off[f] + i]
        kept = thin_count(n_left_all, q, count, max_thresholds)
        if kept < count:
            counts[C_THINNED] = 1
        q += kept
        new_off[f + 1] = q
    return n_left_all[:q], new_off


@_jit
def _child_layout(feat_rows, feat_off, member, size, X, features, max_thresholds, counts):
    """The layout (:func:`node_layout`, thinned) of the ``size`` samples marked in ``member``,
    a subset of the node laid out as ``feat_rows``/``feat_off``."""
    n_features = feat_off.shape[0] - 1
    rows = np.empty(n_features * size, dtype=np.int64)
    off = np.zeros(n_features + 1, dtype=np.int64)
    n_left = np.empty(n_features * max(size - 1, 0), dtype=np.int64)
    thr_off = np.zeros(n_features + 1, dtype=np.int64)
    p = 0
    q = 0
    for a in range(n_features):
        column = features[a]
        start = p
        for i in range(feat_off[a], feat_off[a + 1]):
            r = feat_rows[i]
            if member[r]:
                rows[p] = r
                p += 1
        off[a + 1] = p
        first = q
        for i in range(start + 1, p):
            if X[rows[i], column] > X[rows[i - 1], column]:
                n_left[q] = i - start
                q += 1
        kept = thin_count(n_left, first, q - first, max_thresholds)
        if kept < q - first:
            counts[C_THINNED] = 1
        q = first + kept
        thr_off[a + 1] = q
    return rows, off, n_left[:q], thr_off


@_jit
def _solve_one(lp_arrays, cost_arrays, zero_tol, table, memo, mask_buf, member, feat_rows, feat_off, rows,
               lo, hi, X, features, max_thresholds, lam, ub, solve_depth_one, hint_f, hint_t, hint_rel,
               hint_abs, sub_lo, sub_hi, sub_left, sub_right, rel_tol, abs_tol, max_lps, room, counts, out):
    """``Search.solve`` of the depth-1 subproblem ``rows[lo:hi]`` (not the root) against ``ub``:
    the subproblem table, the leaf (``leaf <= lambda_c``: a leaf), then
    :func:`depth_one_sweep` with the hints ``hint_f``/``hint_t``. Writes the entry to
    ``out`` (:data:`ENTRY_WIDTH` numbers) and stores it.

    ``sub_lo < sub_hi``: ``rows[sub_lo:sub_hi]``, a subset of the child whose sweep record
    is ``sub_left``/``sub_right``, seeds its leaves (:func:`subset_seeds`); ``sub_lo < 0``:
    ``sub_left``/``sub_right`` are the seeds themselves, on the child's layout. Returns
    ``(status, swept, rec_left, rec_right)``: a status of :func:`depth_one_sweep` or
    :data:`GROW`, and whether the child's sweep ran, with its record.
    """
    no_record = np.empty(0)
    keys, values, used, state, buf = table
    memo_keys, memo_values, memo_used, memo_state, _ = memo
    size = hi - lo
    # Room for what this child may store (its leaf, both leaves of every candidate and
    # hint; its entry): the tables grow only in Python (LeafTable.reserve).
    need = 2 * ((feat_off.shape[0] - 1) * size + hint_f.shape[0]) + 1
    if ((2 * (state[0] + need) > keys.shape[0] and keys.shape[0] < room[0])
            or (2 * (memo_state[0] + 1) > memo_keys.shape[0] and memo_keys.shape[0] < room[1])):
        counts[C_NEED] = need
        return GROW, False, no_record, no_record
    _pack_rows(rows, lo, hi, buf)
    slot, found = _table_slot(memo_keys, memo_used, buf)
    old_lb = 0.0
    if found:
        if memo_values[slot, 1] == memo_values[slot, 1] or not memo_values[slot, 0] < _cutoff(
                ub, rel_tol, abs_tol):
            out[:] = memo_values[slot, :]
            return SWEPT, False, no_record, no_record
        old_lb = memo_values[slot, 0]
    counts[C_SUBPROBLEMS] += 1
    if solve_depth_one:
        ub = np.inf  # searched once, to its optimum (Search's ``solve_depth_one``)
    leaf = _table_get(keys, values, used, buf)
    if leaf == leaf:
        counts[C_HITS] += 1
    else:
        if max_lps >= 0 and counts[C_LPS] + 1 > max_lps:
            return STOPPED, False, no_record, no_record
        ok, leaf, it = _range_cost(rows, lo, hi, lp_arrays, cost_arrays, zero_tol, mask_buf)
        counts[C_ITERATIONS] += it
        if not ok:
            return NEEDS_PYTHON, False, no_record, no_record
        counts[C_LPS] += 1
        _table_put(keys, values, used, state, buf, leaf)
    rec_left = no_record
    rec_right = no_record
    swept = False
    if leaf <= lam or size < 2:  # a split costs at least lambda_c: this leaf is optimal
        out[0] = leaf
        out[1] = leaf
        out[2] = -1.0
        out[3] = 0.0
    else:
        for i in range(lo, hi):
            member[rows[i]] = True
        c_rows, c_off, c_left, c_thr = _child_layout(feat_rows, feat_off, member, size, X, features,
                                                     max_thresholds, counts)
        for i in range(lo, hi):
            member[rows[i]] = False
        n_c = c_left.shape[0]
        rec_left = np.empty(n_c)
        rec_right = np.empty(n_c)
        seed_left = np.zeros(n_c)
        seed_right = np.zeros(n_c)
        has_seed = sub_lo < sub_hi
        if sub_lo < 0:  # seeds already mapped onto this child's layout
            seed_left[:] = sub_left
            seed_right[:] = sub_right
        elif has_seed:  # the subset's layout, as its sweep had it, then its record mapped here
            for i in range(sub_lo, sub_hi):
                member[rows[i]] = True
            s_rows, s_off, s_left, s_thr = _child_layout(feat_rows, feat_off, member, sub_hi - sub_lo, X,
                                                         features, max_thresholds, counts)
            for i in range(sub_lo, sub_hi):
                member[rows[i]] = False
            subset_seeds(c_rows, c_off, c_left, c_thr, s_rows, s_off, s_left, s_thr, sub_left, sub_right,
                         member, seed_left, seed_right)
        bound = min(ub, leaf)
        (status, best, feature_at, j, split_lb, n_lps, iterations, n_hits,
         n_hinted) = depth_one_sweep(
            lp_arrays, cost_arrays, zero_tol, table, mask_buf, c_rows, c_off, c_left, c_thr, lam, bound,
            bound, X, features, hint_f, hint_t, hint_rel, hint_abs, seed_left, seed_right, has_seed,
            rec_left, rec_right, rel_tol, abs_tol, -1 if max_lps < 0 else max_lps - counts[C_LPS])
        counts[C_LPS] += n_lps
        counts[C_ITERATIONS] += iterations
        counts[C_HITS] += n_hits
        counts[C_HINTED] += n_hinted
        counts[C_SUBPROBLEMS] += n_lps
        if status != SWEPT:
            return status, False, no_record, no_record
        swept = True
        # the record's size as Search._keep_record counts it (the layout and both arrays)
        counts[C_RECORD] = c_rows.shape[0] + c_off.shape[0] + c_left.shape[0] + c_thr.shape[0] + 2 * n_c
        cost = leaf
        out[2] = -1.0
        out[3] = 0.0
        if feature_at >= 0:
            cost = best
            r = c_rows[c_off[feature_at]:c_off[feature_at + 1]]
            k = c_left[c_thr[feature_at] + j]
            column = features[feature_at]
            out[2] = feature_at
            out[3] = _threshold(X[r[k - 1], column], X[r[k], column])
        if cost < _cutoff(ub, rel_tol, abs_tol):
            out[0] = cost
            out[1] = cost
        else:
            out[0] = max(min(leaf, split_lb), old_lb)
            out[1] = np.nan
            out[2] = -1.0
            out[3] = 0.0
        _pack_rows(rows, lo, hi, buf)  # the sweep packed its own sets there
    _entry_put(memo_keys, memo_values, memo_used, memo_state, buf, out)
    return SWEPT, swept, rec_left, rec_right


@_jit
def _keep(pool, used_pool, rec_at, rec_len, j, side, rec_left, rec_right):
    """Append a child's record to ``pool`` (grown by doubling); returns the pool and its use."""
    length = rec_left.shape[0]
    if used_pool + 2 * length > pool.shape[0]:
        grown = np.empty(max(2 * pool.shape[0], used_pool + 2 * length))
        grown[:used_pool] = pool[:used_pool]
        pool = grown
    pool[used_pool:used_pool + length] = rec_left
    pool[used_pool + length:used_pool + 2 * length] = rec_right
    rec_at[j, side] = used_pool
    rec_len[j, side] = length
    return pool, used_pool + 2 * length


@_jit
def _side_hints(hints, side, use_hints, hint_f, hint_t):
    """``Search._hint(1, side)``: the last depth-1 child's split on ``side``, on the other
    side, the parent's depth-1 split (``hints``: three ``(position, threshold)`` pairs,
    position -1 for none). Fills ``hint_f``/``hint_t``; returns how many."""
    n = 0
    if not use_hints:
        return 0
    for h in (side, 1 - side, 2):
        if hints[2 * h] >= 0:
            hint_f[n] = np.int64(hints[2 * h])
            hint_t[n] = hints[2 * h + 1]
            n += 1
    return n


@_jit
def _stop(status, f, split_lb, took, pool, rec_at, rec_len, left, right, left_lb, right_lb, stack_a, stack_b,
          kept_state, used_pool, recorded, n_stack, step, j, a, b):
    """:func:`depth_two_sweep`'s return from a call stopped in feature ``f``'s sweep at
    candidate ``j``: where it was, for the call that resumes it (``kept_state``)."""
    m = left.shape[0]
    sides = np.empty(2 * m + 2)
    sides[:m] = left
    sides[m:2 * m] = right
    sides[2 * m] = left_lb
    sides[2 * m + 1] = right_lb
    kept_state[0], kept_state[1], kept_state[2], kept_state[3] = f, used_pool, recorded, n_stack
    kept_state[4], kept_state[5], kept_state[6], kept_state[7] = step, j, a, b
    return status, f, split_lb, took, pool, rec_at, rec_len, sides, stack_a, stack_b


@_jit
def depth_two_sweep(lp_arrays, cost_arrays, zero_tol, table, memo, mask_buf, member, feat_rows, feat_off,
                    n_left_all, thr_off, X, features, max_thresholds, lam, ub, solve_depth_one, use_hints,
                    use_seeds, seed_min, record_floats, start, incumbent, tree, hints, hint_rel, hint_abs,
                    rel_tol, abs_tol, max_lps, room, counts, seed2_left, seed2_right, has_seed2, rec2_left,
                    rec2_right, deep_seed_left, deep_seed_right, has_deep_seed, deep_left, deep_right,
                    kept_pool, kept_at, kept_len, kept_sides, kept_stack_a, kept_stack_b, kept_state):
    """Search a depth-2 subproblem (``Search.solve`` at depth 2 after its leaf) in one call.

    Parameters
    ----------
    lp_arrays, cost_arrays, zero_tol, table, mask_buf :
        As :func:`depth_one_sweep` (``mask_buf`` holds the unfinished set after
        :data:`NEEDS_PYTHON`).
    memo : tuple
        :attr:`SubproblemTable.arrays`: the depth-1 subproblems, read and filled.
    member : ndarray of bool, shape (n_samples,)
        Scratch (all False on entry and on return).
    feat_rows, feat_off, n_left_all, thr_off :
        The node's layout (:func:`depth_two_layout`: its samples in each feature's order,
        its candidates, thinned).
    X, features :
        As :func:`node_layout` takes them.
    max_thresholds : int
        ``Search.max_thresholds`` (``-1``: every candidate), for the children's layouts.
    lam, ub : float
        ``lambda_c`` and the node's ``ub`` (``Frame.ub``).
    solve_depth_one, use_hints, use_seeds : bool
        ``Search``'s options.
    seed_min, record_floats : int
        ``_search.SEED_MIN_CANDIDATES`` and ``_search.RECORD_FLOATS``: a feature's sweep
        of at least ``seed_min`` candidates keeps its depth-1 children's records (up to
        ``record_floats`` numbers, counted as ``Search._keep_record`` counts them), and
        each child solved in a gap ``(a, b)`` is seeded (:func:`subset_seeds`) by the
        record of the nearest child inside it (``L_i``, ``i <= a``; ``R_i``, ``i >= b``).
    start : int
        ``-1``: from the iterative deepening on; ``f >= 0``: the deepening is done and the
        features before position ``f`` are swept (a resumed call).
    incumbent : ndarray of float, shape (2,)
        ``(Frame.best, Frame.bound)``; updated.
    tree : ndarray of float, shape (7,)
        The incumbent's tree ``(kind, feature, threshold, left feature, left threshold,
        right feature, right threshold)``: kind 0 a leaf, 1 a depth-1 tree, 2 a split
        with depth-1 children (feature -1: a leaf child); positions in ``features``;
        updated.
    hints : ndarray of float, shape (6,)
        ``Search.hints`` (left, right) and ``Search.parent_hint`` as position/threshold
        pairs (-1: none); updated as the Python recursion updates them.
    max_lps : int
        Leaf LPs after which the call stops with :data:`STOPPED` (``-1``: no limit).
    room : ndarray of int64, shape (2,)
        The capacities of ``table`` and ``memo`` (below them a full table asks to grow,
        :data:`GROW`, instead of being cleared).
    counts : ndarray of int64
        Added to at :data:`C_LPS` ... :data:`C_NEED`.
    seed2_left, seed2_right : ndarray of float, shape (n_candidates,)
        Lower bounds of ``T(L_j, 1)`` and ``T(R_j, 1)`` at each candidate known before the
        call (read only when ``has_seed2``; laid out as ``n_left_all``): the record of a
        depth-2 sweep of a subset of the node, mapped by :func:`subset_seeds` (a depth-1
        subtree's optimum is monotone in its sample set). Every threshold and every gap is
        bounded with them too; when no candidate's seeded bound improves on the incumbent,
        the node is decided without its deepening.
    rec2_left, rec2_right : ndarray of float, shape (n_candidates,)
        Filled, feature by feature, with what the sweep knows of each candidate's
        ``T(L_j, 1)`` and ``T(R_j, 1)``: a lower bound or the optimum, the seed (0 when
        none) where the candidate's gap was discarded: the record a superset's call is
        seeded with.
    deep_seed_left, deep_seed_right : ndarray of float, shape (n_candidates,)
        Lower bounds of each candidate's leaf costs (read only when ``has_deep_seed``):
        seeds of the iterative deepening's depth-1 sweep of the node (:func:`subset_seeds`
        of a subset's ``deep_left``/``deep_right``).
    deep_left, deep_right : ndarray of float, shape (n_candidates,)
        The record of that sweep (its ``rec_left``/``rec_right``) where it ran in this call;
        left as they are otherwise.
    kept_pool, kept_at, kept_len, kept_sides, kept_stack_a, kept_stack_b, kept_state :
        Where a stopped call was in a feature's sweep, as it returned it (``pool``, ``rec_at``,
        ``rec_len``: its depth-1 children's records; ``sides``: the bounds or optima of each
        candidate's children, then the split's two lower bounds; ``stack_a``, ``stack_b``: its
        gaps; ``kept_state``: the feature's position (-1: none), the pool's use, the floats
        recorded, the gaps on the stack, the sweep's step, the candidate, the gap; updated): a
        call resumed at that feature goes on from the candidate it stopped at. Sweeping the
        feature again from its ends instead would find the children solved before the stop in
        ``memo`` (recording nothing, so that later children are seeded less) or prune them
        against the later incumbent (keeping their bounds, not their optima, for the gaps).

    Returns
    -------
    status : int
        :data:`SWEPT`, :data:`NEEDS_PYTHON`, :data:`STOPPED` or :data:`GROW`.
    resume : int
        Where to resume (``start`` of the next call) unless swept.
    split_lb : float
        ``Frame.split_lb``'s part from this call.
    took : bool
        Whether ``incumbent``/``tree`` changed (``Frame.take``).
    pool, rec_at, rec_len, sides, stack_a, stack_b : ndarray
        To pass back as ``kept_pool`` ... ``kept_stack_b`` when ``kept_state`` names a
        feature (a call stopped in its sweep); empty otherwise.

    Resuming after a stop, with the incumbent found so far, returns the tree of one
    uninterrupted call: a split before the stop's position that was not taken then does
    not improve on a later incumbent either; resumed where it stopped (``kept_state``), with
    the same leaf LPs as well.
    """
    n_features = feat_off.shape[0] - 1
    size = feat_off[1] - feat_off[0]
    best = incumbent[0]
    bound = incumbent[1]
    split_lb = np.inf
    took = False
    no_pool = np.empty(0)
    no_at = np.empty((0, 2), dtype=np.int64)
    no_stack = np.empty(0, dtype=np.int64)
    if kept_state[0] != start:  # another feature's sweep: not this call's
        kept_state[0] = -1
    if has_seed2 and start < 0:
        # The seeds alone may decide the node: no split can improve on the incumbent (the
        # deepening's trees are splits of the node too).
        seeded = np.inf
        for q in range(n_left_all.shape[0]):
            seeded = min(seeded, lam + seed2_left[q] + seed2_right[q])
        if not seeded < _cutoff(bound, rel_tol, abs_tol):
            counts[C_DECIDED] = 1
            rec2_left[:] = seed2_left
            rec2_right[:] = seed2_right
            return SWEPT, n_features, seeded, took, no_pool, no_at, no_at, no_pool, no_stack, no_stack
    out_r = np.empty(ENTRY_WIDTH)
    out_l = np.empty(ENTRY_WIDTH)
    hint_f = np.empty(3, dtype=np.int64)
    hint_t = np.empty(3)
    no_record = np.empty(0)
    if start < 0:
        # Iterative deepening: the depth-1 tree of the node (hinted as a depth-1 child is:
        # the last children's splits, the last node's), then its root split with depth-1
        # children (Search.solve, depth >= 2).
        n_hint = _side_hints(hints, 1, use_hints, hint_f, hint_t)
        deep_from = -1 if has_deep_seed else 0
        status, swept, deep_rec_left, deep_rec_right = _solve_one(
            lp_arrays, cost_arrays, zero_tol, table, memo, mask_buf, member, feat_rows, feat_off, feat_rows,
            0, size, X, features, max_thresholds, lam, bound, solve_depth_one, hint_f[:n_hint],
            hint_t[:n_hint], hint_rel, hint_abs, deep_from, 0, deep_seed_left,
            deep_seed_right, rel_tol, abs_tol, max_lps, room, counts, out_r)
        if swept and deep_rec_left.shape[0] == deep_left.shape[0]:
            deep_left[:] = deep_rec_left
            deep_right[:] = deep_rec_right
        if status != SWEPT:
            incumbent[0], incumbent[1] = best, bound
            return status, -1, split_lb, took, no_pool, no_at, no_at, no_pool, no_stack, no_stack
        solved = out_r[1] == out_r[1]
        if solved and out_r[1] < _cutoff(bound, rel_tol, abs_tol):
            best = out_r[1]
            bound = min(ub, best)
            tree[0], tree[1], tree[2] = (0.0 if out_r[2] < 0 else 1.0), out_r[2], out_r[3]
            took = True
        hints[4] = out_r[2] if solved else -1.0  # the parent hint of this node's children
        hints[5] = out_r[3]
        if tree[0] != 0.0:
            fa = np.int64(tree[1])
            t = tree[2]
            rows = feat_rows[feat_off[fa]:feat_off[fa + 1]]
            column = features[fa]
            lo_k, hi_k = 0, size  # the node's samples below the threshold
            while lo_k < hi_k:
                mid = (lo_k + hi_k) // 2
                if X[rows[mid], column] < t:
                    lo_k = mid + 1
                else:
                    hi_k = mid
            status = _solve_one(
                lp_arrays, cost_arrays, zero_tol, table, memo, mask_buf, member, feat_rows, feat_off, rows,
                lo_k, size, X, features, max_thresholds, lam, bound - lam, solve_depth_one, hint_f[:0],
                hint_t[:0], hint_rel, hint_abs, 0, 0, no_record, no_record, rel_tol, abs_tol, max_lps, room,
                counts, out_r)[0]
            if status == SWEPT and out_r[1] == out_r[1]:
                status = _solve_one(
                    lp_arrays, cost_arrays, zero_tol, table, memo, mask_buf, member, feat_rows, feat_off,
                    rows, 0, lo_k, X, features, max_thresholds, lam, bound - lam - out_r[1], solve_depth_one,
                    hint_f[:0], hint_t[:0], hint_rel, hint_abs, 0, 0, no_record, no_record, rel_tol, abs_tol,
                    max_lps, room, counts, out_l)[0]
                if status == SWEPT and out_l[1] == out_l[1]:
                    total = lam + out_l[1] + out_r[1]
                    if total < _cutoff(bound, rel_tol, abs_tol):
                        best = total
                        bound = min(ub, best)
                        tree[0] = 2.0
                        tree[3], tree[4], tree[5], tree[6] = out_l[2], out_l[3], out_r[2], out_r[3]
                        took = True
            if status != SWEPT:
                incumbent[0], incumbent[1] = best, bound
                return status, -1, split_lb, took, no_pool, no_at, no_at, no_pool, no_stack, no_stack
        start = 0
    stack_a = np.empty(64, dtype=np.int64)
    stack_b = np.empty(64, dtype=np.int64)
    for f in range(start, n_features):
        rows = feat_rows[feat_off[f]:feat_off[f + 1]]
        n_left = n_left_all[thr_off[f]:thr_off[f + 1]]
        m = n_left.shape[0]
        if m == 0:
            continue
        column = features[f]
        left = np.full(m, np.nan)
        right = np.full(m, np.nan)
        seed_l = seed2_left[thr_off[f]:thr_off[f + 1]]
        seed_r = seed2_right[thr_off[f]:thr_off[f + 1]]
        # The sweep records of the depth-1 children solved here (Search.sweep's ``records``):
        # where each sits in ``pool``, its length; -1: none.
        seeding = use_seeds and m >= seed_min
        rec_at = np.full((m if seeding else 0, 2), -1, dtype=np.int64)
        rec_len = np.zeros((m if seeding else 0, 2), dtype=np.int64)
        pool = np.empty(1024 if seeding else 0)
        used_pool = 0
        recorded = 0
        a = 0
        b = 0
        n_stack = 0
        n_ends = 2 if m > 1 else 1
        step = 0
        j = 0
        left_lb = 0.0
        right_lb = 0.0
        resumed = kept_state[0] == f and kept_sides.shape[0] == 2 * m + 2
        if resumed:  # where the stopped call was: its candidate j is split again
            rec_at, rec_len, pool = kept_at, kept_len, kept_pool
            used_pool, recorded, n_stack, step = kept_state[1], kept_state[2], kept_state[3], kept_state[4]
            j, a, b = kept_state[5], kept_state[6], kept_state[7]
            left[:] = kept_sides[:m]
            right[:] = kept_sides[m:2 * m]
            left_lb, right_lb = kept_sides[2 * m], kept_sides[2 * m + 1]
            stack_a, stack_b = kept_stack_a, kept_stack_b
        kept_state[0] = -1
        while True:
            if resumed:
                resumed = False
            elif step < n_ends:
                j = 0 if step == 0 else m - 1
                left_lb = 0.0
                right_lb = 0.0
                step += 1
            else:
                if step == n_ends:
                    stack_a[0] = 0
                    stack_b[0] = m - 1
                    n_stack = 1
                    step += 1
                found_gap = False
                while n_stack > 0:
                    n_stack -= 1
                    a = stack_a[n_stack]
                    b = stack_b[n_stack]
                    if b - a < 2:
                        continue
                    lb = lam + left[a] + right[b]
                    if not lb < _cutoff(bound, rel_tol, abs_tol):
                        split_lb = min(split_lb, lb)
                        continue
                    if has_seed2:
                        # every threshold of the gap, each with its own seeds
                        lb = np.inf
                        for jj in range(a + 1, b):
                            lb = min(lb, lam + max(left[a], seed_l[jj]) + max(right[b], seed_r[jj]))
                        if not lb < _cutoff(bound, rel_tol, abs_tol):
                            split_lb = min(split_lb, lb)
                            continue
                    j = (a + b) // 2
                    left_lb = left[a]
                    right_lb = right[b]
                    stack_a, stack_b, n_stack = _push_halves(stack_a, stack_b, n_stack, a, j, b)
                    found_gap = True
                    break
                if not found_gap:
                    break
            # split_at(j) at depth 2: the right child first, then the left one
            if has_seed2:
                left_lb = max(left_lb, seed_l[j])
                right_lb = max(right_lb, seed_r[j])
            left[j] = left_lb
            right[j] = right_lb
            if not lam + left_lb + right_lb < _cutoff(bound, rel_tol, abs_tol):
                continue
            k = n_left[j]
            # the nearest recorded child inside this one: R_i, i >= b (L_i, i <= a, below)
            sub_lo, sub_hi, sub_left, sub_right = 0, 0, no_record, no_record
            if seeding and step > n_ends:
                i = b
                while i < m and rec_at[i, 1] < 0:
                    i += 1
                if i < m:
                    sub_lo, sub_hi = n_left[i], size
                    at, length = rec_at[i, 1], rec_len[i, 1]
                    sub_left, sub_right = pool[at:at + length], pool[at + length:at + 2 * length]
            n_hint = _side_hints(hints, 1, use_hints, hint_f, hint_t)
            status, swept, rec_left, rec_right = _solve_one(
                lp_arrays, cost_arrays, zero_tol, table, memo, mask_buf, member, feat_rows, feat_off, rows, k,
                size, X, features, max_thresholds, lam, bound - lam - left_lb, solve_depth_one,
                hint_f[:n_hint], hint_t[:n_hint], hint_rel, hint_abs, sub_lo, sub_hi, sub_left, sub_right,
                rel_tol, abs_tol, max_lps, room, counts, out_r)
            if seeding and swept and recorded < record_floats:
                pool, used_pool = _keep(pool, used_pool, rec_at, rec_len, j, 1, rec_left, rec_right)
                recorded += counts[C_RECORD]
            if status != SWEPT:
                incumbent[0], incumbent[1] = best, bound
                return _stop(status, f, split_lb, took, pool, rec_at, rec_len, left, right, left_lb,
                             right_lb, stack_a, stack_b, kept_state, used_pool, recorded, n_stack, step, j,
                             a, b)
            right[j] = out_r[0]
            if out_r[2] >= 0:  # Search._keep_hint
                hints[2], hints[3] = out_r[2], out_r[3]
            if out_r[1] != out_r[1]:
                continue
            sub_lo, sub_hi, sub_left, sub_right = 0, 0, no_record, no_record
            if seeding and step > n_ends:
                i = a
                while i >= 0 and rec_at[i, 0] < 0:
                    i -= 1
                if i >= 0:
                    sub_lo, sub_hi = 0, n_left[i]
                    at, length = rec_at[i, 0], rec_len[i, 0]
                    sub_left, sub_right = pool[at:at + length], pool[at + length:at + 2 * length]
            n_hint = _side_hints(hints, 0, use_hints, hint_f, hint_t)
            status, swept, rec_left, rec_right = _solve_one(
                lp_arrays, cost_arrays, zero_tol, table, memo, mask_buf, member, feat_rows, feat_off, rows, 0,
                k, X, features, max_thresholds, lam, bound - lam - out_r[1], solve_depth_one, hint_f[:n_hint],
                hint_t[:n_hint], hint_rel, hint_abs, sub_lo, sub_hi, sub_left, sub_right, rel_tol, abs_tol,
                max_lps, room, counts, out_l)
            if seeding and swept and recorded < record_floats:
                pool, used_pool = _keep(pool, used_pool, rec_at, rec_len, j, 0, rec_left, rec_right)
                recorded += counts[C_RECORD]
            if status != SWEPT:
                incumbent[0], incumbent[1] = best, bound
                return _stop(status, f, split_lb, took, pool, rec_at, rec_len, left, right, left_lb,
                             right_lb, stack_a, stack_b, kept_state, used_pool, recorded, n_stack, step, j,
                             a, b)
            left[j] = out_l[0]
            if out_l[2] >= 0:
                hints[0], hints[1] = out_l[2], out_l[3]
            if out_l[1] != out_l[1]:
                continue
            total = lam + out_l[1] + out_r[1]
            if total < _cutoff(bound, rel_tol, abs_tol):
                best = total
                bound = min(ub, best)
                tree[0], tree[1] = 2.0, f
                tree[2] = _threshold(X[rows[k - 1], column], X[rows[k], column])
                tree[3], tree[4], tree[5], tree[6] = out_l[2], out_l[3], out_r[2], out_r[3]
                took = True
        # the evaluated thresholds that did not improve: their bounds
        cut = _cutoff(bound, rel_tol, abs_tol)
        for j in range(m):
            if left[j] == left[j]:
                total = lam + left[j] + right[j]
                if total >= cut and total < split_lb:
                    split_lb = total
        # this feature's record (its seeds where its gap was discarded; 0 without seeds)
        for j in range(m):
            q = thr_off[f] + j
            known = left[j] == left[j]
            rec2_left[q] = left[j] if known else (seed_l[j] if has_seed2 else 0.0)
            rec2_right[q] = right[j] if known else (seed_r[j] if has_seed2 else 0.0)
    incumbent[0], incumbent[1] = best, bound
    return SWEPT, n_features, split_lb, took, no_pool, no_at, no_at, no_pool, no_stack, no_stack


@_jit
def depth_two_layout(node_mask, order, X, features, max_thresholds, counts):
    """The layout :func:`depth_two_sweep` takes: :func:`node_layout`, each feature's candidates
    thinned (:func:`thin_count`; ``max_thresholds`` -1: all; marks ``counts``)."""
    feat_rows, feat_off, n_left_all, thr_off = node_layout(node_mask, order, X, features)
    n_left_all, thr_off = _thin_layout(n_left_all, thr_off, max_thresholds, counts)
    return feat_rows, feat_off, n_left_all, thr_off


def drop_stale_cache(dispatcher=None):
    """Delete numba's cached machine code of this module when ``_simplex.py`` has changed.

    numba checks a cached function against its own source file only, and these kernels
    compile ``_simplex``'s leaf LP into themselves: after a change of ``_simplex.py`` alone
    they would load the old leaf LP from the cache (measured once: the old simplex, twice as
    slow, ran inside the depth-2 sweep). A digest of ``_simplex.py`` beside the cache
    (``_kernels.simplex-digest``) says which leaf LP the cached files hold; on a mismatch the
    files go and the kernels compile afresh. Returns whether files were deleted.
    """
    if not AVAILABLE:
        return False
    try:
        cache_dir = Path((dispatcher or depth_two_sweep)._cache._cache_path)
        digest = hashlib.sha256(Path(_simplex.__file__).read_bytes()).hexdigest()
        stamp = cache_dir / "_kernels.simplex-digest"
        if stamp.is_file() and stamp.read_text() == digest:
            return False
        stale = list(cache_dir.glob("_kernels.*.nbi")) + list(cache_dir.glob("_kernels.*.nbc"))
        for path in stale:
            path.unlink(missing_ok=True)
        cache_dir.mkdir(parents=True, exist_ok=True)
        stamp.write_text(digest)
        return bool(stale)
    except (AttributeError, OSError):  # another numba's internals, a read-only cache: numba decides
        return False


drop_stale_cache()


def is_loaded():
    """Whether this module's entry points are compiled, or loaded from numba's cache, here."""
    return AVAILABLE and all(bool(f.signatures) for f in (depth_one_sweep, table_get_mask, table_put_mask,
                                                          node_layout, subset_seeds, _table_rehash,
                                                          depth_two_sweep, depth_two_layout, entry_get_mask,
                                                          entry_put_mask,
                                                          entry_side_bounds, _entry_rehash))
