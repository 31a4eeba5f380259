"""Khalil and Praly's peaking interval T(eps) (Remark 1), beside the impulse bound.

Khalil and Praly (*High-gain observers in nonlinear feedback control*, Int. J. Robust
Nonlinear Control 24, 2014, §3): with the estimates clipped, the controls are bounded
whatever the estimates do, so while the slow state is in Omega its vector field is bounded
by constants that the *saturation levels* set. The slow state then needs a time ``T0 > 0``,
independent of eps, to leave Omega. The fast error's peaking transient decays like
``e^{-t/(2 lambda eps)}``; after ``T(eps) -> 0`` it is O(eps). The argument needs
``T(eps) <= T0``: the slow state is still in Omega when the estimates have converged.

*T0, in numbers.* With ``W = sqrt(x^T P x)`` on ``{x^T P x <= c}`` and ``x' = A x + B u``,
``|u| <= U``: ``W' <= (mu/2) W + b``, ``mu = lambda_max(P^-1/2 (P A + A^T P) P^-1/2)``,
``b = ||P^1/2 B|| U``, so ``W(t) <= W_inf + (W(0) - W_inf) e^{mu t/2}``,
``W_inf = -2b/mu`` (``W(0) + b t`` when ``mu = 0``), and the time to reach ``sqrt(c)`` follows
(:func:`time_to_leave`; infinite when ``W_inf <= sqrt(c)``). The inputs while the estimates
peak, with every estimate clipped to its level ``L`` and the true value within its
supremum ``E`` over Omega (so ``|x - sat(x^)| <= E + L``):

- platform, into ``e2'``: ``ell delta`` (e_beta) ``+ k1 |L_e1 + E1| + k2 |L_e2 + E2| +
  |L_sigma + sigma|`` (:func:`~lrctl.stability.plant_eps.saturated_command_error`)
  ``+ (a/m)(|w^| + |w|)(L_e2 + E2_alpha)`` (Coriolis, ``|w^| <= L_e2 + sup |alpha_dot^d|``)
  ``+ K_c |tau^c-hat - tau^c|`` (the attitude command, at the saturation's worst);
- carrier, into ``beta~2'``: ``k3 (L_beta1 + B1) + k4 (L_beta2 + B2) + (L_varsigma + V)``.

So it needs **every** clip level: ``e1``, ``e2``, ``sigma_q`` (platform control, and ``e2``
again for the estimated rate), ``beta1``, ``beta2``, ``varsigma_beta`` (carrier torque),
each finite; and, for the comparison system after T(eps), each at least the supremum of its
true quantity over Omega (the ``saturation_*`` checks).

*T(eps), in numbers.* ``eta_h(t) = e^{A_f t/eps} eta(0)`` with ``P_f A_f + A_f^T P_f = -I``
gives ``|eta_h(t)|_{P_f} <= e^{-t/(2 lambda_max(P_f) eps)} |eta(0)|_{P_f}``; ``T(eps)`` is the
time at which that falls to ``eps``: ``2 lambda_max(P_f) eps ln(|eta(0)|_{P_f} / eps)`` (0 when
``|eta(0)|_{P_f} <= eps``). ``eta(0) = (x~1/eps^2, x~2/eps, x~3)`` per channel, so T(eps) is
about ``2 lambda eps ln(1/eps^k)``: it shrinks with eps.

What this is not: the state at ``T(eps)`` is not checked against the LMI's level set, so
``T(eps) <= T0`` is the argument's condition, not a certificate; the certificate's own
treatment of the initial error is the impulse bound (``lmi.impulse_kick``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..observer import fast_matrix, observer_coefficients
from ..scenario import Scenario
from .bisection import log_bisect
from .domain import ellipsoid_extent
from .plant_eps import saturated_command_error
from .tight import platform_input_matrix

__all__ = ["PeakingInterval", "peaking_interval", "peaking_time", "time_to_leave"]

#: The clip levels the argument reads (every one of :class:`lrctl.scenario.Saturation`).
LEVELS = ("e1", "e2", "sigma_q", "beta1", "beta2", "varsigma_beta")
#: The log grid of the search for the largest eps with T(eps) <= T0.
EPS_LO, GRID = 1e-12, 61


def time_to_leave(W0: float, c: float, mu: float, b: float) -> float:
    """The first time ``W0 -> sqrt(c)`` is possible under ``W' <= (mu/2) W + b``
    (``inf`` when never; 0 when ``W0 >= sqrt(c)``)."""
    r = math.sqrt(c)
    if W0 >= r:
        return 0.0
    if b <= 0.0 and mu <= 0.0:
        return math.inf
    if mu == 0.0:
        return (r - W0) / b
    w_inf = -2.0 * b / mu
    if mu < 0.0 and w_inf <= r:
        return math.inf
    return float(2.0 / mu * math.log((r - w_inf) / (W0 - w_inf)))


def _growth(P, A, B) -> tuple[float, float]:
    """``(mu, ||P^1/2 B||)`` of the module docstring."""
    root = np.real(scipy.linalg.sqrtm(P))
    inv = np.linalg.inv(root)
    mu = float(np.linalg.eigvalsh(inv @ (P @ A + A.T @ P) @ inv)[-1])
    return mu, float(np.linalg.norm(root @ B, 2))


def peaking_time(eps: float, P_f: np.ndarray, eta0: tuple) -> float:
    """``T(eps) = 2 lambda_max(P_f) eps ln(|eta(0)|_{P_f} / eps)`` with
    ``eta(0) = sum_k eps^-k eta0[k]`` (0 when ``|eta(0)|_{P_f} <= eps``)."""
    eta = sum(v * eps ** (-k) for k, v in enumerate(eta0))
    w0 = math.sqrt(max(float(eta @ P_f @ eta), 0.0))
    lam = float(np.linalg.eigvalsh(P_f)[-1])
    return 2.0 * lam * eps * math.log(w0 / eps) if w0 > eps else 0.0


@dataclass(frozen=True)
class PeakingInterval:
    """The Khalil-Praly condition ``T(eps) <= T0`` in numbers (module docstring).

    Attributes
    ----------
    T0 : float
        ``min(T0_platform, T0_carrier)`` [s]: no trajectory leaves Omega before it.
    T0_platform, T0_carrier : float
        Times to leave Omega_e and Omega_beta [s].
    input_platform, input_carrier : float
        ``U`` and the carrier's input bound while the estimates peak.
    levels : dict
        The clip levels used, by name, with the supremum over Omega of each true quantity:
        ``{name: (level, sup)}``.
    T_eps : float
        ``T(eps)`` at the configured eps [s].
    eps_max : float
        The largest eps of ``(EPS_LO, eps_hi]`` below which ``T(eps) <= T0`` holds on the
        search grid, refined to 1 %; ``eps_hi`` when it holds at every grid point.
    eps : float
    holds : bool
        ``T(eps) <= T0`` at the configured eps.
    """

    T0: float
    T0_platform: float
    T0_carrier: float
    input_platform: float
    input_carrier: float
    levels: dict
    T_eps: float
    eps_max: float
    eps: float
    holds: bool

    @property
    def note(self) -> str:
        return (f"Khalil-Praly: T(eps) = {self.T_eps:.3g} s {'<=' if self.holds else '>'} "
                f"T0 = {self.T0:.3g} s (slow field bounded by all six clip levels), so the "
                f"argument's condition holds for eps <= {self.eps_max:.3g}")


def peaking_interval(sc: Scenario, cons, eta0: tuple, *, eps_hi: float) -> PeakingInterval:
    """The peaking interval of ``cons`` (a :class:`~lrctl.stability.construction.Construction`)
    for the fast initial state ``eta0`` (``eta(0) = sum_k eps^-k eta0[k]``); ``eps_max`` is
    searched in ``(EPS_LO, eps_hi]``."""
    g = sc.gains
    om, dom, b = cons.omega, cons.domain, cons.plant.bounds
    sat = sc.observer.saturation
    sups = {s.name: s.sup for s in dom.saturation}
    eye = np.eye(6)
    E1 = ellipsoid_extent(om.rule.P, om.c_e, eye[:3])
    E2 = ellipsoid_extent(om.rule.P, om.c_e, eye[3:])
    coriolis = b.a / b.m * (b.rate_hat + b.rate_true) * (sat.e2 + float(E2[2]))
    U = (om.lipschitz * om.delta + saturated_command_error(sc, E1, E2) + coriolis
         + b.attitude_gain * b.force_error_max)
    mu_e, n_e = _growth(om.rule.P, g.platform_matrix(), platform_input_matrix())
    T_e = time_to_leave(math.sqrt(dom.initial_levels[0]), om.c_e, mu_e, n_e * U)
    d = (g.k3 * (sat.beta1 + sups["beta1"]) + g.k4 * (sat.beta2 + sups["beta2"])
         + sat.varsigma_beta + sups["varsigma_beta"])
    mu_b, n_b = _growth(om.beta_shape, g.carrier_matrix(), np.array([[0.0], [1.0]]))
    T_b = time_to_leave(math.sqrt(dom.initial_levels[1]), om.c_beta, mu_b, n_b * d)
    T0 = min(T_e, T_b)
    A0 = fast_matrix(observer_coefficients(sc.observer.poles))
    A_f = np.kron(np.eye(len(eta0[0]) // A0.shape[0]), A0)
    P_f = scipy.linalg.solve_continuous_lyapunov(A_f.T, -np.eye(A_f.shape[0]))
    P_f = 0.5 * (P_f + P_f.T)
    eps = sc.observer.eps
    T_eps = peaking_time(eps, P_f, eta0)

    def ok(e):
        return peaking_time(e, P_f, eta0) <= T0

    # T(eps) grows with eps only while eps is small against the initial error, so a log grid
    # finds the first failure from below and the bisection refines it.
    grid = np.geomspace(EPS_LO, eps_hi, GRID)
    fails = [e for e in grid if not ok(e)]
    if not fails:
        eps_max = float(eps_hi)
    elif fails[0] == grid[0]:
        eps_max = 0.0
    else:
        below = grid[np.searchsorted(grid, fails[0]) - 1]
        eps_max = log_bisect(ok, float(below), float(fails[0]), rtol=1e-2).lo
    return PeakingInterval(T0=T0, T0_platform=T_e, T0_carrier=T_b, input_platform=float(U),
                           input_carrier=float(d),
                           levels={n: (float(getattr(sat, n)), float(sups[n])) for n in LEVELS},
                           T_eps=T_eps, eps_max=float(eps_max), eps=float(eps),
                           holds=T_eps <= T0)
