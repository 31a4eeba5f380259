"""numba on demand: compiled code that imports numba only when something is compiled.

Importing numba and making its first call cost 0.6-1.0 s here, against ~0.05 s for the
integration of the default scenario, so ``lrctl simulate`` must not pay for numba when its
kernels are compiled ahead of time (:mod:`lrctl.aot`). The modules with compiled code
therefore decorate it with this module's :func:`njit`, :func:`register_jitable` and
:func:`overload`, which record the decoration and apply numba's at the first compilation
(:func:`load_numba`; at once if numba is already imported):

* :func:`register_jitable` returns the function unchanged, as numba's does, so it runs
  from Python as before.
* :func:`njit` returns a :class:`Kernel`. Called from Python it runs the function compiled
  ahead of time when one was provided (:meth:`Kernel.provide_ahead_of_time`) and the
  arguments have exactly the types it was compiled for (:func:`signature_of`); otherwise
  numba's dispatcher, compiled or loaded from numba's cache as before, after a note on
  stderr saying why. Inside compiled code a Kernel is that dispatcher (``_numba_type_``).
* :func:`monotonic` is ``time.monotonic`` from Python and ``clock_gettime`` of the same
  clock in compiled code: a wall-clock budget without numba's ``objmode``, which in an
  ahead-of-time module imports numba the first time it runs.

Code that compiles lrctl's functions with numba directly must call :func:`load_numba`
first (lrctl's own code uses :func:`njit`, which does).
"""

from __future__ import annotations

import functools
import sys
import time

import numpy as np

_numba = None
#: Decorations recorded before numba was imported, applied in order by load_numba.
_pending: list = []


def load_numba():
    """Import numba, apply every recorded decoration, and return the numba module."""
    global _numba
    if _numba is None:
        import numba

        _numba = numba
        _define_monotonic(numba)
        while _pending:
            _pending.pop(0)(numba)
    return _numba


def _record(apply) -> None:
    if _numba is None and "numba" not in sys.modules:
        _pending.append(apply)
    else:
        apply(load_numba())


def register_jitable(fn):
    """numba's ``register_jitable``, applied at :func:`load_numba`; returns ``fn``."""
    _record(lambda numba: numba.extending.register_jitable(fn))
    return fn


def overload(func):
    """numba's ``overload(func)``, applied at :func:`load_numba`; returns the implementation."""
    def decorate(impl):
        _record(lambda numba: numba.extending.overload(func)(impl))
        return impl
    return decorate


def note(message: str) -> None:
    """One line on stderr, where lrctl's logs go."""
    print(f"lrctl: {message}", file=sys.stderr)


def monotonic() -> float:
    """Seconds of ``time.monotonic``'s clock; in compiled code, the same clock read by
    ``clock_gettime`` (:func:`load_numba` gives it its compiled implementation)."""
    return time.monotonic()


def _define_monotonic(numba) -> None:
    from llvmlite import ir
    from numba.core import cgutils

    # time.monotonic is clock_gettime(CLOCK_MONOTONIC) on POSIX (lrctl needs POSIX: fcntl).
    clock_id = time.CLOCK_MONOTONIC

    @numba.extending.intrinsic
    def clock_seconds(typingctx):
        def codegen(context, builder, signature, args):
            i64 = ir.IntType(64)
            timespec = ir.LiteralStructType([i64, i64])
            fnty = ir.FunctionType(ir.IntType(32), [ir.IntType(32), timespec.as_pointer()])
            clock_gettime = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
            ts = cgutils.alloca_once(builder, timespec)
            builder.call(clock_gettime, [ir.Constant(ir.IntType(32), clock_id), ts])
            sec = builder.sitofp(builder.load(cgutils.gep_inbounds(builder, ts, 0, 0)), ir.DoubleType())
            nsec = builder.sitofp(builder.load(cgutils.gep_inbounds(builder, ts, 0, 1)), ir.DoubleType())
            return builder.fadd(sec, builder.fmul(nsec, ir.Constant(ir.DoubleType(), 1e-9)))
        return numba.types.float64(), codegen

    numba.extending.overload(monotonic)(lambda: lambda: clock_seconds())


