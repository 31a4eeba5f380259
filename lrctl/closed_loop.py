"""The closed loops as vector fields: their state layout, argument packing and domain.

``ehgo``
    Output feedback of Theorem 1: the controls (10) use the saturated EHGO estimates; only
    q1 and beta are measured. State: plant (q1, q1_dot, beta, beta_dot) then the observer
    ``(e1^, e2^, sigma_q^, beta~1^, beta~2^, varsigma_beta^)`` (20 entries, the *raw*
    state of :func:`ehgo_closed_loop`). Compiled, reading the arrays of :class:`EhgoArgs`.

    The integrators carry the platform chains in scaled error coordinates instead (the
    *integrated* state, :data:`INTEGRATED_OBSERVER_STATES`, :func:`ehgo_integrated_loop`):
    ``eta1 = (e1 - e1^) / eps^2`` and ``eta2 = (e2 - e2^) / eps`` with ``e1 = q1 - q^d``,
    ``e2 = q1_dot - q^d'`` known from the plant state, and ``sigma_q^`` as it is. Their
    fast dynamics are ``eps eta' = A0 eta + (O(1) terms)`` with O(1) entries, and the
    output error ``e1 - e1^ = eps^2 eta1`` is a state rather than the difference of two
    numbers ~ |q| that (9) multiplies by rho3 / eps^3: in the raw form that rounding error
    (~1e-16 |q|) drives sigma_q^ and the step-size control, and the cost grew ~100x from
    eps = 1e-2 to 1e-4 (a scenario shifted 5 m took 38x the steps). The beta chain stays
    raw: its output ``beta - beta^c-hat`` depends on the estimates through the command,
    whose rate is not known in closed form. :func:`integrated_state` and
    :func:`raw_state` convert; every output is in the raw estimates.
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

Model mismatch (``[true_plant]``): in every loop the controller and the observer's model
read the scenario's ``[plant]`` (``p``, the model), and only the plant's own derivative
reads the actual plant (``p_true``, :attr:`lrctl.scenario.Scenario.actual_plant`). In
``state`` the known disturbance is the external one; the model error is not cancelled.

The carrier channel of ``ehgo`` has two designs (``observer.carrier``, :data:`CARRIER_CODES`):

``paper``
    (9)/(10c): the carrier EHGO is driven by ``beta - beta^c-hat`` and estimates
    ``(beta~1, beta~2, varsigma_beta = sigma_beta - beta^c'')``. The platform estimation
    error reaches it through ``nu = beta^c - beta^c-hat`` amplified by ``rho_i / eps^i``.
``filter``
    A critically damped command filter ``beta_f'' = w^2 (beta^c-hat - beta_f) - 2 w beta_f'``
    (two more states, :data:`FILTER_STATES`, at the end of the state) replaces
    ``(beta^c, beta^c', beta^c'')`` by ``(beta_f, beta_f', beta_f'')``. ``beta_f''`` is an
    algebraic function of the state, so it is not estimated: it is fed forward to the
    observer's model and to the law, ``u2 = I_Q (beta_f'' - k3 beta~1^ - k4 beta~2^ -
    sigma_beta^)``, and the third estimate is the genuine, slow ``sigma_beta``. In the
    carrier observer's error the feed-forward cancels exactly (the true ``beta - beta_f``
    and the model see the same ``beta_f''``), so that error is the standard EHGO one with
    ``w = sigma_beta'``: nu only drives the filter, a slow linear system of bandwidth w.
    A second-order filter suffices for this reason; a third-order one would be needed only
    if ``beta_f''`` were estimated as part of the lumped term (its derivative
    ``beta_f'''`` contains ``w^2 d(beta^c-hat)/dt``, which is O(1/eps) while the platform
    estimates peak).

Every right-hand side follows the contract of :mod:`lrctl.integrator`: it writes the
derivative and returns :data:`DOMAIN_OK`, or the code of the first domain condition the
state violates (:data:`DOMAIN_TEXT`): the carrier thrust must stay positive and
``|beta| < pi/2`` (beyond it the thrust points down and the model's allocation breaks).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from .jit import njit, register_jitable

from .control import allocate, carrier_torque, commanded_force
from .jets import Jet
from .model import generalized_force, platform_acceleration
from .observer import observer_coefficients
from .reference import (ReferenceTrajectory, disturbance_derivatives, disturbance_series, disturbance_values,
                        reference_derivatives, reference_triples)
from .scenario import Scenario

PLANT_STATES = ("x", "y", "alpha", "x_dot", "y_dot", "alpha_dot", "beta", "beta_dot")
ESTIMATE_STATES = (
    "e1_x_hat", "e1_y_hat", "e1_alpha_hat", "e2_x_hat", "e2_y_hat", "e2_alpha_hat",
    "sigma_x_hat", "sigma_y_hat", "sigma_alpha_hat", "beta1_hat", "beta2_hat", "varsigma_beta_hat",
)
#: The observer part of the integrated state: the platform chains' scaled errors
#: ``eta1 = (e1 - e1^) / eps^2``, ``eta2 = (e2 - e2^) / eps``, then sigma_q^ and the raw beta
#: chain (see the module docstring).
INTEGRATED_OBSERVER_STATES = (
    "eta1_x", "eta1_y", "eta1_alpha", "eta2_x", "eta2_y", "eta2_alpha",
    "sigma_x_hat", "sigma_y_hat", "sigma_alpha_hat", "beta1_hat", "beta2_hat", "varsigma_beta_hat",
)
BETA_INDEX = PLANT_STATES.index("beta")
#: Level k of each estimate in its chain (1 position-like, 2 velocity-like, 3 disturbance-
#: like): during transients the estimates of level k grow like eps^(1-k).
ESTIMATE_LEVELS = (1, 1, 1, 2, 2, 2, 3, 3, 3, 1, 2, 3)
#: The command filter's states (``observer.carrier = "filter"``), after the estimates.
FILTER_STATES = ("beta_f", "beta_f_dot")
CARRIER_PAPER = 0
CARRIER_FILTER = 1
#: ``observer.carrier`` to the code the compiled loops read.
CARRIER_CODES = {"paper": CARRIER_PAPER, "filter": CARRIER_FILTER}
FORCE_APPLIED = 0
FORCE_COMMANDED = 1

DOMAIN_OK = 0
DOMAIN_BETA = 1
DOMAIN_THRUST = 2
#: Why a state is outside the model's domain, by the code its right-hand side returns.
DOMAIN_TEXT = {
    DOMAIN_BETA: "|beta| reached pi/2 (carrier thrust horizontal)",
    DOMAIN_THRUST: "carrier thrust u1 <= 0",
}


@register_jitable
def domain_code(beta, u1):
    """:data:`DOMAIN_OK`, or the code of the first domain condition ``(beta, u1)`` violates."""
    if abs(beta) >= 0.5 * np.pi:
        return DOMAIN_BETA
    if u1 <= 0.0:
        return DOMAIN_THRUST
    return DOMAIN_OK


def initial_state(scenario: Scenario, mode: str) -> np.ndarray:
    """Plant state, then (for ``ehgo``) the initial estimates, then (carrier ``filter``)
    the command filter at rest on the measured attitude, ``(beta(0), 0)``: the filter
    moves the carrier's reference from where the carrier is to the command, so the carrier
    observer starts with the initial estimation error the scenario configures and no other
    (starting it on ``beta^c-hat(0)`` would add ``beta(0) - beta^c-hat(0)`` to that error
    and make its estimates peak like 1/eps^2)."""
    ini = scenario.simulation.initial_state
    plant = np.array([*ini.q1, *ini.q1_dot, ini.beta, ini.beta_dot], dtype=float)
    if mode != "ehgo":
        return plant
    x = np.concatenate([plant, scenario.simulation.initial_estimate.as_array()])
    if scenario.observer.carrier != "filter":
        return x
    return np.concatenate([x, [ini.beta, 0.0]])


def absolute_tolerances(scenario: Scenario, mode: str) -> np.ndarray:
    """Per-state absolute tolerances of the *integrated* state: ``simulation.atol`` for the
    plant states, ``atol / eps^2`` for the platform chains' ``eta1``, ``eta2`` and
    ``sigma_q^``, and ``atol / eps^(k-1)`` for the beta chain's estimate of level k.

    On the raw estimates that is ``atol / eps^(k-1)`` for level k
    (:data:`ESTIMATE_LEVELS`) in every chain: an error ``atol / eps^2`` in
    ``eta1 = (e1 - e1^) / eps^2`` is an error ``atol`` in e1^, one in ``eta2 = (e2 - e2^) /
    eps`` an error ``atol / eps`` in e2^. That is the observer's own scale (the one its
    analysis uses: the scaled errors ``(x_k - x_k^) / eps^(3-k)`` are O(1)); one absolute
    tolerance for all states would make the error test chase the disturbance estimates,
    which are 1/eps^2 larger in transients.
    """
    atol = scenario.simulation.atol
    plant = np.full(len(PLANT_STATES), atol)
    if mode != "ehgo":
        return plant
    eps = scenario.observer.eps
    raw = [atol / eps ** (k - 1) for k in ESTIMATE_LEVELS]
    # eta1 = (e1 - e1^)/eps^2 and eta2 = (e2 - e2^)/eps: the raw tolerance over eps^(3-k).
    scaled = [raw[i] / eps ** (3 - ESTIMATE_LEVELS[i]) for i in range(6)]
    filters = [atol] * len(FILTER_STATES) if scenario.observer.carrier == "filter" else []
    return np.concatenate([plant, scaled, raw[6:], filters])


# --------------------------------------------------------------------------- ehgo


class EhgoArgs(NamedTuple):
    """What the compiled EHGO loop reads (:func:`ehgo_args` packs it).

    The parameters of fixed size (``p``, ``k``, ``rho``, ``sat``, ``p_true``) are tuples of
    floats, the reference and the disturbance terms (sized by the scenario) two arrays. numba
    passes a tuple of floats by value, while it reference-counts every array at every call
    that passes it on (with ten arrays, NRT_incref/decref were 38 % of the integration's
    time in ``perf``). The values are the same either way, and so are the results.
    """

    p: tuple
    k: tuple
    rho: tuple
    eps: float
    sat: tuple
    force_mode: int
    #: The reference, packed (:meth:`lrctl.reference.ReferenceTrajectory.packed`), with
    #: q^d's derivatives up to the 2nd (what the control laws need).
    reference: np.ndarray
    terms: np.ndarray
    #: The plant the loop integrates (``Scenario.actual_plant``); ``p`` is the model the
    #: controller and the observer use. The same values without ``[true_plant]``.
    p_true: tuple
    carrier: int
    #: The command filter's bandwidth at ``eps`` (``Observer.filter_bandwidth``) [rad/s]; 0 for the paper's design.
    omega: float

    def rhs(self, t, x, dx):
        """The right-hand side's contract from Python (see :func:`ehgo_rhs`)."""
        return ehgo_rhs(t, x, self, dx)


