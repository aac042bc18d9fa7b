"""The model as a Pyomo model, for MILP solvers other than HiGHS (gurobi, cplex, scip, cbc, ...).

The :class:`~.formulation.MilpModel` is written row by row as a Pyomo
``ConcreteModel`` over one indexed variable ``x`` (its columns), solved with
``pyomo.environ.SolverFactory(name)``; the MIP start is not passed (the
solvers' warm-start interfaces differ), so a start only tightens the bounds
and is returned if the solver finds nothing better.
"""

from __future__ import annotations

import math
import time

import numpy as np

from .._report import Status
from .highs import HighsRun

__all__ = ["PyomoSession", "available_solvers", "available_pyomo_solvers", "check_pyomo_solver",
           "termination", "to_pyomo"]

# Option names of the parameters every solver shares.
_OPTION_NAMES = {
    "gurobi": {"time_limit": "TimeLimit", "mip_gap": "MIPGap", "threads": "Threads"},
    "gurobi_direct": {"time_limit": "TimeLimit", "mip_gap": "MIPGap", "threads": "Threads"},
    "gurobi_persistent": {"time_limit": "TimeLimit", "mip_gap": "MIPGap", "threads": "Threads"},
    "cplex": {"time_limit": "timelimit", "mip_gap": "mipgap", "threads": "threads"},
    "cplex_direct": {"time_limit": "timelimit", "mip_gap": "mip_tolerances_mipgap",
                     "threads": "threads"},
    "cbc": {"time_limit": "sec", "mip_gap": "ratio", "threads": "threads"},
    "scip": {"time_limit": "limits/time", "mip_gap": "limits/gap",
             "threads": "parallel/maxnthreads"},
    "glpk": {"time_limit": "tmlim", "mip_gap": "mipgap"},
}

KNOWN_SOLVERS = ("gurobi", "gurobi_direct", "gurobi_persistent", "cplex", "cplex_direct",
                 "scip", "cbc", "glpk", "xpress")


def _available(name):
    import pyomo.environ as pyo

    try:
        opt = pyo.SolverFactory(name)
        return opt is not None and bool(opt.available(exception_flag=False))
    except Exception:  # noqa: BLE001 - probing foreign plugins must not fail
        return False


def available_pyomo_solvers():
    """The solvers of :data:`KNOWN_SOLVERS` that Pyomo reaches on this machine."""
    return [name for name in KNOWN_SOLVERS if _available(name)]


def available_solvers():
    """Names of the MILP solvers reachable on this machine (``"highs"`` first)."""
    return ["highs", "appsi_highs", *available_pyomo_solvers()]


def check_pyomo_solver(name):
    """Raise ``ValueError`` if Pyomo cannot reach ``name``."""
    if not _available(name):
        raise ValueError(
            f"method=MILP(solver={name!r}): not available through Pyomo on this machine. Available: "
            f"{available_solvers()}. Install the solver (and its Pyomo interface) or pick one "
            "of those."
        )


_TERMINATION = {
    "optimal": Status.OPTIMAL, "globallyOptimal": Status.OPTIMAL,
    "maxTimeLimit": Status.TIME_LIMIT,
    "maxIterations": Status.WORK_LIMIT, "maxEvaluations": Status.WORK_LIMIT,
    "minFunctionValue": Status.WORK_LIMIT, "minStepLength": Status.WORK_LIMIT,
    "resourceInterrupt": Status.WORK_LIMIT,
    "feasible": Status.HEURISTIC, "locallyOptimal": Status.HEURISTIC,
    "intermediateNonInteger": Status.HEURISTIC, "other": Status.HEURISTIC,
    "unknown": Status.HEURISTIC, "userInterrupt": Status.HEURISTIC,
    "infeasible": Status.INFEASIBLE, "unbounded": Status.INFEASIBLE,
    "infeasibleOrUnbounded": Status.INFEASIBLE, "noSolution": Status.INFEASIBLE,
}


