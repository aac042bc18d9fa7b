r"""The problem every solver receives: scaled data, penalties, bounds, depth and one clock.

Why scaling lives here
----------------------
The optimum of the symbolic tree problem must not depend on the units the
user chose, but a MILP solver's tolerances are absolute (integrality,
feasibility, the absolute gap), and so is a "zero coefficient" threshold. So
every solver works on data of unit range and the result is mapped back:

* features: :math:`x'_{if} = (x_{if} - \min_i x_{if}) / \mathrm{span}_f`
  (constant features map to 0 and are never split on). A positive affine map
  keeps every partition by axis-aligned splits, so thresholds are recomputed
  in the user's units from the samples each split sends left and right
  (:func:`unscale_tree`).
* basis columns: :math:`\phi'_k = \phi_k / p_k` with :math:`p_k = \max_i
  |\phi_k(x_i)|` (1 for a zero column);
* targets: :math:`y'_{io} = y_{io} / s_o` with :math:`s_o = \max_i |y_{io}|`
  (1 for a zero output), so that :math:`\hat y_{io} = s_o \phi'_i c'_o` with
  :math:`c_{ok} = c'_{ok} s_o / p_k`.

With :math:`G = \sum_o \omega_o s_o`, the user's objective

.. math::

    J = \sum_o \omega_o \Big(\mathrm{MAE}_o + \lambda_m \lVert c_o \rVert_1\Big)
        + \lambda_c \sum_n d_n

equals :math:`G J'` with

.. math::

    J' = \sum_o \omega'_o \Big(\mathrm{MAE}'_o
         + \sum_k \lambda'_k |c'_{ok}|\Big) + \lambda'_c \sum_n d_n,
    \quad \omega'_o = \omega_o s_o / G,\;
    \lambda'_k = \lambda_m / p_k,\; \lambda'_c = \lambda_c / G,

coefficient bounds :math:`c^{lb} p_k / s_o \le c'_{ok} \le c^{ub} p_k / s_o`
and prediction bounds :math:`y^{lb}/s_o \le \phi'_i c'_o \le y^{ub}/s_o`. The
two problems have the same minimisers (up to the map), so a solver that is
exact on :math:`J'` is exact on :math:`J`, and its gap is the same relative
number.

The clock
---------
:class:`Deadline` is created once when ``fit`` starts and passed down: every
stage (model build, seed search, solve, lazy rounds, polish) reads the time
left from it, so ``time_limit`` is a wall-clock limit of the whole fit.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ._tree import Leaf, Split, split_threshold

__all__ = ["Deadline", "Scaling", "SolverSettings", "TreeProblem", "unscale_tree", "user_normal"]


class Deadline:
    """One wall clock for a whole fit.

    Parameters
    ----------
    time_limit : float or None
        Seconds from now; ``None`` never expires.
    """

    def __init__(self, time_limit=None):
        self.start = time.perf_counter()
        self.end = None if time_limit is None else self.start + float(time_limit)

    @property
    def time_limit(self):
        """Seconds from start to end (``None`` without a limit)."""
        return None if self.end is None else self.end - self.start

    def elapsed(self):
        """Seconds since the start."""
        return time.perf_counter() - self.start

    def remaining(self):
        """Seconds left (``None`` without a limit; never negative)."""
        if self.end is None:
            return None
        return max(self.end - time.perf_counter(), 0.0)

    def expired(self):
        """Whether the end has passed."""
        return self.end is not None and time.perf_counter() >= self.end

    def fraction(self, share):
        """A deadline ending after ``share`` of the time left (same start)."""
        sub = Deadline.__new__(Deadline)
        sub.start = self.start
        sub.end = None if self.end is None else time.perf_counter() + share * self.remaining()
        return sub


@dataclass
class Scaling:
    """The affine maps between the user's units and the solver's (module docstring).

    Attributes
    ----------
    x_offset, x_span : ndarray of shape (n_features,)
        ``x' = (x - x_offset) / x_span``.
    phi_scale : ndarray of shape (n_basis,)
        ``phi' = phi / phi_scale``.
    y_scale : ndarray of shape (n_outputs,)
        ``y' = y / y_scale``.
    objective_scale : float
        ``J = objective_scale * J'``.
    """

    x_offset: np.ndarray
    x_span: np.ndarray
    phi_scale: np.ndarray
    y_scale: np.ndarray
    objective_scale: float

    def coef_to_user(self, coef):
        """User-unit coefficients from scaled ones, shape (n_outputs, n_basis)."""
        return np.asarray(coef) * self.y_scale[:, None] / self.phi_scale[None, :]

    def coef_to_scaled(self, coef):
        """Scaled coefficients from user-unit ones, shape (n_outputs, n_basis)."""
        return np.asarray(coef) * self.phi_scale[None, :] / self.y_scale[:, None]

    def objective_to_user(self, value):
        """An objective value or bound in the user's units (``None`` stays ``None``)."""
        return None if value is None else float(value) * self.objective_scale


