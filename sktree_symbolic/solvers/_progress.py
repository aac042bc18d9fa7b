"""The progress log of the exact search and the greedy fit (``verbose=True``).

A long search should not be a silent one. Like HiGHS's own log, a
:class:`Progress` prints a header and then, at a steady rhythm (at most one
line every :data:`INTERVAL` seconds of wall clock, and one last line when the
stage ends), the elapsed time, the leaf LPs solved, the leaf-cache hits, the
incumbent's objective, the proven lower bound and the gap. Objectives are
printed in the user's units, the scale of the fitted ``objective_``: the
solvers work on scaled data (:class:`~sktree_symbolic._problem.TreeProblem`),
and ``J = objective_scale * J'``.

The searches drive it through three hooks:

* :meth:`Progress.leaf` from :meth:`~sktree_symbolic.solvers._search.LeafCache.cost`,
  the one place every leaf LP of both solvers is solved or found in the cache
  (lines are only printed from here, so a line costs no extra clock read);
* :meth:`Progress.incumbent`, from
  :meth:`~sktree_symbolic.solvers._search.Search.offer_root` and wherever a
  solver holds a better tree of the whole problem;
* :meth:`Progress.phase`, a line naming the part of the stage that starts
  (greedy's lookahead and exact completion, the exact search's processes);
* :meth:`Progress.root`, from a search of the whole tree
  (:meth:`~sktree_symbolic.solvers._search.Search.solve` with ``is_root``):
  its :meth:`~sktree_symbolic.solvers._search.Search.root_lower_bound` is
  the bound of the lines, evaluated when a line is due, and not more often
  than :data:`BOUND_COST_SHARE` of the time allows (on 10^4 samples it reads
  every candidate's cached bounds and takes a noticeable fraction of a
  second).

The leaf hooks may be called from several threads (greedy evaluates
candidates in parallel on one shared cache), so the counters and the
printing are under one lock. With ``verbose=False`` no ``Progress`` exists
and the hooks cost one ``is not None`` test.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from ._search import cutoff

__all__ = ["Progress", "announce", "INTERVAL", "BOUND_COST_SHARE"]

INTERVAL = 1.0
"""Seconds of wall clock (``time.monotonic``) between two lines, at least."""

BOUND_COST_SHARE = 0.1
"""Largest share of the wall clock the progress lines may spend computing
the root's lower bound: after a bound that took ``t`` seconds the next one
waits ``t / BOUND_COST_SHARE`` seconds (the lines in between repeat it)."""

_COLUMNS = ("time", "leaf LPs", "cache hits", "incumbent", "bound", "gap")
_FORMAT = "{:>9} {:>11} {:>11} {:>19} {:>19} {:>8}"


def _objective(value):
    return "-" if value is None or not np.isfinite(value) else f"{value:.12g}"


def announce(stage):
    """The line ``"plan: <stage> (<solver>[, <share> of the time left][, started from <stage>])"``
    that :func:`sktree_symbolic.solvers.run` prints before each stage of a verbose fit."""
    details = [stage.solver]
    if stage.share is not None:
        details.append(f"{stage.share:.0%} of the time left")
    if stage.start is not None:
        details.append(f"started from {stage.start}")
    print(f"plan: {stage.name} ({', '.join(details)})", flush=True)


class Progress:
    """The progress lines of one solver stage (module docstring).

    Parameters
    ----------
    stage : str
        What runs, for the header (``"exact search"``, ``"greedy"``, ...).
    objective_scale : float
        ``J = objective_scale * J'``: the solver's (scaled) objectives times
        this are the user's (``problem.scaling.objective_scale``).
    description : str, default=""
        The problem, for the header (samples, features, depth).
    interval : float or None, default=None
        Seconds between two lines, at least; ``None``: :data:`INTERVAL`.
    deadline : Deadline or None, default=None
        The fit's clock: the bound is not read again when less than twice
        its last read's time is left, so the log does not delay a time-out.

    Attributes
    ----------
    n_solves, n_hits : int
        Leaf LPs solved and cache hits reported by every thread.
    best : float
        The incumbent's objective, scaled (``inf`` before the first).
    lower : float
        The best proven lower bound, scaled (0 before the first).
    """

    def __init__(self, stage, objective_scale, description="", interval=None, deadline=None):
        self.stage = stage
        self.objective_scale = float(objective_scale)
        self.interval = INTERVAL if interval is None else float(interval)
        self.lock = threading.Lock()
        self.n_solves = 0
        self.n_hits = 0
        self.best = np.inf
        self.lower = 0.0
        self.bound_known = False
        self._bound_source = None  # (depth, callable) of the search of the whole tree
        self._bound_next = 0.0  # monotonic time before which the bound is not recomputed
        self._bound_cost = 0.0  # seconds the last bound read took
        self.deadline = deadline
        self.t0 = time.monotonic()
        self._next = self.t0 + self.interval
        header = f"{stage}: {description}; " if description else f"{stage}: "
        self._print(header + "objectives in the fit's units (objective_)")
        self._print(_FORMAT.format(*_COLUMNS))

    @classmethod
    def for_problem(cls, problem, stage):
        """A ``Progress`` for ``problem`` when ``problem.settings.verbose``, else ``None``."""
        if not problem.settings.verbose:
            return None
        description = (f"{problem.n_samples} samples, {problem.X.shape[1]} features, "
                       f"max_depth {problem.max_depth}")
        return cls(stage, problem.scaling.objective_scale, description, deadline=problem.deadline)

    # --------------------------------------------------------------- hooks
    def leaf(self, hit):
        """One leaf cost: solved (``hit=False``) or from the cache; prints a line when due."""
        with self.lock:
            if hit:
                self.n_hits += 1
            else:
                self.n_solves += 1
            now = time.monotonic()
            if now >= self._next:
                self._next = now + self.interval
                self._line(now)

    def incumbent(self, value):
        """A tree of the whole problem costing ``value`` (scaled) is held; keeps the best."""
        with self.lock:
            self.best = min(self.best, float(value))

    def bound(self, value):
        """``value`` (scaled) is a proven lower bound on the optimum; keeps the best."""
        with self.lock:
            self._raise_bound(value)

    def root(self, depth, bound_source):
        """A search of the whole tree at ``depth`` starts; ``bound_source()`` bounds its optimum.

        Iterative deepening searches the root again at smaller depths, whose
        bounds are no bounds of the deeper optimum: only the deepest source
        is kept.
        """
        with self.lock:
            if self._bound_source is None or depth > self._bound_source[0]:
                self._bound_source = (depth, bound_source)

    def phase(self, name):
        """A line ``"<stage>: <name>"``: a new part of the stage starts (e.g. the exact completion)."""
        with self.lock:
            self._print(f"{self.stage}: {name}")

    def finish(self, report):
        """The last line: the stage's :class:`~sktree_symbolic.solvers.SolveReport`.

        Its objective and bound exactly (``-`` for no bound), as the fit
        reports them (``objective_bound_``), even where a line before showed
        a higher bound (read before the caches evicted what proved it).
        """
        with self.lock:
            if report.objective is not None:
                self.best = float(report.objective)
            self.bound_known = report.bound is not None
            self.lower = float(report.bound) if self.bound_known else 0.0
            self._line(time.monotonic(), final=report.status)

    # ------------------------------------------------------------ printing
    def _raise_bound(self, value):
        self.lower = max(self.lower, float(value))
        self.bound_known = True

    def _line(self, now, final=None):
        left = None if self.deadline is None else self.deadline.remaining()
        if (final is None and self._bound_source is not None and now >= self._bound_next
                and (left is None or left >= 2.0 * self._bound_cost)):
            start = time.perf_counter()
            self._raise_bound(self._bound_source[1]())
            self._bound_cost = time.perf_counter() - start
            self._bound_next = now + self._bound_cost / BOUND_COST_SHARE
        best = self.best if np.isfinite(self.best) else None
        lower = min(self.lower, self.best) if self.bound_known else None
        gap = "-"
        if best is not None and lower is not None:
            # Within the search's tolerance (improves) the bound is the objective.
            diff = 0.0 if lower >= cutoff(best) else best - lower
            gap = f"{100.0 * diff / abs(best) if diff > 0 else 0.0:.2f}%"
        scale = self.objective_scale
        line = _FORMAT.format(
            f"{now - self.t0:.2f}s", self.n_solves, self.n_hits,
            _objective(None if best is None else best * scale),
            _objective(None if lower is None else lower * scale), gap)
        self._print(line if final is None else f"{line}  {final}")

    @staticmethod
    def _print(text):
        print(text, flush=True)