def termination(condition):
    """The :class:`~sktree_symbolic.solvers.Status` of a Pyomo ``TerminationCondition``
    (errors, licensing problems and unknown names: :attr:`~Status.ERROR`)."""
    name = getattr(condition, "name", str(condition))
    return _TERMINATION.get(name, Status.ERROR)


def to_pyomo(model):
    """The :class:`~.formulation.MilpModel` as a Pyomo ``ConcreteModel`` (``m.x``, ``m.rows``)."""
    import pyomo.environ as pyo

    A, lo, hi = model.matrix()
    A = A.tocsr()
    m = pyo.ConcreteModel(name="symbolic_decision_tree")
    cols = range(model.n_col)

    def domain(_m, j):
        return pyo.Binary if model.integrality[j] else pyo.Reals

    def bounds(_m, j):
        up = model.upper[j]
        return float(model.lower[j]), (None if not np.isfinite(up) else float(up))

    m.x = pyo.Var(cols, domain=domain, bounds=bounds)
    m.rows = pyo.ConstraintList()
    _add_rows(m, A, lo, hi)
    m.objective = pyo.Objective(
        expr=sum(float(c) * m.x[j] for j, c in enumerate(model.cost) if c != 0.0),
        sense=pyo.minimize)
    return m


def _add_rows(m, A, lo, hi):
    for r in range(A.shape[0]):
        sl = slice(A.indptr[r], A.indptr[r + 1])
        expr = sum(float(v) * m.x[int(j)] for j, v in zip(A.indices[sl], A.data[sl], strict=True))
        low = None if not np.isfinite(lo[r]) else float(lo[r])
        up = None if not np.isfinite(hi[r]) else float(hi[r])
        m.rows.add((low, expr, up))


class PyomoSession:
    """The :class:`~.highs.HighsSession` interface on a Pyomo solver."""

    def __init__(self, model, solver, mip_gap, threads, options, verbose):
        import pyomo.environ as pyo

        check_pyomo_solver(solver)
        self.model, self.solver, self.verbose = model, solver, verbose
        self.opt = pyo.SolverFactory(solver)
        names = _OPTION_NAMES.get(solver, {})
        self.options = dict(options)
        for key, value in (("mip_gap", mip_gap), ("threads", threads)):
            if value is not None and key in names:
                self.options.setdefault(names[key], value)
        self.time_limit_name = names.get("time_limit")
        self.pyomo_model = to_pyomo(model)

    def add_rows(self, rows):
        import scipy.sparse as sp

        A = sp.csr_matrix((rows.val, (rows.row, rows.col)), shape=(rows.n_rows, self.model.n_col))
        _add_rows(self.pyomo_model, A, rows.lower, rows.upper)

    def solve(self, time_limit, start=None):
        from pyomo.opt import SolutionStatus, TerminationCondition

        for key, value in self.options.items():
            self.opt.options[key] = value
        if time_limit is not None and self.time_limit_name:
            self.opt.options[self.time_limit_name] = max(float(time_limit), 1e-3)
        t0 = time.perf_counter()
        results = self.opt.solve(self.pyomo_model, tee=self.verbose, load_solutions=False)
        seconds = time.perf_counter() - t0
        term = results.solver.termination_condition
        has = len(results.solution) > 0 and results.solution(0).status in (
            SolutionStatus.optimal, SolutionStatus.feasible, SolutionStatus.bestSoFar,
            SolutionStatus.globallyOptimal, SolutionStatus.locallyOptimal)
        x = None
        if has:
            self.pyomo_model.solutions.load_from(results)
            x = np.array([self.pyomo_model.x[j].value or 0.0 for j in range(self.model.n_col)])
        try:  # some interfaces leave it undefined (pyomo's UndefinedData)
            bound = float(results.problem.lower_bound)
        except (TypeError, ValueError):
            bound = None
        bound = bound if bound is not None and math.isfinite(bound) else None
        return HighsRun(status=termination(term), message=str(term),
                        optimal=term == TerminationCondition.optimal,
                        time_limit_reached=term == TerminationCondition.maxTimeLimit, x=x,
                        objective=float(self.model.cost @ x) if has else None, bound=bound,
                        start_accepted=None, seconds=seconds)
