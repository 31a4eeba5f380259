"""Implicit Radau IIA of order 5, a port of ``scipy.integrate.Radau`` with RADAU5's Newton logic.

Hairer & Wanner, *Solving Ordinary Differential Equations II*, IV.8, and their Fortran code
RADAU5: simplified Newton iterations on the collocation system (:func:`radau5_newton`) with a
forward-difference Jacobian reused across steps, the third-order embedded error estimate
and Gustafsson's predictive step-size controller (:func:`radau5_factor`), and the cubic
collocation polynomial as dense output (:func:`radau5_polynomial`, :func:`radau5_sample`).
The tableau and its transformed form are :data:`lrctl.tableau.RADAU5`. Generic in the model
(see :mod:`lrctl.integrator`); lrctl compiles it for the EHGO loop.
"""

from __future__ import annotations

import numpy as np
from .jit import register_jitable

from .integrator import (STATUS_OK, accepted_status, all_finite, attempt_status, fail_after, initial_step, rhs,
                         rms_scaled)

#: Newton iterations per step (RADAU5's ``NIT``).
NEWTON_MAXITER = 7
#: Contraction below which the Jacobian is kept for the next step (RADAU5's ``THET``).
NEWTON_THET = 1e-3
#: Largest first ratio of Newton increments taken as transient growth (see radau5_newton).
NEWTON_FIRST_RATIO_MAX = 1e3
UROUND = 2.220446049250313e-16
#: Relative size of the forward-difference perturbations of the Jacobian (sqrt of machine eps).
JACOBIAN_STEP = 2.0 ** -26


@register_jitable
def _pivot_size(v):
    """What partial pivoting compares: ``|v|`` for a real entry, ``|v|^2`` for a complex one
    (the same order as ``|v|`` but for entries within rounding of each other, and without
    ``hypot``, 3-4 % of the integration's samples in ``perf``)."""
    if isinstance(v, complex):
        return v.real * v.real + v.imag * v.imag
    return abs(v)


@register_jitable
def _lu_factor(a, piv):
    """In-place LU factorization with partial pivoting (LAPACK ``getrf`` layout)."""
    n = a.shape[0]
    for k in range(n):
        p = k
        big = _pivot_size(a[k, k])
        for i in range(k + 1, n):
            size = _pivot_size(a[i, k])
            if size > big:
                big = size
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
def _lu_solve_pair(a_r, piv_r, b_r, a_c, piv_c, b_c):
    """:func:`_lu_solve` of a real and a complex system of the same size at once.

    Each system sees exactly the operations of :func:`_lu_solve` in the same order (the
    results are the same bits); interleaving them lets the processor overlap the two
    chains of dependent subtractions that bound each solve's time.
    """
    n = a_r.shape[0]
    for k in range(n):
        p = piv_r[k]
        if p != k:
            b_r[k], b_r[p] = b_r[p], b_r[k]
        p = piv_c[k]
        if p != k:
            b_c[k], b_c[p] = b_c[p], b_c[k]
    for i in range(n):
        s_r = b_r[i]
        s_c = b_c[i]
        for j in range(i):
            s_r -= a_r[i, j] * b_r[j]
            s_c -= a_c[i, j] * b_c[j]
        b_r[i] = s_r
        b_c[i] = s_c
    for i in range(n - 1, -1, -1):
        s_r = b_r[i]
        s_c = b_c[i]
        for j in range(i + 1, n):
            s_r -= a_r[i, j] * b_r[j]
            s_c -= a_c[i, j] * b_c[j]
        b_r[i] = s_r / a_r[i, i]
        b_c[i] = s_c / a_c[i, i]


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
def radau5_sample(x, Q, s, out, row):
    """Dense output ``x(t + s h)`` of a Radau step whose polynomial is ``Q``, into row
    ``row`` of ``out`` (a row index rather than a view ``out[row]``: numba reference-counts
    each view, and the loop samples 5 001 output times and 3 stages a step)."""
    for j in range(x.size):
        out[row, j] = x[j] + s * (Q[j, 0] + s * (Q[j, 1] + s * Q[j, 2]))


