"""
Two features and their partition
================================

With several features every split picks a feature and a threshold. A target
with three regimes over two inputs, learned with affine leaves; the partition
plot shows the leaf rectangles over the prediction's colour map.
"""

import matplotlib.pyplot as plt
import numpy as np

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.plotting import plot_partition, plot_tree

rng = np.random.default_rng(0)
X = rng.uniform(0, 1, size=(60, 2))
y = np.select(
    [X[:, 0] < 0.4, X[:, 1] < 0.6],
    [1 + 2 * X[:, 1], 3 - 2 * X[:, 0]],
    default=0.5 + X[:, 0] + X[:, 1],
)

model = SymbolicTreeRegressor(max_depth=2, basis="linear", split_penalty=1e-2, method="exact")
model.fit(X, y)
print(model.export_text())
print(f"{model.get_n_leaves()} leaves, optimal: {model.is_optimal_}, {model.solve_time_:.2f} s")

# %%
# The leaf regions in the (x0, x1) plane, the data coloured by their target on
# the same scale:
ax = plot_partition(model, X, y)
plt.show()

# %%
# And the tree:
fig, ax = plt.subplots(figsize=(9, 4))
plot_tree(model, ax=ax)
plt.show()
