"""Sampling states and labelling them with MPC solutions."""

from __future__ import annotations

import itertools
import pickle
import warnings
from collections import Counter
from dataclasses import dataclass

import numpy as np

from .system import _as_bounds, _positive_int

__all__ = [
    "MPCDataset",
    "generate_dataset",
    "grid_states",
    "uniform_states",
    "latin_hypercube_states",
    "feasible_initial_states",
    "trajectory_states",
    "active_states",
]


# ------------------------------------------------------------------ samplers
def _box(bounds, name="bounds", n=None):
    """(n_states, 2) finite bounds from an array, a NonlinearSystem or a CaseStudy."""
    if hasattr(bounds, "state_bounds"):
        bounds = bounds.state_bounds
    arr = _as_bounds(bounds, name, n)
    if not np.isfinite(arr).all():
        raise ValueError(
            f"`{name}` must be finite to sample states from them; got {arr.tolist()}. "
            "Pass a finite box of states of interest."
        )
    return arr


def grid_states(bounds, n_points):
    """States on an even grid over a box.

    Parameters
    ----------
    bounds : array-like of shape (n_states, 2), NonlinearSystem or CaseStudy
        ``(low, high)`` for each state (finite); a system or case study
        gives its ``state_bounds``.
    n_points : int or sequence of int
        Points per state (both ends included); a sequence gives one number
        per state.

    Returns
    -------
    states : ndarray of shape (prod(n_points), n_states)
        Grid points, the last state varying fastest.

    Examples
    --------
    >>> from sktree_symbolic.mpc import grid_states
    >>> grid_states([(0.1, 0.9)], 5).ravel()
    array([0.1, 0.3, 0.5, 0.7, 0.9])
    >>> grid_states([(0, 1), (0, 2)], [2, 3]).shape
    (6, 2)
    """
    box = _box(bounds)
    d = box.shape[0]
    if np.ndim(n_points) == 0:
        counts = [_positive_int(n_points, "n_points")] * d
    else:
        counts = [_positive_int(k, "n_points") for k in n_points]
        if len(counts) != d:
            raise ValueError(
                f"`n_points` has {len(counts)} entries but `bounds` has {d} states."
            )
    axes = [np.linspace(lo, hi, k) if k > 1 else np.array([(lo + hi) / 2])
            for (lo, hi), k in zip(box, counts, strict=True)]
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.column_stack([m.ravel() for m in mesh])


def uniform_states(bounds, n_samples, random_state=None):
    """States drawn uniformly at random in a box.

    Parameters
    ----------
    bounds : array-like of shape (n_states, 2), NonlinearSystem or CaseStudy
        ``(low, high)`` for each state (finite).
    n_samples : int
        Number of states.
    random_state : int, numpy.random.Generator or None, default=None
        Seed for reproducible draws.

    Returns
    -------
    states : ndarray of shape (n_samples, n_states)
        The states.

    Examples
    --------
    >>> from sktree_symbolic.mpc import uniform_states
    >>> X = uniform_states([(0.1, 0.9)], 100, random_state=0)
    >>> X.shape, bool(X.min() >= 0.1 and X.max() <= 0.9)
    ((100, 1), True)
    """
    box = _box(bounds)
    rng = np.random.default_rng(random_state)
    return rng.uniform(box[:, 0], box[:, 1], size=(_positive_int(n_samples, "n_samples"), box.shape[0]))


def latin_hypercube_states(bounds, n_samples, random_state=None):
    """States from a Latin hypercube design in a box (``scipy.stats.qmc``).

    Parameters
    ----------
    bounds : array-like of shape (n_states, 2), NonlinearSystem or CaseStudy
        ``(low, high)`` for each state (finite).
    n_samples : int
        Number of states.
    random_state : int, numpy.random.Generator or None, default=None
        Seed for reproducible designs.

    Returns
    -------
    states : ndarray of shape (n_samples, n_states)
        The states: each of the ``n_samples`` equal slices of every state's
        range holds exactly one state.

    Examples
    --------
    >>> from sktree_symbolic.mpc import latin_hypercube_states
    >>> X = latin_hypercube_states([(0.0, 1.0)], 4, random_state=0)
    >>> sorted((X.ravel() * 4).astype(int).tolist())
    [0, 1, 2, 3]
    """
    from scipy.stats import qmc

    box = _box(bounds)
    n = _positive_int(n_samples, "n_samples")
    sampler = qmc.LatinHypercube(d=box.shape[0], rng=np.random.default_rng(random_state))
    unit = sampler.random(n)
    return box[:, 0] + unit * (box[:, 1] - box[:, 0])


