"""Learn a law from an MPC: labels, fit, closed-loop selection, on-policy rounds, validation.

The pipeline of :func:`learn_law`, in stages (each one a method of
:class:`Imitation`, which keeps what the stages share)::

    labels      a Latin hypercube of states in the law's box, labelled by the
                MPC (or by the MPC with its state bounds tightened), plus the
                MPC's own closed loops from seeded start states; a share of
                the hypercube labels is held out as a test set
    selection   settings of the estimator (and the weight of the closed-loop
                rows against the hypercube's) ranked by closed loops from
                validation start states
    rounds      on-policy labels (DAgger): the law's own closed loops from
                seeded start states, labelled by the MPC, then a refit on all
                labels; the round whose validation closed loops are best is kept
    validation  the chosen law and the MPC in closed loop from evaluation start
                states that no earlier stage has seen

A law is ranked by its validation closed loops: first the number of runs that
leave a state bound where the MPC's run from the same state does not (none
is better), then the mean closed-loop cost loss ``(J_law - J_MPC) / J_MPC``.
The validation, round and trajectory start states come from their own seeds
(:class:`Seeds`), and :func:`learn_law` checks that none of them is an
evaluation start state: no figure of the final validation is measured where
a choice was made.

With a ``store`` directory every label survives a killed run: the labelled
states go through :func:`~sktree_symbolic.mpc.generate_dataset`'s label
store (one sub-directory per set of states), the MPC's closed loops
(trajectory labels and reference runs) are kept as files named by what they
are of, so calling again with the same arguments solves nothing already
solved and gives the same law.
"""

from __future__ import annotations

import json
import os
import pickle
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .adapters import as_labeller
from .cases import CaseStudy
from .certify import certify_law
from .controller import NonlinearMPC
from .data import feasible_initial_states, generate_dataset, latin_hypercube_states, trajectory_states
from .records import fingerprint, states_digest
from .simulate import (
    ClosedLoopEvaluation,
    closed_loop_loss,
    concatenate_evaluations,
    continuous_max_violation,
    evaluate_closed_loop,
)
from .store import _atomic_write
from .system import _positive_int

__all__ = ["Seeds", "Imitation", "ImitationReport", "learn_law", "as_case", "law_of", "closed_loop_metrics",
           "tree_size", "exceeds_mpc", "excess_rank"]

_VIOLATION = 1e-6  # a run "violates" when its largest state-bound excess is above this
# a run's excess is "beyond the MPC's" above (1 + _EXCESS_REL) x the MPC's + _EXCESS_ABS (issue 24's goal)
_EXCESS_REL, _EXCESS_ABS = 0.01, 1e-3


@dataclass(frozen=True)
class Seeds:
    """The seeds of the pipeline's random draws, one per use, so that the sets stay apart.

    Parameters
    ----------
    hypercube : int, default=0
        The Latin hypercube of labelled states.
    trajectories : int, default=7
        The start states of the MPC's closed loops whose states are labels.
    split : int, default=1
        The hold-out split of the hypercube labels.
    validation : int, default=3000
        The start states of the validation closed loops (selection, rounds).
    rounds : int, default=1000
        Round ``r`` draws its start states with ``rounds + r - 1``.
    evaluation : int, default=2026
        The start states of the final validation.
    """

    hypercube: int = 0
    trajectories: int = 7
    split: int = 1
    validation: int = 3000
    rounds: int = 1000
    evaluation: int = 2026


def law_of(model):
    """The closed-loop law of a fitted model: a :class:`~sktree_symbolic.policy.TreePolicy` for a
    symbolic tree (its generated Python, clipped as ``predict`` clips), one per output for a
    :class:`~sktree_symbolic.mpc.ChannelTrees`, the model itself otherwise
    (called through ``predict``).

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.mpc import law_of
    >>> X = np.linspace(0, 1, 10).reshape(-1, 1)
    >>> law_of(SymbolicTreeRegressor(max_depth=0, basis="linear").fit(X, 2 * X[:, 0]))
    TreePolicy(backend='python', n_features=1, n_outputs=1)
    """
    from .._estimator import SymbolicTreeRegressor
    from ..policy import TreePolicy
    from .channels import ChannelTrees

    if isinstance(model, ChannelTrees):
        return model.as_policy()
    return TreePolicy(model) if isinstance(model, SymbolicTreeRegressor) else model


def _y(U):
    return U[:, 0] if U.shape[1] == 1 else U


def _fit(model, X, U, sample_weight=None):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # time limits and convergence notes: the report has the figures
        if sample_weight is None:
            return model.fit(X, _y(U))
        return model.fit(X, _y(U), sample_weight=sample_weight)


def exceeds_mpc(excess, mpc_excess):
    """Where a run's state-bound excess is beyond the MPC's from the same state: above
    ``1.01 * mpc_excess + 1e-3`` (the goal's tolerance; a failed run, ``nan``, does not count)."""
    excess, mpc_excess = np.asarray(excess, dtype=float), np.asarray(mpc_excess, dtype=float)
    with np.errstate(invalid="ignore"):
        return excess > (1.0 + _EXCESS_REL) * mpc_excess + _EXCESS_ABS


def _rate(k, n, confidence):
    from .validate import clopper_pearson_upper

    return dict(count=int(k), n=int(n), rate=float(k / n) if n else float("nan"),
                upper=clopper_pearson_upper(int(k), int(n), confidence) if n else float("nan"))


