"""
Oblique splits on a saturated linear law
========================================

The law of a linear MPC whose input saturates, ``u = clip(-K x, -1, 1)``, is
affine inside the slanted band ``|K x| < 1`` and constant outside it. Its
regions are cut by the two lines ``K x = +-1``, which no axis-aligned split
follows: a tree of axis splits needs a staircase of many boxes to
approximate them. With ``split_type="oblique"`` a split is a hyperplane
``a . x >= b`` (at most ``ObliqueSplits(max_features=...)`` nonzero weights, the normal of
unit length), and a depth-2 tree with affine leaves holds the law exactly.
The gain is the LQR gain of the double integrator case study
(``K = [0.5198, 0.9400]``).
"""

import matplotlib.pyplot as plt
import numpy as np

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.plotting import plot_partition

K = np.array([0.5198, 0.9400])
g = np.linspace(-5, 5, 25)
X = np.array([(a, b) for a in g for b in g])
u = np.clip(-X @ K, -1, 1)

models = {}
for split_type in ("axis", "oblique"):
    model = SymbolicTreeRegressor(max_depth=2, basis="linear", coef_penalty=1e-4,
                                  method="greedy", split_type=split_type)
    models[split_type] = model.fit(X, u)
    mae = np.abs(model.predict(X) - u).mean()
    print(f"{split_type}: {model.get_n_leaves()} leaves, training MAE {mae:.2e}, "
          f"{model.solve_time_:.1f} s")

# %%
# The oblique tree: every split reads as a weighted sum of the states against a
# threshold, with the normal scaled to unit length (``0.48*x0 + 0.88*x1`` is
# the direction of ``K``).
print(models["oblique"].export_text(precision=3))

# %%
# The two partitions over the law: the axis tree's boxes cut across the band,
# the oblique tree's polygons follow its edges.
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
for ax, (split_type, model) in zip(axes, models.items(), strict=True):
    plot_partition(model, X, u, ax=ax)
    ax.set_title(f"{split_type} splits, depth 2")
fig.tight_layout()
plt.show()

# %%
# The generated code tests the same linear forms, summed in the same order as
# ``predict``, so it routes every state as ``predict`` does, also states exactly
# on a hyperplane:
print(models["oblique"].to_python())