# ------------------------------------------------------------------- dataset
@dataclass(frozen=True)
class MPCDataset:
    """States labelled with MPC first moves.

    Parameters
    ----------
    X : ndarray of shape (n_samples, n_states)
        States whose MPC solve succeeded, in the order given.
    U : ndarray of shape (n_samples, n_inputs)
        First move of the MPC at each state of ``X``.
    status : ndarray of shape (n_samples,), dtype object
        IPOPT return status of each kept solve.
    solve_time : ndarray of shape (n_samples,)
        Wall-clock seconds of each kept solve.
    iterations : ndarray of shape (n_samples,)
        IPOPT iterations of each kept solve.
    failed_states : ndarray of shape (n_failed, n_states)
        States whose solve failed; left out of ``X`` and ``U``.
    failed_status : ndarray of shape (n_failed,), dtype object
        IPOPT return status of each failed solve.
    wall_time : float
        Seconds the whole generation took.
    violated : ndarray of shape (n_samples,), dtype bool, default=None
        Whether the kept solve's predicted states leave the state bounds
        (possible only with soft state constraints: such a state is outside
        the MPC's feasible set, and its label is the soft MPC's).
    n_chunks_solved : int, default=0
        Chunks of states that the call solved.
    n_chunks_loaded : int, default=0
        Chunks read from the label store instead (a resumed run).

    Examples
    --------
    >>> from sktree_symbolic.mpc import isothermal_cstr, generate_dataset, grid_states
    >>> case = isothermal_cstr()
    >>> data = generate_dataset(case.controller, grid_states(case.state_bounds, 9),
    ...                         progress=False)
    >>> data.X.shape, data.U.shape, data.n_failed
    ((9, 1), (9, 1), 0)
    """

    X: np.ndarray
    U: np.ndarray
    status: np.ndarray
    solve_time: np.ndarray
    iterations: np.ndarray
    failed_states: np.ndarray
    failed_status: np.ndarray
    wall_time: float = float("nan")
    violated: np.ndarray | None = None
    n_chunks_solved: int = 0
    n_chunks_loaded: int = 0

    @property
    def n_violated(self):
        """Number of kept labels whose soft MPC violated a state bound."""
        return 0 if self.violated is None else int(np.sum(self.violated))

    @property
    def n_samples(self):
        """Number of labelled states kept."""
        return self.X.shape[0]

    @property
    def n_failed(self):
        """Number of states whose MPC solve failed (left out)."""
        return self.failed_states.shape[0]

    def __len__(self):
        return self.n_samples

    def __repr__(self):
        return (
            f"MPCDataset(n_samples={self.n_samples}, n_states={self.X.shape[1]}, "
            f"n_inputs={self.U.shape[1]}, n_failed={self.n_failed})"
        )


def _pack(records, nu):
    """A chunk's records as arrays (failed moves are NaN; ``nu`` 0 when unknown)."""
    k = len(records)
    widths = {r.u.size for r in records if r.success and r.u is not None}
    if len(widths) > 1:
        raise ValueError(f"The controller returned moves of different lengths {sorted(widths)}.")
    nu = widths.pop() if widths else nu
    U = np.full((k, nu), np.nan)
    for i, r in enumerate(records):
        if r.success and r.u is not None:
            U[i] = r.u
    return {
        "U": U,
        "status": np.array([r.status for r in records], dtype=str).reshape(k),
        "success": np.array([r.success for r in records], dtype=bool),
        "iterations": np.array([r.iterations for r in records], dtype=np.int64),
        "solve_time": np.array([r.solve_time for r in records], dtype=float),
        "violated": np.array([r.violated for r in records], dtype=bool),
    }


def _chunk_task(labeller, index, states, warm_start):
    from .adapters import label_chunk

    return index, label_chunk(labeller, states, warm_start)


_BACKENDS = (None, "loky", "threading", "multiprocessing", "dask", "ray")


