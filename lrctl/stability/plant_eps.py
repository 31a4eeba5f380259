"""eps* of Theorem 1 for the real plant: its comparison system and what it leaves out.

The comparison system (docs/theory.md §6) is built for :mod:`lrctl.stability.singular` and
goes through the same :func:`~lrctl.stability.singular.khalil_eps_star` and
:func:`~lrctl.stability.singular.lmi_eps_star` as the validation case, in their *bounded*
mode: the bounds below hold on Omega = Omega_e x Omega_beta only, and the disturbance
derivatives do not vanish at the origin, so what is certified for ``(0, eps*]`` is that the
trajectory from the scenario's initial state and estimate stays in Omega (where every bound
holds) and enters an O(eps) neighbourhood of the origin -- what Theorem 1 needs -- not merely
that the vanishing part is exponentially stable.

Derivation (platform fed the applied force, ``observer.platform_force = "applied"``)
-----------------------------------------------------------------------------------
Per channel the scaled estimation error is ``eta = (x~1/eps^2, x~2/eps, x~3)`` with
``x~ = chi - chi^`` (true minus estimate: ``(e1, e2, sigma_q)`` for x, y, alpha and
``(beta~1, beta~2, varsigma_beta)`` for beta). With the saturation inactive on the domain
(:mod:`lrctl.stability.hypotheses`), ``|sat(chi^) - chi| <= |chi^ - chi|`` there, so the
bounds below hold for the saturated estimates. Writing the applied force as
``tau(u1^, u3^, beta) = tau^c-hat + M e_beta-hat`` (``e_beta-hat`` is e_beta of (7a) with
the output-feedback allocation), (5) under (10) is exactly ::

    e2'    = -k1 e1 - k2 e2 + e_beta                         (slow in slow, (14))
             + (k1 x~1 + k2 x~2 + x~3)                        (estimates in v, exact)
             + M^-1 (bias(alpha, alpha_dot^) - bias(alpha, alpha_dot))   (Coriolis)
             + (e_beta-hat - e_beta)                           (attitude allocation)
    beta~2' = -k3 beta~1 - k4 beta~2 + k3 x~1 + k4 x~2 + x~3   (carrier channel, exact)

and the observer error ``eps eta' = A0 eta + [0, model mismatch, eps w]`` per channel,
whose mismatch in the platform channels is the Coriolis term again (the observer uses
``alpha_dot^``); ``w`` is the derivative of the extended state.

- ``bias(alpha, w) = (a w^2 s, -a w^2 c + m g, -a g s)``, so the Coriolis difference is
  ``a (w_hat^2 - w^2) (s, -c, 0)`` (``w = alpha_dot``, ``w_hat`` its estimate), and
  ``|M^-1 (s, -c, 0)| = 1/m`` exactly for every alpha.
  ``|w_hat^2 - w^2| <= (|w_hat| + |w|) |w_hat - w|`` with ``|w_hat - w| = eps |eta_alpha,2|``,
  ``|w_hat| <= sat_e2 + sup |alpha_dot^d|`` (the saturated estimate) and
  ``|w| <= sup |alpha_dot^d| + sup_Omega_e |e2_alpha|``.
- ``e_beta-hat - e_beta``: ``|.| <= K_c |tau^c-hat - tau^c|`` with the analytic ``K_c`` of
  :func:`lrctl.intervals.allocation_gain` (valid for every force error; the sampled ratio
  over the domain and random force errors up to the largest the saturation allows is kept
  beside it as a check), and
  ``|tau^c-hat - tau^c| <= lambda_max(M) |k1 x~1 + k2 x~2 + x~3| + a (|w_hat| + |w|) |w_hat - w|``.

Every other bound is analytic. A bound ``|phi| <= sum_i g_i |S_i eta|`` is split into one
term per summand (the singular engine's convention).

The non-vanishing inputs (:func:`constant_inputs`) enter the eta3 row of each channel:

- platform channels: ``w_j = sigma_q,j'``, ``|w_j| <= sum |amplitude| omega`` (analytic);
- carrier channel: ``w_beta = varsigma_beta' = sigma_beta' - beta^c'''``, bounded by the
  analytic bound on ``|sigma_beta'|`` plus the *sampled* sup of ``|beta^c'''|`` along the
  state-feedback vector field over the domain
  (:func:`lrctl.stability.command_derivatives.carrier_jerk`). ``beta^c'''`` does not vanish even on
  the reference (the attitude command's own jerk), so a disturbance-free scenario with a
  moving reference still has a non-vanishing carrier input. Its dependence on the slow
  state is absorbed in the constant bound (a sup over Omega) rather than written as a
  slow-to-fast Lipschitz term: simpler, and conservative.

Omega in the slow coordinates (:func:`domain_factors`): ``x = (s e, beta~)``, so
``Omega_e = {(x_e/s)^T P_e (x_e/s) <= c_e}`` and ``Omega_beta = {beta~^T P_beta beta~ <= c_beta}``.
The initial condition (:func:`initial_condition`): ``x(0) = (s e(0), beta~(0))`` and
``eta(0)`` from the scenario's initial estimate, with ``beta^c(0), beta^c'(0), beta^c''(0)``
exact (jets). An initial error in x~1 or x~2 of any channel makes eta(0) grow like
``1/eps^2`` or ``1/eps``; no level set holds it. The LMI covers an error in x~2 (or x~3)
by the impulse bound of :mod:`lrctl.stability.singular` (Remark 1); an error in x~1, and
Khalil's scalar bound, certify nothing and say so.

Weighting. The slow state is ``x = (s e, beta~)`` with ``s = sqrt(d)``: the composite
Lyapunov function of Lemma 1, without which Khalil's ``alpha1 = 1 - 2 ||P_e G|| ell`` is
negative. No term couples the slow state into the fast equation here (``beta2 = 0``);
``s`` is set to make ``alpha1 = 1/2``. The LMI is invariant under the weighting (its
``P_x`` is full).

The vanishing part is a cascade: the fast alpha channel drives the fast x and y channels
(the Coriolis mismatch), the fast state drives the slow one, and beta~ drives e. A cascade
of exponentially stable parts is stable for every eps, so without Omega the LMI would
certify every candidate; with Omega and the non-vanishing inputs the binding condition is
that the ultimate bound ``gamma_w / alpha`` (O(eps)) and ``V(0)`` fit in the largest level
set of V inside Omega.

What the comparison system leaves out (listed by :func:`excluded_terms`, reported by
``lrctl verify`` as caveats)
------------------------------------------------------------------------------------
- The carrier channel's extended state ``varsigma_beta = sigma_beta - beta^c''`` is not slow
  under output feedback: ``beta^c''`` contains ``q2''``, which contains the derivative of the
  estimation error the control uses (``eta3'``, of order ``|eta|/eps``); so ``w_beta`` contains
  ``eta''``, of order ``|eta|/eps^2``. The comparison system bounds ``beta^c'''`` along the
  state-feedback field only.
- The carrier channel measures ``beta - beta^c-hat`` (the implemented observer), not
  ``beta~1 = beta - beta^c``. The difference ``nu = beta^c - beta^c-hat`` is O(|eta|) and
  enters the scaled error as ``-rho nu / eps^2``, a coupling of order ``|eta| / eps^3``.
- With ``platform_force = "commanded"`` the platform's extended state absorbs
  ``M^-1 (tau - tau^c-hat)``, whose derivative contains ``beta^c-hat'`` (order ``|eta|/eps``):
  the same obstruction in the platform channels. The derivation above is for "applied".

The comparison system is therefore the paper's idealization in these respects (the
extended states are slow and the carrier channel measures ``beta~1``); eps* of it is a
statement about that idealization.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..control import allocate, commanded_force
from ..intervals import allocation_gain
from ..model import mass_terms
from ..observer import fast_matrix, observer_coefficients
from ..reference import ReferenceTrajectory, disturbance_derivatives
from ..scenario import CHANNELS, Scenario
from ..simulation import StateFeedback, initial_state
from .command_derivatives import (JERK_HOW, CarrierJerk, JerkLinearPart, carrier_jerk,
                                   jerk_linear_part)
from .domain import (DomainSamples, ReferenceGrid, attitude_coupling, attitude_rate_sup,
                     ellipsoid_extent, sigma_bounds)
from .excluded import excluded_terms
from .lyapunov import lyapunov_solution
from .singular import (ConstantBound, DomainFactor, InitialCondition, KhalilBound,
                       LMICertificate, NormBound, SingularSystem, khalil_eps_star, lmi_eps_star)

#: Largest eps the searches consider [s].
EPS_HI = 1.0
#: Relative tolerance of the LMI bisection (and of the order check khalil <= lmi).
LMI_TOL = 0.01
N_SLOW, N_FAST = 8, 12
E2_ROWS = (3, 4, 5)
_BETA2_ROW = 7
_BETA1_COL = 6


def eta_index(channel: int, component: int) -> int:
    """Index in eta of ``component`` (0, 1, 2) of ``channel`` (0..3 = x, y, alpha, beta)."""
    return 3 * channel + component


def _rows(n: int, rows) -> np.ndarray:
    out = np.zeros((n, len(rows)))
    out[list(rows), np.arange(len(rows))] = 1.0
    return out


def _select(n: int, cols) -> np.ndarray:
    return _rows(n, cols).T


@dataclass(frozen=True)
class PlantBounds:
    """The constants the comparison system's gains are made of.

    Attributes
    ----------
    lipschitz : float
        ell of (14) on the domain (analytic).
    k : tuple
        ``(k1, k2, k3, k4)``.
    lambda_max_M : float
        ``lambda_max(M)`` (alpha-independent).
    a, m : float
        ``m_Q L`` and ``m_P + m_Q``.
    rate_hat : float
        Bound on ``|alpha_dot^|``: ``sat_e2 + sup |alpha_dot^d|``.
    rate_true : float
        Bound on ``|alpha_dot|`` on the domain: ``sup |alpha_dot^d| + sup_Omega_e |e2_alpha|``.
    attitude_gain : float
        ``K_c`` (analytic, :func:`lrctl.intervals.allocation_gain`).
    attitude_gain_sampled : float
        The sampled ratio of the same quantity (must not exceed ``attitude_gain``).
    attitude_points : int
        Samples behind ``attitude_gain_sampled``.
    force_error_max : float
        Largest ``|tau^c-hat - tau^c|`` the saturation allows (the range K_c was sampled on).
    """

    lipschitz: float
    k: tuple
    lambda_max_M: float
    a: float
    m: float
    rate_hat: float
    rate_true: float
    attitude_gain: float
    attitude_gain_sampled: float
    attitude_points: int
    force_error_max: float


def saturated_command_error(scenario: Scenario, E1, E2) -> float:
    """``k1 |sat_e1 + E1| + k2 |sat_e2 + E2| + |sat_sigma_q + sigma|`` (norms over the three
    channels): a bound on ``|(k1 x~1 + k2 x~2 + x~3)_j|_j`` with the clipped estimates, while
    the true ``|e1_j| <= E1_j``, ``|e2_j| <= E2_j`` (the extents of Omega_e) and
    ``|sigma_j|`` its declared bound, whatever the raw estimates do (peaking included)."""
    g, sat = scenario.gains, scenario.observer.saturation
    return float(g.k1 * np.linalg.norm(sat.e1 + np.asarray(E1)) + g.k2 * np.linalg.norm(sat.e2 + np.asarray(E2))
                 + np.linalg.norm(sat.sigma_q + sigma_bounds(scenario)))


def plant_bounds(scenario: Scenario, P_e: np.ndarray, c_e: float, lipschitz: float,
                 samples: DomainSamples, grid: ReferenceGrid | None = None) -> PlantBounds:
    """Evaluate the constants of the comparison system on the domain ``(P_e, c_e)``.

    ``grid``: the reference grid whose enclosures give ``sup |alpha_dot^d|`` over every time
    (default: the reference at the sample points only).
    """
    p = scenario.plant.as_array()
    m, a, J = mass_terms(p)
    g = scenario.gains
    sat = scenario.observer.saturation
    # The spectrum of M is {m} U eig([[m, -a], [-a, J]]); the 2x2 block's top is >= m.
    lam_M = float(np.linalg.eigvalsh(np.array([[m, -a], [-a, J]]))[-1])
    if grid is not None:
        alpha_dot_d = attitude_rate_sup(grid)
    else:
        alpha_dot_d = float(np.max(np.abs(samples.q_d[:, 1, 2]))) if samples.n else 0.0
    eye = np.eye(6)
    E1 = ellipsoid_extent(P_e, c_e, eye[:3])
    E2 = ellipsoid_extent(P_e, c_e, eye[3:])
    rate_hat = sat.e2 + alpha_dot_d
    rate_true = alpha_dot_d + float(E2[2])
    worst = saturated_command_error(scenario, E1, E2)
    force_max = lam_M * worst + a * (rate_hat + rate_true) * (sat.e2 + float(E2[2]))
    K_sampled, n = attitude_allocation_gain(samples, scenario, force_max)
    return PlantBounds(lipschitz=float(lipschitz), k=(g.k1, g.k2, g.k3, g.k4), lambda_max_M=lam_M,
                       a=float(a), m=float(m), rate_hat=float(rate_hat), rate_true=float(rate_true),
                       attitude_gain=allocation_gain(scenario), attitude_gain_sampled=K_sampled,
                       attitude_points=n, force_error_max=float(force_max))


def attitude_allocation_gain(samples: DomainSamples, scenario: Scenario,
                             force_error_max: float) -> tuple[float, int]:
    """Sampled ``K_c = sup |e_beta-hat - e_beta| / |tau^c-hat - tau^c|`` over the domain.

    At every domain point a force error ``D`` is drawn: a uniform direction and a magnitude
    log-uniform on ``[1e-6, 1] * force_error_max``. ``e_beta-hat`` uses
    ``allocate(tau^c + D)`` and the same true attitude ``beta = beta^c + beta~1``.
    """
    p = scenario.plant.as_array()
    g = scenario.gains
    rng = np.random.default_rng([samples.seed, 1])  # a stream apart from the sampler's
    q1, q2, e, s, qdd = samples.q1, samples.q2, samples.e, samples.sigma, samples.q_d[:, 2]
    alpha = q1[:, 2]
    tau = np.stack(commanded_force(q1[:, 2], q2[:, 2], *e.T, *s.T, *qdd.T, g.k1, g.k2, p), axis=1)
    u1, u3, beta_c = allocate(*tau.T, alpha, p)
    direction = rng.standard_normal(tau.shape)
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    size = force_error_max * 10.0 ** rng.uniform(-6.0, 0.0, size=samples.n)
    D = direction * size[:, None]
    u1_h, u3_h, beta_c_h = allocate(*(tau + D).T, alpha, p)
    beta = beta_c + samples.beta_tilde1
    diff = (attitude_coupling(u1_h, u3_h, beta, beta_c_h, alpha, p)
            - attitude_coupling(u1, u3, beta, beta_c, alpha, p))
    return float(np.max(np.linalg.norm(diff, axis=1) / size)), samples.n


def slow_weight(scenario: Scenario, lipschitz: float) -> float:
    """``s`` with ``2 ||P_e E_e2|| s ell = 1/2`` (Khalil's alpha1 = 1/2), see the module doc.

    ``P_e`` is the Lyapunov solution of ``A_e`` (Khalil's ``P_x`` is built from it), whatever
    matrix shapes Omega_e.
    """
    P_e = lyapunov_solution(scenario.gains.platform_matrix(), name="A_e").P
    return float(1.0 / (4.0 * np.linalg.norm(P_e[:, 3:6], 2) * lipschitz))


def constant_inputs(scenario: Scenario, command_jerk: float,
                    command_jerk_method: str = "sampled",
                    command_jerk_how: str = JERK_HOW["sampled"].format(points="the")
                    ) -> tuple[ConstantBound, ...]:
    """The non-vanishing inputs of the fast equation, one per source (module docstring).

    ``command_jerk`` is ``sup_t |beta^c'''(t, 0, 0)|`` on the reference
    (:attr:`~lrctl.stability.command_derivatives.CarrierJerk.reference`), obtained by
    ``command_jerk_method`` (a provenance tag) as ``command_jerk_how`` says.
    """
    dist = scenario.disturbance
    out = []
    for ch, name in enumerate(CHANNELS):
        column = _rows(N_FAST, [eta_index(ch, 2)])
        out.append(ConstantBound(
            f"b0_{name}", "fast", column, dist.derivative_bound(name, 1),
            f"|d sigma_{name} / dt| <= sum |amplitude| omega = {dist.derivative_bound(name, 1):.6g}",
            "analytic"))
    out.append(ConstantBound(
        "b0_beta_command", "fast", _rows(N_FAST, [eta_index(3, 2)]), command_jerk,
        f"varsigma_beta' = sigma_beta' - beta^c''': sup_t |beta^c'''(t, e = 0, beta~ = 0)| = "
        f"{command_jerk:.6g} on the reference ({command_jerk_how})", command_jerk_method))
    return tuple(out)


def command_jerk_terms(jerk: CarrierJerk, P_e: np.ndarray, c_e: float,
                       P_beta: np.ndarray, c_beta: float, weight: float, *,
                       linear: JerkLinearPart | None = None) -> tuple:
    """The sector bounds of :class:`~lrctl.stability.command_derivatives.CarrierJerk` as fast
    terms on x.

    ``|Delta_e| <= sector_e |zeta_e|`` and ``|Delta_beta| <= sector_beta |zeta_beta|`` with
    ``zeta_e = P_e^{1/2} e / sqrt(c_e)`` (selector ``P_e^{1/2} / (weight sqrt(c_e))`` on the
    ``weight e`` block of x) and ``zeta_beta = P_beta^{1/2} beta~ / sqrt(c_beta)``. They enter
    the eta3 row of the carrier channel (with the minus sign of ``varsigma_beta' =
    sigma_beta' - beta^c'''``, immaterial for a norm bound): the only terms that couple the
    slow state into the fast one.

    ``linear`` (:func:`~lrctl.stability.command_derivatives.jerk_linear_part`): ``Delta_beta``
    is split once more, into ``h0 beta~`` (``h0 = linear.jacobian``), an exact coupling
    (:mod:`lrctl.stability.singular.exact`) entering the eta3 row as ``-h0 beta~``, and the
    residual, bounded by ``linear.bound |zeta_beta|`` (proven, else sampled).
    """
    def root(P):
        w, V = np.linalg.eigh(P)
        return (V * np.sqrt(w)) @ V.T

    S_e = np.zeros((6, N_SLOW))
    S_e[:, :6] = root(P_e) / (weight * np.sqrt(c_e))
    S_b = np.zeros((2, N_SLOW))
    S_b[:, 6:] = root(P_beta) / np.sqrt(c_beta)
    row = _rows(N_FAST, [eta_index(3, 2)])
    how = {part: JERK_HOW[jerk.method(part)].format(points=jerk.points)
           for part in ("sector_e", "sector_beta")}
    return (
        NormBound("command_jerk_e", "fast", row, "x", S_e, jerk.sector_e,
                  f"|beta^c'''(t, e, 0) - beta^c'''(t, 0, 0)| <= {jerk.sector_e:.6g} |zeta_e|, "
                  f"zeta_e = P_e^1/2 e / sqrt(c_e) ({how['sector_e']})", jerk.method("sector_e")),
    ) + (_jerk_beta_exact(linear, row, S_b) if linear is not None else (
        NormBound("command_jerk_beta", "fast", row, "x", S_b, jerk.sector_beta,
                  f"|beta^c'''(t, e, beta~) - beta^c'''(t, e, 0)| <= {jerk.sector_beta:.6g} "
                  f"|zeta_beta|, zeta_beta = P_beta^1/2 beta~ / sqrt(c_beta) ({how['sector_beta']})",
                  jerk.method("sector_beta")),))


def _jerk_beta_exact(linear: JerkLinearPart, row: np.ndarray, S_b: np.ndarray) -> tuple:
    """``Delta_beta = h0 beta~ + r``: the exact term ``-h0 beta~`` and the residual's sector
    (see :func:`command_jerk_terms`)."""
    h0 = np.asarray(linear.jacobian, dtype=float)
    size = float(np.linalg.norm(h0))
    selector = np.zeros((1, N_SLOW))
    if size > 0.0:
        selector[0, 6:] = -h0 / size
    return (
        NormBound("command_jerk_beta_linear", "fast", row, "x", selector, size,
                  f"varsigma_beta' gets -h0 beta~ exactly, h0 = d beta^c'''/d beta~ = "
                  f"({h0[0]:.6g}, {h0[1]:.6g}) at the start of the reference (central differences "
                  "of the jets; any h0 is sound: the residual's bound carries the rest)",
                  "analytic", exact=True),
        NormBound("command_jerk_beta_residual", "fast", row, "x", S_b, linear.bound,
                  f"|beta^c'''(t, e, beta~) - beta^c'''(t, e, 0) - h0 beta~| <= "
                  f"{linear.bound:.6g} |zeta_beta| ({linear.method}: interval bound {linear.proven_text} "
                  f"by the mean value theorem in beta~ over every time and Omega; sampled "
                  f"{linear.sector:.6g} at {linear.points} times, beside it)", linear.method),
    )


def domain_factors(P_e: np.ndarray, c_e: float, P_beta: np.ndarray, c_beta: float,
                   weight: float) -> tuple[DomainFactor, ...]:
    """Omega_e x Omega_beta in the slow coordinates ``x = (weight e, beta~)``."""
    S_e = np.zeros((6, N_SLOW))
    S_e[:, :6] = np.eye(6) / weight
    S_b = np.zeros((2, N_SLOW))
    S_b[:, 6:] = np.eye(2)
    return (DomainFactor("Omega_e", S_e, P_e, c_e),
            DomainFactor("Omega_beta", S_b, P_beta, c_beta))


#: Names of the extended-state components per channel, in eta order.
_COMPONENTS = {"x": ("e1", "e2", "sigma"), "y": ("e1", "e2", "sigma"),
               "alpha": ("e1", "e2", "sigma"), "beta": ("beta~1", "beta~2", "varsigma")}


@dataclass(frozen=True)
class InitialErrors:
    """The scenario's initial state in the coordinates of the proof.

    Attributes
    ----------
    e0 : ndarray (6,)
        ``e(0) = (q1 - q^d, q1_dot - q_dot^d)``.
    beta_tilde0 : ndarray (2,)
        ``(beta - beta^c, beta_dot - beta^c')`` at t = 0 (jets).
    chi0, chi_hat0 : ndarray (12,)
        The true extended state ``(e1, e2, sigma_q, beta~1, beta~2, varsigma_beta)`` and the
        initial estimate, in the observer's order.
    """

    e0: np.ndarray
    beta_tilde0: np.ndarray
    chi0: np.ndarray
    chi_hat0: np.ndarray

    @property
    def error(self) -> np.ndarray:
        """``x~(0) = chi0 - chi_hat0``."""
        return self.chi0 - self.chi_hat0


def initial_errors(scenario: Scenario) -> InitialErrors:
    """:class:`InitialErrors` of the scenario (``beta^c`` and two derivatives by the jets)."""
    x0 = initial_state(scenario, "state")
    qd = ReferenceTrajectory(scenario.reference)(0.0)
    e0 = np.concatenate([x0[0:3] - qd[0], x0[3:6] - qd[1]])
    model = scenario.with_(true_plant=None)  # the certificate is the model's, on [plant]
    _, _, bc, bc_d, bc_dd = StateFeedback(model, disturbance_known=True).carrier_command(0.0, x0)
    sigma = disturbance_derivatives(0.0, scenario.disturbance.as_array(), 0)[0]
    b0 = np.array([x0[6] - bc, x0[7] - bc_d])
    chi0 = np.concatenate([e0, sigma[:3], b0, [sigma[3] - bc_dd]])
    return InitialErrors(e0=e0, beta_tilde0=b0, chi0=chi0,
                         chi_hat0=scenario.simulation.initial_estimate.as_array())


def initial_condition(errors: InitialErrors, weight: float) -> InitialCondition:
    """``x(0) = (weight e(0), beta~(0))`` and ``eta(0) = (x~1/eps^2, x~2/eps, x~3)`` per channel."""
    xt = errors.error
    eta0 = [np.zeros(N_FAST) for _ in range(3)]
    labels = []
    for ch, name in enumerate(CHANNELS):
        # Observer order: e1 (0..2), e2 (3..5), sigma_q (6..8), then beta~1, beta~2, varsigma.
        idx = (ch, 3 + ch, 6 + ch) if ch < 3 else (9, 10, 11)
        for k in range(3):
            eta0[2 - k][eta_index(ch, k)] = xt[idx[k]]
            labels.append(f"x~{k + 1} ({_COMPONENTS[name][k]}_{name})")
    x0 = np.concatenate([weight * errors.e0, errors.beta_tilde0])
    return InitialCondition(x0=x0, eta0=tuple(eta0), labels=tuple(labels))


def comparison_system(scenario: Scenario, bounds: PlantBounds, *, weight: float,
                      inputs: tuple = (), domain: tuple = (),
                      initial: InitialCondition | None = None,
                      extra_terms: tuple = (), exact: bool = False) -> SingularSystem:
    """The comparison system of the module docstring, slow state ``(weight e, beta~)``.

    ``inputs``, ``domain`` and ``initial`` (:func:`constant_inputs`, :func:`domain_factors`,
    :func:`initial_condition`) turn on the bounded mode; without them it is the vanishing
    part alone, certified as if the bounds held everywhere. ``extra_terms`` (eps-independent,
    e.g. :func:`command_jerk_terms`) are appended to the terms. ``exact``: the estimate
    injections ``k2 eps eta2 + eta3`` into e2' (``k4 eps eta2 + eta3`` into beta~2') are exact
    linear couplings (:mod:`lrctl.stability.singular.exact`); the ``k1 eps^2 eta1`` part stays
    a norm bound (exact, it needs a third vertex in eps: 0.4 % of eps* on certifiable.toml).
    """
    g = scenario.gains
    rho = observer_coefficients(scenario.observer.poles)
    A0 = fast_matrix(rho)
    A_x = np.zeros((N_SLOW, N_SLOW))
    A_x[:6, :6] = g.platform_matrix()
    A_x[6:, 6:] = g.carrier_matrix()
    A_f = np.kron(np.eye(4), A0)
    b = bounds
    k1, k2, k3, k4 = b.k
    s = weight
    e2_in = s * _rows(N_SLOW, E2_ROWS)
    coriolis = (b.a / b.m) * (b.rate_hat + b.rate_true)
    alpha2 = _select(N_FAST, [eta_index(2, 1)])
    per_component = [_select(N_FAST, [eta_index(ch, k) for ch in range(3)]) for k in range(3)]
    names = ("x", "y", "alpha")

    def terms(eps_bar: float):
        c = (k1 * eps_bar**2, k2 * eps_bar, 1.0)
        c_beta = (k3 * eps_bar**2, k4 * eps_bar, 1.0)
        out = [NormBound(
            "e_beta", "slow", e2_in, "x", _select(N_SLOW, [_BETA1_COL]), b.lipschitz,
            "|e_beta| <= ell |beta~1| (14), ell = sup u1 sqrt(1 + L^2) / lambda_min(M) "
            "(sup u1: analytic bound, reference on the time grid)",
            "analytic")]
        for ch in range(3):
            for k, label in enumerate(("k1 eps^2 eta1", "k2 eps eta2", "eta3")):
                out.append(NormBound(
                    f"estimate_{names[ch]}_{k + 1}", "slow", s * _rows(N_SLOW, [E2_ROWS[ch]]), "eta",
                    _select(N_FAST, [eta_index(ch, k)]), c[k],
                    f"e2_{names[ch]}' gets {label} exactly (k1 x~1 + k2 x~2 + x~3)", "analytic",
                    exact and k > 0, int(exact and k == 1)))
        out.append(NormBound(
            "coriolis", "slow", s * _rows(N_SLOW, E2_ROWS[:2]), "eta", alpha2, eps_bar * coriolis,
            "|M^-1 (bias(w_hat) - bias(w))| = (a/m)|w_hat^2 - w^2| <= (a/m)(|w_hat| + |w|) eps |eta_alpha,2|",
            "analytic"))
        for k, label in enumerate(("k1 eps^2", "k2 eps", "1")):
            out.append(NormBound(
                f"attitude_{k + 1}", "slow", e2_in, "eta", per_component[k],
                b.attitude_gain * b.lambda_max_M * c[k],
                f"|e_beta-hat - e_beta| <= K_c lambda_max(M) {label} |eta_(x,y,alpha),{k + 1}| "
                "(K_c analytic)", "analytic"))
        out.append(NormBound(
            "attitude_coriolis", "slow", e2_in, "eta", alpha2,
            b.attitude_gain * b.a * (b.rate_hat + b.rate_true) * eps_bar,
            "|e_beta-hat - e_beta| <= K_c a (|w_hat| + |w|) eps |eta_alpha,2| (K_c analytic)",
            "analytic"))
        for k, label in enumerate(("k3 eps^2 eta1", "k4 eps eta2", "eta3")):
            out.append(NormBound(
                f"estimate_beta_{k + 1}", "slow", _rows(N_SLOW, [_BETA2_ROW]), "eta",
                _select(N_FAST, [eta_index(3, k)]), c_beta[k],
                f"beta~2' gets {label} exactly (u2 of (10d))", "analytic",
                exact and k > 0, int(exact and k == 1)))
        out.append(NormBound(
            "observer_model", "fast", _rows(N_FAST, [eta_index(0, 1), eta_index(1, 1)]), "eta",
            alpha2, coriolis,
            "eta2 rows of x, y get M^-1 (bias(w) - bias(w_hat)); divided by eps: "
            "<= (a/m)(|w_hat| + |w|) |eta_alpha,2|",
            "analytic"))
        return out + list(extra_terms)

    return SingularSystem(A_x=A_x, A_f=A_f, terms=terms, name="plant (paper's idealization)",
                          constant_inputs=tuple(inputs), domain=tuple(domain), initial=initial)


@dataclass(frozen=True)
class PlantEpsStar:
    """eps* of the plant's comparison system.

    Attributes
    ----------
    khalil : KhalilBound
    lmi : LMICertificate
    bounds : PlantBounds
    weight : float
        ``s`` of the slow state ``(s e, beta~)``.
    terms : tuple of NormBound
        The terms at the LMI's eps* (at Khalil's when the LMI certified nothing).
    excluded : tuple of ExcludedTerm
    inputs : tuple of ConstantBound
        The non-vanishing inputs (b0).
    domain : tuple of DomainFactor
    initial : InitialCondition
    errors : InitialErrors
    jerk : CarrierJerk
        Sampled bounds on ``beta^c'''`` (reference part and sector gain).
    system : SingularSystem
    jerk_linear : JerkLinearPart or None
        With exact couplings: the linear part of ``beta^c'''`` in ``beta~`` and its
        residual's bound (used by the terms only when the bound is below ``jerk.sector_beta``).
    lmi_norm_bounds : float or None
        When the exact couplings were tried: the LMI's eps* with every coupling a norm
        bound (the system without them), beside ``lmi`` (the larger of the two).
    """

    khalil: KhalilBound
    lmi: LMICertificate
    bounds: PlantBounds
    weight: float
    terms: tuple
    excluded: tuple
    inputs: tuple = ()
    domain: tuple = ()
    initial: InitialCondition | None = None
    errors: InitialErrors | None = None
    jerk: CarrierJerk | None = None
    system: SingularSystem | None = None
    jerk_linear: JerkLinearPart | None = None
    lmi_norm_bounds: float | None = None


def plant_eps_star(scenario: Scenario, P_e: np.ndarray, c_e: float, lipschitz: float,
                   samples: DomainSamples, *, P_beta: np.ndarray, c_beta: float,
                   jerk: CarrierJerk | None = None, eps_hi: float = EPS_HI,
                   tol: float = LMI_TOL, grid: ReferenceGrid | None = None,
                   exact: bool = False) -> PlantEpsStar:
    """Build the comparison system on the domain and run both eps* engines on it.

    Parameters
    ----------
    scenario, P_e, c_e, lipschitz, samples
        The domain (Omega_e = ``{e^T P_e e <= c_e}``), ell on it and samples of it.
    P_beta, c_beta
        Omega_beta.
    jerk : CarrierJerk, optional
        :func:`~lrctl.stability.command_derivatives.carrier_jerk` on ``samples`` (computed if None).
    grid : ReferenceGrid, optional
        For ``sup |alpha_dot^d|`` over every time (:func:`plant_bounds`).
    exact : bool, optional
        Also try exact linear couplings (:func:`comparison_system`, :func:`command_jerk_terms`)
        when the jerk's residual bound is below the sector it replaces; kept when their LMI
        certifies more (:attr:`PlantEpsStar.lmi_norm_bounds`: the other eps*).
    """
    bounds = plant_bounds(scenario, P_e, c_e, lipschitz, samples, grid)
    weight = slow_weight(scenario, lipschitz)
    if jerk is None:
        jerk = carrier_jerk(scenario, samples, P_e, c_e, P_beta, c_beta)
    inputs = constant_inputs(scenario, jerk.reference, jerk.method("reference"),
                             JERK_HOW[jerk.method("reference")].format(points=jerk.points))
    domain = domain_factors(P_e, c_e, P_beta, c_beta, weight)
    errors = initial_errors(scenario)
    initial = initial_condition(errors, weight)
    linear = (jerk_linear_part(scenario, samples, P_e, c_e, P_beta, c_beta,
                               prove_below=jerk.sector_beta) if exact else None)

    def engines(split):
        extra = command_jerk_terms(jerk, P_e, c_e, P_beta, c_beta, weight, linear=split)
        system = comparison_system(scenario, bounds, weight=weight, inputs=inputs, domain=domain,
                                   initial=initial, extra_terms=extra, exact=split is not None)
        return system, khalil_eps_star(system, eps_hi=eps_hi), lmi_eps_star(
            system, eps_hi=eps_hi, tol=tol, eps_check=scenario.observer.eps)

    system, khalil, lmi = engines(None)
    norm_bounds = None
    if linear is not None and linear.bound < jerk.sector_beta:
        candidate = engines(linear)
        norm_bounds = lmi.eps_star
        if candidate[2].eps_star > lmi.eps_star:
            system, khalil, lmi = candidate
    terms = lmi.terms if lmi.feasible else khalil.terms
    return PlantEpsStar(khalil=khalil, lmi=lmi, bounds=bounds, weight=weight, terms=tuple(terms),
                        excluded=excluded_terms(scenario), inputs=inputs, domain=domain,
                        initial=initial, errors=errors, jerk=jerk, system=system,
                        jerk_linear=linear, lmi_norm_bounds=norm_bounds)
