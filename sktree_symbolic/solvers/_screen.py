r"""Cheap screening of candidate splits by proxies of the leaf LPs.

A leaf LP on :math:`n` samples costs about :math:`n` times more than on one,
so scoring every candidate split of a large node by two leaf LPs costs
minutes (docs/default_fit.md).
Screening ranks the candidates by a proxy that costs a few passes over the
data and then lets the leaf LPs score the best ones
(:func:`sktree_symbolic.solvers.greedy._candidates`).

Least squares (:func:`split_scores`)
------------------------------------
The weighted least-squares error of a set :math:`S`'s best expression,

.. math::

    q(S) = \sum_o \omega_o \Big(\sum_{i \in S} w_i y_{io}^2
        - b_o^T (A + \rho I)^{-1} b_o\Big),\quad
    A = \sum_{i \in S} w_i \phi_i \phi_i^T,\;
    b_o = \sum_{i \in S} w_i \phi_i y_{io},

with a small ridge :math:`\rho` (``RIDGE`` times the mean diagonal of
:math:`A` over the node) for rank-deficient sets, and a split scores
:math:`q(L) + q(R)`. Along one feature the left sets are prefixes of the
node's samples in that feature's order, so :math:`A` and :math:`b` of every
candidate are cumulative sums of per-block Gram matrices: :math:`O(n K^2)`
per feature for all its candidates. The oblique greedy fit ranks its
directions' thresholds by it.

Absolute error (:func:`lad_split_scores`)
-----------------------------------------
Least squares is not the leaf LP's objective, and with censored targets
(``clip_bounds``) it is far from it: a target at its clip bound counts, for
the leaf LP, only when the prediction is on the wrong side of the bound
(:mod:`sktree_symbolic._leaf`), while least squares counts every saturated
target's distance from an affine law. On a steep clipped ramp with a small
kink elsewhere, least squares ranks first the splits at the saturation edges,
which the clipped leaf does not need, and the one split that pays is not
among the screened ones (a quadcopter's thrust law stayed a single leaf:
docs/greedy.md). Greedy ranks its axis splits by this proxy instead
(:func:`rank_splits`). For each child (left and right of every candidate,
each output):

1. coefficients :math:`c^0` of the weighted least-squares fit of the child's
   *two-sided* samples (all of them if it has fewer than :math:`K`): a
   target at a clip bound only says on which side of it the law lies. These
   weights do not depend on the candidate, so the prefix sums above give
   every candidate's fit in :math:`O(n K^2)` per feature;
2. the child's score is the leaf LP's objective at those coefficients, on
   all its samples: :math:`\sum_i w_i \rho_i(y_i - \phi_i c) + \lambda_m
   \lVert c \rVert_1` with :math:`\rho_i` one-sided where censored, weighted
   by :math:`\omega_o` over the outputs (:math:`O(n K)` per candidate);
3. the ``2 screen_splits`` best candidates are scored again after
   ``LAD_STEPS`` majorize-minimize steps on the leaf LP's error, and
   re-ranked among themselves: with :math:`e_i = \max(|r_i|, \epsilon)` at
   the current residuals, :math:`|r| \le r^2 / (2 e) + e / 2` and
   :math:`\max(\pm r, 0) = (|r| \pm r) / 2`, so each step is a weighted
   least-squares fit with weights :math:`w_i / e_i` (two-sided) or
   :math:`w_i / (2 e_i)` and a linear term :math:`\pm w_i / 2` (censored),
   and does not raise the error on the samples it fits (up to the floor
   ``LAD_EPS`` and the ridge). Each candidate then has
   its own weights, so a step costs a Gram matrix per candidate (one matrix
   product for all of them); they are fitted on at most ``FIT_SAMPLES`` of
   the node's samples (every :math:`k`-th in index order, the same for
   every feature, :func:`fit_positions`), the errors summed over all.

The score is the objective at feasible coefficients, so it is an upper bound
on the child's leaf cost whenever no coefficient or prediction bound is
active, and the steps bring it close (tests/test_screen.py, a noisy censored
ramp; figures in docs/greedy.md). The ranking runs with one BLAS thread
(:func:`_one_blas_thread`); its cost, and that of whole fits, is measured in
docs/scaling.md ("Screening the candidate splits"). With wide bases most of it
is linear algebra on ``K x K`` Gram matrices: the prefix sums run in place
(:func:`_prefix_sums`), the ridge solves by Cholesky factors
(:func:`_ridge_solve`) and the steps' Grams as symmetric rank updates
(:func:`_batched_fits`), about half the time of the plain numpy forms at 231
functions (docs/default_fit.md, last section).

Neither proxy decides anything by itself: the screened candidates are scored
exactly by the leaf LPs, and, if none of them improves on the node's leaf,
the next ones in widening rounds, so screening only chooses the order in
which they are looked at. Both depend on the data alone, so the result stays
deterministic.
"""