def ehgo_args(scenario: Scenario) -> EhgoArgs:
    """Pack what the compiled closed loop of ``scenario`` reads."""
    sc = scenario
    ref = ReferenceTrajectory(sc.reference)
    force_mode = FORCE_APPLIED if sc.observer.platform_force == "applied" else FORCE_COMMANDED
    return EhgoArgs(
        p=tuple(map(float, sc.plant.as_array())),
        k=(float(sc.gains.k1), float(sc.gains.k2), float(sc.gains.k3), float(sc.gains.k4)),
        rho=tuple(map(float, observer_coefficients(sc.observer.poles))),
        eps=float(sc.observer.eps),
        sat=tuple(map(float, sc.observer.saturation.as_array())),
        force_mode=force_mode,
        reference=ref.packed(3),
        terms=sc.disturbance.as_array(),
        p_true=tuple(map(float, sc.actual_plant.as_array())),
        carrier=CARRIER_CODES[sc.observer.carrier or "paper"],  # absent: the paper's
        omega=float(sc.observer.filter_bandwidth or 0.0),
    )


#: Where the command filter's two states start in the ehgo state (after the estimates).
FILTER_AT = len(PLANT_STATES) + len(ESTIMATE_STATES)


@register_jitable
def filter_acceleration(command, f, f_dot, omega):
    """``beta_f''`` of the critically damped command filter of bandwidth ``omega`` [rad/s]
    driven by ``command`` (``beta^c-hat``) at the filter state ``(f, f_dot)``."""
    return omega * omega * (command - f) - 2.0 * omega * f_dot


