"""One construction of Omega and everything computed on it: the paper's or the tight one.

:func:`build` runs, for a rule of Omega_e (:class:`~lrctl.stability.invariant.OmegaERule`),
a level rule for Omega_beta and a Lipschitz bound, the chain of the proof: the fixed point
of ell and c_e, delta_max, the domain's sampled quantities and saturation levels, Lemma 1,
and eps* of the comparison system on that domain. ``lrctl verify`` builds two:

- ``paper``: (16) with the Lyapunov ``P_e``, ``c_beta = lambda_min(P_beta) delta^2`` and
  ell of (14) (``sup u1 sqrt(1 + L^2) / lambda_min(M)``);
- ``tight`` (:mod:`lrctl.stability.tight`): Boyd's invariant ellipsoid for Omega_e,
  ``c_beta = delta^2 / (P_beta^-1)_11``, the direction-exact ell, and a comparison system
  that keeps its exact linear couplings in the LMI's linear part
  (:mod:`lrctl.stability.singular.exact`).

Both are sound; the tight one is the certificate, the paper's is reported beside it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..intervals import VERIFY_EVALUATIONS, Bounds, ProofDomain, proven_bounds
from ..scenario import Scenario
from .command_derivatives import beta_c_ddot_sup, carrier_jerk
from .domain import (DomainEvaluation, DomainSampler, ReferenceGrid, ThrustBound,
                     evaluate_domain, lipschitz_from_thrust, saturation_bounds)
from .hypotheses import Lemma1, lemma1
from .invariant import (DeltaMax, FixedPoint, OmegaERule, c_beta as c_beta_paper, delta_max,
                        fixed_point, paper_rule)
from .joint import JointCertificate
from .lyapunov import LyapunovSolution
from .plant_eps import EPS_HI, LMI_TOL, PlantEpsStar, eta_index, initial_errors, plant_eps_star
from .singular.cross_term import CrossTermOptions, extended
from .tight import (Ellipsoid, c_beta_tight, invariant_ellipsoid, peak_to_peak,
                    platform_input_matrix)

__all__ = ["Construction", "DomainFacts", "Factor", "Omega", "build", "domain_level", "factors",
           "joint_construction", "paper_construction", "tight_construction"]

#: Relative width of the LMI bisection for the paper's construction, which is reported for
#: comparison only (the certificate's uses LMI_TOL): a coarser bracket halves its solves.
PAPER_TOL = 0.05

#: The Lipschitz formulas, by whether the bound is direction-exact.
LIPSCHITZ_FORMULA = {
    False: "sup u1 sqrt(1 + rod_length^2) / lambda_min(M) (eq. 14)",
    True: "sup u1 sqrt(lambda_max(B^T M(0)^-2 B)), B the thrust direction (direction-exact)",
}


@dataclass(frozen=True)
class Omega:
    """The invariant set Omega = Omega_e x Omega_beta and how it was built.

    Attributes
    ----------
    delta : float
        The bound on ``|beta~1|`` that ``Omega_beta`` guarantees [rad].
    rule : OmegaERule
        ``Omega_e = {e^T rule.P e <= c_e}``, ``c_e = rule.gain (ell delta)^2``.
    c_e, c_beta : float
        The levels of ``Omega_e`` and ``Omega_beta = {beta~^T P_beta beta~ <= c_beta}``.
    c_beta_formula : str
    domain_source : str
        ``"fixed point"`` or the one-shot construction when the fixed point diverged.
    fixed_point : FixedPoint
    delta_max : DeltaMax
    delta_max_direction : DeltaMax
        With the direction-exact ell (the same object as ``delta_max`` when the construction
        already uses it).
    u1_bound : float
        Analytic bound on ``sup u1^c`` on the domain.
    direction : bool
        ell is direction-exact.
    lipschitz : float
        ell on the domain (the construction's bound).
    lipschitz_paper, lipschitz_direction : float
        Both formulas on the same domain.
    ellipsoid : Ellipsoid or None
        Boyd's ellipsoid behind a tight Omega_e (for the joint Omega: the cascade's, kept for
        the comparison of :func:`factors`).
    beta_shape : ndarray (2, 2) or None
        The matrix of ``Omega_beta`` (``P_beta`` or the joint ellipsoid's projection).
    cascade_delta_max : DeltaMax or None
        The cascade's delta_max when this Omega is the joint one (built because the cascade's
        fixed point diverged at delta); None otherwise.
    """

    delta: float
    rule: OmegaERule
    c_e: float
    c_beta: float
    c_beta_formula: str
    domain_source: str
    fixed_point: FixedPoint
    delta_max: DeltaMax
    delta_max_direction: DeltaMax
    u1_bound: float
    direction: bool
    lipschitz: float
    lipschitz_paper: float
    lipschitz_direction: float
    ellipsoid: Ellipsoid | None = None
    cascade_delta_max: DeltaMax | None = None
    beta_shape: np.ndarray | None = None

    def lipschitz_summary(self, evaluation: DomainEvaluation, scenario: Scenario) -> dict:
        """Every estimate of ell side by side (the ``lipschitz_e_beta`` block of the JSON)."""
        return {
            "analytic": self.lipschitz, "sampled": evaluation.lipschitz,
            "direction_exact": self.lipschitz_direction,
            "paper_formula": self.lipschitz_paper,
            "first_iterate": self.fixed_point.first.lipschitz,
            "formula_with_sampled_u1": lipschitz_from_thrust(evaluation.u1_sup, scenario,
                                                             direction=self.direction),
            "formula": LIPSCHITZ_FORMULA[self.direction] + ", sup u1 from the analytic bound "
                       "on the domain (first_iterate: on e = 0)",
        }


@dataclass(frozen=True)
class DomainFacts:
    """What was sampled or derived on the domain Omega.

    Attributes
    ----------
    evaluation : DomainEvaluation
    beta_c_ddot : float
        ``sup |beta^c''|``: the interval bound when ``proven`` has it, else sampled.
    beta_c_ddot_points : int
        Points of the sampled value.
    saturation : tuple of SaturationBound
    initial_levels : (float, float)
        ``e(0)^T P e(0)`` (P of Omega_e) and ``V_beta(0)``.
    proven : lrctl.intervals.Bounds or None
        The domain's suprema by interval branch and bound (:func:`lrctl.intervals.proven_bounds`,
        within :data:`lrctl.intervals.VERIFY_EVALUATIONS` boxes per bound, cached per
        scenario and domain), with the sampled values beside them; None when not computed
        (the paper's construction, reported for comparison only).
    """

    evaluation: DomainEvaluation
    beta_c_ddot: float
    beta_c_ddot_points: int
    saturation: tuple
    initial_levels: tuple
    proven: Bounds | None = None

    @property
    def beta_c_ddot_bound(self):
        """The interval :class:`~lrctl.intervals.Bound` on ``sup |beta^c''|`` (the value used
        when there is one), or None."""
        return None if self.proven is None else self.proven.beta_c_ddot_sup

    @property
    def beta_c_ddot_sampled(self) -> float:
        """The sampled ``sup |beta^c''|`` (over ``beta_c_ddot_points`` points)."""
        b = self.beta_c_ddot_bound
        return self.beta_c_ddot if b is None else b.sampled


@dataclass(frozen=True)
class Construction:
    """Omega, the domain facts, Lemma 1 and eps* of one construction; ``carrier_lag`` is the
    bound on ``|beta_f - beta^c|`` along the loop of the eps-scaled command filter
    (:class:`~lrctl.stability.carrier.FilterLagBound`, part of its certificate; None for
    the other carrier designs)."""

    name: str
    omega: Omega
    domain: DomainFacts
    lemma1: Lemma1
    plant: PlantEpsStar
    carrier_lag: object | None = None


def domain_level(sc: Scenario, fp: FixedPoint, rule: OmegaERule, grid: ReferenceGrid):
    """``(c_e, u1 bound on its domain, source)`` of the domain the checks are evaluated on.

    The fixed point when it converged; otherwise the one-shot construction (the rule's
    ``c_e`` with ell on ``e = 0``). Every constant computed on it is a bound over that
    domain, ell included: when the fixed point diverged, ell on the domain exceeds the ell
    that the rule built it from, which is what "not self-consistent" means.
    """
    if fp.converged:
        c_e, source = fp.c_e, "fixed point"
    else:
        c_e = fp.first.c_e_out
        source = "first iterate (fixed point diverged; Omega_e is not self-consistent)"
    return c_e, ThrustBound(sc, rule.P, grid)(c_e), source


#: The eta components the cross term of the extended LMI acts on
#: (:mod:`~lrctl.stability.singular.cross_term`): eta3 of every channel (x~3, the error of
#: the lumped-disturbance estimate), which enters the slow state with gain 1, the other
#: components with eps or eps^2. On certifiable.toml all twelve certified 4 % more (0.119
#: against 0.114, in the plain posing before the chain), at three times the cost.
CROSS_TERM_COLUMNS = tuple(eta_index(channel, 2) for channel in range(4))


def build(sc: Scenario, name: str, *, rule: OmegaERule, c_beta: float, c_beta_formula: str,
          direction: bool, P_e: LyapunovSolution, P_beta: LyapunovSolution,
          grid: ReferenceGrid, ellipsoid: Ellipsoid | None = None,
          tol: float = LMI_TOL, prove: bool = False,
          budget: int = VERIFY_EVALUATIONS, beta_shape: np.ndarray | None = None,
          cascade_delta_max: DeltaMax | None = None, exact: bool = False,
          lmi_progress: Callable[[int, int], None] | None = None) -> Construction:
    """The chain of the proof on one construction (see the module docstring); ``tol`` is the
    relative width of the LMI's bisection; ``prove``: also bound the domain's suprema by
    interval branch and bound, ``budget`` boxes per bound (:attr:`DomainFacts.proven`);
    ``beta_shape``: the matrix of ``Omega_beta = {beta~^T beta_shape beta~ <= c_beta}``
    (default ``P_beta.P``; Lemma 1 keeps the Lyapunov ``P_beta`` either way);
    ``cascade_delta_max``: stored in :attr:`Omega.cascade_delta_max`; ``exact``: the
    comparison system keeps its exact linear couplings
    (:func:`~lrctl.stability.plant_eps.plant_eps_star`), and with
    ``certificate.cross_term_solves`` its LMI is extended by the cross-term LMI
    (``lmi_progress(solves, budget)`` after each of its solves)."""
    delta = sc.certificate.delta
    shape_beta = P_beta.P if beta_shape is None else np.asarray(beta_shape, dtype=float)
    sampler = DomainSampler(sc, rule.P)
    fp = fixed_point(sc, rule, delta, grid=grid, sampler=sampler, direction=direction)
    dmax = delta_max(sc, rule, grid=grid, direction=direction)
    dmax_dir = dmax if direction else delta_max(sc, rule, grid=grid, direction=True)
    c_e, u1_bound, source = domain_level(sc, fp, rule, grid)
    samples = sampler(c_e, delta)
    ev = evaluate_domain(samples, sc)
    bcdd, bcdd_n = beta_c_ddot_sup(sc, samples, shape_beta, c_beta)
    bcdd_method = f"sampled ({bcdd_n} points, jets)"
    jerk = carrier_jerk(sc, samples, rule.P, c_e, shape_beta, c_beta)
    proven = None
    if prove and np.isfinite(c_e):  # a diverged level has no compact domain to search
        proven = proven_bounds(sc, ProofDomain(rule.P, c_e, delta, P_beta=shape_beta, c_beta=c_beta),
                               samples=samples, max_evaluations=budget,
                               carrier_sampled={"beta_c_ddot_sup": bcdd, **jerk.sampled_values()})
        # An interval bound is used in the proof; the samples stay beside it, held against
        # it by the check proven_bounds_consistent. A bound the intervals could not give
        # (None: unbounded on this domain) leaves the sampled value in use.
        second = proven.beta_c_ddot_sup
        if second is not None:
            bcdd = second.value
            bcdd_method = (f"interval (branch and bound, {second.evaluations} boxes; "
                           f"sampled {second.sampled:.6g})")
        jerk = jerk.proven(proven)
    ell_paper = lipschitz_from_thrust(u1_bound, sc)
    ell_direction = lipschitz_from_thrust(u1_bound, sc, direction=True)
    ell = ell_direction if direction else ell_paper
    sat = saturation_bounds(sc, rule.P, c_e, shape_beta, c_beta, bcdd, bcdd_method)
    errors = initial_errors(sc)
    levels = (float(errors.e0 @ rule.P @ errors.e0),
              float(errors.beta_tilde0 @ shape_beta @ errors.beta_tilde0))
    plant = plant_eps_star(sc, rule.P, c_e, ell, samples, P_beta=shape_beta, c_beta=c_beta,
                           jerk=jerk, tol=tol, grid=grid, exact=exact)
    if exact and sc.certificate.cross_term_solves is not None:
        options = CrossTermOptions(sc.certificate.cross_term_solves, CROSS_TERM_COLUMNS,
                                   progress=lmi_progress)
        plant = dataclasses.replace(plant, lmi=extended(plant.system, plant.lmi, options,
                                                        eps_hi=EPS_HI))
    omega = Omega(delta=delta, rule=rule, c_e=c_e, c_beta=c_beta, c_beta_formula=c_beta_formula,
                  domain_source=source, fixed_point=fp, delta_max=dmax,
                  delta_max_direction=dmax_dir, u1_bound=u1_bound, direction=direction,
                  lipschitz=ell, lipschitz_paper=ell_paper, lipschitz_direction=ell_direction,
                  ellipsoid=ellipsoid, cascade_delta_max=cascade_delta_max,
                  beta_shape=shape_beta)
    return Construction(name, omega, DomainFacts(ev, bcdd, bcdd_n, sat, levels, proven),
                        lemma1(P_e, P_beta, ell), plant)


def paper_construction(sc: Scenario, P_e: LyapunovSolution, P_beta: LyapunovSolution,
                       grid: ReferenceGrid) -> Construction:
    """The paper's: (16), ``lambda_min(P_beta) delta^2`` and ell of (14); its LMI eps* to
    :data:`PAPER_TOL`."""
    return build(sc, "paper", rule=paper_rule(P_e), direction=False, P_e=P_e, P_beta=P_beta,
                 c_beta=c_beta_paper(P_beta, sc.certificate.delta),
                 c_beta_formula="lambda_min(P_beta) delta^2", grid=grid, tol=PAPER_TOL)


def tight_rule(sc: Scenario, grid: ReferenceGrid, lipschitz: float) -> tuple[OmegaERule, Ellipsoid]:
    """Boyd's ellipsoid for ``e' = A_e e + B_e e_beta``, its rate chosen to minimize the
    analytic bound on ``sup u1^c`` at the level ``(lipschitz delta)^2``."""
    delta = sc.certificate.delta
    level = (lipschitz * delta) ** 2

    def thrust(Q):
        return ThrustBound(sc, np.linalg.inv(Q), grid)(level)

    ell = invariant_ellipsoid(sc.gains.platform_matrix(), platform_input_matrix(), thrust)
    P = ell.P
    return OmegaERule("tight", 0.5 * (P + P.T), 1.0,
                      "c_e = ell^2 delta^2 for Omega_e = {e^T Q^-1 e <= c_e}, Q Boyd's invariant "
                      f"ellipsoid of a unit peak input (rate a = {ell.rate:.4g})"), ell


def tight_construction(sc: Scenario, P_e: LyapunovSolution, P_beta: LyapunovSolution,
                       grid: ReferenceGrid, *, budget: int = VERIFY_EVALUATIONS,
                       joint: JointCertificate | None = None,
                       lmi_progress: Callable[[int, int], None] | None = None) -> Construction:
    """The tight one: Boyd's Omega_e, ``delta^2 / (P_beta^-1)_11``, direction-exact ell; its
    domain's suprema also by interval branch and bound (``budget`` boxes per bound).

    The ellipsoid's rate is chosen for the first iterate's ell (e = 0) and chosen again for
    the fixed point's ell when that converges (the shape that is best at the level it is
    used at); the second choice is kept only if its fixed point converges too.

    When this cascade's fixed point diverges at delta and the ``joint`` certificate's
    converges, the chain runs on the joint domain instead (:func:`joint_construction`).
    """
    delta = sc.certificate.delta
    c_beta = c_beta_tight(P_beta.P, delta)
    ell0 = lipschitz_from_thrust(ThrustBound(sc, P_e.P, grid)(0.0), sc, direction=True)
    rule, ellipsoid = tight_rule(sc, grid, ell0)
    fp = fixed_point(sc, rule, delta, grid=grid, direction=True)
    if fp.converged:
        again, again_ellipsoid = tight_rule(sc, grid, fp.lipschitz)
        if fixed_point(sc, again, delta, grid=grid, direction=True).converged:
            rule, ellipsoid = again, again_ellipsoid
    elif joint is not None and joint.fixed_point.converged:
        return joint_construction(sc, P_e, P_beta, grid, joint, budget=budget, ellipsoid=ellipsoid,
                                  lmi_progress=lmi_progress,
                                  cascade_delta_max=delta_max(sc, rule, grid=grid, direction=True))
    return build(sc, "tight", rule=rule, direction=True, P_e=P_e, P_beta=P_beta,
                 c_beta=c_beta, c_beta_formula="delta^2 / (P_beta^-1)_11", grid=grid,
                 ellipsoid=ellipsoid, prove=True, budget=budget, exact=True,
                 lmi_progress=lmi_progress)


def joint_construction(sc: Scenario, P_e: LyapunovSolution, P_beta: LyapunovSolution,
                       grid: ReferenceGrid, joint: JointCertificate, *,
                       budget: int = VERIFY_EVALUATIONS, ellipsoid: Ellipsoid | None = None,
                       cascade_delta_max: DeltaMax | None = None,
                       lmi_progress: Callable[[int, int], None] | None = None) -> Construction:
    """The chain on the joint certificate's domain (:mod:`lrctl.stability.joint`): the
    product of the joint ellipsoid's projections, ``{e^T (Q_ee)^-1 e <= (ell delta)^2}`` and
    ``{beta~^T (Q_bb)^-1 beta~ <= delta^2}``, which contains the joint invariant set;
    ``ellipsoid`` and ``cascade_delta_max`` are the cascade's, kept for the comparison."""
    delta = sc.certificate.delta
    return build(sc, "joint", rule=joint.rule, direction=True, P_e=P_e, P_beta=P_beta,
                 c_beta=delta**2, c_beta_formula="delta^2, beta~ projection of the joint ellipsoid",
                 grid=grid, prove=True, budget=budget, beta_shape=joint.beta_shape,
                 ellipsoid=ellipsoid, cascade_delta_max=cascade_delta_max, exact=True,
                 lmi_progress=lmi_progress)


