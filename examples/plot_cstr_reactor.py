"""
The paper's reactor, end to end
===============================

The case study of "Discovering interpretable piecewise nonlinear model
predictive control laws via symbolic decision trees" (Ilias Mitrai): an
isothermal CSTR with a third-order reaction, controlled by a nonlinear MPC.
We label 50 states with the MPC's first move, learn a depth-2 symbolic tree in
the paper's basis, read the law, and run it in closed loop against the MPC.
"""

# %%
# Dynamics and MPC
# ----------------
# :func:`~sktree_symbolic.mpc.isothermal_cstr` builds the plant
# ``dx/dt = F/V (x_f - x) - k x^3`` and the paper's MPC (CasADi + IPOPT).
import matplotlib.pyplot as plt
import numpy as np

from sktree_symbolic import SymbolicTreeRegressor
from sktree_symbolic.mpc import generate_dataset, grid_states, isothermal_cstr, simulate_closed_loop
from sktree_symbolic.plotting import plot_partition, plot_tree

case = isothermal_cstr()
print(case.description)
print("MPC action at x = 0.8:", case.controller([0.8]))

# %%
# Data: the MPC's first move on 50 grid states
# --------------------------------------------
data = generate_dataset(case.controller, grid_states(case.state_bounds, 50), progress=False)
X, u = data.X, data.U[:, 0]
print(X.shape, u.shape)

# %%
# The symbolic tree
# -----------------
# The paper's setting: depth 2, the 19 basis functions of its Table 1,
# ``lambda_c = lambda_m = 2e-4`` (on the mean error), coefficients in
# ``[-100, 100]`` and predictions in ``[-1000, 1000]``. ``method="exact"``
# reaches the MILP's global optimum in a fraction of a second here.
model = SymbolicTreeRegressor(
    max_depth=2,
    basis="paper",
    split_penalty=2e-4,
    coef_penalty=2e-4,
    coef_bound=100,
    prediction_bounds=(-1000, 1000),
    method="exact",
).fit(X, u)
print(model.export_text(precision=4))
print(f"objective {model.objective_:.7f}, proven optimal: {model.is_optimal_}, "
      f"{model.solve_time_:.2f} s")

# %%
# The tree with its leaf formulas:
fig, ax = plt.subplots(figsize=(12, 5))
plot_tree(model, ax=ax, precision=3, terms_per_line=2, fontsize=9)
plt.show()

# %%
# The learned law against the MPC labels, with the leaf intervals:
ax = plot_partition(model, X, u)
ax.set_xlabel("concentration x")
ax.set_ylabel("feed flow F (L/min)")
plt.show()

# %%
# Closed loop
# -----------
# Both laws drive the true (continuous) plant from ``x0 = 0.75`` to the set
# point 0.6, sampled every 0.1 min. The tree needs no optimisation at run
# time.
sim_mpc = simulate_closed_loop(case.system, case.controller, case.x0, dt=0.1, t_final=10.0)
sim_tree = simulate_closed_loop(case.system, model, case.x0, dt=0.1, t_final=10.0,
                                setpoint=case.setpoint)
print(f"IAE: MPC {sim_mpc.iae:.4f}, tree {sim_tree.iae:.4f} "
      f"({100 * (sim_tree.iae / sim_mpc.iae - 1):+.1f}%)")
print(f"time per action: MPC {np.median(sim_mpc.action_time) * 1e3:.2f} ms, "
      f"tree {np.median(sim_tree.action_time) * 1e3:.3f} ms")

fig, (ax_x, ax_u) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
ax_x.plot(sim_mpc.t, sim_mpc.x[:, 0], label="MPC")
ax_x.plot(sim_tree.t, sim_tree.x[:, 0], "--", label="symbolic tree")
ax_x.axhline(case.setpoint[0], color="gray", lw=0.8)
ax_x.set_ylabel("x")
ax_x.legend()
ax_u.step(sim_mpc.t[:-1], sim_mpc.u[:, 0], where="post")
ax_u.step(sim_tree.t[:-1], sim_tree.u[:, 0], "--", where="post")
ax_u.set_ylabel("F (L/min)")
ax_u.set_xlabel("time (min)")
plt.show()
