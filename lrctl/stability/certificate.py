"""``lrctl verify``: every constant of the proof of paper §IV, and a check for each hypothesis.

:func:`verify` runs, in order:

1. ``P_e``, ``P_beta`` from ``P A + A^T P = -I`` (and their LMI-sharpened versions, whose
   constants are reported side by side), and the observer channel's constants.
2. Two constructions of Omega (:mod:`lrctl.stability.construction`): the paper's ((16),
   ``lambda_min(P_beta) delta^2``, ell of (14)) and the tight one (Boyd's invariant
   ellipsoid, ``delta^2 / (P_beta^-1)_11``, the direction-exact ell). On each: the fixed
   point of ell and c_e and ``delta_max`` (when the fixed point diverges there is no
   self-consistent Omega_e; the one-shot construction is then used, and the checks say so),
   the domain's sampled quantities (``sup/inf u1^c``, ``sup |beta^c|``, the sampled
   Lipschitz estimate, ``sup |beta^c''|``, the saturation levels, the ``beta^c'''``
   bounds), Lemma 1's ``d`` range and rate, and eps* of the plant's comparison system
   (Khalil, LMI) in the bounded sense of :mod:`lrctl.stability.singular`.
3. The checks, on the tight construction (the certificate); the paper's numbers are kept
   beside it (:attr:`Certificate.paper`).
4. With ``empirical=True`` the empirical eps* by simulation (:mod:`lrctl.empirical`), held
   to the certified Omega.

Every verdict is a :class:`~lrctl.stability.hypotheses.Check`; :attr:`Certificate.passed`
is their conjunction. What no check can express -- the couplings of the implemented loop
that the comparison system (the paper's idealization) leaves out, and the constants taken
from samples -- is a :class:`Caveat`: in the JSON under ``"caveats"`` and printed by
:func:`lrctl.reporting.terminal.render_table` in a CAVEATS block under the table; they do not
enter ``passed``.
:meth:`Certificate.to_json` gives the JSON document (:mod:`lrctl.stability.document`)
without NaN or inf (such a number becomes null, with a message saying why).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..empirical import EmpiricalBracket, empirical_eps
from ..exceptions import SolverError
from ..observer import observer_coefficients
from ..scenario import Scenario
from .construction import (Construction, DomainFacts, Factor, Omega, domain_level, factors,
                           paper_construction, tight_construction)
from .carrier_design import carrier_design, held_set
from .document import document
from .domain import DomainEvaluation, DomainSampler, lipschitz_from_thrust
from .hypotheses import Lemma1, proof_checks
from .invariant import (DeltaMax, FixedPoint, c_beta as c_beta_level, delta_max, fixed_point,
                        paper_rule)
from .joint import JointCertificate, joint_certificate
from .lyapunov import LyapunovSolution, lyapunov_solution, sharpened_lyapunov
from .observer_constants import ObserverConstants, observer_constants
from .peaking import PeakingInterval, peaking_interval
from .plant_eps import N_FAST, PlantEpsStar, initial_errors
from .provenance import constants, sampled_in_verdict
from .threads import one_blas_thread

__all__ = ["Caveat", "Certificate", "Construction", "DomainFacts", "EpsStar", "Factor",
           "LyapunovConstants", "Omega", "Sharpened", "verify"]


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
class EpsStar:
    """The eps* bracket: Khalil <= LMI (certified) <= empirical (None when not run)."""

    khalil: float
    lmi: float
    empirical: float | None


@dataclass(frozen=True)
class Certificate:
    """Everything :func:`verify` computed, grouped by concept.

    The certificate is the tight construction: :attr:`omega`, :attr:`domain`,
    :attr:`lemma1`, :attr:`plant` and :attr:`eps_star` are its; :attr:`paper` is the paper's
    construction with the same fields, for comparison.

    Attributes
    ----------
    scenario : Scenario
        The scenario with the ``delta``/``eps`` overrides applied.
    eps : float
    lyapunov : LyapunovConstants
    tight, paper : Construction
    empirical : EmpiricalBracket or None
    sharpened : Sharpened
        The paper's construction with the LMI-sharpened Lyapunov matrices.
    checks : tuple of Check
    factors : tuple of Factor
        The constants side by side, paper beside tight, with where each gain comes from.
    caveats : tuple of Caveat
        What the certificate does not cover (findings about the proof, not checks:
        :attr:`passed` does not depend on them).
    timings : dict
        Wall time of each stage [s].
    joint : JointCertificate or None
        The joint (e, beta~) certificate (:mod:`lrctl.stability.joint`); ``tight`` is built on
        its domain (``tight.name == "joint"``) when the cascade's fixed point diverges at
        delta and the joint one converges.
    peaking : PeakingInterval or None
        Khalil and Praly's peaking interval T(eps) against T0 (:mod:`lrctl.stability.peaking`),
        reported beside the impulse bound.

    Examples
    --------
    >>> import lrctl
    >>> cert = lrctl.verify(lrctl.load_scenario(lrctl.example_path("certifiable")))
    >>> cert.passed, len(cert.checks), cert.failed
    (True, 24, ())
    >>> print(f"{cert.eps_star.khalil:.2g} <= {cert.eps_star.lmi:.2g}")
    0.00026 <= 0.14
    >>> lmi = cert.plant.lmi   # the cross-term LMI and its chain (certificate.cross_term_solves)
    >>> print(f"block-diagonal (0, {lmi.extension.a:.2g}], then "
    ...       + ", ".join(f"[{p.a:.3g}, {p.b:.3g}]" for p in (lmi.extension, *lmi.chain)))
    block-diagonal (0, 0.088], then [0.0876, 0.12], [0.12, 0.133], [0.133, 0.138], [0.138, 0.141]
    >>> print(f"paper's construction: {cert.paper.plant.lmi.eps_star:.2g}")
    paper's construction: 0.0078
    >>> cert.to_json()["schema_version"]
    10
    """

    scenario: Scenario
    eps: float
    lyapunov: LyapunovConstants
    tight: Construction
    paper: Construction
    empirical: EmpiricalBracket | None
    sharpened: Sharpened
    checks: tuple
    factors: tuple = ()
    caveats: tuple = ()
    timings: dict = field(default_factory=dict)
    joint: JointCertificate | None = None
    peaking: PeakingInterval | None = None

    @property
    def passed(self) -> bool:
        """Every check passed."""
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple:
        """The checks that failed."""
        return tuple(c for c in self.checks if not c.passed)

    @property
    def sampled_in_verdict(self) -> tuple:
        """Names of the sampled numbers the verdict depends on (empty: none;
        :func:`~lrctl.stability.provenance.sampled_in_verdict`)."""
        return sampled_in_verdict(self.checks, self.plant)

    @property
    def constants(self) -> tuple:
        """The certificate's constants, each with how it was obtained
        (:func:`~lrctl.stability.provenance.constants`)."""
        return constants(self.tight, self.eps_star, self.checks)

    @property
    def cascade_delta_max(self) -> DeltaMax:
        """The cascade's delta_max (Boyd's Omega_e, then Omega_beta), whichever domain the
        chain uses."""
        om = self.tight.omega
        return om.cascade_delta_max if om.cascade_delta_max is not None else om.delta_max

    @property
    def joint_certifies_larger_delta(self) -> bool:
        """The joint certificate's delta_max exceeds the cascade's."""
        return self.joint is not None and (self.joint.delta_max.value
                                           > self.cascade_delta_max.value)

    @property
    def delta(self) -> float:
        return self.tight.omega.delta

    @property
    def omega(self) -> Omega:
        return self.tight.omega

    @property
    def held(self) -> tuple:
        """Omega in the loop's logged coordinates (:func:`~lrctl.stability.carrier_design.held_set`):
        what a simulation of this loop is held to."""
        return held_set(self.scenario, self.tight.plant, self.tight.carrier_lag)

    @property
    def domain(self) -> DomainFacts:
        return self.tight.domain

    @property
    def lemma1(self) -> Lemma1:
        return self.tight.lemma1

    @property
    def plant(self) -> PlantEpsStar:
        return self.tight.plant

    @property
    def eps_star(self) -> EpsStar:
        """Khalil's and the LMI's certified eps* (tight construction), and the empirical one."""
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


def caveats(plant: PlantEpsStar, sampled: tuple, joint_failure: str | None = None) -> tuple:
    """What the certificate does not cover: the couplings of the implemented loop that the
    comparison system leaves out (:func:`~lrctl.stability.plant_eps.excluded_terms`), the
    sampled constants the verdict uses (``sampled``, :func:`sampled_in_verdict`), and why the
    joint (e, beta~) certificate is missing when its SDP had no answer (``joint_failure``)."""
    out = [Caveat(f"comparison system leaves out {t.label}", t.reference or "Theorem 1",
                  f"{t.reason}. [{t.formula}]") for t in plant.excluded]
    if joint_failure is not None:
        out.append(Caveat("joint (e, beta~) certificate not available", "§IV-A",
                          f"{joint_failure}; the cascade construction is used alone"))
    if sampled:
        out.append(Caveat(
            "sampled constants are used as bounds", "eq. (14), Lemma 2",
            "the verdict uses sampled suprema as if they were bounds: " + ", ".join(sampled)
            + ". A sampled supremum is a lower estimate of the true one, so these are not proven "
            + (f"(the beta^c''' parts over {plant.jerk.points} points, by central differences of the "
               "exact beta^c'' along the state-feedback field; " if plant.jerk is not None else
               "(the command filter's inf u1^c and sup |beta^c'|, lrctl.stability.carrier; ")
            + "the rest as their checks say). Every "
            "other constant is analytic, interval-proven or an LMI's (provenance in --json)."))
    return tuple(out)


def _validated(scenario: Scenario, delta, eps) -> Scenario:
    """The scenario with the overrides, validated exactly as a loaded file would be."""
    changes = {k: v for k, v in (("certificate.delta", delta), ("observer.eps", eps)) if v is not None}
    return scenario.replace(**changes) if changes else scenario


@one_blas_thread
def verify(scenario: Scenario, *, delta: float | None = None, eps: float | None = None,
           empirical: bool = False,
           progress: Callable | None = None,
           lmi_progress: Callable[[int, int], None] | None = None) -> Certificate:
    """Compute every constant of the proof and check every hypothesis.

    Parameters
    ----------
    scenario : Scenario
    delta : float, optional
        Overrides ``certificate.delta``; ``0 < delta < pi/2``.
    eps : float, optional
        Overrides ``observer.eps``; ``eps > 0``.
    empirical : bool, optional
        Also find the empirical eps* in simulation (slow: one ehgo run per grid eps, then a
        bisection of the exit from Omega).
    progress : callable, optional
        ``progress(i, n, run)`` after each run of the sweep.
    lmi_progress : callable, optional
        ``lmi_progress(solves, budget)`` after each solve of the cross-term LMI (only with
        ``certificate.cross_term_solves``).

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
    The default scenario passes every check of the comparison system (docs/theory.md
    explains each finding; the caveats say what the certificate does not cover):

    >>> import lrctl
    >>> cert = lrctl.verify(lrctl.default_scenario())
    >>> cert.passed, cert.failed
    (True, ())
    >>> print(f"delta_max = {cert.omega.delta_max.value:.2g} rad (paper: "
    ...       f"{cert.paper.omega.delta_max.value:.2g} rad)")
    delta_max = 0.17 rad (paper: 0.00074 rad)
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
    obs = observer_constants(observer_coefficients(sc.observer.poles), eps=eps)
    lap("lyapunov_and_observer")

    grid = DomainSampler(sc, P_e.P).grid
    errors = initial_errors(sc)
    try:
        joint = joint_certificate(sc, grid, np.concatenate([errors.e0, errors.beta_tilde0]))
        joint_failure = None
    except SolverError as exc:  # the joint certificate is optional: the cascade stands alone
        joint, joint_failure = None, str(exc)
    lap("joint")
    tight = carrier_design(sc, tight_construction(sc, P_e, P_beta, grid, joint=joint,
                                                  lmi_progress=lmi_progress), P_beta.P)
    # The observers' errors peak, not the eps-scaled filter's two states appended after them.
    peaking = peaking_interval(sc, tight, tuple(v[:N_FAST] for v in tight.plant.initial.eta0),
                               eps_hi=max(eps, tight.plant.lmi.eps_star))
    lap("tight")
    paper = paper_construction(sc, P_e, P_beta, grid)
    lap("paper")

    sharp_e = sharpened_lyapunov(A_e, name="A_e")
    sharp_b = sharpened_lyapunov(A_beta, name="A_beta")
    sharp_fp = fixed_point(sc, sharp_e, delta, grid=grid)
    sharp_c_e, sharp_u1, _ = domain_level(sc, sharp_fp, paper_rule(sharp_e), grid)
    sharp = Sharpened(P_e=sharp_e, P_beta=sharp_b, c_beta=c_beta_level(sharp_b, delta),
                      c_e=sharp_c_e, lipschitz=lipschitz_from_thrust(sharp_u1, sc),
                      fixed_point=sharp_fp, delta_max=delta_max(sc, sharp_e, grid=grid))
    lap("sharpened")

    bracket = None
    if empirical:
        bracket = empirical_eps(sc, held_set(sc, tight.plant, tight.carrier_lag), progress=progress)
        lap("empirical")

    checks = tuple(proof_checks(sc, eps=eps, P_e=P_e, P_beta=P_beta, obs=obs, cons=tight,
                                bracket=bracket, joint=joint, peaking=peaking))
    return Certificate(
        scenario=sc, eps=eps, lyapunov=LyapunovConstants(P_e, P_beta, obs), tight=tight,
        paper=paper, empirical=bracket, sharpened=sharp, checks=checks, joint=joint,
        peaking=peaking,
        factors=factors(sc, P_e, P_beta, tight, paper),
        caveats=caveats(tight.plant, sampled_in_verdict(checks, tight.plant), joint_failure),
        timings=timings)
