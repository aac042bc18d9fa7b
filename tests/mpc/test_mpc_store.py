"""The label store: a killed run resumes, solves only the missing chunks, ends identical."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("casadi")

from sktree_symbolic.mpc import (  # noqa: E402
    NonlinearMPC,
    generate_dataset,
    grid_states,
    isothermal_cstr,
    latin_hypercube_states,
)

SLOW_LAW = '''
import os
import time

import numpy as np


def law(x):
    # the delay comes from the environment, so the killed run and the resume are the same function
    time.sleep(float(os.environ.get("SLOW_LAW_DELAY", "0")))
    if x[0] == 0.5 and x[1] == 1.0:
        raise ValueError("no move here")
    return np.array([np.sin(3 * x[0]) * x[1], x[0] - x[1]]), {"iterations": int(10 * x[0]) + 1}
'''

RUN = '''
import sys
sys.path.insert(0, {dir!r})
from slow_law import law
from sktree_symbolic.mpc import generate_dataset, grid_states
X = grid_states([(0.0, 1.0), (0.0, 2.0)], [11, 9])
generate_dataset(law, X, store={store!r}, chunk_size=10, progress=False)
print("finished")
'''


def _same(a, b):
    np.testing.assert_array_equal(a.X, b.X)
    np.testing.assert_array_equal(a.U, b.U)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.iterations, b.iterations)
    np.testing.assert_array_equal(a.failed_states, b.failed_states)
    np.testing.assert_array_equal(a.failed_status, b.failed_status)


def test_killed_run_resumes_with_only_the_missing_chunks(tmp_path):
    (tmp_path / "slow_law.py").write_text(SLOW_LAW)
    store = tmp_path / "labels"
    script = tmp_path / "run.py"
    script.write_text(RUN.format(dir=str(tmp_path), store=str(store)))
    env = {**os.environ, "SLOW_LAW_DELAY": "0.02"}  # 0.2 s per chunk of 10, 10 chunks
    proc = subprocess.Popen([sys.executable, str(script)], env=env, stdout=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while len(list(store.glob("chunk-*.npz"))) < 3:
        assert proc.poll() is None, "the run ended before it could be killed"
        assert time.monotonic() < deadline
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    kept = {p.name: p.stat().st_mtime_ns for p in store.glob("chunk-*.npz")}
    assert 3 <= len(kept) < 10

    sys.path.insert(0, str(tmp_path))
    try:
        from slow_law import law

        X = grid_states([(0.0, 1.0), (0.0, 2.0)], [11, 9])
        with pytest.warns(UserWarning, match="1 of 99"):
            resumed = generate_dataset(law, X, store=store, chunk_size=10, progress=False)
        with pytest.warns(UserWarning, match="1 of 99"):
            serial = generate_dataset(law, X, chunk_size=10, progress=False)
        with pytest.warns(UserWarning, match="1 of 99"):  # a third call solves nothing
            again = generate_dataset(law, X, store=store, chunk_size=10, progress=False)
    finally:
        sys.path.remove(str(tmp_path))
        sys.modules.pop("slow_law", None)
    assert resumed.n_chunks_loaded == len(kept)
    assert resumed.n_chunks_solved == 10 - len(kept)  # only the missing ones
    for name, mtime in kept.items():  # the chunks paid for were read, not rewritten
        assert (store / name).stat().st_mtime_ns == mtime
    assert len(list(store.glob("chunk-*.npz"))) == 10
    _same(resumed, serial)
    assert list(resumed.failed_status) == ["error: ValueError: no move here"]
    assert (again.n_chunks_solved, again.n_chunks_loaded) == (0, 10)
    _same(again, serial)


@pytest.fixture(scope="module")
def cstr_states():
    return latin_hypercube_states([(0.1, 0.9)], 60, random_state=0)


def test_mpc_store_resumes_lost_and_damaged_chunks(tmp_path, cstr_states, capsys):
    mpc = isothermal_cstr().controller
    store = tmp_path / "cstr"
    full = generate_dataset(mpc, cstr_states, store=store, chunk_size=10, progress=False)
    assert (full.n_chunks_solved, full.n_chunks_loaded) == (6, 0)
    manifest = json.loads((store / "manifest.json").read_text())
    assert manifest["n_chunks"] == 6 and manifest["settings"]["horizon"] == 10
    (store / "chunk-000001.npz").unlink()
    (store / "chunk-000004.npz").write_bytes(b"half a file")  # damaged: solved again
    capsys.readouterr()
    resumed = generate_dataset(mpc, cstr_states, store=store, chunk_size=10, progress=True)
    assert (resumed.n_chunks_solved, resumed.n_chunks_loaded) == (2, 4)
    bar = capsys.readouterr().err
    assert "40/60" in bar and "60/60" in bar  # the bar starts from the labels in the store
    _same(resumed, full)
    # a copy of the controller (same settings) resumes the same store
    same = isothermal_cstr().controller
    again = generate_dataset(same, cstr_states, store=store, chunk_size=10, progress=False)
    assert again.n_chunks_loaded == 6


def test_store_refuses_other_settings(tmp_path, cstr_states):
    store = tmp_path / "cstr"
    case = isothermal_cstr()
    generate_dataset(case.controller, cstr_states[:20], store=store, chunk_size=10, progress=False)
    other = NonlinearMPC(case.system, horizon=12, step=0.5, setpoint=0.6, terminal_weight=99.0)
    with pytest.raises(ValueError, match=(
        r"was written by a run with different controller settings \(settings that differ: horizon, "
        r"terminal_weight\); it cannot be resumed with these. Pass another `store` directory")):
        generate_dataset(other, cstr_states[:20], store=store, chunk_size=10, progress=False)
    with pytest.raises(ValueError, match="different states"):
        generate_dataset(case.controller, cstr_states[:30], store=store, chunk_size=10, progress=False)
    with pytest.raises(ValueError, match="different chunk_size"):
        generate_dataset(case.controller, cstr_states[:20], store=store, chunk_size=5, progress=False)
    other_ipopt = isothermal_cstr(ipopt_options={"max_iter": 50}).controller
    with pytest.raises(ValueError, match="settings that differ: ipopt_options"):
        generate_dataset(other_ipopt, cstr_states[:20], store=store, chunk_size=10, progress=False)
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="non-empty directory without a manifest.json"):
        generate_dataset(case.controller, cstr_states[:20], store=tmp_path / "junk", progress=False)
