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
  (arcsin r / r) ||Pi|| |tau^c-hat - tau^c| / inf u1^c`` with ``r = ||Pi|| F / inf u1^c``,
  ``F`` the largest force error the saturation allows (``pi`` in place of ``arcsin r / r``
  when ``r >= 1``). ``|tau^c-hat - tau^c|`` is bounded as in the attitude terms of
  :mod:`lrctl.stability.plant_eps` (``lambda_max(M) |k1 x~1 + k2 x~2 + x~3| + a (|w^| + |w|)
  |w^ - w|``).
- ``beta^c'`` into z1: ``beta^c' = beta^c'_sf + d beta^c / d q2 . (q2' - q2'_sf)`` exactly
  (``beta^c(t, q1, q2)`` does not depend on q2'), where ``_sf`` is the state-feedback field
  at the same state. ``|beta^c'_sf|`` is a non-vanishing input (its sup on the domain by interval branch and
  bound, :func:`lrctl.intervals.proven_command_rate`, the sampled one beside it);
  ``q2' - q2'_sf`` is the sum of the e2 perturbations of the plant's comparison system
  other than e_beta (estimates in v, Coriolis, attitude allocation), each bounded there; and
  ``|d beta^c / d q2| <= ||Pi|| (k2 lambda_max(M) + 2 a sup |alpha_dot|) / inf u1^c``
  (``tau^c = M v + bias``, ``dv/dq2 = -k2 I``, ``d bias / d alpha_dot = 2 a alpha_dot (s, -c,
  0)``).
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