def _active_dask_client():
    """The client of an active ``joblib.parallel_config(backend="dask")``, else None."""
    from joblib.parallel import get_active_backend

    backend = get_active_backend()[0]
    if type(backend).__name__ == "DaskDistributedBackend":
        return backend.client
    return None


def _require(module, backend, extra):
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as exc:
        msg = f"backend={backend!r} needs {module}: pip install sktree-symbolic[{extra}]"
        raise ImportError(msg) from exc


def _run_dask(labeller, todo, warm_start, client):
    _require("distributed", "dask", "distributed")
    from distributed import as_completed

    if client is None:
        from distributed import get_client

        try:
            client = get_client()
        except ValueError as exc:
            raise ValueError(
                "backend='dask' needs a running dask.distributed Client: create one first, e.g. "
                "`client = Client(LocalCluster(n_workers=2))`."
            ) from exc
    from concurrent.futures import CancelledError

    from distributed import KilledWorker

    # The controller travels once to every worker; each task receives a reference to it. A
    # worker that dies takes its copy along: a task whose copy is lost everywhere is submitted
    # again with a fresh scatter (a few times at most).
    remote = [client.scatter(labeller, broadcast=True, hash=False)]
    pending, resubmits = {}, {}

    def submit(i, c):
        fut = client.submit(_chunk_task, remote[0], i, c, warm_start, pure=False)
        pending[fut] = (i, c)
        return fut

    # One chunk per worker thread is in flight, the next one submitted as one finishes (a
    # free worker takes it), as joblib's dispatch does: submitted all at once, the chunks are
    # assigned to workers before any duration is known, and with few chunks per worker the
    # unlucky worker's extra chunks are the run's tail (+33 % against loky on 10 chunks of 12
    # states). The cost is one round trip per chunk, milliseconds against its solves.
    queue = iter(todo)
    in_flight = max(1, sum(client.nthreads().values()))
    stream = as_completed([submit(i, c) for i, c in itertools.islice(queue, in_flight)])
    try:
        for fut in stream:
            i, c = pending.pop(fut)
            following = next(queue, None)
            if following is not None:
                stream.add(submit(*following))
            try:
                yield fut.result()
            except KilledWorker:
                # the scheduler re-ran the chunk on other workers and they died too: a state of
                # it kills its worker. Solve the chunk's states one per task (cold) and record
                # those that still kill a worker as failed, instead of retrying for ever.
                yield i, _isolate_crash(client, labeller, c)
            except CancelledError:
                resubmits[i] = resubmits.get(i, 0) + 1
                if resubmits[i] > 3:
                    raise
                remote[0] = client.scatter(labeller, broadcast=True, hash=False)
                stream.add(submit(i, c))
    finally:
        client.cancel(list(pending))


def _isolate_crash(client, labeller, states):
    from concurrent.futures import CancelledError

    from distributed import KilledWorker, wait

    from .records import LabelRecord

    def single(j):
        # the labeller goes with each task here: a dying worker must not take a shared copy along
        return client.submit(_chunk_task, labeller, j, states[j : j + 1], False, pure=False)

    def outcome(fut):
        try:
            return fut.result()[1][0]
        except (KilledWorker, CancelledError):
            return None

    futs = [single(j) for j in range(len(states))]
    wait(futs)
    out = [outcome(f) for f in futs]
    # A task queued on a worker that dies counts as one of its victims too: each state that
    # failed so is solved again alone on the cluster, where only its own solve can kill a worker.
    for j, rec in enumerate(out):
        if rec is None:
            out[j] = outcome(single(j)) or LabelRecord(
                None, "crashed: the solve killed its worker (dask KilledWorker)", False, -1, float("nan"))
    return out


def _run_ray(labeller, todo, warm_start):
    ray = _require("ray", "ray", "ray")

    if not ray.is_initialized():
        raise ValueError("backend='ray' needs a running Ray: call ray.init() first.")
    ref = ray.put(labeller)  # stored once in the object store, fetched once per worker
    task = ray.remote(_chunk_task)
    pending = [task.remote(ref, i, c, warm_start) for i, c in todo]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        for p in pending:
            ray.cancel(p)


