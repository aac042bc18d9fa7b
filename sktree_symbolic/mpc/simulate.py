"""Closed-loop simulation of a policy on the true (continuous) plant."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .controller import MPCSolveError, NonlinearMPC
from .system import NonlinearSystem

__all__ = ["ClosedLoopResult", "simulate_closed_loop"]


@dataclass(frozen=True)
class ClosedLoopResult:
    """Trajectory of a closed-loop simulation.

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
        Reference used for ``iae``.
    iae : float
        Integral absolute error ``sum_{k=1..n_steps} sum_i |x_k,i - x_sp,i|``:
        a sum over the sampling instants *after* the start (``x_0`` does not
        depend on the policy), over all states, without a ``dt`` factor.
        Multiply by ``dt`` for a time integral. ``nan`` without a set point.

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

    @property
    def n_steps(self):
        """Number of control actions."""
        return self.u.shape[0]


def _policy_function(policy, system):
    """Return ``(fun, kind)`` with ``fun(x) -> raw action``."""
    if isinstance(policy, NonlinearMPC):
        if (policy.system.n_states, policy.system.n_inputs) != (system.n_states, system.n_inputs):
            raise ValueError(
                f"`policy` is an MPC for {policy.system.n_states} states and "
                f"{policy.system.n_inputs} inputs but `system` has {system.n_states} "
                f"states and {system.n_inputs} inputs."
            )
        return policy, "mpc"
    if hasattr(policy, "predict") and callable(policy.predict):
        return (lambda x: policy.predict(x.reshape(1, -1))), "estimator"
    if callable(policy):
        return policy, "callable"
    raise TypeError(
        "`policy` must be a NonlinearMPC, an estimator with `.predict(X)` or a "
        f"callable x -> u; got {type(policy).__name__}."
    )


def _where(t, x):
    return f"at t = {t:.6g} (state x = {np.asarray(x).tolist()})"


def simulate_closed_loop(
    system,
    policy,
    x0,
    dt,
    t_final,
    *,
    setpoint=None,
    method="RK45",
    rtol=1e-8,
    atol=1e-10,
):
    """Simulate a policy in closed loop with the true plant.

    At each sampling time ``t_k = k * dt`` the policy maps the measured state
    to an action, which is clipped to the input bounds and held constant
    (zero-order hold) while :func:`scipy.integrate.solve_ivp` integrates the
    continuous dynamics ``dx/dt = f(x, u)`` to ``t_{k+1}``. The plant is the
    continuous system, not the MPC's discretised model.

    Parameters
    ----------
    system : NonlinearSystem
        The plant.
    policy : NonlinearMPC, estimator or callable
        The control law: a :class:`NonlinearMPC` (reset, then warm-started
        from one sample to the next), an estimator with ``.predict(X)``
        taking ``X`` of shape ``(1, n_states)`` (e.g. a fitted
        ``SymbolicTreeRegressor``), or any callable ``x -> u`` taking an
        array of shape ``(n_states,)``. It must return ``n_inputs`` finite
        numbers.
    x0 : float or array-like of shape (n_states,)
        Initial state, inside ``system.state_bounds``.
    dt : float
        Sampling period, in the time unit of the dynamics.
    t_final : float
        Length of the simulation; must be a whole number of periods ``dt``.
    setpoint : float or array-like of shape (n_states,), default=None
        Reference for the IAE. Defaults to the policy's ``setpoint`` (an
        MPC), then ``system.setpoint``.
    method : str, default="RK45"
        Integration method of ``solve_ivp``.
    rtol, atol : float, default=1e-8, 1e-10
        Tolerances of ``solve_ivp``.

    Returns
    -------
    result : ClosedLoopResult
        ``.t``, ``.x`` (start included), ``.u``, ``.action_time`` and ``.iae``
        (the sum over samples ``k >= 1`` of ``|x_k - x_sp|``, see
        :class:`ClosedLoopResult`).

    Raises
    ------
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
    dt = float(dt)
    t_final = float(t_final)
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"`dt` must be a positive finite number; got {dt!r}.")
    if not (np.isfinite(t_final) and t_final > 0):
        raise ValueError(f"`t_final` must be a positive finite number; got {t_final!r}.")
    n_steps = int(round(t_final / dt))
    if n_steps < 1 or abs(n_steps * dt - t_final) > 1e-9 * max(1.0, t_final):
        raise ValueError(
            f"`t_final` ({t_final}) must be a positive whole multiple of `dt` ({dt})."
        )
    fun, kind = _policy_function(policy, system)
    if setpoint is None:
        setpoint = getattr(policy, "setpoint", None) if kind == "mpc" else None
        if setpoint is None:
            setpoint = system.setpoint
    if setpoint is not None:
        setpoint = system.check_state(setpoint, "setpoint", check_bounds=False)
    if kind == "mpc":
        policy.reset()
        policy._get_solver(False)  # build before timing the first action

    nx, nu = system.n_states, system.n_inputs
    lo, hi = system.input_bounds[:, 0], system.input_bounds[:, 1]
    t = dt * np.arange(n_steps + 1)
    X = np.empty((n_steps + 1, nx))
    U = np.empty((n_steps, nu))
    action_time = np.empty(n_steps)
    X[0] = x
    for k in range(n_steps):
        tk = t[k]
        start = time.perf_counter()
        if kind == "mpc":
            try:
                res = policy.solve(x)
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
            raw = fun(x.copy())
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
    iae = float(np.abs(X[1:] - setpoint).sum()) if setpoint is not None else float("nan")
    return ClosedLoopResult(t=t, x=X, u=U, action_time=action_time, setpoint=setpoint, iae=iae)
