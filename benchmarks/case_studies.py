"""Case studies beyond one state: learned laws against their MPC in closed loop.

A thin script over :mod:`sktree_symbolic.mpc.imitate` (the pipeline of the user guide's page
"Learn a law from your MPC"). One command per case (``--case all`` runs the first three)::

    python benchmarks/case_studies.py --case double_integrator [--quick]
    python benchmarks/case_studies.py --case exothermic_cstr
    python benchmarks/case_studies.py --case van_de_vusse_cstr
    python benchmarks/case_studies.py --case quadcopter [--quick]
    python benchmarks/case_studies.py --case all

For each case it

1. labels states with the case's MPC (``Imitation.hypercube``: a Latin hypercube over the
   law's box; ``Imitation.trajectories``: the MPC's closed loops from seeded initial states
   where the case asks for them), with joblib on at most ``--n-jobs`` (2) workers, every label
   kept in the label store ``<out>/<case>_store[_quick]/`` (a killed run resumes from it);
2. holds out 20 % of the hypercube labels as a test set, fits the symbolic tree (settings
   chosen by ``GridSearchCV`` over the case's grid, 3-fold, mean absolute error),
   linear-tree, CART, the sparse regression and an MLP (3 x 50 tanh, the neural approximate
   MPC of do-mpc's example) on the rest; where the case asks, on-policy rounds
   (``Imitation.rounds``) and the whole pipeline on tightened labels (``learn_law``);
3. runs the MPC and every law in closed loop from 50 seeded evaluation states from which
   the MPC is feasible (fewer with ``--quick``), every action clipped to the input bounds
   (``Imitation.evaluate``), and measures the closed-loop cost with the MPC's stage cost, the
   loss ``(J_law - J_MPC) / J_MPC``, state-bound violations, settling time and time per action
   (Python; C for the symbolic tree);
4. writes ``<out>/<case>/results.json``, the figures and the law (``to_python()`` of the fitted
   tree, then a clipping wrapper), and, unless ``--quick`` (or with ``--docs``), copies them to
   ``docs/case_studies/<case>/`` and rewrites ``docs/case_studies.md`` from every case's JSON
   there.

The symbolic trees have axis-aligned splits; the double integrator also gets a row with
``split_type="oblique"`` (greedy) and one with the LQR direction ``K x`` given as an extra
feature."""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import shlex
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_info  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
SEED_DATA, SEED_TRAJ, SEED_EVAL, SEED_SPLIT = 0, 7, 2026, 1
SEED_DAGGER, SEED_VALIDATION = 1000, 3000
"""Start states of the on-policy rounds (round r draws with SEED_DAGGER + r - 1) and of the
validation closed loops that choose a round; neither meets the 50 evaluation states (SEED_EVAL)."""

#: Per case: data, the symbolic tree's search grid, baselines' sizes, closed loop.
CASES = {
    "double_integrator": dict(
        lhs=3000, traj=0, traj_steps=0,
        quick=dict(lhs=150, traj=0, traj_steps=0, n_eval=6),
        tree_grid=dict(max_depth=[2, 3, 4], basis=["linear"], coef_penalty=[1e-4, 1e-3]),
        tree_quick=dict(max_depth=2, basis="linear", coef_penalty=1e-4),
        sparse_basis="polynomial", cart_depth=6, oblique_emulation=True, oblique=True,
        # the law is clip(tree, [-1, 1]) and the fit knows it (clip_bounds): 68 % of the labels are
        # saturated, and a clipped affine leaf is the MPC's law on both sides of a saturation edge
        clip_inputs=True,
        goal="mean loss <= 0.5 %, no violation the MPC does not make, at most 16 leaves",
    ),
    "exothermic_cstr": dict(
        lhs=1500, traj=30, traj_steps=30,
        quick=dict(lhs=150, traj=3, traj_steps=10, n_eval=8),
        tree_grid=dict(max_depth=[2, 3, 4], basis=["linear", "polynomial"], coef_penalty=[1e-4]),
        tree_quick=dict(max_depth=2, basis="linear", coef_penalty=1e-4),
        sparse_basis="polynomial", cart_depth=6, clip_inputs=True,
        goal="mean loss <= 1 %, no violation, every trajectory within 0.01 of x_e by t = 60",
    ),
    "van_de_vusse_cstr": dict(
        lhs=3000, traj=40, traj_steps=60,
        law_box=[[0.3, 1.3], [0.3, 0.9], [110.0, 140.0], [100.0, 140.0], [5.0, 100.0], [-8500.0, 0.0]],
        quick=dict(lhs=120, traj=2, traj_steps=15, n_eval=4),
        # Q_dot is thousands of kJ/h: the default coef_bound=100 binds (a first run held the Q_dot
        # leaves' coefficients at +-100, test MAE 485 kJ/h), so it is set here
        tree_fixed=dict(coef_bound=1e5),
        # the law is clip(tree, input bounds) and the fit knows it (clip_bounds): 51 % of the Q_dot
        # labels sit at 0 and 62 % of the F labels at 5
        clip_inputs=True,
        # F's errors cost the closed-loop loss, Q_dot's hardly: a law with the MPC's F and the tree's
        # Q_dot lost 0.06 % on the validation states, one with the tree's F and the MPC's Q_dot 1.2 %
        # (measured again by every run: "output sensitivity" below), so F weighs 10 x its range share
        output_weight_scale=[10.0, 1.0],
        # a small coefficient penalty picks the smallest of a censored leaf's many optimal expressions
        tree_grid=dict(max_depth=[3, 4], basis=["linear"], coef_penalty=[1e-5, 1e-4]),
        tree_quick=dict(max_depth=2, basis="linear", coef_penalty=1e-5),
        tree_time_limit=120.0,
        # on-policy labels (DAgger) for the symbolic tree and the MLP alike: each round runs the
        # current law from 40 start states for 60 steps, labels the visited states with the MPC
        # and refits on everything; the round with the lowest mean loss on 20 validation start
        # states is kept
        dagger=dict(models=["symbolic_tree", "mlp"], rounds=2, trajectories=40, steps=60, validation=20),
        # one more tree row: the same tree and rounds on labels of the MPC whose T_R bound is 0.2 degC
        # tighter (NonlinearMPC.tightened), the margin for the tree's own error at T_R = 140; its
        # trajectory states come from the tightened MPC's own closed loops (relabelling the case's
        # trajectories, which settle at T_R = 140 outside the tightened bound, gave the tree a jump
        # in Q_dot at its set point and unstable rounds: 1.13 % in session 5)
        tightened=dict(label_margin=[0.0, 0.0, 0.2, 0.0], own_trajectories=True,
                       # its output weights (x the range share) and the weight of the trajectory
                       # and on-policy rows against the hypercube's, chosen by the closed-loop loss
                       # from the validation start states (fits on these data swing by tenfold
                       # from one such setting to the next; CV MAE does not see it)
                       search=dict(output_weight_scale=[[5.0, 1.0], [10.0, 1.0], [20.0, 1.0]],
                                   trajectory_weight=[1.0, 3.0])),
        # the case's law (law.py): the row that meets the goals
        law="symbolic_tree_tightened_dagger",
        sparse_basis="linear", cart_depth=6,
        goal="mean loss <= 2 % and below the MLP's, at most 1/20 of the MLP's parameters, "
             "no temperature-bound violation",
    ),
    # soeampc's quadcopter (issue 24): 10 states, 3 inputs. From most of the box the MPC's own
    # prediction leaves it (2 of 30 uniform states keep it; 23 of 30 in the box halved about its
    # centre): the hypercube lies in that halved box (box_scale) and only its labels whose MPC
    # prediction stays in the box are kept (in_box_labels), plus 40 MPC closed loops of 10 s from
    # seeded feasible start states; --quick (the CI smoke test) 60 states and closed loops of 2 s
    # (n_steps) from 2 start states
    "quadcopter": dict(
        lhs=4000, traj=40, traj_steps=100, box_scale=0.5, hypercube_seed=11, in_box_labels=True,
        quick=dict(lhs=60, traj=1, traj_steps=10, n_eval=2, n_steps=20),
        # the one multi-output tree for the three outputs, each weighed by its range share
        tree_grid=dict(max_depth=[5], basis=["linear"], coef_penalty=[1e-4]),
        tree_quick=dict(max_depth=2, basis="linear", coef_penalty=1e-4),
        # the case's law: one clipped tree per channel on its own states (mpc.ChannelTrees); the
        # thrust tree searches every split (with the default screen_splits=16 it never split at the
        # root: its targets are mostly clipped)
        channels=dict(features=[[0, 3, 6, 7], [1, 4, 8, 9], [2, 5]], max_depth=[5, 5, 4],
                      full_screen=[False, False, True], quick_depth=2,
                      # one more row: the same channel trees with split_type="oblique" (greedy), each
                      # fit stopped at 300 s (phi_cmd's depth-5 oblique fit on the 6,484 labels took
                      # 83 s at load 0.2; the one tree of 12,000 x 4 did not finish in 11 min)
                      oblique=dict(time_limit=300.0)),
        tree_time_limit=600.0,
        # on-policy rounds of the channel trees: each round runs the current law from 30 start states
        # for 100 steps, labels the visited states with the MPC and refits on all labels; the round
        # best on 20 validation start states is kept (first no new violation, then the lowest loss)
        dagger=dict(models=["symbolic_tree_channels", "symbolic_tree_channels_oblique"], rounds=2,
                    trajectories=30, steps=100, validation=20),
        law="symbolic_tree_channels_dagger",
        # the goals' run (--held-out N): the channel trees through learn_law with the label
        # tightening chosen per group of state bounds by validation closed loops (first a loss
        # within 1 %, then the fewest validation runs whose excess along the continuous trajectory
        # is beyond the MPC's, then the loss), the rounds kept by the same rank
        pipeline=dict(
            margin_search={"x wall": ([0], [0.05]), "z": ([2], [0.05]), "angles": ([6, 8], [0.02])},
            select_by="excess", max_loss_pct=1.0, continuous=True, drop_violated=True,
            quick=dict(margin_search={"angles": ([6, 8], [0.02])})),
        # the learned law inside Hose et al.'s safety augmentation (mpc.SafetyAugmentedPolicy),
        # ranked with the plain law by the same validation closed loops (not part of the law's
        # store key: the fitted law is the same); --no-safety-augmentation leaves it out. The
        # excess checked between the samples first (points_per_step=4: what the continuous
        # measure sees), so that it wins a tie; with cost_decrease the MPC's first plan, then the
        # LQR, is applied most of the time (not eligible: Imitation.augment's min_law_share).
        # plan_steps: plans of 2-3 s, the first one the MPC over as many moves (one solve per run):
        # the 1-s plan often ends moving towards a bound that its LQR tail then crosses. The 3-s
        # plan first, so that it wins a tie with the 2-s one (on 100 validation states, the
        # ranking's 20 among them, both kept every run within the MPC's excess; loss 0.67 %
        # against 0.73 %)
        safety_augmentation=[dict(initial="law", points_per_step=4), dict(initial="mpc", points_per_step=4),
                             dict(initial="mpc", points_per_step=4, plan_steps=30),
                             dict(initial="mpc", points_per_step=4, plan_steps=20),
                             dict(initial="mpc", cost_decrease=True, points_per_step=4)],
        skip=[],
        clip_inputs=True, sparse_basis="linear", cart_depth=8, mlp_equal=True,
        goal="mean loss <= 1 % against the NMPC, no state-bound excess beyond the MPC's own from the same "
             "state (1 % of it + 1e-3), convergence at least the MPC's, <= 2,000 parameters from "
             "<= 100,000 labels",
    ),
}