from __future__ import annotations

import numpy as np

__all__ = ["split_scores", "lad_split_scores", "rank_splits", "fit_positions", "RIDGE", "LAD_STEPS",
           "LAD_EPS", "FIT_SAMPLES"]

RIDGE = 1e-9
"""Ridge of the proxy, relative to the mean diagonal of the node's Gram matrix."""

LAD_STEPS = 4
"""Majorize-minimize steps that re-rank the head of the ranking (:func:`rank_splits`)."""

LAD_EPS = 1e-6
"""Floor of a residual in the majorizer's weights, relative to the node's largest target."""

FIT_SAMPLES = 1000
"""Most samples of a node the majorize-minimize steps fit on
(:func:`fit_positions`); the errors are summed over all of them."""


def _sse(A, b, c, ridge):
    """``c - sum_o b_o' (A + ridge I)^{-1} b_o`` for stacked ``A`` (m, K, K), ``b`` (m, K, O)."""
    K = A.shape[-1]
    eye = np.eye(K) * ridge
    sol = np.linalg.solve(A + eye, b)
    return c - np.einsum("mko,mko->mo", b, sol)


def split_scores(Phi, Y, weight, output_weight, rows, n_left):
    """Proxy scores ``q(L_j) + q(R_j)`` of the candidate splits of one feature.

    Parameters
    ----------
    Phi : ndarray of shape (n_samples, n_basis)
    Y : ndarray of shape (n_samples, n_outputs)
    weight : ndarray of shape (n_samples,)
        Sample weights.
    output_weight : ndarray of shape (n_outputs,)
    rows : ndarray of int
        The node's samples in the feature's order.
    n_left : ndarray of int, increasing
        Left-set sizes of the candidates (the left set is ``rows[:n_left[j]]``).

    Returns
    -------
    scores : ndarray of shape (len(n_left),)
        Lower is better.
    """
    P = Phi[rows]
    W = weight[rows]
    T = Y[rows]
    cuts = np.concatenate([[0], np.asarray(n_left, dtype=np.int64), [len(rows)]])
    # Per-block sums between consecutive cuts, then prefix sums over blocks.
    blocks_A, blocks_b, blocks_c = [], [], []
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        Pw = P[lo:hi] * W[lo:hi, None]
        blocks_A.append(Pw.T @ P[lo:hi])
        blocks_b.append(Pw.T @ T[lo:hi])
        blocks_c.append(W[lo:hi] @ T[lo:hi] ** 2)
    A = np.cumsum(np.stack(blocks_A), axis=0)
    b = np.cumsum(np.stack(blocks_b), axis=0)
    c = np.cumsum(np.stack(blocks_c), axis=0)
    total_A, total_b, total_c = A[-1], b[-1], c[-1]
    # Prefix j + 1 (blocks 0..j) is the left set of candidate j.
    left_A, left_b, left_c = A[:-1], b[:-1], c[:-1]
    right_A, right_b, right_c = total_A - left_A, total_b - left_b, total_c - left_c
    ridge = RIDGE * max(float(np.trace(total_A)) / max(total_A.shape[0], 1), 1e-300)
    sse = _sse(left_A, left_b, left_c, ridge) + _sse(right_A, right_b, right_c, ridge)
    return sse @ np.asarray(output_weight, dtype=np.float64)


