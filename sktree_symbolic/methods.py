"""Configuration objects of the methods and of oblique splits.

:class:`~sktree_symbolic.SymbolicTreeRegressor` takes every setting that only
one method reads inside that method's object, ``method=Greedy(screen_splits=8)``,
as ``GaussianProcessRegressor`` takes ``kernel=RBF(...)``. They are
scikit-learn parameter holders (``get_params``/``set_params``), so nested
names reach them: ``GridSearchCV(model, {"method__screen_splits": [8, 16]})``
with ``model.method = Greedy()``, and ``clone`` copies them. Like an
estimator's, their constructors store the arguments untouched;
:meth:`MethodConfig.validate` (called by ``fit``) checks them, with errors that
name the field as ``method.screen_splits``.

The user guide's "Solvers and their options" maps every former parameter to
its place here.
"""

from __future__ import annotations

from numbers import Integral, Real

from sklearn.base import BaseEstimator
from sklearn.utils._param_validation import Interval, StrOptions, validate_parameter_constraints

__all__ = ["Exact", "Greedy", "MILP", "ObliqueSplits"]


class MethodConfig(BaseEstimator):
    """Base of the configuration objects: parameters, validation, the method's name."""

    name = None
    """The method's name in :data:`~sktree_symbolic.solvers.SOLVERS` (``None``: not a method)."""

    _parameter_constraints: dict = {}

    def validate(self, prefix):
        """Check every field; an error names it as ``f"{prefix}.{field}"``.

        Parameters
        ----------
        prefix : str
            The estimator's parameter holding this object, e.g. ``"method"``.

        Raises
        ------
        sklearn.utils._param_validation.InvalidParameterError
            A ``ValueError`` (and ``TypeError``) naming the field, what it must
            be and what it got.
        """
        params = self.get_params(deep=False)
        validate_parameter_constraints(
            {f"{prefix}.{k}": v for k, v in self._parameter_constraints.items()},
            {f"{prefix}.{k}": v for k, v in params.items()},
            caller_name="SymbolicTreeRegressor",
        )


class Exact(MethodConfig):
    """The exact search: a branch and bound over the nodes, one leaf LP per candidate leaf.

    It has no settings of its own: ``max_thresholds`` (the candidate set),
    ``time_limit`` and ``n_jobs`` are the estimator's. See
    :func:`sktree_symbolic.solvers.exact.solve` and the user guide,
    "Solvers and their options".

    Examples
    --------
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.methods import Exact
    >>> SymbolicTreeRegressor(method=Exact())
    SymbolicTreeRegressor(method=Exact())
    """

    name = "exact"


class MILP(MethodConfig):
    """The paper's mixed-integer linear program.

    Parameters
    ----------
    solver : str, default="highs"
        The MILP solver: ``"highs"`` (HiGHS through ``highspy``, always
        installed, started from the exact search's tree under a
        ``time_limit``) or any MILP solver Pyomo reaches, e.g. ``"gurobi"``,
        ``"cplex"``, ``"scip"``, ``"cbc"``. HiGHS runs ``n_jobs`` threads.
    options : dict or None, default=None
        Options passed to the MILP solver verbatim, over the package's
        defaults (for HiGHS
        :data:`~sktree_symbolic.solvers.milp.HIGHS_DEFAULTS`); with HiGHS every
        name, type and range is checked (an error names the option).

    Examples
    --------
    >>> from sktree_symbolic.methods import MILP
    >>> MILP(options={"mip_feasibility_tolerance": 1e-10})
    MILP(options={'mip_feasibility_tolerance': 1e-10})
    """

    name = "milp"

    _parameter_constraints: dict = {
        "solver": [str],
        "options": [None, dict],
    }

    def __init__(self, solver="highs", options=None):
        self.solver = solver
        self.options = options


