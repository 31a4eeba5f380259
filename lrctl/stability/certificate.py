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
   simulated bracket on ``certificate.eps_grid``.

Every verdict is a :class:`~lrctl.stability.hypotheses.Check`; :attr:`VerifyResult.passed`
is their conjunction. What no check can express -- the couplings of the implemented loop
that the comparison system (the paper's idealization) leaves out, and the constants taken
from samples -- is a :class:`Caveat`: in the JSON under ``"caveats"`` and printed by
:func:`lrctl.report.terminal.render_table` in a CAVEATS block under the table; they do not
enter ``passed``.
:meth:`VerifyResult.to_json` gives the JSON document without NaN or inf (such a number
becomes null, with a message saying why).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..exceptions import ConfigError
from ..observer import observer_coefficients
from ..scenario import Scenario
from .domain import (DomainEvaluation, DomainSampler, ThrustBound, beta_c_ddot_sup,
                     carrier_jerk, evaluate_domain, lipschitz_from_thrust, saturation_bounds)
from .hypotheses import (Check, Lemma1, assumption_2, hurwitz_check, lemma1, lemma1_check,
                         saturation_checks, thrust_positive)
from .invariant import (C_E_CAP, DeltaMax, FixedPoint, c_beta as c_beta_level, delta_max,
                        fixed_point)
from .lyapunov import LyapunovSolution, lyapunov_solution, sharpened_lyapunov
from .observer_constants import ObserverConstants, observer_constants
from .plant_eps import (LMI_TOL, EmpiricalBracket, PlantEpsStar, empirical_eps, initial_errors,
                        plant_eps_star)

SCHEMA_VERSION = 1
#: Largest acceptable residual of ``P A + A^T P + I`` (both solvers).
RESIDUAL_TOL = 1e-8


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
class VerifyResult:
    """Everything :func:`verify` computed.

    Attributes
    ----------
    scenario : Scenario
        The scenario with the ``delta``/``eps`` overrides applied.
    delta, eps : float
    P_e, P_beta : LyapunovSolution
    observer : ObserverConstants
    c_beta, c_e, lipschitz : float
        The levels of Omega and the analytic ell on the domain with that ``c_e`` (see
        ``domain_source``).
    domain_source : str
        ``"fixed point"`` or ``"first iterate (fixed point diverged)"``.
    fixed_point : FixedPoint
    delta_max, delta_max_direction : DeltaMax
        With analysis.md's Lipschitz bound (the one the proof uses) and with the
        direction-exact one (:func:`~lrctl.stability.domain.lipschitz_from_thrust`).
    evaluation : DomainEvaluation
    u1_bound : float
        Analytic bound on sup u1^c on the domain.
    lipschitz_direction : float
        Direction-exact analytic ell on the domain.
    beta_c_ddot : float
    beta_c_ddot_points : int
    saturation : tuple of SaturationBound
    lemma1 : Lemma1
    initial_levels : (float, float)
        ``V_e(0)``, ``V_beta(0)``.
    plant : PlantEpsStar
    empirical : EmpiricalBracket or None
    sharpened : Sharpened
    checks : tuple of Check
    timings : dict
        Wall time of each stage [s].
    caveats : tuple of Caveat
        What the certificate does not cover (not checks: they cannot pass for any scenario,
        they are findings about the proof; :attr:`passed` does not depend on them).
    """

    scenario: Scenario
    delta: float
    eps: float
    P_e: LyapunovSolution
    P_beta: LyapunovSolution
    observer: ObserverConstants
    c_beta: float
    c_e: float
    lipschitz: float
    domain_source: str
    fixed_point: FixedPoint
    delta_max: DeltaMax
    delta_max_direction: DeltaMax
    evaluation: DomainEvaluation
    u1_bound: float
    lipschitz_direction: float
    beta_c_ddot: float
    beta_c_ddot_points: int
    saturation: tuple
    lemma1: Lemma1
    initial_levels: tuple
    plant: PlantEpsStar
    empirical: EmpiricalBracket | None
    sharpened: Sharpened
    checks: tuple
    timings: dict = field(default_factory=dict)
    caveats: tuple = ()

    @property
    def passed(self) -> bool:
        """Every check passed."""
        return all(c.passed for c in self.checks)

    @property
    def failed(self) -> tuple:
        """The checks that failed."""
        return tuple(c for c in self.checks if not c.passed)

    def to_json(self) -> dict:
        """The JSON document (schema version 1) as plain Python data.

        Lists, floats, ints, bools, strings and None only; a NaN or inf is written as None
        with a line in ``messages`` saying where, so ``json.dumps(doc, allow_nan=False)``
        always succeeds.
        """
        return _document(self)

    #: The same document (the name the report builder uses).
    to_dict = to_json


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
           progress: Callable | None = None) -> VerifyResult:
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
    VerifyResult
        Failed hypotheses and infeasible LMIs are results, not exceptions.

    Raises
    ------
    ConfigError
        For an invalid ``delta`` or ``eps``.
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

    checks = _checks(sc, delta=delta, eps=eps, P_e=P_e, P_beta=P_beta, obs=obs, fp=fp,
                     dmax=dmax, source=source, ev=ev, u1_bound=u1_bound, ell=ell,
                     sat=sat, lem=lem, levels=levels, c_e=c_e, c_beta=cb, plant=plant,
                     bracket=bracket)
    return VerifyResult(
        scenario=sc, delta=delta, eps=eps, P_e=P_e, P_beta=P_beta, observer=obs, c_beta=cb,
        c_e=c_e, lipschitz=ell, domain_source=source, fixed_point=fp, delta_max=dmax,
        delta_max_direction=dmax_dir, evaluation=ev, u1_bound=u1_bound,
        lipschitz_direction=ell_direction, beta_c_ddot=bcdd, beta_c_ddot_points=bcdd_n,
        saturation=sat, lemma1=lem, initial_levels=levels, plant=plant, empirical=bracket,
        sharpened=sharp, checks=tuple(checks), timings=timings,
        caveats=caveats(plant, ev, bcdd_n),
    )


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


