"""Explicit Dormand-Prince 5(4) with the error norm and quartic dense output of scipy's ``RK45``.

The solver loop :func:`dopri5`, its step-size controller :func:`dopri5_factor` and its
dense output :func:`dopri5_sample`; the tableau is :data:`lrctl.tableau.DOPRI5`. Generic in
the model it integrates (see :mod:`lrctl.integrator` for the contract): lrctl runs it as
plain Python on the state-feedback loops, whose right-hand side is Python on Taylor jets.
"""

from __future__ import annotations

import numpy as np
from .jit import register_jitable

from .integrator import (STATUS_OK, accepted_status, all_finite, attempt_status, fail_after, initial_step, rhs,
                         rms_scaled)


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
    status = accepted_status(x, k[0], code)
    if status != STATUS_OK:
        return x_out, status, t, np.array([0.0, 0.0, evals, 0.0, 0.0])
    h = min(initial_step(x, k[0], rtol, atol), max_step, t_end - t)

    x_new = np.empty(n)
    xs = np.empty(n)
    accepted = 0
    rejected = 0
    j_out = 1
    while t < t_end:
        status = attempt_status(accepted + rejected, max_steps, h, t, t_end, deadline, report)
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
        status = accepted_status(x, k[0], code)
        if status != STATUS_OK:
            break
        h = min(h * dopri5_factor(err), max_step)
    if status != STATUS_OK:
        fail_after(x_out, j_out)
    return x_out, status, t, np.array([float(accepted), float(rejected), float(evals), 0.0, 0.0])


