"""A label store: a directory of npz chunks that survives a killed run.

Format (why: dependency-free, one file per finished chunk, and a file appears
only complete, so a crash can lose at most the chunks being solved)::

    store/
      manifest.json        format, version, the controller's settings and their
                           SHA-256 fingerprint, a hash of the states, chunking
      chunk-000000.npz     U, status, success, iterations, solve_time, violated
      chunk-000001.npz     ... one per chunk of generate_dataset, by chunk index

Every file is written to a temporary name in the same directory, flushed to
disk and moved into place with :func:`os.replace` (atomic on POSIX and
Windows), so a chunk file is either absent or whole. One run writes a store
at a time.
"""

from __future__ import annotations

import hashlib
import json
import os
import uuid
from pathlib import Path

import numpy as np

from .adapters import _jsonable

FORMAT = "sktree-symbolic-label-store"
VERSION = 1
_FIELDS = ("U", "status", "success", "iterations", "solve_time", "violated")


def states_digest(X):
    """SHA-256 of a float array (shape and bytes)."""
    X = np.ascontiguousarray(X, dtype=np.float64)
    h = hashlib.sha256(str(X.shape).encode())
    h.update(X.tobytes())
    return h.hexdigest()


def _atomic_write(path, write):
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp")
    try:
        with open(tmp, "wb") as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()


class LabelStore:
    """A directory of labelled chunks (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The directory; created if missing.
    manifest : dict
        What the run is: ``fingerprint`` (of the controller's settings),
        ``settings``, ``states_sha256``, ``n_samples``, ``chunk_size``,
        ``sort``, ``warm_start``, ``n_chunks``. An existing store must have
        been written for the same; otherwise :class:`ValueError` names what
        differs.
    """

    def __init__(self, path, manifest):
        self.path = Path(os.fspath(path))
        self.manifest = {"format": FORMAT, "version": VERSION, **_jsonable(manifest)}
        mfile = self.path / "manifest.json"
        if mfile.exists():
            self._check(json.loads(mfile.read_text()))
        else:
            if self.path.exists() and any(p for p in self.path.iterdir() if not p.name.startswith(".")):
                raise ValueError(
                    f"`store` {str(self.path)!r} is a non-empty directory without a manifest.json: not a "
                    "label store. Pass a new or empty directory."
                )
            self.path.mkdir(parents=True, exist_ok=True)
            text = json.dumps(self.manifest, indent=1, sort_keys=True).encode()
            _atomic_write(mfile, lambda fh: fh.write(text))

    def _check(self, old):
        if old.get("format") != FORMAT or old.get("version") != VERSION:
            raise ValueError(
                f"`store` {str(self.path)!r} is not a version-{VERSION} label store "
                f"(format {old.get('format')!r}, version {old.get('version')!r})."
            )
        what = {"fingerprint": "controller settings", "states_sha256": "states",
                "n_samples": "number of states", "chunk_size": "chunk_size", "sort": "sort",
                "warm_start": "warm_start"}
        differ = [label for key, label in what.items() if old.get(key) != self.manifest.get(key)]
        if differ:
            detail = ""
            if "controller settings" in differ:
                a, b = old.get("settings", {}), self.manifest.get("settings", {})
                keys = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
                detail = f" (settings that differ: {', '.join(keys)})"
            raise ValueError(
                f"`store` {str(self.path)!r} was written by a run with different "
                f"{', '.join(differ)}{detail}; it cannot be resumed with these. Pass another `store` "
                "directory, or delete this one to start over."
            )

    def chunk_path(self, index):
        return self.path / f"chunk-{index:06d}.npz"

    def load(self, index, n_rows):
        """The arrays of chunk ``index``, or None if it is missing or unreadable."""
        p = self.chunk_path(index)
        if not p.exists():
            return None
        try:
            with np.load(p, allow_pickle=False) as z:
                arrays = {k: z[k] for k in _FIELDS}
        except Exception:  # noqa: BLE001 - a damaged file is solved again, not trusted
            return None
        if arrays["status"].shape != (n_rows,):
            return None
        return arrays

    def save(self, index, arrays):
        """Write chunk ``index`` atomically."""
        _atomic_write(self.chunk_path(index), lambda fh: np.savez(fh, **{k: arrays[k] for k in _FIELDS}))