def _lmi_method(plant: PlantEpsStar) -> str:
    return f"LMI ({plant.lmi.solver})" if plant.lmi.solver else "LMI (no certificate)"


def _checks(sc, *, delta, eps, P_e, P_beta, obs, fp, dmax, source, ev, u1_bound, ell, sat, lem,
            levels, c_e, c_beta, plant, bracket) -> list[Check]:
    on = "" if fp.converged else f" [domain: {source}]"
    checks = [
        hurwitz_check(sc.gains.platform_matrix(), name="A_e", reference="eq. (7a)"),
        hurwitz_check(sc.gains.carrier_matrix(), name="A_beta", reference="eq. (7b)"),
        hurwitz_check(obs.A0, name="A0", reference="Lemma 2"),
    ]
    for sol, ref in ((P_e, "eq. (12)"), (P_beta, "eq. (11)")):
        res = max(sol.residual_control, sol.residual_scipy)
        checks.append(Check(f"P for {sol.name} solves P A + A^T P = -I", ref, res, RESIDUAL_TOL,
                            res <= RESIDUAL_TOL, "analytic (control.lyap and SciPy)",
                            "max |P A + A^T P + I| of both solvers"))
    checks += [
        Check("fixed point of ell and c_e converges", "eq. (16)", fp.c_e, C_E_CAP, fp.converged,
              "analytic (iterated)", f"{fp.status}; {fp.message}"),
        Check("delta <= delta_max", "eq. (16)", delta, dmax.value, delta <= dmax.value,
              "analytic (bisection)", dmax.message),
        Check("sampled sup u1^c <= analytic bound", "eq. (6)", ev.u1_sup, u1_bound,
              ev.u1_sup <= u1_bound, ev.method, "the analytic bound must contain every sample" + on),
        Check("sampled ell <= analytic ell", "eq. (14)", ev.lipschitz, ell, ev.lipschitz <= ell,
              ev.method, "difference quotients of e_beta in beta~1 against "
              "sup u1 sqrt(1+L^2)/lambda_min(M)" + on),
        _annotated(assumption_2(ev, delta), on),
        _annotated(thrust_positive(ev), on),
        Check("initial e in Omega_e", "Theorem 1", levels[0], c_e, levels[0] < c_e,
              "analytic", "V_e(0) < c_e (the interior of Omega)" + on),
        Check("initial beta~ in Omega_beta", "Theorem 1", levels[1], c_beta, levels[1] < c_beta,
              "analytic (jets for beta^c')", "V_beta(0) < c_beta (the interior of Omega)"),
    ]
    checks += [_annotated(c, on) for c in saturation_checks(sat)]
    checks.append(lemma1_check(lem))

    peaking = plant.initial.peaking
    checks.append(Check(
        "initial estimation error does not peak", "Theorem 1 / Remark 1", float(len(peaking)),
        0.0, not peaking, "analytic (jets for beta^c, beta^c', beta^c'')",
        ("x~1 and x~2 exact at t = 0 in every channel, so eta(0) does not depend on eps"
         if not peaking else "eta(0) grows like 1/eps^k in " + ", ".join(peaking)
         + ": V(0) is unbounded on (0, eps_bar] and no level set of V can hold it (the "
         "paper's Remark 1 argument with saturation is not implemented)")))
    k, l = plant.khalil.eps_star, plant.lmi.eps_star
    checks.append(Check(
        "eps* order: Khalil <= LMI", "Theorem 1", k, l, k <= l * (1.0 + LMI_TOL), _lmi_method(plant),
        f"the LMI value is the low end of a bisection bracket of relative width {LMI_TOL}"
        + ("; LMI capped at eps_hi" if plant.lmi.capped else "")))
    if bracket is not None and bracket.eps_star is not None:
        checks.append(Check(
            "eps* order: LMI <= empirical", "Theorem 1", l, bracket.eps_star, l <= bracket.eps_star,
            "simulation", "empirical: smallest grid eps whose run diverged or left Omega"))
    checks.append(Check(
        "eps <= certified eps* (LMI)", "Theorem 1", eps, l, plant.lmi.feasible and eps <= l,
        _lmi_method(plant), plant.lmi.reason))
    return checks


