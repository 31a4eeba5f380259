"""Closed-loop simulation in three modes.

``ehgo``
    Output feedback of Theorem 1: the controls (10) use the saturated EHGO estimates; only
    q1 and beta are measured. State: plant (q1, q1_dot, beta, beta_dot) then the observer
    ``(e1^, e2^, sigma_q^, beta~1^, beta~2^, varsigma_beta^)`` (20 entries). Compiled and
    integrated by Radau IIA (:func:`lrctl.integrator.integrate_radau5`), or by
    Dormand-Prince for eps below :data:`RADAU_MIN_EPS` (:func:`ehgo_integrator`).
``state``
    The ideal of Lemma 1: true states and disturbances known, ``u2`` uses
    ``beta~ = (beta - beta^c, beta_dot - beta^c')`` and ``varsigma_beta = sigma_beta -
    beta^c''`` with the derivatives of ``beta^c(t, q1, q2)`` taken exactly along the true
    closed-loop vector field. They are computed with second-order Taylor jets
    (:mod:`lrctl.jets`) in two passes: (1) evaluate the closed loop once to get
    ``q2' = F(t, q1, q2, beta)``; (2) push jets ``q1 -> (q1, q2, q2')``,
    ``q2 -> (q2, q2', .)``, ``beta -> (beta, beta_dot, .)`` and the exact derivatives of
    q^d and sigma through ``F`` to get ``q2''`` (a first derivative needs first-order
    inputs only); (3) push ``q2 -> (q2, q2', q2'')`` through the command to get
    ``(beta^c, beta^c', beta^c'')``. No finite differences are involved.
``nominal``
    Feedback linearization on the true states with no disturbance estimate:
    ``sigma_q^ = 0`` in tau^c and ``varsigma_beta^ = 0`` in u2 (beta^c' is still exact).
    The baseline a reader compares against.

``state`` and ``nominal`` have no observer and are integrated by Dormand-Prince
(:func:`lrctl.integrator.integrate_dopri5`).

A run that leaves the domain stops at once and is returned with ``status = "diverged"``
and the reason; its samples after the failure time are NaN and the summary says so.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from numba import njit, types
from numba.extending import overload, register_jitable

from . import integrator
from .control import allocate, carrier_torque, commanded_force
from .jets import Jet
from .model import generalized_force, platform_acceleration
from .observer import observer_coefficients
from .reference import ReferenceTrajectory, disturbance_derivatives, reference_derivatives
from .scenario import Scenario

PLANT_STATES = ("x", "y", "alpha", "x_dot", "y_dot", "alpha_dot", "beta", "beta_dot")
ESTIMATE_STATES = (
    "e1_x_hat", "e1_y_hat", "e1_alpha_hat", "e2_x_hat", "e2_y_hat", "e2_alpha_hat",
    "sigma_x_hat", "sigma_y_hat", "sigma_alpha_hat", "beta1_hat", "beta2_hat", "varsigma_beta_hat",
)
BETA_INDEX = 6
#: Largest integrator step [s]; the reference and disturbances vary on a ~0.1 s scale.
MAX_STEP = 0.05
MAX_STEPS = 20_000_000
#: Smallest eps the EHGO loop is integrated with Radau at (see :func:`ehgo_integrator`).
#: Measured on the default scenario at its tolerances (10 s; seconds of integration,
#: Radau / DOPRI5): eps = 1e-3: 0.30 / 0.59; 7e-4: 1.3 / 0.99; 5e-4: 4.6 / 1.6;
#: 3e-4: 31 / 3.8; 1e-4: the step budget / 28.
RADAU_MIN_EPS = 8e-4
FORCE_APPLIED = 0
FORCE_COMMANDED = 1


# --------------------------------------------------------------------------- ehgo


@register_jitable
def _clip(x, sat, i):
    """Estimate ``i`` (observer state ``8 + i``) clipped to ``[-sat[i], sat[i]]``."""
    return min(max(x[8 + i], -sat[i]), sat[i])


@njit(cache=True)
def ehgo_closed_loop(t, x, args, dx):
    """Closed loop under output feedback (10) with the EHGO (9) (errata fixed).

    Writes ``dx`` and returns ``(u1, u2, u3, beta^c-hat)``.
    """
    p, k, rho, eps, sat, force_mode, starts, deltas, t0, table, terms = args
    qd = reference_derivatives(t, starts, deltas, t0, table)
    sig = disturbance_derivatives(t, terms, 0)
    alpha = x[2]
    # Estimates are saturated before they reach the control (and the observer's model).
    alpha_dot_hat = _clip(x, sat, 5) + qd[1, 2]
    tc0, tc1, tc2 = commanded_force(
        alpha, alpha_dot_hat, _clip(x, sat, 0), _clip(x, sat, 1), _clip(x, sat, 2),
        _clip(x, sat, 3), _clip(x, sat, 4), _clip(x, sat, 5), _clip(x, sat, 6), _clip(x, sat, 7),
        _clip(x, sat, 8), qd[2, 0], qd[2, 1], qd[2, 2], k[0], k[1], p)
    u1, u3, beta_c = allocate(tc0, tc1, tc2, alpha, p)
    u2 = carrier_torque(_clip(x, sat, 9), _clip(x, sat, 10), _clip(x, sat, 11), k[2], k[3], p[3])
    ta0, ta1, ta2 = generalized_force(u1, u3, x[6], alpha, p)
    a0, a1, a2 = platform_acceleration(alpha, x[5], ta0, ta1, ta2, p)
    dx[0], dx[1], dx[2] = x[3], x[4], x[5]
    dx[3], dx[4], dx[5] = a0 + sig[0, 0], a1 + sig[0, 1], a2 + sig[0, 2]
    dx[6] = x[7]
    dx[7] = u2 / p[3] + sig[0, 3]
    # The platform observer is fed the applied force (beta is measured) or the commanded one.
    if force_mode == FORCE_APPLIED:
        h0, h1, h2 = platform_acceleration(alpha, alpha_dot_hat, ta0, ta1, ta2, p)
    else:
        h0, h1, h2 = platform_acceleration(alpha, alpha_dot_hat, tc0, tc1, tc2, p)
    model = (h0, h1, h2)
    g1, g2, g3 = rho[0] / eps, rho[1] / eps**2, rho[2] / eps**3
    for j in range(3):
        y = (x[j] - qd[0, j]) - x[8 + j]
        dx[8 + j] = x[11 + j] + g1 * y
        # -q_ddot^d belongs here (eq. (8)); the paper's (9) drops it.
        dx[11 + j] = model[j] + x[14 + j] - qd[2, j] + g2 * y
        dx[14 + j] = g3 * y
    yb = (x[6] - beta_c) - x[17]
    dx[17] = x[18] + g1 * yb
    dx[18] = u2 / p[3] + x[19] + g2 * yb
    dx[19] = g3 * yb
    return u1, u2, u3, beta_c


@overload(integrator.closed_loop_rhs, jit_options={"cache": True})
def _ehgo_rhs(t, x, args, dx):
    """In compiled code, a tuple ``args`` is the EHGO loop of :func:`ehgo_args`."""
    if isinstance(args, types.BaseTuple):
        return lambda t, x, args, dx: ehgo_closed_loop(t, x, args, dx)[0]
    return None


@njit(cache=True)
def integrate_ehgo_radau5(args, x0, t_out, rtol, atol, max_step, max_steps, beta_index, tableau):
    """:func:`lrctl.integrator.integrate_radau5` compiled for the EHGO loop."""
    return integrator.integrate_radau5(args, x0, t_out, rtol, atol, max_step, max_steps, beta_index, tableau)


@njit(cache=True)
def integrate_ehgo_dopri5(args, x0, t_out, rtol, atol, max_step, max_steps, beta_index, tableau):
    """:func:`lrctl.integrator.integrate_dopri5` compiled for the EHGO loop (eps < RADAU_MIN_EPS)."""
    return integrator.integrate_dopri5(args, x0, t_out, rtol, atol, max_step, max_steps, beta_index, tableau)


def ehgo_integrator(eps: float):
    """``(name, compiled integrator, tableau)`` for the EHGO loop at observer parameter ``eps``.

    Radau from :data:`RADAU_MIN_EPS` up, Dormand-Prince below, where the explicit method is
    faster (measured): there Radau rejects a large share of its steps and re-evaluates its
    Jacobian every few steps, a sign of slow Newton convergence (likely because the frozen
    Jacobian misses the loop's curvature, which grows like 1/eps^3).
    """
    if eps >= RADAU_MIN_EPS:
        return "radau5", integrate_ehgo_radau5, integrator.RADAU5
    return "dopri5", integrate_ehgo_dopri5, integrator.DOPRI54


def ehgo_args(scenario: Scenario):
    """The tuple of arrays the compiled closed loop reads."""
    sc = scenario
    ref = ReferenceTrajectory(sc.reference)
    force_mode = FORCE_APPLIED if sc.observer.platform_force == "applied" else FORCE_COMMANDED
    starts, deltas, t0, table = ref.arrays
    return (
        sc.plant.as_array(),
        np.array([sc.gains.k1, sc.gains.k2, sc.gains.k3, sc.gains.k4]),
        observer_coefficients(sc.observer.poles),
        float(sc.observer.eps),
        sc.observer.saturation.as_array(),
        force_mode,
        starts, deltas, t0,
        # The control laws need q^d up to its 2nd derivative only.
        np.ascontiguousarray(table[:3]),
        sc.disturbance.as_array(),
    )


# --------------------------------------------------------------------------- state / nominal


class StateFeedback:
    """The ``state`` and ``nominal`` loops (plain Python, on jets).

    Every method takes one time ``t`` with a state vector, or an array of times with the
    states as rows of ``x`` (shape (8, n)): the arithmetic is elementwise, so logging a
    whole run costs one vectorized pass.
    """

    def __init__(self, scenario: Scenario, *, disturbance_known: bool):
        self.p = scenario.plant.as_array()
        g = scenario.gains
        self.k = (g.k1, g.k2, g.k3, g.k4)
        self.ref = ReferenceTrajectory(scenario.reference)
        self.terms = scenario.disturbance.as_array()
        self.known = disturbance_known

    def signals(self, t):
        """Derivatives of q^d, shape (6, 3[, n]), and of the true disturbances, (3, 4[, n])."""
        if np.ndim(t) == 0:
            return reference_derivatives(t, *self.ref.arrays), disturbance_derivatives(t, self.terms, 2)
        sig = np.stack([disturbance_derivatives(ti, self.terms, 2) for ti in t], axis=-1)
        return np.moveaxis(self.ref(t), 0, -1), sig

    def command(self, qd, sig, q1, q2, *, order):
        """``(u1, u3, beta^c)`` of the state-feedback law (6) with disturbance model ``sig``.

        ``q1``, ``q2`` are values (order 0) or jets carrying their time derivatives.
        """
        if order == 0:
            ref = [[qd[0, j], qd[1, j], qd[2, j]] for j in range(3)]
            s = [sig[0, j] for j in range(3)]
        else:
            ref = [[Jet(qd[i, j], qd[i + 1, j], qd[i + 2, j]) for i in range(3)] for j in range(3)]
            s = [Jet(sig[0, j], sig[1, j], sig[2, j]) for j in range(3)]
        e1 = [q1[j] - ref[j][0] for j in range(3)]
        e2 = [q2[j] - ref[j][1] for j in range(3)]
        tau = commanded_force(q1[2], q2[2], *e1, *e2, *s, ref[0][2], ref[1][2], ref[2][2],
                              self.k[0], self.k[1], self.p)
        return allocate(*tau, q1[2], self.p)

    def model(self, sig):
        """The disturbance the controller cancels: the true one, or none (``nominal``)."""
        return sig if self.known else np.zeros_like(sig)

    def acceleration(self, qd, sig, q1, q2, beta, *, order):
        """True ``q2' = M^{-1}(tau(u1, u3, beta) - C q2 - G) + sigma_q`` under the command."""
        u1, u3, _ = self.command(qd, self.model(sig), q1, q2, order=order)
        tau = generalized_force(u1, u3, beta, q1[2], self.p)
        acc = platform_acceleration(q1[2], q2[2], *tau, self.p)
        if order == 0:
            return [acc[j] + sig[0, j] for j in range(3)]
        return [acc[j] + Jet(sig[0, j], sig[1, j], sig[2, j]) for j in range(3)]

    def carrier_command(self, t, x, acc=None):
        """``(u1, u3, beta^c, beta^c', beta^c'')`` exactly along the true vector field.

        ``acc``: the true q2' at (t, x) if the caller already has it (e.g. from another
        closed loop); otherwise it is the one of this loop.
        """
        qd, sig = self.signals(t)
        q1, q2, b = x[0:3], x[3:6], x[6:8]
        if acc is None:
            acc = self.acceleration(qd, sig, q1, q2, b[0], order=0)
        q1j = [Jet(q1[j], q2[j], acc[j]) for j in range(3)]
        q2j = [Jet(q2[j], acc[j], 0.0) for j in range(3)]
        jerk = [a.d1 for a in self.acceleration(qd, sig, q1j, q2j, Jet(b[0], b[1], 0.0), order=2)]
        q2j = [Jet(q2[j], acc[j], jerk[j]) for j in range(3)]
        u1, u3, beta_c = self.command(qd, self.model(sig), q1j, q2j, order=2)
        return u1.v, u3.v, beta_c.v, beta_c.d1, beta_c.d2

    def rhs(self, t, x, dx):
        """What :func:`lrctl.integrator.integrate_dopri5` calls: writes ``dx``, returns u1."""
        return self.closed_loop(t, x, dx)[0]

    def closed_loop(self, t, x, dx):
        """Write ``dx`` for the plant state and return ``(u1, u2, u3, beta^c)``."""
        qd, sig = self.signals(t)
        acc = self.acceleration(qd, sig, x[0:3], x[3:6], x[6], order=0)
        u1, u3, bc, bc_d, bc_dd = self.carrier_command(t, x, acc)
        sig_beta = sig[0, 3]
        varsigma = (sig_beta - bc_dd) if self.known else 0.0 * sig_beta
        u2 = carrier_torque(x[6] - bc, x[7] - bc_d, varsigma, self.k[2], self.k[3], self.p[3])
        dx[0:3] = x[3:6]
        dx[3], dx[4], dx[5] = acc
        dx[6] = x[7]
        dx[7] = u2 / self.p[3] + sig_beta
        return u1, u2, u3, bc


# --------------------------------------------------------------------------- running


@dataclass(frozen=True)
class SimulationResult:
    """Outcome of :func:`simulate`.

    Attributes
    ----------
    mode, eps : the mode and the observer parameter the run used.
    t : ndarray (n,)
    series : dict of name -> ndarray (n,)
        Samples up to the stop time (a diverged run is cut at the failure).
    status : ``"ok"`` or ``"diverged"``.
    message : str
        What happened, with the time for a diverged run.
    t_stop : float
        Time the integration reached [s].
    simulate_s : float
        Wall time of the integration alone [s].
    integrator : str
        ``"radau5"`` or ``"dopri5"``: see :func:`ehgo_integrator` and :mod:`lrctl.integrator`.
    counts : dict
        :data:`lrctl.integrator.COUNT_NAMES`: steps, right-hand-side evaluations (those of
        the Jacobians included), Jacobians and LU factorizations.
    """

    scenario: Scenario
    mode: str
    eps: float
    t: np.ndarray
    series: dict = field(repr=False)
    status: str
    message: str
    t_stop: float
    simulate_s: float
    integrator: str
    counts: dict

    @property
    def ok(self) -> bool:
        return self.status == "ok"


def initial_state(scenario: Scenario, mode: str) -> np.ndarray:
    """Plant state, then (for ``ehgo``) the initial estimates."""
    ini = scenario.simulation.initial_state
    plant = np.array([*ini.q1, *ini.q1_dot, ini.beta, ini.beta_dot], dtype=float)
    if mode != "ehgo":
        return plant
    return np.concatenate([plant, scenario.simulation.initial_estimate.as_array()])


def output_times(scenario: Scenario) -> np.ndarray:
    sim = scenario.simulation
    n = int(round(sim.t_final / sim.output_dt))
    t = np.linspace(0.0, n * sim.output_dt, n + 1)
    if t[-1] < sim.t_final - 1e-12:
        t = np.append(t, sim.t_final)
    return np.minimum(t, sim.t_final)


def simulate(scenario: Scenario, *, mode: str | None = None) -> SimulationResult:
    """Simulate the closed loop of ``scenario`` (mode from the scenario unless given).

    Never raises for a diverging run: the result says ``status = "diverged"``.
    """
    mode = mode or scenario.simulation.mode
    sim = scenario.simulation
    t_out = output_times(scenario)
    x0 = initial_state(scenario, mode)
    if mode == "ehgo":
        args = ehgo_args(scenario)
        method, run, tableau = ehgo_integrator(scenario.observer.eps)
    else:
        args = StateFeedback(scenario, disturbance_known=(mode == "state"))
        method, run, tableau = "dopri5", integrator.integrate_dopri5, integrator.DOPRI54
    # Compile (or load from numba's cache) before the clock starts: simulate_s times the
    # integration alone.
    run(args, x0, t_out[:1], sim.rtol, sim.atol, MAX_STEP, MAX_STEPS, BETA_INDEX, tableau)
    start = time.perf_counter()
    x_out, status, t_stop, counts = run(args, x0, t_out, sim.rtol, sim.atol, MAX_STEP, MAX_STEPS, BETA_INDEX, tableau)
    elapsed = time.perf_counter() - start
    n_ok = int(np.searchsorted(t_out, t_stop, side="right"))
    if status != integrator.STATUS_OK:
        n_ok = max(1, min(n_ok, int(np.all(np.isfinite(x_out), axis=1).sum())))
    t, x = t_out[:n_ok], x_out[:n_ok]
    series = _signals(scenario, mode, t, x, args)
    if status == integrator.STATUS_OK:
        message = f"reached t = {t_stop:.6g} s"
        verdict = "ok"
    else:
        message = f"diverged at t = {t_stop:.6g} s: {integrator.STATUS_TEXT[int(status)]}"
        verdict = "diverged"
    return SimulationResult(
        scenario=scenario, mode=mode, eps=float(scenario.observer.eps), t=t, series=series,
        status=verdict, message=message, t_stop=float(t_stop), simulate_s=elapsed, integrator=method,
        counts={name: int(c) for name, c in zip(integrator.COUNT_NAMES, counts)},
    )


def lyapunov_weights(gains):
    """``(P_e, P_beta)`` solving ``P A + A^T P = -I`` for A_e and A_beta (eqs. (11), (12)).

    ``lrctl.stability.lyapunov`` solves the same equations two ways and reports residuals;
    here they only weigh the logged V_e and V_beta.
    """
    from scipy.linalg import solve_continuous_lyapunov

    return tuple(
        solve_continuous_lyapunov(A.T, -np.eye(A.shape[0]))
        for A in (gains.platform_matrix(), gains.carrier_matrix())
    )


def _signals(scenario: Scenario, mode: str, t: np.ndarray, x: np.ndarray, args) -> dict:
    """Logged signals at the output samples (states, references, controls, errors, V)."""
    ref = ReferenceTrajectory(scenario.reference)
    qd = ref(t)
    truth = StateFeedback(scenario, disturbance_known=True)
    X = x.T
    if mode == "ehgo":
        u = np.zeros((4, t.size))
        acc = np.zeros((3, t.size))
        dx = np.zeros(x.shape[1])
        for i in range(t.size):
            u[:, i] = ehgo_closed_loop(t[i], x[i], args, dx)
            acc[:, i] = dx[3:6]
    else:
        dX = np.empty_like(X)
        u = np.array(args.closed_loop(t, X, dX))
        acc = dX[3:6]
    # The paper's beta^c: the state-feedback command at the true state, differentiated
    # along the trajectory actually flown.
    _, _, bc, bc_d, _ = truth.carrier_command(t, X, acc)
    n = t.size
    beta_true = np.stack([bc, bc_d], axis=1)
    u = u.T
    series = {name: x[:, j] for j, name in enumerate(PLANT_STATES)}
    for j, axis in enumerate(("x", "y", "alpha")):
        series[f"{axis}_d"] = qd[:, 0, j]
    series["beta_c"] = u[:, 3]
    series["beta_c_true"] = beta_true[:, 0]
    series["u1"], series["u2"], series["u3"] = u[:, 0], u[:, 1], u[:, 2]
    e = np.concatenate([x[:, 0:3] - qd[:, 0, :], x[:, 3:6] - qd[:, 1, :]], axis=1)
    b = np.stack([x[:, 6] - beta_true[:, 0], x[:, 7] - beta_true[:, 1]], axis=1)
    P_e, P_b = lyapunov_weights(scenario.gains)
    series["V_e"] = np.einsum("ni,ij,nj->n", e, P_e, e)
    series["V_beta"] = np.einsum("ni,ij,nj->n", b, P_b, b)
    if mode == "ehgo":
        for j, name in enumerate(ESTIMATE_STATES):
            series[name] = x[:, 8 + j]
        sig = truth.signals(t)[1][0].T
        true_chi = np.concatenate([e, sig[:, :3]], axis=1)
        for j, name in enumerate(ESTIMATE_STATES[:9]):
            series[name.replace("_hat", "_err")] = true_chi[:, j] - x[:, 8 + j]
        # The beta channel measures beta - beta^c-hat; its rate and lumped disturbance are
        # compared with the state-feedback beta^c along the trajectory (beta^c'' by central
        # differences of the exact beta^c' samples).
        series["beta1_err"] = (x[:, 6] - u[:, 3]) - x[:, 17]
        series["beta2_err"] = b[:, 1] - x[:, 18]
        bc_dd = np.gradient(beta_true[:, 1], t) if n > 2 else np.zeros(n)
        series["varsigma_beta_err"] = (sig[:, 3] - bc_dd) - x[:, 19]
    return series
