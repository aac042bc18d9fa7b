"""What a label is, and what identifies it: the records and fingerprints of the labelling.

One module that :mod:`~sktree_symbolic.mpc.data` (which labels states),
:mod:`~sktree_symbolic.mpc.adapters` (the controllers that solve them) and
:mod:`~sktree_symbolic.mpc.store` (which keeps the labels on disk) all import,
and that imports none of them: the three share these definitions without
importing each other in a circle.

- :class:`LabelRecord`: the outcome of one solve;
- :func:`jsonable` and :func:`fingerprint`: a controller's settings as plain
  JSON and their SHA-256 (what a label store checks a resumed run against);
- :func:`states_digest`: the SHA-256 of an array of states (what a chunk of
  labels belongs to).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass

import numpy as np

__all__ = ["LabelRecord", "jsonable", "fingerprint", "states_digest"]


@dataclass(frozen=True)
class LabelRecord:
    """The outcome of one solve (a chunk of labels is a list of these).

    Parameters
    ----------
    u : ndarray of shape (n_inputs,) or None
        The first move; ``None`` when the solve failed without one.
    status : str
        The solver's return status, or ``"error: <type>: <message>"``.
    success : bool
        Whether the move is a label.
    iterations : int
        Solver iterations (-1 if unknown).
    solve_time : float
        Seconds of the solve.
    violated : bool, default=False
        Whether a soft MPC's predicted states leave the state bounds.
    """

    u: np.ndarray | None
    status: str
    success: bool
    iterations: int
    solve_time: float
    violated: bool = False


def jsonable(value):
    """Settings as plain JSON values (arrays as lists, floats kept exact by repr).

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic.mpc.records import jsonable
    >>> jsonable({"b": np.array([0.1, 2]), "a": (1, None)})
    {'a': [1, None], 'b': ['0.1', '2.0']}
    """
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in sorted(value.items(), key=lambda kv: str(kv[0]))}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (np.floating, float)):
        return repr(float(value))  # repr round-trips: equal strings <=> equal floats
    if isinstance(value, (np.integer, int, bool, str)) or value is None:
        return value.item() if isinstance(value, np.generic) else value
    return repr(value)


def fingerprint(settings):
    """SHA-256 of a settings dictionary (stable across processes and runs).

    Examples
    --------
    >>> from sktree_symbolic.mpc.records import fingerprint
    >>> fingerprint({"horizon": 10}) == fingerprint({"horizon": 10})
    True
    >>> fingerprint({"horizon": 10}) == fingerprint({"horizon": 11})
    False
    """
    text = json.dumps(jsonable(settings), sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def states_digest(X):
    """SHA-256 of a float array (its shape and bytes, as float64 in C order).

    Examples
    --------
    >>> from sktree_symbolic.mpc.records import states_digest
    >>> states_digest([[1.0, 2.0]]) == states_digest([[1, 2]])
    True
    """
    X = np.ascontiguousarray(X, dtype=np.float64)
    h = hashlib.sha256(str(X.shape).encode())
    h.update(X.tobytes())
    return h.hexdigest()