def _prefix_sums(blocks):
    """``np.cumsum(np.stack(blocks), axis=0)``: the same additions in the same order, in
    place (numpy's cumsum along the first axis of an ``(m, O, K, K)`` stack walks it with
    a long stride, a third of the proxy's time at 231 basis functions)."""
    out = np.stack(blocks)
    for i in range(1, len(out)):
        np.add(out[i - 1], out[i], out=out[i])
    return out


def _ridge_solve(A, b, rho, upper_only=False):
    """``(A_m + rho_m I)^{-1} b_m`` for Gram matrices ``A`` (..., K, K) and ``b`` (..., K).

    By a Cholesky factor of each (a Gram plus a positive ridge is positive definite:
    about a third less work than the LU of ``np.linalg.solve``), which reads the upper
    triangle only (``upper_only``: the lower one need not be filled); by the LU of the
    symmetric matrix where a factorization fails numerically.
    """
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    K = A.shape[-1]
    flat_A, flat_b = A.reshape(-1, K, K), b.reshape(-1, K)
    flat_rho = np.broadcast_to(rho, A.shape[:-2]).reshape(-1)
    out = np.empty(flat_b.shape)
    diagonal = np.arange(K)
    for i in range(flat_A.shape[0]):
        M = flat_A[i].copy()
        M[diagonal, diagonal] += flat_rho[i]
        try:
            out[i] = cho_solve(cho_factor(M, lower=False, overwrite_a=True, check_finite=False),
                               flat_b[i], check_finite=False)
        except LinAlgError:
            M = flat_A[i].copy()
            if upper_only:
                M = np.triu(M) + np.triu(M, 1).T
            M[diagonal, diagonal] += flat_rho[i]
            out[i] = np.linalg.solve(M, flat_b[i])
    return out.reshape(b.shape)


def _prefix_fits(P, a, T, n_left):
    """Left and right weighted least-squares coefficients of every candidate, by prefix sums.

    ``a`` (n, O): the weight of each sample and output; returns two arrays
    ``(m, K, O)``. The ridge is ``RIDGE`` times each set's mean Gram diagonal.
    """
    K = P.shape[1]
    cuts = np.concatenate([[0], np.asarray(n_left, dtype=np.int64), [len(P)]])
    blocks_A, blocks_b = [], []
    for lo, hi in zip(cuts[:-1], cuts[1:], strict=True):
        # (O, K, K) and (O, K): one Gram per output, its weights being the output's
        Pa = P[lo:hi].T[None, :, :] * a[lo:hi].T[:, None, :]
        blocks_A.append(Pa @ P[lo:hi])
        blocks_b.append(np.einsum("okn,no->ok", Pa, T[lo:hi]))
    A, b = _prefix_sums(blocks_A), _prefix_sums(blocks_b)
    out = []
    for A_s, b_s in ((A[:-1], b[:-1]), (A[-1] - A[:-1], b[-1] - b[:-1])):
        rho = RIDGE * np.maximum(np.trace(A_s, axis1=2, axis2=3) / max(K, 1), 1e-300)
        coef = _ridge_solve(A_s, b_s, rho)
        out.append(np.transpose(coef, (0, 2, 1)))
    return out


def _batched_fits(P, a, z, ridge_rel):
    """``(A_m + rho_m I)^{-1} b_m`` for ``A_m = sum_i a_mi phi_i phi_i'``, ``b_m = sum_i z_mi phi_i``."""
    from scipy.linalg.blas import dsyrk

    K = P.shape[1]
    # One Gram per candidate, P' diag(a_m) P, as a symmetric rank-n update of
    # sqrt(a_m) P (its upper triangle: half the flops of a matrix product),
    # without the (n, K^2) row products (1000 x 231^2 doubles, 0.4 GB, for the
    # degree-2 basis of 20 features). The weights a are nonnegative.
    root = np.sqrt(a)
    A = np.empty((a.shape[0], K, K))
    for m in range(a.shape[0]):
        A[m] = dsyrk(1.0, np.ascontiguousarray(root[m][:, None] * P).T, trans=0, lower=0)
    rho = ridge_rel * np.maximum(np.trace(A, axis1=1, axis2=2) / max(K, 1), 1e-300)
    return _ridge_solve(A, z @ P, rho, upper_only=True)