def _run(labeller, todo, warm_start, n_jobs, backend):
    """(chunk index, records) of every chunk in ``todo``, as they finish."""
    client = _active_dask_client() if backend is None else None
    if getattr(labeller, "in_process_only", False):
        if backend in ("loky", "multiprocessing", "dask", "ray") or client is not None:
            engine = backend or "dask"
            raise ValueError(
                f"{labeller!r} cannot be sent to worker processes (backend {engine!r}): "
                f"{labeller.in_process_only} Or label with the default backend, in threads of this process."
            )
        return _joblib(labeller, todo, warm_start, n_jobs=n_jobs, require="sharedmem")
    if client is not None:
        return _run_dask(labeller, todo, warm_start, client)
    if backend == "dask":
        return _run_dask(labeller, todo, warm_start, _active_dask_client())
    if backend == "ray":
        return _run_ray(labeller, todo, warm_start)
    return _joblib(labeller, todo, warm_start, n_jobs=n_jobs, backend=backend)


def _joblib(labeller, todo, warm_start, **kwargs):
    import joblib
    from joblib import Parallel, delayed

    # chunks are yielded as they finish (joblib >= 1.4), so the store keeps each at once
    unordered = tuple(int(v) for v in joblib.__version__.split(".")[:2]) >= (1, 4)
    parallel = Parallel(return_as="generator_unordered" if unordered else "generator", **kwargs)
    return parallel(delayed(_chunk_task)(labeller, i, c, warm_start) for i, c in todo)


