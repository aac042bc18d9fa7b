"""Polytopes ``{x : H x <= h}`` and the few operations the certificates need.

Every operation that decides something (emptiness, a bound, redundancy) is an
LP solved by HiGHS. Vertices, volumes and minimal descriptions of
low-dimensional polytopes (the states of the plants here) come from qhull
through :mod:`scipy.spatial`.
"""

from __future__ import annotations

import numpy as np

from ._highs import Program, solve_program

__all__ = ["Polytope"]


def _empty(n):
    """An empty polytope in R^n (``x_0 <= -1`` and ``x_0 >= 1``)."""
    e = np.zeros((1, n))
    e[0, 0] = 1.0
    return Polytope(np.vstack([e, -e]), [-1.0, -1.0])


class Polytope:
    """The closed polyhedron ``{x : H x <= h}`` (bounded where the methods say so).

    Parameters
    ----------
    H : array-like of shape (m, n)
        Facet normals, one row per inequality.
    h : array-like of shape (m,)
        Offsets.

    Examples
    --------
    >>> from sktree_symbolic.verify import Polytope
    >>> box = Polytope.from_box([(0, 1), (0, 2)])
    >>> box.contains([0.5, 2.0]), box.volume()
    (True, 2.0)
    """

    def __init__(self, H, h):
        H = np.atleast_2d(np.asarray(H, dtype=np.float64))
        h = np.asarray(h, dtype=np.float64).reshape(-1)
        if H.shape[0] != h.size:
            raise ValueError(f"Polytope: H has {H.shape[0]} rows, h has {h.size} entries.")
        if not (np.all(np.isfinite(H)) and np.all(np.isfinite(h))):
            raise ValueError("Polytope: H and h must be finite (leave out an open side).")
        self.H, self.h = H, h

    @classmethod
    def from_box(cls, bounds):
        """The box ``lo_i <= x_i <= hi_i`` from ``[(lo, hi), ...]`` (finite bounds)."""
        b = np.asarray(bounds, dtype=np.float64).reshape(-1, 2)
        if not np.all(np.isfinite(b)) or np.any(b[:, 0] > b[:, 1]):
            raise ValueError(f"Polytope.from_box: bounds must be finite pairs lo <= hi; got {b.tolist()}.")
        n = b.shape[0]
        eye = np.eye(n)
        return cls(np.vstack([eye, -eye]), np.concatenate([b[:, 1], -b[:, 0]]))

    @property
    def n(self):
        """Dimension of the space."""
        return self.H.shape[1]

    def __repr__(self):
        return f"Polytope({self.H.shape[0]} inequalities in R^{self.n})"

    def contains(self, x, tol=1e-9):
        """Whether ``H x <= h + tol`` (``tol`` scaled by each row's norm)."""
        x = np.asarray(x, dtype=np.float64)
        return bool(np.all(self.H @ x <= self.h + tol * np.maximum(np.linalg.norm(self.H, axis=1), 1.0)))

    def cleaned(self, tol=1e-12):
        """Without the rows ``0 x <= h`` that round-off leaves (``|H_i|`` at most ``tol (1 + |h_i|)``).

        Such a row with ``h_i >= -tol`` holds everywhere and is dropped; one with
        ``h_i < -tol`` makes the polytope empty and is kept.
        """
        norms = np.linalg.norm(self.H, axis=1)
        null = norms <= tol * (1.0 + np.abs(self.h))
        drop = null & (self.h >= -tol)
        return Polytope(self.H[~drop].reshape(-1, self.n), self.h[~drop])

    def intersect(self, other):
        """The intersection, as one list of inequalities."""
        return Polytope(np.vstack([self.H, other.H]), np.concatenate([self.h, other.h]))

    def support(self, direction):
        """``max d'x`` over the polytope and a maximiser (LP); ``(-inf, None)`` when empty."""
        sol = solve_program(Program(np.asarray(direction, float), self.H, self.h, maximize=True))
        if sol.status == "infeasible":
            return -np.inf, None
        if not sol.optimal:
            raise ValueError(f"Polytope.support: the LP ended {sol.status!r}; the polytope is not bounded "
                             "in that direction.")
        return sol.value, sol.x

    def bounding_box(self):
        """``(n, 2)`` array of the exact coordinate ranges (2n LPs)."""
        out = np.empty((self.n, 2))
        for i in range(self.n):
            e = np.zeros(self.n)
            e[i] = 1.0
            out[i, 1] = self.support(e)[0]
            out[i, 0] = -self.support(-e)[0]
        return out

    def chebyshev(self):
        """Centre and radius of the largest ball inside (LP); radius ``-inf`` when empty.

        The radius is capped at 1e9 for an unbounded polyhedron.
        """
        norms = np.linalg.norm(self.H, axis=1)
        c = np.zeros(self.n + 1)
        c[-1] = 1.0
        A = np.hstack([self.H, norms[:, None]])
        lb = np.concatenate([np.full(self.n, -np.inf), [0.0]])
        ub = np.concatenate([np.full(self.n, np.inf), [1e9]])
        sol = solve_program(Program(c, A, self.h, lb=lb, ub=ub, maximize=True))
        if not sol.optimal:
            return None, -np.inf
        return sol.x[:-1], float(sol.x[-1])

    def is_empty(self):
        """Whether no point satisfies the inequalities (to HiGHS's 1e-9 feasibility tolerance)."""
        sol = solve_program(Program(np.zeros(self.n), self.H, self.h))
        return sol.status == "infeasible"

    def vertices(self):
        """The vertices of a bounded, full-dimensional polytope (qhull); an empty array otherwise."""
        from scipy.spatial import HalfspaceIntersection

        centre, radius = self.chebyshev()
        if centre is None or radius <= 1e-12:
            return np.zeros((0, self.n))
        if self.n == 1:
            a = self.H[:, 0]
            hi = np.min(self.h[a > 0] / a[a > 0])
            lo = np.max(self.h[a < 0] / a[a < 0])
            return np.array([[lo], [hi]])
        hs = HalfspaceIntersection(np.hstack([self.H, -self.h[:, None]]), centre)
        pts = hs.intersections
        # qhull repeats a vertex where more than n facets meet
        keep = []
        for p in pts:
            if not any(np.allclose(p, q, rtol=1e-12, atol=1e-12) for q in keep):
                keep.append(p)
        return np.array(keep)

    def volume(self):
        """Volume (area in 2-D) of a bounded polytope; 0 when not full-dimensional."""
        from scipy.spatial import ConvexHull

        V = self.vertices()
        if len(V) <= self.n:
            return 0.0
        if self.n == 1:
            return float(V.max() - V.min())
        return float(ConvexHull(V).volume)

    def minimal(self, tol=1e-9):
        """The same polytope without redundant inequalities (one LP per inequality).

        Row ``i`` is redundant when ``max H_i x`` over the other rows (with row
        ``i`` relaxed by 1) stays within ``tol`` (scaled by the row's norm) of
        ``h_i``. Duplicated rows keep one copy. Rows are normalised, after
        :meth:`cleaned` has dropped those that round-off has made null.
        """
        P = self.cleaned()  # a null row would be blown up by the normalisation below
        norms = np.linalg.norm(P.H, axis=1)
        keep = norms > 0
        if np.any(~keep & (P.h < 0)):
            return _empty(self.n)
        H, h = P.H[keep] / norms[keep, None], P.h[keep] / norms[keep]
        active = np.ones(len(h), dtype=bool)
        for i in range(len(h)):
            active[i] = False
            rows = np.flatnonzero(active)
            A = np.vstack([H[rows], H[i]])
            b = np.concatenate([h[rows], [h[i] + 1.0]])
            sol = solve_program(Program(H[i], A, b, maximize=True))
            if sol.status == "infeasible":
                return _empty(self.n)
            active[i] = not (sol.optimal and sol.value <= h[i] + tol)
        return Polytope(H[active], h[active])

    def scaled(self, factor, centre=None):
        """``centre + factor (P - centre)`` for ``factor > 0`` (centre default: the origin)."""
        c = np.zeros(self.n) if centre is None else np.asarray(centre, float)
        return Polytope(self.H, factor * (self.h - self.H @ c) + self.H @ c)
