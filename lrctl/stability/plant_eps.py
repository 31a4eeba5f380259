"""eps* of Theorem 1 for the real plant: its comparison system, and the empirical bracket.

The comparison system (analysis.md §5) is built for :mod:`lrctl.stability.singular` and
goes through the same :func:`~lrctl.stability.singular.khalil_eps_star` and
:func:`~lrctl.stability.singular.lmi_eps_star` as the validation case.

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
- ``e_beta-hat - e_beta``: ``|.| <= K_c |tau^c-hat - tau^c|`` with ``K_c`` *sampled* (the
  ratio over the domain and random force errors up to the largest the saturation allows),
  and ``|tau^c-hat - tau^c| <= lambda_max(M) |k1 x~1 + k2 x~2 + x~3| + a (|w_hat| + |w|) |w_hat - w|``.

Every other bound is analytic. A bound ``|phi| <= sum_i g_i |S_i eta|`` is split into one
term per summand (the singular engine's convention).

Weighting. The slow state is ``x = (s e, beta~)`` with ``s = sqrt(d)``: the composite
Lyapunov function of Lemma 1, without which Khalil's ``alpha1 = 1 - 2 ||P_e G|| ell`` is
negative. No term couples the slow state into the fast equation here (``beta2 = 0``), so
Khalil's bound is ``1/gamma`` for any ``s`` with ``alpha1 > 0``; ``s`` is set to make
``alpha1 = 1/2``. The LMI is invariant under the weighting (its ``P_x`` is full).

The system is a cascade: the fast alpha channel drives the fast x and y channels (the
Coriolis mismatch), the fast state drives the slow one, and beta~ drives e. A cascade of
exponentially stable parts is stable for every eps, so the LMI certifies every candidate
and stops at ``eps_hi`` (``capped``); Khalil's scalar bound cannot see the cascade and
gives ``1/gamma``.

What the comparison system leaves out (listed by :func:`excluded_terms`)
------------------------------------------------------------------------
- The disturbance derivatives ``sigma_q,j'`` and ``sigma_beta'``: constant bounds ``b0`` that do
  not vanish at the origin; they only set the O(eps) ultimate bound and are excluded from the
  exponential-stability certificate.
- The carrier channel's extended state ``varsigma_beta = sigma_beta - beta^c''`` is not slow:
  ``beta^c''`` contains ``q2''``, which contains the derivative of the control's estimation
  error, i.e. ``eta'``, of order ``|eta|/eps``; its derivative ``w_beta`` is of order
  ``|eta|/eps^2``. No bound uniform in eps exists.
- The carrier channel measures ``beta - beta^c-hat`` (the implemented observer), not
  ``beta~1 = beta - beta^c``. The difference ``nu = beta^c - beta^c-hat`` is O(|eta|) and
  enters the scaled error as ``-rho nu / eps^2``, a coupling of order ``|eta| / eps^3``.
- With ``platform_force = "commanded"`` the platform's extended state absorbs
  ``M^-1 (tau - tau^c-hat)``, whose derivative contains ``beta^c-hat'`` (order ``|eta|/eps``):
  the same obstruction in the platform channels. The derivation above is for "applied".

The comparison system is therefore the paper's idealization (the extended states are slow
and the carrier channel measures ``beta~1``); eps* of it is a statement about that
idealization, and the certificate says so with a failed check.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..control import allocate, commanded_force
from ..model import mass_terms
from ..observer import fast_matrix, observer_coefficients
from ..scenario import CHANNELS, Scenario
from .domain import DomainSamples, attitude_coupling, ellipsoid_extent, sigma_bounds
from .lyapunov import LyapunovSolution
from .singular import (KhalilBound, LMICertificate, NormBound, SingularSystem,
                       khalil_eps_star, lmi_eps_star)

#: Largest eps the searches consider [s].
EPS_HI = 1.0
#: Relative tolerance of the LMI bisection (and of the order check khalil <= lmi).
LMI_TOL = 0.01
N_SLOW, N_FAST = 8, 12
_E2_ROWS = (3, 4, 5)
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
        ``K_c`` (sampled).
    attitude_points : int
        Samples behind ``K_c``.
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
    attitude_points: int
    force_error_max: float


def plant_bounds(scenario: Scenario, P_e: LyapunovSolution, c_e: float, lipschitz: float,
                 samples: DomainSamples) -> PlantBounds:
    """Evaluate the constants of the comparison system on the domain ``(P_e, c_e)``."""
    p = scenario.plant.as_array()
    m, a, J = mass_terms(p)
    g = scenario.gains
    sat = scenario.observer.saturation
    # The spectrum of M is {m} U eig([[m, -a], [-a, J]]); the 2x2 block's top is >= m.
    lam_M = float(np.linalg.eigvalsh(np.array([[m, -a], [-a, J]]))[-1])
    alpha_dot_d = float(np.max(np.abs(samples.q_d[:, 1, 2]))) if samples.n else 0.0
    eye = np.eye(6)
    E1 = ellipsoid_extent(P_e.P, c_e, eye[:3])
    E2 = ellipsoid_extent(P_e.P, c_e, eye[3:])
    rate_hat = sat.e2 + alpha_dot_d
    rate_true = alpha_dot_d + float(E2[2])
    sigma = sigma_bounds(scenario)
    worst = (g.k1 * np.linalg.norm(sat.e1 + E1) + g.k2 * np.linalg.norm(sat.e2 + E2)
             + np.linalg.norm(sat.sigma_q + sigma))
    force_max = lam_M * worst + a * (rate_hat + rate_true) * (sat.e2 + float(E2[2]))
    K_c, n = attitude_allocation_gain(samples, scenario, force_max)
    return PlantBounds(lipschitz=float(lipschitz), k=(g.k1, g.k2, g.k3, g.k4), lambda_max_M=lam_M,
                       a=float(a), m=float(m), rate_hat=float(rate_hat), rate_true=float(rate_true),
                       attitude_gain=K_c, attitude_points=n, force_error_max=float(force_max))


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


def slow_weight(P_e: LyapunovSolution, lipschitz: float) -> float:
    """``s`` with ``2 ||P_e E_e2|| s ell = 1/2`` (Khalil's alpha1 = 1/2), see the module doc."""
    return float(1.0 / (4.0 * np.linalg.norm(P_e.P[:, 3:6], 2) * lipschitz))


def comparison_system(scenario: Scenario, bounds: PlantBounds, *, weight: float) -> SingularSystem:
    """The comparison system of the module docstring, slow state ``(weight e, beta~)``."""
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
    e2_in = s * _rows(N_SLOW, _E2_ROWS)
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
                    f"estimate_{names[ch]}_{k + 1}", "slow", s * _rows(N_SLOW, [_E2_ROWS[ch]]), "eta",
                    _select(N_FAST, [eta_index(ch, k)]), c[k],
                    f"e2_{names[ch]}' gets {label} exactly (k1 x~1 + k2 x~2 + x~3)", "analytic"))
        out.append(NormBound(
            "coriolis", "slow", s * _rows(N_SLOW, _E2_ROWS[:2]), "eta", alpha2, eps_bar * coriolis,
            "|M^-1 (bias(w_hat) - bias(w))| = (a/m)|w_hat^2 - w^2| <= (a/m)(|w_hat| + |w|) eps |eta_alpha,2|",
            "analytic"))
        for k, label in enumerate(("k1 eps^2", "k2 eps", "1")):
            out.append(NormBound(
                f"attitude_{k + 1}", "slow", e2_in, "eta", per_component[k],
                b.attitude_gain * b.lambda_max_M * c[k],
                f"|e_beta-hat - e_beta| <= K_c lambda_max(M) {label} |eta_(x,y,alpha),{k + 1}| "
                f"(K_c sampled, {b.attitude_points} points)", "sampled"))
        out.append(NormBound(
            "attitude_coriolis", "slow", e2_in, "eta", alpha2,
            b.attitude_gain * b.a * (b.rate_hat + b.rate_true) * eps_bar,
            "|e_beta-hat - e_beta| <= K_c a (|w_hat| + |w|) eps |eta_alpha,2| (K_c sampled)", "sampled"))
        for k, label in enumerate(("k3 eps^2 eta1", "k4 eps eta2", "eta3")):
            out.append(NormBound(
                f"estimate_beta_{k + 1}", "slow", _rows(N_SLOW, [_BETA2_ROW]), "eta",
                _select(N_FAST, [eta_index(3, k)]), c_beta[k],
                f"beta~2' gets {label} exactly (u2 of (10d))", "analytic"))
        out.append(NormBound(
            "observer_model", "fast", _rows(N_FAST, [eta_index(0, 1), eta_index(1, 1)]), "eta",
            alpha2, coriolis,
            "eta2 rows of x, y get M^-1 (bias(w) - bias(w_hat)); divided by eps: "
            "<= (a/m)(|w_hat| + |w|) |eta_alpha,2|",
            "analytic"))
        return out

    return SingularSystem(A_x=A_x, A_f=A_f, terms=terms, name="plant (paper's idealization)")


