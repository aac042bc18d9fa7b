"""The explicit solution of a linear MPC: its critical regions, each with an affine law.

The MPC's QP (:class:`~sktree_symbolic.verify.LinearMPC`), ``min 0.5 V'HV +
(F'x + f)'V`` s.t. ``G V <= w + E x`` with ``H`` positive definite, has one
minimiser ``V*(x)`` at every feasible ``x``. For a set ``S`` of rows with
linearly independent ``G_S``, the equality-constrained problem with rows
``S`` tight has the affine solution ``(V_S(x), lambda_S(x))`` of the KKT
system ``[H G_S'; G_S 0] [V; lambda] = [-(F'x + f); w_S + E_S x]``; its
*critical region* is the closed polytope

    CR(S) = {x in X : G V_S(x) <= w + E x,  lambda_S(x) >= 0},

on which ``V*(x) = V_S(x)`` (the KKT conditions hold, and they are sufficient
for a convex QP).

Why the regions cover the feasible set. At a feasible ``x`` the KKT
multipliers exist (the constraints are linear) and form a polyhedron in the
nonnegative orthant, which has a vertex; the support ``S`` of a vertex has
linearly independent rows ``G_S`` (a basic solution), so ``x`` lies in
``CR(S)``. Hence the feasible set is the union of ``CR(S)`` over the finitely
many independent ``S``, and no bound on the multipliers is used anywhere (the
multiplier *set* is unbounded on the feasible set's boundary, a vertex is not).

How they are found (:func:`explicit_mpc`): starting from the feasible set
(:meth:`LinearMPC.feasible_set`), the part not yet covered is kept as a list
of polytopes; a point deep inside one of them (its Chebyshev centre, moved at
random within half the radius) is solved by HiGHS's QP, the vertex multiplier
is found by an LP over the active rows, and its region is subtracted from the
uncovered pieces (``P minus CR`` is the union of ``P`` cut by each facet of
``CR`` reversed in turn). The loop ends when no uncovered piece holds a ball
of radius ``cover_tol`` times the feasible set's diameter: the rest is the
slivers that floating point leaves along shared facets.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._highs import Deadline, Program, solve_program
from .law import Piece
from .polytope import Polytope

__all__ = ["CriticalRegion", "ExplicitMPC", "explicit_mpc"]


@dataclass
class CriticalRegion:
    """A critical region: ``V*(x) = Vx x + V0``, multipliers ``lambda_S(x) = Lx x + L0`` on ``region``."""

    active: tuple
    region: Polytope
    Vx: np.ndarray
    V0: np.ndarray
    Lx: np.ndarray
    L0: np.ndarray


@dataclass
class ExplicitMPC:
    """The critical regions of a :class:`~sktree_symbolic.verify.LinearMPC` over a domain.

    Attributes
    ----------
    mpc : LinearMPC
    domain : Polytope
        The feasible set (within the requested region) the regions cover.
    regions : list of CriticalRegion
    max_uncovered_radius : float
        The largest Chebyshev radius of an uncovered piece that was left
        (a floating-point sliver; 0 when none).
    seconds : float
    """

    mpc: object
    domain: Polytope
    regions: list = field(default_factory=list)
    max_uncovered_radius: float = 0.0
    seconds: float = 0.0

    def pieces(self):
        """The regions as :class:`~sktree_symbolic.verify.law.Piece` of the law ``u_MPC(x) = C x + d``."""
        m = self.mpc.n_inputs
        return [Piece(r.region, r.Vx[:m], self.mpc.u_ref + r.V0[:m], ("mpc", r.active)) for r in self.regions]

    def region_of(self, x, tol=1e-9):
        """The first region containing ``x`` (within ``tol``), or ``None``."""
        for r in self.regions:
            if r.region.contains(x, tol):
                return r
        return None

    def control(self, x):
        """``u_MPC(x)`` from the regions (``ValueError`` outside them)."""
        r = self.region_of(x)
        if r is None:
            raise ValueError(f"ExplicitMPC.control: x = {list(x)} is in no critical region (infeasible?).")
        return self.mpc.u_ref + (r.Vx @ np.asarray(x, float) + r.V0)[:self.mpc.n_inputs]

    def multiplier_bounds(self):
        """``M_i >= lambda_i`` for every row, valid over the domain: the largest ``lambda_{S,i}`` over the
        regions (one LP per region and row of ``S``; 0 for a row in no region's ``S``).

        Proven through the cover: every feasible ``x`` lies in some region, whose
        vertex multiplier is a KKT multiplier at ``x`` bounded by these values.
        """
        M = np.zeros(self.mpc.n_constraints)
        for r in self.regions:
            for j, i in enumerate(r.active):
                value, _ = r.region.support(r.Lx[j])
                M[i] = max(M[i], value + r.L0[j])
        return M


def _region(mpc, S, domain):
    """``CR(S)`` with its affine maps, or ``None`` when ``G_S`` is dependent."""
    H, G, w, E, F, f = mpc.H, mpc.G, mpc.w, mpc.E, mpc.F, mpc.f
    S = np.asarray(S, dtype=np.int64)
    nV, k = H.shape[0], len(S)
    GS = G[S]
    if k and np.linalg.matrix_rank(GS) < k:
        return None
    M = np.block([[H, GS.T], [GS, np.zeros((k, k))]])
    rhs_x = np.vstack([-F.T, E[S]])
    rhs_0 = np.concatenate([-f, w[S]])
    sol_x = np.linalg.solve(M, rhs_x)
    sol_0 = np.linalg.solve(M, rhs_0)
    Vx, V0, Lx, L0 = sol_x[:nV], sol_0[:nV], sol_x[nV:], sol_0[nV:]
    rest = np.setdiff1d(np.arange(G.shape[0]), S)
    Hr = np.vstack([G[rest] @ Vx - E[rest], -Lx, domain.H])
    hr = np.concatenate([w[rest] - G[rest] @ V0, L0, domain.h])
    return CriticalRegion(tuple(int(i) for i in S), Polytope(Hr, hr).cleaned(), Vx, V0, Lx, L0)


def _vertex_support(mpc, x, V, active_tol):
    """The support of a vertex of the multiplier polyhedron at ``(x, V*)``, or ``None``.

    ``V*`` comes from an iterative solver, so ``G_A' lambda = -grad`` over the
    active rows ``A`` holds only to round-off: the LP minimises the residual
    ``|G_A' lambda + grad|_1`` over ``lambda >= 0``; the simplex ends at a basic
    solution, whose nonzero ``lambda`` have independent columns. The region of
    that support is checked to hold ``x`` by the caller.
    """
    slack = mpc.w + mpc.E @ x - mpc.G @ V
    grad = mpc.H @ V + mpc.F.T @ x + mpc.f
    scale = max(1.0, np.abs(mpc.w).max(), np.abs(mpc.E @ x).max())
    A = np.flatnonzero(slack <= active_tol * scale)
    if len(A) == 0:
        return ()
    nV, k = mpc.G.shape[1], len(A)
    c = np.concatenate([np.zeros(k), np.ones(2 * nV)])
    Aeq = np.hstack([mpc.G[A].T, np.eye(nV), -np.eye(nV)])
    sol = solve_program(Program(c, A_eq=Aeq, b_eq=-grad, lb=np.zeros(k + 2 * nV)))
    if not sol.optimal:
        return None
    lam = sol.x[:k]
    return tuple(int(i) for i in A[lam > 1e-9 * max(1.0, lam.max())])


def _difference(P, C, rtol):
    """``P`` minus the interior of ``C``, as closed polytopes with an inscribed ball of radius > rtol."""
    out = []
    H, h = C.H, C.h
    for i in range(len(h)):
        # P, rows j < i of C kept, row i reversed: H_i x >= h_i
        A = np.vstack([P.H, H[:i], -H[i][None]])
        b = np.concatenate([P.h, h[:i], [-h[i]]])
        piece = Polytope(A, b)
        _, r = piece.chebyshev()
        if r > rtol:
            out.append(piece)
    return out


def explicit_mpc(mpc, region=None, *, cover_tol=1e-8, time_limit=None, seed=0):
    """The critical regions of ``mpc`` covering its feasible set (within ``region``).

    Parameters
    ----------
    mpc : LinearMPC
    region : Polytope, optional
        Only the feasible states in this polytope are covered.
    cover_tol : float, default=1e-8
        Uncovered pieces whose largest inscribed ball has a radius below
        ``cover_tol`` times the domain's diameter are taken as floating-point
        slivers (see the module's docstring).
    time_limit : float, optional
        Wall-clock seconds for the whole call.
    seed : int, default=0
        Seed of the points drawn inside uncovered pieces.

    Returns
    -------
    ExplicitMPC

    Raises
    ------
    TimeoutError
        When the time limit ends the cover before it is complete.
    """
    deadline = Deadline(time_limit)
    rng = np.random.default_rng(seed)
    K = mpc.feasible_set()
    if region is not None:
        K = K.intersect(region).minimal()
    box = K.bounding_box()
    rtol = cover_tol * float(np.linalg.norm(box[:, 1] - box[:, 0]))
    domain = K
    result = ExplicitMPC(mpc, domain)
    known = {}
    uncovered = [K]
    misses = 0
    while uncovered:
        if deadline.expired():
            raise TimeoutError(f"explicit_mpc: time limit of {time_limit} s reached with "
                               f"{len(result.regions)} regions and {len(uncovered)} uncovered pieces.")
        Q = uncovered.pop()
        centre, r = Q.chebyshev()
        if r <= rtol:
            result.max_uncovered_radius = max(result.max_uncovered_radius, max(r, 0.0))
            continue
        u = rng.normal(size=mpc.n_states)
        point = centre + 0.5 * r * rng.uniform() * u / np.linalg.norm(u)
        V = mpc.solve(point)
        S = _vertex_support(mpc, point, V, 1e-7)
        cr = None if S is None or S in known else _region(mpc, S, domain)
        if cr is not None and not cr.region.contains(point, 1e-7):
            cr = None
        if cr is None:
            # a degenerate point or a region already subtracted (round-off): draw again
            misses += 1
            if misses > 1000:
                raise RuntimeError("explicit_mpc: the cover does not progress (1000 points without a "
                                   "new critical region); the QP may be badly scaled.")
            uncovered.append(Q)
            continue
        known[S] = cr
        cr.region = cr.region.minimal()
        result.regions.append(cr)
        rest = []
        for P in uncovered + [Q]:
            inter = P.intersect(cr.region)
            if inter.chebyshev()[1] <= rtol:
                rest.append(P)
            else:
                rest.extend(_difference(P, cr.region, rtol))
        uncovered = rest
    result.seconds = deadline.elapsed()
    return result