def closed_loop_metrics(evaluation, reference, *, excess=None, reference_excess=None, confidence=0.95):
    """Figures of a law's closed loops against the MPC's from the same start states.

    Parameters
    ----------
    evaluation, reference : ClosedLoopEvaluation
        The law's runs and the MPC's.
    excess, reference_excess : array-like of shape (n_runs,), default=None
        Each run's largest state-bound excess along its continuous trajectory
        (:func:`~sktree_symbolic.mpc.continuous_max_violation`), the law's and the MPC's; with them
        the ``*_continuous`` figures and the rates below are of these, else of the samples.
    confidence : float, default=0.95
        Level of the Clopper-Pearson upper bounds.

    Returns
    -------
    metrics : dict
        ``mean_loss_pct``, ``median_loss_pct``, ``worst_loss_pct``, ``worst_run`` (over the runs
        where both succeeded), ``loss_pct`` per run, ``cost`` per run, ``n_failed``, ``errors``
        (the first three), ``runs_with_violation``, ``violating_samples``, ``max_violation``,
        ``runs_violating_where_mpc_does_not``, ``max_excess_beyond_mpc`` (the largest amount by
        which a run's state-bound excess exceeds the MPC's from the same state),
        ``runs_exceeding_mpc`` (runs whose excess is above ``1.01`` times the MPC's plus ``1e-3``),
        ``max_settling_time``, ``n_not_settled``, ``action_time_python_s`` (median seconds per
        action); with ``excess``, ``max_violation_continuous``, ``max_excess_beyond_mpc_continuous``
        and ``runs_exceeding_mpc_continuous``; and three rates, each a dict of ``count``, ``n``,
        ``rate`` and ``upper`` (its one-sided Clopper-Pearson bound at ``confidence``):
        ``exceeding`` (runs beyond the MPC's excess, continuous with ``excess``; a failed run
        counts), ``not_converged`` (runs not inside the settle band at the end, or failed) and
        ``failing`` (either).
    """
    loss = 100 * closed_loop_loss(evaluation, reference)
    viol, mpc_viol = evaluation.max_violation, reference.max_violation
    settle = evaluation.settling_time
    finite = np.isfinite(loss)
    failed = np.array([r is None for r in evaluation.results])
    out = dict(
        cost=evaluation.cost.tolist(), loss_pct=loss.tolist(),
        mean_loss_pct=float(np.mean(loss[finite])) if finite.any() else float("nan"),
        median_loss_pct=float(np.median(loss[finite])) if finite.any() else float("nan"),
        worst_loss_pct=float(np.max(loss[finite])) if finite.any() else float("nan"),
        worst_run=int(np.nanargmax(loss)) if finite.any() else None,
        n_failed=int(evaluation.n_failed), errors=[e for e in evaluation.errors if e][:3],
        runs_with_violation=int(np.sum(evaluation.n_violations > 0)),
        violating_samples=int(np.nansum(evaluation.n_violations)),
        max_violation=float(np.nanmax(viol)) if np.isfinite(viol).any() else float("nan"),
        runs_violating_where_mpc_does_not=int(np.sum((viol > _VIOLATION) & ~(mpc_viol > _VIOLATION))),
        max_excess_beyond_mpc=float(np.nanmax(np.maximum(viol - mpc_viol, 0.0)))
        if np.isfinite(viol - mpc_viol).any() else float("nan"),
        runs_exceeding_mpc=int(np.sum(exceeds_mpc(viol, mpc_viol))),
        max_settling_time=float(np.nanmax(settle)) if np.isfinite(settle).any() or len(settle) else None,
        n_not_settled=int(np.sum(~np.isfinite(settle))),
        action_time_python_s=float(np.nanmedian(evaluation.action_time)),
    )
    if excess is not None:
        viol, mpc_viol = np.asarray(excess, dtype=float), np.asarray(reference_excess, dtype=float)
        out.update(max_violation_continuous=float(np.nanmax(viol)) if np.isfinite(viol).any()
                   else float("nan"),
                   max_excess_beyond_mpc_continuous=float(np.nanmax(np.maximum(viol - mpc_viol, 0.0)))
                   if np.isfinite(viol - mpc_viol).any() else float("nan"),
                   runs_exceeding_mpc_continuous=int(np.sum(exceeds_mpc(viol, mpc_viol))))
    n = len(evaluation.results)
    beyond = exceeds_mpc(viol, mpc_viol) | failed
    unsettled = ~np.isfinite(settle) | failed if evaluation.settle_band is not None else failed
    out.update(exceeding=_rate(beyond.sum(), n, confidence),
               not_converged=_rate(unsettled.sum(), n, confidence),
               failing=_rate((beyond | unsettled).sum(), n, confidence))
    return out


def _rank(row):
    return (row["validation_violating_runs"] > 0, row["validation_loss_pct"])


def excess_rank(max_loss_pct=None):
    """The rank of ``select_by="excess"``: a row whose validation loss is within ``max_loss_pct``
    (``None``: any) before one that is not; among those within, fewer runs beyond the MPC's
    excess, then the lower loss; among those above, the lower loss, then fewer runs beyond (a
    law far off in cost is not rescued by its bounds). Losses are rounded to 1e-6 % (equal
    closed loops differ by rounding noise)."""
    cap = np.inf if max_loss_pct is None else float(max_loss_pct)

    def rank(row):
        loss = row["validation_loss_pct"]
        loss = round(loss, 6) if np.isfinite(loss) else loss
        beyond = row["validation_exceeding_runs"]
        return (False, beyond, loss) if loss <= cap else (True, loss, beyond)
    return rank


def training_weights(trajectory_weight, n_hypercube, n_total):
    """``None`` (``trajectory_weight`` None), or weight 1 for the first ``n_hypercube`` rows and
    ``trajectory_weight`` for the rest (closed-loop and on-policy states)."""
    if trajectory_weight is None:
        return None
    w = np.full(n_total, float(trajectory_weight))
    w[:n_hypercube] = 1.0
    return w


class _MPCOutput:
    """A law whose output ``output`` is the MPC's action instead (the sensitivity diagnostic)."""

    def __init__(self, law, controller, output):
        self.law, self.controller, self.output = law, controller, output

    def __call__(self, z):
        z = np.asarray(z, dtype=float)
        raw = self.law.predict(z.reshape(1, -1)) if hasattr(self.law, "predict") else self.law(z)
        u = np.array(raw, dtype=float).reshape(-1)
        nx = self.controller.system.n_states
        u[self.output] = np.ravel(self.controller(z[:nx], z[nx:] if z.size > nx else None))[self.output]
        return u


