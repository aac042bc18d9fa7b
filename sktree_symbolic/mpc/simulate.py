"""Closed-loop simulation of a policy on the plant, and closed-loop metrics."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from .controller import MPCSolveError, NonlinearMPC, _bound_excess, _violation_tolerance
from .system import NonlinearSystem, _positive_finite, _positive_int

__all__ = [
    "ClosedLoopResult",
    "PolicyError",
    "simulate_closed_loop",
    "ClosedLoopEvaluation",
    "evaluate_closed_loop",
    "closed_loop_loss",
    "concatenate_evaluations",
    "continuous_excess",
    "continuous_max_violation",
]


class PolicyError(RuntimeError):
    """A policy raised inside :func:`simulate_closed_loop`.

    The message names the step, the time and the state; the policy's own
    exception is chained as ``__cause__``.

    Attributes
    ----------
    step : int
        Index ``k`` of the sampling instant.
    t : float
        Time ``t_k``.
    state : ndarray
        The argument the policy was called with.
    """

    def __init__(self, message, step, t, state):
        super().__init__(message)
        self.step = step
        self.t = t
        self.state = state


@dataclass(frozen=True)
class ClosedLoopResult:
    """Trajectory of a closed-loop simulation and its metrics.

    Parameters
    ----------
    t : ndarray of shape (n_steps + 1,)
        Sampling times ``t_k = k * dt``, the start included.
    x : ndarray of shape (n_steps + 1, n_states)
        Plant state at each sampling time, ``x[0] = x0``.
    u : ndarray of shape (n_steps, n_inputs)
        Control action held on ``[t_k, t_{k+1})`` (after clipping to the
        input bounds).
    action_time : ndarray of shape (n_steps,)
        Seconds the policy took to compute each action
        (``time.perf_counter``; for an MPC, the IPOPT solve plus overhead).
    setpoint : ndarray of shape (n_states,) or None
        Reference used for ``iae`` and the settling time.
    iae : float
        Integral absolute error ``sum_{k=1..n_steps} sum_i |x_k,i - x_sp,i|``:
        a sum over the sampling instants *after* the start (``x_0`` does not
        depend on the policy), over all states, without a ``dt`` factor.
        Multiply by ``dt`` for a time integral. ``nan`` without a set point.
    stage_costs : ndarray of shape (n_steps,)
        ``l(x_k, u_k)`` of the ``cost`` given to :func:`simulate_closed_loop`
        (``nan`` without one).
    state_violation : ndarray of shape (n_steps + 1, n_states)
        How far each state lies outside ``system.state_bounds`` at each
        sampling time (0 inside).
    u_prev0 : ndarray of shape (n_inputs,) or None
        Input applied before the start, for laws of ``(x, u_prev)``.
    bounds_tolerance : ndarray of shape (n_states,)
        Excess above which a sample counts as a violation (1e-6 of each
        bound's range).

    Examples
    --------
    >>> from sktree_symbolic.mpc import isothermal_cstr, simulate_closed_loop
    >>> case = isothermal_cstr()
    >>> sim = simulate_closed_loop(case.system, lambda x: [54.0], [0.6], dt=0.1, t_final=1.0)
    >>> sim.x.shape, sim.u.shape, round(sim.iae, 8)
    ((11, 1), (10, 1), 0.0)
    """

    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    action_time: np.ndarray
    setpoint: np.ndarray | None
    iae: float
    stage_costs: np.ndarray | None = None
    state_violation: np.ndarray | None = None
    u_prev0: np.ndarray | None = None
    bounds_tolerance: np.ndarray | None = field(default=None, repr=False)

    @property
    def n_steps(self):
        """Number of control actions."""
        return self.u.shape[0]

    @property
    def cost(self):
        """Closed-loop cost ``J = sum_{k=0..n_steps-1} l(x_k, u_k)`` (``nan`` without a cost)."""
        return float("nan") if self.stage_costs is None else float(np.sum(self.stage_costs))

    @property
    def n_violations(self):
        """Number of sampling times ``k >= 1`` at which some state is outside its bounds."""
        if self.state_violation is None:
            return 0
        return int((self.state_violation[1:] > self.bounds_tolerance).any(axis=1).sum())

    @property
    def max_violation(self):
        """Largest amount by which a state left its bounds (0 if never)."""
        if self.state_violation is None:
            return 0.0
        return float(self.state_violation[1:].max(initial=0.0))

    def settling_time(self, band, states=None):
        """First sampling time from which the states stay within ``band`` of the set point.

        Parameters
        ----------
        band : float or array-like of shape (n_states,)
            Half-width of the band for each state (``inf`` ignores a state).
        states : sequence of int, default=None
            Only these states (default: all).

        Returns
        -------
        t_settle : float
            The smallest ``t_k`` such that ``|x_j,i - x_sp,i| <= band_i``
            for every ``j >= k`` and every state considered; ``inf`` if the
            last sample is outside the band.

        Examples
        --------
        >>> from sktree_symbolic.mpc import NonlinearSystem, simulate_closed_loop
        >>> sys = NonlinearSystem(lambda x, u: [u[0]], [(-5, 5)], [(-1, 1)], setpoint=0.0,
        ...                       sampling_period=1.0)
        >>> sim = simulate_closed_loop(sys, lambda x: [-0.5 * x[0]], [1.0], dt=1.0, t_final=6.0)
        >>> sim.settling_time(0.1)          # 1, 0.5, 0.25, 0.125, 0.0625: inside from t = 4
        4.0
        """
        if self.setpoint is None:
            raise ValueError("`settling_time` needs a set point; simulate with setpoint=...")
        err = np.abs(self.x - self.setpoint)
        band = np.broadcast_to(np.asarray(band, dtype=float), (self.x.shape[1],))
        if states is not None:
            err, band = err[:, list(states)], band[list(states)]
        inside = (err <= band).all(axis=1)
        if not inside[-1]:
            return float("inf")
        outside = np.flatnonzero(~inside)
        k = 0 if outside.size == 0 else int(outside[-1]) + 1
        return float(self.t[k])


def _policy_function(policy, system):
    """Return ``(fun, kind)`` with ``fun(z) -> raw action``."""
    if isinstance(policy, NonlinearMPC):
        if (policy.system.n_states, policy.system.n_inputs) != (system.n_states, system.n_inputs):
            raise ValueError(
                f"`policy` is an MPC for {policy.system.n_states} states and "
                f"{policy.system.n_inputs} inputs but `system` has {system.n_states} "
                f"states and {system.n_inputs} inputs."
            )
        return policy, "mpc"
    if hasattr(policy, "predict") and callable(policy.predict):
        return (lambda z: policy.predict(z.reshape(1, -1))), "estimator"
    if callable(policy):
        return policy, "callable"
    raise TypeError(
        "`policy` must be a NonlinearMPC, an estimator with `.predict(X)` or a "
        f"callable x -> u; got {type(policy).__name__}."
    )


def _where(t, x):
    return f"at t = {t:.6g} (state x = {np.asarray(x).tolist()})"


def _cost_function(cost):
    if cost is None:
        return None
    if isinstance(cost, NonlinearMPC):
        return cost.stage_cost
    if callable(cost):
        return cost
    raise TypeError(
        "`cost` must be a NonlinearMPC (its stage cost), a callable l(x, u, u_prev) -> float "
        f"or None; got {type(cost).__name__}."
    )


# solve_ivp's methods by name (an OdeSolver subclass is accepted too)
_IVP_METHODS = ("RK45", "RK23", "DOP853", "Radau", "BDF", "LSODA")


def _check_method(method, name="method"):
    from scipy.integrate import OdeSolver

    if isinstance(method, type) and issubclass(method, OdeSolver):
        return method
    if not (isinstance(method, str) and method in _IVP_METHODS):
        raise ValueError(f"`{name}` must be one of {list(_IVP_METHODS)} (an integration method of "
                         f"scipy's solve_ivp) or an OdeSolver subclass; got {method!r}.")
    return method


def _time_grid(system, dt, t_final, dt_name="dt"):
    """``(dt, t_final, n_steps)``: the number of sampling periods ``dt`` in ``t_final``."""
    dt, t_final = _positive_finite(dt, dt_name), _positive_finite(t_final, "t_final")
    if system.is_discrete and not np.isclose(dt, system.sampling_period, rtol=1e-12, atol=0):
        raise ValueError(
            f"`{dt_name}` ({dt}) must equal the sampling period {system.sampling_period} of the "
            f"discrete-time plant {system.name!r}."
        )
    n_steps = int(round(t_final / dt))
    if n_steps < 1 or abs(n_steps * dt - t_final) > 1e-9 * max(1.0, t_final):
        raise ValueError(
            f"`t_final` ({t_final}) must be a positive whole multiple of `{dt_name}` ({dt})."
        )
    return dt, t_final, n_steps


def _check_u_prev0(u_prev0, nu, name="u_prev0"):
    try:
        arr = np.asarray(u_prev0, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.shape != (nu,) or not np.isfinite(arr).all():
        shown = u_prev0 if arr is None else arr.tolist()
        raise ValueError(f"`{name}` must be {nu} finite number(s), one per input; got {shown!r}.")
    return arr


def simulate_closed_loop(
    system,
    policy,
    x0,
    dt,
    t_final,
    *,
    setpoint=None,
    u_prev0=None,
    cost=None,
    method="RK45",
    rtol=1e-8,
    atol=1e-10,
):
    """Simulate a policy in closed loop with the plant.

    At each sampling time ``t_k = k * dt`` the policy maps the measured state
    (and, for a law of ``(x, u_prev)``, the last applied input) to an
    action, which is clipped to the input bounds and held constant
    (zero-order hold) while :func:`scipy.integrate.solve_ivp` integrates the
    continuous dynamics ``dx/dt = f(x, u)`` to ``t_{k+1}``; a discrete-time
    plant takes one step ``x+ = f(x, u)``. The plant is the continuous
    system, not the MPC's discretised model.

    Parameters
    ----------
    system : NonlinearSystem
        The plant.
    policy : NonlinearMPC, estimator or callable
        The control law: a :class:`NonlinearMPC` (reset, then warm-started
        from one sample to the next), an estimator with ``.predict(X)``
        taking ``X`` of shape ``(1, n)`` (e.g. a fitted
        ``SymbolicTreeRegressor``), or any callable taking an array of shape
        ``(n,)``, where ``n = n_states``, or ``n_states + n_inputs`` (the
        state, then the last applied input) when ``u_prev0`` is given. It
        must return ``n_inputs`` finite numbers. A callable with a
        ``reset()`` method (a policy with memory, e.g.
        :class:`~sktree_symbolic.mpc.SafetyAugmentedPolicy`) is reset first.
    x0 : float or array-like of shape (n_states,)
        Initial state, inside ``system.state_bounds``.
    dt : float
        Sampling period, in the time unit of the dynamics (for a
        discrete-time plant, its ``sampling_period``).
    t_final : float
        Length of the simulation; must be a whole number of periods ``dt``.
    setpoint : float or array-like of shape (n_states,), default=None
        Reference for the IAE and the settling time. Defaults to the
        policy's ``setpoint`` (an MPC), then ``system.setpoint``.
    u_prev0 : array-like of shape (n_inputs,), default=None
        Input applied before ``t = 0``. Required for an MPC with
        ``previous_input=True``; for another policy, giving it makes the
        policy a law of ``(x, u_prev)``.
    cost : NonlinearMPC or callable, default=None
        Stage cost ``l(x_k, u_k)`` summed into ``result.cost``: an MPC
        (its :meth:`NonlinearMPC.stage_cost`, with the move from ``u_prev``
        when it has ``previous_input``) or a callable ``l(x, u, u_prev)``.
        Defaults to the policy when it is an MPC.
    method : str, default="RK45"
        Integration method of ``solve_ivp`` (``"Radau"`` for a stiff plant).
    rtol, atol : float, default=1e-8, 1e-10
        Tolerances of ``solve_ivp``.

    Returns
    -------
    result : ClosedLoopResult
        ``.t``, ``.x`` (start included), ``.u``, ``.action_time``, ``.iae``,
        ``.cost``, ``.n_violations``, ``.max_violation`` and
        ``.settling_time(band)``.

    Raises
    ------
    PolicyError
        If the policy raises; the message gives the step, time and state
        and the policy's exception is chained.
    MPCSolveError
        If the MPC's IPOPT solve fails; the message gives the time and state.
    ValueError
        If the policy returns the wrong number of actions or a non-finite
        one, or if the MPC receives a state outside its bounds.
    FloatingPointError
        If the dynamics become non-finite.

    Examples
    --------
    >>> from sktree_symbolic.mpc import isothermal_cstr, simulate_closed_loop
    >>> case = isothermal_cstr()
    >>> sim = simulate_closed_loop(case.system, case.controller, case.x0,
    ...                            dt=0.1, t_final=5.0)
    >>> bool(abs(sim.x[-1, 0] - 0.6) < 1e-3)
    True
    """
    from scipy.integrate import solve_ivp

    if not isinstance(system, NonlinearSystem):
        raise TypeError(f"`system` must be a NonlinearSystem; got {type(system).__name__}.")
    x = system.check_state(x0, "x0")
    dt, t_final, n_steps = _time_grid(system, dt, t_final)
    method = _check_method(method)
    rtol = _positive_finite(rtol, "rtol", "a tolerance of solve_ivp")
    atol = _positive_finite(atol, "atol", "a tolerance of solve_ivp")
    fun, kind = _policy_function(policy, system)
    nx, nu = system.n_states, system.n_inputs
    if kind == "mpc" and policy.previous_input and u_prev0 is None:
        raise ValueError(
            "`u_prev0` is required: the MPC has previous_input=True, so it needs the input "
            "applied before the start."
        )
    if kind == "mpc" and not policy.previous_input and u_prev0 is not None:
        raise ValueError(
            "`u_prev0` was given but the MPC has previous_input=False; leave it out."
        )
    if u_prev0 is not None:
        u_prev0 = _check_u_prev0(u_prev0, nu)
    stage = _cost_function(policy if cost is None and kind == "mpc" else cost)
    if setpoint is None:
        setpoint = getattr(policy, "setpoint", None) if kind == "mpc" else None
        if setpoint is None:
            setpoint = system.setpoint
    if setpoint is not None:
        setpoint = system.check_state(setpoint, "setpoint", check_bounds=False)
    if kind == "mpc":
        policy.reset()
        policy._get_solver(False)  # build before timing the first action
    elif kind == "callable" and callable(getattr(policy, "reset", None)):
        policy.reset()  # a policy with memory starts each run afresh

    lo, hi = system.input_bounds[:, 0], system.input_bounds[:, 1]
    t = dt * np.arange(n_steps + 1)
    X = np.empty((n_steps + 1, nx))
    U = np.empty((n_steps, nu))
    costs = np.full(n_steps, np.nan)
    action_time = np.empty(n_steps)
    X[0] = x
    u_prev = None if u_prev0 is None else u_prev0.copy()
    for k in range(n_steps):
        tk = t[k]
        start = time.perf_counter()
        if kind == "mpc":
            try:
                res = policy.solve(x, u_prev)
            except ValueError as exc:
                raise ValueError(f"The MPC could not be called {_where(tk, x)}: {exc}") from exc
            if not res.success:
                raise MPCSolveError(
                    f"IPOPT failed in the closed loop {_where(tk, x)} with status "
                    f"{res.status!r} after {res.iterations} iterations.",
                    res,
                )
            raw = res.u0
        else:
            z = x.copy() if u_prev is None else np.concatenate([x, u_prev])
            try:
                raw = fun(z)
            except Exception as exc:
                what = "state" if u_prev is None else "state and previous input"
                raise PolicyError(
                    f"The policy raised {type(exc).__name__} at step {k}, t = {tk:.6g} "
                    f"({what} {z.tolist()}): {exc}",
                    k, float(tk), z,
                ) from exc
        try:
            a = np.asarray(raw, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(
                f"`policy` returned a non-numeric action {raw!r} {_where(tk, x)}."
            ) from exc
        if a.size != nu:
            raise ValueError(
                f"`policy` returned an action of shape {a.shape} {_where(tk, x)}; "
                f"expected {nu} value(s), shape ({nu},), one per input "
                f"({', '.join(system.input_names)})."
            )
        a = a.reshape(nu)
        if not np.isfinite(a).all():
            raise ValueError(
                f"`policy` returned a non-finite action {a.tolist()} {_where(tk, x)}."
            )
        a = np.clip(a, lo, hi)
        action_time[k] = time.perf_counter() - start
        U[k] = a
        if stage is not None:
            costs[k] = stage(x, a, u_prev)

        if system.is_discrete:
            try:
                x = system.evaluate(x, a)
            except FloatingPointError as exc:
                raise FloatingPointError(
                    f"The plant step failed {_where(tk, x)} with u = {a.tolist()}: {exc}"
                ) from exc
        else:
            def rhs(_t, s, a=a):
                return system.evaluate(s, a)

            try:
                sol = solve_ivp(rhs, (tk, t[k + 1]), x, method=method, rtol=rtol, atol=atol)
            except FloatingPointError as exc:
                raise FloatingPointError(
                    f"Integration of the plant failed on [{tk:.6g}, {t[k + 1]:.6g}] starting "
                    f"{_where(tk, x)}: {exc}"
                ) from exc
            if not sol.success:
                raise RuntimeError(
                    f"solve_ivp failed on [{tk:.6g}, {t[k + 1]:.6g}] starting "
                    f"{_where(tk, x)} with u = {a.tolist()}: {sol.message}"
                )
            x = sol.y[:, -1].copy()
        if not np.isfinite(x).all():
            raise FloatingPointError(
                f"The plant state became non-finite at t = {t[k + 1]:.6g}: {x.tolist()}."
            )
        X[k + 1] = x
        if u_prev is not None:
            u_prev = a.copy()
    iae = float(np.abs(X[1:] - setpoint).sum()) if setpoint is not None else float("nan")
    return ClosedLoopResult(
        t=t, x=X, u=U, action_time=action_time, setpoint=setpoint, iae=iae,
        stage_costs=None if stage is None else costs,
        state_violation=_bound_excess(X, system.state_bounds),
        u_prev0=u_prev0,
        bounds_tolerance=_violation_tolerance(system.state_bounds),
    )


# ------------------------------------------------------------ many initial states
@dataclass(frozen=True)
class ClosedLoopEvaluation:
    """A policy's closed loops from a set of initial states.

    Parameters
    ----------
    initial_states : ndarray of shape (n_runs, n_states)
        The initial states, in the order given.
    results : list of ClosedLoopResult or None
        One simulation per initial state; ``None`` where it raised.
    errors : list of str or None
        The error message of each failed run (``None`` where it ran).
    settle_band : ndarray of shape (n_states,) or None
        Band used for :attr:`settling_time`.

    Examples
    --------
    >>> from sktree_symbolic.mpc import double_integrator, evaluate_closed_loop
    >>> case = double_integrator()
    >>> ev = evaluate_closed_loop(case, lambda x: [0.0], [[0.0, 0.0], [1.0, 0.0]], n_steps=3)
    >>> ev.cost.tolist()          # x stays at 0 / x1 stays at 1: three stage costs of 1
    [0.0, 3.0]
    """

    initial_states: np.ndarray
    results: list
    errors: list
    settle_band: np.ndarray | None = None

    def _metric(self, fun):
        return np.array([np.nan if r is None else fun(r) for r in self.results], dtype=float)

    @property
    def cost(self):
        """Closed-loop cost of each run (``nan`` where the run failed)."""
        return self._metric(lambda r: r.cost)

    @property
    def n_violations(self):
        """Number of samples outside the state bounds, per run."""
        return self._metric(lambda r: r.n_violations)

    @property
    def max_violation(self):
        """Largest state-bound excess of each run."""
        return self._metric(lambda r: r.max_violation)

    @property
    def settling_time(self):
        """Settling time of each run into ``settle_band`` (``inf`` if it never settles)."""
        if self.settle_band is None:
            return np.full(len(self.results), np.nan)
        return self._metric(lambda r: r.settling_time(self.settle_band))

    @property
    def action_time(self):
        """Mean seconds per control action of each run."""
        return self._metric(lambda r: float(np.mean(r.action_time)))

    @property
    def n_failed(self):
        """Number of runs that raised."""
        return sum(r is None for r in self.results)


def _check_initial_states(initial_states, n_states, name="initial_states"):
    """``initial_states`` as a finite float array of shape (n_runs >= 1, n_states).

    A 1-D array is one state, or ``n_runs`` states of a one-state system.
    """
    try:
        X0 = np.asarray(initial_states, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"`{name}` must be a numeric array of shape (n, {n_states}); got "
                         f"{initial_states!r}.") from None
    if X0.ndim <= 1:
        X0 = X0.reshape(-1, 1) if n_states == 1 else X0.reshape(1, -1)
    if X0.ndim != 2 or X0.shape[1] != n_states or X0.shape[0] < 1:
        raise ValueError(f"`{name}` must have shape (n, {n_states}), one state per row, n >= 1; got "
                         f"{X0.shape}.")
    bad = np.flatnonzero(~np.isfinite(X0).all(axis=1))
    if bad.size:
        raise ValueError(f"`{name}` must be finite; row {int(bad[0])} is {X0[bad[0]].tolist()} "
                         f"({bad.size} non-finite row(s) in all). Drop or replace those rows.")
    return X0


def _check_run(case, policy, n_steps):
    """Check what every closed loop of ``case`` shares; return the number of control actions.

    Done before any run, because :func:`evaluate_closed_loop` records a run's error as that
    run's failure: a bad argument would otherwise count every run, the MPC's too, as failed.
    """
    from .cases import CaseStudy

    if not isinstance(case, CaseStudy):
        raise TypeError(f"`case` must be a CaseStudy (e.g. double_integrator()); got {type(case).__name__}.")
    _policy_function(policy, case.system)
    if n_steps is None:
        if case.n_steps is None:
            raise ValueError(f"The case {case.name!r} has no `n_steps`; pass `n_steps` (control actions "
                             "per run).")
        n_steps = _positive_int(case.n_steps, "case.n_steps", "control actions per run")
    else:
        n_steps = _positive_int(n_steps, "n_steps", "control actions per run")
    if case.dt is None:
        raise ValueError(f"The case {case.name!r} has no sampling period `dt`; set `case.dt`.")
    _time_grid(case.system, case.dt, n_steps * case.dt, dt_name="case.dt")
    _check_method(case.sim_method, "case.sim_method")
    if case.u_prev0 is not None:
        _check_u_prev0(case.u_prev0, case.system.n_inputs, "case.u_prev0")
    return n_steps


def _one_run(case, policy, x0, n_steps, u_prev0, cost, method):
    try:
        return simulate_closed_loop(
            case.system, policy, x0, case.dt, n_steps * case.dt, u_prev0=u_prev0,
            cost=cost, method=method,
        ), None
    except (PolicyError, MPCSolveError, ValueError, FloatingPointError, RuntimeError) as exc:
        return None, f"{type(exc).__name__}: {exc}"


def evaluate_closed_loop(case, policy, initial_states, *, n_steps=None, cost=None, n_jobs=None):
    """Run a policy in closed loop from many initial states, in parallel.

    Parameters
    ----------
    case : CaseStudy
        Plant, MPC (whose stage cost is the default ``cost``), sampling
        period ``case.dt``, ``case.u_prev0`` for laws of ``(x, u_prev)``,
        ``case.sim_method`` and ``case.settle_band``.
    policy : NonlinearMPC, estimator or callable
        As in :func:`simulate_closed_loop`. It is pickled to the workers
        when ``n_jobs`` is not 1.
    initial_states : array-like of shape (n_runs, n_states)
        Initial states, finite (draw them with a seeded sampler, e.g.
        :func:`feasible_initial_states`). A 1-D array is one state (or, for
        a one-state system, one state per entry).
    n_steps : int, default=None
        Control actions per run, a positive integer; default ``case.n_steps``.
    cost : NonlinearMPC or callable, default=None
        Stage cost; default ``case.controller``.
    n_jobs : int, default=None
        joblib workers (``None``: 1 unless in a ``parallel_config``).

    Returns
    -------
    evaluation : ClosedLoopEvaluation
        Per-run results and metrics; a run that raises is recorded with its
        message, not raised.

    Raises
    ------
    ValueError
        Before any run, for what every run shares: a non-finite initial
        state (its row is named), ``n_steps`` not a positive integer, or a
        case without a valid ``dt``, ``sim_method`` or ``u_prev0``.
    TypeError
        If ``case`` is not a :class:`CaseStudy` or ``policy`` or ``cost``
        is of the wrong type.

    Examples
    --------
    >>> from sktree_symbolic.mpc import double_integrator, evaluate_closed_loop
    >>> case = double_integrator()
    >>> ev = evaluate_closed_loop(case, case.controller, [[1.0, 0.0]], n_steps=20)
    >>> ev.n_failed, int(ev.n_violations[0])
    (0, 0)
    """
    from joblib import Parallel, delayed

    n_steps = _check_run(case, policy, n_steps)
    X0 = _check_initial_states(initial_states, case.system.n_states)
    cost = case.controller if cost is None else cost
    _cost_function(cost)
    u_prev0 = case.u_prev0 if (case.u_prev0 is not None and (
        not isinstance(policy, NonlinearMPC) or policy.previous_input)) else None
    out = Parallel(n_jobs=n_jobs)(
        delayed(_one_run)(case, policy, x0, n_steps, u_prev0, cost, case.sim_method) for x0 in X0
    )
    return ClosedLoopEvaluation(
        initial_states=X0,
        results=[r for r, _ in out],
        errors=[e for _, e in out],
        settle_band=case.settle_band,
    )


def concatenate_evaluations(evaluations):
    """One :class:`ClosedLoopEvaluation` of the runs of ``evaluations``, in order.

    Examples
    --------
    >>> from sktree_symbolic.mpc import double_integrator, evaluate_closed_loop
    >>> from sktree_symbolic.mpc.simulate import concatenate_evaluations
    >>> case = double_integrator()
    >>> a = evaluate_closed_loop(case, lambda x: [0.0], [[0.0, 0.0]], n_steps=3)
    >>> b = evaluate_closed_loop(case, lambda x: [0.0], [[1.0, 0.0]], n_steps=3)
    >>> concatenate_evaluations([a, b]).cost.tolist()
    [0.0, 3.0]
    """
    evaluations = list(evaluations)
    if not evaluations:
        raise ValueError("`evaluations` must hold at least one ClosedLoopEvaluation.")
    bands = {None if e.settle_band is None else tuple(np.asarray(e.settle_band).tolist())
             for e in evaluations}
    if len(bands) > 1:
        raise ValueError(f"The evaluations have different settle bands {sorted(map(str, bands))}; "
                         "concatenate evaluations of one case.")
    return ClosedLoopEvaluation(
        initial_states=np.vstack([e.initial_states for e in evaluations]),
        results=[r for e in evaluations for r in e.results],
        errors=[m for e in evaluations for m in e.errors],
        settle_band=evaluations[0].settle_band,
    )


def continuous_excess(system, result, *, method="RK45", rtol=1e-8, atol=1e-10, n_grid=20):
    """How far each state leaves its bounds between the sampling instants of a closed loop.

    Each interval ``[t_k, t_{k+1}]`` is integrated again from ``x_k`` under the held action
    ``u_k`` (the same call as :func:`simulate_closed_loop`'s, with the integrator's dense
    output); the excess is evaluated on ``n_grid + 1`` points of the interval and, where a
    state's largest excess lies inside the interval, refined by a bounded scalar search on the
    dense output around the grid's maximum. The sampled excess (``result.state_violation``)
    misses a bound crossed and left again within one period, e.g. a position braked at full
    input towards a wall.

    Parameters
    ----------
    system : NonlinearSystem
        The plant of ``result``.
    result : ClosedLoopResult
        A closed loop of ``system`` (continuous-time).
    method, rtol, atol : str, float, float
        As given to :func:`simulate_closed_loop` (the defaults are its defaults).
    n_grid : int, default=20
        Grid intervals per sampling period.

    Returns
    -------
    excess : ndarray of shape (n_steps, n_states)
        ``excess[k, i]``: the largest excess of state ``i`` over ``[t_k, t_{k+1}]``, the two
        sampling instants included (0 inside the bounds).

    Raises
    ------
    ValueError
        If ``system`` is discrete-time (it has no trajectory between samples) or ``result``
        is not of its size.

    Examples
    --------
    A unit mass at ``x = 0.9`` moving at 0.5 towards its bound 1, braked by ``-1`` for one
    second: both samples (0.9 and 0.9) keep the bound, the trajectory peaks at 1.025 at
    ``t = 0.5``.

    >>> from sktree_symbolic.mpc import NonlinearSystem, simulate_closed_loop, continuous_excess
    >>> sys = NonlinearSystem(lambda x, u: [x[1], u[0]], [(-5, 1), (-5, 5)], [(-1, 1)])
    >>> sim = simulate_closed_loop(sys, lambda x: [-1.0], [0.9, 0.5], dt=1.0, t_final=1.0)
    >>> float(sim.state_violation[:, 0].max()), round(float(continuous_excess(sys, sim)[0, 0]), 9)
    (0.0, 0.025)
    """
    from scipy.integrate import solve_ivp
    from scipy.optimize import minimize_scalar

    if not isinstance(system, NonlinearSystem):
        raise TypeError(f"`system` must be a NonlinearSystem; got {type(system).__name__}.")
    if system.is_discrete:
        raise ValueError(f"{system.name!r} is discrete-time: it has no trajectory between its samples; "
                         "use `result.state_violation`.")
    if not isinstance(result, ClosedLoopResult) or result.x.shape[1] != system.n_states or \
            result.u.shape[1] != system.n_inputs:
        raise ValueError(f"`result` must be a ClosedLoopResult of {system.name!r} ({system.n_states} states, "
                         f"{system.n_inputs} inputs).")
    n_grid = _positive_int(n_grid, "n_grid", "grid intervals per sampling period")
    method = _check_method(method)
    bounds = system.state_bounds
    lo, hi = bounds[:, 0], bounds[:, 1]
    out = np.zeros((result.n_steps, system.n_states))
    for k in range(result.n_steps):
        a = result.u[k]
        t0, t1 = float(result.t[k]), float(result.t[k + 1])
        sol = solve_ivp(lambda _t, s, a=a: system.evaluate(s, a), (t0, t1), result.x[k], method=method,
                        rtol=rtol, atol=atol, dense_output=True)
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed again on [{t0:.6g}, {t1:.6g}]: {sol.message}")
        tg = np.linspace(t0, t1, n_grid + 1)
        E = _bound_excess(sol.sol(tg).T, bounds)  # (n_grid + 1, n_states)
        E[0] = np.maximum(E[0], _bound_excess(result.x[k], bounds)[0])
        E[-1] = np.maximum(E[-1], _bound_excess(result.x[k + 1], bounds)[0])
        best = E.max(axis=0)
        for i in np.flatnonzero(best > 0):
            j = int(np.argmax(E[:, i]))
            if 0 < j < n_grid:  # an interior maximum: the grid may straddle the peak
                side = hi[i] if sol.sol(tg[j])[i] > hi[i] else lo[i]
                sign = 1.0 if side == hi[i] else -1.0
                opt = minimize_scalar(lambda t, i=i, sign=sign, f=sol.sol: -sign * f(t)[i],
                                      bounds=(tg[j - 1], tg[j + 1]), method="bounded",
                                      options={"xatol": 1e-12 * max(1.0, abs(t1))})
                best[i] = max(best[i], sign * (-opt.fun) - sign * side)
        out[k] = best
    return out


def continuous_max_violation(case, evaluation, *, n_grid=20, n_jobs=None):
    """The largest state-bound excess of each run of ``evaluation`` along its continuous trajectory
    (:func:`continuous_excess` with ``case.sim_method``): ``nan`` where a run failed; the sampled
    :attr:`ClosedLoopEvaluation.max_violation` for a discrete-time plant.

    Examples
    --------
    >>> from sktree_symbolic.mpc import exothermic_cstr, evaluate_closed_loop, continuous_max_violation
    >>> case = exothermic_cstr()
    >>> ev = evaluate_closed_loop(case, case.controller, [case.x0], n_steps=3)
    >>> bool(continuous_max_violation(case, ev)[0] >= ev.max_violation[0])
    True
    """
    from joblib import Parallel, delayed

    if case.system.is_discrete:
        return evaluation.max_violation
    vals = Parallel(n_jobs=n_jobs)(
        delayed(_continuous_max)(case.system, r, case.sim_method, n_grid) for r in evaluation.results)
    return np.array(vals, dtype=float)


def _continuous_max(system, result, method, n_grid):
    if result is None:
        return float("nan")
    return float(continuous_excess(system, result, method=method, n_grid=n_grid).max(initial=0.0))


def closed_loop_loss(evaluation, reference):
    """Relative closed-loop cost ``(J_law - J_ref) / J_ref`` per initial state.

    Parameters
    ----------
    evaluation, reference : ClosedLoopEvaluation
        The law's runs and the MPC's, from the same initial states.

    Returns
    -------
    loss : ndarray of shape (n_runs,)
        ``nan`` where either run failed.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic.mpc import double_integrator, evaluate_closed_loop, closed_loop_loss
    >>> case = double_integrator()
    >>> mpc = evaluate_closed_loop(case, case.controller, [[1.0, 0.0]], n_steps=20)
    >>> zero = evaluate_closed_loop(case, lambda x: [0.0], [[1.0, 0.0]], n_steps=20)
    >>> float(closed_loop_loss(mpc, mpc)[0])
    0.0
    """
    if not np.array_equal(evaluation.initial_states, reference.initial_states):
        raise ValueError(
            "`evaluation` and `reference` must come from the same initial states."
        )
    return (evaluation.cost - reference.cost) / reference.cost
