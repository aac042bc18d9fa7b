"""Plots of a fitted symbolic tree: the tree with its formulas, and its partition.

matplotlib is an optional dependency (``pip install sktree-symbolic[plot]``);
it is imported inside the functions only, so importing this module does not
need it.
"""

from __future__ import annotations

import numpy as np
from sklearn.utils.validation import check_is_fitted

from ._tree import LEFT_OPERATOR, leaf_boxes, leaf_regions, walk
from .basis import display_name
from .export import (
    _basis_expressions,
    _check_precision,
    _feature_names,
    _feature_symbols,
    _fmt,
    _join_terms,
    _latex_symbol_names,
    _latex_terms,
    _sympy_form,
    _text_form,
    leaf_expression_text,
)

__all__ = ["plot_tree", "plot_partition"]


def _pyplot():
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "Plotting needs matplotlib: pip install matplotlib "
            "(or pip install sktree-symbolic[plot])."
        ) from exc
    return plt


def _chunks(items, size):
    return [items[i:i + size] for i in range(0, len(items), size)] or [[]]


def _leaf_label(model, node, precision, latex, terms_per_line):
    """The lines of a leaf's box: one formula per output, wrapped, and the sample count."""
    tree = model.tree_
    lines = []
    exprs = None
    if latex:
        try:
            symbols = _feature_symbols(model)
            exprs = _basis_expressions(model, symbols, "plot_tree")
            names = _latex_symbol_names(symbols)
        except ValueError:
            exprs = None  # a basis without formulas: fall back to its names
    for o in range(tree.n_outputs):
        target = "y" if tree.n_outputs == 1 else f"y_{{{o}}}" if exprs is not None else f"y{o}"
        coef = tree.coef3[node, o]
        if exprs is not None:
            terms = _latex_terms(coef, exprs, precision, names)
            chunks = _chunks(terms, terms_per_line)
            for i, chunk in enumerate(chunks):
                text = _join_terms(chunk)
                if i > 0 and chunk and not chunk[0][0]:
                    text = "+ " + text  # a continued line starts with its sign
                lines.append(f"${target} = {text}$" if i == 0 else f"${text}$")
        else:
            lines.append(f"{target} = {leaf_expression_text(coef, model.basis_names_, precision)}")
    lines.append(f"samples: {tree.n_node_samples[node]}")
    return "\n".join(lines)


def plot_tree(model, ax=None, precision=3, latex=True, terms_per_line=3, fontsize=9):
    """Draw the tree: the split at every branching node and the formula of every leaf.

    A branching node reads ``x_f < b``; its left edge is the ``yes`` branch
    and its right edge the ``no`` branch (``x_f >= b``), as in
    :func:`~sktree_symbolic.export.export_text`. Each leaf shows its
    expression (zero coefficients left out) and its number of training
    samples, like Fig. 2 of the paper.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator.
    ax : matplotlib Axes, optional
        Where to draw; default: a new figure sized to the tree.
    precision : int, default=3
        Significant digits of thresholds and coefficients.
    latex : bool, default=True
        Typeset the formulas with matplotlib's mathtext (no LaTeX install
        needed). ``False``, or a basis without sympy expressions, writes
        them as plain text with the basis's names.
    terms_per_line : int, default=3
        Terms of a formula per line of a leaf's box.
    fontsize : float, default=9
        Font size of the node texts.

    Returns
    -------
    ax : matplotlib Axes

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.plotting import plot_tree
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> ax = plot_tree(model)
    >>> texts = {t.get_gid(): t.get_text() for t in ax.texts}
    >>> texts["split-0"], texts["leaf-1"]
    ('$x_{0} < 1$', '$y = 2 x_{0}$\\nsamples: 6')
    """
    check_is_fitted(model, "tree_")
    precision = _check_precision(precision, allow_none=False)
    if isinstance(terms_per_line, bool) or not isinstance(terms_per_line, (int, np.integer)) \
            or terms_per_line < 1:
        raise ValueError(f"terms_per_line must be a positive int; got {terms_per_line!r}.")
    plt = _pyplot()
    tree = model.tree_
    depth = tree.max_depth
    if ax is None:
        _, ax = plt.subplots(figsize=(max(4.0, 3.6 * tree.n_leaves), 1.6 * (depth + 1) + 0.6))

    use_latex = bool(latex)
    if use_latex:
        try:
            symbols = _feature_symbols(model)
            _basis_expressions(model, symbols, "plot_tree")
            latex_names = _latex_symbol_names(symbols)
        except ValueError:
            use_latex = False
    features = [display_name(f) for f in _feature_names(model)]
    box = {"boxstyle": "round,pad=0.4", "linewidth": 0.8}
    counter = iter(range(tree.n_leaves))

    # One walk, leaves first: a leaf sits at the next x position left to
    # right, a branching node midway between its children; depth runs down.
    def on_leaf(node, path):
        x, y = float(next(counter)), -float(len(path))
        label = _leaf_label(model, node, precision, use_latex, terms_per_line)
        ax.text(x, y, label, ha="center", va="top", fontsize=fontsize, zorder=3,
                bbox={**box, "facecolor": "#eef5e9", "edgecolor": "#4a7a3a"}, gid=f"leaf-{node}")
        return x, y

    def on_split(cond, left, right, path):
        x, y = (left[0] + right[0]) / 2.0, -float(len(path))
        thr = _fmt(cond.threshold, precision)
        if use_latex:
            import sympy

            form = sympy.latex(_sympy_form(cond, symbols, precision), symbol_names=latex_names)
            label = f"${form} {LEFT_OPERATOR} {thr}$"
        else:
            label = f"{_text_form(cond, features, precision)} {LEFT_OPERATOR} {thr}"
        ax.text(x, y, label, ha="center", va="center", fontsize=fontsize, zorder=3,
                bbox={**box, "facecolor": "#e8eef7", "edgecolor": "#3a5a8a"},
                gid=f"split-{cond.node}")
        for (cx, cy), word in ((left, "yes"), (right, "no")):
            ax.plot([x, cx], [y, cy], color="0.4", linewidth=1.0, zorder=1)
            ax.text((x + cx) / 2.0, (y + cy) / 2.0, word, ha="center", va="center",
                    fontsize=fontsize - 1, color="0.3", zorder=2,
                    bbox={"boxstyle": "square,pad=0.1", "facecolor": "white", "edgecolor": "none"})
        return x, y

    walk(tree, on_leaf, on_split)
    ax.set_xlim(-0.6, tree.n_leaves - 0.4)
    ax.set_ylim(-depth - 1.0, 0.5)
    ax.set_axis_off()
    return ax