ALL = ("double_integrator", "exothermic_cstr", "van_de_vusse_cstr")


def make_case(name):
    from sktree_symbolic import mpc

    return getattr(mpc, name)()


# ------------------------------------------------------------------ models
def _mlp(hidden=(50, 50, 50)):
    from sklearn.compose import TransformedTargetRegressor
    from sklearn.neural_network import MLPRegressor
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    net = MLPRegressor(hidden_layer_sizes=hidden, activation="tanh", max_iter=3000, tol=1e-6,
                       n_iter_no_change=50, random_state=0)
    return make_pipeline(StandardScaler(), TransformedTargetRegressor(net, transformer=StandardScaler()))


def _y(U):
    return U[:, 0] if U.shape[1] == 1 else U


def fit_models(case, spec, X, U, quick, time_limit):
    """The symbolic tree (grid search), linear tree, CART, sparse regression, MLP."""
    from sklearn.base import clone
    from sklearn.linear_model import LinearRegression
    from sklearn.model_selection import GridSearchCV, KFold
    from sklearn.tree import DecisionTreeRegressor

    from sktree_symbolic import SymbolicTreeRegressor
    from sktree_symbolic.baselines import LinearTreeRegressor, sparse_regression

    y = _y(U)
    rng = case.system.input_bounds[:, 1] - case.system.input_bounds[:, 0]
    # outputs of different units (F in 1/h, Q_dot in kJ/h) weigh by their input ranges
    weights = None if U.shape[1] == 1 else (np.asarray(spec.get("output_weight_scale", 1.0)) / rng).tolist()
    base = dict(method="greedy", time_limit=spec.get("tree_time_limit", time_limit), split_penalty=0.0,
                output_weights=weights, **spec.get("tree_fixed", {}))
    if spec.get("clip_inputs"):
        base["clip_bounds"] = case.system.input_bounds.tolist()
    search = None
    if quick:
        tree = SymbolicTreeRegressor(**base, **spec["tree_quick"])
    else:
        grid = GridSearchCV(SymbolicTreeRegressor(**base), spec["tree_grid"], cv=KFold(3, shuffle=True,
                            random_state=0), scoring="neg_mean_absolute_error", n_jobs=1, refit=False)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            grid.fit(X, y)
        search = dict(seconds=time.perf_counter() - t0, cv="3-fold, shuffled, seed 0",
                      scoring="mean absolute error (mean over outputs, unweighted)",
                      rows=[dict(params={k: v for k, v in p.items()}, cv_mae=float(-m))
                            for p, m in zip(grid.cv_results_["params"], grid.cv_results_["mean_test_score"],
                                            strict=True)],
                      best=grid.best_params_)
        tree = SymbolicTreeRegressor(**base, **grid.best_params_)
    depth = tree.max_depth
    models = {
        "symbolic_tree": tree,
        "linear_tree": LinearTreeRegressor(LinearRegression(), max_depth=depth),
        "cart": DecisionTreeRegressor(max_depth=spec["cart_depth"], min_samples_leaf=3, random_state=0),
        "sparse_regression": sparse_regression(basis=spec["sparse_basis"], method="exact",
                                               time_limit=time_limit, coef_bound=1e6, output_weights=weights),
        "mlp": _mlp(),
    }
    if spec.get("channels"):
        models["symbolic_tree_channels"] = channel_trees(case, spec, base, quick)
        if spec["channels"].get("oblique") and not quick:
            models["symbolic_tree_channels_oblique"] = channel_trees(case, spec, base, quick, oblique=True)
    for skipped in ([] if quick else spec.get("skip", [])):
        del models[skipped]
    if spec.get("oblique") and not quick:
        # the same search with hyperplane splits (split_type="oblique", greedy), the split type the
        # goal assumes
        models["symbolic_tree_oblique"] = clone(tree).set_params(split_type="oblique")
    if spec.get("oblique_emulation") and not quick:
        # What oblique splits would give: the same tree search with one extra feature K x (the LQR
        # gain's direction, the slant of the explicit MPC's saturation edges). A split on it is an
        # oblique split in x; the package cannot search such directions itself yet.
        models["symbolic_tree_lqr_feature"] = WithDirection(clone(tree), case.controller.lqr_gain())
    fit_time = {}
    for name, est in models.items():
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est.fit(X, y)
        fit_time[name] = time.perf_counter() - t0
        print(f"[{case.name}] fitted {name} in {fit_time[name]:.1f} s")
    if spec.get("mlp_equal"):
        # an MLP with as many parameters as the symbolic tree: one tanh layer of h units has
        # (n_in + 1) h + (h + 1) n_out weights and biases
        n_in, n_out = X.shape[1], U.shape[1]
        row = base_name(spec.get("law", ""))
        row = row if row in models else "symbolic_tree"
        target = model_size(row, models[row], n_in, n_out)["parameters"]
        h = max(1, round((target - n_out) / (n_in + 1 + n_out)))
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            models["mlp_equal"] = _mlp((h,)).fit(X, y)
        fit_time["mlp_equal"] = time.perf_counter() - t0
    return models, fit_time, search


def channel_trees(case, spec, base, quick, oblique=False):
    """One clipped single-output tree per input on its channel's states (``spec["channels"]``);
    with ``oblique``, hyperplane splits and the time limit of ``spec["channels"]["oblique"]``."""
    from sktree_symbolic import Greedy, SymbolicTreeRegressor
    from sktree_symbolic.mpc import ChannelTrees

    ch = spec["channels"]
    trees = []
    for k, _ in enumerate(ch["features"]):
        kw = dict(base, output_weights=None, basis="linear", coef_penalty=1e-4,
                  max_depth=ch["quick_depth"] if quick else ch["max_depth"][k],
                  clip_bounds=[case.system.input_bounds[k].tolist()])
        if ch["full_screen"][k]:
            kw["method"] = Greedy(screen_splits=None)
        if oblique:
            kw.update(split_type="oblique", **ch["oblique"])
        trees.append(SymbolicTreeRegressor(**kw))
    return ChannelTrees(trees, ch["features"])


class WithDirection:
    """A tree fitted on ``[x, W x]``: splits on the extra columns are oblique splits in ``x``."""

    def __init__(self, tree, W):
        self.tree, self.W = tree, np.atleast_2d(W)

    def _aug(self, X):
        return np.hstack([X, X @ self.W.T])

    def fit(self, X, y, **kwargs):
        self.tree.fit(self._aug(X), y, **kwargs)
        return self

    def predict(self, X):
        return self.tree.predict(self._aug(np.asarray(X, dtype=float)))


