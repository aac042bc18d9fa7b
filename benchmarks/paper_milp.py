"""The paper's MILP exactly as printed (eqs. 1-10), for benchmarking only.

Raw (unscaled) features, one big-M of 1000 for routing and for the
linearisation of ``delta_in = hat y_in z_in``, the root forced to branch
(``d_1 = 1``), routing constraints per terminal node and ancestor, and the
prediction bounds on every node's prediction for every sample. Variable names
follow the package's model (``split``, ``z``) so the same extraction reads it.
"""

import numpy as np
import pyomo.environ as pyo


def build_paper_milp(X, Phi, y, max_depth, split_penalty, coef_penalty, coef_bounds,
                     prediction_bounds, big_m=1000.0, epsilon=None):
    n, n_features = X.shape
    K = Phi.shape[1]
    internal = list(range(1, 2**max_depth))
    nodes = list(range(1, 2 ** (max_depth + 1)))
    if epsilon is None:
        gaps = [np.diff(np.unique(X[:, f])) for f in range(n_features)]
        epsilon = 0.5 * min(g.min() for g in gaps if g.size)
    clb, cub = coef_bounds
    ylb, yub = prediction_bounds

    def ancestors(node):
        out = []
        while node > 1:
            node //= 2
            out.append(node)
        return out

    def left_right(node):
        """Ancestors where the path to ``node`` turns left / right."""
        left, right = [], []
        while node > 1:
            (left if node % 2 == 0 else right).append(node // 2)
            node //= 2
        return left, right

    m = pyo.ConcreteModel(name="paper_literal")
    m.split = pyo.Var(internal, domain=pyo.Binary)
    m.split[1].fix(1)
    m.z = pyo.Var(range(n), nodes, domain=pyo.Binary)
    m.a = pyo.Var(range(n_features), internal, domain=pyo.Binary)
    m.b = pyo.Var(internal, bounds=(float(X.min()), float(X.max())))
    m.c = pyo.Var(nodes, range(K), bounds=(clb, cub))
    m.yhat = pyo.Var(range(n), nodes, bounds=(ylb, yub))
    m.delta = pyo.Var(range(n), nodes, bounds=(ylb, yub))
    m.ypred = pyo.Var(range(n), bounds=(ylb, yub))
    m.ep = pyo.Var(range(n), domain=pyo.NonNegativeReals)
    m.em = pyo.Var(range(n), domain=pyo.NonNegativeReals)
    m.cp = pyo.Var(nodes, range(K), domain=pyo.NonNegativeReals)
    m.cm = pyo.Var(nodes, range(K), domain=pyo.NonNegativeReals)
    c = pyo.ConstraintList()
    m.cons = c
    for node in internal:                                            # eq. 1
        for child in (2 * node, 2 * node + 1):
            if child in internal:
                c.add(m.split[child] <= m.split[node])
    d = {node: (m.split[node] if node in internal else 0) for node in nodes}
    for i in range(n):
        c.add(sum(m.z[i, node] for node in nodes) == 1)              # eq. 3
        for node in nodes:
            if node in internal:
                c.add(m.z[i, node] <= 1 - m.split[node])             # eq. 2
            else:
                m.z[i, node].setub(1)
            for anc in ancestors(node):                              # eq. 4
                c.add(m.z[i, node] <= m.split[anc])
    for node in internal:                                            # eq. 5
        c.add(sum(m.a[f, node] for f in range(n_features)) == m.split[node])
    for i in range(n):                                               # eq. 6
        for node in nodes:
            left, right = left_right(node)
            for anc in left:
                c.add(sum(m.a[f, anc] * float(X[i, f]) for f in range(n_features))
                      <= m.b[anc] - epsilon + big_m * (1 - m.z[i, node]))
            for anc in right:
                c.add(sum(m.a[f, anc] * float(X[i, f]) for f in range(n_features))
                      >= m.b[anc] - big_m * (1 - m.z[i, node]))
    for i in range(n):                                               # eq. 7
        for node in nodes:
            c.add(m.yhat[i, node] == sum(float(Phi[i, k]) * m.c[node, k] for k in range(K)))
    for node in nodes:                                               # eq. 8
        for k in range(K):
            c.add(m.c[node, k] <= cub * (1 - d[node]))
            c.add(m.c[node, k] >= clb * (1 - d[node]))
            c.add(m.cp[node, k] - m.cm[node, k] == m.c[node, k])
    for i in range(n):                                               # eq. 9-10
        for node in nodes:
            c.add(m.delta[i, node] <= yub * m.z[i, node])
            c.add(m.delta[i, node] >= ylb * m.z[i, node])
            c.add(m.delta[i, node] <= m.yhat[i, node] + big_m * (1 - m.z[i, node]))
            c.add(m.delta[i, node] >= m.yhat[i, node] - big_m * (1 - m.z[i, node]))
        c.add(m.ypred[i] == sum(m.delta[i, node] for node in nodes))
        c.add(m.ep[i] - m.em[i] == float(y[i]) - m.ypred[i])
    m.objective = pyo.Objective(
        expr=sum(m.ep[i] + m.em[i] for i in range(n)) / n
        + split_penalty * sum(m.split[node] for node in internal)
        + coef_penalty * sum(m.cp[node, k] + m.cm[node, k] for node in nodes for k in range(K)),
        sense=pyo.minimize,
    )
    m._splittable = list(range(n_features))
    return m