def _resolve_features(model, features):
    names = _feature_names(model)
    if features is None:
        if model.n_features_in_ > 2:
            raise ValueError(
                f"The model has {model.n_features_in_} features; choose one or two to plot "
                "with features=[...] (indices or names); the others are held at `reference`."
            )
        return list(range(model.n_features_in_))
    if isinstance(features, (str, int, np.integer)):
        features = [features]
    out = []
    for f in features:
        if isinstance(f, str):
            if f not in names:
                raise ValueError(f"features: {f!r} is not a feature name; the names are {names}.")
            out.append(names.index(f))
        elif isinstance(f, (int, np.integer)) and not isinstance(f, bool) \
                and 0 <= f < model.n_features_in_:
            out.append(int(f))
        else:
            raise ValueError(
                f"features: {f!r} is neither a feature name nor an index in "
                f"[0, {model.n_features_in_ - 1}]."
            )
    if not 1 <= len(out) <= 2 or len(set(out)) != len(out):
        raise ValueError(f"features must name one or two distinct features; got {features!r}.")
    return out


def plot_partition(model, X, y=None, features=None, reference=None, output=0, ax=None,
                   resolution=200, cmap="viridis"):
    """Show the leaf regions in one or two features and the prediction over the data.

    With one feature: the prediction against the feature, each leaf's
    interval shaded and labelled with its leaf id, dashed lines at the
    thresholds and the data ``(X, y)`` as points. With two features: the
    prediction as a colour map, each leaf's rectangle (a ``Rectangle``
    patch; for a tree with oblique splits its convex polygon, a ``Polygon``
    patch, whose edges are the hyperplanes at any angle) outlined and
    labelled, and the data as points coloured by ``y`` on the same scale.
    Splits on features that are not plotted are evaluated at ``reference``
    (an oblique split on plotted and other features becomes a line shifted
    by the other features' terms).

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator.
    X : array-like of shape (n_samples, n_features)
        The data; its range in the plotted features sets the axes (no
        margin, so a basis defined on the data's range only, like the
        paper's, is never evaluated outside it).
    y : array-like of shape (n_samples,) or (n_samples, n_outputs), optional
        Targets to show as points.
    features : int, str or list of one or two of them, optional
        The features to plot; default: all of them when there are one or
        two.
    reference : array-like of shape (n_features,), optional
        Values of the features that are not plotted (default: the median of
        ``X``).
    output : int, default=0
        The output shown, for a model with several.
    ax : matplotlib Axes, optional
        Where to draw; default: a new figure.
    resolution : int, default=200
        Grid points per plotted feature.
    cmap : str, default="viridis"
        Colour map of the two-feature plot.

    Returns
    -------
    ax : matplotlib Axes

    Examples
    --------
    >>> import matplotlib
    >>> matplotlib.use("Agg")
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.plotting import plot_partition
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> ax = plot_partition(model, X, y)
    >>> sorted(t.get_text() for t in ax.texts)
    ['leaf 1', 'leaf 2']
    """
    check_is_fitted(model, "tree_")
    plt = _pyplot()
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != model.n_features_in_:
        raise ValueError(f"X must have shape (n_samples, {model.n_features_in_}); got {X.shape}.")
    n_out = model.tree_.n_outputs
    if isinstance(output, bool) or not isinstance(output, (int, np.integer)) or not 0 <= output < n_out:
        raise ValueError(f"output must be an int in [0, {n_out - 1}]; got {output!r}.")
    if isinstance(resolution, bool) or not isinstance(resolution, (int, np.integer)) or resolution < 2:
        raise ValueError(f"resolution must be an int >= 2; got {resolution!r}.")
    plotted = _resolve_features(model, features)
    if reference is None:
        reference = np.median(X, axis=0)
    reference = np.asarray(reference, dtype=np.float64).reshape(-1)
    if reference.shape != (model.n_features_in_,):
        raise ValueError(
            f"reference must hold {model.n_features_in_} values (one per feature); "
            f"got shape {reference.shape}."
        )
    if y is not None:
        y = np.asarray(y, dtype=np.float64)
        y = y.reshape(len(y), -1)[:, output]
        if len(y) != len(X):
            raise ValueError(f"y has {len(y)} rows but X has {len(X)}.")
    limits = {f: (float(X[:, f].min()), float(X[:, f].max())) for f in plotted}
    names = [display_name(f) for f in _feature_names(model)]
    oblique = bool(model.tree_.is_oblique.any())
    if oblique:
        # Oblique splits: intervals (one feature) or polygons (two), cut by lines at any angle.
        found = leaf_regions(model.tree_, limits, reference)
        regions = ([(leaf, {plotted[0]: list(r)}) for leaf, r in found] if len(plotted) == 1
                   else found)
    else:
        regions = leaf_boxes(model.tree_, limits, reference)
    target = "y" if n_out == 1 else f"y{output}"

    def predict(points):
        pred = np.asarray(model.predict(points), dtype=np.float64)
        return pred.reshape(len(points), -1)[:, output]

    if ax is None:
        _, ax = plt.subplots(figsize=(6.4, 4.4))
    colors = plt.get_cmap("tab10")
    if len(plotted) == 1:
        f = plotted[0]
        for i, (leaf, box) in enumerate(regions):
            lo, hi = box[f]
            color = colors(i % 10)
            ax.axvspan(lo, hi, color=color, alpha=0.12, linewidth=0)
            grid = np.linspace(lo, hi, max(2, resolution // len(regions)))
            if hi > lo:
                grid = grid[:-1] if i < len(regions) - 1 else grid  # [lo, hi) but the last
            points = np.tile(reference, (len(grid), 1))
            points[:, f] = grid
            ax.plot(grid, predict(points), color=color, linewidth=2.0, label=f"leaf {leaf}")
            ax.text((lo + hi) / 2.0, 0.97, f"leaf {leaf}", transform=ax.get_xaxis_transform(),
                    ha="center", va="top", fontsize=9, color=color)
        for _leaf, box in regions[1:]:
            ax.axvline(box[f][0], color="0.3", linestyle="--", linewidth=0.8)
        if y is not None:
            ax.scatter(X[:, f], y, s=14, color="k", zorder=3, label="data")
        ax.set_xlabel(names[f])
        ax.set_ylabel(target)
        ax.set_xlim(*limits[f])
        return ax

    from matplotlib.patches import Polygon, Rectangle

    fx, fy = plotted
    gx = np.linspace(*limits[fx], resolution)
    gy = np.linspace(*limits[fy], resolution)
    GX, GY = np.meshgrid(gx, gy)
    points = np.tile(reference, (GX.size, 1))
    points[:, fx], points[:, fy] = GX.ravel(), GY.ravel()
    Z = predict(points).reshape(GX.shape)
    lo_c = min(Z.min(), y.min()) if y is not None else Z.min()
    hi_c = max(Z.max(), y.max()) if y is not None else Z.max()
    mesh = ax.pcolormesh(GX, GY, Z, shading="auto", cmap=cmap, vmin=lo_c, vmax=hi_c)
    ax.figure.colorbar(mesh, ax=ax, label=target)
    for leaf, region in regions:
        if oblique:
            patch = Polygon(region, closed=True, fill=False, edgecolor="k", linewidth=1.2,
                            gid=f"leaf-{leaf}")
            cx, cy = region.mean(axis=0)  # inside: the polygon is convex
        else:
            (x0, x1), (y0, y1) = region[fx], region[fy]
            patch = Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, edgecolor="k",
                              linewidth=1.2, gid=f"leaf-{leaf}")
            cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
        ax.add_patch(patch)
        ax.text(cx, cy, f"leaf {leaf}", ha="center", va="center",
                fontsize=9, bbox={"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.7})
    if y is not None:
        ax.scatter(X[:, fx], X[:, fy], c=y, cmap=cmap, vmin=lo_c, vmax=hi_c, s=18,
                   edgecolors="k", linewidths=0.5, zorder=3)
    else:
        ax.scatter(X[:, fx], X[:, fy], s=10, color="k", zorder=3)
    ax.set_xlabel(names[fx])
    ax.set_ylabel(names[fy])
    ax.set_xlim(*limits[fx])
    ax.set_ylim(*limits[fy])
    return ax
