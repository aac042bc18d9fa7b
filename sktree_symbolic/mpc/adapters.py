"""Controllers that :func:`generate_dataset` can label states with.

:func:`generate_dataset` talks to every controller through one small
interface, a *labeller*: ``label_one(z, start) -> (record, raw)`` solves one
state ``z`` from a warm start ``raw`` of the previous state (or cold), and
``settings()`` describes the controller for the label store's fingerprint.
Three labellers exist:

- :class:`NonlinearMPC` (this package's own MPC), wrapped automatically;
- :class:`DoMPCController`: a do-mpc ``MPC`` object, or a picklable function
  that builds one (needed for worker processes: a do-mpc object holds CasADi
  SX graphs, which do not pickle);
- :class:`CallableController`: any picklable ``u = f(x)`` or
  ``(u, info) = f(x)`` (acados, hand-written CasADi functions, a table).

:func:`as_labeller` picks the wrapper. A state whose solve raises is one
failed record (status ``"error: <type>: <message>"``), never an aborted run.
"""

from __future__ import annotations

import hashlib
import pickle
import threading
import time
import uuid
from collections import OrderedDict

import numpy as np

from .records import LabelRecord

__all__ = ["CallableController", "DoMPCController", "as_labeller"]


class _Labeller:
    """Base of the labellers: worker copies, per-state error capture."""

    name = "controller"
    n_law_inputs = None  # None: taken from the states

    def _new_token(self):
        # identifies pickled copies of this labeller in workers (see _worker_copy)
        self._token = uuid.uuid4().hex

    def settings(self):  # pragma: no cover - every labeller overrides it
        raise NotImplementedError

    def check_states(self, X):
        """Validated states (float, 2-D, finite, the right width)."""
        return _check_width(X, self.n_law_inputs, self.name)

    def label_one(self, z, start):  # pragma: no cover - every labeller overrides it
        raise NotImplementedError

    def _ready(self):
        """Build what cannot be pickled (solvers), once per worker copy."""

    def _worker_copy(self):
        return pickle.loads(pickle.dumps(self))

    def _finish_chunk(self):
        """Called after each chunk (a do-mpc object restores its user's state)."""