def signature_of(value) -> str:
    """The types numba would compile for ``value``, as a string, without importing numba.

    Arrays by dtype, dimensions, layout (C, F or A, numba's rule) and writability; Python
    and numpy scalars by kind; tuples element by element, named tuples with their class.
    Two values with the same string get the same numba specialization.
    """
    if isinstance(value, np.ndarray):
        layout = "C" if value.flags.c_contiguous else "F" if value.flags.f_contiguous else "A"
        return f"{value.dtype.str}[{value.ndim}{layout}{'' if value.flags.writeable else ',ro'}]"
    if isinstance(value, tuple):
        cls = type(value)
        name = "" if cls is tuple else f"{cls.__module__}.{cls.__qualname__}"
        return f"{name}({','.join(signature_of(v) for v in value)})"
    if isinstance(value, np.generic):
        return value.dtype.str
    if isinstance(value, (bool, int, float, complex)):
        return type(value).__name__
    return f"?{type(value).__qualname__}"  # never equal to a compiled signature's


class Kernel:
    """A function compiled by numba on first use (:func:`njit`), or ahead of time.

    Attributes
    ----------
    py_func : function
        The Python original.
    """

    def __init__(self, py_func, options: dict):
        functools.update_wrapper(self, py_func)
        self.py_func = py_func
        self._options = options
        self._dispatcher = None
        self._provider = None
        self._ahead = None  # (function, signature) once provided and resolved
        self._noted = set()  # argument types already noted as not compiled ahead of time

    @property
    def dispatcher(self):
        """numba's dispatcher of :attr:`py_func` (imports numba; compiles on first call)."""
        if self._dispatcher is None:
            self._dispatcher = load_numba().njit(**self._options)(self.py_func)
        return self._dispatcher

    @property
    def _numba_type_(self):
        # How numba types a global: inside compiled code a Kernel is its dispatcher.
        return self.dispatcher._numba_type_

    def provide_ahead_of_time(self, provider) -> None:
        """Make ``provider() -> (function, signature)`` (``signature``: the
        :func:`signature_of` of each argument) the source of an ahead-of-time
        compiled version, asked once at the first call. It raises ``RuntimeError`` with the
        reason when there is none (the call then takes numba's JIT after a note), or
        returns None when that reason was already given."""
        self._provider, self._ahead = provider, None

    def ahead_of_time(self):
        """``(function, signature)`` compiled ahead of time, or None (then numba's JIT runs)."""
        if self._provider is not None:
            provider, self._provider = self._provider, None
            try:
                self._ahead = provider()
            except RuntimeError as exc:
                note(f"{exc}; using numba's JIT compiler")
        return self._ahead

    def __call__(self, *args):
        if self._provider is None and self._ahead is None:
            return self.dispatcher(*args)  # the common case, without the checks' overhead
        ahead = self.ahead_of_time()
        if ahead is not None:
            function, signature = ahead
            got = [signature_of(arg) for arg in args]
            if got == signature:
                return function(*args)
            if tuple(got) not in self._noted:
                self._noted.add(tuple(got))
                which = next((i for i, (a, b) in enumerate(zip(got, signature)) if a != b), min(len(got), len(signature)))
                note(f"{self.__qualname__} was compiled ahead of time for other argument types (argument {which}: "
                     f"{signature[which] if which < len(signature) else 'none'} compiled, "
                     f"{got[which] if which < len(got) else 'none'} given); using numba's JIT compiler for them")
        return self.dispatcher(*args)


def njit(fn=None, **options):
    """numba's ``njit`` (``@njit``, ``@njit(**options)`` or ``njit(fn)``) applied on first
    use: a :class:`Kernel`."""
    if fn is not None:
        return Kernel(fn, options)
    return lambda fn: Kernel(fn, options)


def __getattr__(name):
    # numba's objmode, for the progress callback of the integrators: imported on first use.
    if name == "objmode":
        return load_numba().objmode
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
