"""Small dense LPs, QPs and MILPs on ``highspy.Highs``, for the certificates.

The certificates solve many small programs (a few dozen variables); each is
passed to a fresh, silent ``Highs`` as arrays. Every solve is deterministic
(``random_seed`` 0, one thread) so a certificate does not depend on the
machine's load.
"""

from __future__ import annotations

from dataclasses import dataclass

import highspy
import numpy as np

from .._leaf import new_highs
from .._problem import Deadline
from ..solvers.milp.highs import _enter_scheduler, _finite, _leave_scheduler

__all__ = ["Program", "Solution", "solve_program", "Deadline"]


# A feasibility tolerance well under the certificates' 1e-6 replay tolerance. (Threads:
# one, as far as HiGHS's one pool per process allows; see the run below.)
_OPTIONS = {"random_seed": 0, "primal_feasibility_tolerance": 1e-9,
            "dual_feasibility_tolerance": 1e-9, "mip_feasibility_tolerance": 1e-9,
            "mip_rel_gap": 0.0, "mip_abs_gap": 1e-9}


@dataclass
class Solution:
    """What one solve returned.

    ``status`` is ``"optimal"``, ``"infeasible"``, ``"unbounded"``,
    ``"time_limit"`` or HiGHS's own status text; ``value`` and ``x`` are the
    best point found (``None`` without one); ``bound`` is the proven bound on
    the optimum (the MILP's dual bound, the LP optimum itself).
    """

    status: str
    x: np.ndarray | None
    value: float | None
    bound: float | None
    row_dual: np.ndarray | None = None

    @property
    def optimal(self):
        return self.status == "optimal"


@dataclass
class Program:
    """``min/max c'x + 0.5 x'Hx  s.t.  A_ub x <= b_ub, A_eq x = b_eq, lb <= x <= ub``.

    ``integer`` marks integer columns (binaries when their bounds are 0 and 1).
    ``H`` (positive semidefinite, minimisation only) makes it a QP.
    """

    c: np.ndarray
    A_ub: np.ndarray | None = None
    b_ub: np.ndarray | None = None
    A_eq: np.ndarray | None = None
    b_eq: np.ndarray | None = None
    lb: np.ndarray | None = None
    ub: np.ndarray | None = None
    integer: np.ndarray | None = None
    H: np.ndarray | None = None
    maximize: bool = False




def solve_program(p, *, time_limit=None):
    """Solve a :class:`Program` with HiGHS; ``time_limit`` in seconds (wall clock) or None."""
    c = np.asarray(p.c, dtype=np.float64)
    n = c.size
    blocks, lo, hi = [], [], []
    if p.A_ub is not None and len(p.b_ub):
        blocks.append(np.asarray(p.A_ub, dtype=np.float64).reshape(-1, n))
        hi.append(np.asarray(p.b_ub, dtype=np.float64))
        lo.append(np.full(len(p.b_ub), -np.inf))
    if p.A_eq is not None and len(p.b_eq):
        blocks.append(np.asarray(p.A_eq, dtype=np.float64).reshape(-1, n))
        hi.append(np.asarray(p.b_eq, dtype=np.float64))
        lo.append(np.asarray(p.b_eq, dtype=np.float64))
    A = np.vstack(blocks) if blocks else np.zeros((0, n))
    lp = highspy.HighsLp()
    lp.num_col_ = n
    lp.num_row_ = A.shape[0]
    sign = -1.0 if p.maximize else 1.0
    lp.col_cost_ = sign * c
    lp.col_lower_ = _finite(np.full(n, -np.inf) if p.lb is None else np.asarray(p.lb, float))
    lp.col_upper_ = _finite(np.full(n, np.inf) if p.ub is None else np.asarray(p.ub, float))
    lp.row_lower_ = _finite(np.concatenate(lo)) if lo else np.zeros(0)
    lp.row_upper_ = _finite(np.concatenate(hi)) if hi else np.zeros(0)
    rows, cols = np.nonzero(A)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = np.searchsorted(rows, np.arange(A.shape[0] + 1)).astype(np.int32)
    lp.a_matrix_.index_ = cols.astype(np.int32)
    lp.a_matrix_.value_ = A[rows, cols]
    lp.a_matrix_.num_row_ = A.shape[0]
    lp.a_matrix_.num_col_ = n
    if p.integer is not None and np.any(p.integer):
        lp.integrality_ = [highspy.HighsVarType.kInteger if v else highspy.HighsVarType.kContinuous
                           for v in np.asarray(p.integer, bool)]
    h = new_highs()
    for name, value in _OPTIONS.items():
        h.setOptionValue(name, value)
    if time_limit is not None:
        h.setOptionValue("time_limit", max(float(time_limit), 1e-3))
    if p.H is not None:
        if p.maximize:
            raise ValueError("solve_program: a QP must be a minimisation.")
        H = np.asarray(p.H, dtype=np.float64)
        low = np.tril(H)
        # HiGHS takes the lower triangle column by column
        r, q = np.nonzero(low.T)  # r = column of H, q = row
        model = highspy.HighsModel()
        model.lp_ = lp
        hess = highspy.HighsHessian()
        hess.dim_ = n
        hess.format_ = highspy.HessianFormat.kTriangular
        hess.start_ = np.searchsorted(r, np.arange(n + 1)).astype(np.int32)
        hess.index_ = q.astype(np.int32)
        hess.value_ = low.T[r, q]
        model.hessian_ = hess
        h.passModel(model)
    else:
        h.passModel(lp)
    # HiGHS keeps one thread pool per process and refuses a solve whose "threads"
    # differs from it (status "Not Set"), e.g. after a MILP fit in the same process.
    h.setOptionValue("threads", int(_enter_scheduler(1)))
    try:
        h.run()
    finally:
        _leave_scheduler()
    status = h.getModelStatus()
    info = h.getInfo()
    names = {highspy.HighsModelStatus.kOptimal: "optimal",
             highspy.HighsModelStatus.kInfeasible: "infeasible",
             highspy.HighsModelStatus.kUnbounded: "unbounded",
             highspy.HighsModelStatus.kUnboundedOrInfeasible: "unbounded_or_infeasible",
             highspy.HighsModelStatus.kTimeLimit: "time_limit"}
    text = names.get(status, h.modelStatusToString(status))
    # an LP that presolve alone solves can report optimal without a solution status
    has = (info.primal_solution_status == highspy.SolutionStatus.kSolutionStatusFeasible
           or text == "optimal")
    x = np.asarray(h.getSolution().col_value, dtype=np.float64) if has else None
    value = sign * float(info.objective_function_value) if has else None
    mip = p.integer is not None and np.any(p.integer)
    if mip:
        bound = sign * float(info.mip_dual_bound) if np.isfinite(info.mip_dual_bound) else None
    else:
        bound = value if text == "optimal" else None
    dual = None
    if not mip and has and text == "optimal":
        dual = np.asarray(h.getSolution().row_dual, dtype=np.float64)
    return Solution(text, x, value, bound, dual)

