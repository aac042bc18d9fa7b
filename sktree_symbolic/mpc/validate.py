"""Probabilistic closed-loop validation of a policy against the case's MPC.

The approach of Hertneck, Koehler, Trimpe and Allgoewer, "Learning an
approximate model predictive controller with guarantees", IEEE Control
Systems Letters 2 (2018): draw initial states independently from a
distribution over the feasible region, run the closed loop from each, judge
every run by a deterministic criterion, and bound the probability of success
from below with a concentration inequality. Here the distribution is the
one :func:`~sktree_symbolic.mpc.feasible_initial_states` samples from
(uniform in the case's initial box, kept where the MPC is feasible), so the
bound is on the probability that a run from such a state succeeds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .data import feasible_initial_states
from .simulate import (
    ClosedLoopEvaluation,
    _check_initial_states,
    _check_run,
    closed_loop_loss,
    evaluate_closed_loop,
)
from .system import _is_real, _positive_int

__all__ = ["ValidationResult", "validate_policy", "clopper_pearson_lower", "clopper_pearson_upper",
           "hoeffding_lower"]


def _check_confidence(confidence):
    if not _is_real(confidence):
        raise TypeError(f"`confidence` must be a number in (0, 1); got {confidence!r}.")
    c = float(confidence)
    if not (0.0 < c < 1.0):
        raise ValueError(f"`confidence` must lie strictly between 0 and 1 (e.g. 0.95); got {confidence!r}.")
    return c


def _check_counts(n_success, n, name="n_success"):
    n = _positive_int(n, "n")
    if isinstance(n_success, bool) or not isinstance(n_success, (int, np.integer)) or not (
            0 <= n_success <= n):
        raise ValueError(f"`{name}` must be an integer in [0, n] = [0, {n}]; got {n_success!r}.")
    return int(n_success), int(n)


def clopper_pearson_lower(n_success, n, confidence):
    """One-sided Clopper-Pearson (exact binomial) lower confidence bound.

    The largest ``p`` such that ``P(Binomial(n, p) >= n_success) <= 1 - confidence``:
    ``beta.ppf(1 - confidence, n_success, n - n_success + 1)``, and 0 for
    ``n_success = 0``. With ``n_success = n`` it is ``(1 - confidence)^(1/n)``.

    Parameters
    ----------
    n_success : int
        Number of successes.
    n : int
        Number of independent trials.
    confidence : float
        Confidence level in (0, 1).

    Returns
    -------
    lower : float
        With probability at least ``confidence`` over the sample, the success
        probability is at least ``lower``.

    Examples
    --------
    >>> from sktree_symbolic.mpc.validate import clopper_pearson_lower
    >>> round(clopper_pearson_lower(100, 100, 0.95), 6)     # 0.05 ** (1 / 100)
    0.970487
    """
    from scipy.stats import beta

    k, n = _check_counts(n_success, n)
    c = _check_confidence(confidence)
    if k == 0:
        return 0.0
    return float(beta.ppf(1.0 - c, k, n - k + 1))


def clopper_pearson_upper(n_events, n, confidence):
    """One-sided Clopper-Pearson upper confidence bound on the rate of an event.

    ``1 - clopper_pearson_lower(n - n_events, n, confidence)``: the smallest ``p`` such that
    ``P(Binomial(n, p) <= n_events) <= 1 - confidence``, i.e.
    ``beta.ppf(confidence, n_events + 1, n - n_events)``, and 1 for ``n_events = n``. With
    ``n_events = 0`` it is ``1 - (1 - confidence)^(1/n)`` (about ``3 / n`` at 95 %).

    Parameters
    ----------
    n_events : int
        Number of trials in which the event happened (e.g. runs whose state-bound excess is
        beyond the MPC's).
    n : int
        Number of independent trials.
    confidence : float
        Confidence level in (0, 1).

    Returns
    -------
    upper : float
        With probability at least ``confidence`` over the sample, the event's probability is
        at most ``upper``.

    Examples
    --------
    >>> from sktree_symbolic.mpc import clopper_pearson_upper
    >>> round(clopper_pearson_upper(0, 1000, 0.95), 6)     # 1 - 0.05 ** (1 / 1000)
    0.002991
    """
    k, n = _check_counts(n_events, n, "n_events")
    return 1.0 - clopper_pearson_lower(n - k, n, confidence)


def hoeffding_lower(n_success, n, confidence):
    """Hoeffding lower confidence bound ``n_success / n - sqrt(ln(1 / (1 - confidence)) / (2 n))``.

    Clipped at 0. Looser than :func:`clopper_pearson_lower` (it holds for any
    bounded variable, not only a binomial count); it is the bound of
    Hertneck et al. (2018).

    Parameters
    ----------
    n_success : int
        Number of successes.
    n : int
        Number of independent trials.
    confidence : float
        Confidence level in (0, 1).

    Returns
    -------
    lower : float

    Examples
    --------
    >>> from sktree_symbolic.mpc.validate import hoeffding_lower
    >>> round(hoeffding_lower(1000, 1000, 0.95), 6)        # 1 - sqrt(ln 20 / 2000)
    0.961298
    """
    k, n = _check_counts(n_success, n)
    c = _check_confidence(confidence)
    return max(0.0, k / n - math.sqrt(math.log(1.0 / (1.0 - c)) / (2.0 * n)))


@dataclass(frozen=True)
class ValidationResult:
    """Outcome of :func:`validate_policy`.

    Parameters
    ----------
    initial_states : ndarray of shape (n, n_states)
        The sampled initial states.
    success : ndarray of bool, shape (n,)
        Whether each run met every criterion.
    reasons : list of str
        Why each run failed (``""`` where it succeeded); criteria joined by
        ``"; "``.
    confidence : float
        Confidence level of the bounds.
    clopper_pearson_bound : float
        One-sided Clopper-Pearson lower bound on the success probability.
    hoeffding_bound : float
        Hoeffding lower bound on the success probability.
    loss : ndarray of shape (n,)
        Relative closed-loop cost ``(J - J_MPC) / J_MPC`` (``nan`` where a run failed).
    evaluation : ClosedLoopEvaluation
        The policy's runs.
    reference : ClosedLoopEvaluation
        The MPC's runs from the same states.
    band : ndarray of shape (n_states,)
        Half-width of the convergence band around the set point.
    max_loss : float
        Largest relative cost loss allowed.
    cost_floor : float
        Cost below which the loss is judged in absolute terms (see :func:`validate_policy`).
    state_names : tuple of str, default=()
        Names of the states, for the plot's axes.
    """

    initial_states: np.ndarray
    success: np.ndarray
    reasons: list
    confidence: float
    clopper_pearson_bound: float
    hoeffding_bound: float
    loss: np.ndarray
    evaluation: ClosedLoopEvaluation
    reference: ClosedLoopEvaluation
    band: np.ndarray
    max_loss: float
    cost_floor: float = 0.0
    state_names: tuple = ()

    @property
    def n(self):
        """Number of runs."""
        return int(self.success.size)

    @property
    def n_success(self):
        """Number of successful runs."""
        return int(self.success.sum())

    @property
    def success_rate(self):
        """Empirical success rate ``n_success / n``."""
        return self.n_success / self.n

    @property
    def failing_states(self):
        """Initial states of the failed runs, shape ``(n_failed, n_states)``."""
        return self.initial_states[~self.success]

    @property
    def failures(self):
        """``(initial_state, reason)`` of every failed run, in sampling order."""
        return [(self.initial_states[i], self.reasons[i]) for i in np.flatnonzero(~self.success)]

    def rejudge(self, *, max_loss=None, cost_floor=None, band=None, confidence=None):
        """The same runs judged with other thresholds (nothing is simulated again).

        Parameters
        ----------
        max_loss, cost_floor, band, confidence : default=None
            As in :func:`validate_policy`; ``None`` keeps this result's value.

        Returns
        -------
        result : ValidationResult
        """
        band = self.band if band is None else band
        max_loss, cost_floor, band, confidence = _check_thresholds(
            self.max_loss if max_loss is None else max_loss,
            self.cost_floor if cost_floor is None else cost_floor,
            band, self.confidence if confidence is None else confidence, self.initial_states.shape[1])
        return _result(self.initial_states, self.evaluation, self.reference, band, max_loss, cost_floor,
                       confidence, self.state_names)

    def summary(self):
        """One line: success rate and both bounds."""
        return (f"{self.n_success}/{self.n} runs succeed ({100 * self.success_rate:.2f} %); "
                f"success probability >= {self.clopper_pearson_bound:.4f} (Clopper-Pearson) and "
                f">= {self.hoeffding_bound:.4f} (Hoeffding) at {100 * self.confidence:g} % confidence")

    def plot(self, dims=(0, 1), ax=None):
        """Initial states coloured by success (needs matplotlib).

        Parameters
        ----------
        dims : tuple of two int, default=(0, 1)
            States on the horizontal and vertical axes. For a one-state
            system the vertical axis is the relative cost loss instead
            (symmetric log scale, linear below 1e-3).
        ax : matplotlib.axes.Axes, default=None
            Where to draw (default: a new figure).

        Returns
        -------
        ax : matplotlib.axes.Axes
        """
        try:
            import matplotlib.pyplot as plt
        except ImportError as exc:  # pragma: no cover - depends on the environment
            raise ImportError("`ValidationResult.plot` needs matplotlib: pip install matplotlib") from exc
        if ax is None:
            _, ax = plt.subplots(figsize=(5.5, 4.5))
        X = self.initial_states
        names = list(self.state_names) or [f"x{i + 1}" for i in range(X.shape[1])]
        one = X.shape[1] == 1
        if not one:
            dims = tuple(int(d) for d in dims)
            if len(dims) != 2 or not all(0 <= d < X.shape[1] for d in dims):
                raise ValueError(f"`dims` must be two state indices in [0, {X.shape[1]}); got {dims}.")
        yv = np.nan_to_num(self.loss, nan=0.0) if one else X[:, dims[1]]
        xv = X[:, 0] if one else X[:, dims[0]]
        ok = self.success
        ax.scatter(xv[ok], yv[ok], s=8, c="tab:green", label=f"success ({ok.sum()})")
        ax.scatter(xv[~ok], yv[~ok], s=14, c="tab:red", marker="x", label=f"failure ({(~ok).sum()})")
        ax.set_xlabel(names[0] if one else names[dims[0]])
        ax.set_ylabel("relative cost loss vs MPC" if one else names[dims[1]])
        if one:
            # a few states near the set point, where the MPC's cost is ~0, have huge relative losses
            ax.set_yscale("symlog", linthresh=1e-3)
        ax.set_title(f"success rate {100 * self.success_rate:.1f} %, "
                     f"bound {self.clopper_pearson_bound:.3f} at {100 * self.confidence:g} %")
        ax.legend(fontsize=8)
        return ax


def _judge(evaluation, reference, band, max_loss, cost_floor):
    """Success flags, reasons and losses of every run (one criterion list per run)."""
    loss = closed_loop_loss(evaluation, reference)
    cost, ref_cost = evaluation.cost, reference.cost
    ok = np.ones(len(evaluation.results), dtype=bool)
    reasons = []
    for i, (run, ref) in enumerate(zip(evaluation.results, reference.results, strict=True)):
        why = []
        if run is None:
            why.append(f"run failed ({evaluation.errors[i]})")
        else:
            if run.n_violations > 0:
                why.append(f"state constraints violated at {run.n_violations} samples "
                           f"(max excess {run.max_violation:.3g})")
            if not np.isfinite(run.settling_time(band)):
                err = np.abs(run.x[-1] - run.setpoint)
                why.append(f"not converged: final |x - x_sp| = {np.round(err, 6).tolist()} "
                           f"outside the band {band.tolist()}")
            if ref is None:
                # the cost loss is undefined; counting the state as a failure keeps the bound valid
                why.append(f"MPC reference run failed ({reference.errors[i]}), cost loss undefined")
            elif ref_cost[i] >= cost_floor and loss[i] > max_loss:
                why.append(f"cost loss {loss[i]:.4g} > max_loss {max_loss:g}")
            elif ref_cost[i] < cost_floor and cost[i] - ref_cost[i] > max_loss * cost_floor:
                why.append(f"cost excess {cost[i] - ref_cost[i]:.4g} > max_loss * cost_floor = "
                           f"{max_loss * cost_floor:.4g} (MPC cost {ref_cost[i]:.4g} < cost_floor)")
        ok[i] = not why
        reasons.append("; ".join(why))
    return ok, reasons, loss


def _check_thresholds(max_loss, cost_floor, band, confidence, nx):
    """Validated ``(max_loss, cost_floor, band, confidence)`` (band broadcast to ``nx`` states)."""
    confidence = _check_confidence(confidence)
    values = []
    for name, v, example in (("max_loss", max_loss, "0.05 for 5 %"), ("cost_floor", cost_floor,
                                                                      "0: the loss is always relative")):
        if not _is_real(v):
            raise TypeError(f"`{name}` must be a non-negative number; got {v!r}.")
        v = float(v)
        if not v >= 0 or (name == "cost_floor" and not np.isfinite(v)):
            raise ValueError(f"`{name}` must be a non-negative number ({example}); got {v!r}.")
        values.append(v)
    try:
        band = np.broadcast_to(np.asarray(band, dtype=float), (nx,)).copy()
    except (TypeError, ValueError):
        raise ValueError(f"`band` must be a number or {nx} numbers, one per state; got "
                         f"{np.asarray(band, dtype=object).tolist()!r}.") from None
    if np.isnan(band).any() or (band <= 0).any():
        raise ValueError(f"`band` must be positive (inf ignores a state); got {band.tolist()}.")
    return values[0], values[1], band, confidence


def validate_policy(case, policy, n=1000, confidence=0.95, random_state=None, *, max_loss=0.05,
                    cost_floor=0.0, band=None, n_steps=None, initial_states=None, reference=None,
                    n_jobs=None):
    """Probabilistic closed-loop validation of a policy from ``n`` sampled initial states.

    Draws ``n`` initial states with :func:`feasible_initial_states` (uniform
    in the case's initial box, kept where the MPC is feasible), runs the
    policy and the case's MPC in closed loop from each with
    :func:`evaluate_closed_loop`, and counts a run as a success when

    1. it completes (the policy and the plant raise nothing),
    2. no sampled state leaves the state bounds (``n_violations == 0``; the
       inputs are clipped to their bounds by the simulation),
    3. its last state lies within ``band`` of the set point,
    4. its cost is within ``max_loss`` of the MPC's from the same state,
       ``(J - J_MPC) / max(J_MPC, cost_floor) <= max_loss`` (a state where
       the MPC's own run fails counts as a failure). Near the set point
       ``J_MPC`` tends to 0 and the relative loss of any law with a small
       offset grows without bound; ``cost_floor`` judges those states by
       the absolute excess ``J - J_MPC <= max_loss * cost_floor`` instead.

    The success count is binomial, so the success probability ``p`` over the
    sampling distribution satisfies, with probability at least
    ``confidence``, ``p >= clopper_pearson_bound`` (exact) and
    ``p >= hoeffding_bound`` (looser).

    Parameters
    ----------
    case : CaseStudy
        Plant, MPC, sampling period, initial box and settling band.
    policy : NonlinearMPC, estimator or callable
        As in :func:`simulate_closed_loop`. When it is ``case.controller``
        the MPC's runs are used for both (not run twice).
    n : int, default=1000
        Number of initial states, a positive integer (ignored if
        ``initial_states`` is given).
    confidence : float, default=0.95
        Confidence level of the bounds, in (0, 1).
    random_state : int, numpy.random.Generator or None, default=None
        Seed of the initial states.
    max_loss : float, default=0.05
        Largest relative closed-loop cost loss counted as a success
        (``inf`` ignores the cost).
    cost_floor : float, default=0.0
        MPC cost below which the excess cost is judged in absolute terms
        (0: always relative).
    band : float or array-like of shape (n_states,), default=None
        Half-width of the convergence band (``inf`` ignores a state);
        default ``case.settle_band``.
    n_steps : int, default=None
        Control actions per run, a positive integer; default ``case.n_steps``.
    initial_states : array-like of shape (n, n_states), default=None
        Use these states instead of sampling (they must be finite and
        independent draws from the distribution the bound is to be about).
    reference : ClosedLoopEvaluation, default=None
        The MPC's runs from the same initial states, to reuse (e.g. the
        ``reference`` of an earlier result); computed when not given.
    n_jobs : int, default=None
        joblib workers for the closed loops.

    Returns
    -------
    result : ValidationResult
        ``success_rate``, ``clopper_pearson_bound``, ``hoeffding_bound``,
        ``failures`` (state and reason), ``summary()`` and ``plot()``.

    Raises
    ------
    ValueError
        Before any run, for a bad argument: ``n`` or ``n_steps`` not a
        positive integer, a non-finite initial state (its row is named), a
        ``confidence`` outside (0, 1), a negative ``max_loss`` or
        ``cost_floor``, a ``band`` of the wrong size or not positive, a
        ``reference`` from other states or with other ``n_steps``.
    TypeError
        If ``case``, ``policy`` or ``reference`` is of the wrong type, or a
        number is given as a string or a bool.

    Examples
    --------
    >>> from sktree_symbolic.mpc import double_integrator, validate_policy
    >>> case = double_integrator()
    >>> res = validate_policy(case, lambda x: [0.0], n=5, random_state=0)
    >>> res.n_success, res.clopper_pearson_bound
    (0, 0.0)
    >>> "not converged" in res.reasons[0]
    True
    """
    # every argument is checked before the first (costly) MPC solve
    steps = _check_run(case, policy, n_steps)
    band = case.settle_band if band is None else band
    if band is None:
        raise ValueError(f"The case {case.name!r} has no settle_band; pass `band` (one half-width "
                         "per state, inf to ignore a state).")
    nx = case.system.n_states
    max_loss, cost_floor, band, confidence = _check_thresholds(max_loss, cost_floor, band, confidence, nx)
    if initial_states is None:
        n = _positive_int(n, "n", "number of initial states")
    else:
        X0 = _check_initial_states(initial_states, nx)
    if reference is not None:
        if not isinstance(reference, ClosedLoopEvaluation):
            raise TypeError("`reference` must be a ClosedLoopEvaluation (the MPC's runs); got "
                            f"{type(reference).__name__}.")
        ran = [r.n_steps for r in reference.results if r is not None]
        if ran and ran[0] != steps:
            raise ValueError(f"`reference` runs have {ran[0]} steps but this validation uses {steps}; "
                             "pass the same `n_steps`.")
    if initial_states is None:
        X0 = feasible_initial_states(case, n, random_state)
    if reference is not None and not np.array_equal(reference.initial_states, X0):
        raise ValueError("`reference` must come from the same initial states as the validation; "
                         "pass `initial_states=reference.initial_states`.")
    if reference is None:
        reference = evaluate_closed_loop(case, case.controller, X0, n_steps=steps, n_jobs=n_jobs)
    if policy is case.controller:
        evaluation = reference
    else:
        evaluation = evaluate_closed_loop(case, policy, X0, n_steps=steps, n_jobs=n_jobs)
    return _result(X0, evaluation, reference, band, max_loss, cost_floor, confidence,
                   tuple(case.system.state_names))


def _result(X0, evaluation, reference, band, max_loss, cost_floor, confidence, state_names):
    ok, reasons, loss = _judge(evaluation, reference, band, max_loss, cost_floor)
    k, m = int(ok.sum()), int(ok.size)
    return ValidationResult(
        initial_states=X0, success=ok, reasons=reasons, confidence=confidence,
        clopper_pearson_bound=clopper_pearson_lower(k, m, confidence),
        hoeffding_bound=hoeffding_lower(k, m, confidence),
        loss=loss, evaluation=evaluation, reference=reference, band=band, max_loss=max_loss,
        cost_floor=cost_floor, state_names=state_names,
    )
