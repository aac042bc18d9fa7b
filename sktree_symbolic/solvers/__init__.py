"""Solvers of the symbolic decision tree problem: one interface, a registry, one plan.

Solvers
-------
A solver is an object of the :class:`Solver` protocol (in the manner of
``pyomo.contrib.appsi`` and of scikit-learn's table of solvers in
``LogisticRegression``): a ``name``, ``available()``, ``supports(problem)``
(``None``, or why it cannot take ``problem``: a sentence naming the argument
at fault) and

``solve(problem, *, start=None) -> (root, report)``

taking a :class:`~sktree_symbolic._problem.TreeProblem` (scaled data,
penalties, bounds, depth, the fit's :class:`~sktree_symbolic._problem.Deadline`
and the method's settings) and, optionally, a start tree (``Split``/``Leaf``
nodes with the training samples of every node, e.g. another stage's result),
and returning the tree's structure as ``Split``/``Leaf`` nodes, every node
with its training samples (``None`` if no tree was found), and a
:class:`SolveReport` whose objective and bound are in the problem's (scaled)
units and whose :class:`Status` says how it ended. A solver honours
``problem.deadline``: it returns by its end with the best tree it has, or the
start tree if it found none better (the very object: that is how :func:`run`
knows which stage produced a tree).

:data:`SOLVERS` maps each name to its solver, importing its module on first
use (Pyomo takes seconds to import): ``"exact"``, ``"greedy"``,
``"oblique_greedy"`` and ``"milp"``.

The plan
--------
:func:`plan` turns a method (``"auto"``, ``"exact"``, ``"greedy"``,
``"milp"``) and a problem into the stages that run: which solver, with what
share of the time left, from which stage's tree, and why. It is the one
place that decides; :func:`run` executes it and the estimator checks it
(:meth:`Plan.check`) before anything is built. What a user sees:

* the tree returned is the best tree of the stages (the cheapest; between
  trees whose objectives tie within :data:`TIE_TOLERANCE`, the later stage's);
* ``report.stage`` names the stage that produced it (a stage that returns
  its start unchanged did not produce it: the tree is credited to the stage
  that did), ``report.solver`` and ``report.objective`` are those of the
  stage that returned it last;
* ``report.stats["stages"]`` lists every stage that ran, in order
  (:class:`StageRecord`), and ``report.stats["tree_stage"]`` repeats
  ``report.stage``;
* the bound is the best bound any stage proved, and ``is_optimal`` holds
  when a stage proved its tree optimal and the tree returned is no worse.

The stages of each method are given in :func:`plan`. The measurements
behind the shares are in ``docs/solver_plan.md``.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import NamedTuple, Protocol, runtime_checkable

from ._report import OBJECTIVE_NOISE, SolveReport, Status, relative_gap, within_gap
from ._size import AUTO_EXACT_MAX_LEAF_LPS, exact_search_fits

__all__ = ["Solver", "SolveReport", "Status", "SOLVERS", "METHODS", "get_solver", "choose_method",
           "exact_completion", "plan", "Plan", "Stage", "StageRecord", "run",
           "AUTO_EXACT_MAX_LEAF_LPS", "AUTO_OBLIQUE_MAX_MILP_SIZE", "MILP_SEED_SHARE",
           "OBLIQUE_SEED_SHARE", "FALLBACK_SHARE", "LARGE_FALLBACK_SHARE", "TIE_TOLERANCE",
           "OBJECTIVE_NOISE", "relative_gap", "within_gap", "load_kernels"]


@runtime_checkable
class Solver(Protocol):
    """What every registered solver provides (see the module docstring)."""

    name: str

    def available(self) -> bool:
        """Whether the solver can run on this machine (its dependencies import)."""

    def supports(self, problem) -> str | None:
        """``None``, or why the solver cannot take ``problem`` (naming the argument)."""

    def solve(self, problem, *, start=None):
        """``(root, report)``: the tree (``Split``/``Leaf``, or ``None``) and its :class:`SolveReport`."""


class _Registry(Mapping):
    """Solver name -> solver object, each module imported on first use."""

    def __init__(self, modules):
        self._modules = dict(modules)
        self._loaded = {}

    def __getitem__(self, name):
        if name not in self._loaded:
            module, _, attribute = self._modules[name].partition(":")
            self._loaded[name] = getattr(importlib.import_module(module, __name__),
                                         attribute or "SOLVER")
        return self._loaded[name]

    def __iter__(self):
        return iter(self._modules)

    def __len__(self):
        return len(self._modules)

    def __repr__(self):
        return f"SOLVERS({sorted(self._modules)})"


SOLVERS = _Registry({
    "exact": ".exact",
    "greedy": ".greedy",
    "oblique_greedy": ".greedy:OBLIQUE_SOLVER",  # the greedy growth, oblique split finder
    "milp": ".milp",
})
"""Name -> :class:`Solver`: ``"exact"``, ``"greedy"`` (axis-aligned splits),
``"oblique_greedy"`` (``split_type="oblique"``), ``"milp"``. Every module
defines its one registered object as ``SOLVER``."""

METHODS = ("auto", "exact", "greedy", "milp")
"""The values of ``method``: each resolves to a :class:`Plan` (:func:`plan`)."""


def get_solver(name):
    """The :class:`Solver` registered as ``name`` (a key of :data:`SOLVERS`)."""
    if name not in SOLVERS:
        raise ValueError(f"{name!r} is not a solver; the solvers are {sorted(SOLVERS)}.")
    return SOLVERS[name]


AUTO_OBLIQUE_MAX_MILP_SIZE = 120
"""With ``split_type="oblique"`` (which the exact search does not take),
``method="auto"`` runs the MILP when ``n_samples * 2**max_depth`` is at most
this, the greedy fit otherwise: the oblique MILP's relaxation is weak, and
this is depth 1 on 60 samples (docs/oblique.md, docs/solver_plan.md)."""


def load_kernels():
    """Load the compiled kernels the solvers will use in this process, if not loaded.

    The leaf LP's (:func:`sktree_symbolic._leaf.load_compiled_kernel`) and the
    exact search's (:func:`sktree_symbolic.solvers._search.load_kernels`): about half a
    second from numba's cache, several seconds the first time after an install.
    ``SymbolicTreeRegressor.fit`` calls this before its time limit starts, so
    that the load never counts against a limit.
    """
    from .._leaf import load_compiled_kernel
    from ._search import load_kernels as load_search_kernels

    load_compiled_kernel()
    if _simplex_in_use():
        load_search_kernels()


def _simplex_in_use():
    from .._leaf import leaf_lp_engine

    return leaf_lp_engine(1) == "compiled"


def choose_method(problem):
    """The method ``method="auto"`` runs on ``problem``: the one size rule.

    With axis-aligned splits ``"exact"`` when
    :func:`~sktree_symbolic.solvers._size.exact_search_fits` (its worst-case
    number of leaf LPs, each priced by its size, is at most
    :data:`AUTO_EXACT_MAX_LEAF_LPS`), else ``"greedy"`` (whose cost is bounded
    by its thinned candidates: at most ``(2^D - 1) 2 p max_thresholds`` leaf
    LPs). With oblique splits ``"milp"`` up to
    :data:`AUTO_OBLIQUE_MAX_MILP_SIZE`, else ``"greedy"``. The MILP is never
    chosen for axis-aligned splits: where the exact search is too large, the
    MILP did not close its gap within minutes either (docs/scaling.md). The
    rule reads the data's size only, never the clock, so it is deterministic.
    Every other decision of the plan that asks "would the exact search
    finish?" asks this function.
    """
    if problem.settings.split_type == "oblique":
        small = problem.n_samples * 2**problem.max_depth <= AUTO_OBLIQUE_MAX_MILP_SIZE
        return "milp" if small else "greedy"
    # the limit is read here, at call time: this module's constant is the one to change
    fits = exact_search_fits(problem.X, problem.max_depth, problem.n_basis, problem.n_outputs,
                             max_leaf_lps=AUTO_EXACT_MAX_LEAF_LPS)
    return "exact" if fits else "greedy"


def exact_completion(problem):
    """Whether ``refine="exact"`` ends with the exact completion
    (:mod:`~sktree_symbolic.solvers.greedy`): always under a time limit (for
    the rest of it), without one only where :func:`choose_method` would run
    the exact search, where it is expected to finish."""
    return problem.deadline.end is not None or choose_method(problem) == "exact"


MILP_SEED_SHARE = 0.2
"""Share of the time left that ``method="milp"`` under a ``time_limit`` gives
the exact search to find the MILP's start: HiGHS then returns at least that
tree, where unseeded it stopped with far worse trees (docs/exact_vs_milp.md).
Without a time limit the start did not shorten the solve, so it is not used."""

OBLIQUE_SEED_SHARE = 0.2
"""Share of the time left that the oblique greedy fit gets to find the start of
an oblique MILP (no exact search takes oblique splits)."""

FALLBACK_SHARE = 0.2
"""Share of the time left that ``method="exact"`` under a ``time_limit`` first
gives the plain greedy fit (``max_thresholds`` per feature and node,
``screen_splits``): its tree is returned if the search stops with nothing
better (its own incumbent at a time-out is often only a shallow tree)."""

LARGE_FALLBACK_SHARE = 0.5
"""The share instead when the exact search is not expected to finish
(:func:`choose_method` would not run it): then the fallback is the likely
result (docs/scaling.md, time-limit check)."""

TIE_TOLERANCE = 1e-9
"""Two stages' objectives tie when they differ by at most this times
``max(|objective|, 1)``; a tie goes to the later stage."""

_HIGHS_NAMES = ("highs", "appsi_highs")


@dataclass(frozen=True)
class Stage:
    """One step of a :class:`Plan`.

    Attributes
    ----------
    name : str
        Unique within the plan; what ``report.stage`` and
        :class:`StageRecord` call it.
    solver : str
        Key of :data:`SOLVERS`.
    role : {"solve", "fallback", "seed", "refine", "tie-break"}
        ``"solve"`` always runs; ``"fallback"`` and ``"seed"`` run first for
        their ``share`` of the time, the one's tree kept if the next stage
        finds nothing better, the other's starting it; ``"refine"`` runs
        unless the tree so far is proven optimal; ``"tie-break"`` runs when
        the stage before it ran and time is left, and its tree replaces a tie.
    share : float or None
        Share of the time left when the stage starts; ``None``: all of it.
    start : str or None
        Name of the stage whose tree is the ``start=`` of this one.
    options : dict
        Keyword arguments of the solver's ``solve``.
    settings : dict
        :class:`~sktree_symbolic._problem.SolverSettings` fields replaced for
        this stage.
    """

    name: str
    solver: str
    role: str = "solve"
    share: float | None = None
    start: str | None = None
    options: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)

    def problem_for(self, problem):
        """``problem`` as this stage solves it (its settings; its deadline is set by :func:`run`)."""
        if not self.settings:
            return problem
        return replace(problem, settings=replace(problem.settings, **self.settings))


class StageRecord(NamedTuple):
    """What one stage of :func:`run` did (an entry of ``report.stats["stages"]``)."""

    solver: str
    """``report.solver`` of the stage (the MILP's is its backend, e.g. ``"highs"``)."""
    status: Status
    seconds: float
    stage: str
    """The stage's name in the plan."""
    objective: float | None


@dataclass(frozen=True)
class Plan:
    """The stages a method runs on a problem (:func:`plan`).

    Attributes
    ----------
    method : str
        The method, ``"auto"`` resolved (``"exact"``, ``"greedy"`` or ``"milp"``).
    stages : tuple of Stage
    """

    method: str
    stages: tuple

    @property
    def solvers(self):
        """The registry names of the stages' solvers, in order."""
        return tuple(stage.solver for stage in self.stages)

    def uses(self, solver):
        """Whether a stage may run ``solver``."""
        return solver in self.solvers

    def check(self, problem):
        """Raise ``ValueError`` if the plan cannot run on ``problem``, before anything is built.

        The reasons are the solvers' own (:meth:`Solver.supports`), the
        conditions of the composite methods, and the MILP solver's name and
        options, which are checked whatever the method (a wrong name is
        wrong even when this fit runs no MILP).
        """
        settings = problem.settings
        if settings.refine == "milp" and self.method == "greedy" and (
                problem.deadline.end is None or settings.solver != "highs"):
            limit = problem.deadline.time_limit
            got = "no time_limit" if limit is None else f"time_limit={limit:.4g}"
            raise ValueError(
                "method=Greedy(refine='milp') needs a time_limit (the MILP of a problem "
                "large enough for the greedy fit rarely closes its gap) and the MILP solver "
                "'highs' (the only one started from the greedy tree); got "
                f"{got}, solver={settings.solver!r}."
            )
        if settings.solver not in _HIGHS_NAMES or settings.solver_options:
            get_solver("milp").check_settings(settings)
        for stage in self.stages:
            solver = get_solver(stage.solver)
            if not solver.available():  # pragma: no cover - dependencies of the package
                raise ValueError(f"method={self.method!r} needs the {stage.solver!r} solver, "
                                 "which is not available on this machine.")
            reason = solver.supports(stage.problem_for(problem))
            if reason is not None:
                raise ValueError(reason)


def _milp_is_oblique(problem):
    # with one splittable feature an oblique split is an axis split (the MILP's own rule)
    return problem.settings.split_type == "oblique" and len(problem.splittable) >= 2


def plan(problem, method="auto"):
    """The stages ``method`` runs on ``problem``; see the module docstring.

    ``method="auto"`` is :func:`choose_method`'s pick. Then, with ``greedy``
    the registered greedy solver of the problem's split type (``"greedy"``
    or ``"oblique_greedy"``) and "timed" meaning a ``time_limit``:

    * ``"exact"``: timed and ``max_depth > 0``, first ``fallback`` (the plain
      greedy fit for :data:`FALLBACK_SHARE` of the time,
      :data:`LARGE_FALLBACK_SHARE` where the search is not expected to
      finish); then ``exact`` for the rest, unstarted (so that a search that
      finishes returns the same tree with or without a time limit).
    * ``"greedy"``: ``greedy`` (with ``refine="exact"``, the completion as
      :func:`exact_completion` says); with ``refine="milp"``, then ``milp``
      started from its tree (role ``"refine"``: skipped when the greedy tree
      is proven optimal).
    * ``"milp"``: an oblique model first has ``seed``, the oblique greedy fit
      for :data:`OBLIQUE_SEED_SHARE` of the time; an axis-aligned one,
      timed, with ``max_depth > 0`` and ``solver="highs"``, the exact search
      for :data:`MILP_SEED_SHARE`; then ``milp`` started from the seed.
    * After a last MILP stage on axis-aligned splits, where
      :func:`choose_method` would run the exact search: ``canonical``, the
      exact search for the time left (role ``"tie-break"``). Equal-cost
      optima are common (mirror-image subtrees, thresholds between the same
      samples on two features) and which one a MILP solver returns depends on
      its path (threads, the start, the machine's speed under a time limit);
      the exact search returns the first optimum in its order (a leaf before
      a split, shallower trees first, features increasing, thresholds in its
      bisection order), so the tree is a function of the data alone. Its
      tree is returned when it finishes or ties the MILP's; then
      ``report.stage`` is ``"canonical"`` and ``report.solver`` is
      ``"exact"``, while the MILP's bound and model size stay in the report.
      A user who wants the MILP's own tree calls ``get_solver("milp")``.

    Returns
    -------
    Plan
        Not yet checked: :meth:`Plan.check` raises on what cannot run.
    """
    if method not in METHODS:
        raise ValueError(f"method={method!r} is not a method; choose one of {list(METHODS)}.")
    if method == "auto":
        method = choose_method(problem)
    settings = problem.settings
    axis = settings.split_type != "oblique"
    greedy = "greedy" if axis else "oblique_greedy"
    timed = problem.deadline.end is not None
    stages = []
    if method == "exact":
        if timed and problem.max_depth > 0:
            share = FALLBACK_SHARE if choose_method(problem) == "exact" else LARGE_FALLBACK_SHARE
            stages.append(Stage("fallback", greedy, role="fallback", share=share,
                                settings={"refine": None}))
        stages.append(Stage("exact", "exact"))
    elif method == "greedy":
        options = {"complete": exact_completion(problem)} if axis and settings.refine == "exact" else {}
        stages.append(Stage("greedy", greedy, options=options))
        if settings.refine == "milp" and problem.max_depth > 0:
            stages.append(Stage("milp", "milp", role="refine", start="greedy"))
    else:
        seed = None
        if _milp_is_oblique(problem):
            seed = Stage("seed", "oblique_greedy", role="seed", share=OBLIQUE_SEED_SHARE,
                         settings={"refine": None})
        elif timed and problem.max_depth > 0 and settings.solver == "highs" and axis:
            seed = Stage("seed", "exact", role="seed", share=MILP_SEED_SHARE)
        if seed is not None:
            stages.append(seed)
        stages.append(Stage("milp", "milp", start=None if seed is None else "seed"))
    if stages[-1].solver == "milp" and axis and choose_method(problem) == "exact":
        stages.append(Stage("canonical", "exact", role="tie-break"))
    return Plan(method, tuple(stages))


def _cheaper(a, b):
    """Whether objective ``a`` beats ``b`` by more than :data:`TIE_TOLERANCE`."""
    if a is None:
        return False
    if b is None:
        return True
    return a < b - TIE_TOLERANCE * max(abs(b), 1.0)


def run(problem, method="auto"):
    """Solve ``problem`` by the plan of ``method`` (a name of :data:`METHODS` or a :class:`Plan`).

    The plan of a method name is checked first (:meth:`Plan.check`); a
    :class:`Plan` given is run as it is (its maker checks it). Each stage gets its
    share of the time left when it starts, its settings and its start tree;
    the tree returned is the best of the stages' (module docstring).

    Returns
    -------
    root : Split or Leaf or None
    report : SolveReport
        The stages' reports combined: the producing stage's solver, stage,
        objective and counters (``stats``, with ``"stages"``, a
        :class:`StageRecord` per stage that ran, ``"tree_stage"`` and
        ``"message"``, the solver's own words for how it ended), the
        best bound of any stage, the MILP's model size if a MILP ran. With
        one stage, that stage's report.
    """
    if isinstance(method, Plan):
        the_plan = method  # checked by its maker, as the estimator does
    else:
        the_plan = plan(problem, method)
        the_plan.check(problem)
    records, trees, reports, origin = [], {}, {}, {}
    best = None  # the name of the stage whose tree is the best so far
    last = previous = None  # the last stage that ran; the plan's stage before this one
    for stage in the_plan.stages:
        before, previous = previous, stage
        if stage.role == "refine" and best is not None and reports[best].is_optimal:
            continue
        if stage.role == "tie-break" and (last is None or last is not before
                                          or problem.deadline.expired()):
            continue
        stage_problem = stage.problem_for(problem)
        if stage.share is not None:
            stage_problem = replace(stage_problem, deadline=problem.deadline.fraction(stage.share))
        start = trees.get(stage.start) if stage.start is not None else None
        if problem.settings.verbose and len(the_plan.stages) > 1:
            from ._progress import announce

            announce(stage)
        root, report = get_solver(stage.solver).solve(stage_problem, start=start, **stage.options)
        records.append(StageRecord(report.solver, report.status, report.solve_time, stage.name,
                                   report.objective))
        last = stage
        reports[stage.name] = report
        if root is None:
            continue
        trees[stage.name] = root
        # a solver that found nothing better returns its start: the tree is the start's stage's
        origin[stage.name] = origin[stage.start] if start is not None and root is start else stage.name
        if best is None or not _cheaper(reports[best].objective, report.objective):
            best = stage.name
    if best is None:
        report = reports[last.name]
        report.stats["stages"] = records
        return None, report
    report = _combine(the_plan, problem, [s for s in the_plan.stages if s.name in reports], reports,
                      origin[best], best)
    report.stats["stages"] = records
    report.stats["tree_stage"] = report.stage
    report.stats["message"] = report.message
    return trees[best], report


def _combine(the_plan, problem, ran, reports, producer, best):
    """The report of the plan's result: the tree of stage ``best``, produced by ``producer``.

    Its ``solver`` and ``objective`` are those of ``best``, the stage that
    returned the tree (the numbers the estimator checks are that solver's);
    its ``stage`` is ``producer``, the stage that found it.
    """
    chosen = reports[best]
    if len(ran) == 1:
        chosen.stage = producer
        return chosen
    every = [reports[s.name] for s in ran]
    bounds = [r for r in every if r.bound is not None]
    top = max(bounds, key=lambda r: r.bound) if bounds else None
    is_optimal = any(r.is_optimal for r in every)
    full = [reports[s.name] for s in ran if s.share is None]
    time_limit = not is_optimal and any(r.time_limit_reached for r in full)
    if is_optimal:
        said = next(r for r in reversed(every) if r.is_optimal)
        status = Status.OPTIMAL
    else:
        said = next((r for r in reversed(full) if r.time_limit_reached), full[-1] if full else chosen)
        status = Status.TIME_LIMIT if time_limit else said.status
    objective = chosen.objective
    bound = None if top is None else min(top.bound, objective) if objective is not None else top.bound
    sizes = [r.model_size for r in every if r.model_size is not None]
    return SolveReport(
        solver=chosen.solver,
        status=status,
        is_optimal=is_optimal,
        has_solution=True,
        objective=objective,
        bound=bound,
        solve_time=sum(r.solve_time for r in every),
        time_limit_reached=time_limit,
        model_size=sizes[-1] if sizes else None,
        proven_over=top.proven_over if top is not None else chosen.proven_over,
        stats=dict(chosen.stats),
        message=said.message,
        stage=producer,
    )
