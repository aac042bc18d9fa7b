"""``python -m sktree_symbolic``: fit a small symbolic tree and print it.

The data are 30 samples of a law with two regimes, ``y = 1 + 2 x^2`` below
``x = 0.5`` and ``y = 3 - x`` above it; the depth-2 tree recovers both
expressions and proves the tree optimal.
"""

import numpy as np

from . import SymbolicTreeRegressor


def main():
    X = np.linspace(0.0, 1.0, 30).reshape(-1, 1)
    y = np.where(X[:, 0] < 0.5, 1.0 + 2.0 * X[:, 0] ** 2, 3.0 - X[:, 0])
    model = SymbolicTreeRegressor(max_depth=2, basis="polynomial", split_penalty=1e-3).fit(X, y)
    print("Symbolic decision tree for y = 1 + 2x^2 (x < 0.5), 3 - x (x >= 0.5):")
    print(model.export_text())
    print(f"objective {model.objective_:.6g}, proven optimal: {model.is_optimal_}, "
          f"gap {model.mip_gap_:.2g}, solved in {model.solve_time_:.2f} s "
          f"({model.n_variables_} variables, {model.n_binary_} binary, "
          f"{model.n_constraints_} constraints)")


if __name__ == "__main__":
    main()