@register_jitable
def radau5_newton(args, t, x, h, Z0, Z, scale, fnewt, faccon, lu_r, piv_r, lu_c, piv_c, tableau,
                  W, F, xs, fr, fc):
    """Simplified Newton iterations on the collocation system, from the guess ``Z0``.

    The convergence and divergence tests are those of Hairer & Wanner's RADAU5 (*Solving
    ODEs II*, IV.8, and the Fortran code's ``THET``/``FNEWT`` logic), with one change for
    non-normal iterations:

    * The contraction ``theta`` is the ratio of successive increment norms at the second
      iteration and the geometric mean of the last two ratios after it, an estimate of
      the asymptotic rate (the spectral radius of the iteration matrix) rather than of one
      step's amplification.
    * Converged when ``faccon * |dZ| <= fnewt`` with ``faccon = theta / (1 - theta)``;
      ``faccon`` is carried across steps (``faccon^0.8`` of the last step's at the first
      iteration), so a step in a region where the iteration contracted fast may converge
      on its first iteration.
    * Diverging when ``theta >= 0.99``, or when the predicted norm after the remaining
      iterations (``faccon |dZ| theta^(k_max - 1 - k)``) exceeds ``fnewt``; the step is then
      shortened by RADAU5's factor ``0.8 q^(-1/(4 + k_max - 1 - k))`` with
      ``q = min(20, predicted / fnewt)`` (0.5 for ``theta >= 0.99``).
    * Not diverging when only the *first* ratio exceeds 0.99 (but stays below
      :data:`NEWTON_FIRST_RATIO_MAX`): for a non-normal iteration matrix M,
      ``|M dZ| / |dZ|`` can exceed 1 although ``|M^k| -> 0``, so one growth is transient,
      and the next ratio (through the geometric mean) decides. That iteration is never
      taken as converged. On the EHGO loop in its raw estimates (entries of the Jacobian
      ~ 1/eps^3, eigenvalues ~ -1/eps) the increments measured 1.2e-3, 2.3e-3, 2.2e-6,
      1.3e-6 in a step that plain RADAU5 (and scipy's Radau) reject; in the scaled error
      coordinates lrctl integrates it changes the counts by under 1 %.

    ``Z[i]`` is the increment ``x(t + C[i] h) - x``; on success it holds the solution.
    ``Z0`` is left as it is, for the retry.

    Returns
    -------
    converged : bool
    iterations : int
    theta : float
        The contraction estimate (``NEWTON_THET`` if the first iteration converged).
    faccon : float
        ``theta / (1 - theta)``, to carry to the next step.
    step_factor : float
        When not converged: by how much to shorten the step.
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
    faccon = max(faccon, UROUND) ** 0.8
    theta = NEWTON_THET
    dynold = 1.0
    thqold = 1.0
    evals = 0
    for newt in range(1, NEWTON_MAXITER + 1):
        finite = True
        for i in range(3):
            for j in range(n):
                xs[j] = x[j] + Z[i, j]
            rhs(t + _C[i] * h, xs, args, F[i])
            evals += 1
            finite = finite and all_finite(F[i])
        if not finite:
            return False, newt, theta, faccon, 0.5, evals
        for j in range(n):
            fr[j] = TI[0, 0] * F[0, j] + TI[0, 1] * F[1, j] + TI[0, 2] * F[2, j] - m_real * W[0, j]
            fc[j] = (complex(TI[1, 0], TI[2, 0]) * F[0, j] + complex(TI[1, 1], TI[2, 1]) * F[1, j]
                     + complex(TI[1, 2], TI[2, 2]) * F[2, j] - m_complex * complex(W[1, j], W[2, j]))
        _lu_solve_pair(lu_r, piv_r, fr, lu_c, piv_c, fc)
        dyno = 0.0
        for j in range(n):
            dyno += (fr[j] / scale[j]) ** 2 + (fc[j].real / scale[j]) ** 2 + (fc[j].imag / scale[j]) ** 2
        dyno = np.sqrt(dyno / (3 * n))
        if not np.isfinite(dyno):
            return False, newt, theta, faccon, 0.5, evals
        transient = False
        if newt > 1:
            thq = dyno / dynold
            theta = thq if newt == 2 else np.sqrt(thq * thqold)
            thqold = thq
            if theta < 0.99:
                faccon = theta / (1.0 - theta)
                predicted = faccon * dyno * theta ** (NEWTON_MAXITER - 1 - newt) / fnewt
                if predicted >= 1.0:
                    q = max(1e-4, min(20.0, predicted))
                    return False, newt, theta, faccon, 0.8 * q ** (-1.0 / (4.0 + NEWTON_MAXITER - 1 - newt)), evals
            elif newt == 2 and thq < NEWTON_FIRST_RATIO_MAX:
                transient = True
            else:
                return False, newt, theta, faccon, 0.5, evals
        dynold = max(dyno, UROUND)
        for j in range(n):
            W[0, j] += fr[j]
            W[1, j] += fc[j].real
            W[2, j] += fc[j].imag
        for i in range(3):
            for j in range(n):
                Z[i, j] = T[i, 0] * W[0, j] + T[i, 1] * W[1, j] + T[i, 2] * W[2, j]
        if not transient and faccon * dyno <= fnewt:
            return True, newt, theta, faccon, 1.0, evals
    return False, NEWTON_MAXITER, theta, faccon, 0.5, evals


@register_jitable
def radau5(args, x0, t_out, rtol, atol, max_step, max_steps, tableau, deadline, report):
    """Integrate the model ``args`` with Radau IIA (order 5) and sample it on ``t_out``.

    Parameters and returns as :func:`dopri5`, with ``tableau`` the arrays of
    ``lrctl.tableau.RADAU5``; ``counts`` includes the Jacobians and LU factorizations.

    Step control is scipy's (the embedded error estimate of Hairer & Wanner, with their
    improved estimate after a rejection or at the first step, and Gustafsson's predictive
    controller). The Newton iterations are RADAU5's (see :func:`radau5_newton`), and so is
    what a failed one does: shorten the step by the factor it returns and refresh a stale
    Jacobian. Jacobian reuse after an accepted step is scipy's rule, measured cheaper here
    than RADAU5's (a Jacobian after every step with ``theta > NEWTON_THET``: 403 instead of
    236 Jacobians at eps = 1e-2): keep it when Newton took at most 2 iterations or
    ``theta <= NEWTON_THET``, and then also keep the step (and the LU factors) when the
    controller asks for less than 1.2 times it.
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
    status = accepted_status(x, f, code)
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

    fnewt = max(10 * UROUND / rtol, min(0.03, rtol ** 0.5))
    faccon = 1.0
    h_abs = min(initial_step(x, f, rtol, atol), max_step)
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
        step_rejected = accepted == 0  # RADAU5 also improves the first step's estimate
        t_new = t
        n_iter = 0
        theta = NEWTON_THET
        err = 0.0
        safety = 0.9
        while True:
            status = attempt_status(accepted + rejected, max_steps, h, t, t_end, deadline, report)
            if status != STATUS_OK:
                break
            t_new = min(t + h, t_end)
            h = t_new - t
            for i in range(3):
                if have_poly:
                    radau5_sample(x_prev, Q, (t + _C[i] * h - t_prev) / h_prev, Z0, i)
                    for j in range(n):
                        Z0[i, j] -= x[j]
                else:
                    for j in range(n):
                        Z0[i, j] = 0.0
            for j in range(n):
                scale[j] = atol[j] + rtol * abs(x[j])
            # The last step, shortened to end at t_end, needs its own matrices (h = t_new - t
            # differs from the proposed step by rounding otherwise, which does not matter).
            if not have_lu or abs(h - h_lu) > 1e-8 * h_lu:
                _factor_newton_matrices(J, h, MU, lu_r, piv_r, lu_c, piv_c)
                factorizations += 1
                have_lu = True
                h_lu = h
            converged, n_iter, theta, faccon, shorten, ev = radau5_newton(
                args, t, x, h, Z0, Z, scale, fnewt, faccon, lu_r, piv_r, lu_c, piv_c, tableau,
                W, F, xs, fr, fc)
            evals += ev
            if not converged:
                rejected += 1
                h *= shorten
                have_lu = False
                step_rejected = True
                if not current_jac:
                    _jacobian(args, t, x, f, J, xp, fp)
                    evals += n
                    jacobians += 1
                    current_jac = True
                continue
            for j in range(n):
                x_new[j] = x[j] + Z[2, j]
                ze[j] = (Z[0, j] * _E[0] + Z[1, j] * _E[1] + Z[2, j] * _E[2]) / h
                err_vec[j] = f[j] + ze[j]
                scale[j] = atol[j] + rtol * max(abs(x[j]), abs(x_new[j]))
            _lu_solve(lu_r, piv_r, err_vec)
            err = rms_scaled(err_vec, scale)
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
                err = rms_scaled(err_vec, scale)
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

        keep_jac = n_iter <= 2 or theta <= NEWTON_THET
        factor = min(10.0, safety * radau5_factor(h, h_old, err, e_old))
        if keep_jac and factor <= 1.2:
            factor = 1.0
        else:
            have_lu = False
        code = rhs(t_new, x_new, args, f_new)
        evals += 1
        radau5_polynomial(Z, _P, Q)
        while j_out < n_out and t_out[j_out] <= t_new:
            radau5_sample(x, Q, (t_out[j_out] - t) / h, x_out, j_out)
            j_out += 1
        x_prev[:] = x
        t_prev = t
        h_prev = h
        have_poly = True
        t = t_new
        x[:] = x_new
        f[:] = f_new
        accepted += 1
        status = accepted_status(x, f, code)
        if status != STATUS_OK:
            break
        if keep_jac:
            current_jac = False
        else:
            _jacobian(args, t, x, f, J, xp, fp)
            evals += n
            jacobians += 1
            current_jac = True
        h_abs_old = h_abs
        err_old = err
        h_abs = h * factor
    if status != STATUS_OK:
        fail_after(x_out, j_out)
    return x_out, status, t, np.array([float(accepted), float(rejected), float(evals),
                                       float(jacobians), float(factorizations)])


