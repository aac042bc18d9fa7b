"""Build generated C code with the system's compiler and load it through ctypes."""

from __future__ import annotations

import ctypes
import os
import shutil
import subprocess
import sys
import tempfile
import weakref

import numpy as np

from .codegen import CCode

__all__ = ["find_c_compiler", "CompiledC", "compile_c"]


def find_c_compiler():
    """The system's C compiler: ``$CC`` if set, else the first of cc, gcc, clang on PATH.

    Returns
    -------
    compiler : str or None
        Path of the compiler, ``None`` if there is none.
    """
    env = os.environ.get("CC")
    if env:
        return shutil.which(env) or env
    for name in ("cc", "gcc", "clang"):
        path = shutil.which(name)
        if path:
            return path
    return None


class CompiledC:
    """A generated C law compiled into a shared library and loaded through ctypes.

    Create it with :func:`compile_c`.

    Attributes
    ----------
    code : CCode
        The code it was built from.
    function : ctypes function
        The raw one-state C function: pass a ctypes array of ``n_features``
        values (and, for several outputs, an output array). For one output
        it returns a Python float.
    batch_function : ctypes function
        The raw batch entry point ``(X, Y, n)``.
    library_path : str
        The shared library on disk.

    Notes
    -----
    A ``CompiledC`` pickles as its code and build settings: unpickling (in a
    worker process, say) compiles the source again there, with the same
    compiler command and flags, into a new temporary directory.
    """

    def __init__(self, code, library_path, build=None):
        self.code = code
        self.library_path = library_path
        # (compiler, flags) as given to compile_c, for __reduce__.
        self._build = build or (None, ("-O2",))
        self._lib = ctypes.CDLL(library_path)
        if code.fixed is not None:
            bits = code.fixed.fmt.io_bits
            ctype = {8: ctypes.c_int8, 16: ctypes.c_int16, 32: ctypes.c_int32}[bits]
            self._np_dtype = code.fixed.fmt.np_io
        else:
            ctype = ctypes.c_double if code.dtype == "double" else ctypes.c_float
            self._np_dtype = np.float64 if code.dtype == "double" else np.float32
        self._in_type = ctype * code.n_features
        fn = getattr(self._lib, code.function_name)
        # argtypes left unset on purpose: a ctypes array is passed as a pointer
        # with no per-call conversion check, the cheapest call ctypes offers.
        fn.restype = ctype if code.n_outputs == 1 else None
        batch = getattr(self._lib, code.batch_name)
        batch.restype = None
        batch.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
        self.function = fn
        self.batch_function = batch
        self._x = self._in_type()
        self._y = (ctype * code.n_outputs)()

    def __reduce__(self):
        # A ctypes library cannot be pickled; its source can, and rebuilding it
        # is what a fresh process needs anyway (the old directory may be gone).
        compiler, flags = self._build
        return (compile_c, (self.code, compiler, tuple(flags)))

    @property
    def n_features(self):
        """Length of one state."""
        return self.code.n_features

    @property
    def n_outputs(self):
        """Length of one action."""
        return self.code.n_outputs

    def __call__(self, x):
        """The action for one state.

        Parameters
        ----------
        x : sequence of float
            One state, ``n_features`` values.

        Returns
        -------
        action : float or tuple of float
            A float for one output, a tuple for several.

        Notes
        -----
        The state is copied into a buffer owned by this object, so one
        ``CompiledC`` must not be called from several threads at once.
        """
        buf = self._x
        buf[:] = x  # ctypes slice assignment: one C-level copy, checks the length
        if self.code.n_outputs == 1:
            return self.function(buf)
        self.function(buf, self._y)
        return tuple(self._y)

    def predict(self, X):
        """The actions for many states through the batch entry point.

        Parameters
        ----------
        X : array-like of shape (n_samples, n_features)

        Returns
        -------
        Y : ndarray of shape (n_samples,) or (n_samples, n_outputs)
            In the code's ``dtype`` (float64 or float32; for a fixed-point
            law the integers of its format, ``X`` too: see
            ``code.fixed.quantize``).
        """
        if self.code.fixed is not None:
            X = np.asarray(X)
            lo, hi = self.code.fixed.fmt.lo, self.code.fixed.fmt.hi
            if X.dtype.kind not in "iu" or (X.size and (X.min() < lo or X.max() > hi)):
                raise ValueError(f"X must hold integers of the law's format in [{lo}, {hi}] "
                                 "(code.fixed.quantize(states) gives them).")
        X = np.ascontiguousarray(X, dtype=self._np_dtype)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ValueError(
                f"X must have shape (n_samples, {self.n_features}); got {X.shape}."
            )
        n = X.shape[0]
        shape = (n,) if self.n_outputs == 1 else (n, self.n_outputs)
        Y = np.empty(shape, dtype=self._np_dtype)
        self.batch_function(X.ctypes.data, Y.ctypes.data, n)
        return Y


