"""Laws on microcontrollers: cross-compile, measure and run a generated law on an emulated Cortex-M.

:func:`measure` takes a fitted model, a target core (``"cortex-m0plus"``,
``"cortex-m3"``, ``"cortex-m4"``) and a ``dtype`` of :func:`~sktree_symbolic.export.to_c`
(``"float"``, ``"double"``, ``"q15"``, ``"q31"``, ...). It

* compiles the law's C file alone with ``arm-none-eabi-gcc -Os`` (``-mcpu``,
  and on the M4 ``-mfpu=fpv4-sp-d16 -mfloat-abi=hard``) and reports its flash
  and static RAM (``arm-none-eabi-size``) and its stack (``-fstack-usage``);
* links it with a small harness (:mod:`._qemu`) and runs it under
  ``qemu-system-arm`` (``mps2-an386`` for the M4, ``mps2-an385`` for the M3,
  ``microbit``, a Cortex-M0, for the M0+ build) with semihosting on a batch of
  states: random states of the box and one state inside every leaf;
* compares the outputs, bit for bit, with the same code built for the host
  and with ``predict``, measures the stack in QEMU, and counts the
  instructions of every call from QEMU's execution log; the worst path is
  the largest count (every root-to-leaf path is run at least once).

The command line is ``python -m sktree_symbolic.embedded --help``. It needs
``arm-none-eabi-gcc`` (Debian: ``gcc-arm-none-eabi``, with
``libnewlib-arm-none-eabi``) and ``qemu-system-arm``; :func:`missing_tools`
says which are absent.
"""

from __future__ import annotations

import tempfile
from dataclasses import asdict, dataclass

import numpy as np

from ..export import compile_c, to_c
from ._build import (
    APT_PACKAGES,
    TARGETS,
    Target,
    build_object,
    float_helpers,
    missing_tools,
    require_tools,
    target,
)
from ._qemu import run_law

__all__ = ["TARGETS", "Target", "APT_PACKAGES", "missing_tools", "measure", "EmbeddedReport",
           "leaf_states"]


@dataclass
class EmbeddedReport:
    """What :func:`measure` found for one law, target and dtype (see its docstring)."""

    target: str
    board: str
    dtype: str
    layout: str
    opt: str
    flash: int
    text: int
    data: int
    bss: int
    stack: int
    stack_qemu: int
    library_calls: list
    n_states: int
    worst_instructions: int
    mean_instructions: float
    worst_path_us: float
    clock_hz: float
    bit_exact_vs_host: bool
    n_differ_from_host: int
    batch_mismatches: int
    max_abs_error: list
    bound: list | None
    bound_away: list | None
    output_span: list

    def as_dict(self):
        return asdict(self)


def leaf_states(model, box):
    """One state inside every leaf that meets ``box`` (the centre of its part of the box)."""
    from .._range import _leaf_regions

    box = np.asarray(box, dtype=np.float64)
    out = []
    for _, lo, hi, region in _leaf_regions(model.tree_, box):
        if region is None:
            out.append(0.5 * (lo + hi))
    return np.array(out).reshape(-1, box.shape[0])


