"""Read and deploy a fitted symbolic tree: text, sympy, LaTeX, generated Python and C, CasADi.

Every view here is built from the fitted arrays ``model.tree_``, walked by the
one walker of :mod:`sktree_symbolic._tree`, and the basis functions' sympy
expressions (:meth:`~sktree_symbolic.basis.SymbolicBasis.expressions`):

- :func:`export_text`: the splits and leaf formulas as indented text (works
  for any basis: it uses the basis's names);
- :func:`leaf_expressions`, :func:`to_sympy`: each leaf's expression, and the
  whole law as a :class:`sympy.Piecewise`, in symbols named after the
  features;
- :func:`to_latex`: LaTeX of one leaf or of the whole law;
- :func:`to_python` / :func:`compile_python`: the source of one
  dependency-free Python function (standard library ``math`` only) and the
  callable it defines;
- :func:`to_c` / :func:`compile_c`: a self-contained C99 function, its
  header and a batch entry point (``double`` or ``float``, no allocation,
  libm only; or fixed point ``q15``/``q31``/``q<n>``, integers only, with
  :func:`fixed_point_law`'s certified error), and a helper that builds it with the system's C compiler and
  loads it through :mod:`ctypes`;
- :func:`to_casadi`: a ``casadi.Function`` (nested ``if_else``) for
  simulation and NMPC with CasADi.

The modules: ``text`` (text, sympy, LaTeX), ``codegen`` (the one code
emitter with its Python and C dialects), ``fixed`` (the fixed-point program
and its error bound), ``cbuild`` (compile and load C), ``casadi_law``
(CasADi).

Zero coefficients vanish from every view. The generated code follows the
routing rule of :func:`sktree_symbolic._tree.goes_right` exactly (right when
``x[feature] >= threshold``, or ``a'x >= threshold`` at an oblique split, with
``a'x`` summed in the order ``predict`` sums it) and returns NaN when any input is NaN, so that a
missing measurement never selects a leaf silently. Inputs outside the
training data's range are *not* clipped: they fall into the outermost leaves,
whose expressions are then extrapolated (where a basis function is undefined,
e.g. ``exp(1/x)`` at ``x = 0``, the generated Python raises the ``math``
module's error and the C code returns ``inf`` or ``nan``). The *outputs* are
clipped to the estimator's ``clip_bounds_`` where it has them, exactly as
``predict`` clips.
"""

from .casadi_law import to_casadi
from .cbuild import CompiledC, compile_c, find_c_compiler
from .codegen import CCode, compile_python, to_c, to_python
from .fixed import FixedPointLaw, fixed_point_law
from .text import (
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
    export_text,
    leaf_expression_text,
    leaf_expressions,
    to_latex,
    to_sympy,
)

__all__ = [
    "export_text",
    "leaf_expression_text",
    "leaf_expressions",
    "to_sympy",
    "to_latex",
    "to_python",
    "compile_python",
    "to_c",
    "CCode",
    "fixed_point_law",
    "FixedPointLaw",
    "compile_c",
    "CompiledC",
    "find_c_compiler",
    "to_casadi",
]

# plotting.py uses these helpers of the text views
_PRIVATE_FOR_PLOTTING = (_basis_expressions, _check_precision, _feature_names, _feature_symbols,
                         _fmt, _join_terms, _latex_symbol_names, _latex_terms, _sympy_form,
                         _text_form)