@dataclass(frozen=True)
class ExcludedTerm:
    """A coupling of the real loop that the comparison system leaves out.

    Attributes
    ----------
    label, formula, reason : str
    bound : float or None
        Its constant bound when it has one (a ``b0``), else None.
    covered_by : str
        ``"ultimate bound"`` (constant, only sets the O(eps) neighbourhood) or
        ``"not covered"`` (state-dependent, no eps-uniform bound).
    """

    label: str
    formula: str
    reason: str
    bound: float | None
    covered_by: str


def excluded_terms(scenario: Scenario) -> tuple[ExcludedTerm, ...]:
    """The couplings left out of :func:`comparison_system`, with their formulas."""
    dist = scenario.disturbance
    out = [ExcludedTerm(
        f"b0_{ch}", f"|d sigma_{ch} / dt| <= sum |amplitude| omega = {dist.derivative_bound(ch, 1):.6g}",
        "constant; does not vanish at the origin: sets the O(eps) ultimate bound only",
        dist.derivative_bound(ch, 1), "ultimate bound") for ch in CHANNELS]
    out.append(ExcludedTerm(
        "varsigma_beta_rate", "w_beta = sigma_beta' - beta^c''', beta^c''' contains eta'' ~ |eta|/eps^2",
        "varsigma_beta = sigma_beta - beta^c'' is not a slow signal under output feedback: beta^c'' "
        "contains q2'', hence the derivative of the estimation error in the control", None,
        "not covered"))
    out.append(ExcludedTerm(
        "beta_measurement", "eps eta_beta' gets -rho nu / eps^2, nu = beta^c - beta^c-hat = O(|eta|)",
        "the carrier observer measures beta - beta^c-hat, not beta~1: a fast-to-fast coupling of "
        "order |eta| / eps^3", None, "not covered"))
    if scenario.observer.platform_force != "applied":
        out.append(ExcludedTerm(
            "commanded_force", "sigma_q-hat tracks sigma_q + M^-1 (tau - tau^c-hat) + ...",
            "with the commanded force fed to the platform observer its extended state contains "
            "beta^c-hat, whose derivative is of order |eta|/eps; the derivation is for 'applied'",
            None, "not covered"))
    return tuple(out)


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
    """

    khalil: KhalilBound
    lmi: LMICertificate
    bounds: PlantBounds
    weight: float
    terms: tuple
    excluded: tuple


def plant_eps_star(scenario: Scenario, P_e: LyapunovSolution, c_e: float, lipschitz: float,
                   samples: DomainSamples, *, eps_hi: float = EPS_HI,
                   tol: float = LMI_TOL) -> PlantEpsStar:
    """Build the comparison system on the domain and run both eps* engines on it."""
    bounds = plant_bounds(scenario, P_e, c_e, lipschitz, samples)
    weight = slow_weight(P_e, lipschitz)
    system = comparison_system(scenario, bounds, weight=weight)
    khalil = khalil_eps_star(system, eps_hi=eps_hi)
    lmi = lmi_eps_star(system, eps_hi=eps_hi, tol=tol)
    terms = lmi.terms if lmi.feasible else khalil.terms
    return PlantEpsStar(khalil=khalil, lmi=lmi, bounds=bounds, weight=weight, terms=tuple(terms),
                        excluded=excluded_terms(scenario))


# --------------------------------------------------------------------------- empirical


@dataclass(frozen=True)
class EmpiricalRun:
    """One ehgo simulation of the sweep.

    ``inside`` means: status "ok", ``V_e <= c_e`` and ``V_beta <= c_beta`` at every output
    sample. ``t_exit`` is the first time it failed (None when inside).
    """

    eps: float
    status: str
    inside: bool
    V_e_max: float | None
    V_beta_max: float | None
    t_exit: float | None
    message: str


@dataclass(frozen=True)
class EmpiricalBracket:
    """The empirical eps* on ``certificate.eps_grid``.

    Attributes
    ----------
    eps_star : float or None
        Smallest grid eps whose run diverged or left Omega (None: every run stayed inside,
        so the empirical eps* lies above the grid).
    largest_inside : float or None
        Largest grid eps whose run stayed inside (None: none did).
    runs : tuple of EmpiricalRun
    c_e, c_beta : float
        The levels of Omega the runs were held to.
    """

    eps_star: float | None
    largest_inside: float | None
    runs: tuple
    c_e: float
    c_beta: float


def empirical_eps(scenario: Scenario, *, c_e: float, c_beta: float,
                  progress: Callable[[int, int, EmpiricalRun], None] | None = None) -> EmpiricalBracket:
    """Sweep ``certificate.eps_grid`` (ascending) with ehgo simulations.

    Parameters
    ----------
    scenario : Scenario
    c_e, c_beta : float
        Omega's levels, for ``V_e`` and ``V_beta`` as logged by the simulator (weighted by
        the Lyapunov equation's P_e and P_beta).
    progress : callable, optional
        ``progress(i, n, run)`` after the i-th of n runs (1-based).
    """
    from ..simulation import simulate

    grid = sorted(scenario.certificate.eps_grid)
    runs = []
    for i, eps in enumerate(grid, start=1):
        result = simulate(scenario.replace(**{"observer.eps": float(eps)}), mode="ehgo")
        V_e, V_b = result.series["V_e"], result.series["V_beta"]
        bad = ~((V_e <= c_e) & (V_b <= c_beta))  # NaN counts as outside
        inside = result.ok and not bool(np.any(bad))
        if inside:
            t_exit, why = None, "stayed inside Omega"
        elif np.any(bad):
            t_exit = float(result.t[np.argmax(bad)])
            why = f"left Omega at t = {t_exit:.4g} s"
        else:
            t_exit, why = result.t_stop, result.message
        if not result.ok and why != result.message:
            why = f"{why}; {result.message}"
        run = EmpiricalRun(float(eps), result.status, inside, _finite_max(V_e), _finite_max(V_b),
                           t_exit, why)
        runs.append(run)
        if progress is not None:
            progress(i, len(grid), run)
    failed = [r.eps for r in runs if not r.inside]
    inside = [r.eps for r in runs if r.inside]
    return EmpiricalBracket(eps_star=min(failed) if failed else None,
                            largest_inside=max(inside) if inside else None,
                            runs=tuple(runs), c_e=float(c_e), c_beta=float(c_beta))


def _finite_max(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(x)) if x.size else None

