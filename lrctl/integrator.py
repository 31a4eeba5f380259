"""Adaptive integrators with dense output, domain guards, a wall-clock budget and progress.

Two methods, both generic in the model they integrate:

:func:`radau5`
    Implicit Radau IIA of order 5, a port of ``scipy.integrate.Radau`` (Hairer & Wanner,
    *Solving ODEs II*, IV.8): simplified Newton iterations on the collocation system with
    a forward-difference Jacobian reused across steps, the third-order embedded error
    estimate and the cubic collocation polynomial as dense output.
:func:`dopri5`
    Explicit Dormand-Prince 5(4) with the coefficients, error norm and quartic dense
    output of ``scipy.integrate.RK45``.

Why our own integrators: the right-hand sides are cheap, so the per-step interpreter
overhead of a Python-level solver dominates (``benchmarks/simulate_vs_python_control.py``).
Both are compiled together with the right-hand side and sample the requested output grid
by dense output, without shortening steps.

The pieces are apart, as scipy and diffrax keep them: the tableaus (:mod:`lrctl.tableau`,
checked on construction), the step-size controllers (:func:`dopri5_factor`,
:func:`radau5_factor`), the dense output (:func:`dopri5_sample`, :func:`radau5_sample`),
the Newton iteration (:func:`radau5_newton`) and the two solver loops.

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
seconds: measured with numba 0.61.) Called from Python, the integrators run as plain
Python on ``args.rhs(t, x, dx)``, which is how a Python right-hand side is integrated.

The code is checked after every accepted step, with finiteness of the state and of its
derivative; the run stops at the first failure and the samples after it are NaN.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np
from numba import objmode, types
from numba.extending import overload, register_jitable

from .tableau import DOPRI5, RADAU5, ButcherTableau  # noqa: F401  (re-exported for callers)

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

NEWTON_MAXITER = 6
#: Relative size of the forward-difference perturbations of the Jacobian (sqrt of machine eps).
JACOBIAN_STEP = 2.0 ** -26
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
    return lambda t, x, args, dx: model(t, x, args, dx)


def register_model(args_class, compiled_rhs) -> None:
    """Make ``compiled_rhs(t, x, args, dx) -> int`` the right-hand side of ``args_class``.

    Parameters
    ----------
    args_class : type
        A ``typing.NamedTuple`` subclass; compiled integrators called with an instance of
        it evaluate ``compiled_rhs``.
    compiled_rhs : numba dispatcher
        Writes the derivative into ``dx`` and returns 0 inside the domain, else a positive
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


def _checkpoint(t: float, t_end: float) -> float:
    """The clock, after reporting progress to this thread's callback (if any)."""
    callback = getattr(_PROGRESS, "callback", None)
    if callback is not None:
        callback(t, t_end)
    return time.perf_counter()


@register_jitable
def _out_of_time(attempts, t, t_end, deadline, report):
    """Every :data:`CHECK_EVERY` attempts: report progress; whether ``deadline`` has passed."""
    if attempts % CHECK_EVERY != 0 or not (report or deadline < np.inf):
        return False
    with objmode(now="float64"):
        now = _checkpoint(t, t_end)
    return now > deadline


# --------------------------------------------------------------------------- shared pieces


@register_jitable
def _all_finite(x):
    for v in x:
        if not np.isfinite(v):
            return False
    return True


@register_jitable
def _accepted_status(x, dx, code):
    """The status of an accepted state ``x`` with derivative ``dx`` and domain ``code``."""
    if not _all_finite(x) or not _all_finite(dx):
        return STATUS_NONFINITE
    return code


@register_jitable
def _initial_step(x, dx, rtol, atol):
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
def _attempt_status(attempts, max_steps, h, t, t_end, deadline, report):
    """Whether another step of size ``h`` at ``t`` may be tried: budgets and underflow."""
    if attempts >= max_steps:
        return STATUS_TOO_MANY_STEPS
    if h < 1e-14 * max(1.0, abs(t)):
        return STATUS_STEP_UNDERFLOW
    if _out_of_time(attempts, t, t_end, deadline, report):
        return STATUS_BUDGET
    return STATUS_OK