def measure(model, target_name, dtype="float", box=None, n_states=300, seed=0, opt="-Os",
            function_name="control_law", directory=None, layout="unrolled"):
    """Cross-compile, measure and run a law on an emulated Cortex-M.

    Parameters
    ----------
    model : SymbolicTreeRegressor
        A fitted estimator whose basis has sympy expressions.
    target_name : {"cortex-m0plus", "cortex-m3", "cortex-m4"}
    dtype : str, default="float"
        A ``dtype`` of :func:`~sktree_symbolic.export.to_c`.
    box : array-like of shape (n_features, 2)
        The states: random ones are drawn in it, plus one per leaf; a
        fixed-point law is designed for it.
    n_states : int, default=300
        Random states (one per leaf is added).
    seed : int, default=0
    opt : str, default="-Os"
        Optimisation flag of the cross compiler.
    function_name : str, default="control_law"
    layout : {"unrolled", "table"}, default="unrolled"
        Of :func:`~sktree_symbolic.export.to_c`.
    directory : str or None
        Where to build (kept); ``None``: a temporary directory.

    Returns
    -------
    EmbeddedReport
        ``flash``/``text``/``data``/``bss``: the law's object file (both entry
        points); ``stack``: ``-fstack-usage`` of the deepest entry point;
        ``stack_qemu``: the deepest stack measured in QEMU, library helpers
        included; ``library_calls``: helpers the object calls (soft float,
        libm, ``__aeabi_lmul``), which are not in ``flash``;
        ``worst_instructions``: the largest instruction count of one call,
        over every state run; ``worst_path_us``: that at ``clock_hz`` and one
        cycle per instruction (a lower bound: loads, multiplies of the M0+'s
        small multiplier option, taken branches and FPU ops can take more);
        ``bit_exact_vs_host``: whether QEMU's outputs equal the host build's
        bit for bit; ``max_abs_error``: per output, against ``predict``
        (after ``dequantize`` for fixed point); ``bound``/``bound_away``:
        the certified error of a fixed-point law; ``output_span``: the law's
        range over the states run (its certified range for fixed point).

    Raises
    ------
    RuntimeError
        If the cross toolchain or QEMU is missing (the message names the
        packages) or a build or run fails.
    ValueError
        For an unknown target or a malformed box.
    """
    tgt = target(target_name)
    require_tools(run=True)
    if box is None:
        raise ValueError("measure needs box=[(lower, upper), ...] per feature: the states to run.")
    box = np.asarray(box, dtype=np.float64)
    from ..export.fixed import _check_box, parse_fixed_dtype

    box = _check_box(model, box)
    fixed = parse_fixed_dtype(dtype) is not None
    code = to_c(model, function_name=function_name, dtype=dtype, box=box if fixed else None, layout=layout)
    rng = np.random.default_rng(seed)
    S = np.vstack([leaf_states(model, box), rng.uniform(box[:, 0], box[:, 1], (n_states, len(box)))])
    if fixed:
        law = code.fixed
        X = law.quantize(S).astype(law.fmt.np_io)
    else:
        # the states the code is given: predict of the float states routes as the float code
        X = S.astype(np.float32 if dtype == "float" else np.float64)
        S = X.astype(np.float64)
    expected = np.asarray(model.predict(S), dtype=np.float64).reshape(len(S), -1)
    host = compile_c(code, flags=("-O2", "-ffp-contract=off")).predict(X).reshape(len(S), -1)
    owned = tempfile.TemporaryDirectory(prefix="sktree_symbolic_arm_") if directory is None else None
    where = owned.name if owned else str(directory)
    try:
        obj = build_object(code, tgt, where, opt)
        helpers = float_helpers(obj.path)
        run = run_law(code, obj.path, tgt, X, where, opt)
    finally:
        if owned:
            owned.cleanup()
    differ = int(np.sum(host.view(np.uint8).reshape(len(S), -1) != run.Y.view(np.uint8).reshape(len(S), -1)))
    got = law.dequantize(run.Y.astype(np.int64)).reshape(len(S), -1) if fixed else run.Y.astype(np.float64)
    err = np.abs(got - expected).max(axis=0)
    if fixed:
        span = np.ptp(law.output_range, axis=1)
    else:
        span = np.ptp(expected, axis=0)
    counts = run.instructions
    worst = int(counts.max()) if counts.size else 0
    return EmbeddedReport(
        target=tgt.name, board=tgt.board, dtype=dtype, layout=layout, opt=opt, flash=obj.flash, text=obj.text,
        data=obj.data, bss=obj.bss, stack=obj.stack, stack_qemu=run.stack, library_calls=helpers,
        n_states=len(S), worst_instructions=worst,
        mean_instructions=float(counts.mean()) if counts.size else 0.0,
        worst_path_us=worst / tgt.clock_hz * 1e6, clock_hz=tgt.clock_hz,
        bit_exact_vs_host=differ == 0, n_differ_from_host=differ, batch_mismatches=run.batch_mismatches,
        max_abs_error=err.tolist(), bound=law.bound.tolist() if fixed else None,
        bound_away=law.bound_away.tolist() if fixed else None, output_span=np.asarray(span).tolist())
