"""Exact certificates for tree laws on linear plants, by LP and MILP on HiGHS.

For a plant ``x+ = A x + B u`` under polytopic constraints and a fitted
:class:`~sktree_symbolic.SymbolicTreeRegressor` with affine leaves (axis or
oblique splits, ``clip_bounds``, one or several outputs):

- :class:`AffineTreeLaw` reads the tree as a piecewise-affine function on
  closed polytopes; :func:`~sktree_symbolic.verify.law.encode_pieces` is its
  MILP encoding (convex hull, no big-M);
- :class:`LinearMPC` is a linear MPC (condensed QP, solved by HiGHS), with
  :meth:`LinearMPC.feasible_set` and the LQR's maximal invariant set as
  terminal set; :func:`explicit_mpc` gives its critical regions, which cover
  the feasible set;
- :func:`worst_case_error` certifies ``max |u_tree - u_MPC|`` exactly, with
  the state that attains it;
- :func:`check_invariance` certifies that a polytope is invariant under the
  closed loop, or gives a counterexample state;
- :func:`check_contraction` certifies that a polyhedral Lyapunov function
  decreases on a polytope, :func:`certify_region` scales a shape to the
  largest such region and :func:`backward_reachable` grows it by the law's
  own dynamics (a region of attraction);
- :func:`refit_until_certified` fits, certifies invariance, feeds the
  counterexample states back with the MPC's labels and refits;
- :func:`certify_invariant_box` (nonlinear plants, e.g. the exothermic CSTR
  of :func:`exothermic_cstr_rhs`) proves a box invariant under the sampled
  closed loop by interval branch and bound on the one-step map, integration
  error enclosed; :func:`largest_invariant_box` scales it;
- :func:`dcdc_converter` and :func:`double_integrator` are the case presets.

See the user guide's page "Certify a law" for what is proven and how.
"""

from .cases import dcdc_converter, double_integrator
from .certify import (
    ErrorCertificate,
    InvarianceCertificate,
    check_invariance,
    nudge_into_leaf,
    worst_case_error,
)
from .explicit import CriticalRegion, ExplicitMPC, explicit_mpc
from .law import AffineTreeLaw, Piece
from .mpc import LinearMPC, QPError
from .nonlinear import (
    BoxCertificate,
    certify_invariant_box,
    exothermic_cstr_rhs,
    largest_invariant_box,
    simulate_sampled,
)
from .polytope import Polytope
from .refit import RefitResult, RefitRound, invariance_counterexamples, refit_until_certified
from .region import (
    ContractionCertificate,
    ReachableUnion,
    RegionCertificate,
    backward_reachable,
    certify_region,
    check_contraction,
    closed_loop_equilibrium,
    contractive_set,
)
from .sets import max_invariant_set

__all__ = ["Polytope", "AffineTreeLaw", "Piece", "LinearMPC", "QPError", "explicit_mpc", "ExplicitMPC",
           "CriticalRegion", "worst_case_error", "ErrorCertificate", "check_invariance",
           "InvarianceCertificate", "nudge_into_leaf", "max_invariant_set", "dcdc_converter",
           "double_integrator", "check_contraction", "ContractionCertificate", "certify_region",
           "RegionCertificate", "backward_reachable", "ReachableUnion", "closed_loop_equilibrium",
           "contractive_set", "refit_until_certified", "RefitResult", "RefitRound",
           "invariance_counterexamples", "certify_invariant_box", "largest_invariant_box",
           "BoxCertificate", "exothermic_cstr_rhs", "simulate_sampled"]
