"""The state check is the controller's (issue 27 item 4).

The ``mpc`` package's import graph (no circle; ``records`` the floor that data, adapters and
store import) is checked with the whole package's in ``tests/test_architecture.py``.
"""

import pytest


def test_check_states_is_the_controllers():
    from sktree_symbolic.mpc import double_integrator

    mpc = double_integrator().controller
    with pytest.raises(ValueError, match=r"outside the state bounds \[\[-5.0, 5.0\], \[-5.0, 5.0\]\]"):
        mpc.check_states([[6.0, 0.0]])