def model_size(name, est, n_features, n_outputs):
    """Leaves, nonzero coefficients and parameters (splits count a feature and a threshold, a
    clipped law its finite clip bounds)."""
    from sktree_symbolic.mpc.imitate import tree_size

    if name.startswith("symbolic_tree_channels"):
        parts = [model_size("symbolic_tree", e, len(f), 1) for e, f in zip(est.estimators_, est.features_,
                                                                           strict=True)]
        return {k: sum(p[k] for p in parts) for k in ("leaves", "nonzero", "parameters", "oblique_splits")}
    if name in ("symbolic_tree", "sparse_regression", "symbolic_tree_lqr_feature", "symbolic_tree_oblique"):
        extra = isinstance(est, WithDirection)
        fitted = est.tree if extra else est
        tree = fitted.tree_
        leaves = np.asarray(tree.children_left) < 0
        nnz = int(np.count_nonzero(np.asarray(tree.coef)[leaves]))
        n_leaves, parameters = tree_size(fitted)  # the package's count of a law's parameters
        if np.any(getattr(tree, "is_oblique", False)):
            normals = np.asarray(tree.split_normal)[~leaves]
            oblique = int(np.sum(np.count_nonzero(normals, axis=1) > 1))
        else:
            oblique = int(np.sum(np.asarray(tree.feature)[~leaves] >= n_features)) if extra else 0
            # a split on the added direction feature costs the direction (n_features numbers)
            # and a threshold, where tree_size counts a feature and a threshold
            parameters += (n_features - 1) * oblique
        return dict(leaves=n_leaves, nonzero=nnz, parameters=parameters, oblique_splits=oblique)
    if name == "cart":
        t = est.tree_
        leaves = int(t.n_leaves)
        return dict(leaves=leaves, nonzero=leaves * n_outputs,
                    parameters=leaves * n_outputs + 2 * (leaves - 1))
    if name == "linear_tree":
        leaves = int(len(est._leaves))
        coef = sum(int(np.count_nonzero(np.r_[np.ravel(v.model.coef_), np.ravel(v.model.intercept_)]))
                   for v in est._leaves.values())
        return dict(leaves=leaves, nonzero=coef, parameters=coef + 2 * (leaves - 1))
    if name.startswith("mlp"):
        net = est[-1].regressor_
        p = sum(w.size for w in net.coefs_) + sum(b.size for b in net.intercepts_)
        return dict(leaves=None, nonzero=p, parameters=int(p))
    raise KeyError(name)


def time_c(est, Z, repeats=2000):
    """Median seconds per call of the tree's compiled C law (None if it cannot be built)."""
    try:
        pol = est.as_policy("c")
    except Exception as exc:  # no compiler, or an export not available
        print(f"  C policy unavailable: {exc}")
        return None
    rows = [np.ascontiguousarray(z) for z in Z[: min(len(Z), 200)]]
    samples = []
    for _ in range(5):
        t0 = time.perf_counter()
        for i in range(repeats):
            pol(rows[i % len(rows)])
        samples.append((time.perf_counter() - t0) / repeats)
    return float(np.median(samples))


# ------------------------------------------------------------------ closed loop
class DirectionLaw:
    """The law of a :class:`WithDirection` tree: its TreePolicy on ``[z, W z]``."""

    def __init__(self, model):
        from sktree_symbolic.policy import TreePolicy

        self.policy, self.W = TreePolicy(model.tree), model.W

    def __call__(self, z):
        z = np.asarray(z, dtype=float)
        return self.policy(np.r_[z, self.W @ z])


def law(est):
    """The closed-loop law of a fitted model (``sktree_symbolic.mpc.law_of``: a TreePolicy for a
    symbolic tree, the estimator itself otherwise; every action is clipped by the closed loop)."""
    from sktree_symbolic.mpc import law_of

    return DirectionLaw(est) if isinstance(est, WithDirection) else law_of(est)


def base_name(name):
    """The model a row derives from: ``symbolic_tree_tightened_dagger`` -> ``symbolic_tree``."""
    return name.removesuffix("_certified").removesuffix("_dagger").removesuffix("_tightened")


def law_row(spec, quick):
    """The row of the case's law: the spec's ``law`` (with ``--quick``, which runs no rounds and no
    tightened labels, the row it derives from), else the on-policy tree where the case has rounds
    for it, else the symbolic tree."""
    if spec.get("law"):
        return base_name(spec["law"]) if quick else spec["law"]
    rounds = spec.get("dagger") and not quick and "symbolic_tree" in spec["dagger"]["models"]
    return "symbolic_tree_dagger" if rounds else "symbolic_tree"


def temperature_excess(case, ev):
    """The largest excess of the Van de Vusse reactor's temperature bounds (states 2 and 3)."""
    if case.name != "van_de_vusse_cstr":
        return None
    return float(max((r.state_violation[1:, 2:].max() if r is not None else np.nan) for r in ev.results))


# ------------------------------------------------------------------ figures
def figures(case, models, evals, X0, out):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    sel = list(range(min(6, len(X0))))
    if case.system.n_states == 2:
        box = case.state_bounds
        g0, g1 = np.meshgrid(np.linspace(*box[0], 300), np.linspace(*box[1], 300))
        G = np.column_stack([g0.ravel(), g1.ravel()])
        tree = models["symbolic_tree"]
        fig, ax = plt.subplots(figsize=(7, 5.5))
        lo, hi = case.system.input_bounds[0]
        pred = np.clip(tree.predict(G), lo, hi).reshape(g0.shape)
        im = ax.pcolormesh(g0, g1, pred, cmap="coolwarm", shading="auto", vmin=lo, vmax=hi)
        leaf = tree.apply(G).reshape(g0.shape)
        ax.contour(g0, g1, leaf, levels=np.unique(leaf)[:-1] + 0.5, colors="k", linewidths=0.8)
        fig.colorbar(im, ax=ax, label=f"tree's {case.system.input_names[0]} (clipped)")
        for j, i in enumerate(sel):
            for name, style in (("mpc", "-"), ("symbolic_tree", "--")):
                r = evals[name].results[i]
                if r is not None:
                    ax.plot(r.x[:, 0], r.x[:, 1], style, color="k" if name == "mpc" else "C2", lw=1.2,
                            label=("MPC" if name == "mpc" else "symbolic tree") if j == 0 else None)
            ax.plot(*X0[i], "o", color="k", ms=4)
        ax.plot(*case.setpoint, "*", color="gold", ms=12, mec="k", label="set point")
        ax.set_xlabel(case.system.state_names[0])
        ax.set_ylabel(case.system.state_names[1])
        ax.set_title(f"{case.name}: tree's partition (black lines) and closed loops")
        ax.legend(loc="best", fontsize=8)
        p = out / "phase_portrait.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
    else:
        names = case.system.state_names + case.system.input_names
        fig, axes = plt.subplots(3, 2, figsize=(10, 8), sharex=True)
        shown = [("mpc", "-"), ("symbolic_tree", "--"), ("symbolic_tree_dagger", "-."),
                 ("symbolic_tree_channels_dagger", "-."), ("mlp", ":")]
        for name, style in [(n, st) for n, st in shown if n in evals]:
            r = evals[name].results[0]
            if r is None:
                continue
            series = [r.x[:, i] for i in range(case.system.n_states)] + [
                np.r_[r.u[:, i], r.u[-1, i]] for i in range(case.system.n_inputs)]
            for ax, s, label in zip(axes.ravel(), series, names, strict=False):
                if label in case.system.input_names:  # held over each period
                    ax.step(r.t, s, style, where="post", label=name)
                else:  # sampled states
                    ax.plot(r.t, s, style, label=name)
                ax.set_ylabel(label)
        for ax in axes[-1]:
            ax.set_xlabel("t (h)")
        for ax, ref in zip(axes.ravel(), case.setpoint, strict=False):  # the set point of each state
            ax.axhline(ref, color="grey", lw=0.5)
        axes[0, 0].legend(fontsize=8)
        fig.suptitle(f"{case.name}: closed loop from the first evaluation state")
        p = out / "time_series.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths.append(p)
    return paths


def tree_params(tree):
    """The settings of the case's tree (per input for a ChannelTrees law), as JSON values."""
    keys = ("max_depth", "basis", "coef_penalty", "split_penalty", "method", "time_limit", "output_weights",
            "coef_bound")
    if hasattr(tree, "estimators_"):
        return dict(features=[f.tolist() for f in tree.features_],
                    per_input=[tree_params(t) for t in tree.estimators_])
    return {k: (v if isinstance(v, (str, int, float, list, type(None))) else repr(v))
            for k, v in tree.get_params().items() if k in keys}