class Imitation:
    """The stages of :func:`learn_law` for one case, sharing its store, workers and seeds.

    Parameters
    ----------
    case : CaseStudy
        Plant, MPC, sampling period, steps per closed loop and the box of
        initial states.
    store : str or os.PathLike, default=None
        Directory keeping every label and every MPC closed loop of the
        stages; a run called again with it resumes (see the module
        docstring). ``None`` keeps nothing.
    n_jobs : int, default=None
        joblib workers for the labels and the closed loops.
    seeds : Seeds, default=Seeds()
        The seeds of the draws.
    n_validation : int, default=20
        Validation start states (selection and rounds).
    chunk_size : int, default=50
        States per labelling task (and per store file).
    reference_chunk : int, default=20
        Start states per store file of the MPC's reference closed loops.
    continuous : bool, default=False
        Measure a run's state-bound excess along its continuous trajectory
        (:func:`~sktree_symbolic.mpc.continuous_max_violation`), not only at the sampling instants,
        in the validation figures and the final validation.

    Attributes
    ----------
    seconds : dict
        Seconds spent per stage so far (``labels``, ``selection``, ``rounds``,
        ``validation``).

    Examples
    --------
    >>> from sktree_symbolic.mpc import Imitation, double_integrator
    >>> stages = Imitation(double_integrator(), n_validation=2)
    >>> data = stages.hypercube(20)
    >>> data.n_samples + data.n_failed
    20
    """

    def __init__(self, case, *, store=None, n_jobs=None, seeds=None, n_validation=20, chunk_size=50,
                 reference_chunk=20, continuous=False):
        if not isinstance(case, CaseStudy):
            raise TypeError(f"`case` must be a CaseStudy (e.g. double_integrator()); got "
                            f"{type(case).__name__}.")
        self.case = case
        self.store = None if store is None else Path(os.fspath(store))
        self.n_jobs = n_jobs
        self.seeds = Seeds() if seeds is None else seeds
        if not isinstance(self.seeds, Seeds):
            raise TypeError(f"`seeds` must be a Seeds; got {type(seeds).__name__}.")
        self.n_validation = _positive_int(n_validation, "n_validation", "validation start states")
        self.chunk_size = _positive_int(chunk_size, "chunk_size")
        self.reference_chunk = _positive_int(reference_chunk, "reference_chunk")
        if not isinstance(continuous, (bool, np.bool_)):
            raise TypeError(f"`continuous` must be True or False; got {continuous!r}.")
        self.continuous = bool(continuous)
        self.seconds = {"labels": 0.0, "selection": 0.0, "rounds": 0.0, "validation": 0.0}
        self._validation = None
        self._references = {}
        # what a closed loop of the case depends on besides the policy
        self._loop = (case.name, case.dt, case.n_steps, case.sim_method,
                      None if case.u_prev0 is None else np.asarray(case.u_prev0).tolist())

    # ------------------------------------------------------------ the store
    def _sub(self, kind, *what):
        if self.store is None:
            return None
        return self.store / f"{kind}-{fingerprint(list(what))[:16]}"

    def _cached(self, kind, what, compute):
        """``compute()``, kept in the store as a pickle named by ``what`` (our own files only)."""
        path = self._sub(kind, *what)
        if path is not None:
            path = path.with_suffix(".pkl")
            if path.exists():
                with open(path, "rb") as fh:
                    return pickle.load(fh)  # noqa: S301 - written by this class into the user's store
        value = compute()
        if path is not None:
            self.store.mkdir(parents=True, exist_ok=True)
            _atomic_write(path, lambda fh: pickle.dump(value, fh))
        return value

    def _label(self, labeller, X, *, sort=True):
        lab = as_labeller(labeller)
        store = self._sub("labels", fingerprint(lab.settings()), states_digest(X), sort, self.chunk_size)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # failed solves are counted in the report
            return generate_dataset(lab, X, n_jobs=self.n_jobs, progress=False, chunk_size=self.chunk_size,
                                    sort=sort, store=store)

    def _timed(self, stage, start):
        self.seconds[stage] += time.perf_counter() - start

    # ------------------------------------------------------------ labels
    def hypercube(self, n_samples, box=None, controller=None):
        """The MPC's labels at a seeded Latin hypercube of ``n_samples`` states of ``box``
        (default the case's ``law_bounds``); ``controller`` default the case's MPC.

        Returns
        -------
        dataset : MPCDataset
        """
        t0 = time.perf_counter()
        box = self.case.law_bounds if box is None else np.asarray(box, dtype=float)
        Z = latin_hypercube_states(box, n_samples, random_state=self.seeds.hypercube)
        data = self._label(self.case.controller if controller is None else controller, Z)
        self._timed("labels", t0)
        return data

    def relabel(self, X, controller):
        """``controller``'s labels at the states ``X``, in their order.

        Raises
        ------
        RuntimeError
            If a solve fails: the rows of ``X`` and the labels would no longer pair.
        """
        t0 = time.perf_counter()
        data = self._label(controller, X, sort=False)
        self._timed("labels", t0)
        if data.n_failed or not np.array_equal(data.X, X):
            raise RuntimeError(f"{data.n_failed} of {len(X)} relabelled states failed to solve; the "
                               "states and labels must stay paired. Relabel with a controller feasible "
                               "at every state, e.g. a smaller `state_margin`.")
        return data.U

    def trajectories(self, n_runs, n_steps=None, controller=None):
        """The law inputs and actions of a controller's closed loops from ``n_runs`` seeded
        feasible start states (seed ``seeds.trajectories``): ``(X, U, n_failed_runs)``.

        The labels are the actions the controller applied (warm-started along each run), not
        new solves at the visited states."""
        t0 = time.perf_counter()
        controller = self.case.controller if controller is None else controller
        n_steps = self.case.n_steps if n_steps is None else n_steps

        def compute():
            X0 = feasible_initial_states(self.case, n_runs, random_state=self.seeds.trajectories)
            ev = evaluate_closed_loop(self.case, controller, X0, n_steps=n_steps, n_jobs=self.n_jobs)
            rows, labels, n_failed = [], [], 0
            for r in ev.results:
                if r is None:
                    n_failed += 1
                    continue
                prev = np.vstack([r.u_prev0, r.u[:-1]]) if r.u_prev0 is not None else None
                rows.append(r.x[:-1] if prev is None else np.hstack([r.x[:-1], prev]))
                labels.append(r.u)
            nz, nu = controller.n_law_inputs, controller.system.n_inputs
            return (np.vstack(rows) if rows else np.empty((0, nz)),
                    np.vstack(labels) if labels else np.empty((0, nu)), n_failed, X0)

        out = self._cached("trajectories", (as_labeller(controller).settings(), int(n_runs), int(n_steps),
                                            self.seeds.trajectories, self._loop), compute)
        self._timed("labels", t0)
        return out[:3]

    def trajectory_starts(self, n_runs):
        """The start states of :meth:`trajectories` (for the disjointness check)."""
        return self._starts(n_runs, self.seeds.trajectories)

    # ------------------------------------------------------------ closed loops
    def reference(self, initial_states):
        """The case's MPC in closed loop from ``initial_states``.

        Kept in the store in chunks of ``reference_chunk`` start states, each file named by its
        states: a killed run loses at most the chunks under way, and a longer list of start
        states drawn from the same seed (a prefix of it already run) solves only the new chunks.
        """
        X0 = np.asarray(initial_states, dtype=float)
        key = states_digest(X0)
        if key not in self._references:
            self._references[key] = concatenate_evaluations([
                self._cached("reference", what,
                             lambda chunk=chunk: evaluate_closed_loop(self.case, self.case.controller, chunk,
                                                                      n_jobs=self.n_jobs))
                for _, chunk, what in self._reference_chunks(X0)])
        return self._references[key]

    def _reference_chunks(self, X0):
        """``(start, chunk, what)`` of each stored chunk of :meth:`reference`'s start states
        ``X0``: its first index, its states and its store key."""
        settings = as_labeller(self.case.controller).settings()
        for i in range(0, len(X0), self.reference_chunk):
            chunk = X0[i:i + self.reference_chunk]
            yield i, chunk, (settings, states_digest(chunk), self._loop)

    def stored_references(self, initial_states):
        """How many leading states of ``initial_states`` have their :meth:`reference` runs in the
        store (whole chunks; 0 without a store)."""
        if self.store is None:
            return 0
        n = 0
        for _, chunk, what in self._reference_chunks(np.asarray(initial_states, dtype=float)):
            if not self._sub("reference", *what).with_suffix(".pkl").exists():
                break
            n += len(chunk)
        return n

    def _starts(self, n, seed):
        """``feasible_initial_states(case, n, seed)``, kept in the store (drawing them solves the MPC
        at every draw: about 15 draws per kept state for the quadcopter)."""
        box = self.case.initial_box if self.case.initial_box is not None else self.case.state_bounds
        return self._cached("starts", (as_labeller(self.case.controller).settings(), int(n), int(seed),
                                       np.asarray(box).tolist(), self._loop),
                            lambda: feasible_initial_states(self.case, n, random_state=seed))

    def validation_states(self):
        """The validation start states (seed ``seeds.validation``), drawn once."""
        if self._validation is None:
            self._validation = self._starts(self.n_validation, self.seeds.validation)
        return self._validation

    def excess(self, evaluation):
        """Each run's largest state-bound excess: along the continuous trajectory with
        ``continuous``, else at the samples."""
        if not self.continuous:
            return evaluation.max_violation
        return continuous_max_violation(self.case, evaluation, n_jobs=self.n_jobs)

    def reference_excess(self, initial_states):
        """:meth:`excess` of the MPC's :meth:`reference` runs, kept in the store chunk by chunk."""
        X0 = np.asarray(initial_states, dtype=float)
        ref = self.reference(X0)
        if not self.continuous:
            return ref.max_violation
        parts = []
        for i, chunk, what in self._reference_chunks(X0):
            runs = ref.results[i:i + len(chunk)]
            parts.append(self._cached(
                "reference_excess", (*what, "continuous"),
                lambda runs=runs, chunk=chunk: continuous_max_violation(
                    self.case, ClosedLoopEvaluation(chunk, runs, [None] * len(runs)), n_jobs=self.n_jobs)))
        return np.concatenate(parts)

    def validation_figures(self, law):
        """``law``'s closed loops from the validation start states: ``loss`` (mean loss %,
        ``inf`` if a run failed), ``violating`` (runs that leave a bound where the MPC's run from
        the same state does not) and ``exceeding`` (runs whose excess, per :meth:`excess`, is
        beyond the MPC's: above 1.01 times it plus 1e-3; a failed run counts)."""
        V0 = self.validation_states()
        ref = self.reference(V0)
        ev = evaluate_closed_loop(self.case, law, V0, n_jobs=self.n_jobs)
        loss = closed_loop_loss(ev, ref)
        new = int(np.sum((ev.max_violation > _VIOLATION) & ~(ref.max_violation > _VIOLATION)))
        failed = np.array([r is None for r in ev.results])
        beyond = int(np.sum(exceeds_mpc(self.excess(ev), self.reference_excess(V0)) | failed))
        out = dict(loss=float(np.mean(100 * loss)) if np.all(np.isfinite(loss)) else float("inf"),
                   violating=new, exceeding=beyond)
        if hasattr(law, "accepted_share"):
            out["accepted_share"] = law.accepted_share(ev)
        return out

    def score(self, law):
        """``(mean loss %, runs with new violations)`` of ``law`` from the validation start states:
        a violation is new where the MPC's run from the same state keeps the bounds."""
        f = self.validation_figures(law)
        return f["loss"], f["violating"]

    # ------------------------------------------------------------ selection
    def select(self, estimator, grid, X, U, n_hypercube, rank=None):
        """Fit a clone of ``estimator`` for every combination of ``grid`` and keep the best
        by its validation closed loops.

        ``grid`` maps estimator parameters to lists of values; the key ``"trajectory_weight"``
        is the weight of the rows after the first ``n_hypercube`` (the hypercube's weigh 1),
        and ``"output_weight_scale"`` gives ``output_weights`` as these multiples of each
        input's share ``1 / (u_max - u_min)``.

        Returns
        -------
        model, settings, rows
            The fitted best model, its settings and one row per combination
            (``settings``, ``validation_loss_pct``, ``validation_violating_runs``, ``chosen``).
        """
        import itertools

        from sklearn.base import clone

        t0 = time.perf_counter()
        keys = list(grid)
        span = self.case.system.input_bounds[:, 1] - self.case.system.input_bounds[:, 0]
        rows, best = [], None
        for values in itertools.product(*(grid[k] for k in keys)):
            settings = dict(zip(keys, values, strict=True))
            params = {k: v for k, v in settings.items()
                      if k not in ("trajectory_weight", "output_weight_scale")}
            if "output_weight_scale" in settings:
                params["output_weights"] = (np.asarray(settings["output_weight_scale"]) / span).tolist()
            model = _fit(clone(estimator).set_params(**params), X, U,
                         training_weights(settings.get("trajectory_weight"), n_hypercube, len(X)))
            f = self.validation_figures(law_of(model))
            rows.append(dict(settings=jsonable_settings(settings), validation_loss_pct=f["loss"],
                             validation_violating_runs=f["violating"],
                             validation_exceeding_runs=f["exceeding"], chosen=False))
            if best is None or (rank or _rank)(rows[-1]) < best[0]:
                best = ((rank or _rank)(rows[-1]), model, settings, len(rows) - 1)
        rows[best[3]]["chosen"] = True
        self._timed("selection", t0)
        return best[1], best[2], rows

    # ------------------------------------------------------------ rounds
    def rounds(self, model, X, U, n_rounds, *, n_runs=40, n_steps=None, controller=None,
               sample_weight=None, new_weight=1.0, rank=None, return_training=False):
        """On-policy rounds (DAgger, Ross, Gordon and Bagnell 2011) from the fitted ``model``.

        Round ``r`` runs the current law from ``n_runs`` start states (seed ``seeds.rounds + r - 1``)
        for ``n_steps`` actions, labels every visited state with ``controller`` (default the case's
        MPC) and refits a clone of ``model`` on all labels so far (the new rows weigh
        ``new_weight`` when ``sample_weight`` is given). Round 0 is ``model`` itself. A round is
        kept only when its validation closed loops are better than every earlier round's, by
        ``rank`` (a function of a row, smaller is better; default: first no run with a new
        violation, then the lowest mean loss).

        With ``return_training``, a fourth value: ``(X, U, sample_weight)``, the labels and
        weights the best round was fitted on (what :func:`~sktree_symbolic.mpc.certify_law`
        refits on).

        Returns
        -------
        best, rows, models
            The round with the best validation closed loops (see the module docstring), one row
            per round and the fitted model of every round.
        """
        from sklearn.base import clone

        t0 = time.perf_counter()
        controller = self.case.controller if controller is None else controller
        n_steps = self.case.n_steps if n_steps is None else n_steps
        rank = _rank if rank is None else rank
        f = self.validation_figures(law_of(model))
        rows = [dict(round=0, n_train=int(len(X)), validation_loss_pct=f["loss"],
                     validation_violating_runs=f["violating"], validation_exceeding_runs=f["exceeding"])]
        models, current = [model], model
        for r in range(1, n_rounds + 1):
            t1 = time.perf_counter()
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # failed runs: counted below
                Z = trajectory_states(self.case, n_runs, random_state=self.seeds.rounds + r - 1,
                                      n_steps=n_steps, n_jobs=self.n_jobs, policy=law_of(current))
            data = self._label(controller, Z)
            t_label = time.perf_counter() - t1
            X, U = np.vstack([X, data.X]), np.vstack([U, data.U])
            if sample_weight is not None:
                sample_weight = np.r_[sample_weight, np.full(len(data.X), float(new_weight))]
            t2 = time.perf_counter()
            current = _fit(clone(model), X, U, sample_weight)
            t_fit = time.perf_counter() - t2
            f = self.validation_figures(law_of(current))
            rows.append(dict(round=r, n_visited=int(len(Z)), n_labelled=int(data.n_samples),
                             n_failed=int(data.n_failed), n_train=int(len(X)), validation_loss_pct=f["loss"],
                             validation_violating_runs=f["violating"],
                             validation_exceeding_runs=f["exceeding"], label_seconds=t_label,
                             fit_seconds=t_fit,
                             labels_from_store=bool(data.n_chunks_loaded and not data.n_chunks_solved)))
            models.append(current)
        chosen = min(range(len(rows)), key=lambda i: (rank(rows[i]), i))
        for row in rows:
            row["chosen"] = row["round"] == chosen
        self._timed("rounds", t0)
        if not return_training:
            return models[chosen], rows, models
        n = rows[chosen]["n_train"]  # every round's labels are the earlier rounds' and its own, stacked
        weights = None if sample_weight is None else sample_weight[:n]
        return models[chosen], rows, models, (X[:n], U[:n], weights)

    def round_starts(self, n_rounds, n_runs):
        """The start states of every round of :meth:`rounds` (for the disjointness check)."""
        if not n_rounds:
            return np.empty((0, self.case.system.n_states))
        return np.vstack([self._starts(n_runs, self.seeds.rounds + r - 1)
                          for r in range(1, n_rounds + 1)])

    # ------------------------------------------------------------ label tightening
    def margins(self, estimator, groups, training_set, start, rank, rows):
        """The per-group label tightening of :func:`learn_law`'s ``margin_search``.

        ``groups`` is a list of ``(name, state indices, margins)``, ``training_set(margin)`` the
        labels of the MPC tightened by ``margin`` (a dict with ``X_tr`` and ``U_tr``) and
        ``rank`` the rank of a row. Every margin vector tried appends a row to ``rows``
        (``group``, ``state_margin``, the validation figures, ``chosen``); returns the chosen
        margin vector.
        """
        from sklearn.base import clone

        t0 = time.perf_counter()
        scored = {}

        def row_of(margin, group):
            key = tuple(np.round(margin, 12).tolist())
            if key not in scored:
                t1 = time.perf_counter()
                data = training_set(margin)
                t2 = time.perf_counter()
                f = self.validation_figures(law_of(_fit(clone(estimator), data["X_tr"], data["U_tr"])))
                rows.append(dict(group=group, state_margin=list(key), validation_loss_pct=f["loss"],
                                 validation_violating_runs=f["violating"],
                                 validation_exceeding_runs=f["exceeding"], n_train=int(len(data["X_tr"])),
                                 label_seconds=t2 - t1,
                                 fit_and_validation_seconds=time.perf_counter() - t2, chosen=False))
                scored[key] = rows[-1]
            return scored[key]

        current = np.asarray(start, dtype=float).copy()
        best = row_of(current, "start")
        for name, idx, values in groups:
            for v in values:
                m = current.copy()
                m[idx] = v
                row = row_of(m, name)
                if rank(row) < rank(best):  # strictly better: a tie keeps the current margin
                    best = row
            current = np.asarray(best["state_margin"], dtype=float)
        best["chosen"] = True
        self._timed("selection", t0)
        return current

    # ------------------------------------------------------------ safety augmentation
    def augment(self, law, options, rank=None, plain=None, min_law_share=0.5):
        """The law with each of ``options`` as a :class:`~sktree_symbolic.mpc.SafetyAugmentedPolicy`
        around it, ranked with the plain law by their validation closed loops.

        Parameters
        ----------
        law : callable
            The plain law (e.g. :func:`law_of` a fitted model).
        options : dict or list of dict
            Keyword arguments of :class:`~sktree_symbolic.mpc.SafetyAugmentedPolicy` (beside the
            law and the case's MPC), one dict per augmented law to try.
        rank : callable, default=None
            The rank of a row (smaller is better; default: first no new violation, then the loss).
        plain : dict, default=None
            The plain law's validation figures (:meth:`validation_figures`) if already measured.
        min_law_share : float, default=0.5
            An augmented law is eligible only when at least this share of its validation actions
            are the law's own (:meth:`SafetyAugmentedPolicy.accepted_share`): one that mostly
            applies its fallback (e.g. the MPC's first plan, then the LQR, with
            ``cost_decrease``) is the fallback's closed loop, not the law's.

        Returns
        -------
        best, rows
            The best eligible law by ``rank`` (the plain one on a tie, then the earlier options)
            and one row per law, the plain one first (``options``: ``None`` for it,
            ``validation_loss_pct``, ``validation_violating_runs``, ``validation_exceeding_runs``,
            ``accepted_share`` (the share of the augmented law's validation actions that were the
            law's), ``eligible``, ``chosen``).
        """
        t0 = time.perf_counter()
        options = [options] if isinstance(options, dict) else list(options)
        if not options or not all(isinstance(o, dict) for o in options):
            raise ValueError("`safety_augmentation` must be a dict of SafetyAugmentedPolicy options, e.g. "
                             f"{{'initial': 'mpc'}}, or a non-empty list of them; got {options!r}.")
        rank = _rank if rank is None else rank
        min_law_share = float(min_law_share)
        if not 0.0 <= min_law_share <= 1.0:
            raise ValueError(f"`min_law_share` must be in [0, 1]; got {min_law_share}.")
        laws = [law] + [self.augmented_law(law, o) for o in options]
        rows = []
        for i, candidate in enumerate(laws):
            f = plain if (i == 0 and plain is not None) else self.validation_figures(candidate)
            share = f.get("accepted_share")
            rows.append(dict(options=None if i == 0 else jsonable_settings(options[i - 1]),
                             validation_loss_pct=f["loss"], validation_violating_runs=f["violating"],
                             validation_exceeding_runs=f["exceeding"], accepted_share=share,
                             eligible=bool(i == 0 or share >= min_law_share), chosen=False))
        best = min((i for i in range(len(rows)) if rows[i]["eligible"]), key=lambda i: (rank(rows[i]), i))
        rows[best]["chosen"] = True
        self._timed("selection", t0)
        return laws[best], rows

    def augmented_law(self, law, options):
        """``law`` in a :class:`~sktree_symbolic.mpc.SafetyAugmentedPolicy` with ``options`` and the
        case's MPC."""
        from .safety import SafetyAugmentedPolicy

        return SafetyAugmentedPolicy(law, self.case.controller, **options)

    # ------------------------------------------------------------ diagnostics, validation
    def output_sensitivity(self, law):
        """Which output's errors cost the closed-loop loss: ``{input name: mean loss %}`` from the
        validation start states of ``law`` with that output replaced by the MPC's action."""
        V0 = self.validation_states()
        ref = self.reference(V0)
        out = {}
        for o, name in enumerate(self.case.system.input_names):
            ev = evaluate_closed_loop(self.case, _MPCOutput(law, self.case.controller, o), V0,
                                      n_jobs=self.n_jobs)
            loss = 100 * closed_loop_loss(ev, ref)
            out[name] = float(np.mean(loss)) if np.all(np.isfinite(loss)) else float("inf")
        return out

    def evaluation_states(self, n):
        """``n`` evaluation start states (seed ``seeds.evaluation``)."""
        return self._starts(n, self.seeds.evaluation)

    def evaluate(self, laws, initial_states, confidence=0.95):
        """Closed loops of the MPC and of each law of ``laws`` (``{name: law}``) from
        ``initial_states``: ``({name: ClosedLoopEvaluation}, {name: closed_loop_metrics})`` with
        the MPC under ``"mpc"``; with ``continuous``, the metrics' excess figures and rates are
        along the continuous trajectories."""
        t0 = time.perf_counter()
        evals = {"mpc": self.reference(initial_states)}
        for name, law in laws.items():
            evals[name] = evaluate_closed_loop(self.case, law, initial_states, n_jobs=self.n_jobs)
        ref_excess = self.reference_excess(initial_states) if self.continuous else None
        metrics = {name: closed_loop_metrics(
            ev, evals["mpc"], excess=None if ref_excess is None else (
                ref_excess if name == "mpc" else self.excess(ev)), reference_excess=ref_excess,
            confidence=confidence)
            for name, ev in evals.items()}
        self._timed("validation", t0)
        return evals, metrics


