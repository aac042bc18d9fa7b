r"""Certified range of a fitted law over a box of states.

For every leaf and output the question is the exact minimum and maximum of
the leaf's expression :math:`g(x) = \sum_k c_k \phi_k(x)` over the part of
the box the leaf covers (a box itself, for axis-aligned splits: the closure
of the leaf's region, which has the same infimum and supremum for a
continuous :math:`g`). It is answered by a spatial branch and bound:

* a *lower bound* of :math:`g` on a box comes from interval arithmetic on the
  expression (every function the bases ship is monotone on known pieces, see
  :func:`_interval`), each operation rounded outward by one ulp; for an
  expression that is smooth wherever defined (:func:`_smooth`: polynomials,
  ``exp``, ``sin``, ...) also from the centred form :math:`g(c) - \sum_j
  |G_j| r_j` (:func:`_centred_bound`, :math:`G_j` the interval of
  :math:`\partial g / \partial x_j`), the better of the two; where
  :math:`G_j` has one sign the box shrinks to the face holding its minimum;
* an *upper bound* of the minimum is the value of :math:`g` at the box's
  centre, the best one so far being the incumbent;
* boxes whose lower bound is within ``tol`` of the incumbent are dropped,
  the others are halved along their widest side (relative to the leaf's box),
  at most :data:`CHUNK` at a time, the lowest-bounded first;
* for a leaf cut by oblique splits the region is a polytope, the leaf's box
  intersected with half-spaces :math:`a^T x \ge b` (:class:`Halfspaces`, the
  closure of each branch): boxes that lie outside a half-space are dropped,
  and only points inside the polytope become incumbents, while the interval
  bound of a box that straddles a face stays valid for the part inside.

When no box is left, the true minimum :math:`m^*` satisfies
:math:`\underline{m} \le m^* \le g(x^*)` with :math:`\underline{m}` the
smallest lower bound of the dropped boxes and :math:`g(x^*) - \underline{m}
\le` ``tol``; the maximum is the minimum of :math:`-g`. The reported range is
the certified one, :math:`[\underline{m}, \overline{M}]`, so it is never
narrower than the law's true range, and :math:`x^*` is a state where the
extreme is attained to within ``tol``. Interval arithmetic overestimates
expressions in which a variable appears several times (``x exp(-x)``), but
the overestimate shrinks with the box (like its width for the natural
bound, like its square for the centred one, which is why a smooth law
closes to a tight ``tol`` in few boxes), so the search converges for every
expression it accepts; ``max_boxes`` and a deadline bound its work (the
result then says the tolerance it reached, with ``converged=False``: its
bounds stay certified, only looser).

A law with ``clip_bounds`` is ``clip(g, lo, hi)``: its range is the clipped
range of ``g`` (clipping is monotone), which :func:`output_range` reports
unless asked for the leaves' raw expressions.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import sympy

__all__ = ["Halfspaces", "LeafRange", "OutputRange", "expression_range", "output_range"]


def _out(lo, hi):
    """Round an interval outward by one ulp (the operations' rounding)."""
    return np.nextafter(lo, -np.inf), np.nextafter(hi, np.inf)


def _monotone(fn, lo, hi, increasing=True):
    with np.errstate(all="ignore"):
        a, b = fn(lo), fn(hi)
    return (a, b) if increasing else (b, a)


def _pow(lo, hi, p):
    """Interval of ``x**p`` for a constant ``p``."""
    with np.errstate(all="ignore"):
        if float(p).is_integer():
            n = int(p)
            if n == 0:
                return np.ones_like(lo), np.ones_like(hi)
            if n > 0:
                a, b = lo**n, hi**n
                if n % 2:
                    return a, b
                contains0 = (lo <= 0) & (hi >= 0)
                return np.where(contains0, 0.0, np.minimum(a, b)), np.maximum(a, b)
            # negative integer: 1 / x**|n|
            plo, phi = _pow(lo, hi, -n)
            pole = (plo <= 0) & (phi >= 0)
            a, b = 1.0 / phi, 1.0 / plo
            return np.where(pole, -np.inf, a), np.where(pole, np.inf, b)
        # non-integer power: defined for x >= 0
        lo_c = np.maximum(lo, 0.0)
        a, b = lo_c**p, hi**p
        return (a, b) if p > 0 else (b, a)


def _periodic(lo, hi, fn, peak, trough, period):
    """Interval of ``sin``/``cos``-like ``fn`` with maxima at ``peak + k period``."""
    a, b = fn(lo), fn(hi)
    low, high = np.minimum(a, b), np.maximum(a, b)
    k_peak = np.ceil((lo - peak) / period)
    has_peak = peak + k_peak * period <= hi
    k_trough = np.ceil((lo - trough) / period)
    has_trough = trough + k_trough * period <= hi
    return np.where(has_trough, -1.0, low), np.where(has_peak, 1.0, high)


def _interval(expr, env):
    """``(lo, hi)`` arrays bounding ``expr`` on the boxes of ``env`` (symbol -> (lo, hi))."""
    if expr.is_Symbol:
        return env[expr]
    if expr.is_Number or expr in (sympy.pi, sympy.E):
        v = float(expr)
        shape = next(iter(env.values()))[0].shape
        return _out(np.full(shape, v), np.full(shape, v))
    args = expr.args
    if isinstance(expr, sympy.Add):
        lo, hi = _interval(args[0], env)
        for arg in args[1:]:
            alo, ahi = _interval(arg, env)
            lo, hi = lo + alo, hi + ahi
        return _out(lo, hi)
    if isinstance(expr, sympy.Mul):
        lo, hi = _interval(args[0], env)
        for arg in args[1:]:
            alo, ahi = _interval(arg, env)
            with np.errstate(invalid="ignore"):
                products = np.stack([lo * alo, lo * ahi, hi * alo, hi * ahi])
            products = np.where(np.isnan(products), 0.0, products)  # 0 * inf
            lo, hi = products.min(axis=0), products.max(axis=0)
        return _out(lo, hi)
    if isinstance(expr, sympy.Pow):
        base, exponent = args
        if not exponent.is_Number:
            # b**e = exp(e log b)
            return _interval(sympy.exp(exponent * sympy.log(base)), env)
        lo, hi = _interval(base, env)
        return _out(*_pow(lo, hi, float(exponent)))
    if isinstance(expr, sympy.Mod):
        x, m = args
        if not m.is_Number or float(m) <= 0:
            raise ValueError(f"output_range: cannot bound {expr} (Mod by a non-positive or "
                             "non-constant divisor).")
        m = float(m)
        lo, hi = _interval(x, env)
        same = np.floor(lo / m) == np.floor(hi / m)
        k = np.floor(lo / m)
        return _out(np.where(same, lo - k * m, 0.0), np.where(same, hi - k * m, m))
    if len(args) == 1:
        lo, hi = _interval(args[0], env)
        name = type(expr).__name__
        increasing = {"exp": np.exp, "log": np.log, "asin": np.arcsin, "atan": np.arctan,
                      "sinh": np.sinh, "tanh": np.tanh, "asinh": np.arcsinh,
                      "acosh": np.arccosh, "atanh": np.arctanh}
        if name in increasing:
            fn = increasing[name]
            clip = {"log": (0.0, np.inf), "acosh": (1.0, np.inf), "asin": (-1.0, 1.0),
                    "atanh": (-1.0, 1.0)}.get(name)
            if clip is not None:
                lo, hi = np.clip(lo, *clip), np.clip(hi, *clip)
            return _out(*_monotone(fn, lo, hi))
        if name in ("erf", "erfc"):
            from scipy import special

            fn = special.erf if name == "erf" else special.erfc
            return _out(*_monotone(fn, lo, hi, increasing=name == "erf"))
        if name == "acos":
            return _out(*_monotone(np.arccos, np.clip(lo, -1, 1), np.clip(hi, -1, 1), False))
        if name in ("cosh", "Abs"):
            fn = np.cosh if name == "cosh" else np.abs
            a, b = fn(lo), fn(hi)
            contains0 = (lo <= 0) & (hi >= 0)
            return _out(np.where(contains0, fn(0.0), np.minimum(a, b)), np.maximum(a, b))
        if name == "sin":
            return _out(*_periodic(lo, hi, np.sin, np.pi / 2, -np.pi / 2, 2 * np.pi))
        if name == "cos":
            return _out(*_periodic(lo, hi, np.cos, 0.0, np.pi, 2 * np.pi))
        if name == "tan":
            k = np.floor((lo + np.pi / 2) / np.pi)
            same = np.floor((hi + np.pi / 2) / np.pi) == k
            with np.errstate(all="ignore"):
                return _out(np.where(same, np.tan(lo), -np.inf), np.where(same, np.tan(hi), np.inf))
    raise ValueError(
        f"output_range: no interval rule for {type(expr).__name__} in {expr}; the ranges "
        "of the functions sktree_symbolic.basis.ACCEPTED_FUNCTIONS accepts are known."
    )


SMOOTH = frozenset({"exp", "sin", "cos", "sinh", "cosh", "tanh", "atan", "asinh", "erf",
                    "erfc"})
"""Functions defined and smooth on the whole real line: an expression built from
them, sums, products and integer powers gets the centred bound."""


def _smooth(expr):
    """Whether ``expr`` is differentiable wherever it is defined, with its poles
    (negative integer powers) the only exception: there its gradient's interval
    is infinite and the centred bound falls back to the natural one."""
    if expr.is_Symbol or expr.is_Number or expr in (sympy.pi, sympy.E):
        return True
    if isinstance(expr, sympy.Pow):
        return expr.args[1].is_Integer and _smooth(expr.args[0])
    if isinstance(expr, (sympy.Add, sympy.Mul)) or type(expr).__name__ in SMOOTH:
        return all(_smooth(a) for a in expr.args)
    return False


@functools.lru_cache(maxsize=4096)
def _term_derivative(term, symbol):
    return sympy.diff(term, symbol)


def _derivative(expr, symbol):
    """``d expr / d symbol`` term by term, ``c * phi`` giving ``c * d phi``: a leaf's
    terms are the basis functions times its coefficients, so the derivatives of
    the basis functions are taken once for every leaf and round (``sympy.diff``
    of a whole leaf took most of a range search's time)."""
    out = []
    for term in expr.args if isinstance(expr, sympy.Add) else (expr,):
        coef, rest = term.as_coeff_Mul()
        d = _term_derivative(rest, symbol)
        if d != 0:
            out.append(coef * d)
    return sympy.Add(*out)


def _env(symbols, blo, bhi):
    return {s: (blo[:, j], bhi[:, j]) for j, s in enumerate(symbols)}


def _signed(interval, sign):
    """``(lo, hi)`` of ``sign * g`` from those of ``g``."""
    lo, hi = interval
    return (lo, hi) if sign > 0 else (-hi, -lo)


def _centred_bound(expr, gradient, symbols, blo, bhi, sign, monotone_faces):
    r"""Lower bound of ``sign * g`` on boxes, the better of the natural interval and
    the centred (mean-value) form :math:`g(c) - \sum_j |G_j| r_j`, with :math:`G_j`
    the interval of :math:`\partial g / \partial x_j` on the box, :math:`c` its
    centre and :math:`r_j` its half-widths. The natural bound's overestimate
    shrinks like the box's width, the centred one's like its square, so near an
    extreme the search needs far fewer boxes. With ``monotone_faces`` (a box, no
    half-spaces) a box on which ``g`` is monotone in :math:`x_j` shrinks to the
    face where the minimum is (the minimum over the box is the minimum there).
    Returns ``(lower, blo, bhi)`` with the boxes as shrunk."""
    n, d = blo.shape
    env = _env(symbols, blo, bhi)
    glo, ghi = np.empty((n, d)), np.empty((n, d))
    for j, g in enumerate(gradient):
        with np.errstate(all="ignore"):
            glo[:, j], ghi[:, j] = _signed(_interval(g, env), sign)
    if monotone_faces:
        blo, bhi = blo.copy(), bhi.copy()
        up, down = glo > 0, ghi < 0  # NaN is neither
        bhi[up] = blo[up]
        blo[down] = bhi[down]
        env = _env(symbols, blo, bhi)
    with np.errstate(all="ignore"):
        natural = _signed(_interval(expr, env), sign)[0]
        c = 0.5 * (blo + bhi)
        at_c = _signed(_interval(expr, _env(symbols, c, c)), sign)[0]
        radius = np.nextafter(np.maximum(bhi - c, c - blo), np.inf)
        terms = np.where(radius > 0, np.maximum(np.abs(glo), np.abs(ghi)) * radius, 0.0)
        # the terms are non-negative: a relative margin covers the rounding of the sum
        spread = np.nextafter(terms.sum(axis=1) * (1 + 4 * (d + 1) * np.finfo(float).eps), np.inf)
        centred = np.nextafter(at_c - spread, -np.inf)
    centred = np.where(np.isnan(centred), -np.inf, centred)
    return np.where(centred > natural, centred, natural), blo, bhi


@dataclass
class OutputRange:
    """Certified range of one expression over a box.

    Attributes
    ----------
    lower, upper : float
        Certified bounds: the expression's infimum is at least ``lower`` and
        its supremum at most ``upper``.
    min_value, max_value : float
        Values attained at ``argmin`` and ``argmax``, within ``tol`` of the
        true extremes (``min_value - lower <= tol``).
    argmin, argmax : ndarray of shape (n_features,)
        States where they are attained.
    tol : float
        The tolerance reached (``max(min_value - lower, upper - max_value)``).
    converged : bool
        Whether both searches closed to the requested tolerance. When
        ``False`` (``stopped_by`` says why) ``lower`` and ``upper`` are still
        certified bounds, only looser: ``tol`` says by how much at most.
    stopped_by : {None, "max_boxes", "time_limit"}
        What stopped a search before it closed (``None`` when it converged).
    """

    lower: float
    upper: float
    min_value: float
    max_value: float
    argmin: np.ndarray
    argmax: np.ndarray
    tol: float
    converged: bool = True
    stopped_by: str | None = None


class Halfspaces:
    """The closure of a leaf's region cut by oblique splits: ``a_i . x >= b_i`` rows.

    A left branch ``a . x < b`` is stored as ``-a . x >= -b`` (its closure).
    """

    def __init__(self, A, b):
        self.A = np.asarray(A, dtype=np.float64).reshape(-1, len(A[0]) if len(A) else 0)
        self.b = np.asarray(b, dtype=np.float64)

    def contains(self, P):
        """Which rows of ``P`` lie in the region (within a rounding margin)."""
        if not self.b.size:
            return np.ones(P.shape[0], dtype=bool)
        slack = P @ self.A.T - self.b
        return np.all(slack >= -1e-12 * (1 + np.abs(self.b)), axis=1)

    def misses(self, blo, bhi):
        """Which boxes lie entirely outside the region (some row fails on all of the box)."""
        if not self.b.size:
            return np.zeros(blo.shape[0], dtype=bool)
        top = np.where(self.A > 0, 1.0, 0.0)
        # max over the box of a . x: upper corner where a > 0, lower where a < 0
        largest = bhi @ (self.A * top).T + blo @ (self.A * (1 - top)).T
        return np.any(largest < self.b - 1e-12 * (1 + np.abs(self.b)), axis=1)


CHUNK = 4096
"""Most boxes one step of the search bounds at once: the lowest-bounded open
boxes first (best first), so a step's work, and so the delay before the
search looks at its deadline again, stays small however many boxes are open."""


def _minimize(point, bound, lo, hi, tol, max_boxes, region=None, deadline=None):
    """Branch and bound for the minimum of ``point`` over ``[lo, hi]`` (module docstring),
    within ``region`` (:class:`Halfspaces`) when given: boxes outside it are dropped
    and only points inside it are incumbents. ``bound(lo, hi)`` gives a lower bound
    per box and the boxes, possibly shrunk to a part holding their minimum (the
    incumbents are the shrunk boxes' centres). Returns ``(lower, value, x, stopped_by)``
    (``stopped_by`` is ``None``, ``"max_boxes"`` or ``"time_limit"``: ``deadline``,
    a :class:`~sktree_symbolic._problem.Deadline`, is looked at after every step
    of at most :data:`CHUNK` boxes), or ``None`` when the region misses the box."""
    width0 = np.where(hi > lo, hi - lo, 1.0)
    inside = (lambda P: np.ones(P.shape[0], dtype=bool)) if region is None else region.contains
    # Incumbent from the centre and the corners of the box (cheap, often extreme).
    d = lo.size
    corners = np.array(np.meshgrid(*[[lo[j], hi[j]] for j in range(d)])).reshape(d, -1).T \
        if d <= 10 else np.vstack([lo, hi])
    starts = np.vstack([0.5 * (lo + hi), corners])
    values = np.where(inside(starts), point(starts), np.inf)
    best = int(np.argmin(values))
    best_value, best_x = float(values[best]), starts[best].copy()
    # The open boxes, each with a lower bound inherited from its parent.
    open_lo, open_hi = lo[None, :].copy(), hi[None, :].copy()
    open_bound = np.array([-np.inf])
    pruned_lower = np.inf
    n_boxes = 0
    stopped_by = None
    while open_lo.shape[0]:
        if region is not None:
            keep = ~region.misses(open_lo, open_hi)
            open_lo, open_hi, open_bound = open_lo[keep], open_hi[keep], open_bound[keep]
            if not open_lo.shape[0]:
                break
        if open_lo.shape[0] > CHUNK:
            take = np.zeros(open_lo.shape[0], dtype=bool)
            take[np.argpartition(open_bound, CHUNK)[:CHUNK]] = True
        else:
            take = np.ones(open_lo.shape[0], dtype=bool)
        # (bound may shrink a box to the part that holds its minimum)
        lower, boxes_lo, boxes_hi = bound(open_lo[take], open_hi[take])
        lower = np.maximum(lower, open_bound[take])  # a sub-box's minimum is its parent's at least
        open_lo, open_hi, open_bound = open_lo[~take], open_hi[~take], open_bound[~take]
        centres = 0.5 * (boxes_lo + boxes_hi)
        values = np.where(inside(centres), point(centres), np.inf)
        j = int(np.argmin(values)) if np.isfinite(values).any() else -1
        if j >= 0 and values[j] < best_value:
            best_value, best_x = float(values[j]), centres[j].copy()
        drop = ~(lower < best_value - tol)
        waiting = ~(open_bound < best_value - tol)  # a better incumbent settles them too
        if drop.any():
            pruned_lower = min(pruned_lower, float(lower[drop].min()))
        if waiting.any():
            pruned_lower = min(pruned_lower, float(open_bound[waiting].min()))
            open_lo, open_hi, open_bound = open_lo[~waiting], open_hi[~waiting], open_bound[~waiting]
        boxes_lo, boxes_hi, lower = boxes_lo[~drop], boxes_hi[~drop], lower[~drop]
        n_boxes += boxes_lo.shape[0]
        if not boxes_lo.shape[0] and not open_lo.shape[0]:
            break
        if n_boxes > max_boxes:
            stopped_by = "max_boxes"
        elif deadline is not None and deadline.expired():
            stopped_by = "time_limit"
        if stopped_by is not None:
            # the open boxes' bounds keep the result certified, only looser
            pruned_lower = min(pruned_lower, float(lower.min(initial=np.inf)),
                               float(open_bound.min(initial=np.inf)))
            break
        # Halve every box along its widest side, relative to the start box.
        axis = np.argmax((boxes_hi - boxes_lo) / width0, axis=1)
        rows = np.arange(boxes_lo.shape[0])
        mid = 0.5 * (boxes_lo[rows, axis] + boxes_hi[rows, axis])
        left_hi, right_lo = boxes_hi.copy(), boxes_lo.copy()
        left_hi[rows, axis] = mid
        right_lo[rows, axis] = mid
        open_lo = np.vstack([open_lo, boxes_lo, right_lo])
        open_hi = np.vstack([open_hi, left_hi, boxes_hi])
        open_bound = np.concatenate([open_bound, lower, lower])
    if best_value == np.inf:  # no state of the region (where defined) was found
        return None
    return min(pruned_lower, best_value), best_value, best_x, stopped_by


def _as_expression(expr, symbols):
    """``expr`` as a sympy expression, never by evaluating a string: ``lambdify``
    would paste a string into the code it runs."""
    from .basis import _parse_expression

    if isinstance(expr, str):
        return _parse_expression(expr, list(symbols), owner="expression_range")
    if isinstance(expr, sympy.Expr):
        return expr
    if isinstance(expr, (int, np.integer)) and not isinstance(expr, bool):
        return sympy.Integer(int(expr))
    if isinstance(expr, (float, np.floating)):
        return sympy.Float(float(expr))
    raise TypeError(f"expression_range: expr must be a sympy expression, a string or a real "
                    f"number; got {type(expr).__name__}.")


def expression_range(expr, symbols, lo, hi, tol=1e-6, max_boxes=200_000, region=None,
                     deadline=None):
    """Certified range of the sympy expression ``expr`` over the box ``[lo, hi]``
    (intersected with ``region``, a :class:`Halfspaces`, when given).

    Parameters
    ----------
    expr : sympy.Expr, str or real number
        A string is read with the grammar of
        :class:`~sktree_symbolic.FunctionBasis` in the names of ``symbols``
        (nothing in it is evaluated).
    symbols : list of sympy.Symbol
        One per coordinate of the box.
    lo, hi : array-like of shape (n_features,)
    tol : float, default=1e-6
        Absolute tolerance of the extremes.
    max_boxes : int, default=200_000
        Work bound of each of the two searches.
    region : Halfspaces or None
        Halfspaces the states must also satisfy (a leaf's oblique splits).
    deadline : Deadline or None
        Stops both searches once it has passed (an unconverged result).

    Returns
    -------
    OutputRange or None
        ``None`` when ``region`` misses the box.
    """
    from .basis import _numpy_modules

    expr = _as_expression(expr, symbols)
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    fn = sympy.lambdify(symbols, expr, modules=_numpy_modules())

    def point(P, sign=1.0):
        with np.errstate(all="ignore"):
            v = sign * np.broadcast_to(np.asarray(fn(*P.T), dtype=np.float64), (P.shape[0],))
        return np.where(np.isnan(v), np.inf, v)  # never an incumbent where undefined

    gradient = [_derivative(expr, s) for s in symbols] if _smooth(expr) else None

    def bound(blo, bhi, sign=1.0):
        if expr.is_Number:
            return np.full(blo.shape[0], sign * float(expr)), blo, bhi
        if gradient is None:
            return _signed(_interval(expr, _env(symbols, blo, bhi)), sign)[0], blo, bhi
        return _centred_bound(expr, gradient, symbols, blo, bhi, sign, region is None)

    low = _minimize(point, bound, lo, hi, tol, max_boxes, region, deadline)
    if low is None:
        return None
    lower, min_value, argmin, low_stop = low
    neg_upper, neg_max, argmax, high_stop = _minimize(
        lambda P: point(P, -1.0), lambda a, b: bound(a, b, -1.0), lo, hi, tol, max_boxes,
        region, deadline)
    upper, max_value = -neg_upper, -neg_max
    stopped_by = low_stop or high_stop
    return OutputRange(lower, upper, min_value, max_value, argmin, argmax,
                       _reached(lower, upper, min_value, max_value), stopped_by is None,
                       stopped_by)


@dataclass
class LeafRange:
    """The certified range of one leaf's expression over its part of the box.

    Attributes
    ----------
    leaf : int
        Leaf id in ``tree_``.
    box : ndarray of shape (n_features, 2)
        The leaf's region within the box (its closure).
    outputs : list of OutputRange
        One per output.
    """

    leaf: int
    box: np.ndarray
    outputs: list


def output_range(model, bounds, tol=1e-6, max_boxes=200_000, clipped=True, deadline=None):
    """Certified range of a fitted law over a box of states, leaf by leaf.

    See :meth:`sktree_symbolic.SymbolicTreeRegressor.output_range`; ``deadline``
    (a :class:`~sktree_symbolic._problem.Deadline`) stops the searches.
    """
    from sklearn.utils.validation import check_is_fitted

    from .export import leaf_expressions

    check_is_fitted(model, "tree_")
    box = np.asarray(bounds, dtype=np.float64)
    p = model.n_features_in_
    if box.shape != (p, 2) or not np.all(np.isfinite(box)) or np.any(box[:, 0] > box[:, 1]):
        raise ValueError(
            f"bounds must be finite (lower, upper) pairs, one per feature: an array of shape "
            f"({p}, 2) with lower <= upper; got {bounds!r}."
        )
    if not (isinstance(tol, (int, float)) and tol > 0):
        raise ValueError(f"tol must be a positive number; got {tol!r}.")
    symbols = [sympy.Symbol(f"x{j}", real=True) for j in range(p)]
    exprs = leaf_expressions(model, symbols=symbols)
    out = []
    for leaf, lo, hi, region in _leaf_regions(model.tree_, box):
        expr = exprs[leaf]
        per_output = list(expr) if isinstance(expr, sympy.MatrixBase) else [expr]
        ranges = [expression_range(e, symbols, lo, hi, tol, max_boxes, region, deadline)
                  for e in per_output]
        if any(r is None for r in ranges):
            continue  # the leaf's region misses the box
        if clipped and getattr(model, "clip_bounds_", None) is not None:
            ranges = [_clip(r, *b, tol) for r, b in zip(ranges, model.clip_bounds_, strict=True)]
        out.append(LeafRange(int(leaf), np.column_stack([lo, hi]), ranges))
    return out


def _reached(lower, upper, min_value, max_value):
    """The tolerance of a range (0 on a side where an unbounded extreme is attained)."""
    return max(0.0 if min_value == lower else min_value - lower,
               0.0 if max_value == upper else upper - max_value)


def _clip(r, lo, hi, tol):
    """The range of ``clip(g, lo, hi)`` from the range ``r`` of ``g``: clipping is
    monotone, so it maps the extremes (and their states) to the clipped law's, and
    1-Lipschitz, so the tolerance can only shrink (a search stopped early may
    still give the clipped range to ``tol``, when the open part lies beyond a bound)."""
    lower, upper, min_value, max_value = np.clip([r.lower, r.upper, r.min_value, r.max_value],
                                                 lo, hi).tolist()
    reached = _reached(lower, upper, min_value, max_value)
    converged = r.converged or reached <= tol
    return OutputRange(lower, upper, min_value, max_value, r.argmin, r.argmax, reached,
                       converged, None if converged else r.stopped_by)


def _leaf_regions(tree, box):
    """``(leaf, lo, hi, region)``: each leaf's box (axis splits cut it) and, for its
    oblique splits, the :class:`Halfspaces` the states must also satisfy."""
    from ._tree import leaf_paths

    p = box.shape[0]
    for leaf, path in leaf_paths(tree):
        lo, hi = box[:, 0].copy(), box[:, 1].copy()
        rows, rhs = [], []
        empty = False
        for cond in path:
            if not cond.is_oblique:
                f, t = cond.feature, cond.threshold
                if cond.right:
                    empty |= hi[f] < t
                    lo[f] = max(lo[f], t)
                else:
                    empty |= lo[f] >= t
                    hi[f] = min(hi[f], t)
                continue
            a = np.zeros(p)
            for f, w in cond.terms():
                a[f] = w
            sign = 1.0 if cond.right else -1.0
            rows.append(sign * a)
            rhs.append(sign * cond.threshold)
        if empty:
            continue
        yield leaf, lo, hi, (Halfspaces(rows, rhs) if rows else None)