The filter at the observer's speed (``observer.carrier_bandwidth_ratio = c``)
---------------------------------------------------------------------------
With ``w = c / eps`` the filter belongs to the fast subsystem. In ``zeta = (z1, eps z2)``
(``z1 = beta_f - beta^c``, ``z2 = beta_f'``)::

    eps zeta1' = zeta2 - eps beta^c'
    eps zeta2' = -c^2 zeta1 - 2 c zeta2 - c^2 nu

so ``zeta`` joins eta with ``A_zeta = [[0, 1], [-c^2, -2c]]``, independent of eps
(:func:`fast_filter_system`). The couplings:

- ``-c^2 nu``, ``|nu| <= nu_gain |tau^c-hat - tau^c|``, is a coupling *inside* the fast
  subsystem at its own rate (a ``fast_rate`` term of :mod:`lrctl.stability.singular`): a
  one-way cascade platform observer -> filter with eps-independent gains
  ``c^2 nu_gain lambda_max(M) (k1 eps^2, k2 eps, 1)`` on the platform's eta components
  (and the Coriolis part). Unlike the paper's ``rho nu / eps^2`` it does not grow as eps
  shrinks;
- ``-eps beta^c'`` is an ordinary slow-to-fast input: ``beta^c'_sf`` (constant bound) and
  ``(d beta^c / d q2)(q2' - q2'_sf)`` (the rate terms, as above);
- the platform sees ``ell |zeta1|`` (fast to slow, as ``eta3`` does);
- the lag: ``z1 = O(eps)`` in steady state (``zeta1 = -2 eps beta^c' / c - nu``), so it
  vanishes with eps instead of binding (the fixed-bandwidth filter's
  ``2 sup |beta^c'| / w``).

Omega: Omega_e and ``Omega_b`` with ``delta_b`` as above, in the LMI; and ``|zeta1| <= delta -
delta_b`` (so that ``|beta - beta^c| <= delta``, where the domain's constants hold) by a
bound along the loop, :func:`filter_lag_bound`, not by V: the platform observer's error is
driven by ``sigma'`` and its own Coriolis mismatch only (not by x, nor by zeta), so it has an
a-priori bound ``|eta_{j,k}(t)| <= sup_s |e_k^T e^{A0 s} eta_j(0)| + eps_bar (L1_{k,3} b_j +
L1_{k,2} coriolis |eta_alpha,2|)`` (``L1_{k,m} = int |e_k^T e^{A0 s} e_m| ds``, alpha first),
and the filter is linear: ``zeta1`` from ``-beta^c'`` has the nonnegative impulse response
``(1 + w t) e^{-w t}`` (L1 norm ``2/w = 2 eps/c``), from ``-nu`` ``w^2 t e^{-w t}`` (L1 norm 1),
and from ``zeta(0) = (beta(0) - beta^c(0), 0)`` (the filter starts at rest on the measured
attitude) at most ``|zeta1(0)|``. So ``|zeta1(t)| <= |zeta1(0)| + (2 eps_bar / c) sup |beta^c'|
+ sup |nu|`` with ``sup |beta^c'|`` and ``sup |nu|`` from the terms' gains at those eta bounds;
the bound grows with eps_bar, and eps* is capped where it reaches ``delta - delta_b``
(posing ``|zeta1| <= delta - delta_b`` as a level of ``eta^T P_f eta`` instead needs ``P_f =
O(1)`` and an O(1) ultimate bound from the fast inputs: measured on the default scenario,
``rho`` about 6000 at eps = 1e-3). An initial estimation error that peaks is not covered
(the impulse bound takes the fast part to be ``A_f`` alone): the search says so.

The paper's design
------------------
:func:`paper_coupling_ratio`: the gain of ``-(rho / eps^2) nu`` in ``eps eta_beta'``
against ``A0``, ``|rho| ||Pi|| lambda_max(M) / (eps^2 ||A0|| inf u1^c)``: it grows like
``1/eps^2``, so no eps-uniform bound exists and the caveat stays, with this number in it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..closed_loop import FILTER_AT, initial_state
from ..observer import fast_matrix, observer_coefficients
from ..reference import disturbance_derivatives
from ..scenario import CHANNELS, Scenario
from .bisection import log_bisect
from .carrier_constants import (FilterConstants, angle_lipschitz, command_rate_gain,
                                filter_constants, thrust_floor)
from .construction import Construction
from .excluded import ExcludedTerm
from .plant_eps import (EPS_HI, LMI_TOL, InitialErrors, PlantEpsStar, comparison_system,
                        constant_inputs, domain_factors, eta_index, excluded_terms, initial_condition,
                        initial_errors)
from .singular import (ConstantBound, DomainFactor, InitialCondition, LMICertificate, NormBound,
                       SingularSystem, khalil_eps_star, lmi_eps_star)
from .tight import impulse_response, l1_of_response

__all__ = ["ACCELERATION_TERMS", "PAPER_CARRIER_TERMS", "FilterLagBound", "fast_filter_system",
           "fast_filter_eps_star", "filter_lag_bound",
           "FILTER_SPLITS", "FilterConstants", "thrust_floor", "angle_lipschitz", "command_rate_gain", "filter_constants", "filter_system", "filter_initial",
           "filter_eps_star", "filter_lag", "lag_bandwidth", "paper_coupling_ratio", "carrier_design"]

#: Fractions of delta given to ``|beta - beta_f|`` (the rest to ``|beta_f - beta^c|``).
FILTER_SPLITS = (0.25, 0.5, 0.75)
N_SLOW_PAPER, N_SLOW = 8, 10
_Z1, _Z2 = 8, 9
_E2_ROWS = (3, 4, 5)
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
    b, s, w = plant.bounds, plant.weight, consts.omega
    delta_b, delta_z = split * om.delta, (1.0 - split) * om.delta
    c_b = delta_b**2 / float(np.linalg.inv(P_beta)[0, 0])
    sigma_inputs = constant_inputs(scenario, 0.0)[:len(CHANNELS)]  # sigma' per channel, analytic
    _, initial = filter_initial(scenario, s)
    paper_domain = domain_factors(om.rule.P, om.c_e, P_beta, c_b, s)
    base = comparison_system(scenario, b, weight=s)
    A_x = _pad(base.A_x, rows=N_SLOW, cols=N_SLOW)
    A_x[_Z1, _Z2], A_x[_Z2, _Z1], A_x[_Z2, _Z2] = 1.0, -w * w, -2.0 * w
    e2_in = s * _pad(np.eye(N_SLOW_PAPER)[:, list(_E2_ROWS)], rows=N_SLOW)
    z1_row, z2_row = _unit(N_SLOW, _Z1), _unit(N_SLOW, _Z2)
    components = [np.eye(base.N)[[eta_index(ch, k) for ch in range(3)]] for k in range(3)]
    alpha2 = np.eye(base.N)[[eta_index(2, 1)]]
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
        c = (b.k[0] * eps_bar**2, b.k[1] * eps_bar, 1.0)
        how = (f"z2' gets -w^2 nu, |nu| <= {consts.nu_gain:.6g} |tau^c-hat - tau^c| (angle of the "
               f"allocation, inf u1^c {consts.u1_method}), w = {w:g}")
        nu_method = "sampled" if consts.u1_method == "sampled" else "analytic"
        out += [NormBound(f"nu_{k + 1}", "slow", z2_row, "eta", components[k], nu * b.lambda_max_M * c[k],
                          f"{how}: lambda_max(M) {label} |eta_(x,y,alpha),{k + 1}|", nu_method)
                for k, label in enumerate(("k1 eps^2", "k2 eps", "1"))]
        out.append(NormBound("nu_coriolis", "slow", z2_row, "eta", alpha2,
                             nu * b.a * (b.rate_hat + b.rate_true) * eps_bar,
                             f"{how}: a (|w_hat| + |w|) eps |eta_alpha,2|", nu_method))
        return out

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


def _padded(M: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """``M`` in the top-left corner of a rows x cols zero matrix."""
    out = np.zeros((rows, cols))
    out[:M.shape[0], :M.shape[1]] = M
    return out


def fast_filter_system(scenario: Scenario, construction: Construction, P_beta: np.ndarray,
                       consts: FilterConstants, ratio: float, split: float) -> SingularSystem:
    """The comparison system of the filter at ``w = ratio / eps`` (module docstring), with
    ``delta_b = split delta``: slow ``(s e, b)`` (8), fast ``(eta, zeta)`` (14)."""
    plant, om = construction.plant, construction.omega
    b, s, c = plant.bounds, plant.weight, float(ratio)
    delta_b = split * om.delta
    c_b = delta_b**2 / float(np.linalg.inv(P_beta)[0, 0])
    base = comparison_system(scenario, b, weight=s)
    n, N = base.n, base.N + 2
    z1, z2 = base.N, base.N + 1
    A_f = _padded(base.A_f, N, N)
    A_f[z1, z2], A_f[z2, z1], A_f[z2, z2] = 1.0, -c * c, -2.0 * c
    zeta1_row, zeta2_row = np.eye(N)[:, [z1]], np.eye(N)[:, [z2]]
    e2_in = s * np.eye(n)[:, list(_E2_ROWS)]
    components = [np.eye(N)[[eta_index(ch, k) for ch in range(3)]] for k in range(3)]
    alpha2 = np.eye(N)[[eta_index(2, 1)]]
    nu = c * c * consts.nu_gain
    nu_method = "sampled" if consts.u1_method == "sampled" else "analytic"
    how = (f"eps zeta2' gets -c^2 nu, c = {c:g}, |nu| <= {consts.nu_gain:.6g} |tau^c-hat - tau^c| "
           f"(angle of the allocation, inf u1^c {consts.u1_method})")

    def on_eta(t: NormBound) -> NormBound:
        """A term of the 8 + 12 system on the 8 + 14 one (zeta appended to eta)."""
        G = t.input_matrix if t.enters == "slow" else _padded(t.input_matrix, N, t.input_matrix.shape[1])
        S = t.selector if t.acts_on == "x" else _padded(t.selector, t.selector.shape[0], N)
        return dataclasses.replace(t, input_matrix=G, selector=S)

    def terms(eps_bar: float):
        paper = [on_eta(t) for t in base.terms_at(eps_bar)]
        out = list(paper)
        out.append(NormBound(
            "e_beta_filter", "slow", e2_in, "eta", zeta1_row.T, b.lipschitz,
            "|e_beta| <= ell |beta - beta^c| <= ell |b1| + ell |zeta1|, zeta1 = beta_f - beta^c",
            "analytic"))
        out += [NormBound(
            f"rate_{t.label}", "fast", zeta1_row, t.acts_on, t.selector, consts.rate_gain * t.gain,
            f"eps zeta1' gets -eps (d beta^c/d q2)(q2' - q2'_sf), |d beta^c/d q2| <= "
            f"{consts.rate_gain:.6g} (inf u1^c {consts.u1_method}) times [{t.formula}]",
            "sampled" if "sampled" in (t.method, consts.u1_method) else "analytic")
            for t in paper if t.label.startswith(ACCELERATION_TERMS)]
        weights = (b.k[0] * eps_bar**2, b.k[1] * eps_bar, 1.0)
        out += [NormBound(f"nu_{k + 1}", "fast_rate", zeta2_row, "eta", components[k],
                          nu * b.lambda_max_M * weights[k],
                          f"{how}: lambda_max(M) {label} |eta_(x,y,alpha),{k + 1}|", nu_method)
                for k, label in enumerate(("k1 eps^2", "k2 eps", "1"))]
        out.append(NormBound("nu_coriolis", "fast_rate", zeta2_row, "eta", alpha2,
                             nu * b.a * (b.rate_hat + b.rate_true) * eps_bar,
                             f"{how}: a (|w_hat| + |w|) eps |eta_alpha,2|", nu_method))
        return out

    sigma_inputs = tuple(dataclasses.replace(cb, input_matrix=_padded(cb.input_matrix, N, 1))
                         for cb in constant_inputs(scenario, 0.0)[:len(CHANNELS)])
    inputs = sigma_inputs + (ConstantBound(
        "b0_command_rate", "fast", zeta1_row, consts.rate_sup,
        f"eps zeta1' gets -eps beta^c'_sf: sup |beta^c'| = {consts.rate_sup:.6g} along the "
        f"state-feedback field on the domain (sampled, {consts.rate_points} points, jets)", "sampled"),)
    _, paper_initial = filter_initial(scenario, s)
    zeta0 = paper_initial.x0[N_SLOW_PAPER:]       # (beta_f - beta^c, beta_f') at t = 0
    if zeta0[1] != 0.0:
        raise ValueError("the fast filter's zeta2(0) = eps beta_f'(0) must be 0 (the filter starts at rest)")
    eta0 = tuple(np.concatenate([v, [zeta0[0] if k == 0 else 0.0, 0.0]])
                 for k, v in enumerate(paper_initial.eta0))
    labels = paper_initial.labels + (("zeta1 (beta_f - beta^c)", "zeta2 (eps beta_f')")
                                     if paper_initial.labels else ())
    initial = InitialCondition(x0=paper_initial.x0[:N_SLOW_PAPER], eta0=eta0, labels=labels)
    domain = domain_factors(om.rule.P, om.c_e, P_beta, c_b, s)
    return SingularSystem(A_x=base.A_x, A_f=A_f, terms=terms,
                          name=f"plant with the command filter at w = {c:g}/eps",
                          constant_inputs=inputs, domain=domain, initial=initial)


@dataclass(frozen=True)
class FilterLagBound:
    """``|zeta1(t)| = |beta_f - beta^c| <= total`` along the loop for every eps in ``(0, eps_bar]``
    while x stays in Omega (module docstring, :func:`filter_lag_bound`).

    Attributes
    ----------
    eps_bar, ratio : float
    initial : float
        ``|zeta1(0)| = |beta(0) - beta^c(0)|``.
    lag : float
        ``(2 eps_bar / c) sup |beta^c'|``.
    nu : float
        ``sup |nu|`` from the platform observer's a-priori error bound.
    room : float
        ``delta - delta_b``.
    eta : ndarray (9,)
        The a-priori bounds on ``|eta|`` of the platform channels (x, y, alpha; three each).
    """

    eps_bar: float
    ratio: float
    initial: float
    lag: float
    nu: float
    room: float
    eta: np.ndarray

    @property
    def total(self) -> float:
        return self.initial + self.lag + self.nu

    @property
    def holds(self) -> bool:
        return self.total <= self.room


#: Terms that enter the platform observer's error equations (rows of eta of x, y, alpha).
_PLATFORM_FAST_TERMS = ("observer_model",)


def _abs_norm(selector: np.ndarray, bounds: np.ndarray) -> float:
    """A bound on ``|S v|`` for ``|v_i| <= bounds_i``: ``|| |S| bounds ||`` (inf where an
    unbounded entry is reached)."""
    A = np.abs(selector)
    return float(np.linalg.norm([sum(a * b for a, b in zip(row, bounds) if a > 0.0) for row in A]))


def filter_lag_bound(system: SingularSystem, consts: FilterConstants, ratio: float,
                     room: float, eps_bar: float) -> FilterLagBound:
    """:class:`FilterLagBound` of :func:`fast_filter_system` at ``eps_bar`` (module docstring).

    Raises ValueError when a term other than ``observer_model`` enters the platform
    observer's error equations (the a-priori bound would not cover it)."""
    terms = system.terms_at(eps_bar)
    platform = [eta_index(ch, k) for ch in range(3) for k in range(3)]
    for t in terms:
        if t.enters != "slow" and np.any(t.input_matrix[platform]) and t.label not in _PLATFORM_FAST_TERMS:
            raise ValueError(f"{t.label} enters the platform observer's errors: the filter's lag bound does not cover it")
    A0 = system.A_f[:3, :3]
    times, X = impulse_response(A0, np.eye(3))
    L1 = np.array([[float(l1_of_response(times, X[:, :, [m]], np.eye(3)[[k]], per_row=False)[0])
                    for m in range(3)] for k in range(3)])
    initial = system.initial
    peaks = any(np.any(v[platform]) for v in initial.eta0[1:])
    b0 = {c.label: c.bound for c in system.constant_inputs}
    om = next(t for t in terms if t.label == "observer_model")
    eta = np.full(system.N, np.inf)
    for ch in (2, 0, 1):                     # alpha first: x and y see its eta2
        v0 = initial.eta0[0][[eta_index(ch, k) for k in range(3)]]
        hom = np.full(3, np.inf) if peaks else np.max(np.abs(X @ v0), axis=0).reshape(-1)
        drive = L1[:, 2] * b0[f"b0_{CHANNELS[ch]}"]
        if ch < 2:
            drive = drive + L1[:, 1] * om.gain * eta[eta_index(2, 1)]
        eta[[eta_index(ch, k) for k in range(3)]] = hom + eps_bar * drive
    rate = consts.rate_sup + sum(t.gain * _abs_norm(t.selector, eta) for t in terms if t.label.startswith("rate_"))
    nu = sum(t.gain * _abs_norm(t.selector, eta) for t in terms if t.enters == "fast_rate") / ratio**2
    zeta1 = abs(float(initial.eta0[0][system.N - 2]))
    return FilterLagBound(eps_bar=eps_bar, ratio=ratio, initial=zeta1, lag=2.0 * eps_bar * rate / ratio,
                          nu=nu, room=room, eta=eta[platform])


def _lag_cap(system, consts, ratio, room, eps_hi) -> tuple[float, FilterLagBound]:
    """The largest eps_bar <= eps_hi whose :func:`filter_lag_bound` holds (0.0 when none
    does down to 1e-9 eps_hi), and the bound there (at 1e-9 eps_hi when none holds)."""
    def bound(e):
        return filter_lag_bound(system, consts, ratio, room, e)

    if bound(eps_hi).holds:
        return eps_hi, bound(eps_hi)
    lo = 1e-9 * eps_hi
    if not bound(lo).holds:
        return 0.0, bound(lo)
    cap = log_bisect(lambda e: bound(e).holds, lo, eps_hi, rtol=1e-4).lo
    return cap, bound(cap)


def fast_filter_eps_star(scenario: Scenario, construction: Construction, P_beta: np.ndarray,
                         ratio: float, *, splits=FILTER_SPLITS, eps_hi: float = EPS_HI,
                         tol: float = LMI_TOL) -> tuple[PlantEpsStar, FilterLagBound]:
    """eps* of :func:`fast_filter_system` (the family ``w = ratio / eps``, every eps in
    ``(0, eps*]``): the LMI's best over ``splits`` of delta, each capped where its
    :func:`filter_lag_bound` stops holding, and Khalil's on that split; with the lag bound at
    eps* (at the cap when nothing is certified)."""
    consts = filter_constants(scenario, construction)
    best = None
    for split in splits:
        system = fast_filter_system(scenario, construction, P_beta, consts, ratio, split)
        cap, lag = _lag_cap(system, consts, ratio, (1.0 - split) * construction.omega.delta, eps_hi)
        if cap == 0.0:
            lmi = LMICertificate(0.0, False, False, f"not certified: the filter's lag bound |beta_f - beta^c| <= {lag.total:.4g} rad "
                                 f"exceeds delta - delta_b = {lag.room:.4g} rad at every eps",
                                 0.0, "", None, None, (), None, None, None, (), (), bounded=True)
        else:
            lmi = lmi_eps_star(system, eps_hi=cap, tol=tol, eps_check=scenario.observer.eps)
            if lmi.capped and cap < eps_hi:
                lmi = dataclasses.replace(lmi, capped=False, reason=(
                    f"capped by the filter's lag bound: |beta_f - beta^c| <= {lag.total:.4g} rad "
                    f"reaches delta - delta_b = {lag.room:.4g} rad at eps = {cap:.6g}"))
        if lmi.feasible:
            lag = filter_lag_bound(system, consts, ratio, lag.room, lmi.eps_star)
        if best is None or (lmi.feasible and (not best[1].feasible or lmi.eps_star > best[1].eps_star)):
            best = (system, lmi, lag, cap)
    system, lmi, lag, cap = best
    khalil = khalil_eps_star(system, eps_hi=cap) if cap > 0.0 else khalil_eps_star(system, eps_hi=1e-9)
    errors, _ = filter_initial(scenario, construction.plant.weight)
    excluded = tuple(t for t in excluded_terms(scenario) if t.label not in PAPER_CARRIER_TERMS)
    plant = PlantEpsStar(khalil=khalil, lmi=lmi, bounds=construction.plant.bounds,
                         weight=construction.plant.weight,
                         terms=tuple(lmi.terms if lmi.feasible else khalil.terms), excluded=excluded,
                         inputs=system.constant_inputs, domain=system.domain, initial=system.initial,
                         errors=errors, jerk=None, system=system)
    return plant, lag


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


def carrier_design(scenario: Scenario, construction: Construction, P_beta: np.ndarray) -> Construction:
    """``construction`` with the comparison system of the scenario's carrier design: the
    filter's (:func:`filter_eps_star`), or the paper's with the carrier-measurement caveat
    stated in numbers (:func:`paper_coupling_ratio`)."""
    if scenario.observer.carrier == "filter":
        return dataclasses.replace(construction, plant=filter_eps_star(scenario, construction, P_beta))
    u1_inf, how = thrust_floor(construction)
    ratio = paper_coupling_ratio(scenario, u1_inf)
    eps = scenario.observer.eps

    def numbered(t: ExcludedTerm) -> ExcludedTerm:
        if t.label != "beta_measurement":
            return t
        return dataclasses.replace(t, reason=(
            f"{t.reason}. In numbers: the coupling's gain against the carrier observer's A0, "
            f"|rho| max(1, 1/L) lambda_max(M) / (eps^2 ||A0|| inf u1^c), is {ratio:.4g} at the "
            f"configured eps = {eps:g} s (inf u1^c = {u1_inf:.4g} N, {how}) and grows like "
            f"1/eps^2 ({ratio / 4:.4g} at 2 eps, {4 * ratio:.4g} at eps/2); a quadratic composite "
            "Lyapunov function would need a weight ratio of order eps^2 to absorb it, which loses "
            "the O(1) fast-to-slow terms. observer.carrier = 'filter' removes this coupling"))
    plant = dataclasses.replace(construction.plant, excluded=tuple(numbered(t) for t in construction.plant.excluded))
    return dataclasses.replace(construction, plant=plant)