def best_augmented(rows, rank):
    """The index in :meth:`Imitation.augment`'s ``rows`` of the best augmented law by ``rank``:
    among the eligible ones if any, else among all."""
    aug = [i for i in range(1, len(rows)) if rows[i]["eligible"]] or list(range(1, len(rows)))
    return min(aug, key=lambda i: (rank(rows[i]), i))


def jsonable_settings(settings):
    """Settings as JSON values (lists for arrays, floats as floats)."""
    return json.loads(json.dumps(settings, default=lambda v: np.asarray(v).tolist()))


@dataclass
class ImitationReport:
    """What :func:`learn_law` did and measured.

    Attributes
    ----------
    estimator : estimator
        The chosen fitted model (its law is :func:`law_of` of it).
    labels : dict
        Hypercube states, labelled, failed (with their statuses), closed-loop
        label rows, training and test rows, labels of the tightened MPC or not.
    test_mae : list of float
        Mean absolute error of the clipped prediction per output on the held-out hypercube labels.
    selection : list of dict
        One row per setting tried (empty without ``search``).
    settings : dict
        The chosen setting of ``search``.
    rounds : list of dict
        One row per on-policy round, round 0 included.
    chosen_round : int
        The round whose model is the law.
    validation_loss_pct, validation_violating_runs : float, int
        The chosen law's validation figures.
    evaluation : dict or None
        :func:`closed_loop_metrics` of the law from the evaluation start states (``None`` with
        ``n_evaluation=0``); ``mpc_evaluation`` the MPC's own.
    parameters, leaves : int or None
        Size of a symbolic tree's law (nonzero coefficients, two per axis split or the normal's
        nonzeros and a threshold per oblique split, finite clip bounds).
    seconds : dict
        Seconds per stage.
    validation_states, evaluation_states, trajectory_starts, round_starts : ndarray
        The start states of each use, kept apart (checked by :func:`learn_law`).
    models : list
        The fitted model of every round.
    margin_search : list of dict
        One row per margin vector the margin search tried (empty without one).
    validation_exceeding_runs : int
        The chosen round's validation runs whose excess is beyond the MPC's.
    safety_augmentation : dict or None
        With ``learn_law(safety_augmentation=...)``: ``rows`` (:meth:`Imitation.augment`'s, the
        plain law first), ``chosen`` (whether the returned law is the augmented one), ``size``
        (:meth:`SafetyAugmentedPolicy.size` of the best augmented law, the tree's parameters as
        ``law``), ``plain_evaluation`` and ``augmented_evaluation`` (:func:`closed_loop_metrics`
        of both laws from the evaluation start states; ``None`` without them).
    certification : dict or None
        With ``learn_law(certify=...)``: ``estimator`` (the law's trees refitted by the exact
        search), ``rows`` (:func:`~sktree_symbolic.mpc.certify_law`'s, one per exact fit: proven,
        gap, scope, objective against the law's), ``time_limit``, ``seconds``, ``n_train``,
        ``test_mae``, ``leaves``, ``parameters`` and ``evaluation`` (:func:`closed_loop_metrics` of
        the refitted law from the evaluation start states; absent with ``n_evaluation=0``).
    """

    estimator: object
    labels: dict
    test_mae: list
    selection: list
    settings: dict
    rounds: list
    chosen_round: int
    validation_loss_pct: float
    validation_violating_runs: int
    evaluation: dict | None
    mpc_evaluation: dict | None
    parameters: int | None
    leaves: int | None
    seconds: dict
    validation_states: np.ndarray
    evaluation_states: np.ndarray
    trajectory_starts: np.ndarray
    round_starts: np.ndarray
    models: list = field(default_factory=list, repr=False)
    margin_search: list = field(default_factory=list)
    validation_exceeding_runs: int | None = None
    safety_augmentation: dict | None = None
    certification: dict | None = None