def generate_dataset(
    controller,
    states,
    n_jobs=None,
    progress=True,
    *,
    chunk_size=100,
    warm_start=True,
    sort=True,
    store=None,
    backend=None,
):
    """Label states with the first move of a controller, in parallel.

    The states are sorted lexicographically (so that neighbours follow each
    other; ``sort=False`` keeps the order given) and split into consecutive
    chunks of ``chunk_size``. Each chunk is one task: its first state is
    solved cold (for a :class:`NonlinearMPC`, from
    :meth:`NonlinearMPC.cold_guess`) and each following state is
    warm-started from the solution of the previous one (a failed warm solve
    is retried cold). The chunks depend only on ``states``, ``chunk_size``
    and ``sort``, so the dataset is identical whatever ``n_jobs``, the
    backend or the order in which the chunks finish. Results are returned in
    the order of ``states``.

    Failed solves, and states whose solve raised, are counted, reported with
    a :class:`UserWarning` and left out of ``X`` and ``U``; they are kept in
    ``failed_states`` with their status (``"error: <type>: <message>"`` for
    an exception). See :ref:`mpc-labels-at-scale` in the user guide.

    Parameters
    ----------
    controller : NonlinearMPC, do-mpc MPC, DoMPCController, CallableController or callable
        What labels a state: this package's MPC; a do-mpc ``MPC`` (wrapped
        by :class:`DoMPCController`); or any picklable ``u = f(x)`` or
        ``(u, info) = f(x)`` (wrapped by :class:`CallableController`). It is
        not modified: each worker process or thread solves with its own
        copy, built once and cached under the controller's identity, so do
        not change a controller's attributes after creating it (make a new
        one instead).
    states : array-like of shape (n_samples, n_features)
        States to label (for a :class:`NonlinearMPC`: inside its state
        bounds unless its state constraints are soft; with
        ``previous_input=True`` each row is the state followed by the last
        applied input ``u_prev``). A 1-D array is accepted for a one-state
        system.
    n_jobs : int, default=None
        Number of joblib workers; ``None`` means 1 unless inside a
        ``joblib.parallel_config`` context, ``-1`` means all cores. Not used
        with ``backend="dask"`` or ``"ray"`` (the cluster's workers run).
    progress : bool, default=True
        Show a tqdm progress bar, counting labels as chunks finish on any
        worker.
    chunk_size : int, default=100
        States per task (and per warm-start sequence, and per store file).
    warm_start : bool, default=True
        Warm-start each state of a chunk from the previous solution. With
        ``False`` every state is solved cold, and the labels do not depend
        on ``chunk_size`` or ``sort`` at all.
    sort : bool, default=True
        Solve the states in lexicographic order rather than in the order
        given.
    store : str or os.PathLike, default=None
        A directory that keeps every finished chunk (npz files, see
        :ref:`mpc-labels-at-scale`). Calling again with
        the same arguments after a crash or Ctrl-C loads the chunks found
        there and solves only the missing ones; the dataset is the one an
        uninterrupted run gives. A store written for other controller
        settings, states or chunking is refused with a :class:`ValueError`,
        and so is a chunk file whose recorded states, controller or
        ``warm_start`` are not its chunk's (files swapped or copied in), a
        damaged ``manifest.json`` or a path that is a file; the message
        names the store and what to do.
    backend : {None, "loky", "threading", "multiprocessing", "dask", "ray"}, default=None
        Where the chunks run. ``None``: joblib's active backend (a
        ``joblib.parallel_config(backend="dask")`` context runs on its Dask
        client as ``"dask"`` does). ``"dask"``: the current
        ``dask.distributed`` client's workers, the controller scattered once
        to each worker. ``"ray"``: the running Ray (``ray.init()`` first),
        the controller put once in its object store.

    Returns
    -------
    dataset : MPCDataset
        ``.X``, ``.U``, ``.status``, ``.solve_time``, ``.iterations`` of the
        successful solves, ``.failed_states``, ``.failed_status`` and
        ``.n_failed`` for the others; ``.n_chunks_solved`` and
        ``.n_chunks_loaded`` say how many chunks this call solved and how
        many it read from ``store``.

    Examples
    --------
    >>> from sktree_symbolic.mpc import (isothermal_cstr, generate_dataset,
    ...                                  latin_hypercube_states)
    >>> case = isothermal_cstr()
    >>> states = latin_hypercube_states(case.state_bounds, 40, random_state=0)
    >>> data = generate_dataset(case.controller, states, n_jobs=1, progress=False)
    >>> data.n_samples + data.n_failed
    40
    """
    import time

    from tqdm.auto import tqdm

    from .adapters import as_labeller
    from .records import fingerprint, states_digest

    if backend not in _BACKENDS:
        raise ValueError(f"`backend` must be one of {list(_BACKENDS)}; got {backend!r}.")
    labeller = as_labeller(controller)
    X = labeller.check_states(states)
    chunk_size = _positive_int(chunk_size, "chunk_size")
    n = X.shape[0]
    warm_start, sort = bool(warm_start), bool(sort)
    # Solve in lexicographic order of the states (neighbours warm-start each
    # other), in fixed chunks; map the results back to the order given.
    order = np.lexsort(X.T[::-1]) if sort else np.arange(n)
    chunks = [X[order[i : i + chunk_size]] for i in range(0, n, chunk_size)]
    nu = getattr(labeller, "n_inputs", None) or 0  # a callable's is learnt from its moves
    done = {}
    label_store = None
    if store is not None:
        from .store import LabelStore

        settings = labeller.settings()
        label_store = LabelStore(store, {
            "fingerprint": fingerprint(settings), "settings": settings,
            "states_sha256": states_digest(X), "n_samples": n, "n_features": X.shape[1],
            "chunk_size": chunk_size, "sort": sort, "warm_start": warm_start,
            "n_chunks": len(chunks), "chunk_states_sha256": [states_digest(c) for c in chunks]})
        done = label_store.load_chunks([len(c) for c in chunks])
    n_loaded = len(done)
    todo = [(i, c) for i, c in enumerate(chunks) if i not in done]
    t0 = time.perf_counter()
    with tqdm(total=n, initial=sum(len(chunks[i]) for i in done), disable=not progress,
              desc="MPC solves", unit="state") as bar:
        if todo:
            for i, records in _run(labeller, todo, warm_start, n_jobs, backend):
                arrays = _pack(records, nu)
                if label_store is not None:
                    label_store.save(i, arrays)
                done[i] = arrays
                bar.update(len(records))
    wall = time.perf_counter() - t0
    return _assemble(X, order, [done[i] for i in range(len(chunks))], wall,
                     n_loaded, len(todo))


