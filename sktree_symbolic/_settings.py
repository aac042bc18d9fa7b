"""From the estimator's parameters to the solvers' :class:`~sktree_symbolic._problem.SolverSettings`.

The estimator's constructor holds what every method reads; what one method
alone reads lives in that method's configuration object
(:mod:`sktree_symbolic.methods`). This module maps both onto the one
``SolverSettings`` the solvers receive, and names the new place of every
former parameter (:data:`MOVED`): an old spelling is an error, never an
alias.
"""

from __future__ import annotations

from dataclasses import replace

from ._problem import SolverSettings
from .methods import METHOD_CONFIGS, MILP, Greedy, ObliqueSplits

__all__ = ["MOVED", "check_moved", "check_set_params", "RefuseMovedParameters", "method_config",
           "solver_settings", "for_method", "GREEDY_AUTO_THRESHOLDS"]

MOVED = {
    "prediction_box": "prediction_bounds_on=<array of shape (n_features, 2)>",
    "max_split_features": "split_type=ObliqueSplits(max_features=...)",
    "split_margin": "split_type=ObliqueSplits(margin=...)",
    "screen_splits": "method=Greedy(screen_splits=...)",
    "refine": "method=Greedy(refine=...)",
    "refine_depth": "method=Greedy(refine_depth=...)",
    "solver": "method=MILP(solver=...)",
    "threads": "n_jobs=..., which also sets HiGHS's threads for the MILP",
    "solver_options": "method=MILP(options=...)",
}
"""Former parameter of ``SymbolicTreeRegressor`` -> where it is now."""

GREEDY_AUTO_THRESHOLDS = 32
"""``max_thresholds="auto"`` for the greedy fit: candidate thresholds per feature and node."""


def check_moved(params):
    """Raise ``TypeError`` for a former parameter's name, naming its new place."""
    for name in params:
        if name in MOVED:
            raise TypeError(f"{name!r} is now {MOVED[name]}; the user guide's 'Solvers and "
                            "their options' maps every former parameter to its new place.")


def check_set_params(model, params):
    """``set_params``'s errors: a former parameter's name (:func:`check_moved`), and a
    nested name (``method__screen_splits``) whose outer parameter is a name, not an
    object with fields."""
    check_moved({k: v for k, v in params.items() if k in MOVED})
    for key in params:
        outer = key.split("__")[0]
        value = params.get(outer, getattr(model, outer, None))
        if "__" in key and isinstance(value, str):
            raise ValueError(f"{key} sets a field of {outer}'s object, but {outer}={value!r} "
                             "is a name; give the object, e.g. method=Greedy() or "
                             "split_type=ObliqueSplits().")


class RefuseMovedParameters:
    """A constructor given a former parameter's name raises the error of :func:`check_moved`.

    The check sits in ``__new__`` so that ``__init__`` keeps the explicit
    signature scikit-learn reads (no ``**kwargs``); any other unknown name
    is Python's own ``TypeError`` from ``__init__``.
    """

    def __new__(cls, *args, **kwargs):
        check_moved(kwargs)
        return super().__new__(cls)


def method_config(method):
    """``(name, config)`` of the ``method`` parameter: ``"auto"`` has no config."""
    if isinstance(method, str):
        return method, (None if method == "auto" else METHOD_CONFIGS[method]())
    return method.name, method


def solver_settings(model):
    """The :class:`SolverSettings` of a ``SymbolicTreeRegressor``'s (validated) parameters.

    The method's configuration object is validated here (errors name
    ``method.<field>`` or ``split_type.<field>``). Settings of the methods
    that are not ``method`` are their configs' defaults, except the MILP's
    of ``method=Greedy(refine=MILP(...))``, which are that object's.
    ``max_thresholds`` is resolved for the greedy fit here and for the
    method that runs by :func:`for_method`.
    """
    _, config = method_config(model.method)
    if config is not None:
        config.validate("method")
    split = ObliqueSplits() if model.split_type == "oblique" else model.split_type
    if isinstance(split, ObliqueSplits):
        split.validate("split_type")
    greedy = config if isinstance(config, Greedy) else Greedy()
    milp = (config if isinstance(config, MILP)
            else greedy.refine if isinstance(greedy.refine, MILP) else MILP())
    oblique = split if isinstance(split, ObliqueSplits) else ObliqueSplits()
    return SolverSettings(
        solver=milp.solver, mip_gap=float(model.mip_gap), threads=_milp_threads(model.n_jobs),
        n_jobs=model.n_jobs, solver_options=milp.options, verbose=bool(model.verbose),
        max_thresholds=(GREEDY_AUTO_THRESHOLDS if model.max_thresholds == "auto"
                        else model.max_thresholds),
        refine=greedy.refine_method, refine_depth=greedy.refine_depth,
        screen_splits=greedy.screen_splits,
        split_type="axis" if split == "axis" else "oblique",
        max_split_features=oblique.max_features, split_margin=float(oblique.margin),
    )


def _milp_threads(n_jobs):
    """HiGHS's ``threads`` for ``n_jobs`` (``None`` keeps HiGHS's default; joblib's ``-1``)."""
    if n_jobs is None:
        return None
    from joblib import effective_n_jobs

    return max(1, int(effective_n_jobs(n_jobs)))


def for_method(settings, method, max_thresholds, chosen_by_auto):
    """``settings`` for the method that runs: the exact search's candidate set.

    ``max_thresholds="auto"`` is every threshold for the exact search and the
    MILP (:data:`GREEDY_AUTO_THRESHOLDS` for the greedy fit, already in
    ``settings.max_thresholds``); an int thins the exact search's candidates
    too (``settings.exact_max_thresholds``), which then certifies its tree
    over those candidates. Every other exact stage (the MILP's start and tie
    break, the greedy fit's completion) keeps all thresholds. The MILP's
    thresholds are continuous variables, so it takes no candidate set: an
    int is refused for it.
    """
    if method == "milp" and not (max_thresholds is None or max_thresholds == "auto"):
        chosen = "method='auto' chose 'milp'" if chosen_by_auto else "method='milp'"
        raise ValueError(
            f"max_thresholds={max_thresholds!r} thins the candidate thresholds, but {chosen}, "
            "whose thresholds are continuous variables over all of them. Use "
            "max_thresholds='auto' (or None) with the MILP, or method='exact' (certified "
            "over the thinned candidates) or 'greedy'."
        )
    thinned = None if max_thresholds == "auto" else max_thresholds
    return replace(settings, exact_max_thresholds=thinned if method == "exact" else None)
