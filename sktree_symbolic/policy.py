"""A fitted tree as a control policy ``x -> u``, with no validation per call.

:func:`sktree_symbolic.mpc.simulate_closed_loop` (and any controller loop)
calls a policy once per sampling instant with one state. ``model.predict``
validates its input with scikit-learn on every call, which costs more than
evaluating the law (docs/policy_speed.md); :class:`TreePolicy` does all the
checking once, when it is built, and then evaluates the law through the generated Python function, the
compiled C function or the fitted arrays.
"""

from __future__ import annotations

import math

import numpy as np
from sklearn.utils.validation import check_is_fitted

from ._tree import route
from .export import compile_c, compile_python, to_c, to_python

__all__ = ["TreePolicy"]

_BACKENDS = ("python", "c", "numpy")


class TreePolicy:
    """A fitted symbolic tree (or its generated code) as a callable ``x -> u``.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator.
    backend : {"python", "c", "numpy"}, default="python"
        How the law is evaluated:

        - ``"python"``: the dependency-free function of
          :func:`~sktree_symbolic.export.to_python` (times per action:
          docs/policy_speed.md);
        - ``"c"``: the C code of :func:`~sktree_symbolic.export.to_c`,
          compiled with the system's C compiler and called through ctypes;
        - ``"numpy"``: the fitted arrays ``tree_`` and ``basis_``; the only
          backend for a basis without sympy expressions (e.g.
          ``SplineTransformer``), whose ``transform`` still runs its own
          checks.
    dtype : {"double", "float"}, default="double"
        C type for ``backend="c"``.
    compiler : str or None, default=None
        C compiler for ``backend="c"`` (default: ``$CC``, cc, gcc, clang).

    Attributes
    ----------
    backend : str
        The backend in use.
    n_features, n_outputs : int
        Lengths of one state and one action.
    source : str or None
        The generated Python or C source (``None`` for ``"numpy"``).
    compiled : CompiledC or None
        The loaded C library for ``backend="c"``.

    Notes
    -----
    A policy pickles (to be sent to worker processes, e.g. by
    :func:`~sktree_symbolic.mpc.generate_dataset` or a
    ``ProcessPoolExecutor``): the Python backend compiles its source again
    on unpickling, the C backend compiles its C source again (so the
    receiving machine needs a C compiler), the numpy backend keeps the
    fitted tree and basis.

    A call does no validation: ``x`` must be one state, a sequence or a
    1-D array of ``n_features`` floats in the training columns' order. NaN
    in any input gives NaN in every output; states outside the training
    range are extrapolated. The policy has no ``predict`` method on purpose:
    :func:`~sktree_symbolic.mpc.simulate_closed_loop` treats an object with
    ``predict`` as an estimator and validates every call.

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.policy import TreePolicy
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> policy = TreePolicy(model)
    >>> round(policy(np.array([0.25])), 12), round(policy([1.5]), 12)
    (0.5, 3.0)
    """

    def __init__(self, model, backend="python", dtype="double", compiler=None):
        check_is_fitted(model, "tree_")
        if backend not in _BACKENDS:
            raise ValueError(f"backend must be one of {_BACKENDS}; got {backend!r}.")
        self.backend = backend
        self.n_features = int(model.n_features_in_)
        self.n_outputs = int(model.tree_.n_outputs)
        self.source = None
        self.compiled = None
        self._numpy = None
        if backend == "python":
            self.source = to_python(model)
        elif backend == "c":
            code = to_c(model, dtype=dtype)
            self.source = code.source
            self.compiled = compile_c(code, compiler=compiler)
        else:
            # what the numpy law needs, and all a pickle of it holds
            self._numpy = (model.tree_, model.basis_, self.n_features, self.n_outputs,
                           getattr(model, "clip_bounds_", None))
        self._fn = self._make_law()

    def _make_law(self):
        if self.backend == "python":
            return _list_input(compile_python(self.source))
        if self.backend == "c":
            return self.compiled
        return _numpy_law(*self._numpy)

    def __getstate__(self):
        # The law is a closure or generated code, which pickle cannot carry;
        # it is rebuilt from the source (or the C library from its code).
        state = self.__dict__.copy()
        state.pop("_fn", None)
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._fn = self._make_law()

    def __call__(self, x):
        """The action for one state.

        Parameters
        ----------
        x : sequence of float or ndarray of shape (n_features,)
            One state.

        Returns
        -------
        u : float or tuple of float
            A float for one output, a tuple of ``n_outputs`` floats for
            several.
        """
        return self._fn(x)

    def __repr__(self):
        return (f"TreePolicy(backend={self.backend!r}, n_features={self.n_features}, "
                f"n_outputs={self.n_outputs})")


def _list_input(function):
    """Feed the generated Python function plain floats.

    Arithmetic on numpy scalars (what indexing an ndarray gives) is several
    times slower than on floats; ``tolist`` converts a state in one call.
    """
    ndarray = np.ndarray

    def law(x):
        return function(x.tolist() if x.__class__ is ndarray else x)

    law.__wrapped__ = function
    return law


def _numpy_law(tree, basis, n_features, n_outputs, clip_bounds=None):
    """Evaluate from the fitted arrays: route in Python, basis via its transform, clip
    to ``clip_bounds`` (the estimator's ``clip_bounds_``) as ``predict`` does."""
    lists = tree.routing_lists()
    coef3 = tree.coef3
    nan = math.nan if n_outputs == 1 else (math.nan,) * n_outputs

    def law(x):
        x = np.asarray(x, dtype=np.float64).reshape(n_features)
        if np.isnan(x).any():
            return nan
        node = route(lists, x.tolist())
        phi = np.asarray(basis.transform(x.reshape(1, -1)), dtype=np.float64)[0]
        y = coef3[node] @ phi
        if clip_bounds is not None:
            y = np.clip(y, clip_bounds[:, 0], clip_bounds[:, 1])
        return float(y[0]) if n_outputs == 1 else tuple(y.tolist())

    return law
