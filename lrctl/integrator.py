"""Adaptive integrators with dense output and domain checks: Radau IIA and Dormand-Prince.

Why our own integrators: the right-hand sides are cheap, so per-step interpreter overhead
dominates any Python-level solver. Both are compiled with numba together with the
right-hand side, and both sample the requested output grid by dense output without
shortening steps.

:func:`integrate_radau5` (the EHGO loop, eps >= ``lrctl.simulation.RADAU_MIN_EPS``)
    Implicit Radau IIA of order 5, a port of ``scipy.integrate.Radau`` (Hairer & Wanner,
    *Solving ODEs II*, IV.8): simplified Newton iterations on the collocation system with
    a forward-difference Jacobian that is reused across steps, the third-order embedded
    error estimate and the cubic collocation polynomial as dense output. Why implicit
    (measured on the default scenario): an explicit Dormand-Prince integration of the
    EHGO loop is held to steps of about eps / 8 by the error of the carrier-observer
    estimates, although the loop's Jacobian has no eigenvalue beyond about 1.25 / eps;
    Radau's steps are about eps, and being L-stable it stays stable at any eps. The likely
    cause: the EHGO multiplies the output error by ``rho3 / eps^3`` (1e6 at eps = 0.01)
    and the carrier observer's output error contains ``beta^c`` of the platform
    estimates, so the right-hand side has a very large curvature, which enters an
    explicit method's local error but not the collocation solution's.
:func:`integrate_dopri5` (the state-feedback modes, and the EHGO loop at smaller eps)
    Explicit Dormand-Prince 5(4) with the coefficients, error norm and 4th-order dense
    output of ``scipy.integrate.RK45``. The state-feedback loops have no observer and are
    not stiff, so an explicit method needs no Jacobian of their (Python, on Taylor jets)
    right-hand side. Below ``RADAU_MIN_EPS`` it beats Radau on the EHGO loop too.

Both are generic in their right-hand side (:func:`closed_loop_rhs`): compiled
(``lrctl.simulation.integrate_ehgo_*``) they run the compiled EHGO loop, and called from
Python as plain Python with a Python right-hand side.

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

#: Entries of the ``counts`` array both integrators return.
COUNT_NAMES = ("accepted_steps", "rejected_steps", "rhs_evaluations", "jacobian_evaluations",
               "lu_factorizations")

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


def _radau_tableau():
    """Radau IIA (order 5) in the transformed form of ``scipy.integrate.Radau``.

    ``C`` are the nodes, ``E`` the embedded error weights, ``T``/``TI`` diagonalize the
    Runge-Kutta matrix (one real eigenvalue ``MU[0]`` and the pair ``MU[1] +- i MU[2]``)
    and ``P`` gives the collocation polynomial for the dense output.
    """
    s6 = 6 ** 0.5
    C = np.array([(4 - s6) / 10, (4 + s6) / 10, 1.0])
    E = np.array([-13 - 7 * s6, -13 + 7 * s6, -1.0]) / 3
    mu_real = 3 + 3 ** (2 / 3) - 3 ** (1 / 3)
    mu_complex = 3 + 0.5 * (3 ** (1 / 3) - 3 ** (2 / 3)) - 0.5j * (3 ** (5 / 6) + 3 ** (7 / 6))
    MU = np.array([mu_real, mu_complex.real, mu_complex.imag])
    T = np.array([
        [0.09443876248897524, -0.14125529502095421, 0.03002919410514742],
        [0.25021312296533332, 0.20412935229379994, -0.38294211275726192],
        [1.0, 1.0, 0.0]])
    TI = np.array([
        [4.17871859155190428, 0.32768282076106237, 0.52337644549944951],
        [-4.17871859155190428, -0.32768282076106237, 0.47662355450055044],
        [0.50287263494578682, -2.57192694985560522, 0.59603920482822492]])
    P = np.array([
        [13 / 3 + 7 * s6 / 3, -23 / 3 - 22 * s6 / 3, 10 / 3 + 5 * s6],
        [13 / 3 - 7 * s6 / 3, -23 / 3 + 22 * s6 / 3, 10 / 3 - 5 * s6],
        [1 / 3, -8 / 3, 10 / 3]])
    return C, E, MU, T, TI, P


def closed_loop_rhs(t, x, args, dx):
    """The right-hand side the integrators call: ``args.rhs(t, x, dx) -> u1``.

    That is the plain-Python meaning; a compiled closed loop registers a numba overload of
    this function for its own ``args`` type (see ``lrctl.simulation``). Dispatching on the
    type of ``args``, rather than passing the right-hand side as an argument, keeps the
    compiled integrators cacheable on disk.
    """
    return args.rhs(t, x, dx)


# Passed to the integrators as arguments: numba cannot cache a compiled function that
# reads global arrays or builds arrays from nested literals.
#: Tableau of :func:`integrate_dopri5`.
DOPRI54 = _tableau()
#: Tableau of :func:`integrate_radau5`.
RADAU5 = _radau_tableau()

NEWTON_MAXITER = 6
#: Relative size of the forward-difference perturbations of the Jacobian (sqrt of machine eps).
JACOBIAN_STEP = 2.0 ** -26


@njit(cache=True)
def _all_finite(x):
    for v in x:
        if not np.isfinite(v):
            return False
    return True


@register_jitable
def _domain_status(x, dx, u1, beta_index):
    """The status of an accepted state ``x`` with derivative ``dx`` and thrust ``u1``."""
    if not _all_finite(x) or not _all_finite(dx):
        return STATUS_NONFINITE
    if abs(x[beta_index]) >= 0.5 * np.pi:
        return STATUS_BETA
    if u1 <= 0.0:
        return STATUS_THRUST
    return STATUS_OK


@register_jitable
def _initial_step(x, dx, rtol, atol):
    """First step from the scale of the derivative (Hairer, Norsett & Wanner I, II.4)."""
    n = x.size
    d0 = 0.0
    d1 = 0.0
    for i in range(n):
        sc = atol + rtol * abs(x[i])
        d0 += (x[i] / sc) ** 2
        d1 += (dx[i] / sc) ** 2
    d0 = np.sqrt(d0 / n)
    d1 = np.sqrt(d1 / n)
    return 1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1


@register_jitable
def _attempt_status(attempts, max_steps, h, t):
    """Whether another step of size ``h`` at ``t`` may be tried: the budget and underflow."""
    if attempts >= max_steps:
        return STATUS_TOO_MANY_STEPS
    if h < 1e-14 * max(1.0, abs(t)):
        return STATUS_STEP_UNDERFLOW
    return STATUS_OK


@register_jitable
def _fail_after(x_out, j_out):
    """Samples past the failure time would be extrapolations: leave them NaN."""
    for j in range(j_out, x_out.shape[0]):
        for i in range(x_out.shape[1]):
            x_out[j, i] = np.nan


_RETURNS = """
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
        Step budget (accepted plus rejected); exceeding it is a solver failure.
    beta_index : int
        Index of beta in the state.
    tableau : tuple of ndarray
        :data:`{tableau}`.

    Returns
    -------
    x_out : ndarray (len(t_out), len(x0))
        Samples; rows after a failure are NaN and must not be reported as results.
    status : int
        One of the ``STATUS_*`` codes.
    t_stop : float
        Time the integration reached.
    counts : ndarray (5,)
        The entries of :data:`COUNT_NAMES`.
