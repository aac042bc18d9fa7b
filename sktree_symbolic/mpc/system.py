"""Nonlinear systems described for CasADi: continuous ``dx/dt = f(x, u)`` or discrete ``x+ = f(x, u)``."""

from __future__ import annotations

import numbers

import numpy as np

try:  # casadi is the optional ``mpc`` extra
    import casadi as ca
except ImportError as exc:  # pragma: no cover - exercised only without the extra
    raise ImportError(
        "sktree_symbolic.mpc needs CasADi. Install the optional extra with "
        "`pip install sktree-symbolic[mpc]` (or `pip install casadi joblib tqdm`)."
    ) from exc

__all__ = ["NonlinearSystem"]


def _is_real(value):
    """A real number, not a bool or a string (``float("0.9")`` would take a string)."""
    return not isinstance(value, bool) and isinstance(value, (numbers.Real, np.floating, np.integer))


def _positive_int(value, name, meaning=None):
    """``value`` as an int >= 1, or a ValueError naming ``name`` (bools and floats are refused).

    A float is refused even when integral, as scikit-learn's parameter checks do: a count
    computed in floating point (``t_final / dt``) is better rounded by the caller, who knows how.
    """
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)) or value < 1:
        what = f" ({meaning})" if meaning else ""
        hint = ""
        if isinstance(value, bool):
            hint = " (a bool); pass a whole number"
        elif _is_real(value) and not isinstance(value, (numbers.Integral, np.integer)):
            hint = f" (a {type(value).__name__}); pass a whole number as an int"
        raise ValueError(f"`{name}` must be a positive integer{what}; got {value!r}{hint}.")
    return int(value)


def _positive_finite(value, name, meaning=None):
    """``value`` as a float in (0, inf), or a ValueError naming ``name``."""
    if not (_is_real(value) and np.isfinite(value) and value > 0):
        what = f" ({meaning})" if meaning else ""
        raise ValueError(f"`{name}` must be a positive finite number{what}; got {value!r}.")
    return float(value)


def _as_bounds(bounds, name, n=None):
    """Validate ``bounds`` as an array of shape (n, 2) of (low, high) pairs."""
    try:
        arr = np.array(bounds, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"`{name}` must be a sequence of (low, high) pairs, one per "
            f"variable; got {bounds!r}."
        ) from exc
    if arr.ndim == 1 and arr.shape == (2,):
        arr = arr.reshape(1, 2)
    if arr.ndim != 2 or arr.shape[1] != 2 or arr.shape[0] == 0:
        raise ValueError(
            f"`{name}` must have shape (n, 2): one (low, high) pair per "
            f"variable; got an array of shape {arr.shape}."
        )
    if n is not None and arr.shape[0] != n:
        raise ValueError(
            f"`{name}` has {arr.shape[0]} (low, high) pairs but {n} were expected."
        )
    if np.isnan(arr).any():
        raise ValueError(f"`{name}` contains NaN; use -inf/inf for a missing bound.")
    bad = np.flatnonzero(arr[:, 0] > arr[:, 1])
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"`{name}`[{i}] has low > high ({arr[i, 0]} > {arr[i, 1]}); each pair "
            "must be ordered (low, high)."
        )
    return arr


def _as_names(names, default_prefix, n, name):
    if names is None:
        return tuple(f"{default_prefix}{i}" for i in range(n))
    if isinstance(names, str):
        names = [names]
    names = tuple(str(s) for s in names)
    if len(names) != n:
        raise ValueError(f"`{name}` has {len(names)} names but there are {n} variables.")
    return names


def _probe_points(bounds):
    """Three finite points inside a box (for infinite sides, a unit away from the other)."""
    lo, hi = bounds[:, 0].copy(), bounds[:, 1].copy()
    lo = np.where(np.isfinite(lo), lo, np.where(np.isfinite(hi), hi - 1.0, -1.0))
    hi = np.where(np.isfinite(hi), hi, lo + 2.0)
    return [lo + frac * (hi - lo) for frac in (0.5, 0.3, 0.7)]


