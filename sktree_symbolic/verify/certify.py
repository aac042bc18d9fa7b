"""Certificates of a tree law on a linear plant: worst-case error against the MPC, invariance.

Worst-case error (:func:`worst_case_error`). Both laws are piecewise affine
on closed polytopes: the tree on its pieces (:meth:`AffineTreeLaw.pieces`:
leaf regions cut by the clip pattern), the MPC on its critical regions
(:func:`~sktree_symbolic.verify.explicit_mpc`), which cover its feasible set.
On the intersection of a piece and a region the error ``u_tree - u_MPC`` of
each input is affine, so its maximum and minimum there are LPs; the maximum
over all pairs is the worst case, exactly (gap 0), with no big-M anywhere.
``method="milp"`` solves the same problem as one MILP instead (both laws in
the convex-hull encoding of :func:`~sktree_symbolic.verify.law.encode_pieces`,
sharing the state): the same value, a cross-check; ``method="kkt"`` is the
evanqp formulation, the QP's KKT conditions with one active-set binary per
row, whose big-M values are proven (:func:`_kkt_big_m`).

Invariance (:func:`check_invariance`). A polytope ``P = {x : H x <= h}`` is
invariant for the closed loop ``x+ = A x + B clip(T(x))`` when, for every
facet ``i``, ``max H_i x+ - h_i`` over ``x`` in ``P`` is at most 0: one MILP
per facet with the tree in the convex-hull encoding (exact; no big-M). A
facet with a positive value gives a counterexample state.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._highs import Deadline, Program, solve_program
from .explicit import explicit_mpc
from .law import AffineTreeLaw, MilpBuilder, encode_pieces
from .polytope import Polytope

__all__ = ["ErrorCertificate", "worst_case_error", "InvarianceCertificate", "check_invariance",
           "as_law", "nudge_into_leaf"]


def check_bounded(region, caller):
    """Raise a ValueError naming ``caller`` unless ``region`` is a bounded, nonempty Polytope."""
    if not isinstance(region, Polytope):
        raise ValueError(f"{caller}: the region must be a Polytope; got {type(region).__name__}.")
    try:
        box = region.bounding_box()
    except ValueError:
        raise ValueError(f"{caller}: the region {region} is not bounded; bound every state.") from None
    if not np.all(np.isfinite(box)):
        raise ValueError(f"{caller}: the region {region} is empty.")


def as_law(law):
    """An :class:`AffineTreeLaw` from a fitted estimator (or the law itself)."""
    return law if isinstance(law, AffineTreeLaw) else AffineTreeLaw(law)


def plant_and_law(law, A, B, caller):
    """``(law, A, B)`` of a closed loop ``x+ = A x + B law(x)``, checked to fit together.

    Raises
    ------
    ValueError
        Naming ``caller``, when ``A`` is not square or the law's features and
        outputs are not the plant's states and inputs.
    """
    law = as_law(law)
    A = np.asarray(A, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"{caller}: A must be a square matrix (states x states); got shape {A.shape}.")
    n = A.shape[0]
    B = np.asarray(B, dtype=np.float64).reshape(n, -1)
    if law.n_features != n or law.n_outputs != B.shape[1]:
        raise ValueError(f"{caller}: the law maps {law.n_features} features to {law.n_outputs} "
                         f"outputs; the plant has {n} states and {B.shape[1]} inputs.")
    return law, A, B


@dataclass
class ErrorCertificate:
    """The worst-case error ``max |u_tree(x) - u_MPC(x)|`` over a set of states.

    Attributes
    ----------
    value : float
        The certified worst case (the supremum over the closed pieces).
    bound : float
        The proven upper bound; ``gap = bound - value``.
    gap : float
    state : ndarray
        A state where the worst case is attained (on a threshold it is the
        limit from inside ``leaf``: see :func:`nudge_into_leaf`).
    output : int
        The input of the largest error.
    direction : int
        ``+1`` when the tree's input is above the MPC's there, ``-1`` below.
    tree_value, mpc_value : float
        The two laws' values of that input at ``state`` (the tree's as the
        limit from inside ``leaf``).
    leaf : int
        The tree's leaf of the worst case.
    active_set : tuple
        The MPC's active constraints there (rows of ``LinearMPC.G``).
    per_output : ndarray of shape (n_inputs, 2)
        ``[min, max]`` of ``u_tree - u_MPC`` per input.
    n_regions, n_pieces, n_programs : int
        Critical regions, tree pieces and LPs (or MILPs) solved.
    seconds : float
        Wall-clock time of the call, the critical regions included.
    method : str
    """

    value: float
    bound: float
    gap: float
    state: np.ndarray
    output: int
    direction: int
    tree_value: float
    mpc_value: float
    leaf: int
    active_set: tuple
    per_output: np.ndarray
    n_regions: int
    n_pieces: int
    n_programs: int
    seconds: float
    method: str = "enumerate"


def worst_case_error(law, mpc, *, region=None, explicit=None, method="enumerate", time_limit=None):
    """Certify ``max_x |u_tree(x) - u_MPC(x)|`` over the MPC's feasible set (within ``region``).

    Parameters
    ----------
    law : SymbolicTreeRegressor or AffineTreeLaw
        The fitted tree law (affine leaves), ``n_states`` features and
        ``n_inputs`` outputs.
    mpc : LinearMPC
    region : Polytope, optional
        Only the feasible states in this polytope count.
    explicit : ExplicitMPC, optional
        Critical regions already computed for this ``mpc`` and ``region``
        (:func:`explicit_mpc`); computed here otherwise.
    method : {"enumerate", "milp", "kkt"}, default="enumerate"
        One LP per (critical region, tree piece, input, sign); two MILPs per
        input with both laws in the hull encoding; or two MILPs per input
        with the QP's KKT conditions and one active-set binary per row (as
        evanqp), its big-M values proven (:func:`_kkt_big_m`). All three are
        exact.
    time_limit : float, optional
        Wall-clock seconds for the whole call.

    Returns
    -------
    ErrorCertificate

    Raises
    ------
    ValueError
        For a law that is not an affine tree or whose sizes do not match the MPC.
    TimeoutError
        When the time limit ends the call before the certificate closes.
    """
    deadline = Deadline(time_limit)
    law = as_law(law)
    if law.n_features != mpc.n_states or law.n_outputs != mpc.n_inputs:
        raise ValueError(f"worst_case_error: the law maps {law.n_features} features to {law.n_outputs} "
                         f"outputs; the MPC has {mpc.n_states} states and {mpc.n_inputs} inputs.")
    if method not in ("enumerate", "milp", "kkt"):
        raise ValueError(f"worst_case_error: method must be 'enumerate', 'milp' or 'kkt'; got {method!r}.")
    if explicit is None:
        try:
            explicit = explicit_mpc(mpc, region, time_limit=deadline.remaining())
        except TimeoutError:
            raise TimeoutError(f"worst_case_error: time limit of {time_limit} s reached while covering the "
                               "MPC's critical regions.") from None
    elif explicit.mpc is not mpc:
        raise ValueError("worst_case_error: `explicit` was computed for another MPC.")
    pieces = law.pieces(explicit.domain)
    regions = explicit.pieces()
    m = mpc.n_inputs
    per = np.tile([np.inf, -np.inf], (m, 1))
    best = None  # (value, x, output, sign, piece, region)
    count = 0

    def check_time():
        if deadline.expired():
            raise TimeoutError(f"worst_case_error: time limit of {time_limit} s reached.")

    def record(e, xs, o, sign, p, r):
        nonlocal best
        side = 0 if sign < 0 else 1
        per[o, side] = (min if sign < 0 else max)(per[o, side], e)
        if best is None or sign * e > best[0]:
            best = (sign * e, xs, o, sign, p, r)

    def holding(candidates, xs, o, value):
        # the piece the MILP chose: the one holding x with the MILP's output
        return min(candidates, key=lambda q: (not q.region.contains(xs, 1e-7), abs(q.value(xs)[o] - value)))

    if method == "enumerate":
        for r in regions:
            for p in pieces:
                cell = p.region.intersect(r.region)
                for o in range(m):
                    a = p.C[o] - r.C[o]
                    b = p.d[o] - r.d[o]
                    for sign in (1, -1):
                        check_time()
                        sol = solve_program(Program(sign * a, cell.H, cell.h, maximize=True))
                        count += 1
                        if sol.status == "infeasible":
                            break
                        if not sol.optimal:
                            raise RuntimeError(f"worst_case_error: an LP ended {sol.status!r}.")
                        record(float(a @ sol.x + b), sol.x, o, sign, p, r)
    else:
        if method == "kkt":
            lam_max, slack_max = _kkt_big_m(mpc, explicit)

            def build(model, o, sign):
                x, V, yt, zt = _kkt_model(model, mpc, explicit.domain, pieces, lam_max, slack_max)

                def read(sol):
                    xs, u_mpc = sol.x[x], mpc.u_ref[o] + sol.x[V[o]]
                    return (xs, float(sol.x[yt[o]] - u_mpc), pieces[int(np.argmax(sol.x[zt]))],
                            holding(regions, xs, o, u_mpc))

                return [(yt[o], sign), (V[o], -sign)], read
        else:
            def build(model, o, sign):
                x = model.add(mpc.n_states)
                yt, _ = encode_pieces(model, x, pieces)
                ym, _ = encode_pieces(model, x, regions)

                def read(sol):
                    xs = sol.x[x]
                    return (xs, float(sol.x[yt[o]] - sol.x[ym[o]]), holding(pieces, xs, o, sol.x[yt[o]]),
                            holding(regions, xs, o, sol.x[ym[o]]))

                return [(yt[o], sign), (ym[o], -sign)], read

        name = "the KKT MILP" if method == "kkt" else "the MILP"
        for o in range(m):
            for sign in (1, -1):
                check_time()
                model = MilpBuilder()
                objective, read = build(model, o, sign)
                sol = solve_program(model.program(objective), time_limit=deadline.remaining())
                count += 1
                if not sol.optimal:
                    raise TimeoutError(f"worst_case_error: {name} ended {sol.status!r} (bound {sol.bound}).")
                xs, e, p, r = read(sol)
                record(e, xs, o, sign, p, r)
    value, xs, o, sign, p, r = best
    return ErrorCertificate(
        value=float(value), bound=float(value), gap=0.0, state=np.asarray(xs), output=int(o),
        direction=int(sign), tree_value=float(p.value(xs)[o]), mpc_value=float(r.value(xs)[o]),
        leaf=int(p.label[0]), active_set=tuple(r.label[1]), per_output=per, n_regions=len(regions),
        n_pieces=len(pieces), n_programs=count, seconds=deadline.elapsed(), method=method)


def _kkt_big_m(mpc, explicit):
    """Proven big-M values of the KKT encoding: ``(lambda_max, slack_max)`` per row of the QP.

    ``slack_max[i]`` is the largest slack ``w_i + E_i x - G_i V`` over every
    feasible ``(x, V)`` of the domain (one LP per row), valid for every
    feasible point. ``lambda_max`` is :meth:`ExplicitMPC.multiplier_bounds`:
    at every feasible ``x`` the vertex multiplier of the region holding ``x``
    is a KKT multiplier within it, so the MILP keeps a solution at every
    feasible state; and any MILP solution satisfies the KKT conditions, which
    determine ``V*(x)``. No bound comes from samples.
    """
    lam_max = explicit.multiplier_bounds()
    lifted = mpc._lifted()
    dom = explicit.domain
    L = lifted.intersect(Polytope(np.hstack([dom.H, np.zeros((dom.H.shape[0], mpc.G.shape[1]))]), dom.h))
    slack_max = np.empty(mpc.n_constraints)
    for i in range(mpc.n_constraints):
        d = np.concatenate([mpc.E[i], -mpc.G[i]])
        value, _ = L.support(d)
        slack_max[i] = max(value + mpc.w[i], 0.0)
    return lam_max, slack_max


def _kkt_model(model, mpc, domain, pieces, lam_max, slack_max):
    """The MPC's KKT conditions with active-set binaries and the tree's hull encoding on one state."""
    n, nV = mpc.n_states, mpc.G.shape[1]
    x = model.add(n)
    for a, b in zip(domain.H, domain.h, strict=True):
        model.le([(x, a)], b)
    V = model.add(nV)
    rows = np.flatnonzero(lam_max > 0)  # rows in no region's support have lambda = 0
    lam = model.add(len(rows), 0.0, np.inf)
    z = model.add(len(rows), 0.0, 1.0, integer=True)
    for j in range(nV):  # H V + F'x + f + G' lambda = 0
        model.eq([(V, mpc.H[j]), (x, mpc.F[:, j]), (lam, mpc.G[rows, j])], -mpc.f[j])
    for i in range(mpc.n_constraints):  # G V - E x <= w
        model.le([(V, mpc.G[i]), (x, -mpc.E[i])], mpc.w[i])
    for k, i in enumerate(rows):
        model.le([(lam[k], 1.0), (z[k], -lam_max[i])], 0.0)  # lambda_i <= M z_i
        # slack_i = w_i + E_i x - G_i V <= S (1 - z_i)
        model.le([(x, mpc.E[i]), (V, -mpc.G[i]), (z[k], slack_max[i])], slack_max[i] - mpc.w[i])
    yt, zt = encode_pieces(model, x, pieces)
    return x, V, yt, zt


def nudge_into_leaf(law, x, leaf, step=1e-9):
    """``x`` moved into ``leaf``'s own (half-open) region when it lies on a threshold of its path.

    The certificates work on closed leaf regions; a state on the threshold of
    a left branch (``a'x < b``) belongs to the right leaf. Moving it by
    ``step`` (relative to the state's scale) against each such normal puts it
    inside the leaf, where the leaf's output is within ``step`` times its
    gain of the certified value.

    Returns
    -------
    x : ndarray
        ``x`` itself when ``predict`` already routes it to ``leaf``.
    """
    law = as_law(law)
    x = np.asarray(x, dtype=np.float64).copy()
    if int(law.leaf_of(x)[0]) == leaf:
        return x
    region = next(reg for lf, reg, _, _ in law.leaves if lf == leaf)
    scale = max(1.0, float(np.abs(x).max()))
    for k in range(1, 60):
        y = x.copy()
        for a, b in zip(region.H, region.h, strict=True):
            if a @ y >= b - 1e-12 * scale * np.linalg.norm(a):
                y = y - (step * k) * scale * a / np.linalg.norm(a)
        if int(law.leaf_of(y)[0]) == leaf:
            return y
    raise ValueError(f"nudge_into_leaf: could not move {x.tolist()} into leaf {leaf}.")


@dataclass
class InvarianceCertificate:
    """Whether ``P`` is invariant under ``x+ = A x + B clip(T(x))``.

    Attributes
    ----------
    invariant : bool
        Every facet's worst violation is at most ``tol``.
    violations : ndarray
        Per facet ``i``: ``max (H_i x+ - h_i) / |H_i|`` over ``x`` in ``P`` (a
        distance; positive means ``x+`` leaves ``P``).
    counterexample : ndarray or None
        The state of the largest positive violation (``None`` if invariant).
    facet : int or None
    leaf : int or None
        The tree's leaf at the counterexample.
    states_ok : bool
        ``P`` lies inside the state constraints (LPs), when given.
    n_programs : int
    seconds : float
    """

    invariant: bool
    violations: np.ndarray
    counterexample: np.ndarray | None
    facet: int | None
    leaf: int | None
    states_ok: bool
    n_programs: int
    seconds: float
    pieces: list = field(default_factory=list, repr=False)


def check_invariance(law, A, B, region, *, state_constraints=None, tol=1e-9, time_limit=None):
    """Certify that ``region`` is invariant for ``x+ = A x + B clip(T(x))`` (one MILP per facet).

    Parameters
    ----------
    law : SymbolicTreeRegressor or AffineTreeLaw
    A : array-like of shape (n, n)
    B : array-like of shape (n, m)
    region : Polytope
        Bounded.
    state_constraints : Polytope, optional
        ``region`` must also lie inside these (one LP per row).
    tol : float, default=1e-9
        Largest violation (a distance) still counted as invariant.
    time_limit : float, optional
        Wall-clock seconds for the whole call.

    Returns
    -------
    InvarianceCertificate
    """
    deadline = Deadline(time_limit)
    law, A, B = plant_and_law(law, A, B, "check_invariance")
    n = A.shape[0]
    check_bounded(region, "check_invariance")
    region = region.minimal()
    pieces = law.pieces(region)
    viol = np.empty(len(region.h))
    worst = (-np.inf, None, None, None)
    count = 0
    for i, (a, b) in enumerate(zip(region.H, region.h, strict=True)):
        if deadline.expired():
            raise TimeoutError(f"check_invariance: time limit of {time_limit} s reached at facet {i}.")
        model = MilpBuilder()
        x = model.add(n)
        y, z = encode_pieces(model, x, pieces)
        scale = np.linalg.norm(a)
        sol = solve_program(model.program([(x, (a @ A) / scale), (y, (a @ B) / scale)]),
                            time_limit=deadline.remaining())
        count += 1
        if not sol.optimal:
            raise TimeoutError(f"check_invariance: the MILP of facet {i} ended {sol.status!r}.")
        viol[i] = sol.value - b / scale
        if viol[i] > worst[0]:
            chosen = int(np.argmax(sol.x[z]))
            worst = (viol[i], sol.x[x], i, pieces[chosen].label[0])
    states_ok = True
    if state_constraints is not None:
        for a, b in zip(state_constraints.H, state_constraints.h, strict=True):
            count += 1
            if region.support(a)[0] > b + tol * np.linalg.norm(a):
                states_ok = False
    invariant = bool(viol.max() <= tol)
    return InvarianceCertificate(
        invariant=invariant, violations=viol,
        counterexample=None if invariant else np.asarray(worst[1]),
        facet=None if invariant else int(worst[2]), leaf=None if invariant else int(worst[3]),
        states_ok=states_ok, n_programs=count, seconds=deadline.elapsed(), pieces=pieces)
