"""The carrier channel in the certificate: the command filter's comparison system, and the
paper's carrier coupling in numbers.

``observer.carrier = "filter"`` (:mod:`lrctl.closed_loop`)
------------------------------------------------------------
The loop as built has a command filter ``beta_f'' = w^2 (beta^c-hat - beta_f) - 2 w beta_f'``,
the carrier EHGO is driven by ``beta - beta_f``, and ``beta_f''`` is fed forward to its model
and to ``u2 = I_Q (beta_f'' - k3 beta~1^ - k4 beta~2^ - sigma_beta^)``. Its comparison system
has the slow state ``x = (s e, b, z)`` (10 entries) with

- ``b = (beta - beta_f, beta_dot - beta_f')``: ``b2' = -k3 b1 - k4 b2 + (k3 x~1 + k4 x~2 +
  x~3)_beta`` exactly (the feed-forward cancels ``beta_f''``), as the paper's ``beta~``;
- ``z = (beta_f - beta^c, beta_f')``: ``z1' = z2 - beta^c'``, and with ``beta^c-hat - beta_f =
  -z1 - nu``, ``nu = beta^c - beta^c-hat``, ``z2' = -w^2 z1 - 2 w z2 - w^2 nu``. Only
  ``beta^c'`` appears, never ``beta^c''`` (which contains the derivative of the estimation
  error, O(|eta|/eps)).

The couplings, added to those of :func:`lrctl.stability.plant_eps.comparison_system`:

- the platform sees ``beta - beta^c = b1 + z1``: ``|e_beta| <= ell |b1| + ell |z1|``;
- ``w^2 nu`` into z2 (fast to slow, Lipschitz): ``beta^c`` is the angle of ``v = Pi(alpha)
  tau^c`` and ``u1^c = |v|``, with ``||Pi|| = max(1, 1/L)`` (``Pi = [s; c](-s, c, 0) +
  [c; -s](0, 0, 1/L)``, two orthogonal rank-one parts). The angle ``theta`` between ``v`` and
  ``v + d`` has ``sin theta <= |d| / |v|`` and is below pi/2 when ``|d| < |v|``, so ``|nu| <=
  (arcsin r / r) |Pi (tau^c-hat - tau^c)| / inf u1^c`` with ``r = A / inf u1^c``, ``A`` a bound
  on ``|Pi (tau^c-hat - tau^c)|`` (``pi`` in place of ``arcsin r / r`` when ``r >= 1``).
  ``tau^c-hat - tau^c = M (k1 x~1 + k2 x~2 + x~3) + a (w_hat^2 - w^2) (s, -c, 0)`` (the
  attitude terms of :mod:`lrctl.stability.plant_eps`), and ``Pi M = U E M(0) T^T`` with ``U``
  orthogonal (:func:`~lrctl.stability.carrier_constants.steering_gain`), so
  ``|Pi (tau^c-hat - tau^c)| <= ||E M(0)|| |k1 x~1 + k2 x~2 + x~3| + a (|w^| + |w|) |w^ - w|``
  (``|Pi (s, -c, 0)| = 1``); ``||E M(0)|| <= ||Pi|| lambda_max(M)``, 1.49x smaller on the
  default plant.
- ``beta^c'`` into z1: ``beta^c' = beta^c'_sf + d beta^c / d q2 . (q2' - q2'_sf)`` exactly
  (``beta^c(t, q1, q2)`` does not depend on q2'), where ``_sf`` is the state-feedback field
  at the same state. ``|beta^c'_sf|`` is a non-vanishing input (its sup on the domain by interval branch and
  bound, :func:`lrctl.intervals.proven_command_rate`, the sampled one beside it);
  ``q2' - q2'_sf`` is the sum of the e2 perturbations of the plant's comparison system
  other than e_beta (estimates in v, Coriolis, attitude allocation), each bounded there; and
  ``|d beta^c / d q2| <= ||Pi|| (k2 lambda_max(M) + 2 a sup |alpha_dot|) / inf u1^c``
  (``tau^c = M v + bias``, ``dv/dq2 = -k2 I``, ``d bias / d alpha_dot = 2 a alpha_dot (s, -c,
  0)``), and with ``||Pi M|| = ||E M(0)||`` in place of ``||Pi|| lambda_max(M)`` and ``|Pi (s, -c,
  0)| = 1``: ``|d beta^c / d q2| <= (k2 ||E M(0)|| + 2 a sup |alpha_dot|) / inf u1^c``.
- The carrier channel's fast input is ``sigma_beta'`` alone (analytic): no ``beta^c'''``, no
  sector gains.

The lag: ``z1`` from ``-beta^c'`` is ``(s + 2 w) / (s + w)^2``, impulse response ``(1 + w t)
e^{-w t} >= 0``, so its peak-to-peak gain is its DC gain ``2 / w`` and ``|z1| <= 2 sup |beta^c'| / w``
is reached by a constant rate (:func:`filter_lag`). A certificate whose domain asks ``|z1| <=
delta - delta_b`` therefore needs ``w > 2 sup |beta^c'| / (delta - delta_b)``
(:func:`lag_bandwidth`): necessary, not sufficient.

Omega: Omega_e as for the paper's design, ``Omega_b = {b^T P_beta b <= delta_b^2 /
(P_beta^-1)_11}``, ``|z1| <= delta - delta_b`` (so ``|beta - beta^c| <= delta`` wherever the
domain's constants were computed) and a loose ``|z2| <= 10 (sup |beta^c'_sf| + 1)``, which
no bound needs (it conditions the LMI). The split ``delta_b`` is searched on a few values.

The filter at the observer's speed (``carrier_bandwidth_ratio``): :mod:`lrctl.stability.fast_filter`.

The paper's design
------------------
:func:`paper_coupling_ratio`: the gain of ``-(rho / eps^2) nu`` in ``eps eta_beta'``
against ``A0``, ``|rho| ||Pi|| lambda_max(M) / (eps^2 ||A0|| inf u1^c)``: it grows like
``1/eps^2``, so no eps-uniform bound exists and the caveat stays, with this number in it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..closed_loop import FILTER_AT, initial_state
from ..observer import fast_matrix, observer_coefficients
from ..reference import disturbance_derivatives
from ..scenario import CHANNELS, Scenario
from .carrier_constants import (FilterConstants, angle_lipschitz, command_rate_gain,
                                filter_constants, steering_gain, thrust_floor)
from .construction import Construction
from .plant_eps import (E2_ROWS, EPS_HI, LMI_TOL, InitialErrors, PlantEpsStar, comparison_system,
                        constant_inputs, domain_factors, eta_index, excluded_terms, initial_condition,
                        initial_errors)
from .singular import (ConstantBound, DomainFactor, InitialCondition, NormBound, SingularSystem,
                       khalil_eps_star, lmi_eps_star)

__all__ = ["ACCELERATION_TERMS", "PAPER_CARRIER_TERMS",
           "FILTER_SPLITS", "FilterConstants", "thrust_floor", "angle_lipschitz", "command_rate_gain", "steering_gain", "filter_constants", "filter_system", "filter_initial",
           "filter_eps_star", "nu_terms", "filter_lag", "lag_bandwidth", "paper_coupling_ratio"]

#: Fractions of delta given to ``|beta - beta_f|`` (the rest to ``|beta_f - beta^c|``).
FILTER_SPLITS = (0.25, 0.5, 0.75)
N_SLOW_PAPER, N_SLOW = 8, 10
_Z1, _Z2 = 8, 9
#: Terms of the paper's comparison system whose sum bounds ``q2' - q2'_sf``.
ACCELERATION_TERMS = ("estimate_x_", "estimate_y_", "estimate_alpha_", "coriolis", "attitude_")
#: The paper's carrier couplings (:func:`lrctl.stability.plant_eps.excluded_terms`) that the
#: filter design removes.
PAPER_CARRIER_TERMS = ("varsigma_beta_rate", "beta_measurement")


def _pad(M: np.ndarray, rows: int | None = None, cols: int | None = None) -> np.ndarray:
    out = np.zeros((rows or M.shape[0], cols or M.shape[1]))
    out[:M.shape[0], :M.shape[1]] = M
    return out


def _lifted(term: NormBound) -> NormBound:
    """A term of the 8-state comparison system on the 10-state slow state (z appended)."""
    G = _pad(term.input_matrix, rows=N_SLOW) if term.enters == "slow" else term.input_matrix
    S = _pad(term.selector, cols=N_SLOW) if term.acts_on == "x" else term.selector
    return dataclasses.replace(term, input_matrix=G, selector=S)


def _unit(n: int, i: int) -> np.ndarray:
    e = np.zeros((n, 1))
    e[i, 0] = 1.0
    return e


def filter_initial(scenario: Scenario, weight: float) -> tuple[InitialErrors, InitialCondition]:
    """The initial state in the filter's coordinates: ``b(0) = (beta - beta_f, beta_dot -
    beta_f')``, ``z(0) = (beta_f - beta^c, beta_f')`` with the filter's initial state of
    :func:`lrctl.closed_loop.initial_state`, and the carrier estimate's error against
    ``(b, sigma_beta)``."""
    paper = initial_errors(scenario)
    x = initial_state(scenario, "ehgo")
    f, f_dot = x[FILTER_AT], x[FILTER_AT + 1]
    beta_c = x[6] - paper.beta_tilde0[0]
    b0 = np.array([x[6] - f, x[7] - f_dot])
    sigma_beta = disturbance_derivatives(0.0, scenario.disturbance.as_array(), 0)[0, 3]
    chi0 = np.concatenate([paper.chi0[:9], b0, [sigma_beta]])
    errors = InitialErrors(e0=paper.e0, beta_tilde0=b0, chi0=chi0, chi_hat0=paper.chi_hat0)
    base = initial_condition(errors, weight)
    x0 = np.concatenate([base.x0, [f - beta_c, f_dot]])
    return errors, InitialCondition(x0=x0, eta0=base.eta0, labels=base.labels)


def filter_system(scenario: Scenario, construction: Construction, P_beta: np.ndarray,
                  consts: FilterConstants, split: float) -> SingularSystem:
    """The filter design's comparison system (module docstring) with ``delta_b = split delta``."""
    plant, om = construction.plant, construction.omega
    # ell of e_beta (on b1 and on z1) at the filter constants' tighter sup u1^c
    b = dataclasses.replace(plant.bounds, lipschitz=consts.lipschitz)
    s, w = plant.weight, consts.omega
    delta_b, delta_z = split * om.delta, (1.0 - split) * om.delta
    c_b = delta_b**2 / float(np.linalg.inv(P_beta)[0, 0])
    sigma_inputs = constant_inputs(scenario, 0.0)[:len(CHANNELS)]  # sigma' per channel, analytic
    _, initial = filter_initial(scenario, s)
    paper_domain = domain_factors(om.rule.P, om.c_e, P_beta, c_b, s)
    base = comparison_system(scenario, b, weight=s)
    A_x = _pad(base.A_x, rows=N_SLOW, cols=N_SLOW)
    A_x[_Z1, _Z2], A_x[_Z2, _Z1], A_x[_Z2, _Z2] = 1.0, -w * w, -2.0 * w
    e2_in = s * _pad(np.eye(N_SLOW_PAPER)[:, list(E2_ROWS)], rows=N_SLOW)
    z1_row, z2_row = _unit(N_SLOW, _Z1), _unit(N_SLOW, _Z2)
    nu = w * w * consts.nu_gain

    def terms(eps_bar: float):
        paper = base.terms_at(eps_bar)
        out = [_lifted(t) for t in paper]
        out.append(NormBound(
            "e_beta_filter", "slow", e2_in, "x", z1_row.T, b.lipschitz,
            "|e_beta| <= ell |beta - beta^c| <= ell |b1| + ell |z1|, z1 = beta_f - beta^c", "analytic"))
        out += [NormBound(
            f"rate_{t.label}", "slow", z1_row, t.acts_on, _lifted(t).selector, consts.rate_gain * t.gain,
            f"z1' gets -(d beta^c/d q2)(q2' - q2'_sf), |d beta^c/d q2| <= {consts.rate_gain:.6g} "
            f"(inf u1^c {consts.u1_method}) times [{t.formula}]",
            "sampled" if "sampled" in (t.method, consts.u1_method) else "analytic")
            for t in paper if t.label.startswith(ACCELERATION_TERMS)]
        how = (f"z2' gets -w^2 nu, |nu| <= {consts.nu_gain:.6g} |Pi (tau^c-hat - tau^c)| (angle of the "
               f"allocation, inf u1^c {consts.u1_method}), w = {w:g}")
        return out + nu_terms("slow", z2_row, base.N, nu, b, consts.steering, eps_bar, how, consts.u1_method)

    inputs = tuple(sigma_inputs) + (ConstantBound(
        "b0_command_rate", "slow", z1_row, consts.rate_sup,
        f"z1' gets -beta^c'_sf: sup |beta^c'| = {consts.rate_sup:.6g} along the state-feedback "
        f"field on the domain ({consts.rate_text()})", consts.rate_method),)
    z2_max = 10.0 * (consts.rate_sup + 1.0)
    domain = tuple(DomainFactor(f.label, _pad(f.selector, cols=N_SLOW), f.weight, f.level)
                   for f in paper_domain) + (
        DomainFactor("Omega_z1", z1_row.T, np.eye(1), delta_z**2),
        DomainFactor("Omega_z2", z2_row.T, np.eye(1), z2_max**2))
    return SingularSystem(A_x=A_x, A_f=base.A_f, terms=terms, name=f"plant with the command filter (w = {w:g})",
                          constant_inputs=inputs, domain=domain, initial=initial)