class Greedy(MethodConfig):
    """The greedy top-down fit, scored by the leaf LPs of the children.

    Parameters
    ----------
    screen_splits : int or None, default=16
        At a node of more than
        :data:`~sktree_symbolic.solvers.greedy.SCREEN_MIN_SAMPLES` samples the
        leaf LPs first score only the ``screen_splits`` candidate splits (all
        features together) that a cheap fit of the two children ranks best
        (:mod:`sktree_symbolic.solvers._screen`), then the next
        ``2 screen_splits``, ``4 screen_splits``, ... while none improves on
        the node's leaf, so a node stays a leaf only once every candidate was
        scored. The split is always chosen by the leaf LPs. ``None`` scores
        every candidate.
    refine : {None, "exact", "milp"} or MILP, default=None
        ``None``: the plain greedy tree. ``"exact"``: an exact lookahead over
        ``refine_depth`` levels on the thinned thresholds, each threshold then
        polished among its unthinned neighbours, and last the exact search
        over all thresholds started from that tree for the rest of
        ``time_limit`` (without a time limit, only where ``method="auto"``
        would run the exact search); kept only where cheaper
        (:mod:`sktree_symbolic.solvers.greedy`). ``"milp"``: the MILP on
        HiGHS started from the greedy tree for the rest of ``time_limit``
        (which it needs), with :class:`MILP`'s defaults; a :class:`MILP`
        object, e.g. ``refine=MILP(options={"mip_rel_gap": 1e-3})``, is that
        refinement with its solver and options (searchable as
        ``method__refine__options``).
    refine_depth : int or None, default=2
        ``refine="exact"`` only: levels of the exact lookahead (clipped to
        ``max_depth``); ``None`` is ``max_depth``.

    Examples
    --------
    >>> from sktree_symbolic.methods import Greedy
    >>> Greedy(screen_splits=8, refine="exact")
    Greedy(refine='exact', screen_splits=8)
    >>> Greedy(refine=MILP(options={"mip_rel_gap": 1e-3}))
    Greedy(refine=MILP(options={'mip_rel_gap': 0.001}))
    """

    name = "greedy"

    def validate(self, prefix):
        """Check every field, and a :class:`MILP` ``refine``'s as ``f"{prefix}.refine.<field>"``."""
        super().validate(prefix)
        if isinstance(self.refine, MILP):
            self.refine.validate(f"{prefix}.refine")

    @property
    def refine_method(self):
        """``refine`` as a method name (``"milp"`` for a :class:`MILP` object)."""
        return "milp" if isinstance(self.refine, MILP) else self.refine

    _parameter_constraints: dict = {
        "screen_splits": [None, Interval(Integral, 1, None, closed="left")],
        "refine": [None, StrOptions({"exact", "milp"}), MILP],
        "refine_depth": [None, Interval(Integral, 1, None, closed="left")],
    }

    def __init__(self, screen_splits=16, refine=None, refine_depth=2):
        self.screen_splits = screen_splits
        self.refine = refine
        self.refine_depth = refine_depth


class ObliqueSplits(MethodConfig):
    """Oblique splits, on a hyperplane of a few features (``split_type=ObliqueSplits()``).

    A sample goes right when ``a @ x >= b``; ``split_type="oblique"`` is
    ``ObliqueSplits()``. The normal ``a`` is
    scaled to unit Euclidean length in the user's units (user guide,
    "Oblique splits"); the MILP and the greedy fit take them, the exact search
    does not.

    Parameters
    ----------
    max_features : int, default=2
        Most nonzero weights of a split's normal.
    margin : float, default=1e-4
        The MILP's routing margin in the units of the features scaled to
        ``[0, 1]``: a sample goes left when ``a . x' + margin <= b'``, so that
        the fitted tree's routing rule reproduces the solver's assignment
        exactly. In ``(0, 1)``.

    Examples
    --------
    >>> from sktree_symbolic.methods import ObliqueSplits
    >>> ObliqueSplits(max_features=3)
    ObliqueSplits(max_features=3)
    """

    _parameter_constraints: dict = {
        "max_features": [Interval(Integral, 1, None, closed="left")],
        "margin": [Interval(Real, 0, 1, closed="neither")],
    }

    def __init__(self, max_features=2, margin=1e-4):
        self.max_features = max_features
        self.margin = margin


METHOD_CONFIGS = {cls.name: cls for cls in (Exact, Greedy, MILP)}
"""Method name -> its configuration class (``method="greedy"`` is ``Greedy()``)."""