"""


@register_jitable
def integrate_dopri5(args, x0, t_out, rtol, atol, max_step, max_steps, beta_index, tableau):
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
    status = _domain_status(x, k[0], u1, beta_index)
    if status != STATUS_OK:
        return x_out, status, t, np.array([0.0, 0.0, evals, 0.0, 0.0])
    h = min(_initial_step(x, k[0], rtol, atol), max_step, t_end - t)

    x_new = np.empty(n)
    xs = np.empty(n)
    q = np.empty(7)
    accepted = 0
    rejected = 0
    j_out = 1
    while t < t_end:
        status = _attempt_status(accepted + rejected, max_steps, h, t)
        if status != STATUS_OK:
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
        status = _domain_status(x, k[0], u1_new, beta_index)
        if status != STATUS_OK:
            break
        factor = 10.0 if err == 0.0 else min(10.0, 0.9 * err ** -0.2)
        h = min(h * factor, max_step)
    if status != STATUS_OK:
        _fail_after(x_out, j_out)
    return x_out, status, t, np.array([float(accepted), float(rejected), float(evals), 0.0, 0.0])


integrate_dopri5.__doc__ = (
    "Integrate the closed loop ``args`` with Dormand-Prince 5(4) and sample it on ``t_out``.\n"
    + _RETURNS.format(tableau="DOPRI54"))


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
        closed_loop_rhs(t, xp, args, fp)
        for i in range(n):
            J[i, j] = (fp[i] - f[i]) / d


@register_jitable
def _rms_scaled(v, scale):
    acc = 0.0
    for i in range(v.size):
        acc += (v[i] / scale[i]) ** 2
    return np.sqrt(acc / v.size)


@register_jitable
def _predict_factor(h, h_old, err, err_old):
    """Step-size factor of Hairer & Wanner IV.8 (predictive control; ``*_old < 0``: none)."""
    if err == 0.0:
        return np.inf
    multiplier = 1.0
    if err_old > 0.0 and h_old > 0.0:
        multiplier = min(1.0, h / h_old * (err_old / err) ** 0.25)
    return multiplier * err ** -0.25


@register_jitable
def _newton(args, t, x, h, Z0, Z, scale, tol, lu_r, piv_r, lu_c, piv_c, tableau, W, F, xs, fr, fc):
    """Simplified Newton iterations on the collocation system, from the guess ``Z0``.

    ``Z[i]`` is the increment ``x(t + C[i] h) - x``; on success it holds the solution.
    ``Z0`` is left as it is, for a retry with a fresh Jacobian.
    Returns ``(converged, iterations, rate of convergence (< 0: unknown), evaluations)``.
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
            closed_loop_rhs(t + _C[i] * h, xs, args, F[i])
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
def integrate_radau5(args, x0, t_out, rtol, atol, max_step, max_steps, beta_index, tableau):
    _C, _E, MU, _T, _TI, _P = tableau
    n = x0.size
    n_out = t_out.size
    x_out = np.full((n_out, n), np.nan)
    x = x0.copy()
    t = t_out[0]
    t_end = t_out[n_out - 1]
    x_out[0] = x
    f = np.empty(n)
    u1 = closed_loop_rhs(t, x, args, f)
    evals = 1
    status = _domain_status(x, f, u1, beta_index)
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
            status = _attempt_status(accepted + rejected, max_steps, h, t)
            if status != STATUS_OK:
                break
            t_new = min(t + h, t_end)
            h = t_new - t
            for i in range(3):
                if have_poly:
                    s = (t + _C[i] * h - t_prev) / h_prev
                    for j in range(n):
                        Z0[i, j] = x_prev[j] + s * (Q[j, 0] + s * (Q[j, 1] + s * Q[j, 2])) - x[j]
                else:
                    for j in range(n):
                        Z0[i, j] = 0.0
            for j in range(n):
                scale[j] = atol + rtol * abs(x[j])
            converged = False
            while not converged:
                # The last step, shortened to end at t_end, needs its own matrices (h = t_new - t
                # differs from the proposed step by rounding otherwise, which does not matter).
                if not have_lu or abs(h - h_lu) > 1e-8 * h_lu:
                    for i in range(n):
                        for j in range(n):
                            lu_r[i, j] = -J[i, j]
                            lu_c[i, j] = -J[i, j]
                        lu_r[i, i] += MU[0] / h
                        lu_c[i, i] += complex(MU[1], MU[2]) / h
                    _lu_factor(lu_r, piv_r)
                    _lu_factor(lu_c, piv_c)
                    factorizations += 1
                    have_lu = True
                    h_lu = h
                converged, n_iter, rate, ev = _newton(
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
                scale[j] = atol + rtol * max(abs(x[j]), abs(x_new[j]))
            _lu_solve(lu_r, piv_r, err_vec)
            err = _rms_scaled(err_vec, scale)
            safety = 0.9 * (2 * NEWTON_MAXITER + 1) / (2 * NEWTON_MAXITER + n_iter)
            if step_rejected and err > 1.0:
                # The improved estimate of Hairer & Wanner for stiff components.
                for j in range(n):
                    xs[j] = x[j] + err_vec[j]
                closed_loop_rhs(t, xs, args, fp)
                evals += 1
                for j in range(n):
                    err_vec[j] = fp[j] + ze[j]
                _lu_solve(lu_r, piv_r, err_vec)
                err = _rms_scaled(err_vec, scale)
            if not np.isfinite(err) or err > 1.0:
                rejected += 1
                if np.isfinite(err):
                    h *= max(0.2, safety * _predict_factor(h, h_old, err, e_old))
                else:
                    h *= 0.2
                have_lu = False
                step_rejected = True
                continue
            break
        if status != STATUS_OK:
            break

        recompute_jac = n_iter > 2 and rate > 1e-3
        factor = min(10.0, safety * _predict_factor(h, h_old, err, e_old))
        if not recompute_jac and factor < 1.2:
            factor = 1.0
        else:
            have_lu = False
        u1 = closed_loop_rhs(t_new, x_new, args, f_new)
        evals += 1
        # Dense output: x(t + s h) = x + Q (s, s^2, s^3) with Q = Z^T P.
        for j in range(n):
            for m in range(3):
                Q[j, m] = Z[0, j] * _P[0, m] + Z[1, j] * _P[1, m] + Z[2, j] * _P[2, m]
        while j_out < n_out and t_out[j_out] <= t_new:
            s = (t_out[j_out] - t) / h
            for j in range(n):
                x_out[j_out, j] = x[j] + s * (Q[j, 0] + s * (Q[j, 1] + s * Q[j, 2]))
            j_out += 1
        x_prev[:] = x
        t_prev = t
        h_prev = h
        have_poly = True
        t = t_new
        x[:] = x_new
        f[:] = f_new
        accepted += 1
        status = _domain_status(x, f, u1, beta_index)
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


integrate_radau5.__doc__ = (
    "Integrate the closed loop ``args`` with Radau IIA (order 5) and sample it on ``t_out``.\n"
    + _RETURNS.format(tableau="RADAU5"))
