"""A small bounded dual simplex for the leaf LP, compiled with numba when it is installed.

The leaf LP of :mod:`sktree_symbolic._leaf` is solved in dual form: ``K``
equality rows (one per basis function), one column per sample whose only
change between leaves is its bounds, a few more columns per basis function:

.. math::

    \\min_x\\; c^T x \\quad\\text{s.t.}\\quad A x = 0,\\; l \\le x \\le u,
    \\qquad A \\in \\mathbb{R}^{K \\times N},\\; K \\ll N.

HiGHS solves such an LP in a fraction of a millisecond, most of it the cost of
a call (setting up a run, checks, solution objects) rather than simplex
iterations, of which a warm-started leaf needs a handful. For ``K`` of a few
to a few dozen this module does the same dual simplex with the ``K x K``
basis inverse held densely:

* **Basis.** ``B`` holds ``K`` column indices; ``B^{-1}`` is refactored at
  the start of every solve and every :data:`REFACTOR_EVERY` iterations
  (Gauss-Jordan with partial pivoting) and updated by the product form in
  between. Duals ``y = B^{-T} c_B`` (the leaf's coefficients), reduced costs
  ``d = c - A^T y``.
* **Warm start.** A new leaf changes only bounds, so the previous basis stays
  dual feasible once each nonbasic column sits at the bound its reduced cost
  asks for (boxed columns always can); the dual simplex then restores primal
  feasibility. The cold start is the basis of the ``mu`` columns (an
  identity block of the leaf LP), dual feasible by construction when the
  costs of the one-sided columns are nonnegative.
* **Iteration.** The leaving row has the largest bound violation; the
  entering column comes from the bound-flipping ratio test (boxed columns
  whose breakpoints are passed flip to their other bound while the dual
  objective still rises, which crosses many sample "kinks" of an L1 fit in
  one iteration); among ties at the breakpoint the largest pivot wins.
  The breakpoints are passed in order by partitioning them
  (:func:`_bound_flips`), not by sorting. Every loop over columns runs over
  the active ones only (bounds not equal: the leaf's samples and the ``3K``
  others), and the dual update is folded into the next pivot row's pass, so
  an iteration makes two passes over them; the loops whose conditions are
  random over the samples are written without branches (docs/exact_scaling.md,
  "The leaf LP's price").
* **Degeneracy.** A leaf fitted exactly on many samples (a saturated law:
  hundreds of zero residuals) has as many zero reduced costs, the ratio test
  ties at a zero step, and the pivots can cycle without moving the duals.
  After :data:`STALL_PIVOTS` such pivots the costs of the nonbasic boxed
  columns are perturbed away from their bounds (:func:`_perturb`: the basis
  stays dual feasible, the ties come apart); at the perturbed optimum the
  true costs come back, wrong-signed boxed columns flip, and the iterations
  go on to the true optimum (docs/exact_scaling.md, "Degenerate leaves").
* **Exit.** Optimal (primal feasible after a fresh refactorisation, dual
  feasible within :data:`DUAL_TOL`), infeasible (no entering column: the
  dual LP is unbounded, the leaf LP has no solution), or a failure
  (singular basis, a dual infeasibility it cannot fix, the iteration limit).
  The caller (``_leaf``) retries a failure from the cold start and then hands
  the LP to HiGHS, which stays the reference: every result that is not
  "optimal" here is HiGHS's.

Without numba the module still imports (the kernel is plain Python then, far
too slow to use): :data:`AVAILABLE` tells ``_leaf`` whether to use it.
"""

from __future__ import annotations

import numpy as np

try:  # the optional extra ``sktree-symbolic[fast]``
    import numba as _numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    _numba = None

__all__ = ["AVAILABLE", "is_loaded", "OPTIMAL", "INFEASIBLE", "FAILED", "dual_simplex", "AT_LOWER",
           "AT_UPPER", "BASIC", "AT_ZERO"]

AVAILABLE = _numba is not None
"""Whether the compiled kernel exists (numba importable)."""

OPTIMAL, INFEASIBLE, FAILED = 0, 1, 2
AT_LOWER, AT_UPPER, BASIC, AT_ZERO = 0, 1, 2, 3

