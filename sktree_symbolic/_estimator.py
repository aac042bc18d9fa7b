"""SymbolicTreeRegressor: a decision tree with a sparse basis expansion in every leaf."""

from __future__ import annotations

import warnings
from numbers import Integral, Real

import numpy as np
from sklearn.base import BaseEstimator, RegressorMixin
from sklearn.exceptions import ConvergenceWarning
from sklearn.utils._param_validation import HasMethods, Interval, StrOptions
from sklearn.utils.validation import _check_sample_weight, check_is_fitted, validate_data

from ._leaf import LeafProblem, censored_targets, load_compiled_kernel
from ._problem import Deadline, SolverSettings, TreeProblem, unscale_tree
from ._tree import SymbolicTree, leaves_of
from .basis import BASIS_PRESETS, SymbolicBasis, make_basis
from .solvers import OBJECTIVE_NOISE, plan, relative_gap, run, within_gap

__all__ = ["SymbolicTreeRegressor", "BoundBindingWarning", "UncertifiedBoundsWarning"]


NEARLY_CONSTANT_SPREAD = 1e-8
"""A basis column whose values on the training data vary by less than this
share of its largest magnitude is, scaled to a unit maximum (as every solver
sees it: :mod:`sktree_symbolic._problem`), the constant function to within
that share. Two such columns (the constant among them) cannot be told apart
by the leaf LPs, whose tolerances are about 1e-9: ``fit`` refuses the basis
(:meth:`SymbolicTreeRegressor._check_basis_spread`). Measured on linear leaves
over two features of spread 2: offsets of 1e8 (a share of 2e-8) fit as at 0,
offsets of 1e9 (2e-9) gave leaf LPs that disagree by 10-200 % between two
solves of the same samples, and 1e10 trees 3000 times worse than at 0."""

FAR_FEATURE_SPREAD = 1e-4
"""The error of :data:`NEARLY_CONSTANT_SPREAD` names the features whose spread
on the training data is below this share of their magnitude (their powers and
products are then almost constant)."""

MAX_BOX_ROUNDS = 30
"""Most re-solves of ``prediction_bounds_on="box"`` (each adds the states where
the law leaves the bounds as constraint points)."""

BOX_TOLERANCE = 1e-6
"""``prediction_bounds_on="box"``: how far (relative to the bounds' magnitude)
the law may leave ``prediction_bounds`` inside the box."""


class BoundBindingWarning(UserWarning):
    """``coef_bound`` or ``prediction_bounds`` limits the fitted law."""


class UncertifiedBoundsWarning(BoundBindingWarning):
    """``prediction_bounds_on="box"`` returns a law whose bounds over the box are not
    certified (``prediction_bounds_certified_`` is ``False``)."""


def _check_target(y):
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


def _as_bounds(value, name, must_contain_zero):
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


