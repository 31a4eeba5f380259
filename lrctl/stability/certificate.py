"""``lrctl verify``: every constant of the proof of paper §IV, and a check for each hypothesis.

:func:`verify` runs, in order:

1. ``P_e``, ``P_beta`` from ``P A + A^T P = -I`` (and their LMI-sharpened versions, whose
   constants are reported side by side), and the observer channel's constants.
2. ``c_beta = lambda_min(P_beta) delta^2``; the fixed point of ``ell`` and ``c_e`` (16), and
   ``delta_max``. When the fixed point diverges there is no self-consistent Omega_e; the
   checks below are then evaluated on the paper's one-shot construction (``ell`` on the
   domain with ``e = 0``, ``c_e`` from (16)), and say so.
3. The domain's sampled quantities: ``sup/inf u1^c``, ``sup |beta^c|`` (Assumption 2), the
   sampled Lipschitz estimate of e_beta, ``sup |beta^c''|`` and the derived saturation
   levels, and the ``beta^c'''`` bounds of the carrier channel's extended state.
4. Lemma 1's ``d`` range and rate.
5. eps* of the plant's comparison system (Khalil, LMI) in the bounded sense of
   :mod:`lrctl.stability.singular`: for every eps in ``(0, eps*]`` the trajectory from the
   scenario's initial state and estimate stays in Omega despite the non-vanishing
   disturbance derivatives, which is what Theorem 1 needs. With ``empirical=True`` also the
   simulated bracket on ``certificate.eps_grid`` (:mod:`lrctl.empirical`).

Every verdict is a :class:`~lrctl.stability.hypotheses.Check`; :attr:`Certificate.passed`
is their conjunction. What no check can express -- the couplings of the implemented loop
that the comparison system (the paper's idealization) leaves out, and the constants taken
from samples -- is a :class:`Caveat`: in the JSON under ``"caveats"`` and printed by
:func:`lrctl.report.terminal.render_table` in a CAVEATS block under the table; they do not
enter ``passed``.
:meth:`Certificate.to_json` gives the JSON document (:mod:`lrctl.stability.document`)
without NaN or inf (such a number becomes null, with a message saying why).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from ..empirical import EmpiricalBracket, empirical_eps
from ..observer import observer_coefficients
from ..scenario import Scenario
from .document import document
from .domain import (DomainEvaluation, DomainSampler, ThrustBound, beta_c_ddot_sup,
                     carrier_jerk, evaluate_domain, lipschitz_from_thrust, saturation_bounds)
from .hypotheses import Lemma1, lemma1, proof_checks
from .invariant import DeltaMax, FixedPoint, c_beta as c_beta_level, delta_max, fixed_point
from .lyapunov import LyapunovSolution, lyapunov_solution, sharpened_lyapunov
from .observer_constants import ObserverConstants, observer_constants
from .plant_eps import PlantEpsStar, initial_errors, plant_eps_star

__all__ = ["Caveat", "Certificate", "DomainFacts", "EpsStar", "LyapunovConstants", "Omega",
           "Sharpened", "verify"]


@dataclass(frozen=True)
class Sharpened:
    """The constants again with the LMI-sharpened ``P_e`` and ``P_beta`` (same domain rule)."""

    P_e: LyapunovSolution
    P_beta: LyapunovSolution
    c_beta: float
    c_e: float
    lipschitz: float
    fixed_point: FixedPoint
    delta_max: DeltaMax


@dataclass(frozen=True)
class LyapunovConstants:
    """``P_e``, ``P_beta`` of ``P A + A^T P = -I`` (eqs. (11), (12)) and the observer channel's
    constants."""

    P_e: LyapunovSolution
    P_beta: LyapunovSolution
    observer: ObserverConstants


@dataclass(frozen=True)
class Omega:
    """The invariant set Omega = Omega_e x Omega_beta and how it was built.

    Attributes
    ----------
    delta : float
        The bound on ``|beta~1|`` that ``Omega_beta`` guarantees [rad].
    c_e, c_beta : float
        The levels of ``Omega_e = {e^T P_e e <= c_e}`` and ``Omega_beta``.
    domain_source : str
        ``"fixed point"`` or the one-shot construction when the fixed point diverged.
    fixed_point : FixedPoint
    delta_max, delta_max_direction : DeltaMax
        With the proof's Lipschitz bound and with the direction-exact one
        (:func:`~lrctl.stability.domain.lipschitz_from_thrust`).
    u1_bound : float
        Analytic bound on ``sup u1^c`` on the domain.
    lipschitz, lipschitz_direction : float
        The analytic ell of (14) on the domain, and the direction-exact one.
    """

    delta: float
    c_e: float
    c_beta: float
    domain_source: str
    fixed_point: FixedPoint
    delta_max: DeltaMax
    delta_max_direction: DeltaMax
    u1_bound: float
    lipschitz: float
    lipschitz_direction: float

    def lipschitz_summary(self, evaluation: DomainEvaluation, scenario: Scenario) -> dict:
        """Every estimate of ell side by side (the ``lipschitz_e_beta`` block of the JSON)."""
        return {
            "analytic": self.lipschitz, "sampled": evaluation.lipschitz,
            "direction_exact": self.lipschitz_direction,
            "first_iterate": self.fixed_point.first.lipschitz,
            "formula_with_sampled_u1": lipschitz_from_thrust(evaluation.u1_sup, scenario),
            "formula": "sup u1 sqrt(1 + rod_length^2) / lambda_min(M), sup u1 from the analytic "
                       "bound, on the domain with c_e (first_iterate: on e = 0)",
        }


@dataclass(frozen=True)
class DomainFacts:
    """What was sampled or derived on the domain Omega.

    Attributes
    ----------
    evaluation : DomainEvaluation
    beta_c_ddot : float
        Sampled ``sup |beta^c''|``.
    beta_c_ddot_points : int
    saturation : tuple of SaturationBound
    initial_levels : (float, float)
        ``V_e(0)``, ``V_beta(0)``.
    """

    evaluation: DomainEvaluation
    beta_c_ddot: float
    beta_c_ddot_points: int
    saturation: tuple
    initial_levels: tuple


@dataclass(frozen=True)
class EpsStar:
    """The eps* bracket: Khalil <= LMI (certified) <= empirical (None when not run)."""

    khalil: float
    lmi: float
    empirical: float | None


@dataclass(frozen=True)
class Certificate:
    """Everything :func:`verify` computed, grouped by concept.

    Attributes
    ----------
    scenario : Scenario
        The scenario with the ``delta``/``eps`` overrides applied.
    eps : float
    lyapunov : LyapunovConstants
    omega : Omega
    domain : DomainFacts
    lemma1 : Lemma1
    plant : PlantEpsStar
        The comparison system and its Khalil and LMI eps*.
    empirical : EmpiricalBracket or None
    sharpened : Sharpened
    checks : tuple of Check
    caveats : tuple of Caveat
        What the certificate does not cover (findings about the proof, not checks:
        :attr:`passed` does not depend on them).
    timings : dict
        Wall time of each stage [s].

    Examples
    --------
    >>> import lrctl
    >>> cert = lrctl.verify(lrctl.load_scenario("analysis/certifiable.toml"))
    >>> cert.passed, len(cert.checks), cert.failed
    (True, 23, ())
    >>> print(f"{cert.eps_star.khalil:.2g} <= {cert.eps_star.lmi:.2g}")
    0.00011 <= 0.0024
    >>> cert.to_json()["schema_version"]
    1
    """

    scenario: Scenario
    eps: float
    lyapunov: LyapunovConstants
    omega: Omega
    domain: DomainFacts
    lemma1: Lemma1
    plant: PlantEpsStar
    empirical: EmpiricalBracket | None
    sharpened: Sharpened
    checks: tuple
    caveats: tuple = ()
    timings: dict = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        """Every check passed."""
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple:
        """The checks that failed."""
        return tuple(c for c in self.checks if not c.passed)

    @property
    def delta(self) -> float:
        return self.omega.delta

    @property
    def eps_star(self) -> EpsStar:
        """Khalil's and the LMI's certified eps*, and the empirical one."""
        return EpsStar(self.plant.khalil.eps_star, self.plant.lmi.eps_star,
                       self.empirical.eps_star if self.empirical else None)

    def to_json(self) -> dict:
        """The JSON document as plain Python data (:func:`lrctl.stability.document.document`).

        Lists, floats, ints, bools, strings and None only; a NaN or inf is written as None
        with a line in ``messages`` saying where, so ``json.dumps(doc, allow_nan=False)``
        always succeeds.
        """
        return document(self)


@dataclass(frozen=True)
class Caveat:
    """A limitation of the certificate, reported next to the checks but not as one.

    Attributes
    ----------
    name : str
    reference : str
        Where in the paper the idealization sits.
    detail : str
        The finding, precisely.
    """

    name: str
    reference: str
    detail: str


def caveats(plant: PlantEpsStar, evaluation: DomainEvaluation, jet_points: int) -> tuple:
    """What the certificate does not cover: the couplings of the implemented loop that the
    comparison system leaves out (:func:`~lrctl.stability.plant_eps.excluded_terms`), and the
    constants it takes from samples."""
    out = [Caveat(f"comparison system leaves out {t.label}", t.reference or "Theorem 1",
                  f"{t.reason}. [{t.formula}]") for t in plant.excluded]
    sampled = [t for t in plant.terms if t.method == "sampled"]
    sampled += [c for c in plant.inputs if c.method == "sampled"]
    names = ", ".join(dict.fromkeys(getattr(t, "label") for t in sampled))
    out.append(Caveat(
        "sampled constants are used as bounds", "eq. (14), Lemma 2",
        f"the eps* certificate uses sampled suprema as if they were bounds: {names} "
        f"(K_c of the attitude allocation over {plant.bounds.attitude_points} points; the "
        f"reference part and the two sector gains of beta^c''' over {plant.jerk.points} points, "
        "by central differences of the exact beta^c'' along the state-feedback field). A sampled "
        "supremum is a lower estimate of the true one, so these constants are not proven; the "
        f"same holds for sup |beta^c''| behind the varsigma_beta saturation check ({jet_points} "
        f"points) and for Assumption 2 and inf u1^c ({evaluation.n} points). The analytic bounds "
        "take the reference at the points of its time grid only."))
    return tuple(out)


def _validated(scenario: Scenario, delta, eps) -> Scenario:
    """The scenario with the overrides, validated exactly as a loaded file would be."""
    changes = {k: v for k, v in (("certificate.delta", delta), ("observer.eps", eps)) if v is not None}
    return scenario.replace(**changes) if changes else scenario


def initial_levels(scenario: Scenario, P_e: LyapunovSolution, P_beta: LyapunovSolution):
    """``(V_e(0), V_beta(0))`` of the scenario's initial state.

    ``beta~(0) = (beta(0) - beta^c(0), beta_dot(0) - beta^c'(0))`` with ``beta^c'`` exact
    along the state-feedback vector field (:func:`lrctl.stability.plant_eps.initial_errors`).
    """
    errors = initial_errors(scenario)
    e0, b0 = errors.e0, errors.beta_tilde0
    return float(e0 @ P_e.P @ e0), float(b0 @ P_beta.P @ b0)


def verify(scenario: Scenario, *, delta: float | None = None, eps: float | None = None,
           empirical: bool = False,
           progress: Callable | None = None) -> Certificate:
    """Compute every constant of the proof and check every hypothesis.

    Parameters
    ----------
    scenario : Scenario
    delta : float, optional
        Overrides ``certificate.delta``; ``0 < delta < pi/2``.
    eps : float, optional
        Overrides ``observer.eps``; ``eps > 0``.
    empirical : bool, optional
        Also sweep ``certificate.eps_grid`` in simulation (slow: one ehgo run per eps).
    progress : callable, optional
        ``progress(i, n, run)`` after each run of the sweep.

    Returns
    -------
    Certificate
        Failed hypotheses and infeasible LMIs are results, not exceptions.

    Raises
    ------
    ConfigError
        For an invalid ``delta`` or ``eps``.

    Examples
    --------
    The default scenario fails, and says why (docs/theory.md explains each finding):

    >>> import lrctl
    >>> cert = lrctl.verify(lrctl.default_scenario())
    >>> cert.passed
    False
    >>> cert.failed[0].name, cert.failed[0].reference
    ('fixed point of ell and c_e converges', 'eq. (16)')
    >>> print(f"delta_max = {cert.omega.delta_max.value:.2g} rad")
    delta_max = 0.00074 rad
    """
    sc = _validated(scenario, delta, eps)
    delta, eps = sc.certificate.delta, sc.observer.eps
    timings = {}
    clock = time.perf_counter()

    def lap(name):
        nonlocal clock
        now = time.perf_counter()
        timings[name] = now - clock
        clock = now

    A_e, A_beta = sc.gains.platform_matrix(), sc.gains.carrier_matrix()
    P_e = lyapunov_solution(A_e, name="A_e")
    P_beta = lyapunov_solution(A_beta, name="A_beta")
    rho = observer_coefficients(sc.observer.poles)
    obs = observer_constants(rho, eps=eps)
    lap("lyapunov_and_observer")

    sampler = DomainSampler(sc, P_e.P)
    grid = sampler.grid
    cb = c_beta_level(P_beta, delta)
    fp = fixed_point(sc, P_e, delta, grid=grid, sampler=sampler)
    dmax = delta_max(sc, P_e, grid=grid)
    dmax_dir = delta_max(sc, P_e, grid=grid, direction=True)
    c_e, u1_bound, source = _domain_level(sc, fp, P_e, grid)
    lap("invariant_set")

    samples = sampler(c_e, delta)
    ev = evaluate_domain(samples, sc)
    ell = lipschitz_from_thrust(u1_bound, sc)
    ell_direction = lipschitz_from_thrust(u1_bound, sc, direction=True)
    bcdd, bcdd_n = beta_c_ddot_sup(sc, samples, P_beta.P, cb)
    sat = saturation_bounds(sc, P_e.P, c_e, P_beta.P, cb, bcdd, f"sampled ({bcdd_n} points, jets)")
    lem = lemma1(P_e, P_beta, ell)
    levels = initial_levels(sc, P_e, P_beta)
    jerk = carrier_jerk(sc, samples, P_e.P, c_e, P_beta.P, cb)
    lap("domain")

    plant = plant_eps_star(sc, P_e, c_e, ell, samples, P_beta=P_beta, c_beta=cb, jerk=jerk)
    lap("eps_star")

    sharp_e = sharpened_lyapunov(A_e, name="A_e")
    sharp_b = sharpened_lyapunov(A_beta, name="A_beta")
    sharp_fp = fixed_point(sc, sharp_e, delta, grid=grid)
    sharp_c_e, sharp_u1, _ = _domain_level(sc, sharp_fp, sharp_e, grid)
    sharp = Sharpened(P_e=sharp_e, P_beta=sharp_b, c_beta=c_beta_level(sharp_b, delta),
                      c_e=sharp_c_e, lipschitz=lipschitz_from_thrust(sharp_u1, sc),
                      fixed_point=sharp_fp, delta_max=delta_max(sc, sharp_e, grid=grid))
    lap("sharpened")

    bracket = None
    if empirical:
        bracket = empirical_eps(sc, c_e=c_e, c_beta=cb, progress=progress)
        lap("empirical")

    checks = proof_checks(sc, delta=delta, eps=eps, P_e=P_e, P_beta=P_beta, obs=obs, fp=fp,
                          dmax=dmax, source=source, ev=ev, u1_bound=u1_bound, ell=ell,
                          sat=sat, lem=lem, levels=levels, c_e=c_e, c_beta=cb, plant=plant,
                          bracket=bracket)
    omega = Omega(delta=delta, c_e=c_e, c_beta=cb, domain_source=source, fixed_point=fp,
                  delta_max=dmax, delta_max_direction=dmax_dir, u1_bound=u1_bound,
                  lipschitz=ell, lipschitz_direction=ell_direction)
    return Certificate(
        scenario=sc, eps=eps, lyapunov=LyapunovConstants(P_e, P_beta, obs), omega=omega,
        domain=DomainFacts(ev, bcdd, bcdd_n, sat, levels), lemma1=lem, plant=plant,
        empirical=bracket, sharpened=sharp, checks=tuple(checks),
        caveats=caveats(plant, ev, bcdd_n), timings=timings)


def _domain_level(sc: Scenario, fp: FixedPoint, P_e: LyapunovSolution, grid):
    """``(c_e, u1 bound on its domain, source)`` of the domain the checks are evaluated on.

    The fixed point when it converged; otherwise the paper's one-shot construction
    (``c_e`` of (16) with ell on ``e = 0``). Every constant computed on it is a bound over
    that domain, ell included: when the fixed point diverged, ell on the domain exceeds the
    ell that (16) built it from, which is what "not self-consistent" means.
    """
    if fp.converged:
        c_e, source = fp.c_e, "fixed point"
    else:
        c_e = fp.first.c_e_out
        source = "first iterate (fixed point diverged; Omega_e is not self-consistent)"
    return c_e, ThrustBound(sc, P_e.P, grid)(c_e), source
