"""The direct HiGHS path: the model passed to ``highspy.Highs`` as arrays.

No Pyomo here: the model is a :class:`~.formulation.MilpModel`, the MIP start
goes in through ``Highs.setSolution``, and whether HiGHS took it is read from
its improving-solution callback. Output is HiGHS's own log (``verbose``) or
nothing: no output capture, so fits can run in threads.
"""

from __future__ import annotations

import difflib
import threading
import time
from dataclasses import dataclass

import highspy
import numpy as np

from ..._leaf import new_highs
from .._report import Status

__all__ = ["HIGHS_DEFAULTS", "OWN_PARAMETERS", "HighsRun", "HighsSession", "check_options", "termination"]

# HiGHS defaults of the package. The integrality tolerance keeps the big-M
# rows honest (a binary at 1e-6 times a big-M of 10 already moves a
# prediction by 1e-5); the absolute gap is in the scaled units of the
# problem, whose objective is about 1 or less, so HiGHS's 1e-6 could end a
# solve early on a small objective (only the relative ``mip_rel_gap`` set
# from ``mip_gap`` ends it). The other three make the branch and bound
# cheaper on this model, whose LP bound is weak until most ``z`` are fixed:
# cuts separated at every node, strong branching to build reliable
# pseudo-costs and the RINS sub-MIPs cost more LP iterations than they save
# there (measured in docs/milp_fit.md); ``solver_options`` overrides any of
# them.
HIGHS_DEFAULTS = {"mip_feasibility_tolerance": 1e-9, "mip_abs_gap": 1e-12, "random_seed": 0,
                  "mip_allow_cut_separation_at_nodes": False, "mip_pscost_minreliable": 0,
                  "mip_heuristic_run_rins": False}

def _option_names(h):
    options = h.getOptions()
    return sorted(name for name in dir(options) if not name.startswith("_"))


# HiGHS options the estimator sets from its own parameters: in solver_options
# they would be overwritten in silence, so they are refused.
OWN_PARAMETERS = {"time_limit": "time_limit", "mip_rel_gap": "mip_gap", "threads": "threads",
                  "output_flag": "verbose", "log_to_console": "verbose"}


def _type_fits(value, kind):
    if kind == highspy.HighsOptionType.kBool:
        return isinstance(value, (bool, np.bool_))
    if isinstance(value, (bool, np.bool_)):
        return False
    if kind == highspy.HighsOptionType.kInt:
        return isinstance(value, (int, np.integer))
    if kind == highspy.HighsOptionType.kDouble:
        return isinstance(value, (int, float, np.integer, np.floating))
    return isinstance(value, str)


def check_options(options, h=None, own=()):
    """Set ``options`` on a ``Highs`` (a fresh one if ``h`` is None); raise on a bad one.

    ``own`` names the options the caller sets itself (allowed in ``options``).

    Raises
    ------
    ValueError
        Naming the option: unknown (with the closest valid names), set by an
        estimator parameter (:data:`OWN_PARAMETERS`), of the wrong type (with
        the type HiGHS expects), or out of HiGHS's range.
    """
    h = new_highs() if h is None else h
    for name, value in options.items():
        name = str(name)
        status, kind = h.getOptionType(name)
        if status != highspy.HighsStatus.kOk:
            close = difflib.get_close_matches(name, _option_names(h), n=3, cutoff=0.5)
            hint = f" Did you mean {', '.join(map(repr, close))}?" if close else ""
            raise ValueError(
                f"MILP(options=...): {name!r} is not a HiGHS option.{hint} The options are "
                "listed at https://ergo-code.github.io/HiGHS/stable/options/definitions/."
            )
        if name in OWN_PARAMETERS and name not in own:
            raise ValueError(
                f"MILP(options=...): {name!r} is set from the estimator's parameter "
                f"{OWN_PARAMETERS[name]!r}; set that instead."
            )
        expected = str(kind).rsplit(".", 1)[-1][1:].lower()
        if not _type_fits(value, kind):
            raise ValueError(
                f"MILP(options=...): HiGHS option {name!r} takes a value of type {expected}; got "
                f"{value!r} ({type(value).__name__})."
            )
        if h.setOptionValue(name, value) != highspy.HighsStatus.kOk:
            raise ValueError(
                f"MILP(options=...): HiGHS refuses {name}={value!r}: out of the option's range "
                "(see https://ergo-code.github.io/HiGHS/stable/options/definitions/)."
            )
    return h


_SCHEDULER_LOCK = threading.Lock()
_SCHEDULER = {"threads": None, "running": 0}


