"""
Choosing depth and penalties with GridSearchCV
==============================================

:class:`~sktree_symbolic.SymbolicTreeRegressor` is a scikit-learn estimator,
so :class:`~sklearn.model_selection.GridSearchCV` tunes ``max_depth``,
``split_penalty`` and ``coef_penalty`` like any other parameter. The score is
the (negated) mean absolute error, the loss the tree minimises.
"""

import matplotlib.pyplot as plt
import numpy as np
from sklearn.model_selection import GridSearchCV, KFold

from sktree_symbolic import SymbolicTreeRegressor

rng = np.random.default_rng(1)
X = np.sort(rng.uniform(0, 1, 60)).reshape(-1, 1)
x = X[:, 0]
y = np.where(x < 0.35, 1 + x, np.where(x < 0.7, 2 - 2 * x**2, 0.5 + x)) + 0.02 * rng.normal(size=60)

grid = GridSearchCV(
    SymbolicTreeRegressor(basis="polynomial", method="exact"),
    param_grid={
        "max_depth": [0, 1, 2],
        "split_penalty": [0.0, 1e-2, 1e-1],
        "coef_penalty": [1e-4, 1e-2],
    },
    scoring="neg_mean_absolute_error",
    cv=KFold(3, shuffle=True, random_state=0),
).fit(X, y)
print("best:", grid.best_params_, f"CV MAE {-grid.best_score_:.4f}")
print(grid.best_estimator_.export_text())

# %%
# Cross-validated MAE by depth and split penalty (at the best
# ``coef_penalty``): deeper trees help until the third regime is captured, and
# a large split penalty prunes splits that do not pay for themselves.
res = grid.cv_results_
best_cp = grid.best_params_["coef_penalty"]
fig, ax = plt.subplots()
for sp in grid.param_grid["split_penalty"]:
    depths, maes = [], []
    for i, params in enumerate(res["params"]):
        if params["split_penalty"] == sp and params["coef_penalty"] == best_cp:
            depths.append(params["max_depth"])
            maes.append(-res["mean_test_score"][i])
    ax.plot(depths, maes, "o-", label=f"split_penalty={sp:g}")
ax.set_xlabel("max_depth")
ax.set_ylabel("CV mean absolute error")
ax.set_xticks([0, 1, 2])
ax.legend()
plt.show()