def tree_size(model):
    """``(leaves, parameters)`` of a fitted symbolic tree (summed over a :class:`ChannelTrees`' trees),
    ``(None, None)`` for another model."""
    from .._estimator import SymbolicTreeRegressor
    from .channels import ChannelTrees

    if isinstance(model, ChannelTrees):
        sizes = [tree_size(e) for e in model.estimators_]
        if any(s[0] is None for s in sizes):
            return None, None
        return sum(s[0] for s in sizes), sum(s[1] for s in sizes)
    if not isinstance(model, SymbolicTreeRegressor):
        return None, None
    tree = model.tree_
    clip = getattr(model, "clip_bounds_", None)
    n_clip = 0 if clip is None else int(np.isfinite(clip).sum())
    leaves = np.asarray(tree.children_left) < 0
    nnz = int(np.count_nonzero(np.asarray(tree.coef)[leaves]))
    if np.any(getattr(tree, "is_oblique", False)):
        normals = np.asarray(tree.split_normal)[~leaves]
        return int(leaves.sum()), nnz + int(np.count_nonzero(normals)) + len(normals) + n_clip
    return int(leaves.sum()), nnz + 2 * int((~leaves).sum()) + n_clip


def _disjoint(name_a, A, name_b, B):
    A, B = np.atleast_2d(A), np.atleast_2d(B)
    if not len(A) or not len(B):
        return
    shared = {tuple(r) for r in A.tolist()} & {tuple(r) for r in B.tolist()}
    if shared:
        raise ValueError(f"The {name_a} and the {name_b} share {len(shared)} start state(s), e.g. "
                         f"{next(iter(shared))}: the final validation must not be measured where a "
                         "choice was made. Give `seeds` different values per use.")


