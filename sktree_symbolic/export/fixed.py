"""Fixed-point form of a polynomial law: scaling, integer program, certified error.

A law whose leaves are polynomials in the state (sums of products and
integer powers of the inputs, the ``linear``, ``polynomial`` and ``cubic``
presets) is computed by the generated C code in integers only: no floating
point, no division, only additions, multiplications and arithmetic right
shifts. :func:`fixed_point_law` designs that integer program for a box of
states and a format ``Q0.n`` (``"q15"``: ``int16_t`` inputs and outputs,
``int32_t`` arithmetic; ``"q31"``: ``int32_t`` and ``int64_t``; ``"q<n>"``
for ``1 <= n <= 31``), and bounds its error against the exact law.

Scaling
-------
Input ``j`` is normalised to ``z_j = (x_j - c_j) / h_j`` with ``c_j`` the
box's centre and ``h_j`` its half-width widened by ``2**(1 - n)``, so that the
whole box maps strictly inside the format's range ``[-1, 1 - 2**-n]`` and the
quantiser ``q_j = round(z_j * 2**n)`` never saturates inside the box. Output
``o`` is ``y_o = c_o + s_o * Y_o * 2**-n``, with ``[c_o - s_o, c_o + s_o]``
the law's certified range over the box (interval bounds of every leaf over
its part of the box, clipped to ``clip_bounds_``) widened the same way.

Integer program
---------------
A split ``x_f >= t`` becomes ``q_f >= T`` with ``T = ceil(t_z * 2**n)`` (``t_z``
the normalised threshold, computed in exact rational arithmetic): the
integer code routes a quantised state exactly as the law routes the state it
stands for, ``x_hat = c + h q 2**-n``. Each leaf is re-expanded, exactly,
around its own (quantised) centre ``QC``: ``d_j = q_j - QC_j`` is exact, and
the leaf's polynomial in ``d`` has coefficients of the size of the leaf's
output variation instead of the large, cancelling coefficients of an
expansion about the box's centre. A monomial of degree ``k >= 2`` is the
product of a monomial of degree ``k - 1`` and one ``d_j``, shifted right by
``n`` (a floor). Per leaf and output, coefficients are ``B = round(beta *
2**F)`` with the largest ``F`` for which interval arithmetic over the leaf's
integer box proves that no product, partial sum or rounding offset
leaves the arithmetic type; the constant is ``round(beta_0 * 2**(F + n))``
plus the rounding offset ``2**(F - 1)``, and the result is ``A >> F``, then
clipped to the quantised ``clip_bounds_`` and saturated to the format.

Certified error
---------------
For a state ``x`` in the box whose quantised state stays in the same leaf,
``|y_fixed - y_law|`` is at most that leaf's ``away`` bound, the sum of the
exact interval bounds of

* the input quantisation, ``|P(d_hat) - P(d)| <= sum_j delta sup|dP/dd_j|``
  with ``delta = 2**(-n-1)`` (plus ``2**-50`` for the float64 quantiser),
* the coefficients' rounding, ``gamma_0 + sum_m gamma_m d_hat^m`` (each
  ``gamma`` known exactly),
* the truncation of every product, propagated through the monomial chain
  and multiplied by the quantised coefficients,
* the rounding of the result (half a unit of the last place),

times ``s_o``, plus ``2**-40 * (|c_o| + s_o * (1 + sum|beta|))`` for the
float64 rounding of ``predict`` and of the dequantisation. Clipping and
saturation never increase the error: the law's value lies inside both
(the format holds the certified range) and both are 1-Lipschitz.

A state within one unit of the last place of a split threshold may be
quantised to the other side: the integer code then evaluates another
leaf. For every pair of leaves ``(A, B)`` where that can happen (a state of
``A`` within ``delta`` of a quantised state of ``B``), the ``crossing`` bound
is ``B``'s arithmetic error plus the largest difference between ``B``'s
value near the boundary and ``A``'s (interval bounds over the thin slab):
for a law that jumps at a split, it is essentially the jump. ``bound`` is
the maximum of both over the whole box; ``bound_away`` the maximum of the
``away`` bounds, which holds for every state whose quantised state is routed
to its own leaf (all but the states within ``2**-n * h_f`` of a threshold).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
import sympy
from sklearn.utils.validation import check_is_fitted

from .._tree import leaf_paths
from .text import _basis_expressions, _clip_bounds

__all__ = ["FixedPointLaw", "fixed_point_law", "parse_fixed_dtype"]

_SLACK = Fraction(1, 2**40)


# ---------------------------------------------------------------- formats
@dataclass(frozen=True)
class _Format:
    n: int  # fraction bits of Q0.n
    io_bits: int  # width of inputs and outputs: 8, 16 or 32
    acc_bits: int  # width of the arithmetic: 32 or 64

    @property
    def io_type(self):
        return f"int{self.io_bits}_t"

    @property
    def acc_type(self):
        return f"int{self.acc_bits}_t"

    @property
    def lo(self):
        return -(2**self.n)

    @property
    def hi(self):
        return 2**self.n - 1

    @property
    def np_io(self):
        return {8: np.int8, 16: np.int16, 32: np.int32}[self.io_bits]


def parse_fixed_dtype(dtype):
    """The format of ``"q15"``, ``"q31"`` or ``"q<n>"`` (``1 <= n <= 31``); ``None`` otherwise."""
    match = re.fullmatch(r"q([0-9]{1,2})", dtype) if isinstance(dtype, str) else None
    if match is None:
        return None
    n = int(match.group(1))
    if not 1 <= n <= 31:
        raise ValueError(f"dtype={dtype!r}: a fixed-point format q<n> needs 1 <= n <= 31 fraction "
                         "bits (q15: int16_t, q31: int32_t).")
    io_bits = 8 if n <= 7 else (16 if n <= 15 else 32)
    # Products of two Q0.n values must fit: 2n + 1 bits.
    acc_bits = 32 if 2 * n + 2 <= 32 else 64
    return _Format(n, io_bits, acc_bits)


# ---------------------------------------------------------------- exact intervals
def _imul(a, b):
    p = (a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1])
    return min(p), max(p)


def _iadd(a, b):
    return a[0] + b[0], a[1] + b[1]


def _ipow(a, k):
    if k == 0:
        return Fraction(1), Fraction(1)
    lo, hi = a[0] ** k, a[1] ** k
    if k % 2 == 0:
        if a[0] <= 0 <= a[1]:
            return Fraction(0), max(lo, hi)
        return min(lo, hi), max(lo, hi)
    return lo, hi


def _iscale(c, a):
    return (c * a[0], c * a[1]) if c >= 0 else (c * a[1], c * a[0])


def _mono_interval(exps, box):
    out = (Fraction(1), Fraction(1))
    for j, k in enumerate(exps):
        if k:
            out = _imul(out, _ipow(box[j], k))
    return out


def _poly_interval(poly, box):
    """Interval of ``sum c * d**e`` (``poly``: {exps: Fraction}) over a box of intervals."""
    out = (Fraction(0), Fraction(0))
    for exps, c in poly.items():
        out = _iadd(out, _iscale(c, _mono_interval(exps, box)))
    return out


def _derivative(poly, j):
    out = {}
    for exps, c in poly.items():
        if exps[j]:
            e = list(exps)
            e[j] -= 1
            out[tuple(e)] = out.get(tuple(e), 0) + c * exps[j]
    return out


def _clip_interval(a, lo, hi):
    f = (lambda v: v) if lo is None else (lambda v: max(v, lo))
    g = (lambda v: v) if hi is None else (lambda v: min(v, hi))
    return g(f(a[0])), g(f(a[1]))


def _absmax(a):
    return max(abs(a[0]), abs(a[1]))


def _floor_div_pow2(v, n):
    return Fraction(math.floor(v / 2**n))


# ---------------------------------------------------------------- polynomials
def _exact(value):
    return sympy.Rational(*float(value).as_integer_ratio())


def _refused(expr):
    """A description of the first part of ``expr`` integer arithmetic cannot compute."""
    for node in sympy.preorder_traversal(expr):
        if isinstance(node, sympy.Function) or isinstance(node, sympy.Mod):
            return f"the function {type(node).__name__.lower()} ({node})"
        if node.is_Pow and not (node.exp.is_Integer and node.exp >= 0):
            kind = "a division" if node.exp.is_negative else "a fractional power"
            return f"{kind} ({node})"
    return f"the expression {expr}"


def _basis_polys(model, syms, used):
    """Each used basis function as a sympy Poly in ``syms`` with exact rational coefficients."""
    exprs = _basis_expressions(model, syms, "to_c with a fixed-point dtype")
    polys = {}
    for k in used:
        e = exprs[k]
        e = e.replace(lambda a: a.is_number and not a.is_Rational, lambda a: _exact(float(a)))
        if not e.is_polynomial(*syms):
            raise ValueError(
                f"to_c: a fixed-point dtype computes polynomial leaves only (sums of products and "
                f"integer powers of the inputs), but basis function {k} ({exprs[k]}) uses "
                f"{_refused(e)}, which integer code without division cannot evaluate. Use "
                'dtype="float" for this law, or a polynomial basis.'
            )
        polys[k] = sympy.Poly(sympy.expand(e), *syms)
    return polys


def _leaf_poly(coef_row, basis_polys, syms, a, h, dsyms):
    """Exact polynomial in ``d`` (dict) of ``sum c_k phi_k(x)`` with ``x = a + h d``."""
    total = sympy.Integer(0)
    for k, c in enumerate(coef_row):
        if c != 0:
            total += _exact(c) * basis_polys[k].as_expr()
    shift = {s: ai + hi * ds for s, ai, hi, ds in zip(syms, a, h, dsyms, strict=True)}
    total = sympy.expand(total.subs(shift, simultaneous=True))
    if total == 0:
        return {}
    poly = sympy.Poly(total, *dsyms)
    return {exps: Fraction(int(c.p), int(c.q)) for exps, c in poly.terms() if c != 0}


# ---------------------------------------------------------------- the plan
@dataclass
class _LeafProgram:
    leaf: int
    qbox: list  # [(qlo, qhi)] per feature, integers
    center: list  # QC per feature
    variables: list  # features used (d_j computed)
    monomials: list  # [(exps, parent_exps or None, j)] in computation order, degree >= 2
    outputs: list  # per output: dict(F=int, const=int, terms=[(B, exps)], away=Fraction, arith=Fraction)
    ranges: list = field(default_factory=list)  # per output: (lo, hi) of the unclipped value, real units


@dataclass
class FixedPointLaw:
    """A law's fixed-point program over a box, with its certified error.

    Create it with :func:`fixed_point_law` (``to_c`` with a fixed-point
    ``dtype`` does). All integer arithmetic is reproduced by :meth:`evaluate`
    exactly as the generated C code performs it.

    Attributes
    ----------
    dtype : str
        ``"q15"``, ``"q31"``, ...
    n : int
        Fraction bits: a value ``v`` of the format stands for ``v * 2**-n``.
    io_type, acc_type : str
        C types of inputs/outputs and of the arithmetic.
    box : ndarray of shape (n_features, 2)
        The state box the program and its bound are designed for.
    input_center, input_scale : ndarray of shape (n_features,)
        ``x = input_center + input_scale * q * 2**-n``.
    output_center, output_scale : ndarray of shape (n_outputs,)
        ``y = output_center + output_scale * Y * 2**-n``.
    output_range : ndarray of shape (n_outputs, 2)
        Certified range of the (clipped) law over the box.
    bound : ndarray of shape (n_outputs,)
        Certified ``max |y_fixed - y_law|`` over every state of the box,
        states near split thresholds included (see the module docstring).
    bound_away : ndarray of shape (n_outputs,)
        Certified bound for the states whose quantised state is routed to
        their own leaf (every state farther than one unit of the last place
        from each threshold).
    thresholds : dict
        ``{node: T}``: the integer threshold of each branching node.
    """

    dtype: str
    fmt: _Format
    n_features: int
    n_outputs: int
    box: np.ndarray
    input_center: np.ndarray
    input_scale: np.ndarray
    output_center: np.ndarray
    output_scale: np.ndarray
    output_range: np.ndarray
    thresholds: dict
    leaves: dict
    clip: list  # per output (LO, HI) integer clamp
    bound: np.ndarray
    bound_away: np.ndarray
    tree: object = field(repr=False, default=None)

    @property
    def n(self):
        return self.fmt.n

    @property
    def io_type(self):
        return self.fmt.io_type

    @property
    def acc_type(self):
        return self.fmt.acc_type

    # -------------------------------------------------- host-side conversions
    def quantize(self, X, outside="saturate"):
        """States to the integer inputs of the generated code.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
        outside : {"saturate", "raise"}, default="saturate"
            A state outside the box is saturated to the format's range (the
            law is then evaluated at the nearest representable state), or
            refused.

        Returns
        -------
        Q : ndarray of int, shape (n_samples, n_features)
        """
        X = np.asarray(X, dtype=np.float64)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ValueError(f"X must have shape (n_samples, {self.n_features}); got {X.shape}.")
        if np.isnan(X).any():
            raise ValueError("X holds NaN: a fixed-point law has no NaN; check the measurement.")
        if outside not in ("saturate", "raise"):
            raise ValueError(f'outside must be "saturate" or "raise"; got {outside!r}.')
        if outside == "raise":
            bad = np.any((X < self.box[:, 0]) | (X > self.box[:, 1]), axis=1)
            if bad.any():
                raise ValueError(f"{int(bad.sum())} state(s) lie outside the box the fixed-point law "
                                 f"was designed for (first: {X[bad][0].tolist()}).")
        z = (X - self.input_center) / self.input_scale * 2.0**self.n
        return np.clip(np.rint(z), self.fmt.lo, self.fmt.hi).astype(np.int64)

    def dequantize(self, Y):
        """Integer outputs of the generated code to the law's units."""
        Y = np.asarray(Y, dtype=np.float64).reshape(-1, self.n_outputs)
        out = self.output_center + self.output_scale * Y * 2.0**-self.n
        return out[:, 0] if self.n_outputs == 1 else out

    def input_states(self, Q):
        """The states ``x_hat = c + h q 2**-n`` integer inputs stand for."""
        return self.input_center + self.input_scale * np.asarray(Q, dtype=np.float64) * 2.0**-self.n

    # -------------------------------------------------- the integer model
    def route(self, Q):
        """Leaf reached by each integer state (the generated code's tests)."""
        tree = self.tree
        Q = np.asarray(Q, dtype=np.int64)
        node = np.zeros(len(Q), dtype=np.int64)
        for _ in range(tree.max_depth):
            inner = ~tree.is_leaf[node]
            if not inner.any():
                break
            idx = np.flatnonzero(inner)
            nd = node[idx]
            f = tree.feature[nd]
            T = np.array([self.thresholds[int(k)] for k in nd], dtype=np.int64)
            right = Q[idx, f] >= T
            node[idx] = np.where(right, tree.children_right[nd], tree.children_left[nd])
        return node

    def evaluate(self, Q):
        """The generated code's integer outputs, computed the same way in Python.

        Parameters
        ----------
        Q : array-like of int, shape (n_samples, n_features)

        Returns
        -------
        Y : ndarray of int64, shape (n_samples, n_outputs)
        """
        Q = np.asarray(Q, dtype=np.int64)
        leaf_of = self.route(Q)
        Y = np.zeros((len(Q), self.n_outputs), dtype=np.int64)
        n = self.n
        for leaf, prog in self.leaves.items():
            rows = np.flatnonzero(leaf_of == leaf)
            if not rows.size:
                continue
            d = {j: Q[rows, j] - prog.center[j] for j in prog.variables}
            vals = {}
            for j in prog.variables:
                e = [0] * self.n_features
                e[j] = 1
                vals[tuple(e)] = d[j]
            for exps, parent, j in prog.monomials:
                vals[exps] = (vals[parent] * d[j]) >> n
            for o, out in enumerate(prog.outputs):
                acc = np.full(rows.size, out["const"], dtype=np.int64)
                for B, exps in out["terms"]:
                    acc = acc + B * vals[exps]
                r = acc >> out["F"]
                lo, hi = self.clip[o]
                Y[rows, o] = np.clip(r, lo, hi)
        return Y

    def predict(self, X):
        """``dequantize(evaluate(quantize(X)))``: the fixed-point law in the law's units."""
        return self.dequantize(self.evaluate(self.quantize(X)))