@dataclass
class SolverSettings:
    """Method-specific settings, from the estimator's parameters and method objects.

    :func:`sktree_symbolic._settings.solver_settings` maps them (the user
    guide's table "former parameter -> new place" names each one's origin);
    ``max_thresholds`` is the greedy fit's candidate thresholds per feature
    and node, ``exact_max_thresholds`` the exact search's (``None``: all;
    :func:`sktree_symbolic.solvers.exact.solve` reads it).
    """

    solver: str = "highs"
    mip_gap: float = 1e-4
    threads: int | None = None
    n_jobs: int | None = None
    solver_options: dict | None = None
    verbose: bool = False
    max_thresholds: int | None = 32
    refine: str | None = None
    refine_depth: int | None = 2
    screen_splits: int | None = None
    split_type: str = "axis"
    max_split_features: int = 2
    split_margin: float = 1e-4
    exact_max_thresholds: int | None = None


def _column_scale(A):
    scale = np.abs(A).max(axis=0) if A.shape[0] else np.ones(A.shape[1])
    return np.where(scale > 0, scale, 1.0)


@dataclass
class TreeProblem:
    """The symbolic tree problem in the solver's units (module docstring).

    Build it with :meth:`from_user`; every array is float64.

    Attributes
    ----------
    X : ndarray of shape (n_samples, n_features)
        Features scaled to ``[0, 1]``.
    Phi : ndarray of shape (n_samples, n_basis)
        Basis columns scaled to ``max |phi'| = 1``.
    Y : ndarray of shape (n_samples, n_outputs)
        Targets scaled to ``max |y'| = 1``.
    sample_weight : ndarray of shape (n_samples,)
        Positive weights summing to one.
    output_weight : ndarray of shape (n_outputs,)
        :math:`\\omega'_o`.
    split_penalty : float
        :math:`\\lambda'_c`.
    coef_penalty : ndarray of shape (n_basis,)
        :math:`\\lambda'_k`.
    coef_lower, coef_upper : ndarray of shape (n_outputs, n_basis)
        Bounds on the scaled coefficients (``lower <= 0 <= upper``).
    prediction_lower, prediction_upper : ndarray of shape (n_outputs,) or None
        Bounds on the scaled predictions.
    max_depth : int
    deadline : Deadline
    settings : SolverSettings
    scaling : Scaling
    X_user : ndarray of shape (n_samples, n_features)
        The training features in the user's units (thresholds are mapped back
        with them).
    constraint_Phi : ndarray of shape (n_points, n_basis) or None
        Scaled basis values of constraint-only points: the prediction bounds
        hold there as on the samples, with no error term
        (``prediction_bounds_on="box"``).
    censored : ndarray of int8, shape (n_samples, n_outputs), or None
        Targets at a clip bound (``clip_bounds``), whose error is one-sided
        (:func:`~sktree_symbolic._leaf.censored_targets`); unit-free, so not
        scaled.
    """

    X: np.ndarray
    Phi: np.ndarray
    Y: np.ndarray
    sample_weight: np.ndarray
    output_weight: np.ndarray
    split_penalty: float
    coef_penalty: np.ndarray
    coef_lower: np.ndarray
    coef_upper: np.ndarray
    prediction_lower: np.ndarray | None
    prediction_upper: np.ndarray | None
    max_depth: int
    deadline: Deadline
    settings: SolverSettings
    scaling: Scaling
    X_user: np.ndarray = field(repr=False)
    constraint_Phi: np.ndarray | None = field(default=None, repr=False)
    censored: np.ndarray | None = field(default=None, repr=False)

    @classmethod
    def from_user(cls, X, Phi, Y, sample_weight, output_weight, max_depth, split_penalty,
                  coef_penalty, coef_bounds, prediction_bounds=None, deadline=None,
                  settings=None, constraint_Phi=None, censored=None):
        """Scale a problem given in the user's units.

        Parameters
        ----------
        X : ndarray (n_samples, n_features)
        Phi : ndarray (n_samples, n_basis)
        Y : ndarray (n_samples, n_outputs)
        sample_weight : ndarray (n_samples,)
            Positive, summing to one.
        output_weight : ndarray (n_outputs,)
        max_depth : int
        split_penalty, coef_penalty : float
            :math:`\\lambda_c` and :math:`\\lambda_m` in the user's units.
        coef_bounds : (float, float)
            ``(c^lb, c^ub)`` with ``c^lb <= 0 <= c^ub``.
        prediction_bounds : (float, float) or None
        deadline : Deadline or None
            ``None``: no time limit.
        settings : SolverSettings or None
        constraint_Phi : ndarray (n_points, n_basis) or None
            Basis values (user units) of constraint-only points.
        censored : ndarray (n_samples, n_outputs) of int8 or None
            :func:`~sktree_symbolic._leaf.censored_targets` of ``Y``.
        """
        X = np.asarray(X, dtype=np.float64)
        Phi = np.asarray(Phi, dtype=np.float64)
        Y = np.asarray(Y, dtype=np.float64).reshape(X.shape[0], -1)
        output_weight = np.asarray(output_weight, dtype=np.float64)
        x_offset = X.min(axis=0) if X.shape[0] else np.zeros(X.shape[1])
        span = X.max(axis=0) - x_offset if X.shape[0] else np.ones(X.shape[1])
        x_span = np.where(span > 0, span, 1.0)
        phi_scale = _column_scale(Phi)
        y_scale = _column_scale(Y)
        G = float(output_weight @ y_scale)
        scaling = Scaling(x_offset, x_span, phi_scale, y_scale, G)
        lo, hi = coef_bounds
        ratio = phi_scale[None, :] / y_scale[:, None]
        if prediction_bounds is None:
            p_lo = p_hi = None
        else:
            p_lo, p_hi = prediction_bounds[0] / y_scale, prediction_bounds[1] / y_scale
        return cls(
            X=(X - x_offset) / x_span,
            Phi=Phi / phi_scale,
            Y=Y / y_scale,
            sample_weight=np.asarray(sample_weight, dtype=np.float64),
            output_weight=output_weight * y_scale / G,
            split_penalty=float(split_penalty) / G,
            coef_penalty=float(coef_penalty) / phi_scale,
            coef_lower=lo * ratio,
            coef_upper=hi * ratio,
            prediction_lower=p_lo,
            prediction_upper=p_hi,
            max_depth=int(max_depth),
            deadline=Deadline(None) if deadline is None else deadline,
            settings=SolverSettings() if settings is None else settings,
            scaling=scaling,
            X_user=X,
            constraint_Phi=(None if constraint_Phi is None or len(constraint_Phi) == 0
                            else np.asarray(constraint_Phi, dtype=np.float64) / phi_scale),
            censored=(None if censored is None or not np.any(censored)
                      else np.asarray(censored, dtype=np.int8).reshape(Y.shape)),
        )

    @property
    def n_samples(self):
        return self.X.shape[0]

    @property
    def n_features(self):
        return self.X.shape[1]

    @property
    def n_outputs(self):
        return self.Y.shape[1]

    @property
    def n_basis(self):
        return self.Phi.shape[1]

    @property
    def splittable(self):
        """Features with more than one distinct value (the others are never split on)."""
        return [f for f in range(self.n_features) if np.ptp(self.X[:, f]) > 0]

    @property
    def Phi_bound(self):
        """Rows where the prediction bounds hold: the samples', then the constraint points'."""
        if self.constraint_Phi is None:
            return self.Phi
        return np.vstack([self.Phi, self.constraint_Phi])

    def leaf_problem(self):
        """The shared leaf LP of this problem (:class:`~sktree_symbolic._leaf.LeafProblem`)."""
        from ._leaf import LeafProblem

        bounds = (None if self.prediction_lower is None
                  else (self.prediction_lower, self.prediction_upper))
        return LeafProblem(self.Phi, self.Y, self.sample_weight, self.output_weight,
                           (self.coef_lower, self.coef_upper), self.coef_penalty, bounds,
                           self.constraint_Phi, self.censored)


