"""One leaf's linear program, shared by the MILP's polish step and the exact search.

For a set ``S`` of training samples, output ``o`` and the basis matrix ``Phi``,
the leaf LP is

.. math::

    \\min_{c}\\; \\sum_{i \\in S} w_i\\, |y_{io} - \\Phi_i c|
        + \\lambda_m \\lVert c \\rVert_1
    \\quad\\text{s.t.}\\quad c^{lb} \\le c \\le c^{ub},\\;
    y^{lb} \\le \\Phi_j c \\le y^{ub} \\;\\; \\forall j \\text{ (all training samples)}

with ``w`` the sample weights normalised to sum to one over the whole
training set, so that the leaves' costs add up to the paper's objective. The
prediction bounds hold on every training sample, not only the leaf's own: that
is the paper's bound on ``hat y_{in}`` for every node and sample, applied to
the nodes that act as leaves.

One HiGHS model per output holds a row pair for *every* training sample; a
leaf's sample set only changes which error columns carry a cost. Neighbouring
sample sets therefore differ by a few objective coefficients and HiGHS
re-solves from the previous basis.
"""

from __future__ import annotations

import os
import sys

import highspy
import numpy as np
import scipy.sparse as sp

__all__ = ["LeafProblem", "clean_coef", "COEF_ZERO_TOL"]

COEF_ZERO_TOL = 1e-9
"""A coefficient whose largest contribution on the training data,
``|c_k| * max_i |phi_k(x_i)|``, is below ``COEF_ZERO_TOL * max(1, max|y|)`` is
set to exactly zero: such values are solver noise, not part of the law."""


def clean_coef(coef, phi_scale, y_scale):
    """Zero the coefficients below :data:`COEF_ZERO_TOL` (see there)."""
    coef = np.array(coef, dtype=np.float64)
    coef[np.abs(coef) * phi_scale <= COEF_ZERO_TOL * max(1.0, y_scale)] = 0.0
    return coef


_BANNER_SHOWN = False


def new_highs():
    """A silent ``highspy.Highs`` (the first one per process prints a banner)."""
    global _BANNER_SHOWN
    if _BANNER_SHOWN:
        h = highspy.Highs()
    else:
        # The banner is written by the C++ library to file descriptor 1.
        sys.stdout.flush()
        saved = os.dup(1)
        try:
            with open(os.devnull, "w") as devnull:
                os.dup2(devnull.fileno(), 1)
                h = highspy.Highs()
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        _BANNER_SHOWN = True
    h.setOptionValue("output_flag", False)
    return h


class _OutputLP:
    """The warm-startable HiGHS model of the leaf LP for one output."""

    def __init__(self, Phi, y, weight, coef_bounds, coef_penalty, prediction_bounds):
        n, K = Phi.shape
        self.n, self.K = n, K
        self.weight = weight
        lb, ub = coef_bounds
        # Columns: c+ (K), c- (K), e (n).
        col_lower = np.zeros(2 * K + n)
        col_upper = np.concatenate([np.full(K, ub), np.full(K, -lb), np.full(n, highspy.kHighsInf)])
        col_cost = np.concatenate([np.full(2 * K, coef_penalty), np.zeros(n)])
        eye = sp.identity(n, format="csr")
        Phi_s = sp.csr_matrix(Phi)
        blocks = [
            sp.hstack([Phi_s, -Phi_s, eye]),  # Phi c + e >= y
            sp.hstack([-Phi_s, Phi_s, eye]),  # -Phi c + e >= -y
        ]
        row_lower = [y, -y]
        row_upper = [np.full(n, highspy.kHighsInf)] * 2
        if prediction_bounds is not None:
            ylb, yub = prediction_bounds
            blocks.append(sp.hstack([Phi_s, -Phi_s, sp.csr_matrix((n, n))]))
            row_lower.append(np.full(n, ylb))
            row_upper.append(np.full(n, yub))
        A = sp.vstack(blocks, format="csr")
        A.eliminate_zeros()
        lp = highspy.HighsLp()
        lp.num_col_ = 2 * K + n
        lp.num_row_ = A.shape[0]
        lp.col_cost_ = col_cost
        lp.col_lower_ = col_lower
        lp.col_upper_ = col_upper
        lp.row_lower_ = np.concatenate(row_lower)
        lp.row_upper_ = np.concatenate(row_upper)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
        lp.a_matrix_.start_ = A.indptr.astype(np.int32)
        lp.a_matrix_.index_ = A.indices.astype(np.int32)
        lp.a_matrix_.value_ = A.data
        self.highs = new_highs()
        self.highs.setOptionValue("random_seed", 0)
        self.highs.passModel(lp)
        self.cost = np.zeros(n)

    def solve(self, sample_cost):
        """Solve with error costs ``sample_cost`` (n,); return ``(status, coef)``."""
        changed = np.flatnonzero(sample_cost != self.cost)
        if changed.size:
            self.highs.changeColsCost(
                changed.size, (2 * self.K + changed).astype(np.int32), sample_cost[changed]
            )
            self.cost = sample_cost.copy()
        self.highs.run()
        status = self.highs.getModelStatus()
        if status != highspy.HighsModelStatus.kOptimal:
            return self.highs.modelStatusToString(status), None
        x = np.asarray(self.highs.getSolution().col_value)
        return "Optimal", x[: self.K] - x[self.K : 2 * self.K]