def _assemble(X, order, parts, wall, n_loaded, n_solved):
    n = X.shape[0]
    nu = max(p["U"].shape[1] for p in parts)
    for p in parts:
        if p["U"].shape[1] not in (0, nu):
            raise ValueError(f"The controller returned moves of different lengths ({p['U'].shape[1]}, {nu}).")
    inv = np.empty(n, dtype=np.int64)
    inv[order] = np.arange(n)  # position of each given state in the solve order

    def column(key):
        if key == "U":
            values = np.vstack([p["U"] if p["U"].shape[1] == nu else np.full((len(p["status"]), nu), np.nan)
                                for p in parts])
        else:
            values = np.concatenate([p[key] for p in parts])
        return values[inv]

    ok = column("success")
    U = column("U")
    status = column("status").astype(object)
    iters = column("iterations").astype(int)
    times = column("solve_time")
    violated = column("violated")
    n_failed = int((~ok).sum())
    if n_failed:
        counts = Counter(status[~ok])
        first = [float(f"{v:.6g}") for v in X[~ok][0]]
        warnings.warn(
            f"{n_failed} of {n} MPC solves failed and were left out of the dataset "
            f"(statuses: {dict(counts)}; first failed state: {first}). "
            "See `.failed_states` and `.failed_status`.",
            UserWarning,
            stacklevel=3,
        )
    return MPCDataset(
        X=X[ok],
        U=U[ok],
        status=status[ok],
        solve_time=times[ok],
        iterations=iters[ok],
        failed_states=X[~ok],
        failed_status=status[~ok],
        wall_time=wall,
        violated=violated[ok],
        n_chunks_solved=n_solved,
        n_chunks_loaded=n_loaded,
    )


def feasible_initial_states(case, n_states, random_state=None, *, box=None, max_draws=None):
    """Seeded initial states from which the case's MPC is feasible.

    States are drawn uniformly in ``box`` one at a time (a fixed sequence for
    a given seed) and kept when the MPC solves from them with its predicted
    states inside the state bounds (``constraint_status == "satisfied"``),
    until ``n_states`` are kept.

    Parameters
    ----------
    case : CaseStudy
        The case; its ``u_prev0`` is used for an MPC with ``previous_input``.
    n_states : int
        Number of states to return.
    random_state : int, numpy.random.Generator or None, default=None
        Seed.
    box : array-like of shape (n_states, 2), default=None
        Where to draw, finite and (for hard state bounds) inside the state
        bounds; default ``case.initial_box``, then ``case.state_bounds``.
    max_draws : int, default=None
        Give up after this many draws (default ``50 * n_states``).

    Returns
    -------
    states : ndarray of shape (n_states, n_states_of_the_system)

    Raises
    ------
    RuntimeError
        If fewer than ``n_states`` feasible states are found in ``max_draws``.

    Examples
    --------
    >>> from sktree_symbolic.mpc import double_integrator, feasible_initial_states
    >>> X0 = feasible_initial_states(double_integrator(), 3, random_state=0)
    >>> X0.shape
    (3, 2)
    """
    n = _positive_int(n_states, "n_states")
    name = "box"
    if box is None:
        name = "case.initial_box" if case.initial_box is not None else "case.state_bounds"
        box = case.initial_box if case.initial_box is not None else case.state_bounds
    system = case.system
    box = _box(box, name, system.n_states)
    if case.controller.soft_penalty is None:
        # the MPC refuses a state outside hard bounds: drawing one would be an error mid-way
        lo, hi = system.state_bounds[:, 0], system.state_bounds[:, 1]
        out = np.flatnonzero((box[:, 0] < lo) | (box[:, 1] > hi))
        if out.size:
            i = int(out[0])
            raise ValueError(
                f"`{name}` must lie inside the state bounds of {system.name!r}: {system.state_names[i]} "
                f"in {box[i].tolist()} is not inside {system.state_bounds[i].tolist()}. Pass a box "
                "inside `case.system.state_bounds`."
            )
    rng = np.random.default_rng(random_state)
    max_draws = 50 * n if max_draws is None else _positive_int(max_draws, "max_draws")
    mpc = pickle.loads(pickle.dumps(case.controller))  # the case's controller keeps its memory
    kept = []
    for _ in range(max_draws):
        x = rng.uniform(box[:, 0], box[:, 1])
        res = mpc.solve(x, case.u_prev0 if mpc.previous_input else None, warm_start=False)
        if res.success and res.constraint_status == "satisfied":
            kept.append(x)
            if len(kept) == n:
                return np.array(kept)
    raise RuntimeError(
        f"Only {len(kept)} of {n} feasible initial states found in {max_draws} draws in the box "
        f"{box.tolist()}; pass a smaller `box` or a larger `max_draws`."
    )


