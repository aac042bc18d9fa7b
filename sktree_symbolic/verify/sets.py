"""Invariant sets of linear maps under polytopic constraints, by LPs."""

from __future__ import annotations

import numpy as np

from .polytope import Polytope

__all__ = ["max_invariant_set"]


def max_invariant_set(A, constraints, max_steps=200, tol=1e-9):
    """The maximal positively invariant set of ``x+ = A x`` within ``constraints``.

    The standard algorithm (Gilbert and Tan, "Linear systems with state and
    control constraints: the theory and application of maximal output
    admissible sets", IEEE TAC 1991): ``O_k = {x : H A^j x <= h, j = 0..k}``
    grows until every row of step ``k + 1`` is redundant over ``O_k`` (one LP
    per row: its maximum over ``O_k`` is at most its offset); then ``O_k`` is
    the maximal invariant set, returned without redundant rows. The loop ends
    for an asymptotically stable ``A`` and a bounded constraint set with the
    origin in its interior.

    Parameters
    ----------
    A : array-like of shape (n, n)
    constraints : Polytope
        ``{x : H x <= h}``, in the coordinates of ``A``.
    max_steps : int, default=200
        Largest ``k`` tried.
    tol : float, default=1e-9
        Redundancy tolerance of the LPs (relative to each row's norm).

    Returns
    -------
    O : Polytope

    Raises
    ------
    ValueError
        If ``A`` is not asymptotically stable, or the set is not determined
        within ``max_steps`` steps.
    """
    A = np.asarray(A, dtype=np.float64)
    if np.max(np.abs(np.linalg.eigvals(A))) >= 1:
        raise ValueError("max_invariant_set: A is not asymptotically stable (spectral radius >= 1).")
    H, h = constraints.H, constraints.h
    if np.any(h <= 0):
        raise ValueError("max_invariant_set: the origin must lie in the interior of the constraints.")
    rows_H, rows_h = [H], [h]
    Ak = np.eye(A.shape[0])
    for _ in range(max_steps):
        Ak = A @ Ak
        current = Polytope(np.vstack(rows_H), np.concatenate(rows_h))
        new = H @ Ak
        redundant = True
        for r, b in zip(new, h, strict=True):
            value, _ = current.support(r)
            if value > b + tol * max(1.0, np.linalg.norm(r)):
                redundant = False
                break
        if redundant:
            return current.minimal()
        rows_H.append(new)
        rows_h.append(h)
    raise ValueError(f"max_invariant_set: not determined within {max_steps} steps.")