class LeafProblem:
    """The leaf LP of every output, on one training set (see module docstring).

    Parameters
    ----------
    Phi : ndarray of shape (n_samples, n_basis)
        Basis values of the training samples.
    Y : ndarray of shape (n_samples, n_outputs)
        Targets.
    sample_weight : ndarray of shape (n_samples,)
        Weights normalised to sum to one.
    output_weight : ndarray of shape (n_outputs,)
        Weight of each output's error and coefficient penalty (1 for one output).
    coef_bounds : (float, float)
        ``(c^lb, c^ub)`` with ``c^lb <= 0 <= c^ub``.
    coef_penalty : float
        The paper's ``lambda_m``.
    prediction_bounds : (float, float) or None
        ``(y^lb, y^ub)`` on every training prediction of a leaf.
    """

    def __init__(self, Phi, Y, sample_weight, output_weight, coef_bounds, coef_penalty,
                 prediction_bounds=None):
        self.Phi = Phi
        self.Y = Y
        self.sample_weight = sample_weight
        self.output_weight = np.asarray(output_weight, dtype=np.float64)
        self.coef_penalty = float(coef_penalty)
        self.phi_scale = np.abs(Phi).max(axis=0) if Phi.shape[0] else np.ones(Phi.shape[1])
        self.y_scale = np.abs(Y).max(axis=0) if Y.shape[0] else np.ones(Y.shape[1])
        self._lps = [
            _OutputLP(Phi, Y[:, o], self.output_weight[o], coef_bounds, coef_penalty,
                      prediction_bounds)
            for o in range(Y.shape[1])
        ]
        self.n_solves = 0

    @property
    def n_outputs(self):
        return self.Y.shape[1]

    def solve(self, samples):
        """Best coefficients and cost of a leaf holding ``samples``.

        Parameters
        ----------
        samples : ndarray of int or bool mask
            The training samples in the leaf.

        Returns
        -------
        cost : float
            ``sum_o output_weight[o] * (sum_{i in S} w_i |y_io - Phi_i c_o|
            + lambda_m |c_o|_1)``, evaluated exactly from the returned
            coefficients (after :func:`clean_coef`).
        coef : ndarray of shape (n_outputs, n_basis)

        Raises
        ------
        ValueError
            If no coefficients within ``coef_bounds`` meet ``prediction_bounds``.
        """
        mask = np.zeros(self.Phi.shape[0], dtype=bool)
        mask[samples] = True
        w = np.where(mask, self.sample_weight, 0.0)
        coef = np.empty((self.n_outputs, self.Phi.shape[1]))
        for o, lp in enumerate(self._lps):
            status, c = lp.solve(w)
            self.n_solves += 1
            if c is None:
                raise ValueError(
                    f"The leaf problem has no solution (HiGHS status: {status}): no "
                    "coefficients within coef_bound keep every training prediction "
                    "within prediction_bounds. Widen prediction_bounds or coef_bound."
                )
            coef[o] = clean_coef(c, self.phi_scale, self.y_scale[o])
        return self.cost(mask, coef), coef

    def cost(self, samples, coef):
        """Exact cost of the coefficients ``coef`` (n_outputs, n_basis) on ``samples``."""
        Phi, Y = self.Phi[samples], self.Y[samples]
        w = self.sample_weight[samples]
        err = w @ np.abs(Y - Phi @ coef.T)
        l1 = np.abs(coef).sum(axis=1)
        return float(self.output_weight @ (err + self.coef_penalty * l1))
