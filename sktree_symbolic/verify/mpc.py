"""A linear MPC and its condensed QP, solved by HiGHS.

For the plant ``x+ = A x + B u`` with reference ``(x_ref, u_ref)`` (a steady
state: ``x_ref = A x_ref + B u_ref``), the MPC at state ``x`` solves, in the
deviations ``xi_k = x_k - x_ref``, ``v_k = u_k - u_ref``::

    min  sum_{k=0}^{N-1} (xi_k' Q xi_k + v_k' R v_k) + xi_N' P xi_N
    s.t. x_{k+1} = A x_k + B u_k,  x_0 = x,
         u_k in U (k = 0..N-1),  x_k in X (k = 1..N),  x_N in X_f,

and applies ``u_0``. Eliminating the states (condensing) leaves the QP in
``V = (v_0, ..., v_{N-1})``::

    min  0.5 V' H V + (F' x + f)' V   s.t.  G V <= w + E x,

with ``H`` positive definite when ``R`` is, so ``V*(x)`` is unique and
``u_MPC(x) = u_ref + V*_0(x)``. Its domain is ``X``: the MPC's feasible set
is the set of ``x`` in ``X`` for which the QP is feasible
(:meth:`LinearMPC.feasible_set`).
"""

from __future__ import annotations

import numpy as np

from ._highs import Program, solve_program
from .polytope import Polytope

__all__ = ["LinearMPC", "QPError"]


class QPError(RuntimeError):
    """The MPC's QP could not be solved at a state (infeasible, or a solver failure)."""


def _as_polytope(value, n, name):
    if isinstance(value, Polytope):
        if value.n != n:
            raise ValueError(f"LinearMPC: {name} lives in R^{value.n}; expected R^{n}.")
        return value
    try:
        return Polytope.from_box(value)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"LinearMPC: {name} must be a Polytope or {n} (lo, hi) pairs; {exc}") from None