@register_jitable
def _fail_after(x_out, j_out):
    """Samples past the failure time would be extrapolations: leave them NaN."""
    for j in range(j_out, x_out.shape[0]):
        for i in range(x_out.shape[1]):
            x_out[j, i] = np.nan


@register_jitable
def _rms_scaled(v, scale):
    acc = 0.0
    for i in range(v.size):
        acc += (v[i] / scale[i]) ** 2
    return np.sqrt(acc / v.size)


# --------------------------------------------------------------------------- Dormand-Prince


@register_jitable
def dopri5_factor(err):
    """Step-size factor after an error norm ``err`` (order 5: ``0.9 err^(-1/5)`` in [0.2, 10])."""
    if not np.isfinite(err):
        return 0.2
    if err > 1.0:
        return max(0.2, 0.9 * err ** -0.2)
    return 10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.2)


@register_jitable
def dopri5_sample(x, k, h, theta, P, out):
    """Dense output ``x(t + theta h)`` of a Dormand-Prince step with stages ``k``."""
    q = np.empty(7)
    for r in range(7):
        q[r] = h * theta * (P[r, 0] + theta * (P[r, 1] + theta * (P[r, 2] + theta * P[r, 3])))
    for i in range(x.size):
        acc = x[i]
        for r in range(7):
            acc += k[r, i] * q[r]
        out[i] = acc


@register_jitable
def dopri5(args, x0, t_out, rtol, atol, max_step, max_steps, tableau, deadline, report):
    """Integrate the model ``args`` with Dormand-Prince 5(4) and sample it on ``t_out``.

    Parameters
    ----------
    args : NamedTuple or object
        The model (see the module docstring): its right-hand side writes the derivative
        and returns its domain code.
    x0 : ndarray (n,)
        State at ``t_out[0]``.
    t_out : ndarray
        Increasing output times.
    rtol : float
        Relative tolerance of the error norm ``RMS(err / (atol + rtol |x|))``.
    atol : ndarray (n,)
        Absolute tolerance of each state.
    max_step : float
        Largest step [s].
    max_steps : int
        Step budget (accepted plus rejected); exceeding it is a solver failure.
    tableau : tuple of ndarray
        ``lrctl.tableau.DOPRI5.arrays()``.
    deadline : float
        ``time.perf_counter()`` value at which the run stops with :data:`STATUS_BUDGET`
        (``inf``: none).
    report : bool
        Whether to report progress to this thread's callback (see :func:`integrate`).

    Returns
    -------
    x_out : ndarray (len(t_out), n)
        Samples; rows after a failure are NaN and must not be reported as results.
    status : int
        :data:`STATUS_OK`, an integrator code (negative, :data:`STATUS_TEXT`) or the
        model's positive domain code.
    t_stop : float
        Time the integration reached.
    counts : ndarray (5,)
        The entries of :data:`COUNT_NAMES`.
    """
    _C, _A, _B, _E, _P = tableau
    n = x0.size
    n_out = t_out.size
    x_out = np.full((n_out, n), np.nan)
    k = np.zeros((7, n))
    x = x0.copy()
    t = t_out[0]
    t_end = t_out[n_out - 1]
    x_out[0] = x
    code = rhs(t, x, args, k[0])
    evals = 1
    status = _accepted_status(x, k[0], code)
    if status != STATUS_OK:
        return x_out, status, t, np.array([0.0, 0.0, evals, 0.0, 0.0])
    h = min(_initial_step(x, k[0], rtol, atol), max_step, t_end - t)

    x_new = np.empty(n)
    xs = np.empty(n)
    accepted = 0
    rejected = 0
    j_out = 1
    while t < t_end:
        status = _attempt_status(accepted + rejected, max_steps, h, t, t_end, deadline, report)
        if status != STATUS_OK:
            break
        h = min(h, t_end - t)
        for s in range(1, 6):
            for i in range(n):
                acc = 0.0
                for r in range(s):
                    acc += _A[s, r] * k[r, i]
                xs[i] = x[i] + h * acc
            rhs(t + _C[s] * h, xs, args, k[s])
        for i in range(n):
            acc = 0.0
            for r in range(6):
                acc += _B[r] * k[r, i]
            x_new[i] = x[i] + h * acc
        code = rhs(t + h, x_new, args, k[6])
        evals += 6
        err = 0.0
        for i in range(n):
            e = 0.0
            for r in range(7):
                e += _E[r] * k[r, i]
            sc = atol[i] + rtol * max(abs(x[i]), abs(x_new[i]))
            err += (h * e / sc) ** 2
        err = np.sqrt(err / n)
        if not np.isfinite(err) or err > 1.0:
            rejected += 1
            h *= dopri5_factor(err)
            continue
        t_next = t + h
        while j_out < n_out and t_out[j_out] <= t_next:
            dopri5_sample(x, k, h, (t_out[j_out] - t) / h, _P, x_out[j_out])
            j_out += 1
        t = t_next
        x[:] = x_new
        k[0] = k[6]
        accepted += 1
        status = _accepted_status(x, k[0], code)
        if status != STATUS_OK:
            break
        h = min(h * dopri5_factor(err), max_step)
    if status != STATUS_OK:
        _fail_after(x_out, j_out)
    return x_out, status, t, np.array([float(accepted), float(rejected), float(evals), 0.0, 0.0])


