"""A label store: a directory of npz chunks that survives a killed run.

Format (why: dependency-free, one file per finished chunk, and a file appears
only complete, so a crash can lose at most the chunks being solved)::

    store/
      manifest.json        format, version, the controller's settings and their
                           SHA-256 fingerprint, a hash of the states, chunking,
                           the hash of each chunk's states
      chunk-000000.npz     U, status, success, iterations, solve_time, violated,
                           and what they are labels of: states_sha256 (the
                           chunk's states), fingerprint, warm_start
      chunk-000001.npz     ... one per chunk of generate_dataset, by chunk index

Every file is written to a temporary name in the same directory, flushed to
disk and moved into place with :func:`os.replace` (atomic on POSIX and
Windows), so a chunk file is either absent or whole. One run writes a store
at a time.

A chunk file is used only for the states it was solved for: one whose
``states_sha256``, ``fingerprint`` or ``warm_start`` is not this chunk's
(files swapped, renamed or copied from another store) is refused with a
:class:`ValueError` naming it. A missing chunk is solved (that is how a run
resumes), and so is an unreadable one or one of the wrong size (it can only
be damaged). A version-1 store (chunks without the hash of their states) is
read as before, its chunks trusted by their index, with a warning.
"""

from __future__ import annotations

import json
import os
import uuid
import warnings
from pathlib import Path

import numpy as np

from .records import jsonable