def _chain(exps, ints, errs, chain, dint, qdbox, n, fits, where):
    """Add monomial ``exps`` (and the ones it is built from) to ``chain``: its integer range
    in ``ints`` and its truncation error's interval (z units) in ``errs``."""
    if exps in ints:
        return
    j = max(i for i, k in enumerate(exps) if k)
    parent = list(exps)
    parent[j] -= 1
    parent = tuple(parent)
    _chain(parent, ints, errs, chain, dint, qdbox, n, fits, where)
    prod = _imul(ints[parent], dint[j])
    if not fits(prod):
        raise ValueError(f"fixed_point_law: a product overflows ({where}).")
    ints[exps] = (_floor_div_pow2(prod[0], n), _floor_div_pow2(prod[1], n))
    e_par = _imul(errs[parent], qdbox[j])
    # the floor subtracts up to one unit of the last place
    errs[exps] = (e_par[0] - Fraction(1, 2**n), e_par[1])
    chain.append((exps, parent, j))


def _check_box(model, box):
    p = model.n_features_in_
    try:
        arr = np.asarray(box, dtype=np.float64)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (p, 2) or not np.all(np.isfinite(arr)) or np.any(arr[:, 0] > arr[:, 1]):
        raise ValueError(
            f"box must be finite (lower, upper) pairs, one per feature: an array of shape ({p}, 2) "
            f"with lower <= upper, the states the fixed-point law must cover; got {box!r}."
        )
    return arr


