"""Solvers of the symbolic decision tree problem: the MILP (``milp``)."""