def law_file(case, tree):
    """``to_python()`` of the tree verbatim, then a wrapper that clips to the input bounds."""
    source = tree.to_python()
    lo, hi = case.system.input_bounds[:, 0].tolist(), case.system.input_bounds[:, 1].tolist()
    names = list(case.system.state_names)
    if case.controller.previous_input:
        names += [f"{n}_prev" for n in case.system.input_names]
    args = ", ".join(names)
    wrapper = f'''

# ---------------------------------------------------------------------------------------
# Appended by benchmarks/case_studies.py: to_python() above does not clip, so the law as
# the closed loop applies it is control_law_clipped. Argument x = ({args}).
_U_LOW = {lo!r}
_U_HIGH = {hi!r}


def control_law_clipped(x):
    u = control_law(x)
    u = (u,) if isinstance(u, float) else tuple(u)
    out = tuple(min(max(v, a), b) for v, a, b in zip(u, _U_LOW, _U_HIGH))
    return out[0] if len(out) == 1 else out
'''
    return source, source + wrapper


# ------------------------------------------------------------------ one case
def run_case(name, args):
    from sklearn.base import clone
    from sklearn.model_selection import train_test_split

    from sktree_symbolic.mpc import Imitation, Seeds, certify_law, learn_law

    spec = CASES[name]
    case = make_case(name)
    if args.quick and "n_steps" in spec["quick"]:
        # shorter closed loops for the smoke test (every closed loop of the run, the MPC's too)
        case = dataclasses.replace(case, n_steps=spec["quick"]["n_steps"])
    out = Path(args.out)
    case_out = out / name
    case_out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    s = dict(spec["quick"] if args.quick else spec)
    # a smaller run than the case's (what fits on a shared machine), named in the page's command
    s.update({k: v for k, v in (("lhs", args.lhs), ("traj", args.traj)) if v is not None})
    box = np.array(spec["law_box"]) if "law_box" in spec else case.law_bounds
    if "box_scale" in spec:  # the box shrunk about its centre
        mid, half = box.mean(axis=1), spec["box_scale"] * (box[:, 1] - box[:, 0]) / 2
        box = np.column_stack([mid - half, mid + half])
    # every label and MPC closed loop of the case, kept so that a killed run resumes
    store = out / f"{name}_store{'_quick' if args.quick else ''}"
    d = spec.get("dagger") or {}
    n_validation = d.get("validation", 20)
    stages = Imitation(case, store=store, n_jobs=args.n_jobs, n_validation=n_validation,
                       seeds=Seeds(hypercube=spec.get("hypercube_seed", Seeds().hypercube)))
    base = stages.hypercube(s["lhs"], box)
    t_lhs = stages.seconds["labels"]
    nz, nu = case.controller.n_law_inputs, case.system.n_inputs
    Xt, Ut, n_traj_fail = (stages.trajectories(s["traj"], s["traj_steps"]) if s["traj"]
                           else (np.empty((0, nz)), np.empty((0, nu)), 0))
    data_info = dict(
        n_lhs=int(s["lhs"]), n_lhs_labelled=int(base.n_samples), n_lhs_failed=int(base.n_failed),
        failed_status={str(k): int(v) for k, v in
                       zip(*np.unique(base.failed_status.astype(str), return_counts=True), strict=True)},
        n_violated=int(base.n_violated), n_traj_runs=int(s["traj"]), n_traj_steps=int(s["traj_steps"]),
        n_traj_labels=int(len(Ut)), n_traj_failed=n_traj_fail, lhs_seconds=t_lhs,
        traj_seconds=stages.seconds["labels"] - t_lhs, n_jobs=args.n_jobs, box=np.asarray(box).tolist(),
        from_cache=bool(base.n_chunks_loaded and not base.n_chunks_solved))
    print(f"[{case.name}] {base.n_samples} LHS labels ({base.n_failed} failed), {len(Ut)} trajectory "
          f"labels, {stages.seconds['labels']:.1f} s", flush=True)
    Xl, Ul = base.X, base.U
    if spec.get("in_box_labels") and base.violated is not None:
        # labels where the MPC's own prediction leaves the box are from states no closed loop visits
        Xl, Ul = Xl[~base.violated], Ul[~base.violated]
        data_info["n_lhs_kept_in_box"] = int(len(Xl))
    Xtr, Xte, Utr, Ute = train_test_split(Xl, Ul, test_size=0.2, random_state=stages.seeds.split)
    if len(Ut):
        Xtr, Utr = np.vstack([Xtr, Xt]), np.vstack([Utr, Ut])
    data_info.update(n_train=int(len(Xtr)), n_test=int(len(Xte)))
    models, fit_time, search = fit_models(case, spec, Xtr, Utr, args.quick, args.time_limit)
    # the labels and weights each tree row was fitted on (what --certify refits the law on)
    training = {m: (Xtr, Utr, None) for m in ("symbolic_tree", "symbolic_tree_channels")}
    law_name = law_row(spec, args.quick)
    certification = None
    lo, hi = case.system.input_bounds[:, 0], case.system.input_bounds[:, 1]
    on_policy = {}

    def rounds_info(rows, chosen):
        return dict(rounds=rows, chosen_round=int(chosen), validation_states=n_validation,
                    n_rounds=d["rounds"], trajectories=d["trajectories"], steps=d["steps"])

    if d and not args.quick:
        for m in d["models"]:
            t0 = time.perf_counter()
            est, rows, _, training[f"{m}_dagger"] = stages.rounds(
                models[m], Xtr, Utr, d["rounds"], n_runs=d["trajectories"], n_steps=d["steps"],
                return_training=True)
            chosen = next(r["round"] for r in rows if r["chosen"])
            on_policy[m] = rounds_info(rows, chosen)
            models[f"{m}_dagger"] = est
            fit_time[f"{m}_dagger"] = time.perf_counter() - t0
            print(f"[{case.name}] {m} on-policy rounds: chosen round {chosen}", flush=True)
    if spec.get("tightened") and not args.quick:
        # the case's law: the whole pipeline on labels of the MPC with tightened state bounds
        tt = spec["tightened"]
        t0 = time.perf_counter()
        _, rep = learn_law(
            case, clone(models["symbolic_tree"]), n_samples=s["lhs"], box=box, trajectories=s["traj"],
            trajectory_steps=s["traj_steps"], state_margin=tt["label_margin"],
            own_trajectories=bool(tt.get("own_trajectories")), search=tt.get("search"), rounds=d["rounds"],
            round_runs=d["trajectories"], round_steps=d["steps"], n_validation=n_validation,
            n_evaluation=args.n_eval, store=store, n_jobs=args.n_jobs,
            certify=args.certify if law_name == "symbolic_tree_tightened_dagger" else None)
        row = "symbolic_tree_tightened_dagger"
        models[row] = rep.estimator
        if rep.certification is not None:  # the pipeline refitted its law on its own labels
            certification = {k: v for k, v in rep.certification.items()
                             if k not in ("estimator", "evaluation", "test_mae")}
            models[f"{row}_certified"] = rep.certification["estimator"]
            fit_time[f"{row}_certified"] = rep.certification["seconds"]
        fit_time[row] = time.perf_counter() - t0
        on_policy[row] = rounds_info(rep.rounds, rep.chosen_round)
        weight_search = [dict(output_weight_scale=r["settings"]["output_weight_scale"],
                              trajectory_weight=r["settings"]["trajectory_weight"],
                              validation_loss_pct=r["validation_loss_pct"],
                              validation_violating_runs=r["validation_violating_runs"], chosen=r["chosen"])
                         for r in rep.selection] or None
        data_info["tightened"] = dict(label_margin=tt["label_margin"], label_seconds=rep.seconds["labels"],
                                      weight_search=weight_search,
                                      own_trajectories=bool(tt.get("own_trajectories")),
                                      n_traj_labels=rep.labels["n_trajectory_labels"],
                                      stage_seconds=rep.seconds)
    if args.certify is not None and f"{law_name}_certified" not in models:
        t0 = time.perf_counter()
        certified, cert_rows = certify_law(models[law_name], *training[law_name], time_limit=args.certify)
        models[f"{law_name}_certified"] = certified
        fit_time[f"{law_name}_certified"] = time.perf_counter() - t0
        certification = dict(rows=cert_rows, time_limit=float(args.certify), seconds=fit_time[
            f"{law_name}_certified"], n_train=int(len(training[law_name][0])))
    if args.certify is not None:
        certification["law"] = law_name
        for r in certification["rows"]:
            print(f"[{case.name}] certify {law_name} tree {r['tree']}, "
                  f"{r['max_thresholds'] or 'all'} thresholds: proven {r['proven']}, gap {r['gap']}, "
                  f"{r['seconds']:.1f} s, objective {r['objective']:.6g} against the law's "
                  f"{r['law_objective']:.6g}",
                  flush=True)
    laws = {m: law(est) for m, est in models.items()}
    sensitivity = None
    if spec.get("output_weight_scale") and d and not args.quick:
        # why the outputs weigh as they do (see the spec): the case's law with each output the MPC's
        row = spec.get("law") if spec.get("law") in laws else "symbolic_tree_dagger"
        t0 = time.perf_counter()
        losses = stages.output_sensitivity(laws[row])
        sensitivity = dict(row=row, mean_loss_pct=losses, seconds=time.perf_counter() - t0,
                           validation_states=n_validation)
        print(f"[{case.name}] output sensitivity of {row}: {sensitivity['mean_loss_pct']}")
    n_eval = spec["quick"]["n_eval"] if args.quick else args.n_eval
    X0 = stages.evaluation_states(n_eval)
    evals, cl = stages.evaluate(laws, X0)
    for m, ev in evals.items():
        cl[m]["max_temperature_violation"] = temperature_excess(case, ev)
    rows = {}
    nx_law = Xtr.shape[1]
    for m, est in models.items():
        pred = np.asarray(est.predict(Xte), dtype=float).reshape(len(Xte), nu)
        rows[m] = dict(
            test_mae=np.mean(np.abs(np.clip(pred, lo, hi) - Ute), axis=0).tolist(),
            fit_seconds=fit_time[m], **model_size(base_name(m), est, nx_law, nu), **cl[m],
            action_time_c_s=(time_c(est, Xte) if base_name(m) in (
                "symbolic_tree", "symbolic_tree_oblique", "symbolic_tree_channels",
                "symbolic_tree_channels_oblique") else None),
        )
        if hasattr(est, "estimators_"):  # a ChannelTrees law: each tree's fit
            rows[m]["per_tree"] = [dict(seconds=float(t.solve_time_), status=t.solver_status_,
                                        leaves=int(t.n_leaves_)) for t in est.estimators_]
            print(f"[{case.name}] {m} per tree: {rows[m]['per_tree']}", flush=True)
    rows["mpc"] = dict(cl["mpc"], test_mae=None, leaves=None, nonzero=None, parameters=None,
                       action_time_c_s=None)
    tree = models[law_name]
    source, law_text = law_file(case, tree)
    trees = getattr(tree, "estimators_", [tree])  # a ChannelTrees law: one tree per input
    (case_out / "law.py").write_text(law_text)
    extra_laws = {}
    for m in ("symbolic_tree_oblique", "symbolic_tree_channels_oblique"):
        if m in models:
            extra_laws["law_oblique.py"] = law_file(case, models[m])[1]
            (case_out / "law_oblique.py").write_text(extra_laws["law_oblique.py"])
    fig_paths = [] if args.no_figures else figures(case, models, evals, X0, case_out)
    result = dict(
        case=name, quick=bool(args.quick),
        command=shlex.join(["python", "benchmarks/case_studies.py"] + sys.argv[1:]),
        date=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        machine=machine_info(note=args.machine_note),
        description=case.description, goal=spec["goal"], data=data_info,
        tree_params=tree_params(tree), law_model=law_name,
        tree_method=", ".join(str(getattr(t, "method_", t.method)) for t in trees),
        tree_is_optimal=all(bool(t.is_optimal_) for t in trees),
        tree_text="\n\n".join(t.export_text() for t in trees), law_source=source, search=search, models=rows,
        on_policy=on_policy, output_sensitivity=sensitivity, certification=certification,
        output_weights=[list(map(float, t.output_weights_)) for t in trees] if len(trees) > 1
        else list(map(float, tree.output_weights_)),
        initial_states=X0.tolist(), n_eval=int(len(X0)),
        figures=[p.name for p in fig_paths], seconds=time.perf_counter() - t_start,
        input_names=list(case.system.input_names), law_inputs=case.controller.n_law_inputs,
    )
    (case_out / "results.json").write_text(json.dumps(result, indent=1, default=float))
    print(format_case(result))
    if args.docs or not args.quick:
        dest = DOCS / "case_studies" / name
        dest.mkdir(parents=True, exist_ok=True)
        (dest / "law.py").write_text(law_text)
        for fname, text in extra_laws.items():
            (dest / fname).write_text(text)
        (dest / "results.json").write_text(json.dumps(result, indent=1, default=float))
        for p in fig_paths:
            (dest / p.name).write_bytes(p.read_bytes())
        write_page()
    return result