# --------------------------------------------------------------------------- Radau IIA


@register_jitable
def _lu_factor(a, piv):
    """In-place LU factorization with partial pivoting (LAPACK ``getrf`` layout)."""
    n = a.shape[0]
    for k in range(n):
        p = k
        big = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                big = abs(a[i, k])
                p = i
        piv[k] = p
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
        if a[k, k] != 0:
            inv = 1.0 / a[k, k]
            for i in range(k + 1, n):
                a[i, k] *= inv
                l = a[i, k]
                if l != 0:
                    for j in range(k + 1, n):
                        a[i, j] -= l * a[k, j]


@register_jitable
def _lu_solve(a, piv, b):
    """Solve ``A x = b`` in place from :func:`_lu_factor`'s output (a singular A gives inf/NaN)."""
    n = a.shape[0]
    for k in range(n):
        p = piv[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(n):
        s = b[i]
        for j in range(i):
            s -= a[i, j] * b[j]
        b[i] = s
    for i in range(n - 1, -1, -1):
        s = b[i]
        for j in range(i + 1, n):
            s -= a[i, j] * b[j]
        b[i] = s / a[i, i]


@register_jitable
def _jacobian(args, t, x, f, J, xp, fp):
    """Forward-difference Jacobian of the right-hand side at ``(t, x)`` with ``f`` there."""
    n = x.size
    for j in range(n):
        xp[:] = x
        xp[j] = x[j] + JACOBIAN_STEP * max(abs(x[j]), 1.0)
        d = xp[j] - x[j]
        rhs(t, xp, args, fp)
        for i in range(n):
            J[i, j] = (fp[i] - f[i]) / d


@register_jitable
def _factor_newton_matrices(J, h, MU, lu_r, piv_r, lu_c, piv_c):
    """LU of ``MU[0]/h - J`` (real) and ``(MU[1] + i MU[2])/h - J`` (complex)."""
    n = J.shape[0]
    for i in range(n):
        for j in range(n):
            lu_r[i, j] = -J[i, j]
            lu_c[i, j] = -J[i, j]
        lu_r[i, i] += MU[0] / h
        lu_c[i, i] += complex(MU[1], MU[2]) / h
    _lu_factor(lu_r, piv_r)
    _lu_factor(lu_c, piv_c)


@register_jitable
def radau5_factor(h, h_old, err, err_old):
    """Step-size factor of Hairer & Wanner IV.8 (predictive control; ``*_old < 0``: none)."""
    if err == 0.0:
        return np.inf
    multiplier = 1.0
    if err_old > 0.0 and h_old > 0.0:
        multiplier = min(1.0, h / h_old * (err_old / err) ** 0.25)
    return multiplier * err ** -0.25


@register_jitable
def radau5_polynomial(Z, P, Q):
    """``Q = Z^T P``: the collocation polynomial ``x + Q (s, s^2, s^3)`` of a step."""
    for j in range(Z.shape[1]):
        for m in range(3):
            Q[j, m] = Z[0, j] * P[0, m] + Z[1, j] * P[1, m] + Z[2, j] * P[2, m]


@register_jitable
def radau5_sample(x, Q, s, out):
    """Dense output ``x(t + s h)`` of a Radau step whose polynomial is ``Q``."""
    for j in range(x.size):
        out[j] = x[j] + s * (Q[j, 0] + s * (Q[j, 1] + s * Q[j, 2]))


@register_jitable
def radau5_newton(args, t, x, h, Z0, Z, scale, tol, lu_r, piv_r, lu_c, piv_c, tableau, W, F, xs, fr, fc):
    """Simplified Newton iterations on the collocation system, from the guess ``Z0``.

    ``Z[i]`` is the increment ``x(t + C[i] h) - x``; on success it holds the solution.
    ``Z0`` is left as it is, for a retry with a fresh Jacobian.

    Returns
    -------
    converged : bool
    iterations : int
    rate : float
        Last ratio of successive increments (< 0: unknown).
    evaluations : int
    """
    _C, _E, MU, T, TI, _P = tableau
    n = x.size
    m_real = MU[0] / h
    m_complex = complex(MU[1], MU[2]) / h
    for i in range(3):
        for j in range(n):
            Z[i, j] = Z0[i, j]
            W[i, j] = TI[i, 0] * Z0[0, j] + TI[i, 1] * Z0[1, j] + TI[i, 2] * Z0[2, j]
    norm_old = -1.0
    rate = -1.0
    converged = False
    evals = 0
    iterations = 0
    for it in range(NEWTON_MAXITER):
        iterations = it + 1
        finite = True
        for i in range(3):
            for j in range(n):
                xs[j] = x[j] + Z[i, j]
            rhs(t + _C[i] * h, xs, args, F[i])
            evals += 1
            finite = finite and _all_finite(F[i])
        if not finite:
            break
        for j in range(n):
            fr[j] = TI[0, 0] * F[0, j] + TI[0, 1] * F[1, j] + TI[0, 2] * F[2, j] - m_real * W[0, j]
            fc[j] = (complex(TI[1, 0], TI[2, 0]) * F[0, j] + complex(TI[1, 1], TI[2, 1]) * F[1, j]
                     + complex(TI[1, 2], TI[2, 2]) * F[2, j] - m_complex * complex(W[1, j], W[2, j]))
        _lu_solve(lu_r, piv_r, fr)
        _lu_solve(lu_c, piv_c, fc)
        norm = 0.0
        for j in range(n):
            norm += (fr[j] / scale[j]) ** 2 + (fc[j].real / scale[j]) ** 2 + (fc[j].imag / scale[j]) ** 2
        norm = np.sqrt(norm / (3 * n))
        if norm_old >= 0.0:
            rate = norm / norm_old
        if rate >= 0.0 and (rate >= 1.0 or rate ** (NEWTON_MAXITER - it) / (1.0 - rate) * norm > tol):
            break
        if not np.isfinite(norm):
            break
        for j in range(n):
            W[0, j] += fr[j]
            W[1, j] += fc[j].real
            W[2, j] += fc[j].imag
        for i in range(3):
            for j in range(n):
                Z[i, j] = T[i, 0] * W[0, j] + T[i, 1] * W[1, j] + T[i, 2] * W[2, j]
        if norm == 0.0 or (rate >= 0.0 and rate / (1.0 - rate) * norm < tol):
            converged = True
            break
        norm_old = norm
    return converged, iterations, rate, evals


@register_jitable
def radau5(args, x0, t_out, rtol, atol, max_step, max_steps, tableau, deadline, report):
    """Integrate the model ``args`` with Radau IIA (order 5) and sample it on ``t_out``.

    Parameters and returns as :func:`dopri5`, with ``tableau`` the arrays of
    ``lrctl.tableau.RADAU5``; ``counts`` includes the Jacobians and LU factorizations.
    """
    _C, _E, MU, _T, _TI, _P = tableau
    n = x0.size
    n_out = t_out.size
    x_out = np.full((n_out, n), np.nan)
    x = x0.copy()
    t = t_out[0]
    t_end = t_out[n_out - 1]
    x_out[0] = x
    f = np.empty(n)
    code = rhs(t, x, args, f)
    evals = 1
    status = _accepted_status(x, f, code)
    if status != STATUS_OK:
        return x_out, status, t, np.array([0.0, 0.0, evals, 0.0, 0.0])

    J = np.empty((n, n))
    xp = np.empty(n)
    fp = np.empty(n)
    _jacobian(args, t, x, f, J, xp, fp)
    evals += n
    jacobians = 1
    current_jac = True
    lu_r = np.empty((n, n))
    lu_c = np.empty((n, n), dtype=np.complex128)
    piv_r = np.empty(n, dtype=np.int64)
    piv_c = np.empty(n, dtype=np.int64)
    have_lu = False
    h_lu = 0.0
    factorizations = 0

    Z0 = np.empty((3, n))
    Z = np.empty((3, n))
    W = np.empty((3, n))
    F = np.empty((3, n))
    xs = np.empty(n)
    fr = np.empty(n)
    fc = np.empty(n, dtype=np.complex128)
    scale = np.empty(n)
    x_new = np.empty(n)
    f_new = np.empty(n)
    err_vec = np.empty(n)
    ze = np.empty(n)
    # The previous step's collocation polynomial predicts the next step's stages.
    Q = np.zeros((n, 3))
    x_prev = np.empty(n)
    t_prev = t
    h_prev = 0.0
    have_poly = False

    newton_tol = max(10 * 2.220446049250313e-16 / rtol, min(0.03, rtol ** 0.5))
    h_abs = min(_initial_step(x, f, rtol, atol), max_step)
    h_abs_old = -1.0
    err_old = -1.0
    accepted = 0
    rejected = 0
    j_out = 1
    while t < t_end:
        if h_abs > max_step:
            h = max_step
            h_old = -1.0
            e_old = -1.0
        else:
            h = h_abs
            h_old = h_abs_old
            e_old = err_old
        step_rejected = False
        t_new = t
        n_iter = 0
        rate = -1.0
        err = 0.0
        safety = 0.9
        while True:
            status = _attempt_status(accepted + rejected, max_steps, h, t, t_end, deadline, report)
            if status != STATUS_OK:
                break
            t_new = min(t + h, t_end)
            h = t_new - t
            for i in range(3):
                if have_poly:
                    radau5_sample(x_prev, Q, (t + _C[i] * h - t_prev) / h_prev, Z0[i])
                    for j in range(n):
                        Z0[i, j] -= x[j]
                else:
                    for j in range(n):
                        Z0[i, j] = 0.0
            for j in range(n):
                scale[j] = atol[j] + rtol * abs(x[j])
            converged = False
            while not converged:
                # The last step, shortened to end at t_end, needs its own matrices (h = t_new - t
                # differs from the proposed step by rounding otherwise, which does not matter).
                if not have_lu or abs(h - h_lu) > 1e-8 * h_lu:
                    _factor_newton_matrices(J, h, MU, lu_r, piv_r, lu_c, piv_c)
                    factorizations += 1
                    have_lu = True
                    h_lu = h
                converged, n_iter, rate, ev = radau5_newton(
                    args, t, x, h, Z0, Z, scale, newton_tol, lu_r, piv_r, lu_c, piv_c, tableau,
                    W, F, xs, fr, fc)
                evals += ev
                if not converged:
                    if current_jac:
                        break
                    _jacobian(args, t, x, f, J, xp, fp)
                    evals += n
                    jacobians += 1
                    current_jac = True
                    have_lu = False
            if not converged:
                rejected += 1
                h *= 0.5
                have_lu = False
                continue
            for j in range(n):
                x_new[j] = x[j] + Z[2, j]
                ze[j] = (Z[0, j] * _E[0] + Z[1, j] * _E[1] + Z[2, j] * _E[2]) / h
                err_vec[j] = f[j] + ze[j]
                scale[j] = atol[j] + rtol * max(abs(x[j]), abs(x_new[j]))
            _lu_solve(lu_r, piv_r, err_vec)
            err = _rms_scaled(err_vec, scale)
            safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
            if step_rejected and err > 1.0:
                # The improved estimate of Hairer & Wanner for stiff components.
                for j in range(n):
                    xs[j] = x[j] + err_vec[j]
                rhs(t, xs, args, fp)
                evals += 1
                for j in range(n):
                    err_vec[j] = fp[j] + ze[j]
                _lu_solve(lu_r, piv_r, err_vec)
                err = _rms_scaled(err_vec, scale)
            if not np.isfinite(err) or err > 1.0:
                rejected += 1
                if np.isfinite(err):
                    h *= max(0.2, safety * radau5_factor(h, h_old, err, e_old))
                else:
                    h *= 0.2
                have_lu = False
                step_rejected = True
                continue
            break
        if status != STATUS_OK:
            break

        recompute_jac = n_iter > 2 and rate > 1e-3
        factor = min(10.0, safety * radau5_factor(h, h_old, err, e_old))
        if not recompute_jac and factor < 1.2:
            factor = 1.0
        else:
            have_lu = False
        code = rhs(t_new, x_new, args, f_new)
        evals += 1
        radau5_polynomial(Z, _P, Q)
        while j_out < n_out and t_out[j_out] <= t_new:
            radau5_sample(x, Q, (t_out[j_out] - t) / h, x_out[j_out])
            j_out += 1
        x_prev[:] = x
        t_prev = t
        h_prev = h
        have_poly = True
        t = t_new
        x[:] = x_new
        f[:] = f_new
        accepted += 1
        status = _accepted_status(x, f, code)
        if status != STATUS_OK:
            break
        if recompute_jac:
            _jacobian(args, t, x, f, J, xp, fp)
            evals += n
            jacobians += 1
            current_jac = True
        else:
            current_jac = False
        h_abs_old = h_abs
        err_old = err
        h_abs = h * factor
    if status != STATUS_OK:
        _fail_after(x_out, j_out)
    return x_out, status, t, np.array([float(accepted), float(rejected), float(evals),
                                       float(jacobians), float(factorizations)])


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
    """Run ``solver`` (:func:`radau5`, :func:`dopri5` or a compiled one) on the model ``args``.

    Parameters
    ----------
    solver : callable
        One of the solver loops, plain (a Python model) or compiled (``numba.njit`` of it,
        for a registered NamedTuple model).
    args, x0, t_out, rtol, max_step, max_steps
        As :func:`dopri5`.
    atol : float or ndarray (n,)
        Absolute tolerance, one for every state or one per state.
    tableau : ButcherTableau
    max_wall_s : float, optional
        Wall-clock budget [s]; a run that exceeds it stops with :data:`STATUS_BUDGET`
        (checked every :data:`CHECK_EVERY` step attempts).
    progress : callable, optional
        ``progress(t, t_final)``, called every :data:`CHECK_EVERY` step attempts.

    Returns
    -------
    Solution
    """
    x0 = np.ascontiguousarray(x0, dtype=float)
    atol = np.ascontiguousarray(np.broadcast_to(np.asarray(atol, dtype=float), x0.shape))
    arrays = tableau.arrays()
    if hasattr(solver, "py_func"):  # compiled: compile (or load from numba's cache) before the clock starts
        solver(args, x0, t_out[:1], rtol, atol, max_step, max_steps, arrays, np.inf, False)
    _PROGRESS.callback = progress
    try:
        start = time.perf_counter()
        deadline = np.inf if max_wall_s is None else start + float(max_wall_s)
        x_out, status, t_stop, counts = solver(args, x0, t_out, rtol, atol, max_step, max_steps,
                                               arrays, deadline, progress is not None)
        elapsed = time.perf_counter() - start
    finally:
        _PROGRESS.callback = None
    return Solution(x=x_out, status=int(status), t_stop=float(t_stop), elapsed_s=elapsed,
                    counts={name: int(c) for name, c in zip(COUNT_NAMES, counts)})