class NonlinearSystem:
    """A nonlinear system, ``dx/dt = f(x, u)`` or ``x+ = f(x, u)``, with bounds.

    The dynamics are a plain Python function of CasADi symbols, so the same
    description serves the MPC (which traces it into an NLP, see
    :class:`NonlinearMPC`) and the closed-loop simulation (which evaluates it
    numerically inside :func:`scipy.integrate.solve_ivp`, see
    :func:`simulate_closed_loop`).

    Parameters
    ----------
    dynamics : callable
        ``dynamics(x, u) -> dxdt`` (or the next state ``x+`` for a
        discrete-time system, see ``sampling_period``). ``x`` and ``u`` are CasADi column
        vectors of length ``n_states`` and ``n_inputs`` (index them as
        ``x[0]``, ``u[1]``); the function must use only operations CasADi
        can trace (arithmetic, ``casadi.exp``, ``casadi.sqrt``, ...;
        ``numpy`` ufuncs on CasADi symbols also work for most elementary
        functions). It returns ``n_states`` expressions: a CasADi vector or
        a list of scalar expressions.
    state_bounds : array-like of shape (n_states, 2)
        ``(low, high)`` for each state. Use ``-inf``/``inf`` for an unbounded
        side; the samplers in :mod:`sktree_symbolic.mpc` need finite bounds.
    input_bounds : array-like of shape (n_inputs, 2)
        ``(low, high)`` for each input. Closed-loop simulations clip every
        control action to these bounds.
    input_rate_bound : float or array-like of shape (n_inputs,), default=None
        Largest rate of change of each input, in input units per unit time
        (``Ubar`` in the paper). An MPC with step ``h`` bounds each move by
        ``|u_{t+1} - u_t| <= h * input_rate_bound``. ``None`` means no bound.
    setpoint : float or array-like of shape (n_states,), default=None
        Operating point of the states. :class:`NonlinearMPC` uses it as its
        default set point and :func:`simulate_closed_loop` as the reference
        of the integral absolute error.
    state_names, input_names : sequence of str, default=None
        Names used in messages and repr; default ``x0, x1, ...`` and
        ``u0, u1, ...``.
    name : str, default="system"
        Name of the system, used in messages.
    sampling_period : float, default=None
        ``None`` for continuous dynamics (``dynamics`` returns ``dx/dt``).
        A positive number makes the system discrete-time: ``dynamics``
        returns the next state ``x+ = f(x, u)``, one step of this length
        (in the time unit of the experiment; an MPC of the system moves once
        per step and the closed loop samples at this period).

    Attributes
    ----------
    n_states : int
        Number of states.
    n_inputs : int
        Number of inputs.
    rhs : casadi.Function
        The traced dynamics, ``rhs(x, u) -> dxdt`` (or ``x+``).
    is_discrete : bool
        Whether ``sampling_period`` is set.

    Examples
    --------
    A tank whose level ``x`` is fed by ``u`` and drains like ``sqrt(x)``:

    >>> import casadi as ca
    >>> from sktree_symbolic.mpc import NonlinearSystem
    >>> tank = NonlinearSystem(lambda x, u: u[0] - ca.sqrt(x[0]),
    ...                        state_bounds=[(0.0, 4.0)], input_bounds=[(0.0, 3.0)])
    >>> tank.n_states, tank.n_inputs
    (1, 1)
    >>> tank.evaluate([1.0], [2.0])
    array([1.])
    """

    def __init__(
        self,
        dynamics,
        state_bounds,
        input_bounds,
        *,
        input_rate_bound=None,
        setpoint=None,
        state_names=None,
        input_names=None,
        name="system",
        sampling_period=None,
    ):
        if sampling_period is not None:
            sampling_period = float(sampling_period)
            if not (np.isfinite(sampling_period) and sampling_period > 0):
                raise ValueError(
                    "`sampling_period` must be None (continuous dynamics) or a positive finite "
                    f"number (discrete-time dynamics x+ = f(x, u)); got {sampling_period!r}."
                )
        self.sampling_period = sampling_period
        self.is_discrete = sampling_period is not None
        self.state_bounds = _as_bounds(state_bounds, "state_bounds")
        self.input_bounds = _as_bounds(input_bounds, "input_bounds")
        self.n_states = self.state_bounds.shape[0]
        self.n_inputs = self.input_bounds.shape[0]
        self.state_names = _as_names(state_names, "x", self.n_states, "state_names")
        self.input_names = _as_names(input_names, "u", self.n_inputs, "input_names")
        self.name = str(name)
        self.input_rate_bound = self._check_rate(input_rate_bound)
        self.setpoint = None if setpoint is None else self.check_state(setpoint, "setpoint")
        self.rhs = self._trace(dynamics)

    # ------------------------------------------------------------------ checks
    def _check_rate(self, rate):
        if rate is None:
            return None
        arr = np.asarray(rate, dtype=float)
        if arr.ndim == 0:
            arr = np.full(self.n_inputs, float(arr))
        if arr.shape != (self.n_inputs,):
            raise ValueError(
                f"`input_rate_bound` must be a scalar or have shape ({self.n_inputs},); "
                f"got shape {arr.shape}."
            )
        if np.isnan(arr).any() or (arr <= 0).any():
            raise ValueError(
                f"`input_rate_bound` must be positive (use None or inf for no bound); got {arr}."
            )
        return arr

    def _trace(self, dynamics):
        x = ca.SX.sym("x", self.n_states)
        u = ca.SX.sym("u", self.n_inputs)
        if isinstance(dynamics, ca.Function):
            if dynamics.n_in() != 2 or dynamics.n_out() != 1:
                raise ValueError(
                    "`dynamics` given as a casadi.Function must map (x, u) to dxdt; "
                    f"it has {dynamics.n_in()} inputs and {dynamics.n_out()} outputs."
                )
            try:
                out = dynamics(x, u)
            except RuntimeError as exc:
                raise ValueError(
                    f"`dynamics` could not be called with x of length {self.n_states} "
                    f"and u of length {self.n_inputs}: {exc}"
                ) from exc
        elif not callable(dynamics):
            raise TypeError(
                f"`dynamics` must be a callable f(x, u) -> dxdt; got {type(dynamics).__name__}."
            )
        else:
            try:
                out = dynamics(x, u)
            except Exception as exc:
                raise TypeError(
                    "`dynamics` failed when called with CasADi symbols "
                    f"(x: {self.n_states} states, u: {self.n_inputs} inputs). Write it "
                    "with operations CasADi can trace (casadi.exp, casadi.sqrt, "
                    "arithmetic; no float(), numpy arrays of numbers or if-statements on "
                    f"the state). Original error: {type(exc).__name__}: {exc}"
                ) from exc
        try:
            if isinstance(out, (list, tuple)):
                dx = ca.vertcat(*[ca.SX(e) if isinstance(e, numbers.Number) else e for e in out])
            else:
                dx = ca.SX(out) if isinstance(out, numbers.Number) else out
            dx = ca.SX(dx)
        except Exception as exc:
            raise TypeError(
                "`dynamics` must return a CasADi vector or a list of CasADi "
                f"expressions; got {type(out).__name__}."
            ) from exc
        if dx.numel() != self.n_states:
            raise ValueError(
                f"`dynamics` returned {dx.numel()} derivatives but the system has "
                f"{self.n_states} states (one (low, high) pair each in `state_bounds`)."
            )
        dx = ca.reshape(dx, self.n_states, 1)
        fun = ca.Function("f", [x, u], [dx], ["x", "u"], ["dxdt"])
        # float(x[0]) or math.exp(x[0]) on a CasADi symbol silently gives nan:
        # catch dynamics that are non-finite everywhere we look in the box.
        xs, us = _probe_points(self.state_bounds), _probe_points(self.input_bounds)
        values = [np.asarray(fun(xp, up)).ravel() for xp, up in zip(xs, us, strict=True)]
        dead = np.flatnonzero(~np.isfinite(np.array(values)).any(axis=0))
        if dead.size:
            i = int(dead[0])
            raise ValueError(
                f"`dynamics` is not finite anywhere in the bounds for "
                f"d{self.state_names[i]}/dt (e.g. {values[0][i]} at x = {xs[0].tolist()}, "
                f"u = {us[0].tolist()}). This happens when float(), math.* or numpy on "
                "numbers is applied to a CasADi symbol (float(x[0]) is nan); use CasADi "
                "operations (casadi.exp, casadi.sqrt, arithmetic) instead."
            )
        return fun

    def check_state(self, x, name="x", check_bounds=True):
        """Validate one state vector.

        Parameters
        ----------
        x : float or array-like of shape (n_states,)
            The state. A scalar is accepted for a one-state system.
        name : str, default="x"
            Argument name used in error messages.
        check_bounds : bool, default=True
            Whether to require ``state_bounds[:, 0] <= x <= state_bounds[:, 1]``.

        Returns
        -------
        x : ndarray of shape (n_states,)
            The state as a float array.

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> isothermal_cstr().system.check_state(0.7)
        array([0.7])
        """
        try:
            arr = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"`{name}` must be numeric; got {x!r}.") from exc
        if arr.ndim == 0:
            arr = arr.reshape(1)
        if arr.ndim == 2 and 1 in arr.shape:
            arr = arr.ravel()
        if arr.shape != (self.n_states,):
            raise ValueError(
                f"`{name}` must have shape ({self.n_states},) for {self.name!r} "
                f"(states {', '.join(self.state_names)}); got shape {np.shape(x)}."
            )
        if not np.isfinite(arr).all():
            raise ValueError(f"`{name}` must be finite; got {arr}.")
        if check_bounds:
            lo, hi = self.state_bounds[:, 0], self.state_bounds[:, 1]
            out = np.flatnonzero((arr < lo) | (arr > hi))
            if out.size:
                i = int(out[0])
                raise ValueError(
                    f"`{name}` is outside the state bounds of {self.name!r}: "
                    f"{self.state_names[i]} = {arr[i]:.6g} is not in "
                    f"[{lo[i]:.6g}, {hi[i]:.6g}]. Pass a state inside `state_bounds`."
                )
        return arr

    # --------------------------------------------------------------- numerics
    def evaluate(self, x, u):
        """Evaluate ``f(x, u)`` numerically: ``dx/dt``, or ``x+`` for a discrete-time system.

        Parameters
        ----------
        x : array-like of shape (n_states,)
            State.
        u : array-like of shape (n_inputs,)
            Input.

        Returns
        -------
        dxdt : ndarray of shape (n_states,)
            Time derivative of the state (the next state for a discrete-time
            system).

        Raises
        ------
        FloatingPointError
            If the dynamics are not finite at ``(x, u)``.

        Examples
        --------
        >>> from sktree_symbolic.mpc import isothermal_cstr
        >>> dxdt = isothermal_cstr().system.evaluate([0.6], [54.0])  # steady state
        >>> bool(abs(dxdt[0]) < 1e-12)
        True
        """
        dx = np.asarray(self.rhs(np.asarray(x, dtype=float), np.asarray(u, dtype=float))).ravel()
        if not np.isfinite(dx).all():
            raise FloatingPointError(
                f"The dynamics of {self.name!r} are not finite at x = {np.asarray(x).tolist()}, "
                f"u = {np.asarray(u).tolist()}: dx/dt = {dx.tolist()}. Check `dynamics` "
                "for divisions by zero, logs or square roots of negative numbers, or "
                "overflow in this region."
            )
        return dx

    def discretize(self, period=None, *, method="rk4", substeps=1):
        """One sampling period of the dynamics as a CasADi function ``F(x, u) -> x+``.

        For a continuous system the input is held over the period and the
        state is advanced by ``substeps`` explicit steps of length
        ``period / substeps`` (classical Runge-Kutta 4 or Euler). More
        substeps make a stiff model accurate at a long sampling period
        without changing the number of MPC moves. A discrete-time system is
        its own one-step map.

        Parameters
        ----------
        period : float, default=None
            Length of the period. Required for a continuous system; for a
            discrete-time one it must be ``None`` or ``sampling_period``.
        method : {"rk4", "euler"}, default="rk4"
            Integration scheme of each substep (continuous systems only).
        substeps : int, default=1
            Number of integration steps per period (continuous systems only).

        Returns
        -------
        F : casadi.Function
            ``F(x, u) -> x+``, usable on numbers and on CasADi symbols.

        Examples
        --------
        >>> from sktree_symbolic.mpc import NonlinearSystem
        >>> decay = NonlinearSystem(lambda x, u: [-x[0] + u[0]], [(-5, 5)], [(-1, 1)])
        >>> F = decay.discretize(0.5, substeps=20)
        >>> round(float(F([1.0], [0.0])), 8)       # exp(-0.5) = 0.60653066
        0.60653066
        """
        _positive_int(substeps, "substeps")
        if method not in ("rk4", "euler"):
            raise ValueError(f"`method` must be 'rk4' or 'euler'; got {method!r}.")
        if self.is_discrete:
            if period is not None and not np.isclose(float(period), self.sampling_period, rtol=1e-12, atol=0):
                raise ValueError(
                    f"`period` ({period}) differs from the sampling period {self.sampling_period} of the "
                    f"discrete-time system {self.name!r}; pass period=None."
                )
            return self.rhs
        if period is None:
            raise ValueError(f"`period` is required to discretize the continuous system {self.name!r}.")
        period = float(period)
        if not (np.isfinite(period) and period > 0):
            raise ValueError(f"`period` must be a positive finite number; got {period!r}.")
        f, h = self.rhs, period / int(substeps)
        x = ca.SX.sym("x", self.n_states)
        u = ca.SX.sym("u", self.n_inputs)
        xn = x
        for _ in range(int(substeps)):
            if method == "euler":
                xn = xn + h * f(xn, u)
            else:
                k1 = f(xn, u)
                k2 = f(xn + h / 2 * k1, u)
                k3 = f(xn + h / 2 * k2, u)
                k4 = f(xn + h * k3, u)
                xn = xn + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return ca.Function("F", [x, u], [xn], ["x", "u"], ["x_next"])

    def __repr__(self):
        kind = "" if not self.is_discrete else f", sampling_period={self.sampling_period}"
        return (
            f"NonlinearSystem(name={self.name!r}, n_states={self.n_states}, "
            f"n_inputs={self.n_inputs}{kind})"
        )