def held_out_run(name, args):
    """The goals' measurement: ``learn_law`` with the case's ``pipeline`` options (margin search,
    excess along the continuous trajectory), then the law and the MPC from ``--held-out``
    evaluation states with Clopper-Pearson bounds; ``<out>/<case>/held_out.json``.

    The learned law is kept in the store after the pipeline, so that the evaluation can be
    repeated over more states (``--held-out`` larger) without refitting; the MPC's reference
    closed loops are kept there chunk by chunk (``Imitation.reference``). ``--held-out-available``
    evaluates only over the leading states whose reference runs are already in the store."""
    import pickle

    from sktree_symbolic.mpc import Imitation, Seeds, learn_law
    from sktree_symbolic.mpc.imitate import _disjoint, _rank, best_augmented, excess_rank, law_of
    from sktree_symbolic.mpc.records import fingerprint, jsonable

    spec = CASES[name]
    pipe = dict(spec["pipeline"])
    quick_pipe = pipe.pop("quick", {})
    case = make_case(name)
    s = dict(spec)
    if args.quick:
        case = dataclasses.replace(case, n_steps=spec["quick"]["n_steps"])
        s.update(spec["quick"])
        pipe.update(quick_pipe)
    s.update({k: v for k, v in (("lhs", args.lhs), ("traj", args.traj)) if v is not None})
    box = case.law_bounds
    if "box_scale" in spec:
        mid, half = box.mean(axis=1), spec["box_scale"] * (box[:, 1] - box[:, 0]) / 2
        box = np.column_stack([mid - half, mid + half])
    out = Path(args.out)
    store = Path(args.store) if args.store else out / f"{name}_store{'_quick' if args.quick else ''}"
    d = spec.get("dagger") or {}
    seeds = Seeds(hypercube=spec.get("hypercube_seed", Seeds().hypercube))
    n_validation = 2 if args.quick else d.get("validation", 20)
    base = dict(method="greedy", time_limit=spec.get("tree_time_limit", args.time_limit), split_penalty=0.0,
                output_weights=None, clip_bounds=case.system.input_bounds.tolist())
    estimator = channel_trees(case, spec, base, args.quick)
    learned = dict(n_samples=s["lhs"], box=box.tolist(), trajectories=s["traj"],
                   trajectory_steps=s["traj_steps"],
                   rounds=0 if args.quick else d.get("rounds", 0), round_runs=d.get("trajectories", 40),
                   round_steps=d.get("steps"), n_validation=n_validation, **pipe)
    t0 = time.perf_counter()
    # rank 2: excess_rank puts the loss first above the loss cap (rank 1 let a 3,806 % law win)
    what = jsonable(dict(learned, channels=spec["channels"], tree=base, quick=bool(args.quick),
                         seeds=seeds.__dict__, rank=2))
    law_path = store / f"held_out_law_{fingerprint(what)[:16]}.pkl"
    if law_path.exists():
        with open(law_path, "rb") as fh:
            report = pickle.load(fh)  # noqa: S301 - written by this script into its own store
    else:
        _, report = learn_law(case, estimator, n_evaluation=0, store=store, n_jobs=args.n_jobs, seeds=seeds,
                              **dict(learned, box=box))
        report.models = []  # the chosen one is report.estimator
        store.mkdir(parents=True, exist_ok=True)
        with open(law_path, "wb") as fh:
            pickle.dump(report, fh)
    t_learn = time.perf_counter() - t0
    print(f"[{case.name}] pipeline in {t_learn:.0f} s: margin {report.labels['state_margin']}, round "
          f"{report.chosen_round}, {report.parameters} parameters", flush=True)
    stages = Imitation(case, store=store, n_jobs=args.n_jobs, seeds=seeds, n_validation=n_validation,
                       continuous=bool(pipe.get("continuous")))
    n = args.held_out
    E0 = stages.evaluation_states(n)
    if args.held_out_available:
        E0 = E0[:stages.stored_references(E0)]
    for what, starts in (("validation start states", report.validation_states),
                         ("trajectory start states", report.trajectory_starts),
                         ("on-policy round start states", report.round_starts)):
        _disjoint("evaluation start states", E0, what, starts)
    plain = law_of(report.estimator)
    laws, safety = {"law": plain}, None
    options = None if args.no_safety_augmentation else spec.get("safety_augmentation")
    if options:
        # the safety augmentation ranked with the plain law on the validation states, by the
        # pipeline's own rank; both laws are then evaluated on the held-out states
        rank = excess_rank(pipe.get("max_loss_pct")) if pipe.get("select_by") == "excess" else _rank
        row = report.rounds[report.chosen_round]
        t2 = time.perf_counter()
        best, rows = stages.augment(plain, options, rank, plain=dict(
            loss=row["validation_loss_pct"], violating=row["validation_violating_runs"],
            exceeding=row["validation_exceeding_runs"]))
        i_aug = best_augmented(rows, rank)
        augmented = stages.augmented_law(plain, rows[i_aug]["options"])
        laws["augmented"] = augmented
        safety = dict(rows=rows, chosen=best is not plain, best_augmented=i_aug,
                      size=augmented.size(report.parameters), seconds=time.perf_counter() - t2)
        print(f"[{case.name}] safety augmentation on the validation states: "
              + "; ".join(f"{r['options']}: {r['validation_loss_pct']:.3g} % / "
                          f"{r['validation_exceeding_runs']}{' (chosen)' if r['chosen'] else ''}"
                          for r in rows), flush=True)
    t1 = time.perf_counter()
    evals, metrics = stages.evaluate(laws, E0)
    t_eval = time.perf_counter() - t1
    if safety is not None:
        safety["accepted_share"] = laws["augmented"].accepted_share(evals["augmented"])
    for key in ("loss_pct", "cost"):
        for m in metrics.values():
            m.pop(key)
    # the labels the law is fitted on, and every MPC solve of the run (each margin tried relabels the
    # kept hypercube states and solves its own trajectories)
    lab = report.labels
    n_labels = lab["n_train"] + sum(r.get("n_labelled", 0) for r in report.rounds)
    n_tight = sum(1 for r in report.margin_search if any(r["state_margin"]))
    n_solves = (lab["n_hypercube"] + lab["n_trajectory_labels"] * (1 + n_tight)
                + (lab["n_hypercube"] - lab["n_dropped_violated"]) * n_tight
                + sum(r.get("n_visited", 0) for r in report.rounds))
    result = dict(
        case=name, quick=bool(args.quick),
        command=shlex.join(["python", "benchmarks/case_studies.py"] + sys.argv[1:]),
        date=datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        machine=machine_info(note=args.machine_note), options=jsonable(learned),
        n_held_out=int(len(E0)), n_held_out_asked=int(n), labels=report.labels, n_labels=int(n_labels),
        n_mpc_solves=int(n_solves),
        margin_search=report.margin_search, rounds=report.rounds, chosen_round=report.chosen_round,
        parameters=report.parameters, leaves=report.leaves, stage_seconds=report.seconds,
        learn_seconds=t_learn, evaluation_seconds=t_eval, law=metrics["law"], mpc=metrics["mpc"], rank=2,
        augmented=metrics.get("augmented"), safety_augmentation=safety)
    case_out = out / name
    case_out.mkdir(parents=True, exist_ok=True)
    (case_out / "held_out.json").write_text(json.dumps(result, indent=1, default=float))
    print(format_held_out(result))
    if args.docs or not args.quick:
        dest = DOCS / "case_studies" / name
        dest.mkdir(parents=True, exist_ok=True)
        (dest / "held_out.json").write_text(json.dumps(result, indent=1, default=float))
        write_page()
    return result


