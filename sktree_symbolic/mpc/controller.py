"""Nonlinear model predictive control on CasADi + IPOPT."""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np

from .system import NonlinearSystem, _positive_int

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
        Predicted states ``x_0 = x0, ..., x_N`` (``N = horizon - 1``).
    u : ndarray of shape (horizon - 1, n_inputs)
        Planned moves ``u_0, ..., u_{N-1}``, clipped to the input bounds (IPOPT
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
    violation : float, default=0.0
        Largest amount by which a predicted state ``x_1..x_N`` lies outside
        the state bounds (0 inside; positive only with soft constraints or
        a failed solve).
    constraint_status : {"satisfied", "violated", "failed"}, default="satisfied"
        ``"violated"`` when a predicted state is outside its bounds by more
        than 1e-6 of the bound's range (soft constraints gave a label to a
        state outside the feasible set), ``"failed"`` when IPOPT failed
        (for hard constraints, for example "Infeasible_Problem_Detected").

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
    violation: float = 0.0
    constraint_status: str = "satisfied"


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


def _as_vector(v, n, name):
    arr = np.asarray(v, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    arr = arr.reshape(-1)
    if arr.shape != (n,) or not np.isfinite(arr).all():
        raise ValueError(f"`{name}` must be a scalar or {n} finite numbers; got {np.asarray(v).tolist()}.")
    return arr


def _as_scale(v, n, name):
    if v is None:
        return np.ones(n)
    arr = _as_vector(v, n, name)
    if (arr <= 0).any():
        raise ValueError(f"`{name}` must be positive (typical magnitudes); got {arr.tolist()}.")
    return arr


def _bound_excess(X, bounds):
    """How far each row of ``X`` lies outside the box ``bounds`` (0 inside), per column."""
    X = np.atleast_2d(X)
    with np.errstate(invalid="ignore"):
        return np.maximum(np.maximum(bounds[:, 0] - X, X - bounds[:, 1]), 0.0)


def _violation_tolerance(bounds):
    """Absolute tolerance on a bound: 1e-6 of the box's width (1e-6 for an infinite box)."""
    width = bounds[:, 1] - bounds[:, 0]
    return 1e-6 * np.where(np.isfinite(width), np.maximum(width, 1.0), 1.0)


def _constraint_status(success, excess, bounds):
    """"failed", "violated" (a predicted state beyond a bound by more than its tolerance) or "satisfied"."""
    if not success:
        return "failed"
    return "violated" if (excess > _violation_tolerance(bounds)).any() else "satisfied"


class NonlinearMPC:
    """Nonlinear model predictive controller solved with IPOPT.

    At each state ``x0`` (and, with ``previous_input=True``, the last
    applied input ``u_prev``) it solves, with ``N = horizon - 1`` moves::

        min   sum_{t=0..N} (x_t - x_sp)' Q (x_t - x_sp) + (x_N - x_sp)' P (x_N - x_sp)
              + sum_{t=0..N-1} (u_t - u_sp)' R (u_t - u_sp)
              + sum_t (u_t - u_{t-1})' S (u_t - u_{t-1})  +  sum_{t>=1} w' s_t
        s.t.  x_{t+1} = F(x_t, u_t),               t = 0..N-1
              |u_t - u_{t-1}| <= h * Ubar,
              x_lb - s_t <= x_t <= x_ub + s_t,  s_t >= 0  (s_t = 0 unless soft)
              x_0 = x0,  u_lb <= u_t <= u_ub

    ``F`` is one move of the model: explicit Euler or RK4 with ``substeps``
    steps per move for a continuous system, the map itself for a
    discrete-time one (:meth:`NonlinearSystem.discretize`). The moves
    ``u_t - u_{t-1}`` run over ``t = 1..N-1`` and, with
    ``previous_input=True``, also ``t = 0`` with ``u_{-1} = u_prev``.
    With ``Q = 1``, ``P`` given, ``R = S = 0`` and no ``u_prev`` this is
    the problem of Mitrai, "Discovering interpretable piecewise nonlinear
    model predictive control laws via symbolic decision trees", with
    ``T = horizon`` points of the predicted state.

    The NLP is built once with ``x0`` (and ``u_prev``) as parameters, traced
    to CasADi ``SX`` and expanded, and each state is solved with IPOPT
    (bundled with CasADi). A controller is a policy: ``controller(x)`` (or
    ``controller(x, u_prev)``) returns the first move ``u_0``;
    :meth:`solve` returns the whole :class:`MPCResult`. Successive solves
    are warm-started from the previous solution when ``warm_start=True``; a
    warm-started solve that fails is retried once from the cold initial
    guess. The controller can be pickled (it is rebuilt lazily on first
    use), so it can be sent to joblib workers.

    Parameters
    ----------
    system : NonlinearSystem
        Dynamics, bounds and input rate bound.
    horizon : int, default=10
        Number ``T`` of predicted points, the initial state included
        (``T - 1`` moves).
    step : float, default=None
        Length ``h`` of one move, in the time unit of the dynamics. For a
        continuous system ``None`` means 0.5; for a discrete-time one it is
        the system's ``sampling_period``.
    setpoint : float or array-like of shape (n_states,), default=None
        Set point ``x_sp``. Defaults to ``system.setpoint``.
    stage_weight : float, array-like of shape (n_states,) or (n_states, n_states), default=1.0
        ``Q``: a scalar, a diagonal or a full PSD matrix.
    terminal_weight : float, array-like or "dare", default=0.0
        Weight added to ``Q`` on the last point (the terminal matrix is
        ``P = Q + terminal_weight``). ``"dare"`` makes ``P`` the solution
        of the discrete algebraic Riccati equation of the model linearised
        at ``(x_sp, u_sp)`` with weights ``Q`` and ``R``
        (:func:`scipy.linalg.solve_discrete_are`): the infinite-horizon cost
        of the LQR, so that without active constraints the MPC's law is the
        LQR's, ``u = u_sp - K (x - x_sp)``.
    input_weight : float or array-like, default=0.0
        ``R`` on ``u_t - u_sp``.
    input_setpoint : float or array-like of shape (n_inputs,), default=None
        ``u_sp``; ``None`` means zeros.
    move_weight : float or array-like of inputs, default=0.0
        ``S`` on the moves ``u_t - u_{t-1}``; a small value makes the plan
        unique when the inputs are redundant.
    previous_input : bool, default=False
        Whether the last applied input ``u_prev`` is a parameter of the
        problem: the first move ``u_0 - u_prev`` is then penalised by ``S``
        and bounded by the input rate bound, and the law maps
        ``(x, u_prev)`` to ``u_0``.
    soft_penalty : float or array-like of shape (n_states,), default=None
        ``None``: hard state bounds on the predicted states (the default).
        A positive weight ``w`` (one per state or a scalar) makes them soft
        with an exact L1 penalty ``w' s_t`` on the slack of each predicted
        point: inside the feasible set the solution equals the hard one as
        long as ``w`` exceeds the bounds' multipliers, and outside it the
        MPC still returns a move, with ``constraint_status == "violated"``.
        The initial state may then lie outside the state bounds.
    discretization : {"euler", "rk4"}, default="euler"
        Explicit Euler (the paper's) or classical Runge-Kutta 4, for a
        continuous system.
    substeps : int, default=1
        Integration steps per move, for a continuous system.
    state_scale, input_scale : array-like, default=None
        Positive typical magnitudes: IPOPT works on ``x / state_scale`` and
        ``u / input_scale`` (the problem is the same; its conditioning is
        better when states or inputs differ by orders of magnitude).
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
    input_setpoint : ndarray of shape (n_inputs,)
        Input reference ``u_sp``.
    terminal_matrix : ndarray of shape (n_states, n_states)
        ``P``, the whole weight of the last point.
    n_law_inputs : int
        Length of the law's argument: ``n_states`` (+ ``n_inputs`` with
        ``previous_input``).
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
        step=None,
        setpoint=None,
        stage_weight=1.0,
        terminal_weight=0.0,
        input_weight=0.0,
        input_setpoint=None,
        move_weight=0.0,
        previous_input=False,
        soft_penalty=None,
        discretization="euler",
        substeps=1,
        state_scale=None,
        input_scale=None,
        warm_start=True,
        ipopt_options=None,
    ):
        if not isinstance(system, NonlinearSystem):
            raise TypeError(
                f"`system` must be a NonlinearSystem; got {type(system).__name__}."
            )
        self.system = system
        nx, nu = system.n_states, system.n_inputs
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 2:
            raise ValueError(f"`horizon` must be an integer >= 2 (points, x0 included); got {horizon!r}.")
        self.horizon = int(horizon)
        if system.is_discrete:
            if step is not None and not np.isclose(float(step), system.sampling_period, rtol=1e-12, atol=0):
                raise ValueError(
                    f"`step` ({step}) must be None or the sampling period {system.sampling_period} of "
                    f"the discrete-time system {system.name!r}."
                )
            step = system.sampling_period
        step = 0.5 if step is None else float(step)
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
        self.input_setpoint = _as_vector(
            np.zeros(nu) if input_setpoint is None else input_setpoint, nu, "input_setpoint")
        self.stage_weight = _as_weight(stage_weight, nx, "stage_weight")
        self.input_weight = _as_weight(input_weight, nu, "input_weight")
        self.move_weight = _as_weight(move_weight, nu, "move_weight")
        if discretization not in ("euler", "rk4"):
            raise ValueError(
                f"`discretization` must be 'euler' or 'rk4'; got {discretization!r}."
            )
        self.discretization = discretization
        self.substeps = _positive_int(substeps, "substeps")
        self.previous_input = bool(previous_input)
        if soft_penalty is None:
            self.soft_penalty = None
        else:
            w = _as_vector(soft_penalty, nx, "soft_penalty")
            if (w <= 0).any():
                raise ValueError(
                    f"`soft_penalty` must be positive (None for hard state bounds); got {w.tolist()}."
                )
            self.soft_penalty = w
        self.state_scale = _as_scale(state_scale, nx, "state_scale")
        self.input_scale = _as_scale(input_scale, nu, "input_scale")
        if isinstance(terminal_weight, str):
            if terminal_weight != "dare":
                raise ValueError(
                    f"`terminal_weight` must be a weight or 'dare'; got {terminal_weight!r}."
                )
            self.terminal_matrix = self._dare()
            self.terminal_weight = self.terminal_matrix - self.stage_weight
        else:
            self.terminal_weight = _as_weight(terminal_weight, nx, "terminal_weight")
            self.terminal_matrix = self.stage_weight + self.terminal_weight
        self.warm_start = bool(warm_start)
        self.ipopt_options = dict(ipopt_options or {})
        self.n_law_inputs = nx + (nu if self.previous_input else 0)
        self._token = uuid.uuid4().hex  # identifies copies of this controller in workers
        self._dual_warm_start = True
        self._solver = None
        self._solver_warm = None
        self._last = None
        self._build_spec()

    # ------------------------------------------------------------ construction
    def model_step(self):
        """The model of one move, ``F(x, u) -> x+``, as a CasADi function.

        Returns
        -------
        F : casadi.Function
            :meth:`NonlinearSystem.discretize` with this controller's step,
            scheme and substeps.

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> F = isothermal_cstr().controller.model_step()
        >>> round(float(F([0.6], [54.0])), 12)     # the steady state stays
        0.6
        """
        return self.system.discretize(
            None if self.system.is_discrete else self.step,
            method=self.discretization, substeps=self.substeps)

    def linearization(self):
        """``(A, B)`` of the one-move model at ``(setpoint, input_setpoint)``.

        Returns
        -------
        A : ndarray of shape (n_states, n_states)
        B : ndarray of shape (n_states, n_inputs)

        Examples
        --------
        >>> from sktree_symbolic.mpc import double_integrator
        >>> A, B = double_integrator().controller.linearization()
        >>> A.tolist(), B.ravel().tolist()
        ([[1.0, 1.0], [0.0, 1.0]], [1.0, 0.5])
        """
        F = self.model_step()
        x = ca.SX.sym("x", self.system.n_states)
        u = ca.SX.sym("u", self.system.n_inputs)
        jac = ca.Function("linearization", [x, u], [ca.jacobian(F(x, u), x), ca.jacobian(F(x, u), u)])
        A, B = jac(self.setpoint, self.input_setpoint)
        return np.asarray(A, dtype=float), np.asarray(B, dtype=float)

    def lqr_gain(self):
        """Gain ``K`` of the LQR of the linearisation, ``u = u_sp - K (x - x_sp)``.

        Returns
        -------
        K : ndarray of shape (n_inputs, n_states)
            ``(R + B' P B)^{-1} B' P A`` with ``P`` the DARE solution.

        Examples
        --------
        >>> from sktree_symbolic.mpc import double_integrator
        >>> double_integrator().controller.lqr_gain().round(4)
        array([[0.5198, 0.94  ]])
        """
        from scipy.linalg import solve_discrete_are

        A, B = self.linearization()
        R = self._check_dare_weight()
        P = solve_discrete_are(A, B, self.stage_weight, R)
        return np.linalg.solve(R + B.T @ P @ B, B.T @ P @ A)

    def _check_dare_weight(self):
        R = self.input_weight
        if np.linalg.eigvalsh(R).min() <= 0:
            raise ValueError(
                "`terminal_weight='dare'` needs a positive definite `input_weight` (R); "
                f"got {R.tolist()}."
            )
        return R

    def _dare(self):
        from scipy.linalg import solve_discrete_are

        A, B = self.linearization()
        R = self._check_dare_weight()
        try:
            P = solve_discrete_are(A, B, self.stage_weight, R)
        except (ValueError, np.linalg.LinAlgError) as exc:
            raise ValueError(
                "`terminal_weight='dare'`: the Riccati equation of the model linearised at the "
                f"set point has no stabilising solution ({exc}); give a terminal weight instead."
            ) from exc
        return (P + P.T) / 2

    def _build_spec(self):
        sysm, T = self.system, self.horizon
        nx, nu = sysm.n_states, sysm.n_inputs
        N = T - 1
        self._nx_var = nx * N  # x_1..x_N
        self._nu_var = nu * N  # u_0..u_{N-1}
        soft = self.soft_penalty is not None
        self._ns_var = nx * N if soft else 0  # slacks s_1..s_N
        self.n_variables = self._nx_var + self._nu_var + self._ns_var
        xl, xu = sysm.state_bounds[:, 0], sysm.state_bounds[:, 1]
        ul, uu = sysm.input_bounds[:, 0], sysm.input_bounds[:, 1]
        sx, su = self.state_scale, self.input_scale
        if soft:
            # the bounds move into the rows x_t + s_t >= x_lb, x_t - s_t <= x_ub
            xlb, xub = np.full(nx, -np.inf), np.full(nx, np.inf)
        else:
            xlb, xub = xl / sx, xu / sx
        self._lbw = np.concatenate([np.tile(xlb, N), np.tile(ul / su, N), np.zeros(self._ns_var)])
        self._ubw = np.concatenate([np.tile(xub, N), np.tile(uu / su, N), np.full(self._ns_var, np.inf)])
        rate = sysm.input_rate_bound
        n_moves = N if self.previous_input else N - 1
        n_rate = nu * n_moves if rate is not None else 0
        ndyn = nx * N
        lbg = [np.zeros(ndyn)]
        ubg = [np.zeros(ndyn)]
        if n_rate:
            move = np.tile(self.step * rate, n_moves)
            lbg.append(-move)
            ubg.append(move)
        if soft:
            lbg += [np.tile(xl, N), np.full(ndyn, -np.inf)]
            ubg += [np.full(ndyn, np.inf), np.tile(xu, N)]
        self._lbg = np.concatenate(lbg)
        self._ubg = np.concatenate(ubg)
        # cold guess for the inputs: middle of the bounds (0 if unbounded)
        mid = np.where(np.isfinite(ul) & np.isfinite(uu), 0.5 * (ul + uu), np.clip(0.0, ul, uu))
        self._u_guess = np.tile(mid, N)
        self._x_guess = np.tile(np.clip(self.setpoint, xl, xu), N)

    def _build(self):
        sysm, T = self.system, self.horizon
        nx, nu = sysm.n_states, sysm.n_inputs
        N = T - 1
        F = self.model_step()
        x0 = ca.SX.sym("x0", nx)
        up = ca.SX.sym("u_prev", nu)
        Xs = ca.SX.sym("X", nx, N)
        Us = ca.SX.sym("U", nu, N)
        X = ca.diag(ca.DM(self.state_scale)) @ Xs
        U = ca.diag(ca.DM(self.input_scale)) @ Us
        Q = ca.DM(self.stage_weight)
        P = ca.DM(self.terminal_matrix)
        R = ca.DM(self.input_weight)
        S = ca.DM(self.move_weight)
        xsp = ca.DM(self.setpoint)
        usp = ca.DM(self.input_setpoint)

        xs = [x0] + [X[:, t] for t in range(N)]
        J = 0
        for t in range(N):
            e = xs[t] - xsp
            J += ca.mtimes([e.T, Q, e])
        eT = xs[-1] - xsp
        J += ca.mtimes([eT.T, P, eT])
        if np.any(self.input_weight):
            for t in range(N):
                d = U[:, t] - usp
                J += ca.mtimes([d.T, R, d])
        g_dyn = [xs[t + 1] - F(xs[t], U[:, t]) for t in range(N)]
        moves = [U[:, t + 1] - U[:, t] for t in range(N - 1)]
        if self.previous_input:
            moves = [U[:, 0] - up] + moves
        if np.any(self.move_weight):
            for d in moves:
                J += ca.mtimes([d.T, S, d])
        g = g_dyn + (moves if self.system.input_rate_bound is not None else [])
        w = [ca.vec(Xs), ca.vec(Us)]
        if self.soft_penalty is not None:
            Sl = ca.SX.sym("S", nx, N)
            J += ca.sum1(ca.vec(ca.DM(np.tile(self.soft_penalty, N)) * ca.vec(Sl)))
            g += [ca.vec(X + Sl), ca.vec(X - Sl)]
            w.append(ca.vec(Sl))
        p = ca.vertcat(x0, up) if self.previous_input else x0
        nlp = {"x": ca.vertcat(*w), "p": p, "f": J, "g": ca.vertcat(*g)}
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
            The predicted states ``x_1..x_N`` at the set point (clipped to
            the state bounds), the inputs at the middle of their bounds
            (0 clipped to the bounds for an unbounded input) and the slacks
            of soft constraints at 0, in the units of the model. The same for
            every ``x0``, so cold solves are reproducible (why this guess:
            :ref:`imitate`, Notes).

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> isothermal_cstr().controller.cold_guess([0.7])[:3]
        array([0.6, 0.6, 0.6])
        """
        return np.concatenate([self._x_guess, self._u_guess, np.zeros(self._ns_var)])

    def _scale_vector(self):
        N = self.horizon - 1
        return np.concatenate([np.tile(self.state_scale, N), np.tile(self.input_scale, N),
                               np.ones(self._ns_var)])

    def _check_u_prev(self, u_prev):
        if not self.previous_input:
            if u_prev is not None:
                raise ValueError(
                    "`u_prev` was given but this MPC has previous_input=False; build it with "
                    "previous_input=True to penalise the move from the last input."
                )
            return None
        if u_prev is None:
            raise ValueError(
                "`u_prev` is required: this MPC has previous_input=True, so its law is a function "
                "of the state and the last applied input, controller(x, u_prev)."
            )
        nu = self.system.n_inputs
        try:
            arr = np.asarray(u_prev, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"`u_prev` must be numeric; got {u_prev!r}.") from exc
        if arr.shape != (nu,) or not np.isfinite(arr).all():
            raise ValueError(
                f"`u_prev` must be {nu} finite number(s), one per input "
                f"({', '.join(self.system.input_names)}); got {np.asarray(u_prev).tolist()}."
            )
        return arr

    def _check_x0(self, x0):
        # soft state constraints label states outside the bounds too
        return self.system.check_state(x0, "x0", check_bounds=self.soft_penalty is None)

    def check_states(self, states):
        """Validate states to label: the law's arguments, one per row.

        Parameters
        ----------
        states : array-like of shape (n_samples, n_law_inputs)
            States (with ``previous_input=True`` each row is the state
            followed by the last applied input ``u_prev``). A 1-D array is
            accepted for a law of one argument.

        Returns
        -------
        X : ndarray of shape (n_samples, n_law_inputs)
            The states as floats.

        Raises
        ------
        ValueError
            If the states are not numeric, of the wrong shape, not finite,
            outside hard state bounds or (``u_prev``) outside the input
            bounds; the message names the first such row.

        Examples
        --------
        >>> from sktree_symbolic.mpc import double_integrator
        >>> double_integrator().controller.check_states([[0.0, 1.0]]).shape
        (1, 2)
        """
        system = self.system
        n = self.n_law_inputs
        what = "n_states" if n == system.n_states else "n_states + n_inputs (state, then u_prev)"
        try:
            X = np.array(states, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"`states` must be a numeric array of shape (n_samples, {what}).") from exc
        if X.ndim == 1 and n == 1:
            X = X.reshape(-1, 1)
        if X.ndim != 2 or X.shape[1] != n or X.shape[0] == 0:
            raise ValueError(
                f"`states` must have shape (n_samples, {n}) for {system.name!r} ({what}); "
                f"got shape {X.shape}."
            )
        bad = np.flatnonzero(~np.isfinite(X).all(axis=1))
        if bad.size:
            raise ValueError(f"`states` must be finite; row {int(bad[0])} is {X[bad[0]].tolist()}.")
        boxes = []
        if self.soft_penalty is None:
            boxes.append(("state bounds", slice(0, system.n_states), system.state_bounds))
        if self.previous_input:
            boxes.append(("input bounds (u_prev)", slice(system.n_states, n), system.input_bounds))
        for label, cols, box in boxes:
            lo, hi = box[:, 0], box[:, 1]
            bad = np.flatnonzero(((X[:, cols] < lo) | (X[:, cols] > hi)).any(axis=1))
            if bad.size:
                raise ValueError(
                    f"`states` has {bad.size} row(s) outside the {label} "
                    f"{box.tolist()} of {system.name!r}; the first is row "
                    f"{int(bad[0])}: {X[bad[0]].tolist()}. Sample inside the bounds, e.g. "
                    "with grid_states(system.state_bounds, n)."
                )
        return X

    def solve(self, x0, u_prev=None, *, warm_start=None):
        """Solve the MPC problem from the state ``x0``.

        Parameters
        ----------
        x0 : float or array-like of shape (n_states,)
            Current state; must lie inside ``system.state_bounds`` unless
            the state constraints are soft.
        u_prev : array-like of shape (n_inputs,), default=None
            Last applied input; required with ``previous_input=True`` and
            refused otherwise.
        warm_start : bool, default=None
            Start from the previous solution; ``None`` uses the controller's
            ``warm_start``. Ignored for the first solve.

        Returns
        -------
        result : MPCResult
            First move, predicted trajectory, IPOPT status, iterations,
            solve time and the largest predicted bound violation. A failed
            solve is returned with ``success=False``; it is not raised.

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> res = isothermal_cstr().controller.solve([0.85])
        >>> res.u0                     # saturated at the upper bound on F
        array([75.])
        """
        x0 = self._check_x0(x0)
        u_prev = self._check_u_prev(u_prev)
        warm = self.warm_start if warm_start is None else bool(warm_start)
        result, raw = self._solve_from(x0, self._last if warm else None, u_prev)
        if result.success:
            self._last = raw
        return result

    def _solve_from(self, x0, start, u_prev=None):
        """Solve from the primal-dual point ``start`` (cold if None); retry cold on failure."""
        if start is not None:
            result, raw = self._solve(x0, start, u_prev)
            if result.success:
                return result, raw
            retry, raw = self._solve(x0, None, u_prev)
            # report the total time spent on this state
            result = replace(retry, solve_time=retry.solve_time + result.solve_time)
            return result, raw
        return self._solve(x0, None, u_prev)

    def _solve(self, x0, start, u_prev=None):
        solver = self._get_solver(start is not None)
        kwargs = {
            "p": x0 if u_prev is None else np.concatenate([x0, u_prev]),
            "lbx": self._lbw,
            "ubx": self._ubw,
            "lbg": self._lbg,
            "ubg": self._ubg,
        }
        if start is None:
            kwargs["x0"] = self.cold_guess(x0) / self._scale_vector()
        else:
            kwargs["x0"], kwargs["lam_x0"], kwargs["lam_g0"] = start
        t0 = time.perf_counter()
        sol = solver(**kwargs)
        elapsed = time.perf_counter() - t0
        stats = solver.stats()
        ws = np.asarray(sol["x"]).ravel()
        w = ws * self._scale_vector()
        nx, nu, N = self.system.n_states, self.system.n_inputs, self.horizon - 1
        X = np.vstack([x0, w[: self._nx_var].reshape(N, nx)])
        # IPOPT relaxes bounds by ~1e-8 relative (bound_relax_factor): clip the
        # moves back so that saturated labels sit exactly on the input bounds.
        U = np.clip(
            w[self._nx_var : self._nx_var + self._nu_var].reshape(N, nu),
            self.system.input_bounds[:, 0],
            self.system.input_bounds[:, 1],
        )
        success = bool(stats.get("success", False)) and bool(np.isfinite(w).all())
        excess = _bound_excess(X[1:], self.system.state_bounds)
        violation = float(excess.max(initial=0.0))
        result = MPCResult(
            u0=U[0].copy(),
            x=X,
            u=U,
            objective=float(sol["f"]),
            status=str(stats.get("return_status", "unknown")),
            success=success,
            iterations=int(stats.get("iter_count", -1)),
            solve_time=elapsed,
            violation=violation,
            constraint_status=_constraint_status(success, excess, self.system.state_bounds),
        )
        raw = (ws, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel())
        return result, raw

    def __call__(self, x, u_prev=None):
        """Return the first move of the MPC solution at ``x``.

        Parameters
        ----------
        x : float or array-like of shape (n_states,)
            Current state.
        u_prev : array-like of shape (n_inputs,), default=None
            Last applied input, with ``previous_input=True``.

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
        res = self.solve(x, u_prev)
        if not res.success:
            raise MPCSolveError(
                f"IPOPT failed at x = {np.asarray(x, dtype=float).ravel().tolist()} "
                f"with status {res.status!r} after {res.iterations} iterations.",
                res,
            )
        return res.u0

    def stage_cost(self, x, u, u_prev=None):
        """The MPC's stage cost ``l(x, u)`` at one sample, for closed-loop costs.

        ``(x - x_sp)' Q (x - x_sp) + (u - u_sp)' R (u - u_sp)``, plus
        ``(u - u_prev)' S (u - u_prev)`` when ``u_prev`` is given and the
        controller has ``previous_input=True``. The soft-constraint penalty is
        not part of it (violations are counted separately).

        Parameters
        ----------
        x : array-like of shape (n_states,)
        u : array-like of shape (n_inputs,)
        u_prev : array-like of shape (n_inputs,), default=None

        Returns
        -------
        cost : float

        Examples
        --------
        >>> from sktree_symbolic.mpc import double_integrator
        >>> double_integrator().controller.stage_cost([1.0, 2.0], [0.5])
        5.25
        """
        e = np.asarray(x, dtype=float).ravel() - self.setpoint
        d = np.asarray(u, dtype=float).ravel() - self.input_setpoint
        cost = e @ self.stage_weight @ e + d @ self.input_weight @ d
        if u_prev is not None and self.previous_input:
            m = np.asarray(u, dtype=float).ravel() - np.asarray(u_prev, dtype=float).ravel()
            cost += m @ self.move_weight @ m
        return float(cost)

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

    def tightened(self, state_margin):
        """A copy whose state constraints are tightened by ``state_margin``.

        A learned law is within some error of the MPC it imitates, so where the
        MPC drives a state onto its bound (the Van de Vusse reactor holds
        ``T_R`` at 140 degC) the law crosses it by about that error. Labels
        from an MPC whose bounds sit ``state_margin`` inside the true ones give
        the law that margin; this is the constraint tightening of robust
        approximate MPC (Hertneck, Koehler, Trimpe and Allgoewer, "Learning an
        approximate model predictive controller with guarantees", 2018). The
        plant, the cost and every other setting are this controller's; only
        the constraints the NLP sees change.

        Parameters
        ----------
        state_margin : float or array-like of shape (n_states,)
            Nonnegative, in each state's units; each finite bound moves inward
            by it (infinite bounds stay).

        Returns
        -------
        controller : NonlinearMPC
            A new controller (its own solver, built on first use).

        Raises
        ------
        ValueError
            If a margin is negative or not finite, or leaves a state's lower
            bound above its upper one.

        Examples
        --------
        >>> from sktree_symbolic.mpc import van_de_vusse_cstr
        >>> mpc = van_de_vusse_cstr().controller
        >>> mpc.tightened([0, 0, 0.2, 0]).system.state_bounds[2].tolist()
        [50.2, 139.8]
        """
        import copy

        nx = self.system.n_states
        margin = np.asarray(state_margin, dtype=float)
        if margin.ndim == 0:
            margin = np.full(nx, float(margin))
        if margin.shape != (nx,) or not np.all(np.isfinite(margin)) or np.any(margin < 0):
            raise ValueError(
                f"`state_margin` must be a nonnegative finite number or {nx} of them (one per state); "
                f"got {state_margin!r}."
            )
        bounds = self.system.state_bounds.astype(float).copy()
        bounds[:, 0] += np.where(np.isfinite(bounds[:, 0]), margin, 0.0)
        bounds[:, 1] -= np.where(np.isfinite(bounds[:, 1]), margin, 0.0)
        if np.any(bounds[:, 0] > bounds[:, 1]):
            bad = int(np.flatnonzero(bounds[:, 0] > bounds[:, 1])[0])
            raise ValueError(
                f"`state_margin` {margin[bad]} closes the bounds "
                f"{self.system.state_bounds[bad].tolist()} of state {self.system.state_names[bad]!r}."
            )
        system = copy.copy(self.system)
        system.state_bounds = bounds
        return self._rebuilt(system=system)

    def with_horizon(self, horizon):
        """A copy with another horizon: ``horizon`` points (``horizon - 1`` moves), the same model,
        cost, terminal weight, bounds and solver options.

        A longer horizon sees further than the MPC itself: e.g. the first plan of
        :class:`~sktree_symbolic.mpc.SafetyAugmentedPolicy` (``plan_steps``), where the 1-s
        plan of the quadcopter's MPC ends moving towards a bound.

        Parameters
        ----------
        horizon : int
            Points of the new horizon, ``x0`` included (>= 2).

        Returns
        -------
        controller : NonlinearMPC
            A new controller (its own solver, built on first use).

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> isothermal_cstr().controller.with_horizon(30).horizon
        30
        """
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 2:
            raise ValueError(f"`horizon` must be an integer >= 2 (points, x0 included); got {horizon!r}.")
        return self._rebuilt(horizon=int(horizon))

    def _rebuilt(self, **changes):
        """A copy with the attributes ``changes`` and no solver (it is built on first use for
        the changed problem), under a new token."""
        import copy

        new = copy.copy(self)
        new.__setstate__(self.__getstate__())
        for name, value in changes.items():
            setattr(new, name, value)
        new._build_spec()
        new._token = uuid.uuid4().hex
        return new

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
