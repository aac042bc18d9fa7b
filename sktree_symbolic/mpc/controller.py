"""Nonlinear model predictive control on CasADi + IPOPT."""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from .system import NonlinearSystem

__all__ = ["NonlinearMPC", "MPCResult", "MPCSolveError"]

#: IPOPT options used unless overridden through ``ipopt_options``.
DEFAULT_IPOPT_OPTIONS = {
    "print_level": 0,
    "sb": "yes",
    "tol": 1e-10,
    "acceptable_tol": 1e-8,
    "max_iter": 200,
    "linear_solver": "mumps",
    "hessian_approximation": "exact",
    "mu_strategy": "adaptive",
}


#: IPOPT options added for warm-started solves (primal and dual start point).
WARM_START_OPTIONS = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-9,
    "warm_start_bound_frac": 1e-9,
    "warm_start_slack_bound_push": 1e-9,
    "warm_start_slack_bound_frac": 1e-9,
    "warm_start_mult_bound_push": 1e-9,
    "mu_init": 1e-6,
}


class MPCSolveError(RuntimeError):
    """IPOPT did not solve an MPC problem.

    Raised by ``NonlinearMPC.__call__`` (a policy must return a move) and by
    :func:`simulate_closed_loop`, which adds the time and state of the failure.

    Attributes
    ----------
    result : MPCResult
        The failed solve (status, iterations, last iterate).
    """

    def __init__(self, message, result=None):
        super().__init__(message)
        self.result = result


@dataclass(frozen=True)
class MPCResult:
    """The solution of one MPC problem.

    Parameters
    ----------
    u0 : ndarray of shape (n_inputs,)
        First move, the control action applied to the plant.
    x : ndarray of shape (horizon, n_states)
        Predicted states ``x_1 = x0, ..., x_T``.
    u : ndarray of shape (horizon - 1, n_inputs)
        Planned moves ``u_1, ..., u_{T-1}``, clipped to the input bounds (IPOPT
        may exceed a bound by its relative bound relaxation, about 1e-8).
    objective : float
        Optimal value of the objective.
    status : str
        IPOPT's return status, e.g. ``"Solve_Succeeded"``.
    success : bool
        Whether IPOPT reports success (solved, possibly to acceptable level).
    iterations : int
        IPOPT iterations.
    solve_time : float
        Wall-clock seconds of the solve (``time.perf_counter``), including
        the CasADi call overhead.

    Examples
    --------
    >>> from sktree_symbolic.mpc import isothermal_cstr
    >>> res = isothermal_cstr().controller.solve([0.8])
    >>> res.success, res.u0.shape, res.x.shape
    (True, (1,), (10, 1))
    """

    u0: np.ndarray
    x: np.ndarray
    u: np.ndarray
    objective: float
    status: str
    success: bool
    iterations: int
    solve_time: float


def _as_weight(w, n, name):
    arr = np.asarray(w, dtype=float)
    if arr.ndim == 0:
        arr = np.eye(n) * float(arr)
    elif arr.ndim == 1:
        if arr.shape != (n,):
            raise ValueError(f"`{name}` as a vector must have shape ({n},); got {arr.shape}.")
        arr = np.diag(arr)
    elif arr.shape != (n, n):
        raise ValueError(
            f"`{name}` must be a scalar, a vector of shape ({n},) or a matrix of "
            f"shape ({n}, {n}); got shape {arr.shape}."
        )
    if not np.isfinite(arr).all():
        raise ValueError(f"`{name}` must be finite; got {arr}.")
    if not np.allclose(arr, arr.T) or np.linalg.eigvalsh((arr + arr.T) / 2).min() < -1e-12:
        raise ValueError(f"`{name}` must be symmetric positive semidefinite; got {arr}.")
    return arr