def _rate(r):
    return f"{r['count']} / {r['n']} ({100 * r['rate']:.2f} %, 95 % upper bound {100 * r['upper']:.2f} %)"


def _held_out_figures(law, mpc):
    return [f"- mean cost loss against the MPC: {_f(law['mean_loss_pct'])} % "
            f"(median {_f(law['median_loss_pct'])} %, "
            f"worst {_f(law['worst_loss_pct'])} %)",
            f"- runs whose state-bound excess along the continuous trajectory is beyond the MPC's from the "
            f"same state (1 % of it + 1e-3): {_rate(law['exceeding'])}; largest amount beyond "
            f"{_f(law.get('max_excess_beyond_mpc_continuous'))}; at the samples only: "
            f"{law['runs_exceeding_mpc']}",
            f"- runs not inside the settle band at the end (or failed): law {_rate(law['not_converged'])}, "
            f"MPC {_rate(mpc['not_converged'])}",
            f"- runs failing either: {_rate(law['failing'])}",
            f"- time per action in Python (median over the closed loops' actions): "
            f"{_f(1e6 * law['action_time_python_s'], '{:.0f}')} µs"]


def format_held_out(res):
    law, mpc = res["law"], res["mpc"]
    lines = [f"Held-out closed loops: {res['n_held_out']} start states (of {res['n_held_out_asked']} asked), "
             f"{res['parameters']} parameters, fitted on {res['n_labels']} MPC labels "
             f"({res.get('n_mpc_solves', '?')} MPC solves in the run), label margin "
             f"{res['labels']['state_margin']}, round {res['chosen_round']}.", ""]
    sa = res.get("safety_augmentation")
    if sa is None:
        return "\n".join(lines + _held_out_figures(law, mpc))
    opts = sa["rows"][sa["best_augmented"]]["options"]
    size = sa["size"]
    parts = ", ".join(f"{k} {v}" for k, v in size.items() if k != "total")
    lines += [f"The plain law{' (chosen by the validation closed loops)' if not sa['chosen'] else ''}:", ""]
    lines += _held_out_figures(law, mpc)
    chosen = " (chosen by the validation closed loops)" if sa["chosen"] else ""
    lines += ["", f"The law in the safety augmentation `SafetyAugmentedPolicy(law, case.controller, "
                  f"**{json.dumps(opts)})`{chosen}; "
                  f"{size['total']} parameters ({parts}); {100 * sa['accepted_share']:.1f} % of its actions "
                  "are the law's own:", ""]
    lines += _held_out_figures(res["augmented"], mpc)
    return "\n".join(lines)


# ------------------------------------------------------------------ the page
LABELS = {"mpc": "MPC (IPOPT)", "symbolic_tree": "symbolic tree",
          "symbolic_tree_dagger": "symbolic tree + on-policy labels (DAgger)",
          "symbolic_tree_tightened_dagger": "symbolic tree, labels of the tightened MPC + on-policy labels",
          "mlp_dagger": "MLP 3x50 tanh + on-policy labels (DAgger)",
          "mlp_equal": "MLP, one tanh layer, as many parameters as the symbolic tree",
          "symbolic_tree_oblique": "symbolic tree, oblique splits (greedy)",
          "symbolic_tree_channels": "symbolic trees, one per channel on its own states",
          "symbolic_tree_channels_dagger": "symbolic trees, one per channel + on-policy labels (DAgger)",
          "symbolic_tree_channels_oblique": "symbolic trees, one per channel, oblique splits (greedy)",
          "symbolic_tree_channels_oblique_dagger": "symbolic trees, one per channel, oblique splits "
                                                   "+ on-policy labels (DAgger)",
          "symbolic_tree_lqr_feature": "symbolic tree, feature K x added (oblique-split emulation)",
          "symbolic_tree_certified": "symbolic tree refitted by the exact search (`--certify`)",
          "symbolic_tree_dagger_certified": "symbolic tree + on-policy labels, refitted by the exact search",
          "symbolic_tree_tightened_dagger_certified": "the row above refitted by the exact search "
                                                      "(`--certify`)",
          "symbolic_tree_channels_dagger_certified": "the channel trees + on-policy labels, refitted by the "
                                                     "exact search (`--certify`)",
          "linear_tree": "linear tree",
          "cart": "CART", "sparse_regression": "sparse regression", "mlp": "MLP 3x50 tanh"}


def _f(v, fmt="{:.3g}"):
    return "–" if v is None or (isinstance(v, float) and not np.isfinite(v)) else fmt.format(v)


def format_case(res):
    names = res["input_names"]
    head = ("| law | test MAE (" + ", ".join(names) + ") | mean loss % | worst loss % | runs with violations"
            " (max excess) | max settling time | leaves | nonzero coef. | parameters | µs/action Python "
            "| µs/action C |")
    lines = [head, "|" + "---|" * 11]
    for m in ("mpc", "symbolic_tree_channels_dagger", "symbolic_tree_channels_dagger_certified",
              "symbolic_tree_channels", "symbolic_tree_channels_oblique",
              "symbolic_tree_channels_oblique_dagger", "symbolic_tree", "symbolic_tree_certified",
              "symbolic_tree_dagger", "symbolic_tree_dagger_certified", "symbolic_tree_tightened_dagger",
              "symbolic_tree_tightened_dagger_certified", "symbolic_tree_oblique",
              "symbolic_tree_lqr_feature", "linear_tree", "cart", "sparse_regression", "mlp", "mlp_dagger",
              "mlp_equal"):
        if m not in res["models"]:
            continue
        r = res["models"][m]
        mae = "–" if r["test_mae"] is None else ", ".join(_f(v) for v in r["test_mae"])
        viol = f"{r['runs_with_violation']} ({_f(r['max_violation'])})"
        if r.get("max_temperature_violation") is not None:
            viol += f"; T: {_f(r['max_temperature_violation'])}"
        settle = _f(r["max_settling_time"])
        if r["n_not_settled"]:
            settle += f" ({r['n_not_settled']} never)"
        failed = f" ({r['n_failed']} runs failed)" if r["n_failed"] else ""
        lines.append(
            f"| {LABELS[m]}{failed} | {mae} | {_f(r['mean_loss_pct'], '{:.2f}')} | "
            f"{_f(r['worst_loss_pct'], '{:.2f}')} | {viol} | {settle} | {_f(r['leaves'], '{}')} | "
            f"{_f(r['nonzero'], '{}')} | {_f(r['parameters'], '{}')} | "
            f"{_f(1e6 * r['action_time_python_s'], '{:.1f}')} | "
            f"{_f(None if r['action_time_c_s'] is None else 1e6 * r['action_time_c_s'], '{:.2f}')} |")
    return "\n".join(lines)