def filter_eps_star(scenario: Scenario, construction: Construction, P_beta: np.ndarray, *,
                    splits=FILTER_SPLITS, eps_hi: float = EPS_HI, tol: float = LMI_TOL) -> PlantEpsStar:
    """eps* of the filter design's comparison system: the LMI's best over ``splits`` of delta,
    Khalil's on that split. ``excluded`` keeps what the filter does not remove."""
    consts = filter_constants(scenario, construction)
    best = None
    for split in splits:
        system = filter_system(scenario, construction, P_beta, consts, split)
        lmi = lmi_eps_star(system, eps_hi=eps_hi, tol=tol)
        if best is None or (lmi.feasible and (not best[1].feasible or lmi.eps_star > best[1].eps_star)):
            best = (system, lmi, split)
    system, lmi, split = best
    khalil = khalil_eps_star(system, eps_hi=eps_hi)
    errors, initial = filter_initial(scenario, construction.plant.weight)
    excluded = tuple(t for t in excluded_terms(scenario) if t.label not in PAPER_CARRIER_TERMS)
    return PlantEpsStar(khalil=khalil, lmi=lmi, bounds=construction.plant.bounds,
                        weight=construction.plant.weight,
                        terms=tuple(lmi.terms if lmi.feasible else khalil.terms), excluded=excluded,
                        inputs=system.constant_inputs, domain=system.domain, initial=initial,
                        errors=errors, jerk=None, system=system)