def learn_law(case, estimator, *, n_samples=1000, box=None, trajectories=0, trajectory_steps=None,
              state_margin=None, own_trajectories=True, drop_violated=False, margin_search=None,
              select_by="violations", max_loss_pct=None, search=None, rounds=0, round_runs=40,
              round_steps=None, n_validation=20, n_evaluation=50, test_size=0.2, continuous=False,
              safety_augmentation=None, certify=None, confidence=0.95, store=None, n_jobs=None, seeds=None):
    """Learn a law from an MPC: labels, selection, on-policy rounds, final validation.

    Parameters
    ----------
    case : CaseStudy or NonlinearMPC
        The plant, its MPC and the closed-loop experiment; an MPC alone is made a case with
        :func:`as_case` (its system, its state bounds as the box, 30 steps).
    estimator : estimator
        An unfitted model with ``fit(X, y[, sample_weight])``, e.g. a
        :class:`~sktree_symbolic.SymbolicTreeRegressor` with ``clip_bounds`` at the input bounds.
    n_samples : int, default=1000
        Latin-hypercube states to label.
    box : array-like of shape (n_law_inputs, 2), default=None
        Where the hypercube lies; default ``case.law_bounds``.
    trajectories : int, default=0
        MPC closed loops whose states and actions are added as labels.
    trajectory_steps : int, default=None
        Actions per such loop; default ``case.n_steps``.
    state_margin : float or array-like, default=None
        Label with :meth:`NonlinearMPC.tightened` by this margin (the law's error then has room
        inside the bounds); losses and violations are still measured against the case's MPC.
        With ``margin_search``, the margin the search starts from.
    own_trajectories : bool, default=True
        With a margin, the trajectory labels are the tightened MPC's own closed loops;
        otherwise the case's MPC trajectories relabelled.
    drop_violated : bool, default=False
        Drop the hypercube labels where the case's MPC's own prediction leaves the state bounds
        (states no closed loop of the MPC visits, e.g. most of the quadcopter's box).
    margin_search : dict, default=None
        Choose the label tightening per group of states by validation closed loops:
        ``{name: (state indices, margins)}``, e.g. ``{"x wall": ([0], [0.0, 0.05]),
        "angles": ([6, 8], [0.0, 0.01, 0.02])}``. From ``state_margin`` (default 0), group by
        group in the dict's order, each margin of the group is tried with the other groups at
        their current choice: the labels of that tightened MPC (hypercube and trajectories, as
        above) fit a clone of ``estimator``, whose closed loops from the validation start
        states are ranked by ``select_by``; the best margin of the group is kept (the current
        one on a tie). ``report.margin_search`` has one row per margin vector tried.
    select_by : {"violations", "excess"}, default="violations"
        How validation closed loops rank laws in the margin search, the settings ``search`` and
        the rounds: ``"violations"`` first no run leaving a bound where the MPC's run does not,
        then the lowest mean loss; ``"excess"`` (:func:`excess_rank`) first a loss within
        ``max_loss_pct``, then the fewest runs whose excess is beyond the MPC's, then the loss.
    max_loss_pct : float, default=None
        The loss cap of ``select_by="excess"`` (percent; ``None``: none).
    search : dict, default=None
        Settings to choose by validation closed loops (see :meth:`Imitation.select`).
    rounds : int, default=0
        On-policy rounds (:meth:`Imitation.rounds`).
    round_runs, round_steps : int, default=40, None
        Closed loops per round and actions per loop (default ``case.n_steps``).
    n_validation : int, default=20
        Validation start states.
    n_evaluation : int, default=50
        Evaluation start states of the final validation (0: none).
    test_size : float, default=0.2
        Share of the hypercube labels held out for ``test_mae``.
    continuous : bool, default=False
        Measure the state-bound excess along the continuous trajectories (see :class:`Imitation`),
        in the validation ranks and the final validation.
    safety_augmentation : dict or list of dict, default=None
        Also validate the chosen law inside a :class:`~sktree_symbolic.mpc.SafetyAugmentedPolicy`
        with these options (one dict per augmented law, e.g. ``{"initial": "mpc"}``): the plain
        and augmented laws are ranked by ``select_by`` on the validation start states
        (:meth:`Imitation.augment`; an augmented law whose actions are less than half the law's
        own is not eligible) and the best is returned (the plain one on a tie). The final
        validation then measures the plain law and the best augmented law;
        ``report.safety_augmentation`` has the rows and both evaluations.
    certify : float or None, default=None
        After the law is chosen, refit its trees on the labels and weights it was fitted on by
        the exact search, at most this many seconds per tree (:func:`~sktree_symbolic.mpc.certify_law`:
        over 32 candidate thresholds, then over all thresholds if that is proven in time). The
        final validation measures the refitted law beside the chosen one, from the same start
        states; ``report.certification`` has the fits (proven or not, the gap) and its figures.
        The returned law is the chosen one.
    confidence : float, default=0.95
        Level of the Clopper-Pearson bounds of the final validation's rates.
    store, n_jobs, seeds
        As in :class:`Imitation`.

    Returns
    -------
    law : TreePolicy or estimator
        :func:`law_of` the chosen model.
    report : ImitationReport

    Raises
    ------
    ValueError
        If the evaluation start states share a state with the validation, trajectory or round
        start states (seeds that collide), or a margin search is malformed.

    Examples
    --------
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.mpc import double_integrator, learn_law
    >>> case = double_integrator()
    >>> tree = SymbolicTreeRegressor(max_depth=1, basis="linear", method="greedy",
    ...                              clip_bounds=[[-1.0, 1.0]])
    >>> law, report = learn_law(case, tree, n_samples=60, n_validation=2, n_evaluation=2)
    >>> report.evaluation["n_failed"], report.chosen_round
    (0, 0)
    """
    from sklearn.base import clone
    from sklearn.model_selection import train_test_split

    if isinstance(case, NonlinearMPC):
        case = as_case(case)
    if select_by not in ("violations", "excess"):
        raise ValueError(f"`select_by` must be 'violations' or 'excess'; got {select_by!r}.")
    rank = _rank if select_by == "violations" else excess_rank(max_loss_pct)
    nx = case.system.n_states
    groups = _margin_groups(margin_search, nx)
    stages = Imitation(case, store=store, n_jobs=n_jobs, seeds=seeds, n_validation=n_validation,
                       continuous=continuous)
    seeds = stages.seeds
    base = stages.hypercube(n_samples, box)
    keep = ~base.violated if (drop_violated and base.violated is not None) else np.ones(len(base.X), bool)
    traj_starts = stages.trajectory_starts(trajectories) if trajectories else np.empty((0, nx))

    def training_set(margin):
        """Labels of the case's MPC tightened by ``margin`` (``None`` or zeros: the case's MPC)."""
        margin = None if margin is None or not np.any(margin) else np.asarray(margin, dtype=float)
        labeller = case.controller if margin is None else case.controller.tightened(margin)
        # the dropped rows are never labelled again
        U_cube = base.U[keep] if margin is None else stages.relabel(base.X[keep], labeller)
        X_tr, X_te, U_tr, U_te = train_test_split(base.X[keep], U_cube, test_size=test_size,
                                                  random_state=seeds.split)
        n_cube, n_traj, n_traj_failed = len(X_tr), 0, 0
        if trajectories:
            if margin is not None and not own_trajectories:
                X_t, _, n_traj_failed = stages.trajectories(trajectories, trajectory_steps)
                U_t = stages.relabel(X_t, labeller)
            else:
                X_t, U_t, n_traj_failed = stages.trajectories(trajectories, trajectory_steps, labeller)
            X_tr, U_tr = np.vstack([X_tr, X_t]), np.vstack([U_tr, U_t])
            n_traj = len(U_t)
        return dict(margin=margin, labeller=labeller, X_tr=X_tr, U_tr=U_tr, X_te=X_te, U_te=U_te,
                    n_cube_train=n_cube, n_traj_labels=n_traj, n_traj_failed=n_traj_failed)

    start = np.zeros(nx) if state_margin is None else np.broadcast_to(
        np.asarray(state_margin, dtype=float), (nx,)).copy()
    margin_rows = []
    if groups:
        start = stages.margins(estimator, groups, training_set, start, rank, margin_rows)
    data = training_set(start)
    X_tr, U_tr, n_cube_train = data["X_tr"], data["U_tr"], data["n_cube_train"]
    settings, selection, tw = {}, [], None
    if search:
        model, settings, selection = stages.select(estimator, search, X_tr, U_tr, n_cube_train, rank=rank)
        tw = settings.get("trajectory_weight")
    else:
        t0 = time.perf_counter()
        model = _fit(clone(estimator), X_tr, U_tr)
        stages._timed("selection", t0)
    weights = training_weights(tw, n_cube_train, len(X_tr))
    best, round_rows, models, training = stages.rounds(
        model, X_tr, U_tr, rounds, n_runs=round_runs, n_steps=round_steps, controller=data["labeller"],
        sample_weight=weights, new_weight=1.0 if tw is None else tw, rank=rank, return_training=True)
    certification = None
    if certify is not None:
        t0 = time.perf_counter()
        certified, cert_rows = certify_law(best, training[0], training[1], training[2], time_limit=certify)
        certification = dict(estimator=certified, rows=cert_rows, time_limit=float(certify),
                             seconds=time.perf_counter() - t0, n_train=int(len(training[0])))
    chosen = next(r["round"] for r in round_rows if r["chosen"])
    law = plain_law = law_of(best)
    augmented, aug_rows = None, []
    if safety_augmentation is not None:
        row = round_rows[chosen]
        law, aug_rows = stages.augment(plain_law, safety_augmentation, rank, plain=dict(
            loss=row["validation_loss_pct"], violating=row["validation_violating_runs"],
            exceeding=row["validation_exceeding_runs"]))
        # the augmented law best by the rank, evaluated beside the plain one
        i_aug = best_augmented(aug_rows, rank)
        augmented = law if law is not plain_law else stages.augmented_law(
            plain_law, aug_rows[i_aug]["options"])
    lo, hi = case.system.input_bounds[:, 0], case.system.input_bounds[:, 1]
    X_te, U_te = data["X_te"], data["U_te"]

    def clipped_mae(model):
        pred = np.asarray(model.predict(X_te), dtype=float).reshape(len(X_te), -1)
        return np.mean(np.abs(np.clip(pred, lo, hi) - U_te), axis=0).tolist() if len(X_te) else []

    test_mae = clipped_mae(best)
    if certification is not None:
        certification["test_mae"] = clipped_mae(certification["estimator"])
        certification["leaves"], certification["parameters"] = tree_size(certification["estimator"])
    V0 = stages.validation_states()
    R0 = stages.round_starts(rounds, round_runs)
    evaluation = mpc_evaluation = None
    E0 = np.empty((0, nx))
    if n_evaluation:
        E0 = stages.evaluation_states(n_evaluation)
        for name, starts in (("validation start states", V0), ("trajectory start states", traj_starts),
                             ("on-policy round start states", R0)):
            _disjoint("evaluation start states", E0, name, starts)
        laws = {"law": law} if augmented is None else {"plain": plain_law, "augmented": augmented}
        if certification is not None:
            laws["certified"] = law_of(certification["estimator"])
        _, metrics = stages.evaluate(laws, E0, confidence=confidence)
        if certification is not None:
            certification["evaluation"] = metrics["certified"]
        if augmented is not None:
            metrics["law"] = metrics["augmented" if law is augmented else "plain"]
        evaluation, mpc_evaluation = metrics["law"], metrics["mpc"]
    leaves, parameters = tree_size(best)
    labels = dict(n_hypercube=int(n_samples), n_hypercube_labelled=int(base.n_samples),
                  n_hypercube_failed=int(base.n_failed),
                  failed_status={str(k): int(v) for k, v in zip(
                      *np.unique(base.failed_status.astype(str), return_counts=True), strict=True)},
                  n_violated=int(base.n_violated), n_dropped_violated=int((~keep).sum()),
                  n_trajectory_runs=int(trajectories),
                  n_trajectory_labels=int(data["n_traj_labels"]),
                  n_trajectory_failed=int(data["n_traj_failed"]),
                  n_train=int(len(X_tr)), n_test=int(len(X_te)),
                  state_margin=None if data["margin"] is None else data["margin"].tolist(),
                  own_trajectories=bool(own_trajectories), hypercube_from_store=bool(
                      base.n_chunks_loaded and not base.n_chunks_solved))
    chosen_row = round_rows[chosen]
    safety = None
    if augmented is not None:
        safety = dict(rows=aug_rows, chosen=bool(law is augmented), size=augmented.size(parameters),
                      plain_evaluation=metrics.get("plain") if n_evaluation else None,
                      augmented_evaluation=metrics.get("augmented") if n_evaluation else None)
    report = ImitationReport(
        estimator=best, labels=labels, test_mae=test_mae, selection=selection,
        settings=jsonable_settings(settings), rounds=round_rows, chosen_round=int(chosen),
        validation_loss_pct=chosen_row["validation_loss_pct"],
        validation_violating_runs=chosen_row["validation_violating_runs"], evaluation=evaluation,
        mpc_evaluation=mpc_evaluation, parameters=parameters, leaves=leaves, seconds=dict(stages.seconds),
        validation_states=V0, evaluation_states=E0, trajectory_starts=traj_starts, round_starts=R0,
        models=models, margin_search=margin_rows,
        validation_exceeding_runs=chosen_row["validation_exceeding_runs"], safety_augmentation=safety,
        certification=certification)
    return law, report