def _enter_scheduler(threads):
    """HiGHS keeps one thread pool per process, sized by the first solve; a later
    different ``threads`` is refused and the solve returns nothing. Resize it when
    the requested size changes and no other solve is running (else keep the size
    it has: resizing under a running solve would break it)."""
    wanted = 0 if threads is None else int(threads)
    with _SCHEDULER_LOCK:
        if _SCHEDULER["threads"] != wanted and _SCHEDULER["running"] == 0:
            highspy.Highs.resetGlobalScheduler(True)
            _SCHEDULER["threads"] = wanted
        _SCHEDULER["running"] += 1
        return _SCHEDULER["threads"]


def _leave_scheduler():
    with _SCHEDULER_LOCK:
        _SCHEDULER["running"] -= 1


_MODEL_STATUS = {
    "kOptimal": Status.OPTIMAL,
    "kTimeLimit": Status.TIME_LIMIT,
    "kIterationLimit": Status.WORK_LIMIT,
    "kSolutionLimit": Status.WORK_LIMIT,  # also HiGHS's verdict at its node limit
    "kObjectiveBound": Status.WORK_LIMIT,
    "kObjectiveTarget": Status.WORK_LIMIT,
    "kMemoryLimit": Status.WORK_LIMIT,
    "kInfeasible": Status.INFEASIBLE,
    "kUnboundedOrInfeasible": Status.INFEASIBLE,
    "kUnbounded": Status.INFEASIBLE,  # the objective is a sum of non-negative terms
    "kUnknown": Status.HEURISTIC,
}


def termination(model_status):
    """The :class:`~sktree_symbolic.solvers.Status` of a ``highspy.HighsModelStatus``.

    Limits other than time (nodes, iterations, solutions, an objective
    bound or target, memory) are :attr:`~Status.WORK_LIMIT`; load, model,
    presolve, solve and postsolve errors (and anything unknown to this
    table) are :attr:`~Status.ERROR`.
    """
    return _MODEL_STATUS.get(str(model_status).rsplit(".", 1)[-1], Status.ERROR)


@dataclass
class HighsRun:
    """What one HiGHS solve returned (objective and bound in the model's units).

    ``status`` is the :class:`~sktree_symbolic.solvers.Status`, ``message``
    the solver's own words for it.
    """

    status: Status
    message: str
    optimal: bool
    time_limit_reached: bool
    x: np.ndarray | None
    objective: float | None
    bound: float | None
    start_accepted: bool | None
    seconds: float


TIMED_PRESOLVE_MAX_NONZEROS = 100_000
"""Under a time limit, models with more nonzeros than this are solved without
HiGHS's presolve, which cannot be interrupted (see :meth:`HighsSession.solve`)."""


UNINTERRUPTIBLE_HEURISTICS = ("mip_heuristic_run_feasibility_jump",)
"""HiGHS heuristics that run before the root LP without polling the interrupt
callbacks: under a time limit they are switched off (unless ``solver_options``
names them), since every solve here already starts from a feasible tree, and
the feasibility jump ran past the deadline by as much as the whole limit
(docs/milp_fit.md, "Time limits")."""