def user_normal(normal, X_user):
    r"""An oblique split's normal in the user's units, of unit Euclidean length.

    With :math:`x'_f = (x_f - o_f) / s_f` (the scaling of :meth:`TreeProblem.from_user`,
    recomputed here from ``X_user``), :math:`a' x' = \sum_f (a_f / s_f) x_f -
    \mathrm{const}`, so the user's normal is :math:`w_f = a_f / s_f`, divided by
    :math:`\lVert w \rVert_2`; the threshold is recomputed from the samples.
    """
    X_user = np.asarray(X_user, dtype=np.float64)
    span = X_user.max(axis=0) - X_user.min(axis=0) if X_user.shape[0] else np.ones(X_user.shape[1])
    w = np.asarray(normal, dtype=np.float64) / np.where(span > 0, span, 1.0)
    return w / np.linalg.norm(w)


def unscale_tree(node, X_user):
    """The same partition with thresholds (and oblique normals) in the user's units.

    Each split's threshold is recomputed between the largest user value its
    samples send left and the smallest they send right
    (:func:`~sktree_symbolic._tree.split_threshold`), so routing in the user's
    units reproduces the solver's assignment exactly. For an oblique split the
    value is the projection ``w . x`` on the normal :func:`user_normal`
    (unit length in the user's units), summed as the routing rule sums it
    (:meth:`~sktree_symbolic._tree.Split.project`); an oblique split with one
    nonzero weight becomes the axis split on that feature (its children
    swapped when the weight is negative). Leaves keep their samples, costs and
    (scaled) coefficients, which the polish checks and maps to the user's units.

    Raises
    ------
    RuntimeError
        If a split's two sides overlap in the user's units.
    """
    if isinstance(node, Leaf):
        # the polish compares with the cost, and takes the solver's leaf-LP coefficients
        return Leaf(samples=node.samples, cost=node.cost, coef=node.coef)
    left, right = node.left, node.right
    feature, normal = node.feature, None
    if node.is_oblique:
        normal = user_normal(node.normal, X_user)
        support = np.flatnonzero(normal)
        if support.size == 1:  # +-x_f >= b: an axis split on f
            feature, normal = int(support[0]), None
            if node.normal[feature] < 0:
                left, right = right, left
    probe = Split(feature=feature, threshold=0.0, left=left, right=right, normal=normal)
    lo = probe.project(X_user[left.samples]).max()
    hi = probe.project(X_user[right.samples]).min()
    if not lo < hi:
        what = f"feature {feature}" if normal is None else f"the normal {normal.tolist()}"
        raise RuntimeError(
            f"Internal error: a split on {what} sends {hi!r} right and "
            f"{lo!r} left; please report this."
        )
    return Split(feature=feature, threshold=float(split_threshold(lo, hi)), normal=normal,
                 samples=node.samples, left=unscale_tree(left, X_user),
                 right=unscale_tree(right, X_user))