def lad_split_scores(Phi, Y, weight, output_weight, coef_penalty, rows, n_left, censored=None,
                     steps=0, fit_rows=None):
    """Absolute-error proxy scores ``u(L_j) + u(R_j)`` of the candidate splits of one feature.

    Each child's coefficients are the weighted least-squares fit of its
    two-sided samples (all of them where it has fewer than ``n_basis``), by
    prefix sums as in :func:`split_scores`; ``steps`` majorize-minimize steps
    on the leaf LP's error follow (module docstring), fitted on the node's
    samples ``fit_rows``. The score of a child is the leaf LP's objective at
    its coefficients (the better of the start and the last step), on all its
    samples: the weighted absolute error, one-sided where ``censored``, plus
    the coefficient penalty; an upper bound on its leaf cost when no
    coefficient or prediction bound is active.

    Parameters
    ----------
    Phi, Y, weight, output_weight, rows, n_left
        As for :func:`split_scores`.
    coef_penalty : ndarray of shape (n_basis,)
    censored : ndarray of int8, shape (n_samples, n_outputs), or None
        :func:`~sktree_symbolic._leaf.censored_targets`.
    steps : int, default=0
        Majorize-minimize steps (each costs a Gram matrix per candidate and child).
    fit_rows : ndarray of int or None, default=None
        ``steps > 0`` only: positions into ``rows`` of the samples the steps
        fit on, increasing (:func:`fit_positions`); ``None``: all of them.

    Returns
    -------
    scores : ndarray of shape (len(n_left),)
        Lower is better.
    """
    n_left = np.asarray(n_left, dtype=np.int64)
    m = n_left.size
    P, W, T = Phi[rows], weight[rows], Y[rows]
    K = P.shape[1]
    side = (np.zeros(T.shape, dtype=np.int8) if censored is None
            else np.asarray(censored, dtype=np.int8)[rows])
    # A target at a clip bound only says on which side of it the law lies: the start
    # fits the two-sided ones, or all of a child with too few of them.
    two_sided = W[:, None] * (side == 0)
    fits = [_prefix_fits(P, two_sided, T, n_left)]
    # Without censored samples both starts are the same fit.
    fits.append(_prefix_fits(P, np.broadcast_to(W[:, None], T.shape), T, n_left) if side.any()
                else fits[0])
    count = np.vstack([np.zeros((1, T.shape[1]), dtype=np.int64), np.cumsum(side == 0, axis=0)])
    few_left = count[n_left] < K  # (m, O)
    few_right = count[-1][None, :] - count[n_left] < K
    coef_left = np.where(few_left[:, None, :], fits[1][0], fits[0][0])  # (m, K, O)
    coef_right = np.where(few_right[:, None, :], fits[1][1], fits[0][1])
    pos = np.arange(len(rows))
    in_left = pos[None, :] < n_left[:, None]  # (m, n)
    penalty = np.asarray(coef_penalty, dtype=np.float64)
    if steps > 0:
        fit = pos if fit_rows is None else np.asarray(fit_rows, dtype=np.int64)
        Pf, Wf = P[fit], W[fit]
        eps = LAD_EPS * max(float(np.abs(T).max()) if T.size else 0.0, 1e-300)
        left_fit = in_left[:, fit]
    def objective(coef, member, o):
        R = T[:, o][None, :] - coef @ P.T  # (m, n)
        side_o = side[:, o][None, :]
        err = np.where(side_o == 1, np.maximum(R, 0.0),
                       np.where(side_o == -1, np.maximum(-R, 0.0), np.abs(R)))
        return (err * member) @ W + np.abs(coef) @ penalty

    scores = np.zeros(m)
    for o, omega in enumerate(np.asarray(output_weight, dtype=np.float64)):
        for coef, member in ((coef_left[:, :, o], in_left), (coef_right[:, :, o], ~in_left)):
            value = objective(coef, member, o)
            if steps > 0:
                y, s = T[fit, o], side[fit, o].astype(np.float64)
                w = Wf[None, :] * (left_fit if member is in_left else ~left_fit)
                for _ in range(steps):
                    # |r| <= r^2 / (2 e) + e / 2 at e = |r0|; max(+-r, 0) = (|r| +- r) / 2.
                    e = np.maximum(np.abs(y[None, :] - coef @ Pf.T), eps)
                    q = np.where(s == 0, 1.0, 0.5)[None, :] / e
                    coef = _batched_fits(Pf, w * q, w * (q * y[None, :] + 0.5 * s[None, :]), RIDGE)
                # Both are the objective at some coefficients, so the smaller is still an
                # upper bound; it keeps the start where the subsample fits a small child badly.
                value = np.minimum(value, objective(coef, member, o))
            scores += omega * value
    return scores