PRIMAL_TOL = 1e-9
"""Largest bound violation of a basic variable at an optimum (the LP is scaled
so that a sample's bound is about 1)."""
DUAL_TOL = 1e-9
"""Largest wrong-signed reduced cost at an optimum, relative to the size of its terms."""
PIVOT_TOL = 1e-9
"""Smallest pivot-row entry a column may enter on."""
REFACTOR_EVERY = 32
STALL_PIVOTS = 8
"""Consecutive degenerate pivots (a dual step of at most :data:`DEGENERATE_STEP`) after which
the costs of the nonbasic boxed columns are perturbed (:func:`_perturb`)."""
DEGENERATE_STEP = 1e-12
PERTURBATION = 1e-7
"""Size of a cost perturbation, relative to ``1 + |c_j|`` (times a factor in ``[0.5, 1.5)``)."""
MAX_PERTURBATIONS = 4
"""Perturbations a solve may start (each after a stall; the true costs come back at each
perturbed optimum)."""


def is_loaded():
    """Whether the entry points ``_leaf`` calls (:func:`leaf_step`, :func:`leaf_cost`) are
    compiled, or loaded from numba's cache, in this process."""
    return AVAILABLE and all(bool(f.signatures) for f in (leaf_step, leaf_cost, leaf_solve_cost))
SELECT_MIN = 16
"""Candidates below which the bound-flipping ratio test scans for the next breakpoint
instead of partitioning (:func:`_bound_flips`)."""


def _jit(fn):
    if _numba is None:
        return fn
    return _numba.njit(cache=True, nogil=True, error_model="numpy")(fn)


@_jit
def _invert(AT, basis, Binv):
    """``Binv = A[:, basis]^{-1}`` (``AT = A^T``) by Gauss-Jordan with partial pivoting; False if singular."""
    K = basis.shape[0]
    M = np.empty((K, 2 * K))
    scale = 0.0
    for i in range(K):
        for k in range(K):
            v = AT[basis[k], i]
            M[i, k] = v
            if abs(v) > scale:
                scale = abs(v)
            M[i, K + k] = 1.0 if i == k else 0.0
    if scale == 0.0:
        return False
    for col in range(K):
        piv = col
        best = abs(M[col, col])
        for i in range(col + 1, K):
            if abs(M[i, col]) > best:
                best = abs(M[i, col])
                piv = i
        if best <= 1e-11 * scale:
            return False
        if piv != col:
            for k in range(2 * K):
                t = M[col, k]
                M[col, k] = M[piv, k]
                M[piv, k] = t
        inv = 1.0 / M[col, col]
        for k in range(2 * K):
            M[col, k] *= inv
        for i in range(K):
            if i != col:
                f = M[i, col]
                if f != 0.0:
                    for k in range(2 * K):
                        M[i, k] -= f * M[col, k]
    for i in range(K):
        for k in range(K):
            Binv[i, k] = M[i, K + k]
    return True


@_jit
def _duals(AT, c, basis, Binv, y, d, dtol, act, n_act):
    """``y = B^{-T} c_B``, the reduced costs ``d`` of the columns ``act[:n_act]`` and their
    tolerances ``dtol``: :data:`DUAL_TOL` relative to the terms of ``c_j - a_j^T y`` (a large
    coefficient bound makes costs of 1e7 beside costs of 1, whose rounding an absolute
    tolerance would call dual infeasible)."""
    K = basis.shape[0]
    for k in range(K):
        s = 0.0
        for i in range(K):
            s += Binv[i, k] * c[basis[i]]
        y[k] = s
    for a in range(n_act):
        j = act[a]
        s = c[j]
        size = 1.0 + abs(c[j])
        for k in range(K):
            t = AT[j, k] * y[k]
            s -= t
            size += abs(t)
        d[j] = s
        dtol[j] = DUAL_TOL * size


@_jit
def _primal(AT, pos, x, Binv, xB, act, n_act, fixed, n_fixed):
    """``x_B = -B^{-1} A_N x_N`` (the right-hand side is 0) over the columns that can be
    nonzero: the active ones ``act[:n_act]`` and the fixed nonzero ``fixed[:n_fixed]``."""
    K = AT.shape[1]
    r = np.zeros(K)
    for a in range(n_act + n_fixed):
        j = act[a] if a < n_act else fixed[a - n_act]
        if pos[j] != BASIC and x[j] != 0.0:
            for k in range(K):
                r[k] -= AT[j, k] * x[j]
    for i in range(K):
        s = 0.0
        for k in range(K):
            s += Binv[i, k] * r[k]
        xB[i] = s