def nu_terms(enters: str, row: np.ndarray, N: int, nu: float, bounds, steering: float, eps_bar: float,
             how: str, u1_method: str) -> list:
    """The bound on ``nu = beta^c - beta^c-hat`` as terms into ``row`` (``enters`` its
    equation): ``nu`` (per unit of ``|Pi (tau^c-hat - tau^c)|``, times the filter's ``w^2`` or
    ``c^2``) times ``||Pi M|| (k1 eps^2, k2 eps, 1)`` (``steering``,
    :func:`~lrctl.stability.carrier_constants.steering_gain`) on the k-th components of the
    platform's eta, and times ``a (|w_hat| + |w|) eps`` on ``eta_alpha,2`` (``|Pi (s, -c, 0)| =
    1``); ``N`` is the length of eta, ``how`` the start of each formula."""
    components = [np.eye(N)[[eta_index(ch, k) for ch in range(3)]] for k in range(3)]
    alpha2 = np.eye(N)[[eta_index(2, 1)]]
    method = "sampled" if u1_method == "sampled" else "analytic"
    weights = (bounds.k[0] * eps_bar**2, bounds.k[1] * eps_bar, 1.0)
    out = [NormBound(f"nu_{k + 1}", enters, row, "eta", components[k],
                     nu * steering * weights[k],
                     f"{how}: ||Pi M|| = {steering:.6g} times {label} |eta_(x,y,alpha),{k + 1}|", method)
           for k, label in enumerate(("k1 eps^2", "k2 eps", "1"))]
    out.append(NormBound("nu_coriolis", enters, row, "eta", alpha2,
                         nu * bounds.a * (bounds.rate_hat + bounds.rate_true) * eps_bar,
                         f"{how}: a (|w_hat| + |w|) eps |eta_alpha,2|", method))
    return out


