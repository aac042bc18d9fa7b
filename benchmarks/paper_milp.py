"""The paper's MILP exactly as printed (eqs. 1-10), for benchmarking only.

Raw (unscaled) features, one big-M of 1000 for routing and for the
linearisation of ``delta_in = hat y_in z_in``, the root forced to branch
(``d_1 = 1``), routing constraints per terminal node and ancestor, and the
prediction bounds on every node's prediction for every sample. Variable names
follow the package's former model (``split``, ``z``, ``a``); :class:`ArrayModel` hands it to
the package's direct HiGHS session and :func:`literal_tree` reads its tree back.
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


class ArrayModel:
    """A Pyomo model as the arrays :class:`sktree_symbolic.solvers.milp.highs.HighsSession`
    takes, through Pyomo's public standard-form compiler (fixed variables folded in)."""

    def __init__(self, model):
        import scipy.sparse as sp
        from pyomo.repn.plugins.standard_form import (
            LinearStandardFormCompiler,
            StandardFormFormat,
        )

        info = LinearStandardFormCompiler().write(model,
                                                  format=StandardFormFormat.MIXED_STANDARD_FORM)
        self.columns = list(info.columns)
        self.n_col = len(self.columns)
        self.cost = np.asarray(info.c.toarray()).ravel()
        self.offset = float(np.ravel(info.c_offset)[0]) if np.size(info.c_offset) else 0.0
        inf = np.inf
        self.lower = np.array([-inf if v.lb is None else v.lb for v in self.columns], float)
        self.upper = np.array([inf if v.ub is None else v.ub for v in self.columns], float)
        self.integrality = np.array([int(v.is_integer()) for v in self.columns], np.int8)
        kinds = np.array([int(row.bound_type) for row in info.rows])  # 1 <=, -1 >=, 0 ==
        rhs = np.asarray(info.rhs, float)
        self._A = sp.csr_matrix(info.A)
        self._lo = np.where(kinds <= 0, rhs, -inf)
        self._hi = np.where(kinds >= 0, rhs, inf)
        self.n_row = self._A.shape[0]

    def matrix(self):
        return self._A, self._lo, self._hi

    def size(self):
        """``(n_variables, n_constraints, n_binary)`` after Pyomo's folding of fixed ones."""
        return self.n_col, self.n_row, int(self.integrality.sum())

    def values(self, x):
        """Column values by Pyomo variable name; fixed variables at their value."""
        return {v.name: float(val) for v, val in zip(self.columns, x, strict=True)}


def literal_tree(model, values, X, max_depth):
    """The literal model's tree (``Split``/``Leaf`` with samples) from solved values."""
    from sktree_symbolic._tree import Leaf, Split, split_threshold

    def value(var):
        return var.value if var.fixed else values.get(var.name, 0.0)

    n = X.shape[0]
    nodes = list(range(1, 2 ** (max_depth + 1)))
    z = np.array([[value(model.z[i, node]) for node in nodes] for i in range(n)])
    assigned = np.asarray(nodes)[np.argmax(z, axis=1)]

    def under(node):
        a, hit = assigned.copy(), assigned == node
        while np.any(a > node):
            a = a // 2
            hit |= a == node
        return hit

    def build(node, samples):
        if node >= 2**max_depth or value(model.split[node]) < 0.5:
            return Leaf(samples=samples)
        feature = max(range(X.shape[1]), key=lambda f: value(model.a[f, node]))
        left = samples[under(2 * node)[samples]]
        right = samples[under(2 * node + 1)[samples]]
        if left.size == 0 or right.size == 0:
            return build(2 * node + (left.size == 0), samples)
        lo, hi = X[left, feature].max(), X[right, feature].min()
        return Split(feature=feature, threshold=float(split_threshold(lo, hi)), samples=samples,
                     left=build(2 * node, left), right=build(2 * node + 1, right))

    return build(1, np.arange(n))