class LinearMPC:
    """Linear MPC with polytopic constraints and a terminal set.

    Parameters
    ----------
    A : array-like of shape (n, n)
    B : array-like of shape (n, m)
    Q : array-like of shape (n, n)
        Stage weight (positive semidefinite).
    R : array-like of shape (m, m)
        Input weight (positive definite: the QP then has one solution).
    horizon : int
        Number ``N`` of moves.
    state_constraints : Polytope or sequence of (lo, hi)
        ``X``, in the plant's coordinates; it holds at ``k = 1..N`` and is
        the domain of the law (``x_0`` in ``X``).
    input_constraints : Polytope or sequence of (lo, hi)
        ``U``.
    P : array-like of shape (n, n) or "dare", default="dare"
        Terminal weight; ``"dare"`` is the solution of the discrete algebraic
        Riccati equation (:func:`scipy.linalg.solve_discrete_are`).
    terminal_set : Polytope or "lqr", default=None
        ``X_f`` in the plant's coordinates; ``"lqr"`` is the maximal
        invariant set of the LQR law within ``X`` and ``U``
        (:meth:`lqr_invariant_set`); ``None`` for none.
    x_ref, u_ref : array-like, default=zeros
        The steady state the MPC regulates to.

    Examples
    --------
    >>> from sktree_symbolic.verify import LinearMPC
    >>> mpc = LinearMPC([[1, 1], [0, 1]], [[1], [0.5]], [[1, 0], [0, 1]], [[1]], horizon=5,
    ...                 state_constraints=[(-5, 5), (-5, 5)], input_constraints=[(-1, 1)])
    >>> mpc.control([0.05, -0.02]).round(6)      # the LQR's -K x: no constraint active
    array([-0.007189])
    """

    def __init__(self, A, B, Q, R, *, horizon, state_constraints, input_constraints, P="dare",
                 terminal_set=None, x_ref=None, u_ref=None):
        from scipy.linalg import solve_discrete_are

        self.A = np.atleast_2d(np.asarray(A, dtype=np.float64))
        n = self.A.shape[0]
        self.B = np.asarray(B, dtype=np.float64).reshape(n, -1)
        m = self.B.shape[1]
        if self.A.shape != (n, n):
            raise ValueError(f"LinearMPC: A must be square; got shape {self.A.shape}.")
        self.Q = np.asarray(Q, dtype=np.float64).reshape(n, n)
        self.R = np.asarray(R, dtype=np.float64).reshape(m, m)
        if np.linalg.eigvalsh((self.R + self.R.T) / 2).min() <= 0:
            raise ValueError(f"LinearMPC: R must be positive definite; got {self.R.tolist()}.")
        if np.linalg.eigvalsh((self.Q + self.Q.T) / 2).min() < -1e-12:
            raise ValueError(f"LinearMPC: Q must be positive semidefinite; got {self.Q.tolist()}.")
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"LinearMPC: horizon must be a positive integer (moves); got {horizon!r}.")
        self.horizon = int(horizon)
        self.n_states, self.n_inputs = n, m
        self.x_ref = np.zeros(n) if x_ref is None else np.asarray(x_ref, dtype=np.float64).reshape(n)
        self.u_ref = np.zeros(m) if u_ref is None else np.asarray(u_ref, dtype=np.float64).reshape(m)
        gap = np.abs(self.A @ self.x_ref + self.B @ self.u_ref - self.x_ref).max()
        if gap > 1e-9 * max(1.0, np.abs(self.x_ref).max()):
            raise ValueError(f"LinearMPC: (x_ref, u_ref) is not a steady state: A x_ref + B u_ref - x_ref "
                             f"is {gap:.3g} away from 0.")
        self.state_constraints = _as_polytope(state_constraints, n, "state_constraints")
        self.input_constraints = _as_polytope(input_constraints, m, "input_constraints")
        if isinstance(P, str):
            if P != "dare":
                raise ValueError(f"LinearMPC: P must be a matrix or 'dare'; got {P!r}.")
            P = solve_discrete_are(self.A, self.B, self.Q, self.R)
        self.P = (np.asarray(P, dtype=np.float64).reshape(n, n) + np.asarray(P, float).reshape(n, n).T) / 2
        self.K = np.linalg.solve(self.R + self.B.T @ self.P @ self.B, self.B.T @ self.P @ self.A)
        if isinstance(terminal_set, str):
            if terminal_set != "lqr":
                raise ValueError(f"LinearMPC: terminal_set must be a Polytope, 'lqr' or None; "
                                 f"got {terminal_set!r}.")
            terminal_set = self.lqr_invariant_set()
        self.terminal_set = None if terminal_set is None else _as_polytope(terminal_set, n, "terminal_set")
        self._condense()

    # ---------------------------------------------------------------- the QP
    def _condense(self):
        A, B, n, m, N = self.A, self.B, self.n_states, self.n_inputs, self.horizon
        powers = [np.eye(n)]
        for _ in range(N):
            powers.append(A @ powers[-1])
        Sx = np.vstack(powers[1:])  # xi_k = A^k xi_0 (+ inputs), k = 1..N
        Su = np.zeros((N * n, N * m))
        for k in range(1, N + 1):
            for j in range(k):
                Su[(k - 1) * n:k * n, j * m:(j + 1) * m] = powers[k - 1 - j] @ B
        Qbar = np.zeros((N * n, N * n))
        for k in range(N - 1):
            Qbar[k * n:(k + 1) * n, k * n:(k + 1) * n] = self.Q
        Qbar[(N - 1) * n:, (N - 1) * n:] = self.P
        Rbar = np.kron(np.eye(N), self.R)
        H = 2 * (Su.T @ Qbar @ Su + Rbar)
        self.H = (H + H.T) / 2
        Fd = 2 * Sx.T @ Qbar @ Su  # linear term xi_0' Fd V
        self.F = Fd
        self.f = -Fd.T @ self.x_ref
        self._Sx, self._Su = Sx, Su
        G, w, E = [], [], []
        Uc = self.input_constraints
        for k in range(N):
            row = np.zeros((Uc.H.shape[0], N * m))
            row[:, k * m:(k + 1) * m] = Uc.H
            G.append(row)
            w.append(Uc.h - Uc.H @ self.u_ref)
            E.append(np.zeros((Uc.H.shape[0], n)))
        sets = [(k, self.state_constraints) for k in range(1, N + 1)]
        if self.terminal_set is not None:
            sets.append((N, self.terminal_set))
        for k, S in sets:
            # x_k = x_ref + Sx_k (x - x_ref) + Su_k V
            Sxk, Suk = Sx[(k - 1) * n:k * n], Su[(k - 1) * n:k * n]
            G.append(S.H @ Suk)
            E.append(-S.H @ Sxk)
            w.append(S.h - S.H @ self.x_ref + S.H @ Sxk @ self.x_ref)
        self.G, self.w, self.E = np.vstack(G), np.concatenate(w), np.vstack(E)

    @property
    def n_constraints(self):
        """Rows of ``G V <= w + E x``."""
        return self.G.shape[0]

    def solve(self, x):
        """``V*(x)``, the optimal input deviations (HiGHS's QP solver).

        Raises
        ------
        QPError
            If ``x`` is outside the feasible set, or neither HiGHS nor CasADi's
            ``qrqp`` (tried when HiGHS fails, if CasADi is installed) solves the QP.
        """
        x = np.asarray(x, dtype=np.float64).reshape(self.n_states)
        c = self.F.T @ x + self.f
        rhs = self.w + self.E @ x
        sol = solve_program(Program(c, self.G, rhs, H=self.H))
        if sol.optimal:
            return sol.x
        if sol.status != "infeasible":
            # HiGHS's QP solver ends with a solve error on rare states (on the
            # feasible set's boundary); CasADi's active-set solver qrqp, when
            # installed, solves those.
            V = self._solve_qrqp(c, rhs)
            if V is not None:
                return V
        raise QPError(f"LinearMPC: the QP at x = {x.tolist()} ended {sol.status!r}"
                      + (" (x is outside the MPC's feasible set)." if sol.status == "infeasible" else "."))

    def _solve_qrqp(self, c, rhs):
        try:
            import casadi as ca
        except ImportError:
            return None
        if getattr(self, "_qrqp", None) is None:
            shapes = {"h": ca.DM(self.H).sparsity(), "a": ca.DM(self.G).sparsity()}
            self._qrqp = ca.conic("qp", "qrqp", shapes,
                                  {"print_iter": False, "print_header": False, "print_info": False,
                                   "error_on_fail": False})
        res = self._qrqp(h=ca.DM(self.H), g=c, a=ca.DM(self.G), lba=-np.inf, uba=rhs)
        if not self._qrqp.stats()["success"]:
            return None
        V = np.asarray(res["x"], dtype=np.float64).ravel()
        if np.max(self.G @ V - rhs) > 1e-8 * max(1.0, np.abs(rhs).max()):
            return None
        return V

    def __getstate__(self):
        state = dict(self.__dict__)
        state.pop("_qrqp", None)  # a CasADi function, rebuilt on use
        return state

    def control(self, x):
        """The MPC's first input ``u_MPC(x) = u_ref + v*_0(x)`` (raises :class:`QPError` where infeasible)."""
        return self.u_ref + self.solve(x)[:self.n_inputs]

    def predicted_states(self, x, V):
        """States ``x_1..x_N`` (rows) from ``x`` and input deviations ``V``."""
        xi = self._Sx @ (np.asarray(x, float) - self.x_ref) + self._Su @ np.asarray(V, float)
        return xi.reshape(self.horizon, self.n_states) + self.x_ref

    # ------------------------------------------------------------------ sets
    def lqr_invariant_set(self, max_steps=200):
        """The maximal invariant set of the LQR law within the constraints (see :func:`max_invariant_set`).

        The set of states ``x`` from which ``x_{k+1} = A x_k + B u_k``, ``u_k =
        u_ref - K (x_k - x_ref)``, keeps ``x_k`` in ``X`` and ``u_k`` in ``U``
        for every ``k >= 0``, in the plant's coordinates.
        """
        from .sets import max_invariant_set

        Acl = self.A - self.B @ self.K
        X, U = self.state_constraints, self.input_constraints
        # constraints on the deviation xi: X - x_ref, and U - u_ref with v = -K xi
        H = np.vstack([X.H, -U.H @ self.K])
        h = np.concatenate([X.h - X.H @ self.x_ref, U.h - U.H @ self.u_ref])
        inv = max_invariant_set(Acl, Polytope(H, h), max_steps=max_steps)
        return Polytope(inv.H, inv.h + inv.H @ self.x_ref)

    def feasible_set(self, tol=1e-9):
        """The MPC's feasible set ``{x in X : the QP is feasible}`` as a polytope.

        The projection of ``{(x, V) : x in X, G V <= w + E x}`` onto ``x``, by
        the support-function hull method: the convex hull of support points
        (one LP each) is refined until the LP in every facet's direction stays
        on the facet (within ``tol``); the hull is then the projection.
        Low-dimensional states only (qhull).
        """
        return _projection(self._lifted(), self.n_states, tol)

    def _lifted(self):
        """``{(x, V) : x in X, G V <= w + E x}`` as a Polytope in R^(n + N m)."""
        X = self.state_constraints
        nV = self.G.shape[1]
        H = np.vstack([np.hstack([X.H, np.zeros((X.H.shape[0], nV))]), np.hstack([-self.E, self.G])])
        return Polytope(H, np.concatenate([X.h, self.w]))