def filter_lag(rate_sup: float, omega: float) -> float:
    """``2 sup |beta^c'| / w`` [rad]: the largest ``|beta_f - beta^c|`` the command rate alone
    drives (the filter's peak-to-peak gain, module docstring), reached by a constant rate."""
    return 2.0 * rate_sup / omega


def lag_bandwidth(rate_sup: float, room: float) -> float:
    """The bandwidth [rad/s] below which the lag :func:`filter_lag` exceeds ``room`` [rad]
    (``delta - delta_b``): no certificate of the filter design exists below it."""
    return 2.0 * rate_sup / room


def paper_coupling_ratio(scenario: Scenario, u1_inf: float) -> float:
    """``|rho| ||Pi|| lambda_max(M) / (eps^2 ||A0|| inf u1^c)``: the gain of the paper's carrier
    coupling ``-(rho / eps^2) nu`` (per unit of the platform's scaled error eta3) against the
    carrier observer's own ``A0`` at the configured eps."""
    from ..model import mass_terms

    m, a, J = mass_terms(scenario.plant.as_array())
    lam_M = float(np.linalg.eigvalsh(np.array([[m, -a], [-a, J]]))[-1])
    rho = observer_coefficients(scenario.observer.poles)
    pi_norm = max(1.0, 1.0 / scenario.plant.L)
    eps = scenario.observer.eps
    return float(np.linalg.norm(rho) * pi_norm * lam_M / (eps**2 * np.linalg.norm(fast_matrix(rho), 2) * u1_inf))