def _in_box_text(d):
    if d.get("n_lhs_kept_in_box") is None:
        return ""
    return (f"\nOf the hypercube labels only the {d['n_lhs_kept_in_box']} whose MPC prediction stays in the "
            "box are kept (the others come from states no closed loop from a feasible start visits).")


def _tightened_text(d):
    if not d.get("tightened"):
        return ""
    t = d["tightened"]
    states = ("the same hypercube states relabelled, and the states of the tightened MPC's own closed "
              f"loops from the trajectories' start states ({t.get('n_traj_labels')} labels), "
              if t.get("own_trajectories") else "the same hypercube and trajectory states, relabelled, ")
    text = (f"The row \"labels of the tightened MPC\" is the same tree and on-policy rounds with every "
            f"label ({states}{t['label_seconds']:.0f} s, and its rounds) from the case's MPC with its state "
            f"bounds tightened by {t['label_margin']} (`NonlinearMPC.tightened`); its loss and violations "
            "are measured against the case's own MPC and bounds like every row's.\n")
    if t.get("weight_search"):
        rows = "\n".join(
            f"| {r['output_weight_scale']} | {r['trajectory_weight']:g} | {r['validation_loss_pct']:.3f} | "
            f"{r['validation_violating_runs']} | {'yes' if r.get('chosen') else ''} |"
            for r in t["weight_search"])
        text += ("\nIts output weights (times each input's range share) and the weight of the trajectory and "
                 "on-policy rows (the hypercube's weigh 1), chosen before its rounds by the closed-loop loss "
                 "from the validation start states (first no new violation, then the lowest loss):\n\n"
                 "| output weight scale | trajectory weight | validation mean loss % | validation runs with "
                 "new violations | chosen |\n|---|---|---|---|---|\n" + rows + "\n\n")
    return text


def format_on_policy(on_policy):
    """The on-policy rounds of each model: labels added, training size, validation loss."""
    first = next(iter(on_policy.values()))
    lines = [f"\nOn-policy rounds (DAgger): each round runs the law from {first['trajectories']} start "
             f"states (seeded, not the evaluation states) for {first['steps']} steps, labels the visited "
             "states with the MPC and refits on all labels; the round with the lowest mean loss from "
             f"{first['validation_states']} validation start states (seeded, not the evaluation states), "
             "among the rounds with no run leaving a state bound where the MPC's does not (if any), "
             "is the row \"+ on-policy labels\" above.\n",
             "| model | round | new labels | training labels | validation mean loss % | validation runs "
             "with new violations | chosen |",
             "|---|---|---|---|---|---|---|"]
    for name, info in on_policy.items():
        for r in info["rounds"]:
            lines.append(f"| {LABELS[name]} | {r['round']} | {r.get('n_labelled', '–')} | {r['n_train']} | "
                         f"{_f(r['validation_loss_pct'], '{:.3f}')} | "
                         f"{r.get('validation_violating_runs', '–')} | "
                         f"{'yes' if r['round'] == info['chosen_round'] else ''} |")
    return "\n".join(lines) + "\n"


def write_page():
    """docs/case_studies.md from every case's results.json under docs/case_studies/."""
    parts = [PAGE_HEAD]
    for name in CASES:
        f = DOCS / "case_studies" / name / "results.json"
        if not f.exists():
            parts.append(f"\n## {name}\n\nNot run yet.\n")
            continue
        res = json.loads(f.read_text())
        d = res["data"]
        cached = " (generated by an earlier run of the command, read here from its cache)" if d.get(
            "from_cache") else ""
        workers = f"{d['n_jobs']} workers{cached}.{_in_box_text(d)}"
        notes = DOCS / "case_studies" / name / "notes.txt"  # .txt: not a page of its own for Sphinx
        parts.append(f"""
## {name}

{res['description']}

Command: `{res['command']}` ({res['date']}, {res['seconds']:.0f} s in all; {res['machine']['cores']}
cores, load average {', '.join(f'{v:.1f}' for v in res['machine']['load_average'] or [])}
at the end; {res['machine']['note']}).

Goal: {res['goal']}.

Data: {d['n_lhs']} Latin-hypercube states of the box {d['box']}, {d['n_lhs_labelled']} labelled,
{d['n_lhs_failed']} failed solves ({d['failed_status'] or 'none'}), {d['n_violated']} labels from the
soft MPC with a violated bound; {d['n_traj_labels']} labels from {d['n_traj_runs']} MPC closed loops of
{d['n_traj_steps']} steps; {d['lhs_seconds'] + d['traj_seconds']:.0f} s on {workers}
{_tightened_text(d)}Training {d['n_train']} (80 % of the hypercube labels + the trajectories), test
{d['n_test']} (20 % of the hypercube labels). Closed loop from {res['n_eval']} seeded initial states from
which the MPC is feasible, every action clipped to the input bounds.

Symbolic tree: `{json.dumps(res['tree_params'])}` (method used: {res['tree_method']}, proven optimal:
{res['tree_is_optimal']}); the law is `docs/case_studies/{name}/law.py`.

{format_case(res)}
""")
        if res.get("certification"):
            parts.append(certification_section(res))
        if res.get("on_policy"):
            parts.append(format_on_policy(res["on_policy"]))
        if res.get("output_sensitivity"):
            sen = res["output_sensitivity"]
            others = ", ".join(f"with the MPC's {k}: {v:.3f} %" for k, v in sen["mean_loss_pct"].items())
            parts.append(f"\nOutput sensitivity (why the outputs weigh {res['output_weights']}): the row "
                         f"\"{LABELS[sen['row']]}\" with one output replaced by the MPC's action, mean loss "
                         f"from the {sen['validation_states']} validation start states: {others} "
                         f"({sen['seconds']:.0f} s). The output whose replacement removes the loss is the "
                         "one whose errors cost it.\n")
        if res["search"]:
            rows = "\n".join(f"| `{json.dumps(r['params'])}` | {r['cv_mae']:.4g} |"
                             for r in res["search"]["rows"])
            parts.append(f"\nSearch ({res['search']['cv']}, {res['search']['seconds']:.0f} s; "
                         f"{res['search']['scoring']}):\n\n| settings | CV MAE |\n|---|---|\n{rows}\n")
        for fig in res["figures"]:
            parts.append(f"\n![{name} {fig}](case_studies/{name}/{fig})\n")
        held = DOCS / "case_studies" / name / "held_out.json"
        if held.exists():
            parts.append(held_out_section(json.loads(held.read_text())))
        if notes.exists():
            parts.append("\n" + notes.read_text())
    (DOCS / "case_studies.md").write_text("".join(parts))


def certification_section(res):
    """The page's paragraph of a ``--certify`` run: each exact fit and the closed-loop change."""
    c = res["certification"]
    law, refit = res["models"][c["law"]], res["models"][f"{c['law']}_certified"]
    rows = []
    for r in c["rows"]:
        rel = r["relative_to_law"]
        candidates = "all" if r["max_thresholds"] is None else f"{r['max_thresholds']} per feature and node"
        used = "yes" if r["chosen"] and not r.get("kept_law_tree") else (
            "no: the law's tree kept (better incumbent)" if r.get("kept_law_tree") else "no")
        gap = _f(r["gap"]) + (f" (the law's tree: {_f(r['law_gap'])})" if r.get("kept_law_tree") else "")
        rows.append(f"| {r['tree']} | {candidates} | {r['scope']} | {'yes' if r['proven'] else 'no'} | {gap} "
                    f"| {r['seconds']:.1f} | {r['objective']:.6g} | {r['law_objective']:.6g} "
                    f"| {_f(None if rel is None else 100 * rel, '{:+.2f}')} % "
                    f"| {r['leaves']} | {used} |")
    first = [r for r in c["rows"] if r["max_thresholds"] is not None]
    unproven = [r for r in first if not r["proven"]]
    verdict = ""
    if unproven:
        worst = max(r["gap"] if r["gap"] is not None else 1.0 for r in unproven)
        verdict = (f" Not proven within {c['time_limit']:g} s over 32 thresholds: "
                   f"{len(unproven)} of {len(first)} tree(s), gap up to {_f(worst)}: the {c['n_train']} "
                   "labels at this depth are beyond what the exact search certifies in the budget; the "
                   "refitted law is the better of the search's incumbent and the law's tree, not a "
                   "certified one.")

    def change(key, fmt="{:.3f}"):
        return f"{_f(law[key], fmt)} -> {_f(refit[key], fmt)}"

    settle = (f"{_f(law['max_settling_time'])} ({law['n_not_settled']} never) -> "
              f"{_f(refit['max_settling_time'])} ({refit['n_not_settled']} never)")
    return f"""
Certified refit (`--certify {c['time_limit']:g}`): the law's trees refitted by
`sktree_symbolic.mpc.certify_law` on the law's own {c['n_train']} training labels (and weights), with
its depth, basis, penalties, output weights and clip bounds, `method="exact"`, at most
{c['time_limit']:g} s per tree: first over 32 candidate thresholds per feature and node (the greedy
fit's own candidate set), then over all thresholds where that was proven with budget left
({c['seconds']:.0f} s in all). "Certified over" is the fit's `optimality_scope_`, "gap" its
`mip_gap_`, "objective" the paper's objective on the training labels; the law's tree is greedy's.{verdict}

| tree | candidate thresholds | certified over | proven | gap | seconds | objective | law's objective \
| vs the law's | leaves | in the refitted law |
|---|---|---|---|---|---|---|---|---|---|---|
{chr(10).join(rows)}

In closed loop from the same {res['n_eval']} evaluation states (rows "{LABELS[c['law']]}" and
"{LABELS[c['law'] + '_certified']}" above), law -> refit: mean loss {change('mean_loss_pct')} %, worst
{change('worst_loss_pct')} %, runs with violations {change('runs_with_violation', '{}')}, runs violating
where the MPC does not {change('runs_violating_where_mpc_does_not', '{}')}, max settling time {settle};
test MAE {', '.join(_f(v) for v in law['test_mae'])} -> {', '.join(_f(v) for v in refit['test_mae'])}.
"""