def _rmtree(path):
    shutil.rmtree(path, ignore_errors=True)


def compile_c(code, compiler=None, flags=("-O2",), directory=None):
    """Build generated C code into a shared library and load it through ctypes.

    Parameters
    ----------
    code : CCode
        Output of :func:`to_c`.
    compiler : str or None, default=None
        C compiler command; ``None`` uses :func:`find_c_compiler` (``$CC``,
        then cc, gcc, clang).
    flags : sequence of str, default=("-O2",)
        Extra compiler flags (``-std=c99 -shared -fPIC`` and ``-lm`` are
        always passed). Avoid ``-ffast-math`` (it removes the NaN checks).
    directory : str or None, default=None
        Where to write the source and the library; ``None`` uses a temporary
        directory removed when the returned object is garbage collected.

    Returns
    -------
    compiled : CompiledC
        ``compiled(x)`` for one state, ``compiled.predict(X)`` for many.

    Raises
    ------
    RuntimeError
        If no C compiler is found or the compilation fails (the message
        holds the compiler's output).

    Examples
    --------
    >>> import numpy as np
    >>> from sktree_symbolic import SymbolicTreeRegressor
    >>> from sktree_symbolic.export import compile_c
    >>> X = np.linspace(0, 2, 12).reshape(-1, 1)
    >>> y = np.where(X[:, 0] < 1, 2 * X[:, 0], 3.0)
    >>> model = SymbolicTreeRegressor(max_depth=1, basis="linear", coef_penalty=0).fit(X, y)
    >>> law = compile_c(model.to_c())
    >>> law([0.5]), law([1.5])
    (1.0, 3.0)
    """
    if not isinstance(code, CCode):
        raise TypeError(f"code must be the CCode returned by to_c(); got {type(code).__name__}.")
    compiler_arg = compiler
    compiler = compiler or find_c_compiler()
    if compiler is None:
        raise RuntimeError(
            "No C compiler found: set the CC environment variable or install cc, gcc or "
            "clang (or pass compiler=...). The generated source itself (to_c().source) "
            "needs no compiler to be written out."
        )
    owned = directory is None
    directory = tempfile.mkdtemp(prefix="sktree_symbolic_c_") if owned else str(directory)
    c_path, _ = code.write(directory)
    suffix = ".dylib" if sys.platform == "darwin" else ".so"
    lib_path = os.path.join(directory, f"lib{code.function_name}{suffix}")
    cmd = [compiler, "-std=c99", "-shared", "-fPIC", *flags, c_path, "-o", lib_path, "-lm"]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as exc:
        raise RuntimeError(f"Could not run the C compiler {compiler!r}: {exc}") from exc
    if proc.returncode != 0:
        raise RuntimeError(
            f"Compiling the generated C code failed (command: {' '.join(cmd)}):\n"
            f"{proc.stderr.strip()}"
        )
    compiled = CompiledC(code, lib_path, build=(compiler_arg, tuple(flags)))
    if owned:
        weakref.finalize(compiled, _rmtree, directory)
    return compiled
