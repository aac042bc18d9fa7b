"""
A custom basis of your own functions
====================================

:class:`~sktree_symbolic.FunctionBasis` turns formulas written in ``x``
(read into sympy expressions without running them) into basis functions,
applied to every feature. Here the data follow an exponential decay in one
regime and a sine in the other; with those two functions in the basis the
tree recovers both formulas exactly, where a quadratic basis only
approximates them.
"""

import matplotlib.pyplot as plt
import numpy as np

from sktree_symbolic import FunctionBasis, SymbolicTreeRegressor

X = np.linspace(0, 3, 60).reshape(-1, 1)
x = X[:, 0]
y = np.where(x < 1.5, 2 * np.exp(-x), 0.5 + 0.3 * np.sin(3 * x))

basis = FunctionBasis(["x", "exp(-x)", "sin(3*x)", "x**2"])
print(basis.fit(X).get_feature_names_out())

custom = SymbolicTreeRegressor(max_depth=1, basis=basis, coef_penalty=1e-4, method="exact").fit(X, y)
quadratic = SymbolicTreeRegressor(max_depth=1, basis="polynomial", coef_penalty=1e-4,
                                  method="exact").fit(X, y)
print(custom.export_text())

# %%
# The law as a sympy expression, with the formulas as written:
print(custom.to_sympy(precision=4))

# %%
# Training MAE of each basis:
for name, m in [("FunctionBasis", custom), ("polynomial", quadratic)]:
    print(f"{name:>13}: MAE {np.mean(np.abs(m.predict(X) - y)):.2e}")

X_plot = np.linspace(0, 3, 400).reshape(-1, 1)
fig, ax = plt.subplots()
ax.plot(x, y, "k.", label="data")
ax.plot(X_plot[:, 0], custom.predict(X_plot), label="FunctionBasis tree")
ax.plot(X_plot[:, 0], quadratic.predict(X_plot), "--", label="polynomial tree")
ax.set_xlabel("x")
ax.set_ylabel("y")
ax.legend()
plt.show()
