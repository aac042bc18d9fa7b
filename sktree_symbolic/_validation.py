"""Checks of the user's data and bounds, before anything is scaled or solved.

Each function takes a parameter as the user gave it and returns it parsed,
or raises a ``ValueError`` that names the argument, what was wrong and what
to do.
"""

from __future__ import annotations

from numbers import Real

import numpy as np

__all__ = ["NEARLY_CONSTANT_SPREAD", "FAR_FEATURE_SPREAD", "check_target", "as_bounds",
           "clip_bounds", "output_weights", "prediction_box", "check_basis_spread"]

NEARLY_CONSTANT_SPREAD = 1e-8
"""A basis column whose values on the training data vary by less than this
share of its largest magnitude is, scaled to a unit maximum (as every solver
sees it: :mod:`sktree_symbolic._problem`), the constant function to within
that share. Two such columns (the constant among them) cannot be told apart
by the leaf LPs, whose tolerances are about 1e-9: ``fit`` refuses the basis
(:func:`check_basis_spread`; measurements in the user guide, "Solvers and
their options")."""

FAR_FEATURE_SPREAD = 1e-4
"""The error of :data:`NEARLY_CONSTANT_SPREAD` names the features whose spread
on the training data is below this share of their magnitude (their powers and
products are then almost constant)."""


def check_target(y):
    """Refuse targets that are not numbers, with the reason (before numpy fails)."""
    arr = np.asarray(y)
    if arr.dtype.kind in "US" or (arr.dtype.kind == "O" and arr.size and any(
            isinstance(v, (str, bytes)) for v in arr.ravel()[:100])):
        sample = str(arr.ravel()[0])
        raise ValueError(
            f"y must hold numbers (the control actions or targets); got strings such as "
            f"{sample!r}. Convert them to floats first."
        )
    if arr.dtype.kind == "b":
        # A 0/1 target is a number here (as for DecisionTreeRegressor).
        return arr.astype(np.float64)
    return y


def as_bounds(value, name, must_contain_zero):
    """Parse a scalar ``b`` (meaning ``[-b, b]``) or a pair ``(lo, hi)``."""
    if value is None:
        return None
    if isinstance(value, Real) and not isinstance(value, bool):
        lo, hi = -float(value), float(value)
    else:
        try:
            lo, hi = (float(v) for v in value)
        except (TypeError, ValueError):
            raise ValueError(
                f"{name} must be a positive number b (for [-b, b]) or a pair (lower, "
                f"upper); got {value!r}."
            ) from None
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi:
        raise ValueError(
            f"{name} must be finite with lower < upper; got ({lo!r}, {hi!r})."
        )
    if must_contain_zero and not lo <= 0.0 <= hi:
        raise ValueError(
            f"{name}=({lo!r}, {hi!r}) must contain 0: branching nodes carry zero "
            "coefficients (the paper's eq. 7). Use a pair with lower <= 0 <= upper."
        )
    return lo, hi


def clip_bounds(value, n_out):
    """``clip_bounds`` as an array ``(n_out, 2)`` with infinite open sides, or ``None``."""
    if value is None:
        return None
    try:
        raw = np.array(value, dtype=object)
        is_open = raw == None  # noqa: E711 - elementwise: None leaves a side open
        b = np.where(is_open, np.nan, raw).astype(np.float64)
    except (TypeError, ValueError):
        b = None
    if b is not None and np.any(np.isnan(b) & ~is_open):
        b = None  # a NaN bound is a mistake, not an open side
    if b is not None and b.shape == (2,):
        b = np.tile(b, (n_out, 1))
    if b is not None and b.shape == (n_out, 2):
        lo = np.where(np.isnan(b[:, 0]), -np.inf, b[:, 0])
        hi = np.where(np.isnan(b[:, 1]), np.inf, b[:, 1])
        if np.all(lo < hi) and not np.any(lo == np.inf) and not np.any(hi == -np.inf):
            return np.column_stack([lo, hi])
    raise ValueError(
        f"clip_bounds must be a pair (lower, upper) for every output or one pair per "
        f"output (shape ({n_out}, 2)), with lower < upper (None or -inf / inf for an "
        f"open side, never NaN); got {value!r}."
    )


