"""What lrctl's integrators share: the model's contract, statuses, budgets, and the driver.

Two methods, both generic in the model they integrate:

:func:`lrctl.radau5.radau5`
    Implicit Radau IIA of order 5, a port of ``scipy.integrate.Radau`` with the Newton
    logic of Hairer & Wanner's RADAU5 (*Solving ODEs II*, IV.8), adapted to non-normal
    iterations: the EHGO loop.
:func:`lrctl.dopri5.dopri5`
    Explicit Dormand-Prince 5(4) with the coefficients, error norm and quartic dense
    output of ``scipy.integrate.RK45``: the state-feedback loops.

Why our own integrators: the right-hand sides are cheap, so the per-step interpreter
overhead of a Python-level solver dominates (``benchmarks/simulate_vs_python_control.py``).
Both are compiled together with the right-hand side and sample the requested output grid
by dense output, without shortening steps.

The pieces are apart, as scipy and diffrax keep them: the tableaus (:mod:`lrctl.tableau`,
checked on construction), the step-size controllers (``dopri5_factor``,
``radau5_factor``), the dense output (``dopri5_sample``, ``radau5_sample``), the Newton
iteration (``radau5_newton``), the two solver loops, and here what they share and the
driver :func:`integrate`.

The model's contract
--------------------
A model is a ``typing.NamedTuple`` class of the arrays its right-hand side reads, and a
right-hand side ``rhs(t, x, args, dx) -> int`` that writes ``dx`` and returns 0 when
``(t, x)`` is inside the model's domain, or a positive code of its own naming why not
(the integrators never look at states themselves beyond checking that they are finite).
:func:`register_model` ties the two together for compiled code, so the compiled
integrators dispatch on the exact ``NamedTuple`` class and an unregistered one is a
typing error, never another model's right-hand side. (Passing the right-hand side as a
first-class function, or closing over it in a factory, would be simpler, but numba then
cannot cache the compiled integrator on disk and every process would recompile it for
seconds: measured with numba 0.68.) Called from Python, the integrators run as plain
Python on ``args.rhs(t, x, dx)``, which is how a Python right-hand side is integrated.

The code is checked after every accepted step, with finiteness of the state and of its
derivative; the run stops at the first failure and the samples after it are NaN.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from . import jit
from .jit import monotonic, overload, register_jitable


STATUS_OK = 0
STATUS_NONFINITE = -1
STATUS_STEP_UNDERFLOW = -2
STATUS_TOO_MANY_STEPS = -3
STATUS_BUDGET = -4

#: What the integrator's own (negative) codes mean; positive codes are the model's.
STATUS_TEXT = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "state became non-finite",
    STATUS_STEP_UNDERFLOW: "integrator step size underflow (solver failure)",
    STATUS_TOO_MANY_STEPS: "integrator exceeded its step budget (solver failure)",
    STATUS_BUDGET: "wall-clock budget exhausted",
}

#: Entries of the ``counts`` array both integrators return.
COUNT_NAMES = ("accepted_steps", "rejected_steps", "rhs_evaluations", "jacobian_evaluations",
               "lu_factorizations")

#: Step attempts between two looks at the clock (budget and progress).
CHECK_EVERY = 64


# --------------------------------------------------------------------------- the model's contract

_MODELS: dict = {}


def rhs(t, x, args, dx):
    """Evaluate the model ``args`` at ``(t, x)``: write ``dx``, return its domain code.

    From Python this is ``args.rhs(t, x, dx)``. In compiled code it is the right-hand side
    :func:`register_model` registered for the exact class of ``args``.
    """
    return args.rhs(t, x, dx)


@overload(rhs)
def _rhs_of_model(t, x, args, dx):
    model = _MODELS.get(getattr(args, "instance_class", None))
    if model is None:
        return None  # numba reports "no implementation": never another model's rhs
    # The model's Python source, compiled into the integrator, rather than a call of its
    # dispatcher: one call boundary less per evaluation, where numba increfs and decrefs
    # every array of args (NRT_incref/decref were 38 % of the ehgo run's time in perf;
    # this cut its CPU time from 7.0 to 6.1 ms).
    return model.py_func


def register_model(args_class, compiled_rhs) -> None:
    """Make ``compiled_rhs(t, x, args, dx) -> int`` the right-hand side of ``args_class``.

    Parameters
    ----------
    args_class : type
        A ``typing.NamedTuple`` subclass; compiled integrators called with an instance of
        it evaluate ``compiled_rhs``.
    compiled_rhs : lrctl.jit.Kernel or numba dispatcher
        Its ``py_func`` is compiled into the integrators. Writes the derivative into ``dx`` and returns 0 inside the domain, else a positive
        code (see the module docstring).

    Raises
    ------
    TypeError
        If ``args_class`` is not a NamedTuple class or already has a right-hand side.
    """
    if not (isinstance(args_class, type) and issubclass(args_class, tuple) and hasattr(args_class, "_fields")):
        raise TypeError(f"{args_class!r} is not a NamedTuple class")
    if _MODELS.get(args_class, compiled_rhs) is not compiled_rhs:
        raise TypeError(f"{args_class.__name__} already has a right-hand side: {_MODELS[args_class]!r}")
    _MODELS[args_class] = compiled_rhs


# --------------------------------------------------------------------------- budget and progress

_PROGRESS = threading.local()


def _checkpoint(t: float, t_end: float) -> None:
    """Report progress to this thread's callback (if any)."""
    callback = getattr(_PROGRESS, "callback", None)
    if callback is not None:
        callback(t, t_end)


