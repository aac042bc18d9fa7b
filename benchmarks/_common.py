"""Settings, data and helpers that several benchmark scripts share.

Scripts import this module and the package, never each other's scripts (nor
``tests/``): ``tests/test_benchmarks_imports.py`` checks that the imports
between ``benchmarks/`` files form no circle. Every script is run as
``python benchmarks/<script>.py`` (its folder is then on ``sys.path``, so
``from _common import ...`` works).
"""

from __future__ import annotations

import datetime
import os
import platform
import time

import numpy as np

# -- the paper's settings -----------------------------------------------------

SETTINGS = {
    # our reading of the paper, which reproduces its Table 1: penalties on the
    # mean error equal to 1e-2 on the summed error of 50 samples
    "paper-reproduction": dict(split_penalty=2e-4, coef_penalty=2e-4),
    # lambda_c = lambda_m = 1e-2 on the mean error, as printed
    "as-printed": dict(split_penalty=1e-2, coef_penalty=1e-2),
}
"""The paper's two readings of its penalties (``split_penalty``, ``coef_penalty``)."""


# -- data ---------------------------------------------------------------------

def cstr_grid_labels(n_states):
    """States and first MPC moves of the paper's isothermal reactor on an even grid.

    ``n_states`` grid points over the case's state box (the paper uses 50);
    returns ``X`` (float64, ``(n, 2)``) and ``y`` (float64, ``(n,)``).
    """
    from sktree_symbolic.mpc import generate_dataset, grid_states, isothermal_cstr

    case = isothermal_cstr()
    data = generate_dataset(case.controller, grid_states(case.state_bounds, n_states), progress=False)
    return np.asarray(data.X, dtype=np.float64), np.asarray(data.U[:, 0], dtype=np.float64)


def synthetic_data(n_samples, n_features, seed=0):
    """A saturated piecewise-nonlinear law of ``n_features`` states, uniform in [0.1, 0.9]."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(0.1, 0.9, size=(n_samples, n_features))
    drive = 4.0 * (X[:, 0] - 0.5) + (np.sin(6.0 * X[:, 1]) if n_features > 1 else 0.0)
    if n_features > 2:
        drive = drive + 2.0 * np.abs(X[:, 2] - 0.4)
    return X, np.clip(drive, -1.0, 1.0)


GAINS = [np.array([2.0, 1.0, 0.5, -0.5, 0.3, -0.2]),
         np.array([-1.0, 1.5, -0.5, 0.8, -0.3, 0.4])]
SCALES = [1.0, 50.0]


def make_law(n, p, n_outputs, seed=0):
    """States in [-1, 1]^p and ``n_outputs`` saturated control actions.

    Output ``o`` is ``SCALES[o] * clip(X @ GAINS[o][:p] + 0.5 x0 x_{p-1} - 0.3 x_{o mod p}^2,
    -1, 1)``: a saturated, mildly nonlinear law, the second output 50 times the first's
    scale. One output is returned as a vector.
    """
    rng = np.random.RandomState(seed)
    X = rng.uniform(-1.0, 1.0, size=(n, p))
    cols = []
    for o in range(n_outputs):
        v = X @ GAINS[o][:p] + 0.5 * X[:, 0] * X[:, p - 1] - 0.3 * X[:, o % p] ** 2
        cols.append(SCALES[o] * np.clip(v, -1.0, 1.0))
    Y = np.column_stack(cols)
    return X, (Y[:, 0] if n_outputs == 1 else Y)


def snap(X_train, X_test, n_thresholds):
    """Both sets with each feature snapped to ``n_thresholds + 1`` training-quantile levels.

    Every method then sees the same ``n_thresholds`` candidate thresholds per
    feature and node at most.
    """
    levels = np.linspace(0.0, 1.0, n_thresholds + 1)
    out = []
    for X in (X_train, X_test):
        Z = np.empty_like(X)
        for f in range(X.shape[1]):
            grid = np.quantile(X_train[:, f], levels)
            Z[:, f] = grid[np.abs(X[:, f][:, None] - grid[None, :]).argmin(axis=1)]
        out.append(Z)
    return out


# -- timing and reporting -------------------------------------------------------

def timed(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` and its wall and CPU seconds: ``(result, wall, cpu)``.

    The CPU seconds are this process's (every thread); on a loaded machine the
    wall time grows and the CPU time does not, so records carry both.
    """
    start, cpu = time.perf_counter(), time.process_time()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - start, time.process_time() - cpu


def fmt(value, spec=".4g", none="-"):
    """``value`` formatted by ``spec`` for a table: ``none`` for None, yes/no for a bool."""
    if value is None:
        return none
    if isinstance(value, bool):
        return "yes" if value else "no"
    return format(value, spec)


def cpu_model():
    """The processor's model name (``/proc/cpuinfo``), or platform's guess."""
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine_info(**extra):
    """CPU, core count, Python, load average and time (UTC), plus ``extra`` fields.

    The load average is part of the record because two CPU-bound processes on
    two cores halve each other's speed.
    """
    try:
        load = os.getloadavg()
    except OSError:
        load = None
    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "load_average": load,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        **extra,
    }