def output_weights(value, Y, w):
    """``output_weights`` checked, or by default each output's inverse scale (its
    weighted mean absolute deviation from its median; 1 for one output)."""
    n_out = Y.shape[1]
    if value is not None:
        ow = np.asarray(value, dtype=np.float64).reshape(-1)
        if ow.shape != (n_out,) or not np.all(np.isfinite(ow)) or np.any(ow <= 0):
            raise ValueError(
                f"output_weights must hold {n_out} positive finite numbers (one per "
                f"output); got {value!r}."
            )
        return ow
    if n_out == 1:
        return np.ones(1)
    scale = np.array([w @ np.abs(Y[:, o] - np.median(Y[:, o])) for o in range(n_out)])
    return 1.0 / np.where(scale > 0, scale, 1.0)


def prediction_box(bounds_on, prediction_bounds, X):
    """The box where ``prediction_bounds_on`` enforces the bounds, or ``None`` for "samples".

    ``"box"`` is the training data's bounding box; an array is checked to be
    one finite ``(lower, upper)`` pair per feature.
    """
    if isinstance(bounds_on, str) and bounds_on == "samples":
        return None
    if prediction_bounds is None:
        what = repr(bounds_on) if isinstance(bounds_on, str) else "<a box>"
        raise ValueError(
            f"prediction_bounds_on={what} enforces prediction_bounds over a box of states, but "
            "prediction_bounds is None. Set prediction_bounds=(lower, upper), or "
            "prediction_bounds_on='samples'."
        )
    if isinstance(bounds_on, str):  # "box"
        return np.column_stack([X.min(axis=0), X.max(axis=0)])
    try:
        box = np.asarray(bounds_on, dtype=np.float64)
    except (TypeError, ValueError):
        box = np.zeros(0)
    if box.shape != (X.shape[1], 2) or not np.all(np.isfinite(box)) or np.any(
            box[:, 0] > box[:, 1]):
        raise ValueError(
            f"prediction_bounds_on must be 'samples', 'box' or a box: finite (lower, upper) "
            f"pairs, one per feature, an array of shape ({X.shape[1]}, 2) with lower <= "
            f"upper; got {bounds_on!r}."
        )
    return box


def check_basis_spread(X, Phi, names):
    """Refuse a basis with two or more almost constant columns (:data:`NEARLY_CONSTANT_SPREAD`).

    ``names`` are the basis functions' names, for the error.
    """
    size = np.abs(Phi).max(axis=0) if len(Phi) else np.zeros(Phi.shape[1])
    nonzero = size > 0
    spread = np.full(Phi.shape[1], np.inf)
    spread[nonzero] = np.ptp(Phi[:, nonzero], axis=0) / size[nonzero]
    flat = np.flatnonzero(spread < NEARLY_CONSTANT_SPREAD)
    if flat.size < 2:  # one almost constant column is a constant, well scaled
        return
    varying = [k for k in flat if spread[k] > 0]
    if not varying:  # exact duplicates of a constant: degenerate, but not ill-conditioned
        return
    k = min(varying, key=lambda j: spread[j])
    # the usual cause: features whose distance from 0 dwarfs their spread
    x_size, x_spread = np.abs(X).max(axis=0), np.ptp(X, axis=0)
    far = [f for f in range(X.shape[1]) if 0 < x_spread[f] < FAR_FEATURE_SPREAD * x_size[f]]
    where = ""
    if far:
        f = min(far, key=lambda g: x_spread[g] / x_size[g])
        where = (f" Features {far} lie far from 0 against their spread (e.g. feature {f} "
                 f"within [{float(X[:, f].min())!r}, {float(X[:, f].max())!r}]).")
    raise ValueError(
        f"The basis functions {[str(names[j]) for j in flat]} are almost constant on the "
        f"training data: e.g. {str(names[k])!r} varies by {spread[k]:.1g} of its magnitude "
        f"(below NEARLY_CONSTANT_SPREAD={NEARLY_CONSTANT_SPREAD:g}), so, scaled to a unit "
        "maximum, they are the same function to within the leaf LPs' tolerances and no "
        f"fit of them would be reliable.{where} Centre the features before fitting (e.g. "
        "X - X.mean(axis=0), and the same shift before predict), or choose a basis without "
        "such functions."
    )
