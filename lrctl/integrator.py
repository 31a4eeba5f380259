"""Adaptive Dormand-Prince 5(4) integration with dense output and domain checks.

Why our own integrator: the EHGO makes the closed loop stiff-ish (observer poles at p/eps)
and its right-hand side is cheap, so per-step interpreter overhead dominates any Python-level
solver. This one is compiled with numba together with the right-hand side. Error control
keeps explicit steps inside the stability region as eps shrinks (the step size scales with
eps), so eps = 0.001 stays accurate; the 4th-order dense output (the coefficients of
``scipy.integrate.RK45``) gives the requested output grid without shortening steps.

:func:`integrate` is generic in its right-hand side (:func:`closed_loop_rhs`): compiled
(``lrctl.simulation.integrate_ehgo``) it runs the compiled EHGO loop, and called from
Python it runs as plain Python with a Python right-hand side, which the state-feedback
mode needs for its exact derivatives of beta^c.

After every accepted step the state is checked: all finite, ``|beta| < pi/2`` (state index
``beta_index``), and ``u1 > 0`` (the value the right-hand side returns).
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import register_jitable

STATUS_OK = 0
STATUS_NONFINITE = 1
STATUS_BETA = 2
STATUS_THRUST = 3
STATUS_STEP_UNDERFLOW = 4
STATUS_TOO_MANY_STEPS = 5

STATUS_TEXT = {
    STATUS_OK: "ok",
    STATUS_NONFINITE: "state became non-finite",
    STATUS_BETA: "|beta| reached pi/2 (carrier thrust horizontal)",
    STATUS_THRUST: "carrier thrust u1 <= 0",
    STATUS_STEP_UNDERFLOW: "integrator step size underflow (solver failure)",
    STATUS_TOO_MANY_STEPS: "integrator exceeded its step budget (solver failure)",
}

def _tableau():
    """Dormand-Prince 5(4) coefficients and the dense-output matrix of scipy's RK45."""
    C = np.array([0.0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1.0])
    A = np.array([
        [0.0, 0.0, 0.0, 0.0, 0.0],
        [1 / 5, 0.0, 0.0, 0.0, 0.0],
        [3 / 40, 9 / 40, 0.0, 0.0, 0.0],
        [44 / 45, -56 / 15, 32 / 9, 0.0, 0.0],
        [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729, 0.0],
        [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
    ])
    B = np.array([35 / 384, 0.0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
    E = np.array([-71 / 57600, 0.0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
    P = np.array([
        [1.0, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0.0, 0.0, 0.0, 0.0],
        [0.0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0.0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0.0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0.0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0.0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
    ])
    return C, A, B, E, P


def closed_loop_rhs(t, x, args, dx):
    """The right-hand side :func:`integrate` calls: ``args.rhs(t, x, dx) -> u1``.

    That is the plain-Python meaning; a compiled closed loop registers a numba overload of
    this function for its own ``args`` type (see ``lrctl.simulation``). Dispatching on the
    type of ``args``, rather than passing the right-hand side as an argument, keeps the
    compiled integrator cacheable on disk.
    """
    return args.rhs(t, x, dx)


#: Passed to :func:`integrate` as an argument: numba cannot cache a compiled function that
#: reads global arrays or builds arrays from nested literals.
DOPRI54 = _tableau()


@njit(cache=True)
def _all_finite(x):
    for v in x:
        if not np.isfinite(v):
            return False
    return True


@register_jitable
def integrate(args, x0, t_out, rtol, atol, max_step, max_steps, beta_index, tableau):
    """Integrate the closed loop ``args`` and sample it on ``t_out``.

    Parameters
    ----------
    args : object
        The closed loop: :func:`closed_loop_rhs` ``(t, x, args, dx) -> u1`` writes the
        derivative into ``dx`` and returns the carrier thrust at ``(t, x)`` (checked to
        be positive).
    x0 : ndarray
        State at ``t_out[0]``.
    t_out : ndarray
        Increasing output times.
    rtol, atol : float
        Tolerances of the mixed error norm ``atol + rtol |x|`` (RMS over states).
    max_step : float
        Largest step [s].
    max_steps : int
        Step budget; exceeding it is a solver failure.
    beta_index : int
        Index of beta in the state.
    tableau : tuple of ndarray
        :data:`DOPRI54`.

    Returns
    -------
    x_out : ndarray (len(t_out), len(x0))
        Samples; rows after a failure are NaN and must not be reported as results.
    status : int
        One of the ``STATUS_*`` codes.
    t_stop : float
        Time the integration reached.
    counts : ndarray (3,)
        Accepted steps, rejected steps, right-hand-side evaluations.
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
    u1 = closed_loop_rhs(t, x, args, k[0])
    evals = 1
    if not _all_finite(x) or not _all_finite(k[0]):
        return x_out, STATUS_NONFINITE, t, np.array([0.0, 0.0, evals])
    if abs(x[beta_index]) >= 0.5 * np.pi:
        return x_out, STATUS_BETA, t, np.array([0.0, 0.0, evals])
    if u1 <= 0.0:
        return x_out, STATUS_THRUST, t, np.array([0.0, 0.0, evals])

    # Initial step from the scale of the derivative (Hairer, Norsett & Wanner II.4).
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol + rtol * abs(x[i])
        d0 += (x[i] / sc) ** 2
        d1 += (k[0, i] / sc) ** 2
    d0 = np.sqrt(d0 / n)
    d1 = np.sqrt(d1 / n)
    h = 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1
    h = min(h, max_step, t_end - t)

    x_new = np.empty(n)
    xs = np.empty(n)
    q = np.empty(7)
    accepted = 0
    rejected = 0
    j_out = 1
    status = STATUS_OK
    while t < t_end:
        if accepted + rejected >= max_steps:
            status = STATUS_TOO_MANY_STEPS
            break
        if h < 1e-14 * max(1.0, abs(t)):
            status = STATUS_STEP_UNDERFLOW
            break
        h = min(h, t_end - t)
        for s in range(1, 6):
            for i in range(n):
                acc = 0.0
                for r in range(s):
                    acc += _A[s, r] * k[r, i]
                xs[i] = x[i] + h * acc
            closed_loop_rhs(t + _C[s] * h, xs, args, k[s])
        for i in range(n):
            acc = 0.0
            for r in range(6):
                acc += _B[r] * k[r, i]
            x_new[i] = x[i] + h * acc
        u1_new = closed_loop_rhs(t + h, x_new, args, k[6])
        evals += 6
        err = 0.0
        for i in range(n):
            e = 0.0
            for r in range(7):
                e += _E[r] * k[r, i]
            sc = atol + rtol * max(abs(x[i]), abs(x_new[i]))
            err += (h * e / sc) ** 2
        err = np.sqrt(err / n)
        if not np.isfinite(err) or err > 1.0:
            rejected += 1
            factor = 0.2 if not np.isfinite(err) else max(0.2, 0.9 * err ** -0.2)
            h *= factor
            continue
        # Dense output for every requested time inside (t, t + h].
        t_next = t + h
        while j_out < n_out and t_out[j_out] <= t_next:
            theta = (t_out[j_out] - t) / h
            for r in range(7):
                q[r] = h * theta * (_P[r, 0] + theta * (_P[r, 1] + theta * (_P[r, 2] + theta * _P[r, 3])))
            for i in range(n):
                acc = x[i]
                for r in range(7):
                    acc += k[r, i] * q[r]
                x_out[j_out, i] = acc
            j_out += 1
        t = t_next
        x[:] = x_new
        k[0] = k[6]
        accepted += 1
        if not _all_finite(x) or not _all_finite(k[0]):
            status = STATUS_NONFINITE
            break
        if abs(x[beta_index]) >= 0.5 * np.pi:
            status = STATUS_BETA
            break
        if u1_new <= 0.0:
            status = STATUS_THRUST
            break
        factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.2)
        h = min(h * factor, max_step)
    if status != STATUS_OK:
        # Samples past the failure time would be extrapolations: leave them NaN.
        for j in range(j_out, n_out):
            for i in range(n):
                x_out[j, i] = np.nan
    return x_out, status, t, np.array([float(accepted), float(rejected), float(evals)])
