"""The sampled-data loop as an embedded implementation runs it (``[implementation]``).

At every sample ``t_k = k T`` (``T = 1 / rate_hz``) the controller reads the measurements
(q1 and beta, with the ``[measurement]`` table's bias, noise and delay), computes the
controls (10) from the saturated estimates, and advances the EHGO by one period; the
controls are then held (zero-order hold) while the plant evolves continuously to
``t_{k+1}``.

The observer is discretized exactly, as embedded code would do it: each of its four
channels ``(e1^, e2^, sigma^)`` is ``z' = A z + b_y y + b_w w`` with
``A = [[-g1, 1, 0], [-g2, 0, 1], [-g3, 0, 0]]``, ``g_i = rho_i / eps^i``, the measurement
``y`` and the model input ``w`` (the model acceleration minus q_ddot^d, or u2/I_Q for beta)
held over the period, so ``z_{k+1} = Phi z_k + Gamma (y_k, w_k)`` with
``[Phi, Gamma] = expm([[A, B], [0, 0]] T)``. The exponential is taken in the balanced
coordinates ``diag(1, eps, eps^2) z``, where the matrix is ``A0 / eps`` with entries of
order ``T / eps`` (well conditioned for any eps). Its cost does not depend on eps.

With ``observer.carrier = "filter"`` the command filter (:mod:`lrctl.closed_loop`) is a
linear system driven by the held ``beta^c-hat``, discretized exactly the same way
(:func:`filter_step`); ``beta_f''`` at the sample is fed forward to ``u2`` and removed
from the carrier channel's held model input.

Between samples the plant (8 states, controls constant, the disturbances continuous in
time) is integrated by classical RK4 with steps of at most :data:`PLANT_STEP`; with the
controls held it is not stiff (its fastest mode is the carrier's), and the step error
is far below the loop's own (a test compares against the continuous loop as f_s grows).

Noise is drawn before the run, one row per sample (``Generator(PCG64(seed))``, standard
normal times ``std``), and read by the compiled loop as a table.
"""

from __future__ import annotations

import math
import time

import numpy as np
from .jit import njit, register_jitable

from typing import NamedTuple

from .closed_loop import (CARRIER_FILTER, DOMAIN_BETA, DOMAIN_OK, DOMAIN_TEXT, DOMAIN_THRUST,
                          filter_acceleration, observer_model, output_feedback, plant_derivative)
from .reference import reference_derivatives

#: Largest RK4 step of the plant between samples [s].
PLANT_STEP = 1e-3
#: Status of a state that is not finite (the others are the closed loop's domain codes).
NONFINITE = -1
STATUS_TEXT = {**DOMAIN_TEXT, NONFINITE: "non-finite state"}


class SampledRun(NamedTuple):
    """What :func:`simulate_sampled` returns (arrays at the logged samples)."""

    t: np.ndarray
    x: np.ndarray          # (n, 20 or 22): plant, the observer, the command filter
    u: np.ndarray          # (n, 4): applied u1, u2, u3 and beta^c-hat
    clipped: np.ndarray    # (n,): 1 where a rotor limit clipped the command
    rate_limited: np.ndarray  # (n,): 1 where a rotor's rate limit set its force
    acc: np.ndarray        # (n, 3): the true platform acceleration q2'
    ok: bool
    message: str
    t_stop: float
    saturated_s: float     # time with a rotor at a limit [s]
    rate_limited_s: float  # time with a rotor held by its rate limit [s]
    simulate_s: float
    counts: dict