def trajectory_states(case, n_trajectories, random_state=None, *, n_steps=None, box=None, n_jobs=None,
                      policy=None):
    """States visited in closed loop, by the case's MPC or by a law, from seeded start states.

    Box samplers spread labels evenly; a law is used along the trajectories
    the controller drives, so labels there matter most. This draws
    ``n_trajectories`` start states with :func:`feasible_initial_states`
    (seeded), runs the case's MPC (or ``policy``) on the plant with
    :func:`evaluate_closed_loop` for ``n_steps`` actions each, and returns
    the state at every action (with the previous input appended for an MPC
    with ``previous_input``): the law's arguments along the way. Label them
    with :func:`generate_dataset` (any backend, with a ``store``); the labels
    are the MPC's at those states.

    With a fitted law as ``policy`` these are the states the *law* drives the
    plant through, where its own errors have taken it: labelling them with
    the MPC and refitting on all labels is one round of on-policy data
    aggregation (DAgger: Ross, Gordon and Bagnell, "A reduction of imitation
    learning and structured prediction to no-regret online learning", 2011),
    the usual cure when a law that fits its labels well drifts in closed loop.

    Parameters
    ----------
    case : CaseStudy
        Plant, MPC, sampling period and ``u_prev0``.
    n_trajectories : int
        Closed-loop runs.
    random_state : int, numpy.random.Generator or None, default=None
        Seed of the start states.
    n_steps : int, default=None
        Actions per run; default ``case.n_steps``.
    box : array-like of shape (n_states, 2), default=None
        Where start states are drawn (as in :func:`feasible_initial_states`).
    n_jobs : int, default=None
        joblib workers for the runs.
    policy : estimator or callable, default=None
        The law to run (as in :func:`evaluate_closed_loop`: a function of the
        state, and of ``u_prev`` where the MPC has ``previous_input``); default
        the case's MPC.

    Returns
    -------
    states : ndarray of shape (n_rows, n_law_inputs)
        The visited states, run after run, in time order; at most
        ``n_trajectories * n_steps`` rows (a run that fails is left out, and
        with hard state bounds a plant state outside them is dropped, both
        with a :class:`UserWarning`).

    Examples
    --------
    >>> from sktree_symbolic.mpc import double_integrator, trajectory_states
    >>> trajectory_states(double_integrator(), 2, random_state=0, n_steps=5).shape
    (10, 2)
    """
    from .simulate import _check_run, evaluate_closed_loop

    policy = case.controller if policy is None else policy
    n_steps = _check_run(case, policy, n_steps)  # before the start states' MPC solves
    X0 = feasible_initial_states(case, n_trajectories, random_state, box=box)
    ev = evaluate_closed_loop(case, policy, X0, n_steps=n_steps, n_jobs=n_jobs)
    mpc = case.controller
    rows = []
    for r, err in zip(ev.results, ev.errors, strict=True):
        if r is None:
            warnings.warn(f"A closed-loop run failed and was left out: {err}", UserWarning, stacklevel=2)
            continue
        x = r.x[:-1]
        if mpc.previous_input:
            x = np.hstack([x, np.vstack([r.u_prev0, r.u[:-1]])])
        rows.append(x)
    states = np.vstack(rows) if rows else np.empty((0, mpc.n_law_inputs))
    if mpc.soft_penalty is None:
        box = mpc.system.state_bounds
        nx = mpc.system.n_states
        inside = ((states[:, :nx] >= box[:, 0]) & (states[:, :nx] <= box[:, 1])).all(axis=1)
        if not inside.all():
            warnings.warn(
                f"{int((~inside).sum())} visited state(s) outside the MPC's hard state bounds were "
                "dropped (the plant is not the MPC's model).", UserWarning, stacklevel=2)
            states = states[inside]
    return states


