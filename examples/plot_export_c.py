"""
Exporting a law to C
====================

A fitted tree is a few ``if`` statements and sums of basis functions, so it
compiles to a small, allocation-free C99 function. :func:`~sktree_symbolic.export.to_c`
writes it (with a header and a batch entry point),
:func:`~sktree_symbolic.export.compile_c` builds it with the system's C
compiler and loads it through ctypes, and :class:`~sktree_symbolic.TreePolicy`
wraps either backend as a plain ``x -> u`` callable.
"""

import matplotlib.pyplot as plt
import numpy as np

from sktree_symbolic import SymbolicTreeRegressor, TreePolicy
from sktree_symbolic.export import compile_c, find_c_compiler, to_c, to_python

X = np.linspace(0.1, 0.9, 40).reshape(-1, 1)
y = np.where(X[:, 0] < 0.5, 10 * np.exp(X[:, 0]), 30 - 20 * X[:, 0] ** 2)
model = SymbolicTreeRegressor(max_depth=1, basis="paper", coef_penalty=1e-3, method="exact").fit(X, y)
print(model.export_text())

# %%
# The C source (``code.header`` and ``code.source``):
code = to_c(model, function_name="control_law")
print(code.source)

# %%
# The same law as dependency-free Python (standard library ``math`` only):
print(to_python(model))

# %%
# Compile and compare with ``predict`` on a fine grid (this needs a C
# compiler: ``$CC``, ``cc``, ``gcc`` or ``clang``).
X_fine = np.linspace(0.1, 0.9, 1000).reshape(-1, 1)
u_predict = model.predict(X_fine)
if find_c_compiler() is not None:
    law = compile_c(code)
    u_c = np.ravel(law.predict(X_fine))
    print("one state:", law([0.3]))
else:  # pragma: no cover - machines without a C compiler
    law = TreePolicy(model, backend="python")
    u_c = np.array([law(x) for x in X_fine]).reshape(-1)
print(f"largest |C - predict| on 1000 states: {np.max(np.abs(u_c - u_predict)):.1e}")

fig, ax = plt.subplots()
ax.plot(X_fine[:, 0], u_predict, label="model.predict")
ax.plot(X_fine[:, 0], u_c, "--", label="compiled C")
ax.plot(X[:, 0], y, "k.", label="data")
ax.set_xlabel("x")
ax.set_ylabel("u")
ax.legend()
plt.show()