FORMAT = "sktree-symbolic-label-store"
VERSION = 2
_READABLE = (1, 2)  # version 1: chunks carry no hash of their states
_FIELDS = ("U", "status", "success", "iterations", "solve_time", "violated")
_IDENTITY = ("states_sha256", "fingerprint", "warm_start")  # what a chunk file's labels are of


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
        ``sort``, ``warm_start``, ``n_chunks`` and ``chunk_states_sha256``
        (:func:`~sktree_symbolic.mpc.records.states_digest` of each chunk's states, in chunk order). An
        existing store must have been written for the same; otherwise
        :class:`ValueError` names what differs.

    Raises
    ------
    ValueError
        If ``path`` is a file, a non-empty directory that is not a label
        store, or a store with a damaged ``manifest.json`` or written for
        another run; each message names the store and what to do.
    """

    def __init__(self, path, manifest):
        self.path = Path(os.fspath(path))
        self.manifest = {"format": FORMAT, "version": VERSION, **jsonable(manifest)}
        self.version = VERSION
        if self.path.exists() and not self.path.is_dir():
            raise ValueError(
                f"`store` {str(self.path)!r} is a file, not a directory. Pass the path of a label store "
                "directory, or of a new or empty directory to create one."
            )
        mfile = self.path / "manifest.json"
        if mfile.exists():
            self._check(self._read_manifest(mfile))
        else:
            if self.path.exists() and any(p for p in self.path.iterdir() if not p.name.startswith(".")):
                raise ValueError(
                    f"`store` {str(self.path)!r} is a non-empty directory without a manifest.json: not a "
                    "label store. Pass a new or empty directory."
                )
            text = json.dumps(self.manifest, indent=1, sort_keys=True).encode()
            try:
                self.path.mkdir(parents=True, exist_ok=True)
                _atomic_write(mfile, lambda fh: fh.write(text))
            except OSError as exc:  # e.g. a parent that is a file, or no write permission
                raise ValueError(
                    f"`store` {str(self.path)!r} cannot be made a label store ({type(exc).__name__}: "
                    f"{exc}). Pass a directory path that can be created and written to."
                ) from exc

    def _read_manifest(self, mfile):
        try:
            old = json.loads(mfile.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            old, why = None, f"{type(exc).__name__}: {exc}"
        else:
            why = f"a JSON {type(old).__name__}, not an object"
        if not isinstance(old, dict):
            # without the manifest nothing says what the chunks are labels of
            raise ValueError(
                f"`store` {str(self.path)!r} has a damaged manifest.json ({why}), so its chunks cannot "
                "be matched to this run. Delete the store directory to start over, or pass another "
                "`store` directory."
            )
        return old

    def _check(self, old):
        if old.get("format") != FORMAT or old.get("version") not in _READABLE:
            raise ValueError(
                f"`store` {str(self.path)!r} is not a label store of a version this package reads "
                f"({', '.join(map(str, _READABLE))}): its manifest.json has format {old.get('format')!r}, "
                f"version {old.get('version')!r}. Pass another `store` directory, or delete this one to "
                "start over."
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
        self.version = old["version"]

    def chunk_path(self, index):
        return self.path / f"chunk-{index:06d}.npz"

    def _identity(self, index):
        return {"states_sha256": self.manifest["chunk_states_sha256"][index],
                "fingerprint": self.manifest["fingerprint"], "warm_start": bool(self.manifest["warm_start"])}

    def _read(self, index, n_rows):
        """``(arrays, identity)`` of chunk ``index``; ``(None, None)`` if missing, damaged or mis-sized."""
        p = self.chunk_path(index)
        if not p.exists():
            return None, None
        try:
            with np.load(p, allow_pickle=False) as z:
                arrays = {k: z[k] for k in _FIELDS}
                identity = {k: z[k].item() for k in _IDENTITY if k in z.files}
        except Exception:  # noqa: BLE001 - a damaged file is solved again, not trusted
            return None, None
        if any(a.ndim < 1 or a.shape[0] != n_rows for a in arrays.values()) or arrays["U"].ndim != 2:
            return None, None  # atomic writes leave no short chunk: damaged, solved again
        return arrays, identity

    def load_chunks(self, sizes):
        """The arrays of every readable chunk, ``{index: arrays}``, for chunks of ``sizes`` rows.

        Raises
        ------
        ValueError
            If a chunk file holds the labels of other states, another
            controller or another ``warm_start`` than its chunk's (in a
            version-2 store, also one without that record); the message
            names every such file and what to do.
        """
        digests = self.manifest["chunk_states_sha256"]
        owner = {d: i for i, d in enumerate(digests)}
        done, wrong, unverified = {}, [], 0
        for i, n_rows in enumerate(sizes):
            arrays, identity = self._read(i, n_rows)
            if arrays is None:
                continue
            expected = self._identity(i)
            if not identity and self.version == 1:
                unverified += 1
            elif not identity:
                wrong.append(f"{self.chunk_path(i).name} carries no hash of its states (not written by "
                             "this version for this store)")
                continue
            elif identity.get("states_sha256") != expected["states_sha256"]:
                j = owner.get(identity.get("states_sha256"))
                whose = ("no chunk's of this run" if j is None else
                         f"chunk {j}'s ({self.chunk_path(j).name}): files swapped or renamed")
                wrong.append(f"{self.chunk_path(i).name} holds the labels of other states than chunk {i}, "
                             f"{whose}")
                continue
            elif identity != expected:
                labels = {"fingerprint": "controller (settings fingerprint)", "warm_start": "warm_start"}
                keys = [labels[k] for k in _IDENTITY[1:] if identity.get(k) != expected[k]]
                wrong.append(f"{self.chunk_path(i).name} was solved with another {' and '.join(keys)}")
                continue
            done[i] = arrays
        if wrong:
            raise ValueError(
                f"`store` {str(self.path)!r}: {len(wrong)} chunk file(s) do not belong to this run: "
                f"{'; '.join(wrong[:5])}{'; ...' if len(wrong) > 5 else ''}. Their labels would be "
                "wrong, so nothing was loaded. Delete those files (they are solved again on the next "
                "call), or delete the store to start over."
            )
        if unverified:
            warnings.warn(
                f"`store` {str(self.path)!r} is a version-1 label store: its {unverified} chunk(s) carry "
                "no hash of their states and are trusted by their index (a chunk file swapped or copied "
                "in cannot be noticed). New chunks are written with the hash. To check every label, "
                "delete the store and label again.",
                UserWarning,
                stacklevel=3,
            )
        return done

    def save(self, index, arrays):
        """Write chunk ``index`` atomically, with what its labels are of."""
        record = {k: np.asarray(v) for k, v in self._identity(index).items()}
        _atomic_write(self.chunk_path(index),
                      lambda fh: np.savez(fh, **{k: arrays[k] for k in _FIELDS}, **record))