def _margin_groups(margin_search, nx):
    """``margin_search`` checked: a list of ``(name, indices, margins)``."""
    if margin_search is None:
        return []
    if not isinstance(margin_search, dict) or not margin_search:
        raise ValueError("`margin_search` must be a non-empty dict {name: (state indices, margins)}, e.g. "
                         f"{{'x wall': ([0], [0.0, 0.05])}}; got {margin_search!r}.")
    out = []
    for name, spec in margin_search.items():
        try:
            idx, values = spec
            idx = [int(i) for i in np.atleast_1d(idx)]
            values = [float(v) for v in np.atleast_1d(values)]
        except (TypeError, ValueError):
            raise ValueError(f"`margin_search[{name!r}]` must be a pair (state indices, margins); got "
                             f"{spec!r}.") from None
        if not idx or any(i < 0 or i >= nx for i in idx):
            raise ValueError(f"`margin_search[{name!r}]` names states {idx}; the case has states "
                             f"0..{nx - 1}.")
        if not values or any(not np.isfinite(v) or v < 0 for v in values):
            raise ValueError(f"`margin_search[{name!r}]` margins must be finite and nonnegative; got "
                             f"{values}.")
        out.append((str(name), idx, values))
    return out


def as_case(controller, *, box=None, n_steps=30, initial_box=None, settle_band=None, name=None):
    """A :class:`CaseStudy` for an MPC alone: its system as the plant, ``box`` (default the
    system's state bounds) as the box of states, ``n_steps`` actions per closed loop of the
    MPC's step.

    Examples
    --------
    >>> from sktree_symbolic.mpc import as_case, double_integrator
    >>> case = as_case(double_integrator().controller, n_steps=20)
    >>> case.dt, case.n_steps
    (1.0, 20)
    """
    if not isinstance(controller, NonlinearMPC):
        raise TypeError(f"`controller` must be a NonlinearMPC; got {type(controller).__name__}.")
    system = controller.system
    box = system.state_bounds if box is None else np.asarray(box, dtype=float)
    return CaseStudy(name=name or system.name, system=system, controller=controller,
                     setpoint=controller.setpoint.copy(), state_bounds=np.asarray(box, dtype=float),
                     x0=controller.setpoint.copy(), dt=controller.step,
                     n_steps=_positive_int(n_steps, "n_steps"),
                     initial_box=None if initial_box is None else np.asarray(initial_box, dtype=float),
                     settle_band=None if settle_band is None else np.asarray(settle_band, dtype=float))

