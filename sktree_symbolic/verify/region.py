"""A certified region of attraction: a polytope on which a polyhedral Lyapunov function decreases.

For a polytope ``P = {x : H x <= h}`` with a point ``c`` inside, the gauge
``V(x) = max_j H_j (x - c) / (h_j - H_j c)`` is 1 on the boundary and 0 at
``c``. :func:`check_contraction` certifies ``V(x+) <= rate V(x)`` for every
``x`` in ``P``, with ``x+ = A x + B clip(T(x))``: one MILP per facet ``i``,

    max  g_i(A x + B y) - rate t   s.t.  t >= g_j(x) for all j,  x in P,  y = T(x),

the tree in the convex-hull encoding (no big-M; ``t`` is pushed down onto
``V(x)`` by the objective, so the maximum is exact). When every maximum is at
most 0, each state of ``P`` stays in ``P`` and ``V`` falls by ``rate`` per step,
so the closed loop converges to ``c``: ``P`` is a region of attraction, and
with ``P`` inside the state constraints no constraint is ever broken. The
centre must be an equilibrium of the closed loop (:func:`closed_loop_equilibrium`).

:func:`certify_region` scales a shape about the equilibrium and keeps the
largest scaling that certifies (bisection; every returned region is
certified by its own MILPs, whatever the bisection assumed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._highs import Deadline, solve_program
from .certify import check_bounded, plant_and_law
from .law import MilpBuilder, encode_pieces
from .polytope import Polytope
from .sets import max_invariant_set

__all__ = ["ContractionCertificate", "check_contraction", "closed_loop_equilibrium", "contractive_set",
           "certify_region", "RegionCertificate", "ReachableUnion", "backward_reachable", "gauge"]


@dataclass
class ContractionCertificate:
    """``V(x+) <= rate V(x)`` on ``region``, or a counterexample.

    Attributes
    ----------
    certified : bool
    margins : ndarray
        Per facet ``i``: ``max g_i(x+) - rate V(x)`` over the region (at most
        ``tol`` everywhere when certified).
    counterexample : ndarray or None
        The state of the largest positive margin.
    leaf : int or None
    states_ok : bool
        The region lies in the state constraints (LPs), when given.
    n_programs : int
    seconds : float
    """

    certified: bool
    margins: np.ndarray
    counterexample: np.ndarray | None
    leaf: int | None
    states_ok: bool
    n_programs: int
    seconds: float


def gauge(region, centre, X):
    """``V(x)`` of ``region`` about ``centre`` at every row of ``X``."""
    scale = region.h - region.H @ centre
    return np.max((np.atleast_2d(X) - centre) @ region.H.T / scale, axis=1)


def check_contraction(law, A, B, region, centre, rate, *, state_constraints=None, tol=1e-9,
                      time_limit=None):
    """Certify ``V(A x + B clip(T(x))) <= rate V(x)`` for all ``x`` in ``region`` (one MILP per facet).

    Parameters
    ----------
    law : SymbolicTreeRegressor or AffineTreeLaw
    A, B : array-like
        The plant.
    region : Polytope
        Bounded, with ``centre`` in its interior.
    centre : array-like
        An equilibrium of the closed loop.
    rate : float
        In ``(0, 1]``.
    state_constraints : Polytope, optional
    tol : float, default=1e-9
    time_limit : float, optional
        Wall-clock seconds for the whole call.

    Returns
    -------
    ContractionCertificate
    """
    deadline = Deadline(time_limit)
    law, A, B = plant_and_law(law, A, B, "check_contraction")
    n = A.shape[0]
    c = np.asarray(centre, dtype=np.float64)
    if not 0 < rate <= 1:
        raise ValueError(f"check_contraction: rate must be in (0, 1]; got {rate!r}.")
    check_bounded(region, "check_contraction")
    region = region.minimal()
    scale = region.h - region.H @ c
    if np.any(scale <= 0):
        raise ValueError(f"check_contraction: the centre {c.tolist()} is not inside the region.")
    G = region.H / scale[:, None]  # g_j(x) = G_j x - G_j c
    pieces = law.pieces(region)
    margins = np.empty(len(scale))
    worst = (-np.inf, None, None)
    count = 0
    for i in range(len(scale)):
        if deadline.expired():
            raise TimeoutError(f"check_contraction: time limit of {time_limit} s reached at facet {i}.")
        model = MilpBuilder()
        x = model.add(n)
        y, z = encode_pieces(model, x, pieces)
        t = model.add(1)
        for j in range(len(scale)):
            model.le([(x, G[j]), (t, -1.0)], G[j] @ c)
        sol = solve_program(model.program([(x, G[i] @ A), (y, G[i] @ B), (t, -rate)]),
                            time_limit=deadline.remaining())
        count += 1
        if not sol.optimal:
            raise TimeoutError(f"check_contraction: the MILP of facet {i} ended {sol.status!r}.")
        margins[i] = sol.value - G[i] @ c
        if margins[i] > worst[0]:
            worst = (margins[i], sol.x[x], pieces[int(np.argmax(sol.x[z]))].label[0])
    states_ok = True
    if state_constraints is not None:
        for a, b in zip(state_constraints.H, state_constraints.h, strict=True):
            count += 1
            if region.support(a)[0] > b + tol * np.linalg.norm(a):
                states_ok = False
    ok = bool(margins.max() <= tol)
    return ContractionCertificate(ok, margins, None if ok else np.asarray(worst[1]),
                                  None if ok else int(worst[2]), states_ok, count, deadline.elapsed())


def closed_loop_equilibrium(law, A, B, domain):
    """The equilibria ``x = A x + B clip(T(x))`` of the closed loop in ``domain`` (one per piece at most).

    Returns
    -------
    list of (ndarray, Piece)
        Each equilibrium with the piece it lies in (its closed region).
    """
    law, A, B = plant_and_law(law, A, B, "closed_loop_equilibrium")
    n = A.shape[0]
    out = []
    for p in law.pieces(domain):
        M = np.eye(n) - A - B @ p.C
        try:
            x = np.linalg.solve(M, B @ p.d)
        except np.linalg.LinAlgError:
            continue
        if p.region.contains(x, 1e-9):
            out.append((x, p))
    return out


def contractive_set(A_cl, constraints, rate):
    """The largest set ``S`` in ``constraints`` with ``A_cl S`` inside ``rate S`` (a linear loop).

    It is the maximal invariant set of ``A_cl / rate`` (:func:`max_invariant_set`):
    ``x`` in it gives ``(A_cl / rate)^k (A_cl x / rate)`` in the constraints for
    every ``k``, so ``A_cl x / rate`` is in it too.
    """
    return max_invariant_set(np.asarray(A_cl, float) / rate, constraints)


@dataclass
class RegionCertificate:
    """The largest certified scaling of a shape: ``centre + scale (shape - centre)``.

    Attributes
    ----------
    region : Polytope
    scale : float
    centre : ndarray
    rate : float
    certificate : ContractionCertificate
        The MILPs of the returned region.
    refuted : ContractionCertificate or None
        Those of the smallest scaling that failed (its counterexample).
    n_checks : int
    seconds : float
    """

    region: Polytope
    scale: float
    centre: np.ndarray
    rate: float
    certificate: ContractionCertificate
    refuted: ContractionCertificate | None
    n_checks: int
    seconds: float


def certify_region(law, A, B, shape, centre, rate, state_constraints, *, steps=12, time_limit=None):
    """The largest ``centre + s (shape - centre)`` inside the state constraints that certifies contraction.

    Parameters
    ----------
    law, A, B : as for :func:`check_contraction`
    shape : Polytope
        With ``centre`` inside.
    centre : array-like
        An equilibrium of the closed loop.
    rate : float
    state_constraints : Polytope
    steps : int, default=12
        Bisection steps on ``s``, from the largest ``s`` the constraints allow.
    time_limit : float, optional

    Returns
    -------
    RegionCertificate or None
        ``None`` when no scaling tried certifies.
    """
    deadline = Deadline(time_limit)
    c = np.asarray(centre, dtype=np.float64)
    # the largest s with c + s (shape - c) inside X: per row of X, s * max a'(x - c) <= b - a'c
    smax = np.inf
    for a, b in zip(state_constraints.H, state_constraints.h, strict=True):
        reach = shape.support(a)[0] - a @ c
        if reach > 0:
            smax = min(smax, (b - a @ c) / reach)

    def scaled(s):
        return Polytope(shape.H, s * (shape.h - shape.H @ c) + shape.H @ c)

    lo, hi = 0.0, float(smax)
    best, refuted, checks = None, None, 0
    s = hi
    for _ in range(steps):
        cert = check_contraction(law, A, B, scaled(s), c, rate, time_limit=deadline.remaining())
        checks += 1
        if cert.certified:
            best, lo = (s, cert), s
            if s == hi:
                break
        else:
            refuted, hi = cert, s
        s = 0.5 * (lo + hi)
    if best is None:
        return None
    return RegionCertificate(scaled(best[0]), float(best[0]), c, rate, best[1], refuted, checks,
                             deadline.elapsed())


@dataclass
class ReachableUnion:
    """States that reach a certified core under the closed loop, as a union of polytopes.

    ``polytopes[k]`` holds the polytopes of states that enter ``core`` after
    exactly ``steps[k]`` steps, each step inside the state constraints and in
    one piece of the law (with the ``left_margin`` of
    :meth:`AffineTreeLaw.pieces`, so ``predict`` takes that piece's leaf).
    From a state in the union the closed loop keeps the constraints, enters
    the core and converges; the union (with the core) is invariant.

    Attributes
    ----------
    core : Polytope
    polytopes : list of Polytope
    steps : list of int
    complete : bool
        ``False`` when ``max_polytopes`` stopped the growth.
    seconds : float
    """

    core: Polytope
    polytopes: list
    steps: list
    complete: bool
    seconds: float

    def contains(self, x, tol=1e-9):
        """Whether ``x`` is in the core or one of the polytopes."""
        return self.core.contains(x, tol) or any(P.contains(x, tol) for P in self.polytopes)

    def member(self, X):
        """Boolean mask of the rows of ``X`` in the union (no tolerance)."""
        inside = np.all(X @ self.core.H.T <= self.core.h, axis=1)
        for P in self.polytopes:
            inside |= np.all(X @ P.H.T <= P.h, axis=1)
        return inside


def backward_reachable(law, A, B, core, state_constraints, *, steps=10, max_polytopes=2000,
                       min_radius=1e-6, left_margin=1e-9, time_limit=None):
    """Grow a certified core backwards under the closed loop's own dynamics.

    Step ``k`` maps every polytope ``R`` of step ``k - 1`` back through every
    piece ``p`` of the law: ``{x in piece p, x in X : (A + B C_p) x + B d_p in
    R}``, a polytope; the empty ones and those with no ball of radius
    ``min_radius`` are left out (LPs), as are those inside the core. A
    constraint row that round-off has made null (a leaf that steers every
    state onto a constraint's face, as the MPC's constraint-tight law does)
    holds to 1e-12 (:meth:`Polytope.cleaned`), within the LPs' own 1e-9
    tolerance.

    Parameters
    ----------
    law, A, B : as for :func:`check_contraction`
    core : Polytope
        A certified invariant region (e.g. :func:`certify_region`'s).
    state_constraints : Polytope
    steps : int, default=10
    max_polytopes : int, default=2000
    min_radius : float, default=1e-6
    left_margin : float, default=1e-9
        See :meth:`AffineTreeLaw.pieces`.
    time_limit : float, optional

    Returns
    -------
    ReachableUnion
    """
    deadline = Deadline(time_limit)
    law, A, B = plant_and_law(law, A, B, "backward_reachable")
    pieces = law.pieces(state_constraints, left_margin=left_margin)
    frontier = [core]
    out, out_steps = [], []
    complete = True
    for k in range(1, steps + 1):
        new = []
        for R in frontier:
            for p in pieces:
                if deadline.expired():
                    raise TimeoutError(f"backward_reachable: time limit of {time_limit} s reached at "
                                       f"step {k}.")
                M = A + B @ p.C
                # A leaf that steers onto a constraint (x+_1 = 0.2 for every x) gives rows
                # 0 x <= -1e-17 here: round-off, which normalising would turn into a
                # contradiction; cleaned() drops them (1e-12)
                P = Polytope(np.vstack([p.region.H, R.H @ M]),
                             np.concatenate([p.region.h, R.h - R.H @ (B @ p.d)])).cleaned()
                if P.chebyshev()[1] <= min_radius:
                    continue
                P = P.minimal()
                if _inside(P, core):
                    continue
                new.append(P)
        out += new
        out_steps += [k] * len(new)
        frontier = new
        if len(out) > max_polytopes:
            complete = False
            break
        if not new:
            break
    return ReachableUnion(core, out, out_steps, complete, deadline.elapsed())


def _inside(P, Q, tol=1e-9):
    """Whether polytope ``P`` lies inside ``Q`` (one LP per row of ``Q``)."""
    return all(P.support(a)[0] <= b + tol * np.linalg.norm(a) for a, b in zip(Q.H, Q.h, strict=True))
