r"""Cheap screening of candidate splits by weighted least squares.

A leaf LP on :math:`n` samples costs about :math:`n` times more than on one
(0.5 s at 10^4 samples and 66 basis functions on this 2-core machine), so
scoring every candidate split of a large node by two leaf LPs costs minutes.
Screening ranks the candidates by a proxy that costs one pass over the data
per feature and then lets the leaf LPs score only the best few.

The proxy of a sample set :math:`S` is the weighted least-squares error of
its best expression,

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
per feature for all its candidates. The proxy is not the L1 objective (no
penalty, no bounds) and decides nothing by itself: the screened candidates
are scored exactly by the leaf LPs as before, so screening only chooses which
ones are looked at. It depends on the data alone, so the result stays
deterministic.
"""

from __future__ import annotations

import numpy as np

__all__ = ["split_scores", "RIDGE"]

RIDGE = 1e-9
"""Ridge of the proxy, relative to the mean diagonal of the node's Gram matrix."""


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