class HighsSession:
    """One model in one ``highspy.Highs``; rows can be added between solves.

    Parameters
    ----------
    model : MilpModel
    mip_gap : float
        HiGHS's ``mip_rel_gap``.
    threads : int or None
    options : dict
        Checked by :func:`check_options` (after :data:`HIGHS_DEFAULTS`).
    verbose : bool
        Show HiGHS's log.
    """

    def __init__(self, model, mip_gap, threads, options, verbose):
        self.model = model
        self.threads = threads
        self.options = dict(options)
        h = new_highs()
        check_options({**HIGHS_DEFAULTS, "mip_rel_gap": float(mip_gap), **options}, h,
                      own=("mip_rel_gap",))
        if verbose:
            h.setOptionValue("output_flag", True)
            h.setOptionValue("log_to_console", True)
        self.highs = h
        A, lo, hi = model.matrix()
        A = A.tocsr()
        lp = highspy.HighsLp()
        lp.num_col_ = model.n_col
        lp.num_row_ = A.shape[0]
        lp.col_cost_ = model.cost
        lp.col_lower_ = model.lower
        lp.col_upper_ = _finite(model.upper)
        lp.row_lower_ = _finite(lo)
        lp.row_upper_ = _finite(hi)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
        lp.a_matrix_.start_ = A.indptr.astype(np.int32)
        lp.a_matrix_.index_ = A.indices.astype(np.int32)
        lp.a_matrix_.value_ = A.data
        lp.integrality_ = [highspy.HighsVarType.kInteger if v else highspy.HighsVarType.kContinuous
                           for v in model.integrality]
        h.passModel(lp)
        self.n_nonzeros = int(A.nnz)

    def add_rows(self, rows):
        """Add a :class:`~.formulation.Rows` block to the HiGHS model."""
        if not rows.n_rows:
            return
        import scipy.sparse as sp

        A = sp.csr_matrix((rows.val, (rows.row, rows.col)),
                          shape=(rows.n_rows, self.model.n_col))
        self.highs.addRows(rows.n_rows, _finite(rows.lower), _finite(rows.upper), A.nnz,
                           A.indptr.astype(np.int32), A.indices.astype(np.int32), A.data)

    def solve(self, time_limit, start=None):
        """Run HiGHS for at most ``time_limit`` seconds (None: no limit) from ``start``."""
        h = self.highs
        h.setOptionValue("time_limit", float("inf") if time_limit is None
                         else max(float(time_limit), 1e-3))
        if (time_limit is not None and self.n_nonzeros > TIMED_PRESOLVE_MAX_NONZEROS
                and "presolve" not in self.options):
            # HiGHS's presolve cannot be interrupted and ignores time_limit: on a
            # model of 10^4 samples it ran 7 s past a 10 s limit. Under a time
            # limit a large model is solved without it (the rule reads the
            # model's size only); solver_options={"presolve": "on"} overrides.
            h.setOptionValue("presolve", "off")
        if time_limit is not None:
            for name in UNINTERRUPTIBLE_HEURISTICS:
                if name not in self.options and h.getOptionType(name)[0] == highspy.HighsStatus.kOk:
                    h.setOptionValue(name, False)
        first = []
        if start is not None:
            sol = highspy.HighsSolution()
            sol.col_value = np.asarray(start, dtype=np.float64)
            sol.value_valid = True
            h.setSolution(sol)

            def on_improving(event):
                if not first:
                    first.append(np.array(event.data_out.mip_solution))

            h.cbMipImprovingSolution.subscribe(on_improving)
        h.setOptionValue("threads", int(_enter_scheduler(self.threads)))
        t0 = time.perf_counter()
        # HiGHS checks its time_limit between phases only: on large models its
        # root LP and heuristics ran 7 s past it. The interrupt callbacks are
        # polled inside the simplex, the IPM and the MIP search, so a wall-clock
        # test there stops it at the deadline.
        end = None if time_limit is None else t0 + max(float(time_limit), 1e-3)
        interrupted = []

        def on_interrupt(event):
            if end is not None and time.perf_counter() > end:
                event.data_in.user_interrupt = True
                interrupted.append(True)

        interrupts = (h.cbSimplexInterrupt, h.cbIpmInterrupt, h.cbMipInterrupt)
        for cb in interrupts:
            cb.subscribe(on_interrupt)
        try:
            h.run()
        finally:
            _leave_scheduler()
            for cb in interrupts:
                cb.unsubscribe(on_interrupt)
            if start is not None:
                h.cbMipImprovingSolution.unsubscribe(on_improving)
        seconds = time.perf_counter() - t0
        status = h.getModelStatus()
        info = h.getInfo()
        has = info.primal_solution_status == highspy.SolutionStatus.kSolutionStatusFeasible
        x = np.asarray(h.getSolution().col_value) if has else None
        accepted = None
        if start is not None:
            # HiGHS reports a start it takes as its first improving solution.
            accepted = bool(first) and np.allclose(first[0], start, atol=1e-6)
        bound = float(info.mip_dual_bound)
        stopped = bool(interrupted) and status != highspy.HighsModelStatus.kOptimal
        return HighsRun(
            status=Status.TIME_LIMIT if stopped else termination(status),
            message="Time limit reached" if stopped else h.modelStatusToString(status),
            optimal=status == highspy.HighsModelStatus.kOptimal,
            time_limit_reached=stopped or status == highspy.HighsModelStatus.kTimeLimit,
            x=x,
            objective=float(info.objective_function_value) if has else None,
            bound=bound if np.isfinite(bound) else None,
            start_accepted=accepted,
            seconds=seconds,
        )


def _finite(a):
    """HiGHS's infinity for numpy's."""
    a = np.asarray(a, dtype=np.float64)
    return np.where(np.isposinf(a), highspy.kHighsInf, np.where(np.isneginf(a), -highspy.kHighsInf, a))