def _check_width(X, n, name):
    try:
        X = np.array(X, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError("`states` must be a numeric array of shape (n_samples, n_features).") from exc
    if X.ndim == 1 and n in (None, 1):
        X = X.reshape(-1, 1)
    if X.ndim != 2 or X.shape[0] == 0 or (n is not None and X.shape[1] != n):
        want = "n_features" if n is None else str(n)
        raise ValueError(f"`states` must have shape (n_samples, {want}) for {name}; got shape {X.shape}.")
    bad = np.flatnonzero(~np.isfinite(X).all(axis=1))
    if bad.size:
        raise ValueError(f"`states` must be finite; row {int(bad[0])} is {X[bad[0]].tolist()}.")
    return X


# Labellers already unpickled in this process, keyed by the token that copies
# share and by thread, so that a worker (process or thread) builds its solver
# once and no two threads share one IPOPT instance.
_WORKER_CACHE: OrderedDict = OrderedDict()
_WORKER_CACHE_SIZE = 8
_WORKER_LOCK = threading.Lock()


def _worker_labeller(labeller):
    key = (labeller._token, threading.get_ident())
    with _WORKER_LOCK:
        cached = _WORKER_CACHE.get(key)
        if cached is not None:
            _WORKER_CACHE.move_to_end(key)
            return cached
    copy = labeller._worker_copy()
    copy._ready()
    with _WORKER_LOCK:
        _WORKER_CACHE[key] = copy
        while len(_WORKER_CACHE) > _WORKER_CACHE_SIZE:
            _WORKER_CACHE.popitem(last=False)
    return copy


def label_chunk(labeller, states, warm_start):
    """Label a chunk of states in order: the first cold, the rest warm-started.

    A solve that raises becomes a failed record and the next state starts
    cold; the chunk always finishes.
    """
    lab = _worker_labeller(labeller)
    start = None
    out = []
    try:
        for z in states:
            t0 = time.perf_counter()
            try:
                rec, raw = lab.label_one(z, start if warm_start else None)
            except Exception as exc:  # noqa: BLE001 - any controller error is one failed label
                msg = " ".join(str(exc).split())[:200]
                rec = LabelRecord(None, f"error: {type(exc).__name__}: {msg}", False, -1,
                                  time.perf_counter() - t0)
                raw = None
            start = raw if rec.success else None
            out.append(rec)
    finally:
        lab._finish_chunk()
    return out


# ------------------------------------------------------------ NonlinearMPC
class _NonlinearMPCLabeller(_Labeller):
    """This package's :class:`NonlinearMPC` (IPOPT status, iterations, time)."""

    def __init__(self, mpc):
        self.mpc = mpc
        self.name = repr(mpc.system.name)
        self.n_law_inputs = mpc.n_law_inputs
        self.n_inputs = mpc.system.n_inputs
        self._token = mpc._token

    def check_states(self, X):
        return self.mpc.check_states(X)

    def _ready(self):
        self.mpc._get_solver(False)

    def settings(self):
        m, s = self.mpc, self.mpc.system
        # the dynamics enter through their values at fixed probe points: two
        # systems with the same bounds but different equations differ here
        rng = np.random.default_rng(0)
        lo_x, hi_x = np.clip(s.state_bounds[:, 0], -10, 10), np.clip(s.state_bounds[:, 1], -10, 10)
        lo_u, hi_u = np.clip(s.input_bounds[:, 0], -10, 10), np.clip(s.input_bounds[:, 1], -10, 10)
        F = m.model_step()
        probes = [np.asarray(F(rng.uniform(lo_x, hi_x), rng.uniform(lo_u, hi_u))).ravel()
                  for _ in range(3)]
        return {
            "controller": "sktree_symbolic.mpc.NonlinearMPC",
            "system": {"name": s.name, "state_bounds": s.state_bounds, "input_bounds": s.input_bounds,
                       "input_rate_bound": s.input_rate_bound, "sampling_period": s.sampling_period,
                       "model_step_probes": [np.round(p, 12) for p in probes]},
            **{k: getattr(m, k) for k in (
                "horizon", "step", "setpoint", "input_setpoint", "stage_weight", "terminal_weight",
                "input_weight", "move_weight", "previous_input", "soft_penalty", "discretization",
                "substeps", "state_scale", "input_scale", "ipopt_options")},
        }

    def label_one(self, z, start):
        m = self.mpc
        nx = m.system.n_states
        x, u_prev = (z[:nx], z[nx:]) if m.previous_input else (z, None)
        res, raw = m._solve_from(x, start, u_prev)
        rec = LabelRecord(res.u0, res.status, res.success, res.iterations, res.solve_time,
                          res.constraint_status == "violated")
        return rec, raw


# ------------------------------------------------------------------ do-mpc
def _is_dompc(obj):
    return type(obj).__module__.startswith("do_mpc") and hasattr(obj, "make_step")


class DoMPCController(_Labeller):
    """A do-mpc ``MPC`` as a controller for :func:`generate_dataset`.

    Each state is labelled with ``mpc.make_step(x)`` from the same context:
    the previous input ``u_prev`` (do-mpc's ``mpc.u0``, which its ``rterm``
    penalises) and the time ``t0`` are reset before every solve, and the
    initial guess is either the one set before (``set_initial_guess``), for a
    cold solve, or the previous state's solution (do-mpc's own warm start).
    The labels therefore do not depend on the order or the history, and equal
    ``make_step`` of a freshly set-up MPC at each state (to the solver
    tolerance). Status, iterations and solve time come from do-mpc's
    ``solver_stats`` (``return_status``, ``iter_count``, ``t_wall_total``).

    Parameters
    ----------
    mpc : do_mpc.controller.MPC or callable
        A set-up MPC (``mpc.setup()`` called, initial guess set), or a
        picklable function without arguments that returns one. Worker
        processes need the function: a do-mpc object holds CasADi SX graphs,
        which cannot be pickled, so an object is labelled in the calling
        process only (``n_jobs=1``; threads take turns on it). The object's
        initial guess, ``u0`` and time are restored after each chunk.
    u_prev : array-like of shape (n_inputs,), default=None
        Previous input for every solve; default: the MPC's ``u0`` when the
        adapter is made. Ignored with ``previous_input=True``.
    t0 : float, default=None
        Time of every solve (time-varying parameters); default: the MPC's
        time when the adapter is made.
    previous_input : bool, default=False
        Each state row is the state followed by the previous input, so that
        the law learns ``u = f(x, u_prev)``.
    settings : dict, default=None
        Extra settings recorded in the label store's fingerprint.

    Examples
    --------
    >>> from sktree_symbolic.mpc import DoMPCController  # doctest: +SKIP
    >>> labeller = DoMPCController(build_mpc)   # build_mpc() -> set-up do_mpc MPC  # doctest: +SKIP
    """

    def __init__(self, mpc, *, u_prev=None, t0=None, previous_input=False, settings=None):
        if _is_dompc(mpc):
            self._factory, self._mpc = None, mpc
        elif callable(mpc):
            self._factory, self._mpc = mpc, None
        else:
            raise TypeError(
                "`mpc` must be a do-mpc MPC object or a function that returns one; "
                f"got {type(mpc).__name__}."
            )
        self.previous_input = bool(previous_input)
        self._u_prev_arg = None if u_prev is None else np.asarray(u_prev, dtype=float).ravel()
        self._t0_arg = None if t0 is None else float(t0)
        self.extra_settings = dict(settings or {})
        self._lock = threading.Lock()
        self._new_token()
        self._ready()

    @property
    def in_process_only(self):
        """Why this labeller must stay in the calling process ('' if it need not)."""
        if self._factory is None:
            return ("a do-mpc MPC object holds CasADi SX graphs, which do not pickle. Pass "
                    "DoMPCController(build) with a picklable function `build()` that returns the set-up MPC.")
        return ""

    # the MPC object itself never travels: the factory rebuilds it
    def __getstate__(self):
        if self._factory is None:
            raise TypeError(f"{self!r} cannot be pickled: {self.in_process_only}")
        state = self.__dict__.copy()
        for key in ("_mpc", "_lock", "_guess", "_saved"):  # rebuilt by _ready in the worker
            state[key] = None
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._lock = threading.Lock()

    def _worker_copy(self):
        # an object stays in this process (one lock serialises threads); a factory rebuilds
        return self if self._factory is None else pickle.loads(pickle.dumps(self))

    def _ready(self):
        if self._mpc is None:
            mpc = self._factory()
            if not _is_dompc(mpc):
                raise TypeError(f"The `mpc` function must return a do-mpc MPC; got {type(mpc).__name__}.")
            self._mpc = mpc
        if not self._mpc.flags.get("setup", False):
            raise ValueError("The do-mpc MPC is not set up: call mpc.setup() (and set_initial_guess()).")
        import casadi as ca

        m = self._mpc
        self._guess = ca.DM(m.opt_x_num.cat)  # the cold start
        self._saved = (ca.DM(m._u0.cat), np.array(m._t0, dtype=float), bool(m.flags["initial_run"]))
        self.n_states = int(m.model.n_x)
        self.n_inputs = int(m.model.n_u)
        self.n_law_inputs = self.n_states + (self.n_inputs if self.previous_input else 0)
        self.name = "the do-mpc MPC"
        u_prev = self._saved[0].full().ravel() if self._u_prev_arg is None else self._u_prev_arg
        if u_prev.shape != (self.n_inputs,):
            raise ValueError(f"`u_prev` must have {self.n_inputs} entries; got {u_prev.tolist()}.")
        self.u_prev = u_prev
        self.t0 = float(self._saved[1].ravel()[0]) if self._t0_arg is None else self._t0_arg

    def settings(self):
        m = self._mpc
        digest = hashlib.sha256()
        for expr in (m._nlp_obj, m._nlp_cons):
            digest.update(str(expr).encode())
        fields = getattr(m.settings, "__dict__", {})
        return {
            "controller": "do_mpc.controller.MPC",
            "settings": {k: v for k, v in fields.items() if not k.startswith("_")},
            "nlp_sha256": digest.hexdigest(),
            "bounds": [np.asarray(b).ravel() for b in (m._lb_opt_x.cat, m._ub_opt_x.cat,
                                                       m.nlp_cons_lb, m.nlp_cons_ub)],
            "cold_guess": np.asarray(self._guess).ravel(),
            "u_prev": self.u_prev, "t0": self.t0, "previous_input": self.previous_input,
            "extra": self.extra_settings,
        }

    def label_one(self, z, start):
        import casadi as ca

        m = self._mpc
        nx = self.n_states
        x, u_prev = (z[:nx], z[nx:]) if self.previous_input else (z, self.u_prev)
        with self._lock:
            if start is None:
                m.opt_x_num.master = ca.DM(self._guess)
                m.flags["initial_run"] = False  # no multipliers: a cold start
            else:
                m.opt_x_num.master, m.lam_x_num, m.lam_g_num = (ca.DM(v) for v in start)
                m.flags["initial_run"] = True
            m._u0.master = ca.DM(u_prev)
            m._t0 = np.array([self.t0])
            m.data.init_storage()  # do-mpc keeps a history per make_step: keep memory flat
            t = time.perf_counter()
            u = np.asarray(m.make_step(np.asarray(x, dtype=float).reshape(-1, 1)), dtype=float).ravel()
            elapsed = time.perf_counter() - t
            stats = m.solver_stats
            raw = (ca.DM(m.opt_x_num.cat), ca.DM(m.lam_x_num), ca.DM(m.lam_g_num))
        success = bool(stats.get("success", False)) and bool(np.isfinite(u).all())
        rec = LabelRecord(u, str(stats.get("return_status", "unknown")), success,
                          int(stats.get("iter_count", -1)), float(stats.get("t_wall_total", elapsed)))
        return rec, raw

    def _finish_chunk(self):
        import casadi as ca

        m = self._mpc
        with self._lock:
            m.opt_x_num.master = ca.DM(self._guess)
            m._u0.master, t0, m.flags["initial_run"] = ca.DM(self._saved[0]), self._saved[1], self._saved[2]
            m._t0 = t0.copy()

    def __repr__(self):
        src = "object" if self._factory is None else getattr(self._factory, "__qualname__", "factory")
        return f"DoMPCController({src}, n_states={self.n_states}, n_inputs={self.n_inputs})"


# --------------------------------------------------------------- callables
class CallableController(_Labeller):
    """Any function ``u = f(x)`` or ``(u, info) = f(x)`` as a controller.

    ``info`` is a dictionary with any of ``"status"`` (str), ``"success"``
    (bool), ``"iterations"`` (int) and ``"solve_time"`` (seconds); what is
    missing is recorded as ``"ok"``, ``True`` (if the move is finite), ``-1``
    and the measured call time. A call that raises, or a move that is not
    finite, is a failed label.

    Parameters
    ----------
    func : callable
        ``func(x)`` with ``x`` an array of shape (n_features,). It must be
        picklable (a module-level function, a class instance, a
        ``functools.partial``) for worker processes.
    n_law_inputs : int, default=None
        Width of the states; default: whatever ``states`` has.
    settings : dict, default=None
        What identifies the controller in the label store's fingerprint.
        Default: the function's qualified name and the SHA-256 of its pickle
        (a module-level function pickles by name, so a change to its code is
        not seen: pass ``settings`` that change with it).

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic.mpc import CallableController, generate_dataset
    >>> law = CallableController(np.tanh)
    >>> data = generate_dataset(law, [[0.0], [1.0]], progress=False)
    >>> data.U.round(4).ravel().tolist()
    [0.0, 0.7616]
    """

    def __init__(self, func, *, n_law_inputs=None, settings=None):
        if not callable(func):
            raise TypeError(f"`func` must be callable; got {type(func).__name__}.")
        self.func = func
        self.n_law_inputs = None if n_law_inputs is None else int(n_law_inputs)
        self.name = getattr(func, "__qualname__", type(func).__name__)
        self.user_settings = None if settings is None else dict(settings)
        self._new_token()

    def settings(self):
        if self.user_settings is not None:
            return {"controller": "callable", "settings": self.user_settings}
        try:
            blob = pickle.dumps(self.func)
        except Exception as exc:  # noqa: BLE001
            raise TypeError(
                f"The callable {self.name!r} cannot be pickled ({exc}); pass "
                "CallableController(func, settings={...}) to identify it in the store."
            ) from exc
        return {"controller": "callable", "name": self.name,
                "pickle_sha256": hashlib.sha256(blob).hexdigest()}

    def _worker_copy(self):
        # a private copy per thread for a stateful callable; a lambda or closure (no plain pickle)
        # goes through cloudpickle, and one that cannot be copied at all is called as it is
        try:
            return pickle.loads(pickle.dumps(self))
        except Exception:  # noqa: BLE001
            try:
                import cloudpickle

                return pickle.loads(cloudpickle.dumps(self))
            except Exception:  # noqa: BLE001
                return self

    def label_one(self, z, start):
        t = time.perf_counter()
        out = self.func(np.array(z, dtype=float))
        elapsed = time.perf_counter() - t
        info = {}
        if isinstance(out, tuple) and len(out) == 2 and isinstance(out[1], dict):
            out, info = out
        u = np.atleast_1d(np.asarray(out, dtype=float)).ravel()
        finite = bool(np.isfinite(u).all())
        success = bool(info.get("success", True)) and finite
        status = str(info.get("status", "ok" if finite else "non-finite move"))
        rec = LabelRecord(u, status, success, int(info.get("iterations", -1)),
                          float(info.get("solve_time", elapsed)), bool(info.get("violated", False)))
        return rec, None

    def __repr__(self):
        return f"CallableController({self.name})"


def as_labeller(controller):
    """The labeller of a controller: NonlinearMPC, do-mpc MPC, adapter or callable.

    Parameters
    ----------
    controller : NonlinearMPC, do_mpc.controller.MPC, DoMPCController, CallableController or callable
        The controller.

    Returns
    -------
    labeller : object
        What :func:`generate_dataset` solves with.

    Examples
    --------
    >>> from sktree_symbolic.mpc import as_labeller
    >>> as_labeller(abs)
    CallableController(abs)
    """
    from .controller import NonlinearMPC

    if isinstance(controller, _Labeller):
        return controller
    if isinstance(controller, NonlinearMPC):
        return _NonlinearMPCLabeller(controller)
    if _is_dompc(controller):
        return DoMPCController(controller)
    if callable(controller):
        return CallableController(controller)
    raise TypeError(
        "`controller` must be a NonlinearMPC, a do-mpc MPC, a DoMPCController, a CallableController "
        f"or a callable u = f(x); got {type(controller).__name__}."
    )