def active_states(estimator, X, U, bounds, n_samples, random_state=None, *, max_rounds=20):
    """New states where a fitted tree's error is largest (stratified by its leaves).

    A first law is fitted on ``(X, U)``; its leaves split the box into
    regions. Each leaf gets a share of the ``n_samples`` new states in
    proportion to the sum of the law's absolute errors on the training
    states it holds (each output's error divided by that output's range in
    ``U``, so that the outputs count alike); the shares are rounded by
    largest remainders. The new states of a leaf are drawn uniformly in
    ``bounds`` and kept when the law routes them to that leaf (batches of
    draws, a fixed sequence for a given seed). Label them with
    :func:`generate_dataset` and refit on both sets.

    Parameters
    ----------
    estimator : fitted estimator with ``predict`` and ``apply``
        The first law, e.g. a :class:`~sktree_symbolic.SymbolicTreeRegressor`
        or a scikit-learn tree.
    X : array-like of shape (n_train, n_features)
        Its training states.
    U : array-like of shape (n_train,) or (n_train, n_outputs)
        Their labels.
    bounds : array-like of shape (n_features, 2), NonlinearSystem or CaseStudy
        The box to draw in (finite).
    n_samples : int
        Number of new states.
    random_state : int, numpy.random.Generator or None, default=None
        Seed.
    max_rounds : int, default=20
        Batches of ``10 * n_samples`` draws at most; a leaf too small to
        be hit that often gets fewer states, with a :class:`UserWarning`.

    Returns
    -------
    states : ndarray of shape (n_new, n_features)
        The new states, leaf after leaf (largest error first); ``n_new`` is
        ``n_samples`` unless a leaf could not be filled. Empty when the law
        fits the training labels exactly.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn.tree import DecisionTreeRegressor
    >>> from sktree_symbolic.mpc import active_states
    >>> X = np.linspace(0, 1, 50).reshape(-1, 1)
    >>> U = np.where(X[:, 0] < 0.5, 0.0, 1.0 + 0.3 * np.sin(30 * X[:, 0]))
    >>> tree = DecisionTreeRegressor(max_depth=1).fit(X, U)
    >>> new = active_states(tree, X, U, [(0, 1)], 20, random_state=0)
    >>> new.shape, bool((new >= 0.5).all())       # all where the tree is wrong
    ((20, 1), True)
    """
    box = _box(bounds)
    n = _positive_int(n_samples, "n_samples")
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[1] != box.shape[0]:
        raise ValueError(f"`X` must have shape (n_train, {box.shape[0]}) to match `bounds`; got {X.shape}.")
    U = np.asarray(U, dtype=float).reshape(X.shape[0], -1)
    if not (hasattr(estimator, "predict") and hasattr(estimator, "apply")):
        raise TypeError(
            f"`estimator` must be a fitted tree with `predict` and `apply`; got {type(estimator).__name__}."
        )
    span = U.max(axis=0) - U.min(axis=0)
    span[span == 0] = 1.0
    err = (np.abs(np.asarray(estimator.predict(X), dtype=float).reshape(U.shape) - U) / span).sum(axis=1)
    leaves = np.asarray(estimator.apply(X))
    ids, where = np.unique(leaves, return_inverse=True)
    mass = np.bincount(where, weights=err, minlength=ids.size)
    if mass.sum() <= 0:
        return np.empty((0, box.shape[0]))
    share = n * mass / mass.sum()
    quota = np.floor(share).astype(int)
    order = np.lexsort((ids, -(share - quota)))  # largest remainders first, ties by leaf id
    quota[order[: n - quota.sum()]] += 1
    rng = np.random.default_rng(random_state)
    found = {leaf: [] for leaf, q in zip(ids, quota, strict=True) if q > 0}
    need = {leaf: q for leaf, q in zip(ids, quota, strict=True) if q > 0}
    for _ in range(_positive_int(max_rounds, "max_rounds")):
        if all(len(found[k]) >= need[k] for k in need):
            break
        cand = rng.uniform(box[:, 0], box[:, 1], size=(10 * n, box.shape[0]))
        hit = np.asarray(estimator.apply(cand))
        for k in need:
            room = need[k] - len(found[k])
            if room > 0:
                found[k].extend(cand[hit == k][:room])
    short = {int(k): need[k] - len(found[k]) for k in need if len(found[k]) < need[k]}
    if short:
        warnings.warn(f"Leaves too small to fill in {max_rounds} rounds of draws (leaf: states missing): "
                      f"{short}.", UserWarning, stacklevel=2)
    by_error = sorted(need, key=lambda k: (-mass[np.searchsorted(ids, k)], k))
    rows = [np.array(found[k]).reshape(-1, box.shape[0]) for k in by_error]
    return np.vstack(rows)
