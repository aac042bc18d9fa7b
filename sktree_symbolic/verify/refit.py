"""Laws fitted to be certifiable: a loop of fit, certify and refit on the certificates' counterexamples.

Round ``k`` fits a clone of the estimator (same settings) on the training
set, certifies that the MPC's feasible set ``K`` (or a given polytope) is
invariant under the closed loop ``x+ = A x + B clip(T(x))``
(:func:`~sktree_symbolic.verify.check_invariance`: one exact MILP per facet),
and, where it is not, collects counterexample states: for every piece ``p``
of the law (each routed to its own leaf by ``predict``, see
:meth:`AffineTreeLaw.pieces`'s ``left_margin``) and facet ``i`` of ``K``,
the maximiser of ``H_i x+ - h_i`` over the piece (an LP, since ``x+`` is
affine there) when it is positive. Those states are labelled by the MPC's QP
and added to the training set with ``counterexample_weight``; the loop ends
when ``K`` certifies, no new counterexample is found, or after ``rounds``
rounds.

The MPC keeps ``K`` invariant (its terminal set is control invariant), so
the labels at the counterexamples are inputs that keep those states in
``K``; the refit pulls the leaf that failed towards them. Nothing guarantees
that the loop closes: a tree of fixed depth may not be able to keep ``K``
invariant at all. What it buys is measured in ``docs/verify.md``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from sklearn.base import clone

from ._highs import Deadline
from .certify import (
    ErrorCertificate,
    InvarianceCertificate,
    check_invariance,
    plant_and_law,
    worst_case_error,
)
from .mpc import QPError
from .polytope import Polytope

__all__ = ["invariance_counterexamples", "RefitRound", "RefitResult", "refit_until_certified"]


def invariance_counterexamples(law, A, B, region, *, tol=1e-9, left_margin=1e-9, spread="vertices"):
    """States of ``region`` that the closed loop maps out of it, for every (piece, facet) that fails.

    On a piece ``p`` of the law the successor ``x+ = M_p x + m_p`` is affine,
    so the states of ``p`` that leave facet ``i`` form the polytope ``F = {x
    in p : H_i x+ >= h_i + tol |H_i|}``, found by one LP (the maximiser of
    ``H_i x+`` over ``p``).

    Parameters
    ----------
    law : SymbolicTreeRegressor or AffineTreeLaw
    A, B : array-like
        The plant ``x+ = A x + B u``.
    region : Polytope
        Bounded.
    tol : float, default=1e-9
        A state counts when its successor is more than ``tol`` (a distance)
        outside a facet.
    left_margin : float, default=1e-9
        Of :meth:`AffineTreeLaw.pieces`: every returned state is routed by
        ``predict`` to the leaf of the piece it was found in, so the
        violation replays exactly in simulation.
    spread : {"vertices", "worst"}, default="vertices"
        ``"worst"``: the maximiser of each failing pair only; ``"vertices"``:
        also every vertex of ``F`` and its Chebyshev centre, so that the
        whole failing set is represented.

    Returns
    -------
    states : ndarray of shape (k, n)
        Distinct states (rows closer than 1e-9 merged), worst first.
    violations : ndarray of shape (k,)
        The distance of each successor outside ``region`` (its worst facet).
    """
    if spread not in ("vertices", "worst"):
        raise ValueError(f"invariance_counterexamples: spread must be 'vertices' or 'worst'; got {spread!r}.")
    law, A, B = plant_and_law(law, A, B, "invariance_counterexamples")
    n = A.shape[0]
    region = region.minimal()
    norms = np.linalg.norm(region.H, axis=1)
    found = []
    for p in law.pieces(region, left_margin=left_margin):
        M, m = A + B @ p.C, B @ p.d

        for a, b, s in zip(region.H, region.h, norms, strict=True):
            value, x = p.region.support(M.T @ a)
            if x is None or (value + a @ m - b) / s <= tol:
                continue
            Z = [np.asarray(x, dtype=np.float64)]
            if spread == "vertices":
                F = Polytope(np.vstack([p.region.H, -(a @ M)]),
                             np.concatenate([p.region.h, [a @ m - b - 2 * tol * s]]))
                Z += list(F.vertices())
                centre, radius = F.chebyshev()
                if centre is not None and radius > 0:
                    Z.append(np.asarray(centre, dtype=np.float64))
            Z = np.array(Z)
            worst = np.max(((Z @ M.T + m) @ region.H.T - region.h) / norms, axis=1)
            found += list(zip(worst, Z, strict=True))
    found.sort(key=lambda item: -item[0])
    states, violations = [], []
    for v, x in found:
        if v > tol and all(np.linalg.norm(x - y) > 1e-9 for y in states):
            states.append(x)
            violations.append(v)
    return np.array(states).reshape(-1, n), np.array(violations)


@dataclass
class RefitRound:
    """One round of :func:`refit_until_certified`.

    Attributes
    ----------
    estimator : SymbolicTreeRegressor
        The law fitted in this round.
    n_train : int
        Training states it was fitted on.
    invariance : InvarianceCertificate
        Its certificate on the region.
    counterexamples : ndarray of shape (k, n)
        The states of this round's law that leave the region (added to the
        training set of the next round, except ``label_failures``).
    violations : ndarray of shape (k,)
    labels : ndarray of shape (k, n_outputs)
        The MPC's inputs at ``counterexamples`` (NaN where the QP failed).
    label_failures : int
    worst_case : ErrorCertificate or None
        ``max |u_tree - u_MPC|`` of this round's law, when asked for.
    seconds : float
        Wall-clock time of the round (fit, certificates, labels).
    """

    estimator: object
    n_train: int
    invariance: InvarianceCertificate
    counterexamples: np.ndarray
    violations: np.ndarray
    labels: np.ndarray
    label_failures: int
    worst_case: ErrorCertificate | None
    seconds: float


@dataclass
class RefitResult:
    """The rounds of :func:`refit_until_certified`; ``estimator`` is the last round's law.

    Attributes
    ----------
    rounds : list of RefitRound
    certified : bool
        The last round's law keeps the region invariant (its MILPs).
    estimator : SymbolicTreeRegressor
    X, y, sample_weight : ndarray
        The last round's training set (the counterexamples appended).
    """

    rounds: list = field(default_factory=list)
    certified: bool = False
    estimator: object = None
    X: np.ndarray = None
    y: np.ndarray = None
    sample_weight: np.ndarray = None


def refit_until_certified(estimator, mpc, X, y, *, sample_weight=None, region=None, rounds=5,
                          counterexample_weight=1.0, spread="vertices", explicit=None, worst_case=True,
                          tol=1e-9, time_limit=None):
    """Fit, certify invariance, feed the counterexamples back with the MPC's labels, and refit.

    Parameters
    ----------
    estimator : SymbolicTreeRegressor
        Unfitted or fitted; each round fits ``sklearn.base.clone(estimator)``
        (the same settings) on the training set.
    mpc : LinearMPC
        The plant, its constraints and the labels (:meth:`LinearMPC.control`).
    X : array-like of shape (n_samples, n_states)
    y : array-like of shape (n_samples,) or (n_samples, n_inputs)
        The MPC's inputs at ``X``.
    sample_weight : array-like of shape (n_samples,), optional
    region : Polytope, optional
        The polytope to keep invariant; default the MPC's feasible set. It
        should be one the MPC keeps invariant (its feasible set with a
        control-invariant terminal set, ``terminal_set="lqr"``): where the MPC
        itself leaves the region, its labels cannot teach the tree to stay.
    rounds : int, default=5
        Fits at most (the first one included).
    counterexample_weight : float, default=1.0
        Sample weight of every added state.
    spread : {"vertices", "worst"}, default="vertices"
        Which counterexamples are added (:func:`invariance_counterexamples`).
    explicit : ExplicitMPC, optional
        The MPC's critical regions, for the worst-case error of each round
        (computed once when not given and ``worst_case`` is true).
    worst_case : bool, default=True
        Certify ``max |u_tree - u_MPC|`` over the MPC's feasible set in every round.
    tol : float, default=1e-9
        Invariance tolerance (a distance), as in :func:`check_invariance`.
    time_limit : float, optional
        Wall-clock seconds for the whole call; a round that would start after
        it does not.

    Returns
    -------
    RefitResult

    """
    deadline = Deadline(time_limit)
    X = np.asarray(X, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != mpc.n_states:
        raise ValueError(f"refit_until_certified: X must have shape (n_samples, {mpc.n_states}); "
                         f"got {X.shape}.")
    if len(y) != len(X):
        raise ValueError(f"refit_until_certified: y has {len(y)} rows and X {len(X)}.")
    if not np.all(np.isfinite(y)):
        raise ValueError("refit_until_certified: y has NaN or infinite labels; drop the states whose "
                         "QP failed.")
    if int(rounds) != rounds or rounds < 1:
        raise ValueError(f"refit_until_certified: rounds must be a positive integer; got {rounds!r}.")
    if not counterexample_weight > 0:
        raise ValueError("refit_until_certified: counterexample_weight must be positive; got "
                         f"{counterexample_weight!r}.")
    w = np.ones(len(X)) if sample_weight is None else np.asarray(sample_weight, dtype=np.float64).copy()
    if w.shape != (len(X),):
        raise ValueError(f"refit_until_certified: sample_weight must have shape ({len(X)},); got {w.shape}.")
    if region is None:
        region = mpc.feasible_set()
    if not isinstance(region, Polytope):
        raise ValueError(f"refit_until_certified: region must be a Polytope; got {type(region).__name__}.")
    if worst_case and explicit is None:
        from .explicit import explicit_mpc

        explicit = explicit_mpc(mpc)
    single = y.ndim == 1
    out = RefitResult()
    for _ in range(int(rounds)):
        if deadline.expired():
            break
        start = Deadline(None)
        law = clone(estimator).fit(X, y, sample_weight=w)
        inv = check_invariance(law, mpc.A, mpc.B, region, tol=tol, time_limit=deadline.remaining())
        cx, viol = (np.empty((0, mpc.n_states)), np.empty(0))
        if not inv.invariant:
            cx, viol = invariance_counterexamples(law, mpc.A, mpc.B, region, tol=tol, spread=spread)
        labels = np.full((len(cx), mpc.n_inputs), np.nan)
        for i, x in enumerate(cx):
            try:
                labels[i] = mpc.control(x)
            except QPError:
                pass  # a vertex of K where the QP fails numerically: left out, counted
        good = ~np.isnan(labels[:, 0])
        wce = worst_case_error(law, mpc, explicit=explicit) if worst_case else None
        out.rounds.append(RefitRound(law, len(X), inv, cx, viol, labels, int((~good).sum()), wce,
                                     start.elapsed()))
        out.estimator, out.certified = law, inv.invariant
        out.X, out.y, out.sample_weight = X, y, w
        if inv.invariant or not good.any():
            break
        X = np.vstack([X, cx[good]])
        y = np.concatenate([y, labels[good, 0] if single else labels[good]])
        w = np.concatenate([w, np.full(int(good.sum()), float(counterexample_weight))])
    return out
