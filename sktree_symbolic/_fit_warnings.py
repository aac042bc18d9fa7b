"""The warnings a fit gives about its bounds."""

__all__ = ["BoundBindingWarning", "UncertifiedBoundsWarning"]


class BoundBindingWarning(UserWarning):
    """``coef_bound`` or ``prediction_bounds`` limits the fitted law."""


class UncertifiedBoundsWarning(BoundBindingWarning):
    """``prediction_bounds_on="box"`` returns a law whose bounds over the box are not
    certified (``prediction_bounds_certified_`` is ``False``)."""
