"""Human-readable views of a fitted symbolic tree."""

from __future__ import annotations

from sklearn.utils.validation import check_is_fitted

__all__ = ["export_text"]


def _fmt(value, precision):
    return f"{value:.{precision}g}"


def _feature_names(model):
    names = getattr(model, "feature_names_in_", None)
    if names is None:
        return [f"x{j}" for j in range(model.n_features_in_)]
    return [str(n) for n in names]


def leaf_expression_text(coef, basis_names, precision=4):
    """``c1*phi1 + c2*phi2 ...`` with zero terms left out ("0" if all are)."""
    terms = []
    for c, name in zip(coef, basis_names):
        if c == 0:
            continue
        mag = _fmt(abs(c), precision)
        term = mag if name == "1" else f"{mag}*{name}"
        terms.append(("- " if c < 0 else "+ ") + term)
    if not terms:
        return "0"
    text = " ".join(terms)
    return text[2:] if text.startswith("+ ") else "-" + text[2:]


def export_text(model, precision=4):
    """The splits and each leaf's expression of a fitted tree, as indented text.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator.
    precision : int, default=4
        Significant digits of thresholds and coefficients.

    Returns
    -------
    text : str
        One line per branch (``|--- x0 <  0.64``) and per leaf
        (``|--- y = 6.241 + 73.19*x0**3*exp(x0) ...``).
    """
    check_is_fitted(model, "tree_")
    tree = model.tree_
    features = _feature_names(model)
    names = list(model.basis_names_)
    coef3 = tree.coef3
    lines = []

    def visit(node, depth):
        indent = "|   " * depth + "|--- "
        if tree.children_left[node] == -1:
            for o in range(tree.n_outputs):
                target = "y" if tree.n_outputs == 1 else f"y{o}"
                expr = leaf_expression_text(coef3[node, o], names, precision)
                lines.append(f"{indent}{target} = {expr}  (samples: {tree.n_node_samples[node]})")
            return
        name = features[tree.feature[node]]
        thr = _fmt(tree.threshold[node], precision)
        lines.append(f"{indent}{name} <  {thr}")
        visit(tree.children_left[node], depth + 1)
        lines.append(f"{indent}{name} >= {thr}")
        visit(tree.children_right[node], depth + 1)

    visit(0, 0)
    return "\n".join(lines) + "\n"