@register_jitable
def clipped_estimate(est, offset, sat, i):
    """Estimate ``i`` (entry ``offset + i`` of ``est``) clipped to ``[-sat[i], sat[i]]``."""
    return min(max(est[offset + i], -sat[i]), sat[i])


@register_jitable
def output_feedback(est, offset, sat, alpha, alpha_dot_d, qdd, k, p):
    """The controls (10) from the twelve estimates ``est[offset:offset + 12]``, each
    saturated to ``sat`` first (peaking), at the measured ``alpha``, with the reference's
    angular rate ``alpha_dot_d`` and acceleration ``qdd`` (a triple).

    One function for every loop that runs the paper's controller (the continuous
    :func:`ehgo_closed_loop` and the sampled-data loop of :mod:`lrctl.sampled`).

    Returns
    -------
    tuple
        ``(alpha_dot_hat, tau^c (3 entries), u1, u2, u3, beta^c-hat)``.
    """
    alpha_dot_hat = clipped_estimate(est, offset, sat, 5) + alpha_dot_d
    tc0, tc1, tc2 = commanded_force(
        alpha, alpha_dot_hat, clipped_estimate(est, offset, sat, 0),
        clipped_estimate(est, offset, sat, 1), clipped_estimate(est, offset, sat, 2),
        clipped_estimate(est, offset, sat, 3), clipped_estimate(est, offset, sat, 4),
        clipped_estimate(est, offset, sat, 5), clipped_estimate(est, offset, sat, 6),
        clipped_estimate(est, offset, sat, 7), clipped_estimate(est, offset, sat, 8),
        qdd[0], qdd[1], qdd[2], k[0], k[1], p)
    u1, u3, beta_c = allocate(tc0, tc1, tc2, alpha, p)
    u2 = carrier_torque(clipped_estimate(est, offset, sat, 9), clipped_estimate(est, offset, sat, 10),
                        clipped_estimate(est, offset, sat, 11), k[2], k[3], p[3])
    return alpha_dot_hat, tc0, tc1, tc2, u1, u2, u3, beta_c