def fixed_point_law(model, box, dtype="q15"):
    """Design the fixed-point program of a polynomial law over a box of states.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator with axis-aligned splits whose used basis functions
        are polynomials in the inputs.
    box : array-like of shape (n_features, 2)
        ``(lower, upper)`` per feature: the states the program covers. The
        formats are chosen so that nothing overflows over this box, and the
        error bound holds over it.
    dtype : str, default="q15"
        ``"q15"``, ``"q31"`` or ``"q<n>"`` with ``1 <= n <= 31``.

    Returns
    -------
    FixedPointLaw

    Raises
    ------
    ValueError
        If the box is malformed, ``dtype`` is not a fixed-point format, a
        split is oblique, or a used basis function is not a polynomial (the
        message names the function).
    """
    check_is_fitted(model, "tree_")
    fmt = parse_fixed_dtype(dtype)
    if fmt is None:
        raise ValueError(f'dtype must be "q15", "q31" or "q<n>" (1 <= n <= 31); got {dtype!r}.')
    box = _check_box(model, box)
    tree = model.tree_
    if np.any(tree.is_oblique):
        raise ValueError("to_c: a fixed-point dtype supports axis-aligned splits only; this tree has "
                         "oblique splits. Use dtype=\"float\".")
    p, n_out, n = model.n_features_in_, tree.n_outputs, fmt.n
    coef3 = tree.coef3
    used = sorted({int(k) for k in np.flatnonzero(np.any(coef3[tree.is_leaf] != 0, axis=(0, 1)))})
    syms = [sympy.Symbol(f"x{j}", real=True) for j in range(p)]
    dsyms = [sympy.Symbol(f"d{j}", real=True) for j in range(p)]
    basis_polys = _basis_polys(model, syms, used)

    widen = 1 + 2.0 ** (1 - n)
    center = 0.5 * (box[:, 0] + box[:, 1])
    half = 0.5 * (box[:, 1] - box[:, 0]) * widen
    half = np.where(half > 0, half, np.maximum(1.0, np.abs(center)))
    cF = [Fraction(float(v)) for v in center]
    hF = [Fraction(float(v)) for v in half]
    unit = Fraction(1, 2**n)
    delta = unit / 2 + Fraction(1, 2**50)

    # Integer thresholds and each leaf's integer box.
    thresholds = {}
    for node in np.flatnonzero(~tree.is_leaf):
        f = int(tree.feature[node])
        tz = (Fraction(float(tree.threshold[node])) - cF[f]) / hF[f]
        thresholds[int(node)] = math.ceil(tz * 2**n)
    qboxes = {}
    for leaf, path in leaf_paths(tree):
        qb = [[fmt.lo, fmt.hi] for _ in range(p)]
        for cond in path:
            T = thresholds[cond.node]
            if cond.right:
                qb[cond.feature][0] = max(qb[cond.feature][0], T)
            else:
                qb[cond.feature][1] = min(qb[cond.feature][1], T - 1)
        qboxes[int(leaf)] = qb

    bounds = _clip_bounds(model)
    clipF = [(None, None)] * n_out if bounds is None else [
        (Fraction(lo) if np.isfinite(lo) else None, Fraction(hi) if np.isfinite(hi) else None)
        for lo, hi in bounds]

    # Each reachable leaf's exact polynomial (real output units) about its centre.
    raw = {}
    for leaf, qb in qboxes.items():
        if any(lo > hi for lo, hi in qb):
            continue  # no integer state reaches it (a split beyond the box)
        qc = [(lo + hi) // 2 for lo, hi in qb]
        a = [cF[j] + hF[j] * qc[j] * unit for j in range(p)]
        # x = a + h * d with d in z units
        polys = [_leaf_poly(coef3[leaf, o], basis_polys, syms, [sympy.Rational(v) for v in a],
                            [sympy.Rational(v) for v in hF], dsyms) for o in range(n_out)]
        # d range covering the leaf's real region and its quantised states
        dbox = [((lo - 1 - qc[j]) * unit, (hi + 1 - qc[j]) * unit) for j, (lo, hi) in enumerate(qb)]
        qdbox = [((lo - qc[j]) * unit, (hi - qc[j]) * unit) for j, (lo, hi) in enumerate(qb)]
        raw[leaf] = (qb, qc, polys, dbox, qdbox)
    if not raw:
        raise ValueError("fixed_point_law: no leaf of the tree meets the box.")

    # Output scaling from the certified (clipped) range.
    out_lo, out_hi = [], []
    for o in range(n_out):
        ivs = [_clip_interval(_poly_interval(polys[o], dbox), *clipF[o])
               for qb, qc, polys, dbox, qdbox in raw.values()]
        out_lo.append(min(iv[0] for iv in ivs))
        out_hi.append(max(iv[1] for iv in ivs))
    oc = [Fraction(float((lo + hi) / 2)) for lo, hi in zip(out_lo, out_hi, strict=True)]
    os_ = []
    for o in range(n_out):
        halfw = max(out_hi[o] - oc[o], oc[o] - out_lo[o])
        s = Fraction(float(halfw * Fraction(widen)))
        # float rounding may shave the widening: make sure the range fits
        while s * (1 - unit) < halfw:
            s = s * (1 + unit)
            s = Fraction(float(s))
        os_.append(s if s > 0 else Fraction(max(1.0, abs(float(oc[o])))))
    clip_int = []
    for o in range(n_out):
        lo, hi = clipF[o]
        LO = fmt.lo if lo is None else max(fmt.lo, round((lo - oc[o]) / os_[o] * 2**n))
        HI = fmt.hi if hi is None else min(fmt.hi, round((hi - oc[o]) / os_[o] * 2**n))
        clip_int.append((LO, HI))

    acc_lo, acc_hi = -(2 ** (fmt.acc_bits - 1)), 2 ** (fmt.acc_bits - 1) - 1

    def fits(iv):
        return acc_lo <= iv[0] and iv[1] <= acc_hi

    leaves, away, arith_of = {}, [[Fraction(0)] * n_out for _ in range(2)], {}
    for leaf, (qb, qc, polys, dbox, qdbox) in raw.items():
        wpolys = []
        for o in range(n_out):
            wp = {e: c / os_[o] for e, c in polys[o].items()}
            zero = (0,) * p
            wp[zero] = wp.get(zero, Fraction(0)) - oc[o] / os_[o]
            wpolys.append({e: c for e, c in wp.items() if c != 0})
        monos = sorted({e for wp in wpolys for e in wp if sum(e) >= 1},
                       key=lambda e: (sum(e), e))
        variables = sorted({j for e in monos for j in range(p) if e[j]})
        # integer ranges of d_j and of the monomials; truncation error intervals (z units)
        dint = {j: (Fraction(qb[j][0] - qc[j]), Fraction(qb[j][1] - qc[j])) for j in variables}
        ints, errs, chain = {}, {}, []
        for j in variables:
            e = [0] * p
            e[j] = 1
            ints[tuple(e)] = dint[j]
            errs[tuple(e)] = (Fraction(0), Fraction(0))

        for e in monos:
            if sum(e) >= 2:
                _chain(e, ints, errs, chain, dint, qdbox, n, fits, f"leaf {leaf}, {fmt.acc_type}")
        # input quantisation: delta * sum_j sup |dP/dd_j| over the expanded box
        outputs, ranges = [], []
        for o in range(n_out):
            wp = wpolys[o]
            zero = (0,) * p
            beta0 = wp.get(zero, Fraction(0))
            terms_b = [(e, c) for e, c in wp.items() if sum(e) >= 1]
            chosen = None
            for F in range(fmt.acc_bits - 2, 0, -1):
                const = round(beta0 * 2 ** (F + n)) + 2 ** (F - 1)
                acc = (Fraction(const), Fraction(const))
                ok = fits(acc)
                terms = []
                for e, c in terms_b:
                    B = round(c * 2**F)
                    t = _iscale(Fraction(B), ints[e])
                    acc = _iadd(acc, t)
                    ok = ok and fits(t) and fits(acc) and acc_lo <= B <= acc_hi
                    if not ok:
                        break
                    if B:
                        terms.append((B, e))
                if ok:
                    chosen = (F, const, terms)
                    break
            if chosen is None:
                raise ValueError(
                    f"fixed_point_law: leaf {leaf}, output {o}: the coefficients are too large for "
                    f"{fmt.acc_type} arithmetic in {dtype} (no shift F >= 1 avoids overflow); use a "
                    "wider format (q31) or a smaller box.")
            F, const, terms = chosen
            bmap = {e: Fraction(B, 2**F) for B, e in terms}
            # coefficient rounding: gamma_0 + sum gamma_m d_hat^m
            gamma0 = Fraction(const - 2 ** (F - 1), 2 ** (F + n)) - beta0
            gpoly = {e: bmap.get(e, Fraction(0)) - c for e, c in terms_b}
            err = _iadd((gamma0, gamma0), _poly_interval(gpoly, qdbox))
            # truncation of the products
            for e in {e for e, _ in terms_b}:
                err = _iadd(err, _iscale(bmap.get(e, Fraction(0)), errs[e]))
            # rounding of the result
            err = _iadd(err, (-unit / 2, unit / 2))
            arith = _absmax(err)
            quant = Fraction(0)
            for j in range(p):
                dj = _derivative(wp, j)
                if dj:
                    quant += delta * _absmax(_poly_interval(dj, dbox))
            sum_beta = sum(abs(c) for c in wp.values())
            slack = _SLACK * (abs(oc[o]) + os_[o] * (1 + sum_beta))
            away_o = os_[o] * (arith + quant) + slack
            outputs.append(dict(F=F, const=const, terms=terms, away=away_o,
                                arith=os_[o] * arith + slack))
            ranges.append(tuple(float(v) for v in _poly_interval(polys[o], dbox)))
            away[0][o] = max(away[0][o], away_o)
        leaves[leaf] = _LeafProgram(leaf, [tuple(b) for b in qb], qc, variables, chain, outputs, ranges)
        arith_of[leaf] = (wpolys, dbox)

    # States near a threshold whose quantised state reaches another leaf.
    whole = list(away[0])
    zero_centre = [sympy.Rational(v) for v in cF]
    hR = [sympy.Rational(v) for v in hF]
    absolute = {leaf: [_leaf_poly(coef3[leaf, o], basis_polys, syms, zero_centre, hR, dsyms)
                       for o in range(n_out)] for leaf in raw}
    for a_leaf, (qa, qca, polys_a, _, _) in raw.items():
        for b_leaf, (qb, qcb, polys_b, _, _) in raw.items():
            if a_leaf == b_leaf:
                continue
            # z ranges: A's real region (within one unit of its integer box) near B's quantised box
            kz, kzh, hull, ok = [], [], [], True
            for j in range(p):
                a_lo, a_hi = (qa[j][0] - 1) * unit, (qa[j][1] + 1) * unit
                b_lo, b_hi = qb[j][0] * unit, qb[j][1] * unit
                z_lo, z_hi = max(a_lo, b_lo - delta), min(a_hi, b_hi + delta)
                zh_lo, zh_hi = max(b_lo, a_lo - delta), min(b_hi, a_hi + delta)
                if z_lo > z_hi or zh_lo > zh_hi:
                    ok = False
                    break
                kz.append((z_lo - qca[j] * unit, z_hi - qca[j] * unit))
                kzh.append((zh_lo - qcb[j] * unit, zh_hi - qcb[j] * unit))
                hull.append((min(z_lo, zh_lo), max(z_hi, zh_hi)))
            if not ok:
                continue
            for o in range(n_out):
                # |B(z_hat) - A(z)| <= sup B - inf A over the two slabs (any law), or
                # <= |B - A| at z_hat (the jump, one polynomial: no cancellation lost) + A's slope
                # times delta; both hold, the smaller is kept. Clipping is 1-Lipschitz.
                va = _clip_interval(_poly_interval(polys_a[o], kz), *clipF[o])
                vb = _clip_interval(_poly_interval(polys_b[o], kzh), *clipF[o])
                spread = max(vb[1] - va[0], va[1] - vb[0])
                pa, pb = absolute[a_leaf][o], absolute[b_leaf][o]
                diff = {e: pb.get(e, 0) - pa.get(e, 0) for e in set(pa) | set(pb)}
                jump = _absmax(_poly_interval(diff, hull))
                lo, hi = clipF[o]
                if lo is not None and hi is not None:
                    jump = min(jump, hi - lo)
                slope = sum((delta * _absmax(_poly_interval(_derivative(pa, j), hull))
                             for j in range(p)), Fraction(0))
                cross = leaves[b_leaf].outputs[o]["arith"] + min(spread, jump + slope)
                whole[o] = max(whole[o], cross)

    return FixedPointLaw(
        dtype=dtype, fmt=fmt, n_features=p, n_outputs=n_out, box=box,
        input_center=np.array([float(v) for v in cF]), input_scale=np.array([float(v) for v in hF]),
        output_center=np.array([float(v) for v in oc]), output_scale=np.array([float(v) for v in os_]),
        output_range=np.array([[float(lo), float(hi)] for lo, hi in zip(out_lo, out_hi, strict=True)]),
        thresholds=thresholds, leaves=leaves, clip=clip_int,
        bound=np.array([float(v) for v in whole]), bound_away=np.array([float(v) for v in away[0]]),
        tree=tree)
