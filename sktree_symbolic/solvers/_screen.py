r"""Cheap screening of candidate splits by proxies of the leaf LPs.

A leaf LP on :math:`n` samples costs about :math:`n` times more than on one
(0.5 s at 10^4 samples and 66 basis functions on this 2-core machine), so
scoring every candidate split of a large node by two leaf LPs costs minutes.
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
among the screened ones (issue 28: a quadcopter's thrust law stayed a single
leaf). Greedy ranks its axis splits by this proxy instead. For each child
(left and right of every candidate, each output):

1. coefficients :math:`c^0` of the weighted least-squares fit of the child's
   *two-sided* samples (all of them if it has fewer than :math:`K`): a
   target at a clip bound only says on which side of it the law lies;
2. ``LAD_STEPS`` majorize-minimize steps on the leaf LP's error: with
   :math:`e_i = \max(|r_i|, \epsilon)` at the current residuals,
   :math:`|r| \le r^2 / (2 e) + e / 2` and :math:`\max(\pm r, 0) = (|r| \pm
   r) / 2`, so each step is a weighted least-squares fit with weights
   :math:`w_i / e_i` (two-sided) or :math:`w_i / (2 e_i)` and a linear term
   :math:`\pm w_i / 2` (censored), and never raises the error;
3. the child's score is the leaf LP's objective at those coefficients, on
   all its samples: :math:`\sum_i w_i \rho_i(y_i - \phi_i c) + \lambda_m
   \lVert c \rVert_1` with :math:`\rho_i` one-sided where censored, weighted
   by :math:`\omega_o` over the outputs.

The score is the objective at feasible coefficients, so it is an upper bound
on the child's leaf cost whenever no coefficient or prediction bound is
active, and a few steps bring it close (tests/test_screen.py, a noisy
censored ramp: 2.1 % above the leaf LPs with no step, 0.55 % after the
default 4, 0.05 % after 40). Each candidate has its own weights, so the
prefix sums do not apply: a step costs :math:`O(n K^2)` *per candidate*. The
coefficients are therefore fitted on at most ``FIT_SAMPLES`` of the node's
samples (every :math:`k`-th in index order, the same for every feature,
:func:`fit_positions`), and the errors summed over all of them; a node of
:math:`p` features and ``max_thresholds`` :math:`T` costs :math:`O(p T
\min(n, F) K^2 (1 + s))` for the fits (:math:`F` = ``FIT_SAMPLES``,
:math:`s` = ``LAD_STEPS``) and :math:`O(p T n K)` for the errors. Measured
costs are in docs/scaling.md ("Screening the candidate splits").

Neither proxy decides anything by itself: the screened candidates are scored
exactly by the leaf LPs, and, if none of them improves on the node's leaf,
the next ones in widening rounds, so screening only chooses the order in
which they are looked at. Both depend on the data alone, so the result stays
deterministic.
"""

from __future__ import annotations

import numpy as np

__all__ = ["split_scores", "lad_split_scores", "fit_positions", "RIDGE", "LAD_STEPS", "LAD_EPS",
           "FIT_SAMPLES"]

RIDGE = 1e-9
"""Ridge of the proxy, relative to the mean diagonal of the node's Gram matrix."""

LAD_STEPS = 4
"""Majorize-minimize steps of :func:`lad_split_scores` after the least-squares start."""

LAD_EPS = 1e-6
"""Floor of a residual in the majorizer's weights, relative to the node's largest target."""

FIT_SAMPLES = 2000
"""Most samples of a node the absolute-error proxy fits its coefficients on
(:func:`fit_positions`); its errors are summed over all of them."""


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


def _weighted_fits(P, a, z, ridge_rel):
    """Coefficients ``c_m = (A_m + rho_m I)^{-1} b_m`` of stacked weighted least squares.

    ``A_m = sum_i a_mi phi_i phi_i'``, ``b_m = sum_i z_mi phi_i`` for ``P`` (n, K) and
    ``a``, ``z`` (m, n); ``rho_m`` is ``ridge_rel`` times the mean diagonal of ``A_m``.
    """
    K = P.shape[1]
    A = (P.T[None, :, :] * a[:, None, :]) @ P
    b = z @ P
    rho = ridge_rel * np.maximum(np.trace(A, axis1=1, axis2=2) / max(K, 1), 1e-300)
    return np.linalg.solve(A + rho[:, None, None] * np.eye(K), b[:, :, None])[:, :, 0]


