"""The label store: a killed run resumes, solves only the missing chunks, ends identical."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import sktree_symbolic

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
    # the killed run imports the package under test, not another installed copy
    root = str(Path(sktree_symbolic.__file__).resolve().parents[1])
    path = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    env = {**os.environ, "SLOW_LAW_DELAY": "0.02", "PYTHONPATH": path}  # 0.2 s per chunk of 10, 10 chunks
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


# ------------------------------------------------------------ what the store refuses
def quick_law(x):
    return np.array([x[0] + 2.0 * x[1]]), {"iterations": 1}


def other_law(x):
    return np.array([x[0] - x[1]]), {"iterations": 1}


QUICK_STATES = grid_states([(0.0, 1.0), (0.0, 1.0)], [5, 6])  # 30 states, 3 chunks of 10


def _quick(store, law=quick_law, states=QUICK_STATES, **kwargs):
    return generate_dataset(law, states, store=store, chunk_size=10, progress=False, **kwargs)


def _refused(store, *reasons):
    return re.escape(
        f"`store` {str(store)!r}: {len(reasons)} chunk file(s) do not belong to this run: "
        f"{'; '.join(reasons)}. Their labels would be wrong, so nothing was loaded. Delete those files "
        "(they are solved again on the next call), or delete the store to start over.")


def test_chunks_swapped_on_disk_are_refused(tmp_path):
    store = tmp_path / "labels"
    full = _quick(store)
    a, c = store / "chunk-000000.npz", store / "chunk-000002.npz"
    a.rename(store / "tmp.npz")
    c.rename(a)
    (store / "tmp.npz").rename(c)
    # the same number of rows, so before the hash each file's labels were taken for the other's states
    with pytest.raises(ValueError, match="^" + _refused(
            store,
            "chunk-000000.npz holds the labels of other states than chunk 0, chunk 2's (chunk-000002.npz): "
            "files swapped or renamed",
            "chunk-000002.npz holds the labels of other states than chunk 2, chunk 0's (chunk-000000.npz): "
            "files swapped or renamed") + "$"):
        _quick(store)
    a.unlink()
    c.unlink()  # as the message says: deleted files are solved again
    resumed = _quick(store)
    assert (resumed.n_chunks_loaded, resumed.n_chunks_solved) == (1, 2)
    _same(resumed, full)
    np.testing.assert_array_equal(resumed.U[:, 0], QUICK_STATES[:, 0] + 2 * QUICK_STATES[:, 1])


def test_chunks_of_another_run_are_refused(tmp_path):
    store, other, shifted = tmp_path / "labels", tmp_path / "other", tmp_path / "shifted"
    _quick(store)
    _quick(other, law=other_law)  # the same states, another controller
    _quick(shifted, states=QUICK_STATES + 0.5)
    (store / "chunk-000001.npz").write_bytes((other / "chunk-000001.npz").read_bytes())
    (store / "chunk-000002.npz").write_bytes((shifted / "chunk-000000.npz").read_bytes())
    with pytest.raises(ValueError, match="^" + _refused(
            store,
            "chunk-000001.npz was solved with another controller (settings fingerprint)",
            "chunk-000002.npz holds the labels of other states than chunk 2, no chunk's of this run") + "$"):
        _quick(store)
    # a chunk without the record of its states (an older version's) is not trusted in a new store
    with np.load(other / "chunk-000001.npz") as z:
        bare = {k: z[k] for k in ("U", "status", "success", "iterations", "solve_time", "violated")}
    np.savez(store / "chunk-000002.npz", **bare)
    with pytest.raises(ValueError, match=re.escape(
            "chunk-000002.npz carries no hash of its states (not written by this version for this store)")):
        _quick(store)


def test_a_chunk_of_the_wrong_size_is_solved_again(tmp_path):
    store = tmp_path / "labels"
    full = _quick(store)
    path = store / "chunk-000001.npz"
    with np.load(path) as z:
        short = {k: (z[k][:3] if z[k].ndim else z[k]) for k in z.files}  # its record of the states kept
    np.savez(path, **short)
    resumed = _quick(store)
    assert (resumed.n_chunks_loaded, resumed.n_chunks_solved) == (2, 1)
    _same(resumed, full)


def test_a_version_1_store_is_read_with_a_warning(tmp_path):
    store = tmp_path / "labels"
    full = _quick(store)
    manifest = json.loads((store / "manifest.json").read_text())
    manifest["version"] = 1
    del manifest["chunk_states_sha256"]
    (store / "manifest.json").write_text(json.dumps(manifest))
    for path in store.glob("chunk-*.npz"):  # the chunks of version 1 had no record of their states
        with np.load(path) as z:
            bare = {k: z[k] for k in ("U", "status", "success", "iterations", "solve_time", "violated")}
        np.savez(path, **bare)
    with pytest.warns(UserWarning, match="^" + re.escape(
            f"`store` {str(store)!r} is a version-1 label store: its 3 chunk(s) carry no hash of their "
            "states and are trusted by their index (a chunk file swapped or copied in cannot be noticed). "
            "New chunks are written with the hash. To check every label, delete the store and label "
            "again.") + "$"):
        old = _quick(store)
    assert (old.n_chunks_loaded, old.n_chunks_solved) == (3, 0)
    _same(old, full)


def test_a_damaged_manifest_names_the_store(tmp_path):
    store = tmp_path / "labels"
    _quick(store)
    text = (store / "manifest.json").read_text()
    (store / "manifest.json").write_text(text[: len(text) // 2])  # truncated
    try:
        json.loads(text[: len(text) // 2])
    except json.JSONDecodeError as exc:
        why = f"JSONDecodeError: {exc}"
    with pytest.raises(ValueError, match="^" + re.escape(
            f"`store` {str(store)!r} has a damaged manifest.json ({why}), so its chunks cannot be matched "
            "to this run. Delete the store directory to start over, or pass another `store` directory.")
            + "$"):
        _quick(store)
    (store / "manifest.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match=re.escape("damaged manifest.json (a JSON list, not an object)")):
        _quick(store)
    (store / "manifest.json").write_text(json.dumps({"format": "sktree-symbolic-label-store", "version": 7}))
    with pytest.raises(ValueError, match="^" + re.escape(
            f"`store` {str(store)!r} is not a label store of a version this package reads (1, 2): its "
            "manifest.json has format 'sktree-symbolic-label-store', version 7. Pass another `store` "
            "directory, or delete this one to start over.") + "$"):
        _quick(store)


def test_a_store_path_that_is_a_file(tmp_path):
    path = tmp_path / "labels.npz"
    path.write_bytes(b"not a directory")
    with pytest.raises(ValueError, match="^" + re.escape(
            f"`store` {str(path)!r} is a file, not a directory. Pass the path of a label store directory, "
            "or of a new or empty directory to create one.") + "$"):
        _quick(path)
    with pytest.raises(ValueError, match="^" + re.escape(
            f"`store` {str(path / 'sub')!r} cannot be made a label store (NotADirectoryError: ")
            + r".*\)\. Pass a directory path that can be created and written to\.$"):
        _quick(path / "sub")