@_jit
def _refactor(AT, c, basis, pos, x, Binv, y, d, dtol, xB, act, n_act, fixed, n_fixed):
    """A fresh inverse, duals and basic values (False if the basis is singular)."""
    if not _invert(AT, basis, Binv):
        return False
    _duals(AT, c, basis, Binv, y, d, dtol, act, n_act)
    _primal(AT, pos, x, Binv, xB, act, n_act, fixed, n_fixed)
    return True


@_jit
def _partition3(cand, cand_ratio, cand_step, lo, hi, pivot, scratch_c, scratch_f):
    """Reorder ``[lo, hi)`` of the candidates as breakpoints below, at and above ``pivot``;
    returns the ends of the first two parts and the sums of their steps.

    Branch-free (the comparisons are random over the samples): each candidate is written
    to the next slot of all three parts, of which only its own part's counter advances.
    ``scratch_c`` (int64, ``3 x N``) and ``scratch_f`` (``2 x 3 x N``) hold the parts.
    """
    n_lt = 0
    n_eq = 0
    n_gt = 0
    sum_lt = 0.0
    sum_eq = 0.0
    for i in range(lo, hi):
        j = cand[i]
        v = cand_ratio[i]
        w = cand_step[i]
        lt = v < pivot
        gt = v > pivot
        eq = not (lt or gt)
        scratch_c[0, n_lt] = j
        scratch_f[0, 0, n_lt] = v
        scratch_f[1, 0, n_lt] = w
        scratch_c[1, n_eq] = j
        scratch_f[0, 1, n_eq] = v
        scratch_f[1, 1, n_eq] = w
        scratch_c[2, n_gt] = j
        scratch_f[0, 2, n_gt] = v
        scratch_f[1, 2, n_gt] = w
        n_lt += lt
        n_eq += eq
        n_gt += gt
        sum_lt += w if lt else 0.0
        sum_eq += w if eq else 0.0
    k = lo
    for part, count in ((0, n_lt), (1, n_eq), (2, n_gt)):
        for i in range(count):
            cand[k] = scratch_c[part, i]
            cand_ratio[k] = scratch_f[0, part, i]
            cand_step[k] = scratch_f[1, part, i]
            k += 1
    return lo + n_lt, lo + n_lt + n_eq, sum_lt, sum_eq


@_jit
def _swap3(cand, cand_ratio, cand_step, a, b):
    j, t, u = cand[a], cand_ratio[a], cand_step[a]
    cand[a], cand_ratio[a], cand_step[a] = cand[b], cand_ratio[b], cand_step[b]
    cand[b], cand_ratio[b], cand_step[b] = j, t, u