def held_out_section(res):
    """The page's section of a ``--held-out`` run."""
    m = res["machine"]
    margins = "\n".join(
        f"| {r['group']} | {r['state_margin']} | {_f(r['validation_loss_pct'])} "
        f"| {r['validation_exceeding_runs']} | {r['validation_violating_runs']} "
        f"| {r['label_seconds']:.0f} + {r['fit_and_validation_seconds']:.0f} "
        f"| {'yes' if r['chosen'] else ''} |" for r in res["margin_search"])
    rounds = "\n".join(
        f"| {r['round']} | {r['n_train']} | {_f(r['validation_loss_pct'])} "
        f"| {r['validation_exceeding_runs']} "
        f"| {'yes' if r['chosen'] else ''} |" for r in res["rounds"])
    sec = res["stage_seconds"]
    return f"""
### The goals' run: {res['n_held_out']} held-out start states

Command: `{res['command']}` ({res['date']}; {m['cores']} cores, load average
{', '.join(f'{v:.1f}' for v in m['load_average'] or [])} at the end; {m['note']}). Pipeline
{res['learn_seconds']:.0f} s (labels {sec['labels']:.0f} s, margin search and fits {sec['selection']:.0f} s,
rounds {sec['rounds']:.0f} s), evaluation {res['evaluation_seconds']:.0f} s.

{format_held_out(res)}

Label tightening chosen per group of state bounds by the {res['options']['n_validation']} validation
closed loops (`learn_law`'s
`margin_search`; rank {'`excess_rank` as first written: ' if res.get('rank', 1) == 1 else '`excess_rank`: '}a
validation loss within {res['options'].get('max_loss_pct')} % first; within it the fewest runs whose excess
along the continuous trajectory is beyond the MPC's, then the loss; above it
{'the same' if res.get('rank', 1) == 1 else 'the loss, then the fewest runs beyond'}; a group's margin changes
only when strictly better):

| group | state margin | validation loss % | runs beyond the MPC's excess | new violations \
| seconds (labels + fit and loops) | chosen |
|---|---|---|---|---|---|---|
{margins}

On-policy rounds (kept by the same rank):

| round | training rows | validation loss % | runs beyond the MPC's excess | chosen |
|---|---|---|---|---|
{rounds}
{safety_section(res)}"""


def safety_section(res):
    """The table of the safety augmentations ranked with the plain law on the validation states."""
    sa = res.get("safety_augmentation")
    if not sa:
        return ""
    rows = "\n".join(
        f"| {'plain law' if r['options'] is None else '`' + json.dumps(r['options']) + '`'} "
        f"| {_f(r['validation_loss_pct'])} | {r['validation_exceeding_runs']} "
        f"| {_f(None if r.get('accepted_share') is None else 100 * r['accepted_share'], '{:.1f}')} "
        f"| {'yes' if r.get('eligible', True) else 'no'} | {'yes' if r['chosen'] else ''} |"
        for r in sa["rows"])
    return f"""
Safety augmentation (`SafetyAugmentedPolicy`, options as given; ranked with the plain law by the
same rank on the same {res['options']['n_validation']} validation closed loops, {sa['seconds']:.0f} s):

| law | validation loss % | runs beyond the MPC's excess | % actions the law's own | eligible (>= 50 %) \
| chosen |
|---|---|---|---|---|---|
{rows}
"""


PAGE_HEAD = """# Case studies: learned laws in closed loop against their MPC

Written by `python benchmarks/case_studies.py --case NAME` (one section per case, rewritten from
`docs/case_studies/<case>/results.json` each time a case is run; `--case all` runs the first three). The
script is a thin layer over the package's pipeline, `sktree_symbolic.mpc.learn_law` and its stages
`sktree_symbolic.mpc.Imitation` (user guide: "Learn a law from your MPC"): labels, on-policy rounds,
selection on validation closed loops, evaluation from start states that no choice has seen. Loss is
`(J_law - J_MPC) / J_MPC` with `J` the sum of the MPC's stage cost over the closed loop (the same
number of steps for every law), per initial state. "Runs with violations" counts closed loops in which
a state left its bounds by more than 1e-6 of the bound's range. Time per action: median over every
closed-loop action, in Python (generated code for the symbolic tree and the sparse regression,
`predict` on one row for the others), and for the symbolic tree its compiled C law called through
ctypes (`as_policy("c")`, call overhead included). Parameters: nonzero coefficients plus two per split
(feature and threshold), plus the clip bounds of a law fitted with `clip_bounds`; for the MLP its
weights and biases.

The symbolic trees have axis-aligned splits, except the rows "oblique splits" (double integrator,
quadcopter), fitted with `split_type="oblique"` (greedy). Every symbolic tree is fitted as a clipped law,
`clip_bounds` = the case's input bounds (`predict`, `law.py` and the C law clip; a label at a bound
counts its error one-sided).

With `--certify SECONDS` each case's law is also refitted by the exact search on its own training
labels (`sktree_symbolic.mpc.certify_law`: 32 candidate thresholds per feature and node, then all
thresholds where that is proven with budget left, at most SECONDS per tree) and run in closed loop
beside it: the row "refitted by the exact search" and the paragraph "Certified refit" of a case,
which says what each fit proved (or the gap it left) and what the refit changes in closed loop.
"""


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--case", required=True, choices=sorted(CASES) + ["all"])
    p.add_argument("--quick", action="store_true", help="small data and few closed loops (a smoke test)")
    p.add_argument("--out", default="benchmarks/results/case_studies",
                   help="output folder (default: %(default)s)")
    p.add_argument("--n-jobs", type=int, default=2, help="joblib workers, at most 2 (default: 2)")
    p.add_argument("--n-eval", type=int, default=50, help="closed-loop initial states (default: 50)")
    p.add_argument("--time-limit", type=float, default=60.0, help="seconds per tree fit (default: 60)")
    p.add_argument("--lhs", type=int, default=None, help="hypercube labels (default: the case's)")
    p.add_argument("--traj", type=int, default=None, help="MPC closed loops labelled (default: the case's)")
    p.add_argument("--docs", action="store_true", help="write docs/ also with --quick")
    p.add_argument("--no-figures", action="store_true")
    p.add_argument("--held-out", type=int, default=None,
                   help="the goals' run instead: the case's pipeline, then N held-out closed loops")
    p.add_argument("--held-out-available", action="store_true",
                   help="with --held-out, only the leading states whose MPC runs are in the store")
    p.add_argument("--store", default=None, help="label store (default: <out>/<case>_store[_quick])")
    p.add_argument("--no-safety-augmentation", action="store_true",
                   help="with --held-out, the plain law only (no SafetyAugmentedPolicy ranked beside it)")
    p.add_argument("--certify", type=float, nargs="?", const=120.0, default=None, metavar="SECONDS",
                   help="refit the case's law by the exact search on its own labels, at most SECONDS per "
                        "tree (32 thresholds, then all thresholds if proven in time; default when given "
                        "without a value: %(const)s), and run it in closed loop beside the law")
    p.add_argument("--machine-note", default="no other job running",
                   help="what else ran on the machine, for the page (default: %(default)s)")
    args = p.parse_args(argv)
    if not 1 <= args.n_jobs <= 2:
        p.error("--n-jobs must be 1 or 2 (the machine is shared)")
    Path(args.out).mkdir(parents=True, exist_ok=True)
    # "all": the three cases of the page's goals that run in minutes; the quadcopter is run by name
    for name in (ALL if args.case == "all" else [args.case]):
        if args.held_out:
            if "pipeline" not in CASES[name]:
                p.error(f"--held-out needs a case with a `pipeline` spec; {name} has none")
            held_out_run(name, args)
        else:
            run_case(name, args)


if __name__ == "__main__":
    main()