def observer_step(rho, eps: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi (3x3), Gamma (3x2))`` of one observer channel over ``period`` (exact ZOH).

    Columns of Gamma: the held measurement y, then the held model input w.
    """
    from scipy.linalg import expm

    A0 = np.array([[-rho[0], 1.0, 0.0], [-rho[1], 0.0, 1.0], [-rho[2], 0.0, 0.0]])
    # Balanced coordinates zb = D^-1 z, D = diag(1, 1/eps, 1/eps^2): zb' = A0/eps zb + Bb (y, w).
    D = np.array([1.0, 1.0 / eps, 1.0 / eps**2])
    Bb = np.column_stack([np.asarray(rho[:3], float) / eps, [0.0, eps, 0.0]])
    M = np.zeros((5, 5))
    M[:3, :3] = A0 / eps * period
    M[:3, 3:] = Bb * period
    E = expm(M)
    return D[:, None] * E[:3, :3] / D[None, :], D[:, None] * E[:3, 3:]


def filter_step(omega: float, period: float) -> tuple[np.ndarray, np.ndarray]:
    """``(Phi (2x2), Gamma (2,))`` of the command filter ``(beta_f, beta_f')`` over ``period``
    with ``beta^c-hat`` held (exact ZOH). The paper's design (``omega = 0``) never reads it."""
    from scipy.linalg import expm

    M = np.zeros((3, 3))
    M[0, 1] = 1.0
    M[1, 0], M[1, 1], M[1, 2] = -omega**2, -2.0 * omega, omega**2
    E = expm(M * period)
    return E[:2, :2], E[:2, 2].copy()


@register_jitable
def _saturate(u1, u2, u3, lim, prev, period):
    """Rotor forces of ``(u1, u2, u3)``, clipped to the limits ``lim``
    (:meth:`Actuators.as_array`) and to ``prev +- thrust_rate_max * period`` around the
    forces ``prev`` applied at the previous sample (none before the first: NaN).

    Returns the applied ``(u1, u2, u3)``, whether a thrust limit clipped a rotor and whether
    a rate limit did (the one that set the applied force); ``prev`` becomes the applied forces.
    """
    d = lim[0]
    f = np.empty(4)
    f[0], f[1] = 0.5 * u1 - 0.5 * u2 / d, 0.5 * u1 + 0.5 * u2 / d
    f[2], f[3] = 0.5 * u3, 0.5 * u3
    clipped = rated = False
    for i in range(4):
        lo, hi = lim[1 + i], lim[5 + i]
        if not math.isnan(prev[i]):  # max/min with -inf/+inf (no rate limit) leave lo, hi as they are
            lo, hi = max(lo, prev[i] - lim[9 + i] * period), min(hi, prev[i] + lim[9 + i] * period)
        g = min(max(f[i], lo), hi)
        if g != f[i]:
            if (f[i] < lim[1 + i] and g == lim[1 + i]) or (f[i] > lim[5 + i] and g == lim[5 + i]):
                clipped = True
            else:
                rated = True
        f[i] = g
        prev[i] = g
    if not (clipped or rated):  # inactive limits leave the commands exactly as they were
        return u1, u2, u3, False, False
    return f[0] + f[1], d * (f[1] - f[0]), f[2] + f[3], clipped, rated


@register_jitable
def _controls(t, xh, meas, args, lim, prev, period):
    """Controls (10) from the estimates ``xh`` (12, then the command filter's 2) and the
    measured ``(x, y, alpha, beta)``, through the rotor limits ``lim`` when ``lim[0] > 0``
    (``prev``, ``period``: see :func:`_saturate`).

    Returns ``(u1 commanded, u1, u2, u3 applied, beta^c-hat, the carrier channel's
    reference (beta^c-hat or beta_f), clipped, rate limited, w (4), qd (3, 3))`` with ``w``
    the observer's model inputs of the four channels.
    """
    p, k, rho, eps, sat, force_mode, reference, terms, p_true, carrier, omega = args
    qd = reference_derivatives(t, reference)
    alpha = meas[2]
    alpha_dot_hat, tc0, tc1, tc2, u1c, u2, u3, beta_c = output_feedback(xh, 0, sat, alpha, qd[1, 2], (qd[2, 0], qd[2, 1], qd[2, 2]), k, p)
    beta_ref, f_dd = beta_c, 0.0
    if carrier == CARRIER_FILTER:
        beta_ref, f_dd = xh[12], filter_acceleration(beta_c, xh[12], xh[13], omega)
        u2 += p[3] * f_dd
    u1, clipped, rated = u1c, False, False
    if lim[0] > 0.0:
        u1, u2, u3, clipped, rated = _saturate(u1c, u2, u3, lim, prev, period)
    h0, h1, h2 = observer_model(force_mode, alpha, alpha_dot_hat, u1, u3, meas[3], tc0, tc1, tc2, p)
    w = np.empty(4)
    w[0], w[1], w[2] = h0 - qd[2, 0], h1 - qd[2, 1], h2 - qd[2, 2]
    w[3] = u2 / p[3] - f_dd
    return u1c, u1, u2, u3, beta_c, beta_ref, clipped, rated, w, qd


@njit(cache=True)
def run_sampled(args, x0, xh0, period, n, substeps, Phi, Gam, Phi_f, Gam_f, noise, bias, delay, log_every, lim):
    """Run ``n`` sample periods; log every ``log_every``-th sample (and the last).
    ``(Phi_f, Gam_f)``: the command filter's step (:func:`filter_step`), read only when
    ``xh0`` holds the filter's two states after the twelve estimates.

    Returns ``(t, X (m, 8 + xh0.size), U (m, 6): u1, u2, u3 applied, beta^c-hat, clipped (0/1),
    rate limited (0/1); acc (m, 3): true q2', status, t_stop, seconds saturated, seconds
    rate limited)``; rows after a divergence are not filled (the caller cuts them).
    """
    p, terms = args.p_true, args.terms  # the plant integrated: the true one
    m = n // log_every + 2
    T_log = np.full(m, np.nan)
    X_log = np.full((m, 8 + xh0.size), np.nan)
    U_log = np.full((m, 6), np.nan)
    A_log = np.full((m, 3), np.nan)
    x = x0.copy()
    xh = xh0.copy()
    hist = np.empty((delay + 1, 4))
    for i in range(delay + 1):
        hist[i, 0], hist[i, 1], hist[i, 2], hist[i, 3] = x[0], x[1], x[2], x[6]
    meas = np.empty(4)
    dx = np.empty(8)
    k1 = np.empty(8)
    k2 = np.empty(8)
    k3 = np.empty(8)
    k4 = np.empty(8)
    xs = np.empty(8)
    h = period / substeps
    row = 0
    status = DOMAIN_OK
    t = 0.0
    clipped_samples = rated_samples = 0
    prev = np.full(4, np.nan)  # the rotor forces of the previous sample
    for k in range(n + 1):
        t = k * period
        slot = k % (delay + 1)
        hist[slot, 0], hist[slot, 1], hist[slot, 2], hist[slot, 3] = x[0], x[1], x[2], x[6]
        old = (k - delay) % (delay + 1)
        for c in range(4):
            meas[c] = hist[old, c] + bias[c] + noise[min(k, n - 1), c]
        u1c, u1, u2, u3, beta_c, beta_ref, clipped, rated, w, qd = _controls(t, xh, meas, args, lim, prev, period)
        if clipped and k < n:
            clipped_samples += 1
        if rated and k < n:
            rated_samples += 1
        if k % log_every == 0 or k == n:
            plant_derivative(t, x, u1, u2, u3, p, terms, dx)
            T_log[row] = t
            X_log[row, :8] = x
            X_log[row, 8:] = xh
            U_log[row, 0], U_log[row, 1], U_log[row, 2], U_log[row, 3] = u1, u2, u3, beta_c
            U_log[row, 4] = 1.0 if clipped else 0.0
            U_log[row, 5] = 1.0 if rated else 0.0
            A_log[row, 0], A_log[row, 1], A_log[row, 2] = dx[3], dx[4], dx[5]
            row += 1
        if u1c <= 0.0:
            status = DOMAIN_THRUST
            break
        if k == n:
            break
        # The observer over [t_k, t_k+1]: channels (e1^, e2^, sigma^) of x, y, alpha, then beta.
        for j in range(4):
            if j < 3:
                i0, i1, i2, y = j, 3 + j, 6 + j, meas[j] - qd[0, j]
            else:
                i0, i1, i2, y = 9, 10, 11, meas[3] - beta_ref
            z0, z1, z2 = xh[i0], xh[i1], xh[i2]
            xh[i0] = Phi[0, 0] * z0 + Phi[0, 1] * z1 + Phi[0, 2] * z2 + Gam[0, 0] * y + Gam[0, 1] * w[j]
            xh[i1] = Phi[1, 0] * z0 + Phi[1, 1] * z1 + Phi[1, 2] * z2 + Gam[1, 0] * y + Gam[1, 1] * w[j]
            xh[i2] = Phi[2, 0] * z0 + Phi[2, 1] * z1 + Phi[2, 2] * z2 + Gam[2, 0] * y + Gam[2, 1] * w[j]
        if xh.size > 12:  # the command filter over [t_k, t_k+1], beta^c-hat held
            f0, f1 = xh[12], xh[13]
            xh[12] = Phi_f[0, 0] * f0 + Phi_f[0, 1] * f1 + Gam_f[0] * beta_c
            xh[13] = Phi_f[1, 0] * f0 + Phi_f[1, 1] * f1 + Gam_f[1] * beta_c
        # The plant over [t_k, t_k+1] with the controls held (RK4).
        for s in range(substeps):
            ts = t + s * h
            plant_derivative(ts, x, u1, u2, u3, p, terms, k1)
            for i in range(8):
                xs[i] = x[i] + 0.5 * h * k1[i]
            plant_derivative(ts + 0.5 * h, xs, u1, u2, u3, p, terms, k2)
            for i in range(8):
                xs[i] = x[i] + 0.5 * h * k2[i]
            plant_derivative(ts + 0.5 * h, xs, u1, u2, u3, p, terms, k3)
            for i in range(8):
                xs[i] = x[i] + h * k3[i]
            plant_derivative(ts + h, xs, u1, u2, u3, p, terms, k4)
            for i in range(8):
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        finite = True
        for i in range(8):
            finite = finite and math.isfinite(x[i])
        for i in range(xh.size):
            finite = finite and math.isfinite(xh[i])
        if not finite:
            status = NONFINITE
            t = (k + 1) * period
            break
        if abs(x[6]) >= 0.5 * np.pi:
            status = DOMAIN_BETA
            t = (k + 1) * period
            break
    return (T_log[:row], X_log[:row], U_log[:row], A_log[:row], status, t, clipped_samples * period,
            rated_samples * period)


def noise_table(measurement, n: int) -> np.ndarray:
    """``(n, 4)`` noise samples of the run: ``Generator(PCG64(seed))`` standard normals times std."""
    if measurement is None:
        return np.zeros((max(n, 1), 4))
    rng = np.random.Generator(np.random.PCG64(measurement.seed))
    return rng.standard_normal((max(n, 1), 4)) * np.asarray(measurement.std)


def sample_grid(scenario) -> tuple[float, int, int, int]:
    """``(period, samples, plant substeps, log every)`` of the run."""
    rate = scenario.implementation.rate_hz
    period = 1.0 / rate
    n = max(1, int(round(scenario.simulation.t_final * rate)))
    substeps = max(1, math.ceil(period / PLANT_STEP - 1e-9))
    log_every = max(1, int(round(scenario.simulation.output_dt * rate)))
    return period, n, substeps, log_every


def simulate_sampled(scenario, args, x0) -> SampledRun:
    """Run the sampled-data loop of ``scenario``; ``args`` and ``x0`` as for the EHGO loop
    (:func:`lrctl.closed_loop.ehgo_args`, :func:`lrctl.closed_loop.initial_state`)."""
    period, n, substeps, log_every = sample_grid(scenario)
    meas = scenario.measurement
    Phi, Gam = observer_step(args.rho, float(args.eps), period)
    Phi_f, Gam_f = filter_step(float(args.omega), period)
    noise = noise_table(meas, n)
    bias = np.zeros(4) if meas is None else np.asarray(meas.bias, float)
    delay = 0 if meas is None else int(round(meas.delay / period))
    lim = np.zeros(13) if scenario.actuators is None else scenario.actuators.as_array()
    x0 = np.asarray(x0, float)
    call = (args, x0[:8].copy(), x0[8:].copy(), period, n, substeps, Phi, Gam, Phi_f, Gam_f, noise, bias, delay,
            log_every, lim)
    run_sampled(*call[:4], 1, *call[5:12], 0, 1, lim)  # compile or load the cache off the clock
    start = time.perf_counter()
    t, x, u, acc, status, t_stop, saturated_s, rate_limited_s = run_sampled(*call)
    seconds = time.perf_counter() - start
    if status == DOMAIN_OK:
        message = f"reached t = {t_stop:.6g} s"
    else:
        message = f"diverged at t = {t_stop:.6g} s: {STATUS_TEXT[int(status)]}"
    steps = int(round(t_stop / period))
    return SampledRun(t=t, x=x, u=u[:, :4], clipped=u[:, 4], rate_limited=u[:, 5], acc=acc, ok=status == DOMAIN_OK,
                      message=message, t_stop=float(t_stop), saturated_s=float(saturated_s),
                      rate_limited_s=float(rate_limited_s), simulate_s=seconds,
                      counts={"samples": steps, "plant_steps": steps * substeps})