@_jit
def _bound_flips(cand, cand_ratio, cand_step, n_cand, slope, scratch_c, scratch_f):
    """The bound-flipping ratio test's pass over the breakpoints, in increasing order.

    Candidate ``k`` (column ``cand[k]``) has the breakpoint ``cand_ratio[k]`` and lowers
    the dual slope by ``cand_step[k]`` when it flips (``inf``: it cannot). Passing the
    breakpoints in order, a candidate flips while the slope stays positive
    (``slope - step > 0``); the first that does not is the entering column. The three
    arrays are reordered so that the flips are ``[0, used)`` and the entering column is at
    ``used`` (``used == n_cand``: every candidate flips, the dual is unbounded); returns
    ``used``.

    Why not a sort: an iteration has hundreds of candidates of which tens flip. A
    three-way partition around a pivot breakpoint (expected linear time) either flips the
    whole lower part at once (its steps leave the slope positive) or keeps it as the
    range the entering column is in; the last few candidates are scanned in order.
    """
    lo = 0
    hi = n_cand
    while hi - lo > SELECT_MIN:
        a, b, c = cand_ratio[lo], cand_ratio[(lo + hi) // 2], cand_ratio[hi - 1]
        pivot = max(min(a, b), min(max(a, b), c))  # the median of three
        lt, gt, sum_lt, sum_eq = _partition3(cand, cand_ratio, cand_step, lo, hi, pivot, scratch_c,
                                             scratch_f)
        if slope - sum_lt > 0.0:
            if slope - sum_lt - sum_eq > 0.0:  # [lo, gt) all flip
                slope = slope - sum_lt - sum_eq
                lo = gt
            else:  # the entering column is among the ties at the pivot: in their order
                slope -= sum_lt
                lo, hi = lt, gt
                break
        else:
            hi = lt
    # the rest in order; past hi only if the sums above and the steps one by one round apart
    used = lo
    end = hi
    while used < n_cand:
        if used == end:
            end = n_cand
        k_min = used
        t_min = cand_ratio[used]
        for k in range(used + 1, end):
            if cand_ratio[k] < t_min:
                t_min = cand_ratio[k]
                k_min = k
        _swap3(cand, cand_ratio, cand_step, used, k_min)
        if slope - cand_step[used] > 0.0:
            slope -= cand_step[used]
            used += 1
            continue
        return used
    return n_cand


@_jit
def _perturb(c, cw, d, lower, upper, pos, act, n_act, salt):
    """Perturb the costs ``cw`` (a copy of ``c``) of the nonbasic boxed columns away from their
    bounds' side: ``+xi_j`` at the lower bound, ``-xi_j`` at the upper, with
    ``xi_j = PERTURBATION (1 + |c_j|) u_j`` and ``u_j`` in ``[0.5, 1.5)`` a fixed function of
    ``j`` and ``salt`` (the same LP takes the same path). The duals ``y`` do not move, the
    reduced costs ``d`` move by ``xi_j`` the same way, so the basis stays dual feasible and the
    tied breakpoints of the ratio test come apart."""
    for a in range(n_act):
        j = act[a]
        pj = pos[j]
        if pj == BASIC or pj == AT_ZERO or lower[j] == -np.inf or upper[j] == np.inf:
            continue
        h = ((j + 1) * 2654435761 + salt * 40503) % 1048576
        xi = PERTURBATION * (1.0 + abs(c[j])) * (0.5 + h / 1048576.0)
        if pj == AT_LOWER:
            cw[j] = c[j] + xi
            d[j] += xi
        else:
            cw[j] = c[j] - xi
            d[j] -= xi


@_jit
def dual_simplex(AT, c, lower, upper, basis, pos, x, y, max_iter):
    """Solve ``min c x, A x = 0, lower <= x <= upper`` from the basis ``basis``.

    Parameters
    ----------
    AT : ndarray of shape (N, K)
        The constraint matrix transposed, C-contiguous (a column of ``A`` is a
        row here, so pricing reads memory in order).
    c, lower, upper : ndarray of shape (N,)
        ``lower`` may be ``-inf`` and ``upper`` ``inf``.
    basis : ndarray of int64, shape (K,)
        Basic columns; updated in place.
    pos : ndarray of int8, shape (N,)
        :data:`BASIC`, :data:`AT_LOWER`, :data:`AT_UPPER` or :data:`AT_ZERO`
        (a free nonbasic column); updated in place. Nonbasic positions are
        corrected to the reduced costs' signs first.
    x : ndarray of shape (N,)
        Column values; written (nonbasic at their bounds, basic solved).
    y : ndarray of shape (K,)
        Written: the row duals ``B^{-T} c_B``.
    max_iter : int

    Returns
    -------
    status : int
        :data:`OPTIMAL`, :data:`INFEASIBLE` or :data:`FAILED`.
    iterations : int
    """
    N, K = AT.shape
    inf = np.inf
    Binv = np.empty((K, K))
    d = np.empty(N)
    dtol = np.empty(N)
    xB = np.empty(K)
    ar = np.empty(N)
    aq = np.empty(K)
    cand = np.empty(N, dtype=np.int64)
    cand_ratio = np.empty(N)
    cand_step = np.empty(N)
    scratch_c = np.empty((3, N), dtype=np.int64)
    scratch_f = np.empty((2, 3, N))
    # Columns with equal bounds (the samples outside the leaf) never enter: every loop over
    # columns runs over the others only (act), and the nonbasic ones sit at their value,
    # listed in fixed where it is not 0 (none in the leaf LP) for _primal.
    act = np.empty(N, dtype=np.int64)
    fixed = np.empty(N, dtype=np.int64)
    n_act = 0
    n_fixed = 0
    # The costs the iterations price with: c, or a perturbed copy while a stall of degenerate
    # pivots is broken (the module's docstring, "Degeneracy").
    cw = c
    perturbed = False
    n_perturbed = 0
    stalled = 0
    for i in range(K):
        pos[basis[i]] = BASIC
    for j in range(N):
        if lower[j] != upper[j]:
            act[n_act] = j
            n_act += 1
        elif pos[j] != BASIC:
            pos[j] = AT_LOWER
            x[j] = lower[j]
            if x[j] != 0.0:
                fixed[n_fixed] = j
                n_fixed += 1
    if not _invert(AT, basis, Binv):
        return FAILED, 0
    _duals(AT, cw, basis, Binv, y, d, dtol, act, n_act)
    # nonbasic columns to the bound their reduced cost asks for
    for ia in range(n_act):
        j = act[ia]
        if pos[j] == BASIC:
            continue
        lo, hi = lower[j], upper[j]
        if d[j] > dtol[j]:
            if lo == -inf:
                return FAILED, 0
            pos[j] = AT_LOWER
        elif d[j] < -dtol[j]:
            if hi == inf:
                return FAILED, 0
            pos[j] = AT_UPPER
        elif pos[j] == AT_LOWER and lo > -inf:
            pass
        elif pos[j] == AT_UPPER and hi < inf:
            pass
        elif lo > -inf:
            pos[j] = AT_LOWER
        elif hi < inf:
            pos[j] = AT_UPPER
        else:
            pos[j] = AT_ZERO
        x[j] = lower[j] if pos[j] == AT_LOWER else (upper[j] if pos[j] == AT_UPPER else 0.0)
    _primal(AT, pos, x, Binv, xB, act, n_act, fixed, n_fixed)
    fresh = True
    since = 0
    # The dual update of an iteration, d_j -= dual_step * ar_j, is applied in the next pivot row's
    # pass (the only place the non-fresh d is read) instead of a pass of its own.
    dual_step = 0.0
    row_r = np.empty(K)
    for it in range(max_iter):
        # leaving row: dual steepest edge, the largest violation^2 / |row r of B^-1|^2 (exact
        # weights: K is small)
        r = -1
        worst = 0.0
        score = 0.0
        for i in range(K):
            p = basis[i]
            v = xB[i]
            if v < lower[p] - PRIMAL_TOL:
                viol = lower[p] - v
            elif v > upper[p] + PRIMAL_TOL:
                viol = v - upper[p]
            else:
                continue
            weight = 0.0
            for k in range(K):
                weight += Binv[i, k] * Binv[i, k]
            if viol * viol > score * weight:
                score = viol * viol / weight
                worst = viol
                r = i
        if r < 0:
            if fresh:
                # Dual feasibility on the fresh duals. A boxed column whose reduced cost has
                # drifted to the wrong sign goes to its other bound and the iterations go on
                # (each such column would cost |d_j| (u_j - l_j) of objective); a one-sided one
                # cannot be fixed here.
                flipped = False
                for ia in range(n_act):
                    j = act[ia]
                    wrong = ((pos[j] == AT_LOWER and d[j] < -dtol[j])
                             or (pos[j] == AT_UPPER and d[j] > dtol[j])
                             or (pos[j] == AT_ZERO and abs(d[j]) > dtol[j]))
                    if not wrong:
                        continue
                    if lower[j] == -inf or upper[j] == inf:
                        if abs(d[j]) > 1e3 * dtol[j]:
                            return FAILED, it
                        continue
                    pos[j] = AT_UPPER if d[j] < 0.0 else AT_LOWER
                    x[j] = upper[j] if d[j] < 0.0 else lower[j]
                    flipped = True
                if not flipped:
                    if perturbed:  # optimal for the perturbed costs: on from there with the true ones
                        cw = c
                        perturbed = False
                        stalled = 0
                        if not _refactor(AT, cw, basis, pos, x, Binv, y, d, dtol, xB, act, n_act, fixed,
                                         n_fixed):
                            return FAILED, it
                        since = 0
                        dual_step = 0.0
                        continue
                    for i in range(K):
                        x[basis[i]] = xB[i]
                    return OPTIMAL, it
                _primal(AT, pos, x, Binv, xB, act, n_act, fixed, n_fixed)
                continue
            if not _refactor(AT, cw, basis, pos, x, Binv, y, d, dtol, xB, act, n_act, fixed, n_fixed):
                return FAILED, it
            fresh = True
            dual_step = 0.0
            since = 0
            continue
        if stalled >= STALL_PIVOTS and not perturbed and n_perturbed < MAX_PERTURBATIONS:
            cw = c.copy()
            _perturb(c, cw, d, lower, upper, pos, act, n_act, n_perturbed)
            perturbed = True
            n_perturbed += 1
            stalled = 0
        p = basis[r]
        below = xB[r] < lower[p]
        s = -1.0 if below else 1.0
        target = lower[p] if below else upper[p]
        # pivot row and the ratio test's candidates in one pass; a candidate's breakpoint and
        # flip step are kept beside it (cand_ratio, cand_step: contiguous for the selection)
        n_cand = 0
        for k in range(K):
            row_r[k] = Binv[r, k]
        for ia in range(n_act):
            j = act[ia]
            pj = pos[j]
            if pj == BASIC:
                continue
            if dual_step != 0.0:
                d[j] -= dual_step * ar[j]
            t = 0.0
            for k in range(K):
                t += row_r[k] * AT[j, k]
            ar[j] = t
            if pj == AT_ZERO:  # a free column (none in the leaf LP): breakpoint 0, no flip
                if abs(t) > PIVOT_TOL:
                    cand[n_cand] = j
                    cand_ratio[n_cand] = 0.0
                    cand_step[n_cand] = inf
                    n_cand += 1
                continue
            # At its lower bound (sign +1) a column is a candidate if s a_j > 0, at its upper
            # (sign -1) if s a_j < 0; written without branches on the signs (random over the
            # samples), the candidate stored always and counted only if it is one. The step
            # is inf for a one-sided column (upper - lower = inf).
            sign = 1.0 - 2.0 * pj
            a = sign * (s * t)
            cand[n_cand] = j
            cand_ratio[n_cand] = max(sign * d[j], 0.0) / a
            cand_step[n_cand] = abs(t) * (upper[j] - lower[j])
            n_cand += a > PIVOT_TOL
        slope = worst
        used = _bound_flips(cand, cand_ratio, cand_step, n_cand, slope, scratch_c, scratch_f)
        n_flip = used
        q = -1 if used == n_cand else cand[used]
        if q < 0:  # no entering column (or only flips): the dual is unbounded
            if fresh:
                return INFEASIBLE, it
            if not _refactor(AT, cw, basis, pos, x, Binv, y, d, dtol, xB, act, n_act, fixed, n_fixed):
                return FAILED, it
            fresh = True
            dual_step = 0.0
            since = 0
            continue
        # among the columns tied at this breakpoint, the largest pivot
        t_q = cand_ratio[used]
        k_q = used
        for k in range(used + 1, n_cand):
            if cand_ratio[k] <= t_q + 1e-12 and abs(ar[cand[k]]) > abs(ar[q]):
                q = cand[k]
                k_q = k
        t_q = cand_ratio[k_q]
        stalled = stalled + 1 if t_q <= DEGENERATE_STEP else 0
        # duals: the update of the others waits for the next pass (dual_step)
        dual_step = t_q * s
        d[p] = -t_q * s
        ar[p] = 0.0
        d[q] = 0.0
        # flips
        if n_flip:
            rhs = np.zeros(K)
            for f in range(n_flip):
                j = cand[f]
                if pos[j] == AT_LOWER:
                    delta = upper[j] - lower[j]
                    pos[j] = AT_UPPER
                    x[j] = upper[j]
                else:
                    delta = lower[j] - upper[j]
                    pos[j] = AT_LOWER
                    x[j] = lower[j]
                for k in range(K):
                    rhs[k] += AT[j, k] * delta
            for i in range(K):
                t = 0.0
                for k in range(K):
                    t += Binv[i, k] * rhs[k]
                xB[i] -= t
        # entering column and primal step
        for i in range(K):
            t = 0.0
            for k in range(K):
                t += Binv[i, k] * AT[q, k]
            aq[i] = t
        piv = aq[r]
        if abs(piv) <= PIVOT_TOL:
            return FAILED, it
        theta = (xB[r] - target) / piv
        for i in range(K):
            xB[i] -= theta * aq[i]
        xB[r] = x[q] + theta
        x[p] = target
        pos[p] = AT_LOWER if below else AT_UPPER
        basis[r] = q
        pos[q] = BASIC
        # product-form update of the inverse
        inv = 1.0 / piv
        for k in range(K):
            Binv[r, k] *= inv
        for i in range(K):
            if i != r and aq[i] != 0.0:
                f = aq[i]
                for k in range(K):
                    Binv[i, k] -= f * Binv[r, k]
        for k in range(K):
            t = 0.0
            for i in range(K):
                t += Binv[i, k] * cw[basis[i]]
            y[k] = t
        fresh = False
        since += 1
        if since >= REFACTOR_EVERY:
            if not _refactor(AT, cw, basis, pos, x, Binv, y, d, dtol, xB, act, n_act, fixed, n_fixed):
                return FAILED, it
            fresh = True
            dual_step = 0.0
            since = 0
    return FAILED, max_iter


# ---------------------------------------------------------------- the leaf LP around the kernel
@_jit
def _nearer_basis(mask, rows, basis, pos, spare_basis, spare_pos, last_sets):
    """Make ``basis, pos`` the one of two kept bases whose last leaf is nearer ``mask``.

    ``last_sets[0]`` / ``last_sets[1]``: the leaf (``mask[rows[i]]``) that ``basis`` /
    ``spare_basis`` last solved. If the spare's leaf differs from ``mask`` in fewer
    samples, the two swap (with their leaves); then ``last_sets[0]`` becomes ``mask``.
    Why: the searches solve a split's right leaf and then its left one, threshold after
    threshold, so the last basis is usually the other side's, and the dual simplex
    needs an iteration or more per sample whose bound changed; the spare is then the
    same side's basis at the previous threshold.
    """
    n = rows.shape[0]
    d_current = 0
    d_spare = 0
    for i in range(n):
        m = mask[rows[i]]
        if m != last_sets[0, i]:
            d_current += 1
        if m != last_sets[1, i]:
            d_spare += 1
    if d_spare < d_current:
        for k in range(basis.shape[0]):
            t = basis[k]
            basis[k] = spare_basis[k]
            spare_basis[k] = t
        for j in range(pos.shape[0]):
            t8 = pos[j]
            pos[j] = spare_pos[j]
            spare_pos[j] = t8
        for i in range(n):
            last_sets[1, i] = last_sets[0, i]
    for i in range(n):
        last_sets[0, i] = mask[rows[i]]


@_jit
def leaf_step(AT, c, lower, upper, basis, pos, x, y, max_iter, mask, weight, rows, side, coef_lb, coef_ub,
              coef, bound_Phi, ylb, yub, has_upper, has_lower, spare_basis, spare_pos, last_sets):
    """One solve of a leaf LP (``_leaf._CompiledOutputLP``) in compiled code.

    Sets the ``alpha`` bounds to ``+-weight[rows[i]]`` for the samples of
    ``mask`` (0 for the others; the lower bound 0 where ``side[i] == 1``,
    the upper bound 0 where ``side[i] == -1``: the censored targets of
    ``_leaf.censored_targets``), runs :func:`dual_simplex`, writes the
    coefficients clipped to ``[coef_lb, coef_ub]`` into ``coef`` and checks
    the prediction bounds ``[ylb, yub]`` on the rows of ``bound_Phi`` whose
    bound column is not in the model yet (``has_upper`` / ``has_lower``),
    with the tolerance of ``_leaf._violated_bounds``.

    The solve starts from ``basis, pos`` or from the kept ``spare_basis, spare_pos``,
    whichever last solved the leaf nearer this one (:func:`_nearer_basis`; ``last_sets``
    of shape ``(2, len(rows))``).

    Returns
    -------
    status, iterations : int
        As :func:`dual_simplex`.
    violated : bool
        Whether a missing prediction-bound column is violated (the caller
        adds the columns and solves again).
    """
    _nearer_basis(mask, rows, basis, pos, spare_basis, spare_pos, last_sets)
    for i in range(rows.shape[0]):
        r = rows[i]
        v = weight[r] if mask[r] else 0.0
        lower[i] = 0.0 if side[i] == 1 else -v
        upper[i] = 0.0 if side[i] == -1 else v
    status, it = dual_simplex(AT, c, lower, upper, basis, pos, x, y, max_iter)
    if status != OPTIMAL:
        return status, it, False
    K = coef.shape[0]
    for k in range(K):
        coef[k] = min(max(y[k], coef_lb[k]), coef_ub[k])
    if ylb == -np.inf and yub == np.inf:
        return status, it, False
    hi_tol = yub + 1e-9 * max(1.0, abs(yub))
    lo_tol = ylb - 1e-9 * max(1.0, abs(ylb))
    for j in range(bound_Phi.shape[0]):
        p = 0.0
        for k in range(K):
            p += bound_Phi[j, k] * coef[k]
        if (p > hi_tol and not has_upper[j]) or (p < lo_tol and not has_lower[j]):
            return status, it, True
    return status, it, False


@_jit
def leaf_cost(Phi, Y, censored, sample_weight, samples, coef, coef_penalty, output_weight, phi_scale,
              y_scale, zero_tol):
    """``_leaf.LeafProblem.cost`` after ``_leaf.clean_coef`` (applied to ``coef`` in place);
    ``censored`` as ``_leaf.censored_targets`` (all 0: none)."""
    n_out, K = coef.shape
    total = 0.0
    for o in range(n_out):
        scale = y_scale[o] if y_scale[o] > 0 else 1.0
        l1 = 0.0
        for k in range(K):
            if abs(coef[o, k]) * phi_scale[k] <= zero_tol * scale:
                coef[o, k] = 0.0
            l1 += abs(coef[o, k]) * coef_penalty[k]
        err = 0.0
        for a in range(samples.shape[0]):
            i = samples[a]
            p = 0.0
            for k in range(K):
                p += Phi[i, k] * coef[o, k]
            r = Y[i, o] - p
            if censored[i, o] == 1:
                r = max(r, 0.0)
            elif censored[i, o] == -1:
                r = min(r, 0.0)
            err += sample_weight[i] * abs(r)
        total += output_weight[o] * (err + l1)
    return total


@_jit
def leaf_solve_cost(AT, c, lower, upper, basis, pos, x, y, max_iter, mask, weight, rows, side, coef_lb,
                    coef_ub, coef, bound_Phi, ylb, yub, has_upper, has_lower, spare_basis, spare_pos,
                    last_sets, Phi, Y, censored, sample_weight, coef_penalty, output_weight, phi_scale,
                    y_scale, zero_tol):
    """:func:`leaf_step` and then :func:`leaf_cost` of its coefficients on the samples of ``mask``,
    in one call (one output): the leaf cache's path, which needs the cost only.

    Returns ``(status, iterations, violated, cost)``; ``cost`` is NaN unless the status is
    :data:`OPTIMAL` and no missing prediction-bound column is violated (the caller then goes
    the general way, which adds the columns or hands the LP to HiGHS).
    """
    status, it, violated = leaf_step(AT, c, lower, upper, basis, pos, x, y, max_iter, mask, weight, rows,
                                     side, coef_lb, coef_ub, coef, bound_Phi, ylb, yub, has_upper,
                                     has_lower, spare_basis, spare_pos, last_sets)
    if status != OPTIMAL or violated:
        return status, it, violated, np.nan
    K = coef.shape[0]
    scale = y_scale[0] if y_scale[0] > 0 else 1.0
    l1 = 0.0
    for k in range(K):
        if abs(coef[k]) * phi_scale[k] <= zero_tol * scale:
            coef[k] = 0.0
        l1 += abs(coef[k]) * coef_penalty[k]
    err = 0.0
    for i in range(mask.shape[0]):
        if not mask[i]:
            continue
        p = 0.0
        for k in range(K):
            p += Phi[i, k] * coef[k]
        r = Y[i, 0] - p
        if censored[i, 0] == 1:
            r = max(r, 0.0)
        elif censored[i, 0] == -1:
            r = min(r, 0.0)
        err += sample_weight[i] * abs(r)
    return status, it, violated, output_weight[0] * (err + l1)