def _projection(lifted, n, tol):
    """Projection of a bounded polytope onto its first ``n`` coordinates."""
    from scipy.spatial import ConvexHull

    N = lifted.n

    def support(d):
        full = np.zeros(N)
        full[:n] = d
        value, z = lifted.support(full)
        if z is None:
            raise ValueError("LinearMPC.feasible_set: the MPC is infeasible at every state of X.")
        return value, z[:n]

    if n == 1:
        hi, _ = support(np.ones(1))
        lo = -support(-np.ones(1))[0]
        return Polytope([[1.0], [-1.0]], [hi, -lo])
    rng = np.random.default_rng(0)
    dirs = [e for i in range(n) for e in (np.eye(n)[i], -np.eye(n)[i])] + list(rng.normal(size=(n, n)))
    pts = [support(d)[1] for d in dirs]
    for _ in range(1000):
        hull = ConvexHull(np.array(pts))
        added = False
        for eq in hull.equations:
            a, b = eq[:-1], -eq[-1]
            value, p = support(a)
            if value > b + tol * max(1.0, abs(b)):
                pts.append(p)
                added = True
        if not added:
            H, h = hull.equations[:, :-1], -hull.equations[:, -1]
            return Polytope(H, h).minimal()
    raise RuntimeError("LinearMPC.feasible_set: the hull did not converge in 1000 rounds.")