@dataclass(frozen=True)
class Factor:
    """One constant of the proof, paper's construction beside the tight one.

    Attributes
    ----------
    name : str
    paper, tight : float or None
    improvement : float or None
        How many times the tight value is better (``paper / tight`` for a bound,
        ``tight / paper`` for a level or a certified range); None when undefined.
    why : str
        Where the difference comes from.
    """

    name: str
    paper: float | None
    tight: float | None
    improvement: float | None
    why: str


def _better(paper, tight, *, larger_is_better: bool):
    num, den = (tight, paper) if larger_is_better else (paper, tight)
    return float(num / den) if num is not None and den else None


def factors(sc: Scenario, P_e: LyapunovSolution, P_beta: LyapunovSolution,
            tight: Construction, paper: Construction) -> tuple:
    """The side-by-side table of ``lrctl verify`` and the README (see :class:`Factor`)."""
    delta = sc.certificate.delta
    one = lipschitz_from_thrust(1.0, sc), lipschitz_from_thrust(1.0, sc, direction=True)
    A_e, B_e = sc.gains.platform_matrix(), platform_input_matrix()
    K = np.zeros((3, 6))
    for j in range(3):
        K[j, j], K[j, j + 3] = sc.gains.k1, sc.gains.k2
    lam = P_e.lambda_max
    Pinv = np.linalg.inv(P_e.P)
    paper_ext = float(np.sqrt(4.0 * lam**3 * np.max(np.einsum("ij,jk,ik->i", K, Pinv, K))))
    Q = tight.omega.ellipsoid.Q
    boyd_ext = float(np.sqrt(np.max(np.einsum("ij,jk,ik->i", K, Q, K))))
    l1_ext = float(np.max(peak_to_peak(A_e, B_e, K)))
    norm_pb = float(np.linalg.norm(P_e.P @ B_e, 2))
    c_b = paper.omega.c_beta, tight.omega.c_beta
    rows = [
        Factor("ell per unit thrust [1/kg]", one[0], one[1], _better(*one, larger_is_better=False),
               "sqrt(1 + L^2)/lambda_min(M) bounds dM^-1 tau/d beta in every direction; the thrust "
               "moves e_beta along B only: sqrt(lambda_max(B^T M^-2 B))"),
        Factor("ell on e = 0 (first iterate) [m/s^2/rad]", paper.omega.fixed_point.first.lipschitz,
               tight.omega.fixed_point.first.lipschitz,
               _better(paper.omega.fixed_point.first.lipschitz,
                       tight.omega.fixed_point.first.lipschitz, larger_is_better=False),
               "the same sup u1 on e = 0 times the factor above"),
        Factor("Omega_e: sup |k1 e1 + k2 e2| per unit coupling ell delta", paper_ext, boyd_ext,
               _better(paper_ext, boyd_ext, larger_is_better=False),
               "(16) bounds V_e' with lambda_max(P_e) |e| |e_beta| and a ball; Boyd's ellipsoid is "
               "the invariant set of the linear e-system with a peak-bounded input"),
        Factor("  same, peak-to-peak (L1) bound (reported, not used)", paper_ext, l1_ext,
               _better(paper_ext, l1_ext, larger_is_better=False),
               "int |K e^{A_e t} B_e| dt: exact per output from e(0) = 0, but a box, not an "
               "ellipsoid the proof can use as Omega_e"),
        Factor("  ||P_e B_e|| instead of lambda_max(P_e) in (13)", lam, norm_pb,
               _better(lam, norm_pb, larger_is_better=False),
               "e_beta enters e2' only; the factor enters (16) squared, with lambda_max(P_e) "
               "outside"),
        Factor("c_beta [-]", c_b[0], c_b[1], _better(*c_b, larger_is_better=True),
               "lambda_min(P_beta) delta^2 keeps |beta~| <= delta; the coupling needs |beta~1| <= "
               "delta only: delta^2/(P_beta^-1)_11"),
        Factor("delta_max [rad]", paper.omega.delta_max.value, tight.omega.delta_max.value,
               _better(paper.omega.delta_max.value, tight.omega.delta_max.value,
                       larger_is_better=True),
               "the largest delta whose fixed point of ell and c_e converges"),
        Factor("eps* (LMI) [s]", paper.plant.lmi.eps_star, tight.plant.lmi.eps_star,
               _better(paper.plant.lmi.eps_star, tight.plant.lmi.eps_star, larger_is_better=True),
               f"the bounded LMI on each construction's Omega at delta = {delta:g}"),
    ]
    return tuple(rows)