@register_jitable
def observer_model(force_mode, alpha, alpha_dot_hat, u1, u3, beta, tc0, tc1, tc2, p):
    """The platform observer's model acceleration at the estimates: fed the applied force
    ``tau(u1, u3, beta)`` with ``beta`` measured (:data:`FORCE_APPLIED`) or the commanded
    ``tau^c`` (:data:`FORCE_COMMANDED`)."""
    if force_mode == FORCE_APPLIED:
        ta0, ta1, ta2 = generalized_force(u1, u3, beta, alpha, p)
        return platform_acceleration(alpha, alpha_dot_hat, ta0, ta1, ta2, p)
    return platform_acceleration(alpha, alpha_dot_hat, tc0, tc1, tc2, p)


@register_jitable
def plant_derivative(t, x, u1, u2, u3, p, terms, dx):
    """The plant (2)-(4) with its disturbances under the controls ``(u1, u2, u3)``: writes
    ``dx[:8]`` for the plant state ``x[:8]``."""
    s0, s1, s2, s3 = disturbance_values(t, terms)
    ta0, ta1, ta2 = generalized_force(u1, u3, x[6], x[2], p)
    a0, a1, a2 = platform_acceleration(x[2], x[5], ta0, ta1, ta2, p)
    dx[0], dx[1], dx[2] = x[3], x[4], x[5]
    dx[3], dx[4], dx[5] = a0 + s0, a1 + s1, a2 + s2
    dx[6] = x[7]
    dx[7] = u2 / p[3] + s3


@register_jitable
def raw_estimates(e1, e2, eta1, eta2, eps):
    """``(e1^, e2^)`` of a platform chain from its scaled errors (elementwise)."""
    return e1 - eps * eps * eta1, e2 - eps * eta2


@register_jitable
def scaled_errors(e1, e2, e1_hat, e2_hat, eps):
    """``(eta1, eta2) = ((e1 - e1^) / eps^2, (e2 - e2^) / eps)``: :func:`raw_estimates` inverted."""
    return (e1 - e1_hat) / (eps * eps), (e2 - e2_hat) / eps


