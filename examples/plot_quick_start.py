"""
Quick start: a two-regime law, learned exactly
==============================================

Fit a depth-2 :class:`~sktree_symbolic.SymbolicTreeRegressor` to data with two
regimes, a quadratic one and a linear one, read the law it learned and check
its optimality certificate.
"""

# %%
# The data: ``y = 1 + 2 x^2`` below ``x = 0.5`` and ``y = 3 - x`` above, with
# a little noise.
import matplotlib.pyplot as plt
import numpy as np

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.plotting import plot_partition

rng = np.random.default_rng(0)
X = np.linspace(0, 1, 40).reshape(-1, 1)
y = np.where(X[:, 0] < 0.5, 1 + 2 * X[:, 0] ** 2, 3 - X[:, 0]) + 0.01 * rng.normal(size=40)

# %%
# Fit. ``method="exact"`` runs the branch-and-bound dynamic program, which
# reaches the same global optimum as the MILP and is much faster on one
# feature. ``split_penalty`` makes every split pay for itself: here one split
# is enough, so the tree stops at depth 1 although ``max_depth=2``.
model = SymbolicTreeRegressor(
    max_depth=2, basis="polynomial", split_penalty=1e-2, coef_penalty=1e-4, method="exact"
).fit(X, y)
print(model.export_text())

# %%
# The certificate: the objective of the returned tree, the lower bound the
# search proved, and whether they match.
print(f"objective {model.objective_:.5f}, bound {model.objective_bound_:.5f}, "
      f"optimal {model.is_optimal_}, {model.solve_time_:.2f} s")

# %%
# The same problem as the paper's mixed-integer linear program, solved by
# HiGHS (``method="milp"``, the default): the same optimum, certified by the
# MILP solver, with the size of the model it solved.
milp = SymbolicTreeRegressor(
    max_depth=2, basis="polynomial", split_penalty=1e-2, coef_penalty=1e-4, method="milp",
    time_limit=60,
).fit(X, y)
print(f"MILP objective {milp.objective_:.5f}, gap {milp.mip_gap_:.1e}, "
      f"{milp.n_variables_} variables ({milp.n_binary_} binary), "
      f"{milp.n_constraints_} constraints, {milp.solve_time_:.2f} s")

# %%
# The law as a formula (sympy) and as LaTeX:
print(model.to_sympy(precision=3))
print(model.to_latex(precision=3))

# %%
# The prediction, the leaf intervals and the data.
ax = plot_partition(model, X, y)
ax.set_title("Two leaves, one threshold")
plt.show()
