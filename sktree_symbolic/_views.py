"""The fitted law's text, symbolic and code views: thin delegations.

:class:`~sktree_symbolic.SymbolicTreeRegressor` inherits them; the work (and
the examples) are in :mod:`sktree_symbolic.export`,
:mod:`sktree_symbolic._range` and :mod:`sktree_symbolic.policy`.
"""

from __future__ import annotations

from ._problem import Deadline

__all__ = ["LawViewsMixin"]


class LawViewsMixin:
    """Exports of a fitted :class:`~sktree_symbolic.SymbolicTreeRegressor`."""

    def export_text(self, precision=4):
        """The splits and each leaf's expression as indented text.

        Parameters
        ----------
        precision : int, default=4
            Significant digits of thresholds and coefficients.

        Returns
        -------
        text : str
        """
        from .export import export_text

        return export_text(self, precision=precision)

    def to_sympy(self, precision=None, symbols=None):
        """The law as a ``sympy.Piecewise`` (:func:`sktree_symbolic.export.to_sympy`).

        Parameters
        ----------
        precision : int or None, default=None
            ``None`` keeps the exact values; an int rounds to that many significant digits.
        symbols : list of sympy.Symbol, optional
            One symbol per feature.

        Returns
        -------
        law : sympy.Expr or sympy.Matrix
        """
        from .export import to_sympy

        return to_sympy(self, precision=precision, symbols=symbols)

    def to_latex(self, precision=4, leaf=None):
        """LaTeX of the law or of one leaf (:func:`sktree_symbolic.export.to_latex`).

        Parameters
        ----------
        precision : int, default=4
            Significant digits of coefficients and thresholds.
        leaf : int or None, default=None
            A leaf id of ``tree_`` for that leaf's expression only.

        Returns
        -------
        latex : str
        """
        from .export import to_latex

        return to_latex(self, precision=precision, leaf=leaf)

    def to_python(self, function_name="control_law"):
        """Source of a dependency-free Python function ``f(x)``
        (:func:`sktree_symbolic.export.to_python`).

        Parameters
        ----------
        function_name : str, default="control_law"

        Returns
        -------
        source : str
        """
        from .export import to_python

        return to_python(self, function_name=function_name)

    def to_c(self, function_name="control_law", dtype="double", box=None, layout="unrolled"):
        """A self-contained C99 function, header and batch entry point
        (:func:`sktree_symbolic.export.to_c`).

        Parameters
        ----------
        function_name : str, default="control_law"
        dtype : {"double", "float", "q15", "q31"} or "q<n>", default="double"
        box : array-like of shape (n_features, 2) or None, default=None
            The states' box; fixed-point types only.
        layout : {"unrolled", "table"}, default="unrolled"

        Returns
        -------
        code : CCode
        """
        from .export import to_c

        return to_c(self, function_name=function_name, dtype=dtype, box=box, layout=layout)

    def output_range(self, bounds, tol=1e-6, max_boxes=200_000, *, clipped=True,
                     time_limit=None):
        """Certified range of the law over a box of states, leaf by leaf
        (:func:`sktree_symbolic._range.output_range`).

        Parameters
        ----------
        bounds : array-like of shape (n_features, 2)
            ``(lower, upper)`` of every feature: the operating box.
        tol : float, default=1e-6
            Absolute tolerance of the extremes, in the output's units.
        max_boxes : int, default=200_000
            Work bound of each search (a stopped search still returns certified bounds).
        clipped : bool, default=True
            The range of the clipped law (``predict``), or of the leaves' raw expressions.
        time_limit : float or None, default=None
            Wall-clock seconds for all the searches.

        Returns
        -------
        ranges : list of LeafRange
            One per leaf that meets the box.

        Examples
        --------
        >>> import numpy as np
        >>> from sktree_symbolic import SymbolicTreeRegressor
        >>> X = np.linspace(0, 2, 21).reshape(-1, 1)
        >>> y = np.where(X[:, 0] < 1, X[:, 0] ** 2 - X[:, 0], 1.0)
        >>> model = SymbolicTreeRegressor(max_depth=1, coef_penalty=0).fit(X, y)
        >>> first = model.output_range([[0.0, 2.0]])[0].outputs[0]
        >>> round(first.min_value, 6), round(float(first.argmin[0]), 3)
        (-0.25, 0.5)
        """
        from ._range import output_range

        if time_limit is not None and not (isinstance(time_limit, (int, float))
                                           and not isinstance(time_limit, bool)
                                           and time_limit > 0):
            raise ValueError(f"time_limit must be a positive number of seconds or None; got "
                             f"{time_limit!r}.")
        return output_range(self, bounds, tol=tol, max_boxes=max_boxes, clipped=bool(clipped),
                            deadline=None if time_limit is None else Deadline(time_limit))

    def to_casadi(self, function_name="control_law"):
        """The law as a ``casadi.Function`` ``u = f(x)``
        (:func:`sktree_symbolic.export.to_casadi`).

        Parameters
        ----------
        function_name : str, default="control_law"

        Returns
        -------
        law : casadi.Function
        """
        from .export import to_casadi

        return to_casadi(self, function_name=function_name)

    def as_policy(self, backend="python", **kwargs):
        """The law as a callable ``x -> u`` with no validation per call
        (:class:`sktree_symbolic.policy.TreePolicy`).

        Parameters
        ----------
        backend : {"python", "c", "numpy"}, default="python"
        **kwargs
            Passed to ``TreePolicy`` (``dtype``, ``compiler``).

        Returns
        -------
        policy : TreePolicy
        """
        from .policy import TreePolicy

        return TreePolicy(self, backend=backend, **kwargs)