def fit_positions(rows, node_rows, limit=None):
    """Positions into ``rows`` of the node's fitting subsample (:data:`FIT_SAMPLES`).

    ``node_rows``: the node's samples in index order; every ``k``-th of them
    is kept (``k`` the smallest stride leaving at most ``limit`` samples), so
    that every feature's candidates are fitted on the same samples. ``None``
    when all are kept.
    """
    limit = FIT_SAMPLES if limit is None else int(limit)
    if len(node_rows) <= limit:
        return None
    stride = -(-len(node_rows) // limit)
    keep = np.zeros(int(max(node_rows.max(), rows.max())) + 1, dtype=bool)
    keep[node_rows[::stride]] = True
    return np.flatnonzero(keep[rows])


def rank_splits(leaf_problem, candidates, node_rows, head):
    """The candidate splits of a node, best first by the absolute-error proxy: ``[(index, j)]``.

    ``candidates``: ``[(rows, n_left)]``, one entry per feature (``index``),
    ``j`` indexing its ``n_left``. All are scored by :func:`lad_split_scores`
    without steps; the ``head`` best are then scored again after
    :data:`LAD_STEPS` steps, fitted on the node's :func:`fit_positions`, and
    re-ranked among themselves. Ties go to the lower ``index``, then ``j``.
    """
    with _one_blas_thread():
        return _rank(leaf_problem, candidates, node_rows, head)


_CONTROLLER = []


def _one_blas_thread():
    """A context with one BLAS thread.

    The proxy's products are small (tens of columns): on busy cores more
    BLAS threads cost several times the CPU time and no less wall time
    (docs/scaling.md, "Screening the candidate splits").
    """
    if not _CONTROLLER:
        from threadpoolctl import ThreadpoolController

        _CONTROLLER.append(ThreadpoolController())
    return _CONTROLLER[0].limit(limits=1, user_api="blas")


def _rank(lp, candidates, node_rows, head):
    ranked = []
    for index, (rows, n_left) in enumerate(candidates):
        scores = lad_split_scores(lp.Phi, lp.Y, lp.sample_weight, lp.output_weight, lp.coef_penalty,
                                  rows, n_left, lp.censored)
        ranked += [(float(v), index, j) for j, v in enumerate(scores)]
    ranked.sort()
    top, rest = ranked[:head], ranked[head:]
    if LAD_STEPS > 0 and top:
        rescored = []
        for index, (rows, n_left) in enumerate(candidates):
            js = np.array(sorted(j for _, i, j in top if i == index), dtype=np.int64)
            if js.size:
                scores = lad_split_scores(lp.Phi, lp.Y, lp.sample_weight, lp.output_weight,
                                          lp.coef_penalty, rows, n_left[js], lp.censored,
                                          steps=LAD_STEPS, fit_rows=fit_positions(rows, node_rows))
                rescored += [(float(v), index, int(j)) for j, v in zip(js, scores, strict=True)]
        top = sorted(rescored)
    return [(index, j) for _, index, j in top + rest]
