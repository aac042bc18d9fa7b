"""Safety augmentation of a learned law (Hose, Koehler, Zeilinger and Trimpe).

"Approximate nonlinear model predictive control with safety-augmented neural
networks" (repository ``hshose/soeampc``, ``safeonline.py``) makes an
approximate MPC safe by checking, at every step, the input sequence it
proposes on the MPC's nominal model: the candidate is applied when its
predicted trajectory keeps the constraints (and, optionally, its predicted
cost does not exceed the fallback's); otherwise the next input of a stored
fallback sequence is applied, the last accepted sequence shifted by one with
the terminal controller's input appended. The fallback stays feasible by
construction, so the closed loop inherits the constraint satisfaction of the
first sequence.

A symbolic tree gives one input, not a sequence: its candidate is the tree
rolled out on the model over the MPC's ``N`` moves, or over more
(``plan_steps``, the first plan then the MPC's problem over as many moves).
Our MPC's state bounds
are soft (the quadcopter's MPC leaves them itself), so "keeps the
constraints" becomes "predicts no larger state-bound excess than the
fallback": the predicted excess of the applied plan never increases, except
by the last point of the terminal tail added at each shift.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from .controller import NonlinearMPC

__all__ = ["SafetyAugmentedPolicy"]

_INITIAL = ("law", "mpc")


class SafetyAugmentedPolicy:
    """A learned law with the safety augmentation of Hose et al.: candidate or stored fallback.

    At each state ``x`` the law is rolled out on the MPC's model for ``plan_steps``
    moves (the MPC's ``N`` by default; ``u_t = law(x_t)``, clipped to the input bounds), then for
    ``tail_steps`` moves of the MPC's terminal LQR (the gain of the DARE the
    MPC's terminal weight comes from, clipped). The fallback is the plan
    accepted at the last step shifted by one, the LQR's input at its last
    predicted state appended, rolled out from ``x`` with the same tail. The
    candidate is accepted when its predicted state-bound excess (the largest
    over every predicted point after ``x``, every state) is at most the
    fallback's plus ``tolerance`` and, with ``cost_decrease``, its predicted
    cost is at most the fallback's; the applied input is the first of the
    accepted plan, the candidate or the fallback.

    Parameters
    ----------
    law : callable or estimator
        The learned law ``x -> u`` (e.g. a :class:`~sktree_symbolic.policy.TreePolicy` or
        :func:`~sktree_symbolic.mpc.law_of` a fitted model); an object with ``predict`` is called
        on one row.
    controller : NonlinearMPC
        The MPC the law imitates: its model (:meth:`NonlinearMPC.model_step`), ``N = horizon - 1``
        moves, bounds, stage cost, terminal matrix and :meth:`NonlinearMPC.lqr_gain`. An MPC of
        ``(x, u_prev)`` is refused.
    plan_steps : int, default=None
        Moves of every plan (the law's candidate, the fallback); ``None`` means the MPC's ``N``.
        With ``initial="mpc"`` the first plan is then the MPC's problem over ``plan_steps`` moves
        (:meth:`NonlinearMPC.with_horizon`), solved once at the first state: a short MPC's plan
        can end moving towards a bound that the LQR tail then crosses (the quadcopter's 1-s
        plan), and the fallback is only as safe as the first plan.
    tail_steps : int, default=None
        LQR moves predicted after the plan's moves; ``None`` means the MPC's ``N``. 0 checks the
        plan's moves only.
    points_per_step : int, default=1
        Predicted points per move where the excess is checked: 1 checks the sampling instants
        (the MPC's own model); ``m > 1`` integrates each move as ``m`` steps of ``step / m``,
        each with the MPC's ``substeps``, so that a bound crossed and left within one period
        (what the continuous excess of :func:`~sktree_symbolic.mpc.continuous_excess` sees) is
        seen to a resolution of ``step / m``. A discrete-time model needs 1.
    cost_decrease : bool, default=False
        Also require the candidate's predicted cost (the MPC's objective: stage costs, terminal
        cost at the plan's last state, the soft bounds' L1 penalty on the predicted samples) to be
        at most the fallback's (soeampc's ``enforce_cost_decrease``).
    initial : {"law", "mpc"}, default="law"
        The fallback at the first state of a run: ``"law"``: none, the law's candidate is
        accepted; ``"mpc"``: the MPC's plan from that state (one cold MPC solve per run, as
        soeampc initialises with a feasible MPC solution; over ``plan_steps`` moves; if that
        fails, the MPC's own ``N``-move plan padded with the clipped LQR; if that fails too,
        as ``"law"``).
    tolerance : float, default=1e-9
        Slack of the excess comparison (rounding).

    Attributes
    ----------
    gain : ndarray of shape (n_inputs, n_states)
        The terminal LQR's ``K``: ``u = u_sp - K (x - x_sp)``.
    accepted : list of bool
        Per call since the last :meth:`reset`: whether the law's candidate was applied.
    plan : ndarray of shape (n_horizon, n_inputs) or None
        The fallback of the next call: the plan applied last, shifted by one, the LQR's input
        at its last predicted state appended (``None`` after :meth:`reset`).
    n_horizon : int
        The moves of a plan (``plan_steps``).

    Notes
    -----
    The policy has memory (the plan), so a closed loop must start with :meth:`reset`;
    :func:`~sktree_symbolic.mpc.simulate_closed_loop` resets a callable policy that has a
    ``reset`` method before each run. Where the plant is the model (a discrete-time case, or
    a continuous one up to the integrators' error), the applied plan's predicted excess never
    increases from one step to the next but by the new last point of the tail, so the closed
    loop's excess is bounded by the first plan's (with ``initial="mpc"``, the MPC's plan).

    Examples
    --------
    The double integrator's LQR as the "law": with no bound in reach every candidate is
    accepted.

    >>> import numpy as np
    >>> from sktree_symbolic.mpc import SafetyAugmentedPolicy, double_integrator, simulate_closed_loop
    >>> case = double_integrator()
    >>> K = case.controller.lqr_gain()
    >>> safe = SafetyAugmentedPolicy(lambda x: -K @ x, case.controller)
    >>> sim = simulate_closed_loop(case.system, safe, [0.5, 0.0], 1.0, 10.0)
    >>> all(safe.accepted), len(safe.accepted)
    (True, 10)
    """

    def __init__(self, law, controller, *, plan_steps=None, tail_steps=None, points_per_step=1,
                 cost_decrease=False, initial="law", tolerance=1e-9):
        if not isinstance(controller, NonlinearMPC):
            raise TypeError(f"`controller` must be a NonlinearMPC (the MPC the law imitates); got "
                            f"{type(controller).__name__}.")
        if controller.previous_input:
            raise ValueError("`controller` has previous_input=True: the safety augmentation rolls out a "
                             "law of the state alone; use an MPC with previous_input=False.")
        if not (callable(law) or callable(getattr(law, "predict", None))):
            raise TypeError(f"`law` must be a callable x -> u or an estimator with `predict`; got "
                            f"{type(law).__name__}.")
        n = controller.horizon - 1
        plan = n if plan_steps is None else plan_steps
        if isinstance(plan, bool) or not isinstance(plan, (int, np.integer)) or plan < 1:
            raise ValueError(f"`plan_steps` must be a positive integer or None; got {plan_steps!r}.")
        tail = n if tail_steps is None else tail_steps
        if isinstance(tail, bool) or not isinstance(tail, (int, np.integer)) or tail < 0:
            raise ValueError(f"`tail_steps` must be a nonnegative integer or None; got {tail_steps!r}.")
        m = points_per_step
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 1:
            raise ValueError(f"`points_per_step` must be a positive integer; got {points_per_step!r}.")
        if controller.system.is_discrete and m != 1:
            raise ValueError(f"`points_per_step` must be 1 for the discrete-time system "
                             f"{controller.system.name!r}: it has no states between its samples.")
        if initial not in _INITIAL:
            raise ValueError(f"`initial` must be one of {_INITIAL}; got {initial!r}.")
        tol = float(tolerance)
        if not (math.isfinite(tol) and tol >= 0):
            raise ValueError(f"`tolerance` must be a finite nonnegative number; got {tolerance!r}.")
        self.law = law
        self.controller = controller
        self.plan_steps = int(plan)
        self.tail_steps = int(tail)
        self.points_per_step = int(m)
        self.cost_decrease = bool(cost_decrease)
        self.initial = initial
        self.tolerance = tol
        self.n_horizon = int(plan)
        # the first plan's MPC: the controller itself, or its copy over the plan's moves
        self._initial_mpc = controller if plan == n else controller.with_horizon(int(plan) + 1)
        self.gain = controller.lqr_gain()
        self._law = _law_function(law)
        self.accepted = []
        self.plan = None
        self._build()

    # ------------------------------------------------------------ the model's functions
    def _build(self):
        """CasADi functions of one move (its checked points), a whole plan and the LQR tail."""
        c = self.controller
        sysm, m = c.system, self.points_per_step
        nx, nu = sysm.n_states, sysm.n_inputs
        if sysm.is_discrete:
            f = c.model_step()
        else:
            f = sysm.discretize(c.step / m, method=c.discretization, substeps=c.substeps)
        x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
        pts, xn = [], x
        for _ in range(m):
            xn = f(xn, u)
            pts.append(xn)
        P = ca.horzcat(*pts)
        # one move: the next state and the move's checked points (the next state is the last one)
        move = ca.Function("move", [x, u], [ca.densify(xn), ca.densify(P)])
        self._move = _Buffered(move)
        self._plan_fn = _Buffered(move.mapaccum("plan", self.n_horizon))
        lo, hi = sysm.input_bounds[:, 0], sysm.input_bounds[:, 1]
        K = ca.DM(self.gain)
        xs, us = ca.DM(c.setpoint), ca.DM(c.input_setpoint)
        tail_pts, xt = [], x
        u_first = ca.fmin(ca.fmax(us - ca.mtimes(K, x - xs), ca.DM(lo)), ca.DM(hi))
        for _ in range(self.tail_steps):
            ut = ca.fmin(ca.fmax(us - ca.mtimes(K, xt - xs), ca.DM(lo)), ca.DM(hi))
            xt, pt = move(xt, ut)
            tail_pts.append(pt)
        T = ca.horzcat(*tail_pts) if tail_pts else ca.SX.zeros(nx, 0)
        # the tail's checked points from a plan's last state, and the LQR's input there
        self._tail = _Buffered(ca.Function("tail", [x], [ca.densify(T), ca.densify(u_first)]))
        self._n_constants = _n_constants(move)
        self._lo, self._hi = sysm.state_bounds[:, 0], sysm.state_bounds[:, 1]
        self._ulo, self._uhi = lo, hi
        self._soft = c.soft_penalty

    def __getstate__(self):
        # CasADi functions are rebuilt on unpickling (workers), the plan is per run
        state = self.__dict__.copy()
        for key in ("_move", "_plan_fn", "_tail", "_law"):
            state.pop(key, None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._law = _law_function(self.law)
        self._build()

    # ------------------------------------------------------------ plans
    def _excess(self, points):
        """Largest state-bound excess over the columns of ``points`` (n_states x n_points)."""
        if points.shape[1] == 0:
            return 0.0
        lo, hi = self._lo[:, None], self._hi[:, None]
        return float(max(np.max(lo - points, initial=0.0), np.max(points - hi, initial=0.0)))

    def _cost(self, x, V, samples):
        """The MPC's objective of the plan ``V`` from ``x`` with predicted samples ``x_1..x_N``."""
        c = self.controller
        X = np.vstack([x, samples.T])
        E = X - c.setpoint
        D = V - c.input_setpoint
        J = float(np.einsum("ti,ij,tj->", E[:-1], c.stage_weight, E[:-1]))
        J += float(np.einsum("ti,ij,tj->", D, c.input_weight, D))
        J += float(E[-1] @ c.terminal_matrix @ E[-1])
        if self._soft is not None:
            S = np.maximum(np.maximum(self._lo - X[1:], X[1:] - self._hi), 0.0)
            J += float(np.sum(S * self._soft))
        return J

    def _judge(self, x, V, points):
        """``(excess, cost, u_next)`` of the plan ``V`` from ``x`` whose moves' points are ``points``."""
        m = self.points_per_step
        last = points[:, -1]
        tail, u_next = self._tail(last)
        excess = max(self._excess(points), self._excess(tail))
        cost = self._cost(x, V, points[:, m - 1::m]) if self.cost_decrease else 0.0
        return excess, cost, u_next[:, 0]

    def candidate(self, x):
        """The law's plan from ``x``: ``(V, points)``, the plan's inputs and the moves' checked points
        (n_states x n_horizon * points_per_step)."""
        x = np.asarray(x, dtype=float).reshape(-1)
        V = np.empty((self.n_horizon, len(self._ulo)))
        pts = []
        xt = x
        for t in range(self.n_horizon):
            V[t] = np.clip(np.asarray(self._law(xt), dtype=float).reshape(-1), self._ulo, self._uhi)
            xn, p = self._move(xt, V[t])
            xt = xn[:, 0]
            pts.append(p)
        return V, np.hstack(pts)

    def _padded(self, x, V):
        """The plan ``V`` from ``x`` cut or extended to ``n_horizon`` moves (the clipped LQR on the model)."""
        out = [np.asarray(v, dtype=float) for v in V][:self.n_horizon]
        xt = np.asarray(x, dtype=float)
        for v in out:
            xt = self._move(xt, v)[0][:, 0]
        while len(out) < self.n_horizon:
            u = self._tail(xt)[1][:, 0]  # the clipped LQR's input at xt
            out.append(u)
            xt = self._move(xt, u)[0][:, 0]
        return np.vstack(out)

    def rollout(self, x, V):
        """The checked points of the fixed plan ``V`` (n_horizon x n_inputs) from ``x``."""
        return self._plan_fn(np.asarray(x, dtype=float), np.asarray(V, dtype=float).T)[1]

    def predicted_excess(self, x, V):
        """The largest state-bound excess of the plan ``V`` from ``x`` and its LQR tail."""
        x = np.asarray(x, dtype=float).reshape(-1)
        return self._judge(x, np.asarray(V, dtype=float), self.rollout(x, V))[0]

    # ------------------------------------------------------------ the policy
    def reset(self):
        """Forget the plan and the acceptance record (a new run starts)."""
        self.plan = None
        self.accepted = []
        return self

    def __call__(self, x):
        """The input at the state ``x``: the law's if its plan is acceptable, else the fallback's."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if self.plan is None and self.initial == "mpc":
            # a cold solve: the first plan must not depend on what the controller solved before
            res = self._initial_mpc.solve(x, warm_start=False)
            if res.success:
                self.plan = np.asarray(res.u, dtype=float)
            elif self._initial_mpc is not self.controller:
                # the longer problem failed: the MPC's own plan, padded with the LQR on the model
                res = self.controller.solve(x, warm_start=False)
                if res.success:
                    self.plan = self._padded(x, np.asarray(res.u, dtype=float))
        V, pts = self.candidate(x)
        e, J, u_next = self._judge(x, V, pts)
        ok = True
        if self.plan is not None:
            fb = self.plan
            e_fb, J_fb, u_fb = self._judge(x, fb, self.rollout(x, fb))
            ok = e <= e_fb + self.tolerance and (not self.cost_decrease or J <= J_fb)
            if not ok:
                V, u_next = fb, u_fb
        self.accepted.append(bool(ok))
        self.plan = np.vstack([V[1:], u_next])
        return V[0].copy()

    def accepted_share(self, evaluation):
        """The share of the closed-loop actions of ``evaluation`` (a
        :class:`~sktree_symbolic.mpc.ClosedLoopEvaluation` of this policy) that equal the law's own
        input at their state (clipped; to 1e-12): the law's candidate was applied, or the
        fallback's input happened to be the law's (e.g. both at an input bound). Recomputed from
        the runs, so it holds for runs made in worker processes; ``nan`` without a successful run."""
        n = hits = 0
        for r in evaluation.results:
            if r is None:
                continue
            for x, u in zip(r.x[:-1], r.u, strict=True):
                own = np.clip(np.asarray(self._law(x), dtype=float).reshape(-1), self._ulo, self._uhi)
                hits += bool(np.allclose(own, u, rtol=0.0, atol=1e-12))
                n += 1
        return hits / n if n else float("nan")

    def size(self, law_parameters=0):
        """Parameters of the augmented law beyond the law's own: ``{part: count}`` with ``law``
        (``law_parameters``, e.g. :func:`~sktree_symbolic.mpc.imitate.tree_size`'s), ``gain`` (the
        LQR's nonzero entries), ``bounds`` (finite state and input bounds), ``model`` (distinct
        numeric constants of the one-move model's expression graph, the integration scheme's
        included), ``setpoint`` (nonzero entries of ``x_sp`` and ``u_sp``), ``cost`` (with
        ``cost_decrease``: nonzero entries of ``Q``, ``R`` and ``P``'s upper triangles and the
        soft-bound weights), ``horizon`` (the plan's moves, the tail, the points per move) and ``total``."""
        c = self.controller
        sysm = c.system
        out = dict(law=int(law_parameters or 0), gain=int(np.count_nonzero(self.gain)),
                   bounds=int(np.isfinite(sysm.state_bounds).sum() + np.isfinite(sysm.input_bounds).sum()),
                   model=self._n_constants,
                   setpoint=int(np.count_nonzero(c.setpoint) + np.count_nonzero(c.input_setpoint)))
        if self.cost_decrease:
            tri = [np.count_nonzero(np.triu(W)) for W in (c.stage_weight, c.input_weight, c.terminal_matrix)]
            out["cost"] = int(sum(tri) + (0 if self._soft is None else np.count_nonzero(self._soft)))
        out["horizon"] = 3
        out["total"] = int(sum(out.values()))
        return out

    def __repr__(self):
        return (f"SafetyAugmentedPolicy(plan_steps={self.n_horizon}, tail_steps={self.tail_steps}, "
                f"points_per_step={self.points_per_step}, cost_decrease={self.cost_decrease}, "
                f"initial={self.initial!r})")


class _Buffered:
    """A CasADi function called through its buffer (``Function.buffer``): numpy arrays in and out,
    about 1 us a call instead of about 50 us through ``Function.__call__`` and its DM
    conversions, which would cost the augmented law most of its time."""

    def __init__(self, function):
        self._args = [np.zeros(function.nnz_in(i)) for i in range(function.n_in())]
        self._res = [np.zeros(function.nnz_out(i)) for i in range(function.n_out())]
        self._shapes = [function.size_out(i) for i in range(function.n_out())]
        self._buffer, self._trigger = function.buffer()
        for i, a in enumerate(self._args):
            self._buffer.set_arg(i, memoryview(a))
        for i, r in enumerate(self._res):
            self._buffer.set_res(i, memoryview(r))

    def __call__(self, *inputs):
        for a, v in zip(self._args, inputs, strict=True):
            a[:] = np.ravel(v, order="F")
        self._trigger()
        return [r.reshape(shape, order="F").copy() for r, shape in zip(self._res, self._shapes, strict=True)]


def _law_function(law):
    if callable(getattr(law, "predict", None)):
        return lambda x: law.predict(np.asarray(x, dtype=float).reshape(1, -1))
    return law


def _n_constants(function):
    """Distinct numeric constants in an SX function's expression graph (0 and 1 not counted)."""
    values = set()
    for k in range(function.n_instructions()):
        if function.instruction_id(k) == ca.OP_CONST:
            v = float(function.instruction_constant(k))
            if v not in (0.0, 1.0, -1.0):
                values.add(abs(v))
    return len(values)