def _annotated(check: Check, suffix: str) -> Check:
    if not suffix:
        return check
    return Check(check.name, check.reference, check.value, check.threshold, check.passed,
                 check.method, (check.note + suffix).strip())


# --------------------------------------------------------------------------- JSON


def _lyap(sol: LyapunovSolution) -> dict:
    return {"P": sol.P, "lambda_min": sol.lambda_min, "lambda_max": sol.lambda_max,
            "eigenvalues": np.linalg.eigvalsh(sol.P), "method": sol.method,
            "residual_control": sol.residual_control, "residual_scipy": sol.residual_scipy,
            "solver": sol.outcome.solver if sol.outcome else None,
            "status": sol.outcome.status if sol.outcome else None,
            "message": sol.outcome.message if sol.outcome else None}


def _fixed_point(fp: FixedPoint) -> dict:
    return {"delta": fp.delta, "converged": fp.converged, "status": fp.status,
            "message": fp.message, "c_e": fp.c_e, "lipschitz": fp.lipschitz,
            "history": [vars(h) for h in fp.history]}


def _delta_max(dm: DeltaMax) -> dict:
    return {"value": dm.value, "diverged_at": dm.diverged_at, "capped": dm.capped,
            "message": dm.message, "history": [vars(h) for h in dm.history]}


