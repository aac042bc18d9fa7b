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

Without numba the functions are plain Python and ``_search`` does not call
them (:data:`AVAILABLE`).
"""

from __future__ import annotations

import numpy as np

from .. import _simplex

__all__ = ["AVAILABLE", "is_loaded", "LeafTable", "depth_one_sweep", "table_get_mask",
           "table_put_mask", "SWEPT", "NEEDS_PYTHON", "STOPPED"]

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
def _split_costs(rows, k, costs, lp_arrays, cost_arrays, zero_tol, table, mask_buf):
    """The leaf costs of the split of ``rows`` (a node's samples in one feature's order)
    after its first ``k``: ``costs[0]`` the right leaf's, ``costs[1]`` the left one's, each
    read from ``table`` or solved (right first) and stored there. Returns ``(ok, LPs
    solved, table hits, simplex iterations)``; ``ok`` False: an LP not solved here."""
    keys, values, used, state, buf = table
    (AT, c, lower, upper, basis, pos, x, y, max_iter, weight, rows_lp, side, coef_lb, coef_ub, coef,
     bound_Phi, ylb, yub, has_upper, has_lower) = lp_arrays
    Phi, Y, censored, sample_weight, coef_penalty, output_weight, phi_scale, y_scale = cost_arrays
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
        for i in range(lo_r, hi_r):
            mask_buf[rows[i]] = True
        status, it, violated, cost = _simplex.leaf_solve_cost(
            AT, c, lower, upper, basis, pos, x, y, max_iter, mask_buf, weight, rows_lp, side,
            coef_lb, coef_ub, coef, bound_Phi, ylb, yub, has_upper, has_lower, Phi, Y, censored,
            sample_weight, coef_penalty, output_weight, phi_scale, y_scale, zero_tol)
        for i in range(lo_r, hi_r):
            mask_buf[rows[i]] = False
        iterations += it
        if cost != cost:  # NaN: not solved here
            return False, n_lps, n_hits, iterations
        n_lps += 1
        costs[side_index] = cost
        _table_put(keys, values, used, state, buf, cost)
    return True, n_lps, n_hits, iterations


@_jit
def depth_one_sweep(lp_arrays, cost_arrays, zero_tol, table, mask_buf, feat_rows, feat_off, n_left_all,
                    thr_off, lam, bound, prune, X, features, hint_f, hint_t, hint_rel, hint_abs, seed_left,
                    seed_right,
                    has_seed, rec_left, rec_right, rel_tol, abs_tol, max_lps):
    """Search the splits of one depth-1 subproblem against ``bound`` (``Search.sweep``, depth 1).

    Parameters
    ----------
    lp_arrays : tuple
        The arguments of :func:`~sktree_symbolic._simplex.leaf_step` after ``x`` and
        ``max_iter`` as ``_leaf.LeafProblem.solve_cost`` passes them, with ``mask`` and
        ``weight`` left out: ``(AT, c, lower, upper, basis, pos, x, y, max_iter, weight,
        rows, side, coef_lb, coef_ub, coef, bound_Phi, ylb, yub, has_upper, has_lower)``.
    cost_arrays : tuple
        ``(Phi, Y, censored, sample_weight, coef_penalty, output_weight, phi_scale,
        y_scale)``, the cost's data.
    table : tuple
        :attr:`LeafTable.arrays`: leaf costs are read there first and every LP's cost
        is stored there.
    mask_buf : ndarray of bool, shape (n_samples,)
        Scratch (all False on entry and on return).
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
                    n_stack += 2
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


def is_loaded():
    """Whether this module's entry points are compiled, or loaded from numba's cache, here."""
    return AVAILABLE and all(bool(f.signatures) for f in (depth_one_sweep, table_get_mask, table_put_mask,
                                                          node_layout, subset_seeds, _table_rehash))