@njit(cache=True)
def ehgo_integrated_loop(t, x, args, dx):
    """Closed loop under output feedback (10) with the EHGO (9) (errata fixed), on the
    integrated state (platform chains in scaled errors, see the module docstring).

    Writes ``dx`` and returns ``(u1, u2, u3, beta^c-hat)``. With ``y = e1 - e1^ = eps^2
    eta1``, (9)'s ``e1^' = e2^ + rho1 y / eps``, ``e2^' = model + sigma_q^ - q_ddot^d + rho2
    y / eps^2`` and ``sigma_q^' = rho3 y / eps^3`` read ``eps eta1' = eta2 - rho1 eta1``,
    ``eps eta2' = (q1_ddot - model - sigma_q^) - rho2 eta1`` and ``eps sigma_q^' = rho3
    eta1``, with ``q1_ddot`` the plant's acceleration.
    """
    p, k, rho, eps, sat, force_mode, reference, terms, p_true, carrier, omega = args
    # Tuples of floats, not arrays: this runs at every evaluation of the right-hand side,
    # where each array numba allocates or passes on costs reference counting.
    qd, qd_dot, qd_ddot = reference_triples(t, reference)
    e1x, e2x = raw_estimates(x[0] - qd[0], x[3] - qd_dot[0], x[8], x[11], eps)
    e1y, e2y = raw_estimates(x[1] - qd[1], x[4] - qd_dot[1], x[9], x[12], eps)
    e1a, e2a = raw_estimates(x[2] - qd[2], x[5] - qd_dot[2], x[10], x[13], eps)
    est = (e1x, e1y, e1a, e2x, e2y, e2a, x[14], x[15], x[16], x[17], x[18], x[19])
    alpha = x[2]
    # Estimates are saturated before they reach the control (and the observer's model).
    alpha_dot_hat, tc0, tc1, tc2, u1, u2, u3, beta_c = output_feedback(est, 0, sat, alpha, qd_dot[2], qd_ddot, k, p)
    beta_ref, f_dd = beta_c, 0.0
    if carrier == CARRIER_FILTER:
        beta_ref, f_dd = x[FILTER_AT], filter_acceleration(beta_c, x[FILTER_AT], x[FILTER_AT + 1], omega)
        u2 += p[3] * f_dd  # the law (10c) with beta_f'' fed forward
        dx[FILTER_AT], dx[FILTER_AT + 1] = x[FILTER_AT + 1], f_dd
    plant_derivative(t, x, u1, u2, u3, p_true, terms, dx)
    model = observer_model(force_mode, alpha, alpha_dot_hat, u1, u3, x[6], tc0, tc1, tc2, p)
    for j in range(3):
        eta1 = x[8 + j]
        dx[8 + j] = (x[11 + j] - rho[0] * eta1) / eps
        # -q_ddot^d belongs in e2^' (eq. (8)); the paper's (9) drops it. It cancels here
        # against e2'' = q1_ddot - q_ddot^d.
        dx[11 + j] = ((dx[3 + j] - model[j] - x[14 + j]) - rho[1] * eta1) / eps
        dx[14 + j] = rho[2] * eta1 / eps
    g1, g2, g3 = rho[0] / eps, rho[1] / eps**2, rho[2] / eps**3
    yb = (x[6] - beta_ref) - x[17]
    dx[17] = x[18] + g1 * yb
    dx[18] = (u2 / p[3] - f_dd) + x[19] + g2 * yb  # f_dd = 0 for the paper's design
    dx[19] = g3 * yb
    return u1, u2, u3, beta_c


@njit(cache=True)
def ehgo_closed_loop(t, x, args, dx):
    """Closed loop under output feedback (10) with the EHGO (9) (errata fixed), on the raw
    state (plant, then the twelve estimates :data:`ESTIMATE_STATES`).

    :func:`ehgo_integrated_loop` at the same point, its derivative mapped back
    (``e1^' = e2 - eps^2 eta1'``, ``e2^' = q1_ddot - q_ddot^d - eps eta2'``). Writes ``dx``
    and returns ``(u1, u2, u3, beta^c-hat)``.
    """
    eps = args.eps
    qd = reference_derivatives(t, args.reference)
    xi = x.copy()
    for j in range(3):
        xi[8 + j], xi[11 + j] = scaled_errors(x[j] - qd[0, j], x[3 + j] - qd[1, j], x[8 + j], x[11 + j], eps)
    out = ehgo_integrated_loop(t, xi, args, dx)
    for j in range(3):
        dx[8 + j], dx[11 + j] = raw_estimates(x[3 + j] - qd[1, j], dx[3 + j] - qd[2, j], dx[8 + j], dx[11 + j], eps)
    return out