class NonlinearMPC:
    """Nonlinear model predictive controller solved with IPOPT.

    At each state ``x0`` it solves the problem of Mitrai, "Discovering
    interpretable piecewise nonlinear model predictive control laws via
    symbolic decision trees"::

        min   sum_{t=1..T} (x_t - x_sp)' Q (x_t - x_sp) + (x_T - x_sp)' P (x_T - x_sp)
              + sum_{t=1..T-2} (u_{t+1} - u_t)' R (u_{t+1} - u_t)
        s.t.  x_{t+1} = x_t + h f(x_t, u_t),  t = 1..T-1   (explicit Euler)
              |u_{t+1} - u_t| <= h * Ubar,     t = 1..T-2
              x_1 = x0,  x_lb <= x_t <= x_ub,  u_lb <= u_t <= u_ub

    with ``T`` points of the predicted state and ``T - 1`` moves (``u_T``
    would not affect the objective). ``R`` is zero in the paper. The NLP is
    built once with ``x0`` as a parameter, traced to CasADi ``SX`` and
    expanded, and each state is solved with IPOPT (bundled with CasADi).

    A controller is a policy: ``controller(x)`` returns the first move
    ``u_1``; :meth:`solve` returns the whole :class:`MPCResult`. Successive
    solves are warm-started from the previous solution when
    ``warm_start=True``; a warm-started solve that fails is retried once
    from the cold initial guess. The controller can be pickled (it is rebuilt
    lazily on first use), so it can be sent to joblib workers.

    Parameters
    ----------
    system : NonlinearSystem
        Dynamics, bounds and input rate bound.
    horizon : int, default=10
        Number ``T`` of predicted points, the initial state included.
    step : float, default=0.5
        Discretisation step ``h``, in the time unit of the dynamics.
    setpoint : float or array-like of shape (n_states,), default=None
        Set point ``x_sp``. Defaults to ``system.setpoint``.
    stage_weight : float, array-like of shape (n_states,) or (n_states, n_states), default=1.0
        ``Q``: a scalar, a diagonal or a full PSD matrix.
    terminal_weight : float or array-like, default=0.0
        ``P``, added to the stage weight of the last point.
    move_weight : float or array-like of inputs, default=0.0
        ``R`` on the moves ``u_{t+1} - u_t``; a small value makes the plan
        unique when the inputs are redundant.
    discretization : {"euler", "rk4"}, default="euler"
        Explicit Euler (the paper's) or one classical Runge-Kutta 4 step per
        interval.
    warm_start : bool, default=True
        Start each solve of :meth:`solve` / ``__call__`` from the previous
        solution (primal and dual). Otherwise every solve starts from the
        cold guess of :meth:`cold_guess` (states at the set point, inputs at
        the middle of their bounds).
    ipopt_options : dict, default=None
        IPOPT options overriding :data:`DEFAULT_IPOPT_OPTIONS` (without the
        ``"ipopt."`` prefix), e.g. ``{"max_iter": 50}``.

    Attributes
    ----------
    setpoint : ndarray of shape (n_states,)
        Set point.
    n_variables : int
        Number of NLP decision variables.

    Examples
    --------
    >>> import casadi as ca
    >>> from sktree_symbolic.mpc import NonlinearSystem, NonlinearMPC
    >>> sys = NonlinearSystem(lambda x, u: -x[0] ** 3 + u[0],
    ...                       state_bounds=[(-2, 2)], input_bounds=[(-1, 1)],
    ...                       input_rate_bound=4.0)
    >>> mpc = NonlinearMPC(sys, horizon=8, step=0.25, setpoint=0.5,
    ...                    terminal_weight=10.0)
    >>> u = mpc([0.0])            # first move, an array of n_inputs
    >>> u.shape
    (1,)
    >>> mpc.solve([0.0]).status
    'Solve_Succeeded'
    """

    def __init__(
        self,
        system,
        *,
        horizon=10,
        step=0.5,
        setpoint=None,
        stage_weight=1.0,
        terminal_weight=0.0,
        move_weight=0.0,
        discretization="euler",
        warm_start=True,
        ipopt_options=None,
    ):
        if not isinstance(system, NonlinearSystem):
            raise TypeError(
                f"`system` must be a NonlinearSystem; got {type(system).__name__}."
            )
        self.system = system
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 2:
            raise ValueError(f"`horizon` must be an integer >= 2 (points, x0 included); got {horizon!r}.")
        self.horizon = int(horizon)
        step = float(step)
        if not np.isfinite(step) or step <= 0:
            raise ValueError(f"`step` must be a positive finite number; got {step!r}.")
        self.step = step
        if setpoint is None:
            if system.setpoint is None:
                raise ValueError(
                    "`setpoint` is required: pass setpoint=... or give the system a setpoint."
                )
            setpoint = system.setpoint
        self.setpoint = system.check_state(setpoint, "setpoint", check_bounds=False)
        self.stage_weight = _as_weight(stage_weight, system.n_states, "stage_weight")
        self.terminal_weight = _as_weight(terminal_weight, system.n_states, "terminal_weight")
        self.move_weight = _as_weight(move_weight, system.n_inputs, "move_weight")
        if discretization not in ("euler", "rk4"):
            raise ValueError(
                f"`discretization` must be 'euler' or 'rk4'; got {discretization!r}."
            )
        self.discretization = discretization
        self.warm_start = bool(warm_start)
        self.ipopt_options = dict(ipopt_options or {})
        self._token = uuid.uuid4().hex  # identifies copies of this controller in workers
        self._dual_warm_start = True
        self._solver = None
        self._solver_warm = None
        self._last = None
        self._build_spec()

    # ------------------------------------------------------------ construction
    def _build_spec(self):
        sysm, T = self.system, self.horizon
        nx, nu = sysm.n_states, sysm.n_inputs
        self._nx_var = nx * (T - 1)  # x_2..x_T
        self._nu_var = nu * (T - 1)  # u_1..u_{T-1}
        self.n_variables = self._nx_var + self._nu_var
        xl, xu = sysm.state_bounds[:, 0], sysm.state_bounds[:, 1]
        ul, uu = sysm.input_bounds[:, 0], sysm.input_bounds[:, 1]
        self._lbw = np.concatenate([np.tile(xl, T - 1), np.tile(ul, T - 1)])
        self._ubw = np.concatenate([np.tile(xu, T - 1), np.tile(uu, T - 1)])
        rate = sysm.input_rate_bound
        n_rate = nu * (T - 2) if rate is not None else 0
        ndyn = nx * (T - 1)
        self._lbg = np.zeros(ndyn + n_rate)
        self._ubg = np.zeros(ndyn + n_rate)
        if n_rate:
            move = np.tile(self.step * rate, T - 2)
            self._lbg[ndyn:] = -move
            self._ubg[ndyn:] = move
        # cold guess for the inputs: middle of the bounds (0 if unbounded)
        mid = np.where(np.isfinite(ul) & np.isfinite(uu), 0.5 * (ul + uu), np.clip(0.0, ul, uu))
        self._u_guess = np.tile(mid, T - 1)
        self._x_guess = np.tile(np.clip(self.setpoint, xl, xu), T - 1)

    def _build(self):
        sysm, T, h = self.system, self.horizon, self.step
        nx, nu = sysm.n_states, sysm.n_inputs
        f = sysm.rhs
        p = ca.SX.sym("x0", nx)
        X = ca.SX.sym("X", nx, T - 1)
        U = ca.SX.sym("U", nu, T - 1)
        Q = ca.DM(self.stage_weight)
        P = ca.DM(self.terminal_weight)
        R = ca.DM(self.move_weight)
        xsp = ca.DM(self.setpoint)

        def step_fn(x, u):
            if self.discretization == "euler":
                return x + h * f(x, u)
            k1 = f(x, u)
            k2 = f(x + h / 2 * k1, u)
            k3 = f(x + h / 2 * k2, u)
            k4 = f(x + h * k3, u)
            return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

        xs = [p] + [X[:, t] for t in range(T - 1)]
        J = 0
        for t in range(T):
            e = xs[t] - xsp
            J += ca.mtimes([e.T, Q, e])
        eT = xs[-1] - xsp
        J += ca.mtimes([eT.T, P, eT])
        g_dyn = [xs[t + 1] - step_fn(xs[t], U[:, t]) for t in range(T - 1)]
        moves = [U[:, t + 1] - U[:, t] for t in range(T - 2)]
        if np.any(self.move_weight):
            for d in moves:
                J += ca.mtimes([d.T, R, d])
        g = g_dyn + (moves if self.system.input_rate_bound is not None else [])
        w = ca.vertcat(ca.vec(X), ca.vec(U))
        nlp = {"x": w, "p": p, "f": J, "g": ca.vertcat(*g)}
        ipopt = dict(DEFAULT_IPOPT_OPTIONS)
        ipopt.update(self.ipopt_options)
        opts = {
            "ipopt": ipopt,
            "print_time": False,
            "expand": True,
            "error_on_fail": False,
            "verbose_init": False,
        }
        self._nlp, self._nlpsol_opts, self._ipopt = nlp, opts, ipopt
        self._solver = ca.nlpsol("mpc", "ipopt", nlp, opts)
        self._solver_warm = None

    def _get_solver(self, warm):
        if self._solver is None:
            self._build()
        if not warm or not self._dual_warm_start:
            return self._solver
        if self._solver_warm is None:
            # The same NLP, with IPOPT told to start from the given primal/dual point.
            ipopt = dict(self._ipopt)
            ipopt.update(WARM_START_OPTIONS)
            ipopt.update(self.ipopt_options)
            opts = dict(self._nlpsol_opts, ipopt=ipopt)
            self._solver_warm = ca.nlpsol("mpc_warm", "ipopt", self._nlp, opts)
        return self._solver_warm

    # ---------------------------------------------------------------- solving
    def cold_guess(self, x0):
        """Initial guess used for a cold solve from ``x0``.

        Parameters
        ----------
        x0 : array-like of shape (n_states,)
            Initial state.

        Returns
        -------
        w0 : ndarray of shape (n_variables,)
            The predicted states ``x_2..x_T`` at the set point (clipped to
            the state bounds) and the inputs at the middle of their bounds
            (0 clipped to the bounds for an unbounded input). The same for
            every ``x0``, so cold solves are reproducible; on the reactor it
            needs fewer IPOPT iterations than holding the state at ``x0``
            (at most 14 instead of 45 over 200 random states).

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> isothermal_cstr().controller.cold_guess([0.7])[:3]
        array([0.6, 0.6, 0.6])
        """
        return np.concatenate([self._x_guess, self._u_guess])

    def solve(self, x0, *, warm_start=None):
        """Solve the MPC problem from the state ``x0``.

        Parameters
        ----------
        x0 : float or array-like of shape (n_states,)
            Current state; must lie inside ``system.state_bounds``.
        warm_start : bool, default=None
            Start from the previous solution; ``None`` uses the controller's
            ``warm_start``. Ignored for the first solve.

        Returns
        -------
        result : MPCResult
            First move, predicted trajectory, IPOPT status, iterations and
            solve time. A failed solve is returned with ``success=False``;
            it is not raised.

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> res = isothermal_cstr().controller.solve([0.85])
        >>> res.u0                     # saturated at the upper bound on F
        array([75.])
        """
        x0 = self.system.check_state(x0, "x0")
        warm = self.warm_start if warm_start is None else bool(warm_start)
        result, raw = self._solve_from(x0, self._last if warm else None)
        if result.success:
            self._last = raw
        return result

    def _solve_from(self, x0, start):
        """Solve from the primal-dual point ``start`` (cold if None); retry cold on failure."""
        if start is not None:
            result, raw = self._solve(x0, start)
            if result.success:
                return result, raw
            retry, raw = self._solve(x0, None)
            # report the total time spent on this state
            result = replace(retry, solve_time=retry.solve_time + result.solve_time)
            return result, raw
        return self._solve(x0, None)

    def _solve(self, x0, start):
        solver = self._get_solver(start is not None)
        kwargs = {
            "p": x0,
            "lbx": self._lbw,
            "ubx": self._ubw,
            "lbg": self._lbg,
            "ubg": self._ubg,
        }
        if start is None:
            kwargs["x0"] = self.cold_guess(x0)
        else:
            kwargs["x0"], kwargs["lam_x0"], kwargs["lam_g0"] = start
        t0 = time.perf_counter()
        sol = solver(**kwargs)
        elapsed = time.perf_counter() - t0
        stats = solver.stats()
        w = np.asarray(sol["x"]).ravel()
        nx, nu, T = self.system.n_states, self.system.n_inputs, self.horizon
        X = np.vstack([x0, w[: self._nx_var].reshape(T - 1, nx)])
        # IPOPT relaxes bounds by ~1e-8 relative (bound_relax_factor): clip the
        # moves back so that saturated labels sit exactly on the input bounds.
        U = np.clip(
            w[self._nx_var :].reshape(T - 1, nu),
            self.system.input_bounds[:, 0],
            self.system.input_bounds[:, 1],
        )
        success = bool(stats.get("success", False)) and bool(np.isfinite(w).all())
        result = MPCResult(
            u0=U[0].copy(),
            x=X,
            u=U,
            objective=float(sol["f"]),
            status=str(stats.get("return_status", "unknown")),
            success=success,
            iterations=int(stats.get("iter_count", -1)),
            solve_time=elapsed,
        )
        raw = (w, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        return result, raw

    def __call__(self, x):
        """Return the first move of the MPC solution at ``x``.

        Parameters
        ----------
        x : float or array-like of shape (n_states,)
            Current state.

        Returns
        -------
        u : ndarray of shape (n_inputs,)
            First move.

        Raises
        ------
        MPCSolveError
            If IPOPT fails (a policy must return a move).

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> isothermal_cstr().controller(0.6).round(6)   # the steady-state feed
        array([54.])
        """
        res = self.solve(x)
        if not res.success:
            raise MPCSolveError(
                f"IPOPT failed at x = {np.asarray(x, dtype=float).ravel().tolist()} "
                f"with status {res.status!r} after {res.iterations} iterations.",
                res,
            )
        return res.u0

    def reset(self):
        """Forget the previous solution, so the next solve starts cold.

        Returns
        -------
        self : NonlinearMPC
            The controller.

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> mpc = isothermal_cstr().controller.reset()
        """
        self._last = None
        return self

    # --------------------------------------------------------------- pickling
    def __getstate__(self):
        state = self.__dict__.copy()
        # CasADi solvers and SX graphs are rebuilt lazily from the picklable spec.
        for key in ("_nlp", "_nlpsol_opts", "_ipopt"):
            state.pop(key, None)
        state["_solver"] = None
        state["_solver_warm"] = None
        state["_last"] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    def __repr__(self):
        return (
            f"NonlinearMPC(system={self.system.name!r}, horizon={self.horizon}, "
            f"step={self.step}, discretization={self.discretization!r})"
        )
