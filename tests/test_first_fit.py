"""A process's first fit loads nothing: importing the estimator did (docs/first_fit.md).

Timing-free: the checks read numba's dispatchers (which signatures are loaded,
how many came from the disk cache) and ``sys.modules`` in a fresh process.
"""

import json
import os
import subprocess
import sys

import pytest

pytest.importorskip("numba")

# In a fresh process: the compiled entry points' signatures and numba's cache counters after
# ``from sktree_symbolic import SymbolicTreeRegressor``, then after one fit of each method.
_PROBE = r"""
import json, sys
import sktree_symbolic
bare = sorted(m for m in ("numba", "sklearn", "sympy", "highspy", "scipy") if m in sys.modules)
import numpy as np
import numba
from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic import _simplex
from sktree_symbolic.solvers import _kernels

def dispatchers():
    return {f"{m.__name__}.{k}": v for m in (_simplex, _kernels) for k, v in vars(m).items()
            if isinstance(v, numba.core.registry.CPUDispatcher)}

def state():
    return {k: sorted(map(str, d.signatures)) for k, d in dispatchers().items()}

before, modules = state(), set(sys.modules)
rng = np.random.default_rng(0)
X = rng.uniform(0.1, 0.9, (60, 2))
y = np.clip(4 * (X[:, 0] - 0.5) + np.sin(6 * X[:, 1]), -1, 1)
for depth, method, n in ((2, "exact", 60), (3, "greedy", 60), (1, "milp", 20)):
    SymbolicTreeRegressor(max_depth=depth, method=method, basis="paper", split_penalty=1e-3,
                          coef_penalty=1e-3).fit(X[:n], y[:n])
after = state()
print(json.dumps(dict(
    bare=bare,
    loaded=sum(map(len, before.values())),
    new={k: [s for s in after[k] if s not in before[k]] for k in after if after[k] != before[k]},
    misses=sum(sum(d.stats.cache_misses.values()) for d in dispatchers().values()),
    modules=sorted(m for m in set(sys.modules) - modules if m.startswith(("sktree_symbolic", "sympy",
                                                                            "numba", "scipy", "highspy"))),
)))
"""


def _probe(**env):
    out = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True, timeout=600,
                         env={**os.environ, "NUMBA_DISABLE_JIT": "0", **env})
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_importing_the_estimator_loads_every_kernel_and_module_a_fit_uses():
    record = _probe()
    if record["misses"]:  # a cold cache (a fresh install) compiled them: now it is warm
        record = _probe()
    assert record["bare"] == []  # ``import sktree_symbolic`` alone stays light (the mpc workers)
    assert record["loaded"] > 0  # the import of the estimator loaded the compiled kernels
    # a fit of each method then neither compiles nor loads a kernel signature ...
    assert record["new"] == {}
    # ... every signature came from numba's disk cache (none compiled in the process) ...
    assert record["misses"] == 0
    # ... and imports nothing of the package or of the libraries it calls
    assert record["modules"] == []


def test_the_warm_up_can_be_switched_off_and_the_first_fit_then_loads_the_kernels():
    record = _probe(SKTREE_SYMBOLIC_WARM_UP="0")
    assert record["loaded"] == 0
    assert record["new"] != {}  # the first fit loaded them itself


def test_a_failing_warm_up_leaves_the_estimator_importable(monkeypatch):
    import sktree_symbolic
    from sktree_symbolic import _estimator

    calls = []

    def broken_fit(self, X, y, **kwargs):
        calls.append(self.method)
        raise RuntimeError("broken")

    monkeypatch.setattr(_estimator.SymbolicTreeRegressor, "fit", broken_fit)
    monkeypatch.delenv("SKTREE_SYMBOLIC_WARM_UP", raising=False)
    sktree_symbolic._warm_up(_estimator.SymbolicTreeRegressor)
    assert calls == ["exact", "greedy", "milp"]