class SymbolicTreeRegressor(RegressorMixin, BaseEstimator):
    """Optimal decision tree with a sparse nonlinear expression in every leaf.

    The method of "Discovering interpretable piecewise nonlinear model
    predictive control laws via symbolic decision trees" (Ilias Mitrai): a
    tree of depth at most ``max_depth`` with axis-aligned splits
    (``x_f >= b_n`` goes right) whose every leaf ``n`` predicts
    ``sum_k c_{kn} phi_k(x)`` from a basis of functions ``phi_k``. Partition
    and coefficients are learned together by solving one mixed-integer linear
    program to global optimality (Pyomo; HiGHS by default), minimising

    ``MAE + split_penalty * (number of splits) + coef_penalty * sum |c|``.

    Parameters
    ----------
    max_depth : int, default=2
        Largest depth ``D`` of the tree. ``0`` is a single leaf: the paper's
        sparse regression baseline. Fewer splits are used when they do not
        pay for their ``split_penalty`` (every node, the root included, may
        stay a leaf).
    basis : str or transformer, default="polynomial"
        The basis functions. A preset name: ``"polynomial"`` (all monomials up
        to degree 2, defined on all reals), ``"cubic"``, ``"linear"``,
        ``"constant"`` or ``"paper"`` (the 19 functions of the paper's Table
        1, for features > 0); or any scikit-learn transformer, e.g.
        :class:`~sktree_symbolic.PolynomialBasis`,
        :class:`~sktree_symbolic.FunctionBasis`, ``SplineTransformer``.
        Two or more functions that are almost constant on the training data
        (they vary by less than ``NEARLY_CONSTANT_SPREAD``, 1e-8, of their
        magnitude, as ``1, x`` with ``x`` within ``1e9 +- 1``) are refused
        with a ``ValueError``: the leaf LPs cannot tell them apart. Centre
        such features first.
    split_penalty : float, default=0.0
        The paper's ``lambda_c``: cost of one branching node, in units of the
        target (a split must lower the MAE by at least this much). The
        default 0 leaves the complexity to ``max_depth``; a target-scale
        free choice, since any other number means something different for a
        flow in L/min and a duty in kJ/h. Tune it with ``GridSearchCV``.
    coef_penalty : float, default=1e-4
        The paper's ``lambda_m`` on ``sum |c|`` over all leaves. The MAE and
        ``sum |c|`` both scale with the target, so this number does not
        depend on its units. The small default keeps the fit close to the
        best one while making the expressions sparse and unique (with 0, many
        coefficient vectors fit equally well).
    coef_bound : float or (float, float), default=100.0
        Bounds ``[c^lb, c^ub]`` on every coefficient: ``b`` means
        ``[-b, b]``; a pair must contain 0. Tighter bounds give a tighter
        MILP.
    prediction_bounds : (float, float) or None, default=None
        The paper's ``[y^lb, y^ub]``: every leaf's expression must stay within
        them on every training sample (not only its own). ``None`` sets no
        bound. Bounds also tighten the MILP's big-M constants, often a lot.
    prediction_bounds_on : {"samples", "box"}, default="samples"
        Where ``prediction_bounds`` hold. ``"samples"``: on every training
        sample (the paper's). ``"box"``: everywhere in ``prediction_box``
        (an actuator's range over the operating box): the fit is repeated,
        each time adding the states where a leaf's certified range
        (:meth:`output_range`) leaves the bounds as constraint points (the
        bounds hold there, with no error term), until the range lies within
        the bounds to ``BOX_TOLERANCE`` (1e-6 of their magnitude) or
        ``MAX_BOX_ROUNDS`` (30) rounds. Each round costs a fit, plus a range
        search per leaf (within ``time_limit``, like the fit). The bounds
        constrain the leaves' expressions, before any ``clip_bounds``. A law
        whose range could not be certified within them (the search stopped
        by its work bound or the time limit) is returned with
        ``prediction_bounds_certified_=False`` and an
        :class:`UncertifiedBoundsWarning`.
    prediction_box : array-like of shape (n_features, 2) or None, default=None
        ``prediction_bounds_on="box"`` only: ``(lower, upper)`` of every
        feature. ``None``: the training data's bounding box.
    clip_bounds : (float, float), array-like of shape (n_outputs, 2) or None, default=None
        The law is ``clip(tree(x), lower, upper)``, as a controller clips its
        inputs to the actuators' range: ``predict`` and every export clip to
        these bounds (a pair for all outputs, or one row per output; ``-inf``
        / ``inf`` or ``None`` leave a side open). The fit uses them too:
        targets are clipped to them, and a target at a bound (within
        ``CLIP_TOL`` = 1e-6 of the output's scale) counts its error only
        where the unclipped prediction falls short of the bound (a
        saturated MPC label is met by any prediction beyond it), so the
        leaves spend no accuracy on the saturated region. The objective is
        then that one-sided error, an upper bound of the clipped law's
        weighted MAE that equals it wherever the label is at a bound or the
        prediction within the bounds. Still a linear program per leaf and a
        MILP: every solver and its optimality certificate are unchanged.
        Keep ``coef_penalty > 0`` with it: a leaf whose targets sit mostly
        at a bound has many optimal expressions (any that stay beyond the
        bound there), and only the penalty picks one, the smallest; without
        it the solver returns some vertex, which may use coefficients at
        ``coef_bound`` and extrapolate wildly off the training states.
    output_weights : array-like of shape (n_outputs,) or None, default=None
        For several outputs: weight of each output's error and coefficient
        penalty. ``None`` divides each output by its scale, the weighted mean
        absolute deviation from its median (the MAE of the best constant
        law), so outputs in different units weigh alike. One output always
        has weight 1.
    method : {"auto", "milp", "exact", "greedy"}, default="auto"
        How to solve the problem. ``"milp"`` and ``"exact"`` reach the same global optimum:
        ``"milp"`` solves the paper's MILP with ``solver``; ``"exact"`` runs
        a branch-and-bound dynamic program over the nodes, solving one small
        LP per candidate leaf (:mod:`sktree_symbolic.solvers.exact`; usually
        much faster, it honours ``time_limit`` but ignores ``solver``,
        ``mip_gap`` and ``threads``). ``"greedy"`` grows the tree top-down
        like CART, scoring each candidate split by the leaf LPs of its two
        children, over at most ``max_thresholds`` thresholds per feature
        (:mod:`sktree_symbolic.solvers.greedy`): a heuristic for thousands
        of samples, optionally improved by ``refine``; it reports a bound
        only where it proves one. ``"auto"`` (the default, so that a default
        fit finishes) runs ``"exact"`` when its worst-case number of leaf
        LPs (:func:`~sktree_symbolic.solvers.exact.estimated_leaf_lps`),
        each priced by its number of samples and basis functions
        (:func:`~sktree_symbolic.solvers.exact.leaf_lp_price`), is at
        most :data:`~sktree_symbolic.solvers.AUTO_EXACT_MAX_LEAF_LPS` and
        ``"greedy"`` otherwise (:func:`~sktree_symbolic.solvers.choose_method`);
        ``method_`` records which ran and ``is_optimal_`` what it proved.
        The rule reads the data only, not the clock, so the same data give
        the same tree on any machine. With ``solver="highs"`` and a
        ``time_limit``, ``"milp"`` starts from the exact search's tree (found
        within a fifth of ``time_limit``), so it returns at least that tree.
    max_thresholds : int or None, default=32
        ``method="greedy"`` only: candidate thresholds tried per feature at
        each node. When a feature has more distinct values at a node, the
        candidates are thinned to this many quantiles of them (first and
        last kept), so a node costs at most ``2 * n_features *
        max_thresholds`` leaf LPs whatever its number of samples. ``None``
        tries every midpoint.
    split_type : {"axis", "oblique"}, default="axis"
        ``"axis"``: splits ``x_f >= b`` (the paper's). ``"oblique"``:
        hyperplane splits ``a . x >= b`` with at most ``max_split_features``
        nonzero weights, the normal ``a`` scaled to unit Euclidean length in
        the user's units (user guide, "Oblique splits"); the MILP and the
        greedy fit take them, the exact search does not.
    max_split_features : int, default=2
        ``split_type="oblique"`` only: most nonzero weights of a split's normal.
    split_margin : float, default=1e-4
        ``split_type="oblique"`` only: the MILP's routing margin, in the units
        of the features scaled to ``[0, 1]``: a sample goes left when
        ``a . x' + split_margin <= b'``, so that the fitted tree's routing
        rule reproduces the solver's assignment exactly.
    screen_splits : int or None, default=16
        ``method="greedy"`` only: at a node of more than
        :data:`~sktree_symbolic.solvers.greedy.SCREEN_MIN_SAMPLES` samples,
        the leaf LPs first score only the ``screen_splits`` candidate splits
        (of all features together) that a cheap fit of the two children
        ranks best: the leaf LP's absolute error, one-sided at the
        ``clip_bounds``, of a few reweighted least-squares steps
        (:mod:`sktree_symbolic.solvers._screen`). If none of them improves on
        the node's leaf, the next ``2 screen_splits``, then ``4
        screen_splits``, ... are scored, so a node stays a leaf only once
        every candidate was scored, as with ``None`` (unless ``time_limit``
        stops the fit first); the split is always
        chosen by the leaf LPs. A leaf LP on 10^4 samples costs about half a
        second, so scoring all ``2 * n_features * max_thresholds`` candidates
        of a large node costs minutes; screened, seconds (a node that stays a
        leaf costs what it costs unscreened). ``None`` scores every candidate.
    refine : {None, "exact", "milp"}, default=None
        ``method="greedy"`` only. ``None``: the plain greedy tree.
        ``"exact"``: an exact lookahead with the exact search's dynamic
        program over the same thinned thresholds: each node whose subtree
        is deeper than ``refine_depth`` is split by the root of its best
        subtree of depth ``refine_depth``, and the bottom ``refine_depth``
        levels are the best thinned subtree; then each threshold is polished
        among the unthinned candidates next to it. It is kept only if
        cheaper than the plain greedy tree (module docstring of
        :mod:`sktree_symbolic.solvers.greedy`). Last, the exact search over
        all thresholds runs from that tree for the rest of ``time_limit``
        (so the fit uses all of it unless the search finishes), or, without
        a time limit, to its end on a problem ``method="auto"`` would give
        to the exact search (its size rule, above): finished, the tree is
        the optimum and proven so (``mip_gap_ = 0``); stopped, it is at
        least the refined tree, with the search's proven gap. The
        lookahead costs about ``2 * (2 * n_features * max_thresholds) **
        refine_depth`` leaf LPs per node before pruning (at 5000 samples of
        6 features and depth 3 it did not finish in 300 s), so it is not
        the default. Otherwise its objective is no lower bound (no gap is
        claimed); without thinning and with ``refine_depth >= max_depth``
        it is the exact search and proven optimal. ``"milp"`` solves the
        MILP with ``solver``, started from the greedy tree, for the rest of
        ``time_limit`` (required), so it returns at least the greedy tree.
    refine_depth : int or None, default=2
        ``refine="exact"`` only: levels of the exact lookahead (clipped to
        ``max_depth``); ``None`` is ``max_depth`` (the thinned exact search
        of the whole tree).
    solver : str, default="highs"
        Pyomo solver name: ``"highs"`` (HiGHS through ``highspy``, always
        installed) or any other MILP solver Pyomo can reach, e.g.
        ``"gurobi"``, ``"cplex"``, ``"scip"``, ``"cbc"``.
    time_limit : float or None, default=None
        Wall-clock seconds of the whole ``fit`` (validation, model building,
        every solver stage and the polish share one clock). On reaching it
        the best tree any stage found is returned with a
        ``ConvergenceWarning``, ``is_optimal_ = False`` and the gap proved.
        A time limit makes the tree depend on the machine's speed when it is
        reached; without one (the default) the result is a function of the
        data and parameters alone.
    mip_gap : float, default=1e-4
        Relative optimality gap at which the solver stops and reports an
        optimum.
    threads : int or None, default=None
        HiGHS's threads for ``method="milp"`` (``None``: its default).
    n_jobs : int or None, default=None
        Parallel jobs of ``method="greedy"`` and ``method="exact"``. Greedy
        (axis-aligned splits): threads splitting the nodes of a level and
        sharing the root's candidate splits, each with its own leaf-LP model
        (HiGHS releases the GIL while it solves, so the data are shared, not
        copied); the tree depends on ``n_jobs`` only through the LPs' warm
        starts, never on the threads' timing, and is the one-job tree
        wherever no two candidates cost the same to within the LP's
        tolerance (``benchmarks/scaling.py --parts threads``). Exact: worker
        processes (``fork``; not on Windows) searching fixed pieces of the
        root's candidate splits with one shared incumbent and shared leaf
        costs, merged in the serial order, so the result is the one-process
        tree, ties included, whatever the timing; searches below a size rule
        stay in one process
        (``sktree_symbolic.solvers._parallel.PARALLEL_MIN_WORK``). ``None``
        means 1 and ``-1`` all cores, as in joblib. The MILP uses
        ``threads``.
    solver_options : dict or None, default=None
        Options passed to the MILP solver verbatim (they override the defaults
        set here; for HiGHS
        ``sktree_symbolic.solvers.milp.HIGHS_DEFAULTS``: an integrality
        tolerance of 1e-9, ``random_seed=0`` and three search settings).
        With HiGHS every name, type and range is checked whatever the method
        (an error names the option); a fit that runs no MILP (``method_`` is
        ``"exact"`` or ``"greedy"`` without ``refine="milp"``) warns that they
        are ignored.
    verbose : bool, default=False
        Print the solver's progress. ``method="milp"`` prints HiGHS's own log;
        the exact search and the greedy fit print a header and then, at most
        once a second and once at the end, the elapsed time, the leaf LPs
        solved, the leaf-cache hits, the incumbent's objective, the proven
        lower bound and the gap, with objectives in the units of
        ``objective_`` (user guide, "Watching a long fit"). The log reads the
        search's caches without changing them: the tree is the same with or
        without it.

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
        The paper's objective of the returned tree, recomputed from it:
        training MAE (weighted) + ``split_penalty`` * splits +
        ``coef_penalty`` * ``sum |c|``.
    objective_bound_ : float or None
        Lower bound on the optimum proved by the solver.
    mip_gap_ : float or None
        ``(objective_ - objective_bound_) / |objective_|`` (0 when both are 0).
    is_optimal_ : bool
        Whether optimality was proved within ``mip_gap``: never true when
        ``mip_gap_`` exceeds ``mip_gap``, whatever the solver said.
    optimality_scope_ : str
        What ``objective_bound_`` bounds: ``"all splits"``, or ``"candidate
        thresholds"`` when the candidates were thinned (``max_thresholds``).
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
        The producing solver's own counters: for the exact search and greedy
        ``leaf_solves`` (leaf LPs solved), ``cache_hits``, ``thinned`` (some
        node's candidates were thinned to ``max_thresholds``) and, for
        greedy, ``threads``; for the MILP its ``rounds``, whether the MIP
        start was accepted and ``message``, the solver's own words; always
        ``stages``, one ``(solver, status, seconds, stage, objective)``
        (:class:`sktree_symbolic.solvers.StageRecord`) per stage the fit ran,
        and ``tree_stage``, the stage whose tree was returned.
    solve_time_ : float
        Wall-clock seconds of the whole ``fit``.
    n_leaves_ : int
        Number of leaves.
    n_variables_, n_constraints_, n_binary_ : int
        Size of the MILP as last solved (the rows of the prediction bounds
        are added only for samples where a solution left them; ``None`` when
        no MILP was solved).
    output_weights_ : ndarray of shape (n_outputs,)
        Weights used for the outputs.
    clip_bounds_ : ndarray of shape (n_outputs, 2) or None
        ``clip_bounds`` per output (``[lower, upper]``, infinite for an open
        side), or ``None``.
    n_censored_ : ndarray of shape (n_outputs,) or None
        ``clip_bounds`` only: training targets at a bound, per output.
    n_constraint_points_ : int
        Constraint points added by ``prediction_bounds_on="box"`` (0 otherwise).
    prediction_range_ : ndarray of shape (n_outputs, 2)
        ``prediction_bounds_on="box"`` only: the certified range of the
        leaves' expressions (unclipped) over ``prediction_box``.
    prediction_range_tol_ : ndarray of shape (n_outputs,)
        ``prediction_bounds_on="box"`` only: the tolerance the range search
        reached, per output (at most ``0.1 * BOX_TOLERANCE`` of the bounds'
        magnitude when it converged; more when ``max_boxes`` or the time
        limit stopped it).
    prediction_bounds_certified_ : bool
        ``prediction_bounds_on="box"`` only: whether ``prediction_range_``
        lies within ``prediction_bounds`` (to ``BOX_TOLERANCE``), i.e. the
        bounds are proven over the whole box. ``False`` comes with an
        :class:`UncertifiedBoundsWarning`.

    Warns
    -----
    BoundBindingWarning
        When ``coef_bound`` holds a coefficient of the optimum at a bound, or
        ``prediction_bounds`` makes a leaf's fit worse than without them.
    UncertifiedBoundsWarning
        ``prediction_bounds_on="box"`` only: when the returned law's bounds
        over the box are not certified (the law still leaves them after the
        last round, or the range search was stopped by its work bound or the
        time limit before proving them).
    ConvergenceWarning
        When optimality was not proved (time limit, node limit).

    See Also
    --------
    sklearn.tree.DecisionTreeRegressor : constant leaves, greedy splits.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, X[:, 0] ** 2, 3 - X[:, 0])
    >>> model = SymbolicTreeRegressor(max_depth=1, coef_penalty=0).fit(X, y)
    >>> model.tree_.threshold[0].round(3)
    np.float64(1.0)
    >>> bool(np.allclose(model.predict(X), y, atol=1e-6))
    True
    """

    _parameter_constraints: dict = {
        "max_depth": [Interval(Integral, 0, None, closed="left")],
        "basis": [StrOptions(set(BASIS_PRESETS)), HasMethods(["fit", "transform"])],
        "split_penalty": [Interval(Real, 0, None, closed="left")],
        "coef_penalty": [Interval(Real, 0, None, closed="left")],
        "coef_bound": [Interval(Real, 0, None, closed="neither"), tuple, list],
        "prediction_bounds": [None, tuple, list],
        "prediction_bounds_on": [StrOptions({"samples", "box"})],
        "prediction_box": [None, "array-like"],
        "clip_bounds": [None, "array-like"],
        "output_weights": [None, "array-like"],
        "method": [StrOptions({"milp", "exact", "greedy", "auto"})],
        "max_thresholds": [None, Interval(Integral, 1, None, closed="left")],
        "screen_splits": [None, Interval(Integral, 1, None, closed="left")],
        "split_type": [StrOptions({"axis", "oblique"})],
        "max_split_features": [Interval(Integral, 1, None, closed="left")],
        "split_margin": [Interval(Real, 0, 1, closed="neither")],
        "refine": [None, StrOptions({"exact", "milp"})],
        "refine_depth": [None, Interval(Integral, 1, None, closed="left")],
        "solver": [str],
        "time_limit": [None, Interval(Real, 0, None, closed="neither")],
        "mip_gap": [Interval(Real, 0, 1, closed="both")],
        "threads": [None, Interval(Integral, 1, None, closed="left")],
        "n_jobs": [None, Interval(Integral, None, -1, closed="right"),
                   Interval(Integral, 1, None, closed="left")],
        "solver_options": [None, dict],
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
        prediction_box=None,
        clip_bounds=None,
        output_weights=None,
        method="auto",
        max_thresholds=32,
        split_type="axis",
        max_split_features=2,
        split_margin=1e-4,
        screen_splits=16,
        refine=None,
        refine_depth=2,
        solver="highs",
        time_limit=None,
        mip_gap=1e-4,
        threads=None,
        n_jobs=None,
        solver_options=None,
        verbose=False,
    ):
        self.max_depth = max_depth
        self.basis = basis
        self.split_penalty = split_penalty
        self.coef_penalty = coef_penalty
        self.coef_bound = coef_bound
        self.prediction_bounds = prediction_bounds
        self.prediction_bounds_on = prediction_bounds_on
        self.prediction_box = prediction_box
        self.clip_bounds = clip_bounds
        self.output_weights = output_weights
        self.method = method
        self.max_thresholds = max_thresholds
        self.split_type = split_type
        self.max_split_features = max_split_features
        self.split_margin = split_margin
        self.screen_splits = screen_splits
        self.refine = refine
        self.refine_depth = refine_depth
        self.solver = solver
        self.time_limit = time_limit
        self.mip_gap = mip_gap
        self.threads = threads
        self.n_jobs = n_jobs
        self.solver_options = solver_options
        self.verbose = verbose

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
        # Outside the time limit: once per process (see load_compiled_kernel).
        load_compiled_kernel()
        deadline = Deadline(self.time_limit)
        self._validate_params()
        y = _check_target(y)
        X, y = validate_data(self, X, y, multi_output=True, y_numeric=True, dtype=np.float64)
        Y = y.reshape(len(y), -1)
        self.n_outputs_ = Y.shape[1]
        self._y_1d = y.ndim == 1
        w = _check_sample_weight(sample_weight, X, dtype=np.float64, ensure_non_negative=True)
        keep = w > 0
        X, Y, w = X[keep], Y[keep], w[keep] / w[keep].sum()
        coef_bounds = _as_bounds(self.coef_bound, "coef_bound", must_contain_zero=True)
        prediction_bounds = _as_bounds(self.prediction_bounds, "prediction_bounds", False)
        self.clip_bounds_ = self._clip_bounds(Y.shape[1])
        censored = None
        self.n_censored_ = None
        if self.clip_bounds_ is not None:
            Y = np.clip(Y, self.clip_bounds_[:, 0], self.clip_bounds_[:, 1])
            censored = censored_targets(Y, self.clip_bounds_[:, 0], self.clip_bounds_[:, 1])
            self.n_censored_ = np.count_nonzero(censored, axis=0)
        self.output_weights_ = self._output_weights(Y, w)

        self.basis_ = make_basis(self.basis).fit(X)
        Phi = self._transform(X)
        self._check_basis_spread(X, Phi)
        settings = SolverSettings(
            solver=self.solver, mip_gap=float(self.mip_gap), threads=self.threads, n_jobs=self.n_jobs,
            solver_options=self.solver_options, verbose=bool(self.verbose),
            max_thresholds=self.max_thresholds, refine=self.refine,
            refine_depth=self.refine_depth, screen_splits=self.screen_splits,
            split_type=self.split_type, max_split_features=self.max_split_features,
            split_margin=float(self.split_margin),
        )
        box = self._prediction_box(X, prediction_bounds)
        constraint_X = np.zeros((0, X.shape[1]))
        self.n_constraint_points_ = 0
        for round_ in range(1, MAX_BOX_ROUNDS + 1):
            problem = TreeProblem.from_user(
                X, Phi, Y, w, self.output_weights_, self.max_depth, self.split_penalty,
                self.coef_penalty, coef_bounds, prediction_bounds, deadline, settings,
                constraint_Phi=self._transform(constraint_X) if len(constraint_X) else None,
                censored=censored,
            )
            final = box is None
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                self._fit_problem(problem, X, Phi, Y, w, deadline)
                if not final:
                    points, stopped = self._box_violations(box, prediction_bounds, deadline)
                    certified = self.prediction_bounds_certified_
                    final = (certified or not len(points) or round_ == MAX_BOX_ROUNDS
                             or deadline.expired())
                    if final and not certified:
                        self._warn_uncertified(round_, len(constraint_X), prediction_bounds,
                                               points, stopped)
            if final:
                for w_ in caught:  # only the last round's warnings matter
                    warnings.warn_explicit(w_.message, w_.category, w_.filename, w_.lineno)
                break
            constraint_X = np.vstack([constraint_X, points])
            self.n_constraint_points_ = len(constraint_X)
        self.solve_time_ = deadline.elapsed()
        return self

    def _fit_problem(self, problem, X, Phi, Y, w, deadline):
        """Choose, solve, unscale, polish and check one problem."""
        # The plan decides which solvers run, with what time and from which tree; its
        # check raises the solvers' own reasons before anything is built.
        the_plan = plan(problem, self.method)
        the_plan.check(problem)
        self._warn_unused_solver_options(the_plan)
        leaf_problem = problem.leaf_problem()
        leaf_problem.solve(np.zeros(0, dtype=int))  # infeasible bounds fail here, clearly
        root, report = run(problem, the_plan)
        self.method_ = the_plan.method
        if root is None:
            raise RuntimeError(
                f"The solver {report.solver!r} found no feasible tree (status: "
                f"{report.status}) within time_limit={self.time_limit}. Raise time_limit "
                "or shrink the problem (fewer samples, basis functions or depth)."
            )
        tree, leaf_costs = self._polish(unscale_tree(root, X), leaf_problem, problem.scaling,
                                        X, w)
        polished = leaf_costs + problem.split_penalty * (tree.node_count - tree.n_leaves)
        self._set_result(tree, report, problem, X, Phi, Y, w, deadline, polished)

    def _prediction_box(self, X, prediction_bounds):
        """The box where ``prediction_bounds_on="box"`` enforces the bounds (or ``None``)."""
        if self.prediction_bounds_on == "samples":
            return None
        if prediction_bounds is None:
            raise ValueError(
                "prediction_bounds_on='box' enforces prediction_bounds over a box of "
                "states, but prediction_bounds is None. Set prediction_bounds=(lower, upper)."
            )
        if self.prediction_box is None:
            return np.column_stack([X.min(axis=0), X.max(axis=0)])
        box = np.asarray(self.prediction_box, dtype=np.float64)
        if box.shape != (X.shape[1], 2) or not np.all(np.isfinite(box)) or np.any(
                box[:, 0] > box[:, 1]):
            raise ValueError(
                f"prediction_box must be finite (lower, upper) pairs, one per feature: an "
                f"array of shape ({X.shape[1]}, 2) with lower <= upper; got "
                f"{self.prediction_box!r}."
            )
        return box

    def _box_violations(self, box, prediction_bounds, deadline):
        """States of the box where a leaf's expression leaves the bounds (attained
        extremes) and what stopped a range search early (a set of reasons); sets
        ``prediction_range_`` and whether it lies within the bounds."""
        from ._range import output_range

        lo, hi = prediction_bounds
        tol = BOX_TOLERANCE * max(abs(lo), abs(hi), 1e-300)
        # The raw expressions: the leaf LP constrains them, not the clipped law.
        ranges = output_range(self, box, tol=0.1 * tol, clipped=False, deadline=deadline)
        points = []
        for leaf in ranges:
            for o in leaf.outputs:
                # a search closed to 0.1 tol without such a point certifies the bound to tol
                if o.min_value < lo - 0.9 * tol:
                    points.append(o.argmin)
                if o.max_value > hi + 0.9 * tol:
                    points.append(o.argmax)
        outputs = [[leaf.outputs[k] for leaf in ranges] for k in range(self.n_outputs_)]
        self.prediction_range_ = np.array(
            [[min(o.lower for o in out), max(o.upper for o in out)] for out in outputs])
        self.prediction_range_tol_ = np.array([max(o.tol for o in out) for out in outputs])
        self.prediction_bounds_certified_ = bool(
            np.all(self.prediction_range_[:, 0] >= lo - tol)
            and np.all(self.prediction_range_[:, 1] <= hi + tol))
        stopped = {o.stopped_by for out in outputs for o in out} - {None}
        return np.array(points).reshape(-1, box.shape[0]), stopped

    def _warn_uncertified(self, rounds, n_points, prediction_bounds, points, stopped):
        """The last round of ``prediction_bounds_on="box"`` left the bounds uncertified."""
        bounds = tuple(float(b) for b in prediction_bounds)
        ranges = self.prediction_range_.tolist()
        if len(points):
            why = (f"the law still leaves prediction_bounds={bounds} inside the box, e.g. at "
                   f"{points[0].tolist()} (certified range {ranges})")
        else:
            why = (f"the range search stopped ({' and '.join(sorted(stopped)) or 'at tol'}) before it "
                   f"certified prediction_bounds={bounds}: the law keeps them at every state "
                   f"it tried, but its certified range is {ranges} (tolerance reached "
                   f"{self.prediction_range_tol_.tolist()})")
        warnings.warn(
            f"prediction_bounds_on='box': after {rounds} rounds ({n_points} constraint points) "
            f"{why}; the law is returned as it is, with prediction_bounds_certified_=False. "
            "Raise time_limit or widen the bounds.",
            UncertifiedBoundsWarning, stacklevel=3)

    def _warn_unused_solver_options(self, the_plan):
        """``solver_options`` (checked by the plan) are ignored by a plan without a MILP stage."""
        if not self.solver_options or the_plan.uses("milp"):
            return
        chosen = f"method='auto' chose {the_plan.method!r}" if self.method == "auto" else (
            f"method={the_plan.method!r}")
        warnings.warn(
            f"solver_options={self.solver_options!r} are options of the MILP solver "
            f"{self.solver!r}, but {chosen}, which runs no MILP: they are ignored. Use "
            "method='milp' (or refine='milp') for them to apply, or drop solver_options.",
            UserWarning, stacklevel=4)

    def _clip_bounds(self, n_out):
        """``clip_bounds`` as an array ``(n_out, 2)`` with infinite open sides, or ``None``."""
        if self.clip_bounds is None:
            return None
        try:
            raw = np.array(self.clip_bounds, dtype=object)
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
            f"open side, never NaN); got {self.clip_bounds!r}."
        )

    def _output_weights(self, Y, w):
        n_out = Y.shape[1]
        if self.output_weights is not None:
            ow = np.asarray(self.output_weights, dtype=np.float64).reshape(-1)
            if ow.shape != (n_out,) or not np.all(np.isfinite(ow)) or np.any(ow <= 0):
                raise ValueError(
                    f"output_weights must hold {n_out} positive finite numbers (one per "
                    f"output); got {self.output_weights!r}."
                )
            return ow
        if n_out == 1:
            return np.ones(1)
        scale = np.array([w @ np.abs(Y[:, o] - np.median(Y[:, o])) for o in range(n_out)])
        return 1.0 / np.where(scale > 0, scale, 1.0)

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

    def _check_basis_spread(self, X, Phi):
        """Refuse a basis with two or more almost constant columns (:data:`NEARLY_CONSTANT_SPREAD`)."""
        size = np.abs(Phi).max(axis=0) if len(Phi) else np.zeros(Phi.shape[1])
        nonzero = size > 0
        spread = np.full(Phi.shape[1], np.inf)
        spread[nonzero] = np.ptp(Phi[:, nonzero], axis=0) / size[nonzero]
        flat = np.flatnonzero(spread < NEARLY_CONSTANT_SPREAD)
        if flat.size < 2:  # one almost constant column is a constant, well scaled
            return
        names = self._basis_names()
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

    def _basis_names(self):
        names = getattr(self, "feature_names_in_", None)
        try:
            if names is not None:
                return np.asarray(self.basis_.get_feature_names_out(names), dtype=object)
            return np.asarray(self.basis_.get_feature_names_out(), dtype=object)
        except (AttributeError, TypeError, ValueError):
            n = self.basis_.transform(np.zeros((1, self.n_features_in_))).shape[1]
            return np.asarray([f"phi{k}" for k in range(n)], dtype=object)

    def _polish(self, root, leaf_problem, scaling, X, w):
        """Re-solve each leaf's LP on its samples (scaled problem), map the
        coefficients to the user's units, and check the routing.

        Returns the tree and the sum of the leaves' LP costs (scaled units)."""
        leaf_costs = 0.0
        second = None
        for leaf in leaves_of(root):
            cost, coef = leaf_problem.solve(leaf.samples)
            if leaf.cost is not None and cost > leaf.cost * (1 + 1e-9) + 1e-15:
                # The solver reached a cheaper solution of this leaf LP (its cost is exact, from
                # coefficients) than the re-solve did: an ill-conditioned LP (e.g. a coef_bound of
                # 1e5 that binds) can stop in different places within tolerances. Solve it once
                # more from scratch with the other leaf-LP solver and keep the better.
                second = second or leaf_problem.other_engine()
                if second is not None:
                    cost2, coef2 = second.solve(leaf.samples)
                    if cost2 < cost:
                        cost, coef = cost2, coef2
            leaf_costs += cost
            leaf.coef = scaling.coef_to_user(coef)
        tree = SymbolicTree(root, self.n_outputs_, leaf_problem.Phi.shape[1], n_features=X.shape[1])
        tree.set_node_samples(X, w)
        # The routing rule must reproduce the solver's assignment exactly.
        leaf_of = tree.apply(X)
        for node_id, leaf in zip(np.flatnonzero(tree.is_leaf), leaves_of(root), strict=True):
            if not np.array_equal(np.flatnonzero(leaf_of == node_id), np.sort(leaf.samples)):
                raise RuntimeError(
                    "Internal error: routing the training data through the extracted tree "
                    "does not reproduce the solver's assignment; please report this."
                )
        return tree, leaf_costs

    def _set_result(self, tree, report, problem, X, Phi, Y, w, deadline, polished=None):
        self.tree_ = tree
        self.basis_names_ = self._basis_names()
        self.n_leaves_ = tree.n_leaves
        objective, *_ = tree.objective(X, Phi, Y, w, self.split_penalty, self.coef_penalty,
                                       self.output_weights_, problem.censored)
        scaling = problem.scaling
        # The polish re-solves the solver's leaves, so (in the solver's own,
        # scaled units) it can only lower the objective, up to LP tolerances;
        # more means the solver's solution leaked through its tolerances.
        reported = report.objective
        if polished is not None and reported is not None and polished > (
                reported + 1e-6 * max(abs(polished), abs(reported)) + OBJECTIVE_NOISE):
            self._objective_leaked(report, scaling.objective_to_user(polished),
                                   scaling.objective_to_user(reported))
        self.objective_ = objective
        self.objective_bound_ = scaling.objective_to_user(report.bound)
        if report.bound is None:
            self.mip_gap_ = None
        else:
            # In the solver's units, where the bound was proven (the user-unit
            # objective carries the rounding of mapping coefficients back).
            scaled = objective / scaling.objective_scale if polished is None else polished
            self.mip_gap_ = relative_gap(scaled, report.bound)
        # Never "optimal" with a gap above the one asked for, whatever the solver said; the
        # solvers' own rule (within_gap), so a gap closed to noise is closed with mip_gap=0.
        self.is_optimal_ = bool(report.is_optimal and report.bound is not None
                                and within_gap(scaled, report.bound, self.mip_gap))
        self.optimality_scope_ = report.proven_over
        self.solver_status_ = str(report.status)
        self.solver_stats_ = dict(report.stats or {})
        size = report.model_size or (None, None, None)
        self.n_variables_, self.n_constraints_, self.n_binary_ = size
        # A greedy tree is a heuristic by request: warn only when it was cut short.
        heuristic = report.solver == "greedy" and not report.time_limit_reached
        if not self.is_optimal_ and not heuristic:
            gap = "unknown" if self.mip_gap_ is None else f"{self.mip_gap_:.3g}"
            warnings.warn(
                f"The solver stopped before proving optimality (status: {report.status}, "
                f"time {deadline.elapsed():.1f} s, relative gap {gap}); the best tree found "
                "is returned. Raise time_limit for a certified optimum.",
                ConvergenceWarning,
                stacklevel=3,
            )
        self._warn_binding_bounds(tree, problem, X, Phi, Y, w)

    def _objective_leaked(self, report, polished, reported):
        """The polished tree costs more than its solver said: raise, or for a greedy tree warn.

        After a MILP, its solution leaked through the MILP solver's
        tolerances. After the exact or greedy search, which solve the same leaf
        LPs as the polish, two solves of one leaf's samples disagree: the leaf
        LPs are ill-conditioned. A greedy tree claims no optimum, so it is
        kept, with its polished objective (``objective_``); the exact
        search's certificate rests on those LPs, so it raises.
        """
        found = (f"The extracted tree's objective {polished!r} exceeds the objective "
                 f"{reported!r} the {report.solver!r} solver reported for the same partition")
        if report.solver not in ("exact", "greedy"):
            raise RuntimeError(
                f"{found}: the MILP solver's solution leaks through its tolerances. Tighten "
                "them, e.g. solver_options={'mip_feasibility_tolerance': 1e-10} for HiGHS, or "
                "narrow coef_bound / prediction_bounds."
            )
        message = (
            f"{found}: solved twice on the same samples, a leaf LP stopped at different "
            "costs, so the leaf LPs are ill-conditioned (basis functions almost collinear on "
            "the data, e.g. of features far from 0 against their spread, or a wide coef_bound "
            "that binds). Centre and scale the features, narrow coef_bound, or choose a basis "
            "whose functions differ more on the data."
        )
        if report.solver == "exact":
            raise RuntimeError(message)
        warnings.warn(f"{message} The greedy tree is returned with its polished objective.",
                      RuntimeWarning, stacklevel=4)

    def _warn_binding_bounds(self, tree, problem, X, Phi, Y, w):
        """Warn when ``coef_bound`` or ``prediction_bounds`` changes the optimum."""
        lo, hi = _as_bounds(self.coef_bound, "coef_bound", must_contain_zero=True)
        coef = tree.coef3[tree.is_leaf]
        atol = 1e-9 * max(abs(lo), abs(hi))
        at_bound = np.isclose(coef, hi, rtol=1e-7, atol=atol) | np.isclose(
            coef, lo, rtol=1e-7, atol=atol)
        at_bound &= coef != 0
        if at_bound.any():
            leaf, o, k = (int(v) for v in np.argwhere(at_bound)[0])
            node = int(np.flatnonzero(tree.is_leaf)[leaf])
            warnings.warn(
                f"coef_bound=({lo:g}, {hi:g}) binds: {int(at_bound.sum())} coefficient(s) of "
                f"the optimum sit at the bound (e.g. leaf {node}, output {o}, basis function "
                f"{self.basis_names_[k]!r} = {coef[leaf, o, k]:g}), so the fit is limited by "
                "it. Widen coef_bound (or rescale the inputs).",
                BoundBindingWarning,
                stacklevel=4,
            )
        if self.prediction_bounds is None:
            return
        # Binding means the leaves would be cheaper without the bounds.
        free = LeafProblem(problem.Phi, problem.Y, problem.sample_weight,
                           problem.output_weight, (problem.coef_lower, problem.coef_upper),
                           problem.coef_penalty, None, censored=problem.censored)
        leaf_of = tree.apply(X)
        bounded = problem.leaf_problem()
        for node in np.flatnonzero(tree.is_leaf):
            samples = np.flatnonzero(leaf_of == node)
            with_bounds, _ = bounded.solve(samples)
            without, _ = free.solve(samples)
            if without < with_bounds - 1e-7 * max(with_bounds, 1e-12):
                p_lo, p_hi = _as_bounds(self.prediction_bounds, "prediction_bounds", False)
                warnings.warn(
                    f"prediction_bounds=({p_lo:g}, {p_hi:g}) bind: leaf {int(node)} would "
                    f"fit its samples better without them (objective term "
                    f"{with_bounds * problem.scaling.objective_scale:.6g} instead of "
                    f"{without * problem.scaling.objective_scale:.6g}). Widen them if the "
                    "law need not stay within them.",
                    BoundBindingWarning,
                    stacklevel=4,
                )
                return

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

    def export_text(self, precision=4):
        """The splits and each leaf's expression as indented text.

        Parameters
        ----------
        precision : int, default=4
            Significant digits of thresholds and coefficients.

        Returns
        -------
        text : str
        """
        from .export import export_text

        return export_text(self, precision=precision)

    # ------------------------------------------------- symbolic views and code
    # Thin wrappers: the work is done in export.py and policy.py.
    def to_sympy(self, precision=None, symbols=None):
        """The control law as a ``sympy.Piecewise`` in symbols named after the features.

        Parameters
        ----------
        precision : int or None, default=None
            ``None`` keeps the exact coefficients and thresholds; an int
            rounds them to that many significant digits.
        symbols : list of sympy.Symbol, optional
            One symbol per feature.

        Returns
        -------
        law : sympy.Expr or sympy.Matrix
            A ``Piecewise`` with one piece per leaf (the leaf's expression for
            a tree of depth 0); a column ``Matrix`` of them for several
            outputs. See :func:`sktree_symbolic.export.to_sympy`.

        Examples
        --------
        >>> import numpy as np
        >>> from sktree_symbolic import SymbolicTreeRegressor
        >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
        >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
        >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
        >>> model.to_sympy(precision=3)
        Piecewise((2*x0, x0 < 1), (3, x0 >= 1))
        """
        from .export import to_sympy

        return to_sympy(self, precision=precision, symbols=symbols)

    def to_latex(self, precision=4, leaf=None):
        """LaTeX of the whole law (a ``cases`` environment) or of one leaf.

        Parameters
        ----------
        precision : int, default=4
            Significant digits of coefficients and thresholds.
        leaf : int or None, default=None
            A leaf id of ``tree_`` for that leaf's expression only.

        Returns
        -------
        latex : str
            See :func:`sktree_symbolic.export.to_latex`.

        Examples
        --------
        >>> import numpy as np
        >>> from sktree_symbolic import SymbolicTreeRegressor
        >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
        >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
        >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
        >>> model.to_latex(precision=3, leaf=1)
        '2 x_{0}'
        """
        from .export import to_latex

        return to_latex(self, precision=precision, leaf=leaf)

    def to_python(self, function_name="control_law"):
        """Source of a dependency-free Python function ``f(x)`` for one state.

        Parameters
        ----------
        function_name : str, default="control_law"
            Name of the generated function.

        Returns
        -------
        source : str
            ``import math`` and the function; compile it with
            :func:`sktree_symbolic.export.compile_python`. See
            :func:`sktree_symbolic.export.to_python`.

        Examples
        --------
        >>> import numpy as np
        >>> from sktree_symbolic import SymbolicTreeRegressor
        >>> from sktree_symbolic.export import compile_python
        >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
        >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
        >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
        >>> law = compile_python(model.to_python())
        >>> round(law([1.5]), 12)
        3.0
        """
        from .export import to_python

        return to_python(self, function_name=function_name)

    def to_c(self, function_name="control_law", dtype="double", box=None, layout="unrolled"):
        """A self-contained C99 function, header and batch entry point for the law.

        Parameters
        ----------
        function_name : str, default="control_law"
            Name of the one-state function (the batch one adds ``_batch``).
        dtype : {"double", "float", "q15", "q31"} or "q<n>", default="double"
            C type used throughout; the fixed-point types write integer-only
            code over ``box`` with a certified error bound
            (:func:`sktree_symbolic.export.to_c`, docs/embedded.md).
        box : array-like of shape (n_features, 2) or None, default=None
            The states' box; fixed-point types only.
        layout : {"unrolled", "table"}, default="unrolled"
            Nested ``if`` statements and one expression per leaf, or the tree
            and the terms as constant tables walked by two loops (less flash).

        Returns
        -------
        code : CCode
            ``.source`` and ``.header``; build and load it with
            :func:`sktree_symbolic.export.compile_c`. See
            :func:`sktree_symbolic.export.to_c`.

        Examples
        --------
        >>> import numpy as np
        >>> from sktree_symbolic import SymbolicTreeRegressor
        >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
        >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
        >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
        >>> "double control_law(const double *x);" in model.to_c().header
        True
        """
        from .export import to_c

        return to_c(self, function_name=function_name, dtype=dtype, box=box, layout=layout)

    def output_range(self, bounds, tol=1e-6, max_boxes=200_000, *, clipped=True,
                     time_limit=None):
        """Certified range of the law over a box of states, leaf by leaf.

        For each leaf, the minimum and maximum of the law (``predict``) over
        the part of the box the leaf covers, by a spatial branch and bound
        with interval arithmetic (:mod:`sktree_symbolic._range`): the
        reported ``lower``/``upper`` are certified (the law never leaves them
        inside the box), and the extremes are attained to within ``tol`` at
        the states ``argmin``/``argmax``. Every basis with sympy expressions
        is supported (the presets, ``FunctionBasis``, ``PaperBasis``), and
        leaves cut by oblique splits (polytopes) as well as by axis splits.

        Parameters
        ----------
        bounds : array-like of shape (n_features, 2)
            ``(lower, upper)`` of every feature: the operating box.
        tol : float, default=1e-6
            Absolute tolerance of the extremes, in the output's units.
        max_boxes : int, default=200_000
            Work bound of each search; a search stopped by it still returns
            certified bounds, with the tolerance it reached in ``tol`` and
            ``converged=False``.
        clipped : bool, default=True
            With ``clip_bounds``: ``True`` gives the range of the clipped law
            (what ``predict`` returns), ``False`` the range of the leaves' raw
            expressions (what ``prediction_bounds`` constrain). Without
            ``clip_bounds`` both are the same.
        time_limit : float or None, default=None
            Wall-clock seconds for all the searches; one stopped by it returns
            certified bounds as ``max_boxes`` does (``stopped_by="time_limit"``).

        Returns
        -------
        ranges : list of LeafRange
            One per leaf that meets the box, left to right: ``leaf``,
            ``box`` (the leaf's region within the box) and ``outputs``, one
            :class:`~sktree_symbolic._range.OutputRange` per output
            (``lower``, ``upper``, ``min_value``, ``argmin``, ``max_value``,
            ``argmax``, ``tol``, ``converged``, ``stopped_by``).

        Examples
        --------
        >>> import numpy as np
        >>> from sktree_symbolic import SymbolicTreeRegressor
        >>> X = np.linspace(0, 2, 21).reshape(-1, 1)
        >>> y = np.where(X[:, 0] < 1, X[:, 0] ** 2 - X[:, 0], 1.0)
        >>> model = SymbolicTreeRegressor(max_depth=1, coef_penalty=0).fit(X, y)
        >>> first = model.output_range([[0.0, 2.0]])[0].outputs[0]
        >>> round(first.min_value, 6), round(float(first.argmin[0]), 3)
        (-0.25, 0.5)
        """
        from ._range import output_range

        if time_limit is not None and not (isinstance(time_limit, (int, float))
                                           and not isinstance(time_limit, bool)
                                           and time_limit > 0):
            raise ValueError(f"time_limit must be a positive number of seconds or None; got "
                             f"{time_limit!r}.")
        return output_range(self, bounds, tol=tol, max_boxes=max_boxes, clipped=bool(clipped),
                            deadline=None if time_limit is None else Deadline(time_limit))

    def to_casadi(self, function_name="control_law"):
        """The law as a ``casadi.Function`` ``u = f(x)`` (nested ``if_else``).

        Equal to ``predict`` and differentiable inside each leaf: for a
        CasADi simulation, a verifier, or the initial guess of an NMPC.

        Parameters
        ----------
        function_name : str, default="control_law"
            Name of the CasADi function.

        Returns
        -------
        law : casadi.Function
            Input ``x`` (``n_features_in_`` values), output ``u``
            (``n_outputs_`` values). See :func:`sktree_symbolic.export.to_casadi`.
        """
        from .export import to_casadi

        return to_casadi(self, function_name=function_name)

    def as_policy(self, backend="python", **kwargs):
        """The fitted law as a callable ``x -> u`` with no validation per call.

        Parameters
        ----------
        backend : {"python", "c", "numpy"}, default="python"
            Generated Python, compiled C (ctypes) or the fitted arrays.
        **kwargs
            Passed to :class:`sktree_symbolic.policy.TreePolicy` (``dtype``,
            ``compiler``).

        Returns
        -------
        policy : TreePolicy
            For :func:`sktree_symbolic.mpc.simulate_closed_loop` or any
            control loop.

        Examples
        --------
        >>> import numpy as np
        >>> from sktree_symbolic import SymbolicTreeRegressor
        >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
        >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
        >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
        >>> policy = model.as_policy()
        >>> round(policy(np.array([0.25])), 12)
        0.5
        """
        from .policy import TreePolicy

        return TreePolicy(self, backend=backend, **kwargs)

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = True
        return tags