def lad_split_scores(Phi, Y, weight, output_weight, coef_penalty, rows, n_left, censored=None,
                     steps=None, fit_rows=None):
    """Absolute-error proxy scores ``u(L_j) + u(R_j)`` of the candidate splits of one feature.

    Each child's coefficients start from its weighted least-squares fit and
    take ``steps`` majorize-minimize steps on the leaf LP's error (module
    docstring), fitted on the node's samples ``fit_rows``; the score of a
    child is the leaf LP's objective at those coefficients, on all its
    samples: its (one-sided where ``censored``) weighted absolute error plus
    the coefficient penalty, an upper bound on its leaf cost when no
    coefficient or prediction bound is active.

    Parameters
    ----------
    Phi, Y, weight, output_weight, rows, n_left
        As for :func:`split_scores`.
    coef_penalty : ndarray of shape (n_basis,)
    censored : ndarray of int8, shape (n_samples, n_outputs), or None
        :func:`~sktree_symbolic._leaf.censored_targets`.
    steps : int or None, default=None
        Majorize-minimize steps; ``None``: :data:`LAD_STEPS`.
    fit_rows : ndarray of int or None, default=None
        Positions into ``rows`` of the samples the coefficients are fitted
        on, increasing; ``None``: all of them.

    Returns
    -------
    scores : ndarray of shape (len(n_left),)
        Lower is better.
    """
    steps = LAD_STEPS if steps is None else int(steps)
    n_left = np.asarray(n_left, dtype=np.int64)
    m = n_left.size
    P, W, T = Phi[rows], weight[rows], Y[rows]
    side = (np.zeros(T.shape, dtype=np.int8) if censored is None
            else np.asarray(censored, dtype=np.int8)[rows])
    pos = np.arange(len(rows))
    fit = pos if fit_rows is None else np.asarray(fit_rows, dtype=np.int64)
    Pf, Wf = P[fit], W[fit]
    scale = max(float(np.abs(T).max()) if T.size else 0.0, 1e-300)
    eps = LAD_EPS * scale
    penalty = np.asarray(coef_penalty, dtype=np.float64)
    in_left_fit = fit[None, :] < n_left[:, None]  # (m, n_fit)
    in_left = pos[None, :] < n_left[:, None]  # (m, n)
    scores = np.zeros(m)
    for o, omega in enumerate(np.asarray(output_weight, dtype=np.float64)):
        y, s = T[fit, o], side[fit, o].astype(np.float64)
        for member, member_all in ((in_left_fit, in_left), (~in_left_fit, ~in_left)):
            w = Wf[None, :] * member
            # Start from the least-squares fit of the two-sided samples: a target at a
            # clip bound says only on which side of it the law lies.
            two_sided = w * (s == 0)[None, :]
            few = np.count_nonzero(two_sided, axis=1) < Pf.shape[1]
            start = np.where(few[:, None], w, two_sided)
            coef = _weighted_fits(Pf, start, start * y[None, :], RIDGE)
            for _ in range(steps):
                # |r| <= r^2 / (2 e) + e / 2 at e = |r0|; max(+-r, 0) = (|r| +- r) / 2.
                e = np.maximum(np.abs(y[None, :] - coef @ Pf.T), eps)
                q = np.where(s == 0, 1.0, 0.5)[None, :] / e
                coef = _weighted_fits(Pf, w * q, w * (q * y[None, :] + 0.5 * s[None, :]), RIDGE)
            R = T[:, o][None, :] - coef @ P.T  # (m, n)
            side_o = side[:, o][None, :]
            err = np.where(side_o == 1, np.maximum(R, 0.0),
                           np.where(side_o == -1, np.maximum(-R, 0.0), np.abs(R)))
            scores += omega * (np.sum(err * W[None, :] * member_all, axis=1) + np.abs(coef) @ penalty)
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