def _complex(z) -> list:
    """Real poles as numbers; a complex set as ``[re, im]`` pairs (JSON has no complex)."""
    z = np.asarray(z)
    return z.real.tolist() if not np.iscomplexobj(z) or not np.any(z.imag) else \
        [[float(v.real), float(v.imag)] for v in z]


def _term(t) -> dict:
    return {"label": t.label, "enters": t.enters, "acts_on": t.acts_on, "gain": t.gain,
            "formula": t.formula, "method": t.method}


def _document(r: VerifyResult) -> dict:
    plant, khalil, lmi = r.plant, r.plant.khalil, r.plant.lmi
    ev = r.evaluation
    doc = {
        "schema_version": SCHEMA_VERSION,
        "scenario": {"name": r.scenario.name, "digest": r.scenario.digest()},
        "P_e": r.P_e.P, "P_beta": r.P_beta.P,
        "c_e": r.c_e, "c_beta": r.c_beta,
        "domain_source": r.domain_source,
        "lipschitz_e_beta": {
            "analytic": r.lipschitz, "sampled": ev.lipschitz,
            "direction_exact": r.lipschitz_direction,
            "first_iterate": r.fixed_point.first.lipschitz,
            "formula_with_sampled_u1": lipschitz_from_thrust(ev.u1_sup, r.scenario),
            "formula": "sup u1 sqrt(1 + rod_length^2) / lambda_min(M), sup u1 from the analytic "
                       "bound, on the domain with c_e (first_iterate: on e = 0)",
        },
        "fixed_point_converged": r.fixed_point.converged,
        "delta": r.delta, "delta_max": r.delta_max.value,
        "d_range": list(r.lemma1.d_range),
        "eps": r.eps,
        "eps_star": {"khalil": khalil.eps_star, "lmi": lmi.eps_star,
                     "empirical": r.empirical.eps_star if r.empirical else None},
        "checks": [{"name": c.name, "reference": c.reference, "value": c.value,
                    "threshold": c.threshold, "passed": c.passed, "method": c.method,
                    "note": c.note} for c in r.checks],
        "passed": r.passed,
        "caveats": [{"name": c.name, "reference": c.reference, "detail": c.detail}
                    for c in r.caveats],
        # ---- details
        "lyapunov": {"P_e": _lyap(r.P_e), "P_beta": _lyap(r.P_beta)},
        "observer": {"rho": r.observer.rho, "A0": r.observer.A0, "P0": _lyap(r.observer.lyapunov),
                     "pb_norm": r.observer.pb_norm, "hinf_norm": r.observer.hinf_norm,
                     "hinf_frequency": r.observer.hinf_frequency,
                     "hinf_certified": r.observer.hinf_certified,
                     "normalized_poles": _complex(r.observer.normalized_poles),
                     "physical_poles": _complex(r.observer.physical_poles)},
        "fixed_point": _fixed_point(r.fixed_point),
        "delta_max_detail": _delta_max(r.delta_max),
        "delta_max_direction_exact": _delta_max(r.delta_max_direction),
        "domain": {"samples": ev.n, "seed": r.scenario.certificate.seed, "c_e": r.c_e,
                   "delta": r.delta, "u1_sup_sampled": ev.u1_sup, "u1_sup_bound": r.u1_bound,
                   "u1_inf_sampled": ev.u1_inf, "beta_c_sup_sampled": ev.beta_c_sup,
                   "beta_c_ddot_sup_sampled": r.beta_c_ddot,
                   "beta_c_ddot_points": r.beta_c_ddot_points},
        "saturation": [{"name": b.name, "sup": b.sup, "suggested": b.suggested, "level": b.level,
                        "inactive": b.inactive, "formula": b.formula, "method": b.method}
                       for b in r.saturation],
        "lemma1": {"d_range": list(r.lemma1.d_range), "d": r.lemma1.d, "rate": r.lemma1.rate,
                   "lambda_min_Q": r.lemma1.q_min, "lipschitz": r.lemma1.lipschitz,
                   "d_choice": "maximizes rate = lambda_min(Q)/max(d lambda_max(P_e), lambda_max(P_beta))"},
        "initial_levels": {"V_e": r.initial_levels[0], "V_beta": r.initial_levels[1]},
        "comparison_system": {
            "weight": plant.weight, "bounds": vars(plant.bounds),
            "terms": [_term(t) for t in plant.terms],
            "constant_inputs": [{"label": c.label, "enters": c.enters, "bound": c.bound,
                                 "formula": c.formula, "method": c.method} for c in plant.inputs],
            "domain": [{"label": f.label, "level": f.level} for f in plant.domain],
            "initial_condition": {
                "x0": plant.initial.x0,
                "eta0_by_power": [list(v) for v in plant.initial.eta0],
                "eta_labels": list(plant.initial.labels),
                "peaking": list(plant.initial.peaking),
                "chi0": plant.errors.chi0, "chi_hat0": plant.errors.chi_hat0,
            },
            "carrier_jerk": vars(plant.jerk),
            "excluded": [vars(t) for t in plant.excluded],
        },
        "khalil": {"eps_star": khalil.eps_star, "feasible": khalil.feasible, "capped": khalil.capped,
                   "alpha1": khalil.alpha1, "alpha2": khalil.alpha2, "beta1": khalil.beta1,
                   "beta2": khalil.beta2, "gamma": khalil.gamma, "d": khalil.d,
                   "message": khalil.message, "bounded": khalil.bounded, "rate": khalil.rate,
                   "level": khalil.level, "initial_level": khalil.initial_level,
                   "ultimate_level": khalil.ultimate_level, "c_max": khalil.c_max,
                   "input_slow": khalil.input_slow, "input_fast": khalil.input_fast},
        "lmi": {"eps_star": lmi.eps_star, "feasible": lmi.feasible, "capped": lmi.capped,
                "reason": lmi.reason, "solver": lmi.solver, "margin": lmi.margin,
                "lambda_max_derivative": lmi.lambda_max_derivative,
                "bounded": lmi.bounded, "rate": lmi.rate, "level": lmi.level,
                "initial_level": lmi.initial_level, "ultimate_level": lmi.ultimate_level,
                "domain_ratios": [list(p) for p in lmi.domain_ratios],
                "multipliers": [list(p) for p in lmi.multipliers],
                "input_multipliers": [list(p) for p in lmi.input_multipliers],
                "history": [vars(h) for h in lmi.history]},
        "empirical": None if r.empirical is None else {
            "eps_star": r.empirical.eps_star, "largest_inside": r.empirical.largest_inside,
            "c_e": r.empirical.c_e, "c_beta": r.empirical.c_beta,
            "runs": [vars(run) for run in r.empirical.runs]},
        "sharpened": {
            "P_e": _lyap(r.sharpened.P_e), "P_beta": _lyap(r.sharpened.P_beta),
            "c_beta": r.sharpened.c_beta, "c_e": r.sharpened.c_e,
            "lipschitz": r.sharpened.lipschitz,
            "fixed_point": _fixed_point(r.sharpened.fixed_point),
            "delta_max": r.sharpened.delta_max.value,
        },
        "timings": r.timings,
    }
    messages = []
    clean = _clean(doc, "", messages)
    clean["messages"] = messages
    return clean


def _clean(obj, path: str, messages: list):
    """JSON-ready copy: arrays to lists, numpy scalars to Python, NaN/inf to None (noted)."""
    if isinstance(obj, dict):
        return {k: _clean(v, f"{path}.{k}" if path else k, messages) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v, f"{path}[{i}]", messages) for i, v in enumerate(obj)]
    if isinstance(obj, np.ndarray):
        return _clean(obj.tolist(), path, messages)
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        if not math.isfinite(v):
            messages.append(f"{path}: {v!r} is not representable in JSON; written as null")
            return None
        return v
    return obj
