"""SymbolicTreeRegressor: a decision tree with a sparse basis expansion in every leaf."""

from __future__ import annotations

import warnings
from dataclasses import replace
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.utils._param_validation import HasMethods, Interval, StrOptions
from sklearn.utils.validation import _check_sample_weight, check_is_fitted, validate_data

from ._box import fit_over_box
from ._fit_warnings import BoundBindingWarning, UncertifiedBoundsWarning
from ._leaf import censored_targets
from ._polish import check_objective, polish, warn_binding_bounds
from ._problem import Deadline, TreeProblem, unscale_tree
from ._settings import (
    RefuseMovedParameters,
    check_set_params,
    for_method,
    method_config,
    solver_settings,
)
from ._validation import (
    as_bounds,
    check_basis_spread,
    check_target,
    clip_bounds,
    output_weights,
    prediction_box,
)
from ._views import LawViewsMixin
from .basis import BASIS_PRESETS, SymbolicBasis, make_basis
from .methods import MILP, Exact, Greedy, ObliqueSplits
from .solvers import choose_method, load_kernels, plan, relative_gap, run, within_gap

__all__ = ["SymbolicTreeRegressor", "BoundBindingWarning", "UncertifiedBoundsWarning"]


class SymbolicTreeRegressor(RefuseMovedParameters, LawViewsMixin, RegressorMixin, BaseEstimator):
    """Optimal decision tree with a sparse nonlinear expression in every leaf.

    The method of "Discovering interpretable piecewise nonlinear model
    predictive control laws via symbolic decision trees" (Ilias Mitrai): a
    tree of depth at most ``max_depth`` with axis-aligned splits
    (``x_f >= b_n`` goes right) whose every leaf ``n`` predicts
    ``sum_k c_{kn} phi_k(x)`` from a basis of functions ``phi_k``. Partition
    and coefficients are learned together, to a proven global optimum where
    the method proves one, minimising

    ``MAE + split_penalty * (number of splits) + coef_penalty * sum |c|``.

    Every parameter is meaningful for every method; what one method alone
    reads is a field of its configuration object (:mod:`sktree_symbolic.methods`),
    reachable by scikit-learn's nested names (``method__screen_splits``). The
    user guide ("Solvers and their options") maps the former parameters to
    their new places.

    Parameters
    ----------
    max_depth : int, default=2
        Largest depth ``D`` of the tree; ``0`` is a single leaf (the paper's
        sparse regression baseline). Fewer splits are used when they do not
        pay for their ``split_penalty``.
    basis : str or transformer, default="polynomial"
        A preset name (``"polynomial"``: monomials up to degree 2,
        ``"cubic"``, ``"linear"``, ``"constant"``, ``"paper"``: the paper's
        Table 1, for features > 0) or any scikit-learn transformer
        (:class:`~sktree_symbolic.PolynomialBasis`,
        :class:`~sktree_symbolic.FunctionBasis`, ``SplineTransformer``, ...).
        Two or more functions almost constant on the training data (by
        :data:`~sktree_symbolic._validation.NEARLY_CONSTANT_SPREAD`) are
        refused: centre such features first.
    split_penalty : float, default=0.0
        The paper's ``lambda_c``: cost of one branching node, in the target's
        units. Tune it with ``GridSearchCV``.
    coef_penalty : float, default=1e-4
        The paper's ``lambda_m`` on ``sum |c|`` over all leaves (unit-free:
        the MAE and ``sum |c|`` both scale with the target). Keeps the
        expressions sparse and unique.
    coef_bound : float or (float, float), default=100.0
        Bounds ``[c^lb, c^ub]`` on every coefficient: ``b`` means
        ``[-b, b]``; a pair must contain 0.
    prediction_bounds : (float, float) or None, default=None
        The paper's ``[y^lb, y^ub]`` on every leaf's expression, where
        ``prediction_bounds_on`` says. ``None`` sets no bound.
    prediction_bounds_on : {"samples", "box"} or array-like of shape (n_features, 2), \
default="samples"
        Where ``prediction_bounds`` hold: on every training sample (the
        paper's), or over a box of states, ``"box"`` (the training data's
        bounding box) or ``(lower, upper)`` per feature. Over a box the fit is
        repeated with the states where a leaf's certified range leaves the
        bounds as constraint points (:mod:`sktree_symbolic._box`); a law
        whose range is not certified within them comes with
        ``prediction_bounds_certified_=False`` and an
        :class:`UncertifiedBoundsWarning` (user guide, "Trusting a fitted law").
    clip_bounds : (float, float), array-like of shape (n_outputs, 2) or None, default=None
        The law is ``clip(tree(x), lower, upper)``: ``predict`` and every
        export clip (``None`` or an infinite value leaves a side open). The
        fit clips the targets too and counts a target at a bound as an error
        only where the prediction falls short of it, still one LP per leaf
        and one MILP (user guide, "The model"). Keep ``coef_penalty > 0``
        with it.
    output_weights : array-like of shape (n_outputs,) or None, default=None
        Weight of each output's error and coefficient penalty. ``None``
        divides each output by its scale (the weighted mean absolute
        deviation from its median).
    split_type : {"axis", "oblique"} or ObliqueSplits, default="axis"
        ``"axis"``: splits ``x_f >= b`` (the paper's); ``"oblique"`` is
        :class:`~sktree_symbolic.methods.ObliqueSplits` ``()``: hyperplane
        splits ``a . x >= b`` (user guide, "Oblique splits"), which the MILP
        and the greedy fit take, the exact search does not.
    max_thresholds : "auto", int or None, default="auto"
        The candidate thresholds per feature and node, of every method. An
        int thins each feature's candidates at each node to that many
        quantiles (first and last kept); ``None`` keeps all; ``"auto"`` is
        all for the exact search and the MILP, 32 for the greedy fit. The
        exact search over thinned candidates certifies its tree over those
        candidates (``optimality_scope_ = "candidate thresholds"``). The
        MILP's thresholds are continuous: it takes ``"auto"`` or ``None`` only.
    method : {"auto", "exact", "greedy", "milp"} or Exact, Greedy, MILP, default="auto"
        How the problem is solved; a name is its object with default
        settings (:mod:`sktree_symbolic.methods`). ``"exact"``: a branch and
        bound over the nodes, one leaf LP per candidate leaf
        (:mod:`sktree_symbolic.solvers.exact`). ``"milp"``: the paper's MILP
        (under a ``time_limit`` started from the exact search's tree).
        ``"greedy"``: top-down, for thousands of samples; a heuristic unless
        it proves a bound. ``"auto"`` runs the exact search where its
        worst-case work is small enough, else the greedy fit
        (:func:`~sktree_symbolic.solvers.choose_method`); the rule reads the
        data only, never the clock. ``method_`` records which ran.
    time_limit : float or None, default=None
        Wall-clock seconds of the whole ``fit`` (every stage shares one
        clock). On reaching it the best tree found is returned with a
        ``ConvergenceWarning``, ``is_optimal_ = False`` and the gap proved.
    mip_gap : float, default=1e-4
        Relative optimality gap at which a solver stops and reports an
        optimum.
    n_jobs : int or None, default=None
        Parallel jobs, joblib's convention (``None`` is 1, ``-1`` all
        cores): threads of the greedy fit, processes of the exact search's
        root sweep, HiGHS's threads for the MILP (``None``: HiGHS's own
        default). The tree does not depend on the jobs' timing (user guide,
        "Solvers and their options").
    verbose : bool, default=False
        Print the solver's progress (HiGHS's log for the MILP; for the exact
        search and the greedy fit a line at most once a second). The tree is
        the same with or without it.

    Attributes
    ----------
    tree_ : SymbolicTree
        The fitted tree as arrays (``children_left``, ``children_right``,
        ``feature``, ``threshold``, ``n_node_samples``, ``coef`` of shape
        ``(node_count, n_basis)``, ...), as in scikit-learn's ``tree_``.
    basis_ : transformer
        The fitted basis.
    basis_names_ : ndarray of str
        Names of the basis functions, in the columns' order of ``tree_.coef``.
    n_features_in_ : int
        Number of features seen in ``fit``.
    feature_names_in_ : ndarray of str
        Feature names seen in ``fit`` (only when ``X`` had string column names).
    n_outputs_ : int
        Number of outputs.
    objective_ : float
        The paper's objective of the returned tree, recomputed from it.
    objective_bound_ : float or None
        Lower bound on the optimum proved by the solver, over the trees
        ``optimality_scope_`` names.
    mip_gap_ : float or None
        ``(objective_ - objective_bound_) / |objective_|`` (0 when both are 0).
    is_optimal_ : bool
        Whether optimality was proved within ``mip_gap`` over the trees
        ``optimality_scope_`` names (never with ``mip_gap_`` above
        ``mip_gap``): with thinned candidates, optimal among the trees whose
        thresholds are those candidates, not among all trees.
    optimality_scope_ : str
        What ``objective_bound_`` bounds: ``"all splits"``, ``"candidate
        thresholds"`` when the candidates were thinned (``max_thresholds``),
        or ``"oblique splits with split_margin"``.
    method_ : str
        The method that ran, ``"milp"``, ``"exact"`` or ``"greedy"`` (what
        ``method="auto"`` picked). Which of its stages produced the tree is
        ``solver_stats_["tree_stage"]`` (:func:`sktree_symbolic.solvers.plan`:
        e.g. ``"canonical"`` when the exact search's tie-break returned an
        optimum the MILP had proven).
    solver_status_ : str
        How the fit's solvers ended, a value of
        :class:`sktree_symbolic.solvers.Status` (``"optimal"``,
        ``"time_limit"``, ``"work_limit"``, ``"heuristic"``, ...).
    solver_stats_ : dict
        The producing solver's own counters (leaf LPs solved, cache hits,
        ``thinned``, MILP rounds, ``message``: the solver's own words, ...);
        always ``stages``, one ``(solver, status, seconds, stage, objective)``
        (:class:`sktree_symbolic.solvers.StageRecord`) per stage the fit ran,
        and ``tree_stage``, the stage whose tree was returned.
    solve_time_ : float
        Wall-clock seconds of the whole ``fit``.
    n_leaves_ : int
        Number of leaves.
    n_variables_, n_constraints_, n_binary_ : int or None
        Size of the MILP as last solved (``None`` when no MILP was solved).
    output_weights_ : ndarray of shape (n_outputs,)
        Weights used for the outputs.
    clip_bounds_ : ndarray of shape (n_outputs, 2) or None
        ``clip_bounds`` per output (infinite for an open side), or ``None``.
    n_censored_ : ndarray of shape (n_outputs,) or None
        ``clip_bounds`` only: training targets at a bound, per output.
    n_constraint_points_ : int
        Constraint points added over the box (0 for ``"samples"``).
    prediction_range_ : ndarray of shape (n_outputs, 2)
        Over a box only: the certified range of the leaves' (unclipped)
        expressions over it.
    prediction_range_tol_ : ndarray of shape (n_outputs,)
        Over a box only: the tolerance the range search reached, per output.
    prediction_bounds_certified_ : bool
        Over a box only: whether ``prediction_range_`` lies within
        ``prediction_bounds``, i.e. the bounds are proven over the whole box.

    Warns
    -----
    BoundBindingWarning
        When ``coef_bound`` holds a coefficient of the optimum at a bound, or
        ``prediction_bounds`` makes a leaf's fit worse than without them.
    UncertifiedBoundsWarning
        Over a box: when the returned law's bounds over it are not certified.
    ConvergenceWarning
        When optimality was not proved (time limit, node limit).

    See Also
    --------
    sklearn.tree.DecisionTreeRegressor : constant leaves, greedy splits.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.methods import Greedy
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, X[:, 0] ** 2, 3 - X[:, 0])
    >>> model = SymbolicTreeRegressor(max_depth=1, coef_penalty=0).fit(X, y)
    >>> model.tree_.threshold[0].round(3)
    np.float64(1.0)
    >>> bool(np.allclose(model.predict(X), y, atol=1e-6))
    True
    >>> SymbolicTreeRegressor(method=Greedy(screen_splits=8)).get_params()["method__screen_splits"]
    8
    """

    _parameter_constraints: dict = {
        "max_depth": [Interval(Integral, 0, None, closed="left")],
        "basis": [StrOptions(set(BASIS_PRESETS)), HasMethods(["fit", "transform"])],
        "split_penalty": [Interval(Real, 0, None, closed="left")],
        "coef_penalty": [Interval(Real, 0, None, closed="left")],
        "coef_bound": [Interval(Real, 0, None, closed="neither"), tuple, list],
        "prediction_bounds": [None, tuple, list],
        "prediction_bounds_on": [StrOptions({"samples", "box"}), "array-like"],
        "clip_bounds": [None, "array-like"],
        "output_weights": [None, "array-like"],
        "split_type": [StrOptions({"axis", "oblique"}), ObliqueSplits],
        "max_thresholds": [StrOptions({"auto"}), None, Interval(Integral, 1, None, closed="left")],
        "method": [StrOptions({"milp", "exact", "greedy", "auto"}), Exact, Greedy, MILP],
        "time_limit": [None, Interval(Real, 0, None, closed="neither")],
        "mip_gap": [Interval(Real, 0, 1, closed="both")],
        "n_jobs": [None, Interval(Integral, None, -1, closed="right"),
                   Interval(Integral, 1, None, closed="left")],
        "verbose": ["verbose"],
    }

    def __init__(
        self,
        max_depth=2,
        basis="polynomial",
        split_penalty=0.0,
        coef_penalty=1e-4,
        coef_bound=100.0,
        prediction_bounds=None,
        prediction_bounds_on="samples",
        clip_bounds=None,
        output_weights=None,
        split_type="axis",
        max_thresholds="auto",
        method="auto",
        time_limit=None,
        mip_gap=1e-4,
        n_jobs=None,
        verbose=False,
    ):
        self.max_depth = max_depth
        self.basis = basis
        self.split_penalty = split_penalty
        self.coef_penalty = coef_penalty
        self.coef_bound = coef_bound
        self.prediction_bounds = prediction_bounds
        self.prediction_bounds_on = prediction_bounds_on
        self.clip_bounds = clip_bounds
        self.output_weights = output_weights
        self.split_type = split_type
        self.max_thresholds = max_thresholds
        self.method = method
        self.time_limit = time_limit
        self.mip_gap = mip_gap
        self.n_jobs = n_jobs
        self.verbose = verbose

    def set_params(self, **params):
        """Set parameters (scikit-learn's rule; a former parameter's name is an error
        naming its new place).

        Parameters
        ----------
        **params : dict
            Parameters, nested ones as ``method__screen_splits``.

        Returns
        -------
        self : SymbolicTreeRegressor
        """
        check_set_params(self, params)
        return super().set_params(**params)

    # ------------------------------------------------------------------ fit
    def fit(self, X, y, sample_weight=None):
        """Learn the partition and the leaf expressions (as ``method`` says).

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Training inputs (for a control law: the states).
        y : array-like of shape (n_samples,) or (n_samples, n_outputs)
            Targets (the control actions).
        sample_weight : array-like of shape (n_samples,), default=None
            Non-negative weights of the absolute errors; the MAE is weighted
            and normalised by their sum. Samples of weight 0 are left out.

        Returns
        -------
        self : object
            Fitted estimator.
        """
        load_kernels()  # outside the time limit: once per process
        deadline = Deadline(self.time_limit)
        # validate
        self._validate_params()
        settings = solver_settings(self)
        X, Y, w, censored = self._validate_data(X, check_target(y), sample_weight)
        coef_bounds = as_bounds(self.coef_bound, "coef_bound", must_contain_zero=True)
        prediction_bounds = as_bounds(self.prediction_bounds, "prediction_bounds", False)
        box = prediction_box(self.prediction_bounds_on, prediction_bounds, X)
        self.basis_ = make_basis(self.basis).fit(X)
        Phi = self._transform(X)
        check_basis_spread(X, Phi, self._basis_names())

        def fit_once(constraint_X):
            # scale
            problem = TreeProblem.from_user(
                X, Phi, Y, w, self.output_weights_, self.max_depth, self.split_penalty,
                self.coef_penalty, coef_bounds, prediction_bounds, deadline, settings,
                constraint_Phi=self._transform(constraint_X) if len(constraint_X) else None,
                censored=censored,
            )
            # plan, solve, unscale, polish, check
            self._fit_problem(problem, X, Phi, Y, w, deadline, coef_bounds, prediction_bounds)

        self.n_constraint_points_ = 0
        if box is None:
            fit_once(np.zeros((0, X.shape[1])))
        else:  # the cutting-plane loop over the box
            fit_over_box(self, fit_once, box, prediction_bounds, deadline)
        self.solve_time_ = deadline.elapsed()
        return self

    def _validate_data(self, X, y, sample_weight):
        """The training arrays: ``X``, ``Y`` (2-D, clipped), weights summing to one (zero
        weights dropped) and the censored targets; sets the output attributes."""
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
        Y = y.reshape(len(y), -1)
        self.n_outputs_ = Y.shape[1]
        self._y_1d = y.ndim == 1
        w = _check_sample_weight(sample_weight, X, dtype=np.float64, ensure_non_negative=True)
        keep = w > 0
        X, Y, w = X[keep], Y[keep], w[keep] / w[keep].sum()
        self.clip_bounds_ = clip_bounds(self.clip_bounds, Y.shape[1])
        censored = self.n_censored_ = None
        if self.clip_bounds_ is not None:
            Y = np.clip(Y, self.clip_bounds_[:, 0], self.clip_bounds_[:, 1])
            censored = censored_targets(Y, self.clip_bounds_[:, 0], self.clip_bounds_[:, 1])
            self.n_censored_ = np.count_nonzero(censored, axis=0)
        self.output_weights_ = output_weights(self.output_weights, Y, w)
        return X, Y, w, censored

    def _fit_problem(self, problem, X, Phi, Y, w, deadline, coef_bounds, prediction_bounds):
        """Plan, solve, unscale, polish and check one problem."""
        name, _ = method_config(self.method)
        method = choose_method(problem) if name == "auto" else name
        problem = replace(problem, settings=for_method(problem.settings, method,
                                                       self.max_thresholds, name == "auto"))
        leaf_problem = problem.leaf_problem()
        leaf_problem.solve(np.zeros(0, dtype=int))  # infeasible bounds fail here, clearly
        root, report = self._solve(problem, method)
        self.method_ = method
        if root is None:
            raise RuntimeError(
                f"The solver {report.solver!r} found no feasible tree (status: "
                f"{report.status}) within time_limit={self.time_limit}. Raise time_limit "
                "or shrink the problem (fewer samples, basis functions or depth)."
            )
        tree, leaf_costs = polish(unscale_tree(root, X), leaf_problem, problem.scaling, X, w,
                                  self.n_outputs_)
        polished = leaf_costs + problem.split_penalty * (tree.node_count - tree.n_leaves)
        check_objective(report, polished, problem.scaling)
        self._set_result(tree, report, problem, X, Phi, Y, w, deadline, polished)
        warn_binding_bounds(tree, problem, X, coef_bounds, prediction_bounds, self.basis_names_)

    # ------------------------------------------------------ plan and run the solvers
    def _solve(self, problem, method):
        """Plan ``method`` on ``problem``, check the plan (the solvers' own reasons, before
        any model is built) and run it: :func:`sktree_symbolic.solvers.plan` decides."""
        the_plan = plan(problem, method)
        the_plan.check(problem)
        return run(problem, the_plan)

    # -------------------------------------------------------------- results
    def _transform(self, X):
        Phi = np.asarray(self.basis_.transform(X), dtype=np.float64)
        if hasattr(Phi, "toarray"):
            Phi = Phi.toarray()
        if not np.all(np.isfinite(Phi)):
            col = int(np.flatnonzero(~np.isfinite(Phi).all(axis=0))[0])
            raise ValueError(
                f"The basis {type(self.basis_).__name__} gave non-finite values in "
                f"column {col} ({self._basis_names()[col]!r}); rescale the inputs or "
                "choose a basis defined on their range."
            )
        return Phi

    def _basis_names(self):
        names = getattr(self, "feature_names_in_", None)
        try:
            if names is not None:
                return np.asarray(self.basis_.get_feature_names_out(names), dtype=object)
            return np.asarray(self.basis_.get_feature_names_out(), dtype=object)
        except (AttributeError, TypeError, ValueError):
            n = self.basis_.transform(np.zeros((1, self.n_features_in_))).shape[1]
            return np.asarray([f"phi{k}" for k in range(n)], dtype=object)

    def _set_result(self, tree, report, problem, X, Phi, Y, w, deadline, polished=None):
        """The fitted attributes, from the polished tree (its scaled objective
        ``polished``; ``None``: recomputed) and the solver's report."""
        self.tree_ = tree
        self.basis_names_ = self._basis_names()
        self.n_leaves_ = tree.n_leaves
        self.objective_, *_ = tree.objective(X, Phi, Y, w, self.split_penalty,
                                             self.coef_penalty, self.output_weights_,
                                             problem.censored)
        if polished is None:
            polished = self.objective_ / problem.scaling.objective_scale
        self.objective_bound_ = problem.scaling.objective_to_user(report.bound)
        # In the solver's units, where the bound was proven (the user-unit objective carries
        # the rounding of mapping coefficients back).
        self.mip_gap_ = None if report.bound is None else relative_gap(polished, report.bound)
        # Never "optimal" with a gap above the one asked for, whatever the solver said; the
        # solvers' own rule (within_gap), so a gap closed to noise is closed with mip_gap=0.
        self.is_optimal_ = bool(report.is_optimal and report.bound is not None
                                and within_gap(polished, report.bound, self.mip_gap))
        self.optimality_scope_ = report.proven_over
        self.solver_status_ = str(report.status)
        self.solver_stats_ = dict(report.stats or {})
        self.n_variables_, self.n_constraints_, self.n_binary_ = (
            report.model_size or (None, None, None))
        # A greedy tree is a heuristic by request: warn only when it was cut short.
        heuristic = report.solver == "greedy" and not report.time_limit_reached
        if not self.is_optimal_ and not heuristic:
            gap = "unknown" if self.mip_gap_ is None else f"{self.mip_gap_:.3g}"
            warnings.warn(
                f"The solver stopped before proving optimality (status: {report.status}, "
                f"time {deadline.elapsed():.1f} s, relative gap {gap}); the best tree found "
                "is returned. Raise time_limit for a certified optimum.",
                ConvergenceWarning,
                stacklevel=5,
            )

    # -------------------------------------------------------------- predict
    def _validate_X_predict(self, X):
        check_is_fitted(self)
        return validate_data(self, X, dtype=np.float64, reset=False)

    def predict(self, X):
        """Evaluate the piecewise expression.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)
            Inputs.

        Returns
        -------
        y : ndarray of shape (n_samples,) or (n_samples, n_outputs)
            ``sum_k c_{kn} phi_k(x)`` with ``n`` the leaf ``x`` falls into,
            clipped to ``clip_bounds_`` if set.
        """
        X = self._validate_X_predict(X)
        if isinstance(self.basis_, SymbolicBasis):
            columns = self.tree_.used_basis()
            out = self.tree_.predict(X, self.basis_.evaluate(X, columns), columns)
        else:
            out = self.tree_.predict(X, self._transform(X))
        if self.clip_bounds_ is not None:
            out = np.clip(out, self.clip_bounds_[:, 0], self.clip_bounds_[:, 1])
        return out[:, 0] if self._y_1d else out

    def apply(self, X):
        """Index of the leaf (in ``tree_``) that each sample falls into.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        leaves : ndarray of shape (n_samples,)
        """
        return self.tree_.apply(self._validate_X_predict(X))

    def decision_path(self, X):
        """The nodes each sample passes through, as in scikit-learn's trees.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        indicator : sparse matrix of shape (n_samples, node_count)
            CSR matrix with ``indicator[i, n] = 1`` when sample ``i`` passes
            through node ``n`` of ``tree_`` (the routing rule of ``apply``).
        """
        from scipy.sparse import csr_matrix

        path = self.tree_.decision_path_nodes(self._validate_X_predict(X))
        return csr_matrix(path.astype(np.int64))

    def get_depth(self):
        """Depth of the fitted tree (0 for a single leaf)."""
        check_is_fitted(self)
        return self.tree_.max_depth

    def get_n_leaves(self):
        """Number of leaves of the fitted tree."""
        check_is_fitted(self)
        return self.tree_.n_leaves

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = True
        return tags
