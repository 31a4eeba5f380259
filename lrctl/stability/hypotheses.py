"""The hypotheses of the proof, each turned into a :class:`Check`.

- Hurwitz matrices: A_e (7a), A_beta (7b) and the observer's A0 (Lemma 2), by eigenvalues.
- Assumption 2: ``sup |beta^c| < pi/2 - delta`` over the domain; and ``u1^c > 0`` there,
  without which (6) has no attitude. Each is decided by its interval bound
  (:mod:`lrctl.intervals`) when that bound is good enough, otherwise by the samples (and the
  check's method says ``sampled``).
- The sampled values within their proven bounds (:func:`consistency_check`).
- Saturation inactive on the domain: every clip level at least the supremum of the
  quantity it clips (then ``|sat(x^) - x| <= |x^ - x|`` inside Omega, which is what lets the
  Lipschitz bounds of :mod:`lrctl.stability.plant_eps` hold for the saturated estimates).
- Lemma 1 with the composite ``V = d V_e + V_beta``, see :func:`lemma1`.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

from .domain import DomainEvaluation, SaturationBound
from .invariant import C_E_CAP
from .lyapunov import LyapunovSolution
from .plant_eps import LMI_TOL


#: What a check's ``id`` looks like: a short snake_case word, stable across releases.
CHECK_ID = re.compile(r"[a-z][a-z0-9]*(?:_[a-z0-9]+)*")


@dataclass(frozen=True)
class Check:
    """A verdict on one hypothesis or constant of the proof.

    Attributes
    ----------
    id : str
        Stable identifier of the check (snake_case, unique within a certificate, e.g.
        ``"delta_below_delta_max"``, ``"saturation_e1"``): what scripts and the report key
        on. ``name`` is the human-readable relation and may be reworded; ``id`` is not.
    name : str
    reference : str
        Where the paper states it: ``"eq. (16)"``, ``"Assumption 2"``, ``"Lemma 1"``, ...
    value, threshold : float or None
        What was computed and what it is held to (None when it could not be computed;
        ``note`` says why).
    passed : bool
    method : str
        How ``value`` was obtained: ``"analytic"``, ``"interval (...)"``,
        ``"sampled (N points)"``, ``"LMI (CLARABEL)"``, ``"simulation"``, ...; its first word
        is the provenance tag (:data:`lrctl.stability.provenance.METHODS`).
    note : str
        The relation tested and anything a reader needs to interpret it.
    cause : dict
        Structured facts behind the verdict, by name, for the checks whose reason needs
        more than value and threshold (plain numbers, strings, bools and lists; empty for
        the others). The keys per ``id``: ``fixed_point_converges``: ``iterations``,
        ``delta``; ``saturation_*``: ``estimate``, ``suggested``, ``required``;
        ``initial_estimation_covered``: ``peaking``; ``eps_certified``: ``lmi_feasible``,
        ``lmi_reason``. A check evaluated on the one-shot domain (the fixed point diverged)
        also has ``domain`` (the domain's source, as in its note).
    """

    id: str = field(kw_only=True)
    name: str
    reference: str
    value: float | None
    threshold: float | None
    passed: bool
    method: str
    note: str = ""
    cause: dict = field(default_factory=dict, kw_only=True, hash=False)

    def __post_init__(self):
        if not isinstance(self.id, str) or not CHECK_ID.fullmatch(self.id):
            raise ValueError(f"Check.id: {self.id!r} is not allowed; allowed: a snake_case word")
        for attr in ("value", "threshold"):
            v = getattr(self, attr)
            if v is not None and not math.isfinite(v):
                object.__setattr__(self, attr, None)
                object.__setattr__(self, "note", f"{self.note}; {attr} was {v!r}".lstrip("; "))
            elif v is not None:
                object.__setattr__(self, attr, float(v))
        object.__setattr__(self, "passed", bool(self.passed))


def hurwitz_check(A, *, name: str, reference: str) -> Check:
    """``max Re eig(A) < 0``; the id is ``<name>_hurwitz`` in lower case (``a_e_hurwitz``)."""
    top = float(np.max(np.linalg.eigvals(np.asarray(A, dtype=float)).real))
    return Check(f"{name} Hurwitz", reference, top, 0.0, top < 0.0, "analytic (eigenvalues)",
                 "max Re(eig) < 0", id=f"{name.lower()}_hurwitz")


def interval_method(bound) -> str:
    """The method text of a check decided by an interval bound (:class:`lrctl.intervals.Bound`)."""
    return f"interval (branch and bound, {bound.evaluations} boxes)"


def _proven_or_sampled(key, name, reference, bound, sampled, threshold, holds, evaluation, note):
    """The check ``key`` decided by the interval ``bound`` when it proves
    ``holds(value, threshold)``; otherwise by the sampled value, marked ``sampled`` and saying
    that it is not proven."""
    if bound is not None and holds(bound.value, threshold):
        return Check(name, reference, bound.value, threshold, True, interval_method(bound),
                     f"{note}; proven over the whole domain, time included (the sampled value "
                     f"is {sampled:.6g} over {evaluation.n} points)", id=key)
    why = "" if bound is None else (
        f"; NOT proven: the interval bound {bound.value:.6g} does not decide it (branch and bound "
        f"stopped on {bound.stopped} after {bound.evaluations} boxes)")
    return Check(name, reference, sampled, threshold, holds(sampled, threshold), evaluation.method,
                 note + why, id=key)


def assumption_2(evaluation: DomainEvaluation, delta: float, proven=None) -> Check:
    """``sup |beta^c| < pi/2 - delta`` over the domain: by the interval bound of ``proven``
    (:class:`lrctl.intervals.Bounds`) when it decides it, else over the samples."""
    return _proven_or_sampled(
        "assumption_2", "sup |beta^c| < pi/2 - delta", "Assumption 2",
        None if proven is None else proven.beta_c_sup, evaluation.beta_c_sup,
        math.pi / 2 - delta, lambda v, t: v < t, evaluation,
        "carrier attitude command stays delta away from horizontal thrust")


def thrust_positive(evaluation: DomainEvaluation, proven=None) -> Check:
    """``inf u1^c > 0`` over the domain: by the interval bound of ``proven`` when it decides
    it, else over the samples."""
    return _proven_or_sampled(
        "thrust_positive", "inf u1^c > 0", "eq. (6)", None if proven is None else proven.u1_inf, evaluation.u1_inf,
        0.0, lambda v, t: v > t, evaluation,
        "the allocation (6) defines beta^c only where u1^c > 0")


def consistency_check(proven, plant_bounds) -> Check:
    """Every sampled value within its proven bound (a failure is a bug, never a finding).

    The interval bounds of ``proven`` against the samples of the same quantity, and the
    analytic K_c against its sampled ratio.
    """
    rows = [] if proven is None else [(n, b.sense, b.sampled, b.value) for n, b in proven.items()
                                      if b.sampled is not None]
    rows.append(("attitude_gain", "sup", plant_bounds.attitude_gain_sampled,
                 plant_bounds.attitude_gain))
    bad = [f"{n}: sampled {s:.6g} {'>' if sense == 'sup' else '<'} proven {v:.6g}"
           for n, sense, s, v in rows if not (s <= v if sense == "sup" else s >= v)]
    note = ("BUG, please report: " + "; ".join(bad)) if bad else (
        "sampled <= proven for every supremum (>= for an infimum): "
        + ", ".join(n for n, *_ in rows))
    return Check("sampled values within the proven bounds", "§IV-A", float(len(bad)), 0.0,
                 not bad, "sampled (against interval and analytic bounds)", note,
                 id="proven_bounds_consistent")


def saturation_reason(b: SaturationBound) -> str:
    """The one-line failure reason of a clip level below what the proof needs (no ``"; "``
    in it: it is the first part of the check's note)."""
    return (f"observer.saturation.{b.name} = {b.level:.6g} is below sup |{b.estimate}| over Omega = "
            f"{b.sup:.6g}, allowed: a level >= {b.sup:.6g} (the saturation must be inactive on "
            f"Omega once the estimates have converged, suggested {b.suggested:.6g})")


def saturation_checks(bounds: Sequence[SaturationBound]) -> list[Check]:
    """One check per clip level: ``sup over the domain <= level``.

    The proof (Khalil and Praly's saturation argument, Remark 1) needs each level above the
    supremum over Omega of the true value of the quantity it clips: after the peaking
    interval the estimates are within O(eps) of the true values, and a level below the
    supremum would clip them inside Omega, where the comparison system assumes it does not.
    A failed check says which level is needed (``cause["required"]``, and the note's first
    sentence, :func:`saturation_reason`). A level that clips the estimate of another quantity
    than its name (the filter design's ``varsigma_beta`` level, on ``sigma_beta^``) says so in
    the check's name and in ``cause["estimate"]``; the id stays the level's.
    """
    out = []
    for b in bounds:
        note = f"sup = {b.formula}; suggested level (margin x sup) = {b.suggested:.6g}"
        what = b.name if b.estimate == b.name else f"{b.name} (clips {b.estimate}^)"
        out.append(Check(
            f"saturation {what} inactive on the domain", "§III-C (peaking)", b.sup, b.level,
            b.inactive, b.method, note if b.inactive else f"{saturation_reason(b)}; {note}",
            id=f"saturation_{b.name}",
            cause={"estimate": b.estimate, "suggested": b.suggested, "required": b.sup}))
    return out


@dataclass(frozen=True)
class Lemma1:
    """Lemma 1's composite Lyapunov function ``V = d V_e + V_beta`` and its rate.

    With ``|e_beta| <= ell |beta~1| <= ell |beta~|`` on Omega, (13) and ``V_beta' = -|beta~|^2``
    give ::

        V' <= -d |e|^2 + 2 d lambda_max(P_e) ell |e| |beta~| - |beta~|^2 = -z^T Q z,
        Q = [[d, -d k], [-d k, 1]],  k = lambda_max(P_e) ell,  z = (|e|, |beta~|),

    negative definite iff ``0 < d < 1/k^2``. With
    ``V <= max(d lambda_max(P_e), lambda_max(P_beta)) |z|^2`` this gives ``V' <= -rate V``,
    ``rate = lambda_min(Q) / max(d lambda_max(P_e), lambda_max(P_beta))``. ``d`` is chosen
    to maximize that rate over the open range (a bounded scalar search in ``log d``).

    Attributes
    ----------
    d_range : (float, float)
        ``(0, 1/k^2)``, open.
    d : float
    rate : float
        Guaranteed exponential rate of V [1/s] (half of it for ``|z|``).
    q_min : float
        ``lambda_min(Q)`` at ``d``.
    lipschitz : float
        The ell used.
    """

    d_range: tuple
    d: float
    rate: float
    q_min: float
    lipschitz: float


def _rate(d: float, k: float, lam_e: float, lam_b: float) -> tuple[float, float]:
    q_min = 0.5 * ((d + 1.0) - math.sqrt((d - 1.0) ** 2 + 4.0 * (d * k) ** 2))
    return q_min / max(d * lam_e, lam_b), q_min


def lemma1(P_e: LyapunovSolution, P_beta: LyapunovSolution, lipschitz: float) -> Lemma1:
    """The admissible range of d, the d of largest guaranteed rate, and that rate."""
    from scipy.optimize import minimize_scalar

    k = P_e.lambda_max * lipschitz
    hi = 1.0 / k**2
    lam_e, lam_b = P_e.lambda_max, P_beta.lambda_max
    # The rate vanishes at both ends of (0, hi); search strictly inside, in log d.
    res = minimize_scalar(lambda s: -_rate(math.exp(s), k, lam_e, lam_b)[0],
                          bounds=(math.log(hi) - 30.0, math.log(hi) - 1e-9), method="bounded",
                          options={"xatol": 1e-10})
    d = math.exp(res.x)
    rate, q_min = _rate(d, k, lam_e, lam_b)
    return Lemma1(d_range=(0.0, hi), d=d, rate=rate, q_min=q_min, lipschitz=float(lipschitz))


def lemma1_check(result: Lemma1) -> Check:
    """The composite V decreases at a positive guaranteed rate."""
    return Check("composite V = d V_e + V_beta decreases", "Lemma 1", result.rate, 0.0,
                 result.rate > 0.0, "analytic",
                 f"d = {result.d:.6g} in (0, {result.d_range[1]:.6g}) maximizes the rate; "
                 "V' <= -rate V", id="lemma1_rate")


#: Largest acceptable residual of ``P A + A^T P + I`` (both solvers).
RESIDUAL_TOL = 1e-8


def _lmi_method(plant) -> str:
    return f"LMI ({plant.lmi.solver})" if plant.lmi.solver else "LMI (no certificate)"


def joint_checks(joint) -> list[Check]:
    """The joint (e, beta~) certificate's own checks, when the chain runs on its domain: the
    eigenvalue re-check of its ellipsoid and the initial state inside the joint set (the
    projections' checks do not imply it)."""
    ell = joint.ellipsoid
    return [
        Check("joint (e, beta~) ellipsoid re-checked", "§IV-A (joint certificate)",
              ell.max_eig_derivative, 0.0, ell.valid, f"LMI (CLARABEL, status {ell.status})",
              f"max eig of [[A^T P + P A + tau C^T C, P B], [B^T P, -tau I]] < 0 by eigvalsh, "
              f"min eig(Q) = {ell.min_eig_Q:.3g} > 0", id="joint_ellipsoid_valid"),
        Check("initial (e, beta~) in the joint set", "Theorem 1", joint.initial_level, 1.0,
              joint.initial_level < 1.0, "analytic",
              "z(0)^T P z(0) / delta^2 < 1 with P of Omega_joint(ell, delta) at the fixed point's ell",
              id="initial_joint_inside"),
    ]


def proof_checks(sc, *, eps, P_e, P_beta, obs, cons, bracket, joint=None,
                 peaking=None) -> list[Check]:
    """Every check of ``lrctl verify`` on one construction (``cons``, a
    :class:`~lrctl.stability.construction.Construction`), in the order of the proof; with
    :func:`joint_checks` of ``joint`` when ``cons`` is built on the joint domain; the note of
    ``initial_estimation_covered`` ends with Khalil and Praly's condition from ``peaking``
    (:class:`~lrctl.stability.peaking.PeakingInterval`) when something peaks.

    When the fixed point diverged, the checks evaluated on the one-shot domain say so in
    their note (``[domain: ...]``).
    """
    om, dom, plant, lem = cons.omega, cons.domain, cons.plant, cons.lemma1
    delta, fp, dmax, source = om.delta, om.fixed_point, om.delta_max, om.domain_source
    ev, u1_bound, ell, sat, levels = dom.evaluation, om.u1_bound, om.lipschitz, dom.saturation, \
        dom.initial_levels
    c_e, c_beta = om.c_e, om.c_beta
    checks = [
        hurwitz_check(sc.gains.platform_matrix(), name="A_e", reference="eq. (7a)"),
        hurwitz_check(sc.gains.carrier_matrix(), name="A_beta", reference="eq. (7b)"),
        hurwitz_check(obs.A0, name="A0", reference="Lemma 2"),
    ]
    for sol, ref, key in ((P_e, "eq. (12)", "lyapunov_p_e"), (P_beta, "eq. (11)", "lyapunov_p_beta")):
        res = max(sol.residual_control, sol.residual_scipy)
        checks.append(Check(f"P for {sol.name} solves P A + A^T P = -I", ref, res, RESIDUAL_TOL,
                            res <= RESIDUAL_TOL, "analytic (control.lyap and SciPy)",
                            "max |P A + A^T P + I| of both solvers", id=key))
    checks += [
        Check("fixed point of ell and c_e converges", "eq. (16)", fp.c_e, C_E_CAP, fp.converged,
              "analytic (iterated)", f"{fp.status}; {fp.message} [{om.rule.formula}]",
              id="fixed_point_converges", cause={"iterations": len(fp.history), "delta": delta}),
        Check("delta <= delta_max", "eq. (16)", delta, dmax.value, delta <= dmax.value,
              "analytic (bisection)", dmax.message, id="delta_below_delta_max"),
        _annotated(Check("sampled sup u1^c <= analytic bound", "eq. (6)", ev.u1_sup, u1_bound,
                         ev.u1_sup <= u1_bound, ev.method, "the analytic bound must contain every sample",
                         id="thrust_bound_holds"), source, fp.converged),
        _annotated(Check("sampled ell <= analytic ell", "eq. (14)", ev.lipschitz, ell, ev.lipschitz <= ell,
                         ev.method, "difference quotients of e_beta in beta~1 against "
                         + ("the direction-exact bound" if om.direction else "sup u1 sqrt(1+L^2)/lambda_min(M)"),
                         id="lipschitz_bound_holds"), source, fp.converged),
        _annotated(assumption_2(ev, delta, dom.proven), source, fp.converged),
        _annotated(thrust_positive(ev, dom.proven), source, fp.converged),
        consistency_check(dom.proven, plant.bounds),
        _annotated(Check("initial e in Omega_e", "Theorem 1", levels[0], c_e, levels[0] < c_e,
                         "analytic", "e(0)^T P e(0) < c_e, P of Omega_e (the interior of Omega)",
                         id="initial_e_inside"), source, fp.converged),
        Check("initial beta~ in Omega_beta", "Theorem 1", levels[1], c_beta, levels[1] < c_beta,
              "analytic (jets for beta^c')",
              f"V_beta(0) < c_beta = {om.c_beta_formula} (the interior of Omega)", id="initial_beta_inside"),
    ]
    if cons.name == "joint" and joint is not None:
        checks += joint_checks(joint)
    checks += [_annotated(c, source, fp.converged) for c in saturation_checks(sat)]
    checks.append(lemma1_check(lem))

    peaking_ = plant.initial.peaking
    kick = plant.lmi.impulse_kick
    covered = not peaking_ or (plant.lmi.feasible and kick is not None)
    if not peaking_:
        note = "x~1 and x~2 exact at t = 0 in every channel, so eta(0) does not depend on eps"
    elif covered:
        note = ("eta(0) grows like 1/eps in " + ", ".join(peaking_) + ", but what the "
                "homogeneous fast solution injects through the couplings has an L1 norm bounded "
                f"uniformly in eps (Remark 1); the LMI level includes its kick {kick:.4g} on "
                "sqrt(V). No saturation level is needed for it beyond the domain-containment "
                "levels checked above")
    else:
        note = ("eta(0) grows like 1/eps^k in " + ", ".join(peaking_) + " and the impulse bound "
                "does not certify it (an error in x~1 gives an L1 injection that grows like "
                "1/eps)")
    if peaking_ and peaking is not None:
        note += "; reported beside it (not the verdict), " + peaking.note
    checks.append(Check(
        "initial estimation error covered", "Theorem 1 / Remark 1", float(len(peaking_)), 0.0,
        covered, "analytic (jets for beta^c, beta^c', beta^c''; impulse L1 bound)", note,
        id="initial_estimation_covered", cause={"peaking": list(peaking_)}))
    k, l = plant.khalil.eps_star, plant.lmi.eps_star
    checks.append(Check(
        "eps* order: Khalil <= LMI", "Theorem 1", k, l, k <= l * (1.0 + LMI_TOL), _lmi_method(plant),
        f"the LMI value is the low end of a bisection bracket of relative width {LMI_TOL}"
        + ("; LMI capped at eps_hi" if plant.lmi.capped else ""), id="eps_order_khalil_lmi"))
    if bracket is not None and bracket.eps_star is not None:
        checks.append(Check(
            "eps* order: LMI <= empirical", "Theorem 1", l, bracket.eps_star, l <= bracket.eps_star,
            "simulation", "empirical: the exit from Omega (or divergence), bisected to "
            f"{bracket.rtol:g} between the grid points around it", id="eps_order_lmi_empirical"))
    checks.append(Check(
        "eps <= certified eps* (LMI)", "Theorem 1", eps, l, plant.lmi.feasible and eps <= l,
        _lmi_method(plant), plant.lmi.reason, id="eps_certified",
        cause={"lmi_feasible": bool(plant.lmi.feasible), "lmi_reason": plant.lmi.reason,
               "configured_solved": bool(plant.lmi.configured is not None
                                         and plant.lmi.configured.solved)}))
    return checks


def domain_suffix(source: str) -> str:
    """What a check evaluated on the one-shot domain appends to its note."""
    return f" [domain: {source}]"


def _annotated(check: Check, source: str, converged: bool) -> Check:
    """``check``, marked as evaluated on the one-shot domain when the fixed point diverged
    (in its note, and as ``cause["domain"]``)."""
    if converged:
        return check
    return dataclasses.replace(check, note=(check.note + domain_suffix(source)).strip(),
                               cause={**check.cause, "domain": source})