@register_jitable
def _out_of_time(attempts, t, t_end, deadline, report):
    """Every :data:`CHECK_EVERY` attempts: report progress; whether ``deadline`` (of
    :func:`lrctl.jit.monotonic`'s clock) has passed. The clock is read without numba's
    objmode, which only the progress callback needs."""
    if attempts % CHECK_EVERY != 0:
        return False
    if report:
        with jit.objmode():
            _checkpoint(t, t_end)
    return deadline < np.inf and monotonic() > deadline


# --------------------------------------------------------------------------- shared pieces


@register_jitable
def all_finite(x):
    for v in x:
        if not np.isfinite(v):
            return False
    return True


@register_jitable
def accepted_status(x, dx, code):
    """The status of an accepted state ``x`` with derivative ``dx`` and domain ``code``."""
    if not all_finite(x) or not all_finite(dx):
        return STATUS_NONFINITE
    return code


@register_jitable
def initial_step(x, dx, rtol, atol):
    """First step from the scale of the derivative (Hairer, Norsett & Wanner I, II.4)."""
    n = x.size
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol[i] + rtol * abs(x[i])
        d0 += (x[i] / sc) ** 2
        d1 += (dx[i] / sc) ** 2
    d0 = np.sqrt(d0 / n)
    d1 = np.sqrt(d1 / n)
    return 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1


@register_jitable
def attempt_status(attempts, max_steps, h, t, t_end, deadline, report):
    """Whether another step of size ``h`` at ``t`` may be tried: budgets and underflow."""
    if attempts >= max_steps:
        return STATUS_TOO_MANY_STEPS
    if h < 1e-14 * max(1.0, abs(t)):
        return STATUS_STEP_UNDERFLOW
    if _out_of_time(attempts, t, t_end, deadline, report):
        return STATUS_BUDGET
    return STATUS_OK


@register_jitable
def fail_after(x_out, j_out):
    """Samples past the failure time would be extrapolations: leave them NaN."""
    for j in range(j_out, x_out.shape[0]):
        for i in range(x_out.shape[1]):
            x_out[j, i] = np.nan


@register_jitable
def rms_scaled(v, scale):
    acc = 0.0
    for i in range(v.size):
        acc += (v[i] / scale[i]) ** 2
    return np.sqrt(acc / v.size)


# --------------------------------------------------------------------------- from Python


@dataclass(frozen=True)
class Solution:
    """What :func:`integrate` returns.

    Attributes
    ----------
    x : ndarray (len(t_out), n)
        Samples; rows after a failure are NaN.
    status : int
        :data:`STATUS_OK`, an integrator code (negative) or the model's domain code.
    t_stop : float
        Time the integration reached [s].
    counts : dict
        :data:`COUNT_NAMES` to int.
    elapsed_s : float
        Wall time of the integration [s] (compilation, or loading it, excluded).
    """

    x: np.ndarray
    status: int
    t_stop: float
    counts: dict
    elapsed_s: float


def integrate(solver, args, x0, t_out, *, rtol, atol, max_step, max_steps, tableau,
              max_wall_s=None, progress=None) -> Solution:
    """Run ``solver`` on the model ``args`` and sample it on ``t_out``.

    Parameters
    ----------
    solver : callable
        A solver loop (:func:`lrctl.radau5.radau5`, :func:`lrctl.dopri5.dopri5`), plain (a
        Python model) or compiled (``numba.njit`` of it, for a registered NamedTuple model).
    args, x0, t_out, rtol, max_step, max_steps
        As :func:`lrctl.dopri5.dopri5`.
    atol : float or ndarray (n,)
        Absolute tolerance, one for every state or one per state.
    tableau : lrctl.tableau.ButcherTableau
    max_wall_s : float, optional
        Wall-clock budget [s]; a run that exceeds it stops with :data:`STATUS_BUDGET`
        (checked every :data:`CHECK_EVERY` step attempts).
    progress : callable, optional
        ``progress(t, t_final)``, called every :data:`CHECK_EVERY` step attempts.

    Returns
    -------
    Solution
    """
    x0 = np.array(x0, dtype=float, order="C")
    atol = np.array(np.broadcast_to(np.asarray(atol, dtype=float), x0.shape), order="C")  # writable, as compiled
    arrays = tableau.arrays()
    if hasattr(solver, "py_func"):  # compiled: compile (or load from numba's cache) before the clock starts
        solver(args, x0, t_out[:1], rtol, atol, max_step, max_steps, arrays, np.inf, False)
    else:  # a Python model: its first evaluation may load the compiled helpers it calls (and numba)
        args.rhs(t_out[0], x0.copy(), np.empty_like(x0))
    _PROGRESS.callback = progress
    try:
        start = time.perf_counter()
        deadline = np.inf if max_wall_s is None else monotonic() + float(max_wall_s)
        x_out, status, t_stop, counts = solver(args, x0, t_out, rtol, atol, max_step, max_steps,
                                               arrays, deadline, progress is not None)
        elapsed = time.perf_counter() - start
    finally:
        _PROGRESS.callback = None
    return Solution(x=x_out, status=int(status), t_stop=float(t_stop), elapsed_s=elapsed,
                    counts={name: int(c) for name, c in zip(COUNT_NAMES, counts)})