@njit(cache=True)
def ehgo_rhs(t, x, args, dx):
    """:func:`ehgo_integrated_loop` under the integrator's contract: its domain code."""
    u1 = ehgo_integrated_loop(t, x, args, dx)[0]
    return domain_code(x[BETA_INDEX], u1)


@njit(cache=True)
def ehgo_controls(t, x, args):
    """``(u (4, n): u1, u2, u3, beta^c-hat; q1_ddot (3, n))`` at the integrated states ``x``
    (rows) at the times ``t``: what logging needs, in one compiled call rather than one
    per sample."""
    n = t.size
    u = np.empty((4, n))
    acc = np.empty((3, n))
    dx = np.empty(x.shape[1])
    for i in range(n):
        u[0, i], u[1, i], u[2, i], u[3, i] = ehgo_integrated_loop(t[i], x[i], args, dx)
        acc[0, i], acc[1, i], acc[2, i] = dx[3], dx[4], dx[5]
    return u, acc


def integrated_state(scenario: Scenario, x: np.ndarray, t=0.0) -> np.ndarray:
    """The integrated ehgo state (:data:`INTEGRATED_OBSERVER_STATES`) of the raw state ``x``
    at time ``t`` (rows of ``x`` at the times ``t``, or one state)."""
    return _convert(scenario, x, t, scaled_errors)


def raw_state(scenario: Scenario, x: np.ndarray, t) -> np.ndarray:
    """The raw ehgo state (:data:`ESTIMATE_STATES`) of the integrated state ``x`` at ``t``:
    :func:`integrated_state` inverted."""
    return _convert(scenario, x, t, raw_estimates)


def _convert(scenario: Scenario, x, t, chain) -> np.ndarray:
    """Apply ``chain(e1, e2, a, b, eps)`` to the platform chains' first two observer states."""
    x = np.asarray(x, dtype=float)
    rows = np.atleast_2d(x)
    qd = ReferenceTrajectory(scenario.reference)(np.atleast_1d(np.asarray(t, dtype=float)))  # (n, 6, 3)
    out = rows.copy()
    a, b = chain(rows[:, 0:3] - qd[:, 0, :], rows[:, 3:6] - qd[:, 1, :], rows[:, 8:11], rows[:, 11:14],
                 float(scenario.observer.eps))
    out[:, 8:11], out[:, 11:14] = a, b
    return out.reshape(x.shape)


# --------------------------------------------------------------------------- state / nominal


class StateFeedback:
    """The ``state`` and ``nominal`` loops (plain Python, on jets).

    Every method takes one time ``t`` with a state vector, or an array of times with the
    states as rows of ``x`` (shape (8, n)): the arithmetic is elementwise, so logging a
    whole run costs one vectorized pass.
    """

    def __init__(self, scenario: Scenario, *, disturbance_known: bool):
        self.p = scenario.plant.as_array()
        self.p_true = scenario.actual_plant.as_array()  # the plant integrated; ``p`` is the model
        g = scenario.gains
        self.k = (g.k1, g.k2, g.k3, g.k4)
        self.ref = ReferenceTrajectory(scenario.reference)
        self.terms = scenario.disturbance.as_array()
        self.known = disturbance_known

    def signals(self, t):
        """Derivatives of q^d, shape (6, 3[, n]), and of the true disturbances, (3, 4[, n])."""
        if np.ndim(t) == 0:
            return self.ref(t), disturbance_derivatives(float(t), self.terms, 2)
        sig = disturbance_series(np.ascontiguousarray(t, dtype=float), self.terms, 2)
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
        tau = generalized_force(u1, u3, beta, q1[2], self.p_true)
        acc = platform_acceleration(q1[2], q2[2], *tau, self.p_true)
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
        """The integrator's contract (:mod:`lrctl.integrator`): write ``dx``, return the domain code."""
        return domain_code(x[BETA_INDEX], self.closed_loop(t, x, dx)[0])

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
        dx[7] = u2 / self.p_true[3] + sig_beta
        return u1, u2, u3, bc
