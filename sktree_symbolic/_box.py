"""``prediction_bounds_on="box"``: prediction bounds over a box of states, by cutting planes.

The fit is repeated; after each fit a certified range search
(:mod:`sktree_symbolic._range`) finds the states of the box where a leaf's
expression leaves ``prediction_bounds``, and those states join the problem
as constraint points (the bounds hold there, with no error term), until the
range lies within the bounds to :data:`BOX_TOLERANCE` or
:data:`MAX_BOX_ROUNDS` rounds have run (user guide, "Trusting a fitted law").
"""

from __future__ import annotations

import warnings

import numpy as np

from ._fit_warnings import UncertifiedBoundsWarning

__all__ = ["MAX_BOX_ROUNDS", "BOX_TOLERANCE", "fit_over_box"]

MAX_BOX_ROUNDS = 30
"""Most re-solves of ``prediction_bounds_on="box"`` (each adds the states where
the law leaves the bounds as constraint points)."""

BOX_TOLERANCE = 1e-6
"""``prediction_bounds_on="box"``: how far (relative to the bounds' magnitude)
the law may leave ``prediction_bounds`` inside the box."""


def fit_over_box(model, fit_once, box, prediction_bounds, deadline):
    """Refit ``model`` until its leaves keep ``prediction_bounds`` over ``box``.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        Receives ``prediction_range_``, ``prediction_range_tol_``,
        ``prediction_bounds_certified_`` and ``n_constraint_points_``.
    fit_once : callable
        ``fit_once(constraint_X)`` fits ``model`` with the prediction bounds
        also holding at the states ``constraint_X`` (user units).
    box : ndarray of shape (n_features, 2)
    prediction_bounds : (float, float)
    deadline : Deadline
        The fit's clock; the range searches run within it too.

    Only the last round's warnings reach the caller; an uncertified law adds
    an :class:`~sktree_symbolic.UncertifiedBoundsWarning`.
    """
    constraint_X = np.zeros((0, box.shape[0]))
    model.n_constraint_points_ = 0
    for round_ in range(1, MAX_BOX_ROUNDS + 1):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            fit_once(constraint_X)
            points, stopped = _violations(model, box, prediction_bounds, deadline)
            certified = model.prediction_bounds_certified_
            final = certified or not len(points) or round_ == MAX_BOX_ROUNDS or deadline.expired()
            if final and not certified:
                _warn_uncertified(model, round_, len(constraint_X), prediction_bounds, points,
                                  stopped)
        if final:
            for w_ in caught:  # only the last round's warnings matter
                warnings.warn_explicit(w_.message, w_.category, w_.filename, w_.lineno)
            return
        constraint_X = np.vstack([constraint_X, points])
        model.n_constraint_points_ = len(constraint_X)


def _violations(model, box, prediction_bounds, deadline):
    """States of the box where a leaf's expression leaves the bounds (attained
    extremes) and what stopped a range search early (a set of reasons); sets
    ``prediction_range_`` and whether it lies within the bounds."""
    from ._range import output_range

    lo, hi = prediction_bounds
    tol = BOX_TOLERANCE * max(abs(lo), abs(hi), 1e-300)
    # The raw expressions: the leaf LP constrains them, not the clipped law.
    ranges = output_range(model, box, tol=0.1 * tol, clipped=False, deadline=deadline)
    points = []
    for leaf in ranges:
        for o in leaf.outputs:
            # a search closed to 0.1 tol without such a point certifies the bound to tol
            if o.min_value < lo - 0.9 * tol:
                points.append(o.argmin)
            if o.max_value > hi + 0.9 * tol:
                points.append(o.argmax)
    outputs = [[leaf.outputs[k] for leaf in ranges] for k in range(model.n_outputs_)]
    model.prediction_range_ = np.array(
        [[min(o.lower for o in out), max(o.upper for o in out)] for out in outputs])
    model.prediction_range_tol_ = np.array([max(o.tol for o in out) for out in outputs])
    model.prediction_bounds_certified_ = bool(
        np.all(model.prediction_range_[:, 0] >= lo - tol)
        and np.all(model.prediction_range_[:, 1] <= hi + tol))
    stopped = {o.stopped_by for out in outputs for o in out} - {None}
    return np.array(points).reshape(-1, box.shape[0]), stopped


def _warn_uncertified(model, rounds, n_points, prediction_bounds, points, stopped):
    """The last round of ``prediction_bounds_on="box"`` left the bounds uncertified."""
    bounds = tuple(float(b) for b in prediction_bounds)
    ranges = model.prediction_range_.tolist()
    if len(points):
        why = (f"the law still leaves prediction_bounds={bounds} inside the box, e.g. at "
               f"{points[0].tolist()} (certified range {ranges})")
    else:
        why = (f"the range search stopped ({' and '.join(sorted(stopped)) or 'at tol'}) before it "
               f"certified prediction_bounds={bounds}: the law keeps them at every state "
               f"it tried, but its certified range is {ranges} (tolerance reached "
               f"{model.prediction_range_tol_.tolist()})")
    warnings.warn(
        f"prediction_bounds_on='box': after {rounds} rounds ({n_points} constraint points) "
        f"{why}; the law is returned as it is, with prediction_bounds_certified_=False. "
        "Raise time_limit or widen the bounds.",
        UncertifiedBoundsWarning, stacklevel=4)

