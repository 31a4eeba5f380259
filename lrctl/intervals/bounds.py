"""The proven constants of a scenario on a domain: :func:`proven_bounds`, its typed result
(:class:`Bounds` of :class:`Bound`) and its cache (part of :mod:`lrctl.intervals`).

:func:`proven_bounds`
    The domain's constants for a scenario and a domain (:class:`ProofDomain`), each as a
    :class:`Bound` with ``method = "interval"``, the proven value, the branch and bound's
    lower bound and the sampled value of :mod:`lrctl.stability.domain` beside it. The proven
    part is cached per inputs (:mod:`lrctl.intervals.cache`); the sampled values are not.
:func:`proven_jerk_residual`
    :func:`lrctl.intervals.jerk_residual_bound`, cached the same way.
:func:`proven_command_rate`
    :func:`command_rate_bound` (``sup |beta^c'|`` for the command filter), cached the same way.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..scenario import Scenario
from .arithmetic import centred
from .branch_and_bound import Maximum, maximize
from .cache import cached, proof_inputs
from .carrier import CARRIER_BALLS, CARRIER_VARIABLES, CarrierSpace
from .command_rate import RateSpace
from .constants import (allocation_gain, attitude, direction_factor, thrust, thrust_enclosure,
                        thrust_floor, vertical_thrust)
from .domain import COMMAND_BALL, COMMAND_VARIABLES, CommandSpace, ProofDomain
from .jerk_residual import jerk_residual_bound

#: Branch-and-bound budget (boxes) and relative tolerance of each bound.
MAX_EVALUATIONS = 30_000
RTOL = 0.01
#: The budget ``lrctl verify`` gives each bound, in boxes (about 4 s per bound on the
#: default scenario's 8 variables, a fraction of a second on certifiable.toml, where each
#: converges within a few hundred). Boxes only, no wall clock: a certificate must not
#: depend on how busy the machine is. A bound that stops on it keeps ``converged = False``.
VERIFY_EVALUATIONS = 12_000
#: The budget of each bound on the carrier command's derivatives, in boxes: an evaluation
#: runs the whole derivative chain once per variable (:mod:`lrctl.intervals.carrier`), tens
#: of times the cost of a box of the allocation's bounds.
CARRIER_EVALUATIONS = 400
#: Relative tolerance of the lower bounds on the thrust and its vertical component: the proof
#: needs them positive only (u1^c > 0 for (6); the vertical part keeps beta^c's atan2 off its
#: cut), not tight. ``sup u1^c`` gets a quarter of the budget: the proof uses its analytic
#: bound, the interval one is reported beside it.
FLOOR_RTOL = 0.25
#: Relative tolerance of the carrier bounds.
CARRIER_RTOL = 0.05
#: Budget (boxes, per sign) and relative tolerance of ``sup_t |beta^c'''(t, 0, 0)|``: one
#: variable, so it closes to 1 % within a few rounds of bisection beyond its 1 000 starting
#: boxes (about 2 100 on the default scenario, 2 500 on certifiable.toml).
CARRIER_REFERENCE_EVALUATIONS = 4_000
CARRIER_REFERENCE_RTOL = 0.01
#: Budget (boxes, per sign) and relative tolerance of ``sup |beta^c'|`` (:func:`command_rate_bound`):
#: about 0.15 ms a box, once per scenario (cached). It converges on analysis/certifiable.toml's
#: thin domain; on the default's thick one it stops on the budget: 15.3 at 20 000, 8.69 at
#: 80 000 (5.4x and 3.1x a polished sample 2.82; 12.4 s of CPU cold at 80 000). The eps-scaled
#: filter's certificate needs the tighter bound (README, "Proven sup |beta^c'|").
RATE_EVALUATIONS = 80_000
RATE_RTOL = 0.01


@dataclass(frozen=True)
class Bound:
    """One constant of the proof: its proven value with the sampled one beside it.

    Attributes
    ----------
    name : str
    sense : ``"sup"`` or ``"inf"``
        ``value`` bounds the quantity from above (``sup``) or from below (``inf``).
    value : float
        The proven bound.
    attained : float or None
        The best value the branch and bound found at a point of the domain: the true
        supremum (infimum) lies in ``[attained, value]`` (``[value, attained]``).
    sampled : float or None
        The sampled estimate of :mod:`lrctl.stability.domain` on the same domain.
    method : str
        ``"interval"`` (branch and bound) or ``"analytic"``.
    evaluations : int
        Boxes the branch and bound evaluated.
    converged : bool
        The relative gap ``|value - attained|`` reached :data:`RTOL` (or, for one side of a
        ``sup |x|``, it was proven below the other side).
    variables : tuple of str
    formula : str
    stopped : str
        Why the branch and bound stopped (:attr:`lrctl.intervals.Maximum.stopped`;
        ``"converged"`` for an analytic bound).
    """

    name: str
    sense: str
    value: float
    attained: float | None
    sampled: float | None
    method: str
    evaluations: int
    converged: bool
    variables: tuple
    formula: str
    stopped: str = "converged"

    def __post_init__(self):
        if self.sense not in ("sup", "inf"):
            raise ValueError(f"Bound.sense: {self.sense!r}; allowed: 'sup', 'inf'")
        object.__setattr__(self, "variables", tuple(self.variables))

    @property
    def consistent(self) -> bool:
        """The sampled value does not beat the proven bound (sampled <= proven for a sup)."""
        if self.sampled is None:
            return True
        return self.sampled <= self.value if self.sense == "sup" else self.sampled >= self.value

    @property
    def gap(self) -> float | None:
        """Relative distance between the proven value and the best attained one."""
        if self.attained is None or not math.isfinite(self.value):
            return None
        return abs(self.value - self.attained) / max(abs(self.attained), 1e-300)


@dataclass(frozen=True)
class Bounds:
    """The proven constants of one scenario on one domain (:func:`proven_bounds`).

    Attributes
    ----------
    u1_sup, u1_inf : Bound
        ``sup u1^c`` and ``inf u1^c`` [N].
    beta_c_sup : Bound
        ``sup |beta^c|`` [rad] (Assumption 2).
    vertical_thrust_inf : Bound or None
        ``inf u1^c cos beta^c`` [N], proven first: where it is positive, beta^c's atan2 has
        no cut on the domain (None in a result read from an older cache entry).
    lipschitz : Bound
        ell of (14), ``sup |d e_beta / d beta|`` over the domain and ``|beta~1| <= delta``
        [m/s^2/rad].
    attitude_gain : Bound
        K_c of the attitude allocation: (m/s^2, m/s^2, rad/s^2) of e_beta per unit of force
        error.
    beta_c_ddot_sup, jerk_reference, jerk_sector_e, jerk_sector_beta : Bound or None
        ``sup |beta^c''|`` [rad/s^2] and the three parts of ``beta^c'''`` of
        :class:`lrctl.stability.command_derivatives.CarrierJerk` [rad/s^3] (its reference
        part and its two sector gains), by :func:`carrier_bounds`; None when the domain has
        no Omega_beta or the enclosure is unbounded there.
    scenario_sha256 : str
    domain : dict
    seconds : float
        Wall time of the computation (for a cached result: the time it took then).
    cached : bool
    """

    u1_sup: Bound
    u1_inf: Bound
    beta_c_sup: Bound
    lipschitz: Bound
    attitude_gain: Bound
    scenario_sha256: str
    domain: dict
    seconds: float
    cached: bool = False
    beta_c_ddot_sup: Bound | None = None
    jerk_reference: Bound | None = None
    jerk_sector_e: Bound | None = None
    jerk_sector_beta: Bound | None = None
    vertical_thrust_inf: Bound | None = None

    NAMES = ("u1_sup", "u1_inf", "beta_c_sup", "vertical_thrust_inf", "lipschitz",
             "attitude_gain", "beta_c_ddot_sup",
             "jerk_reference", "jerk_sector_e", "jerk_sector_beta")

    def items(self):
        """``(name, Bound)`` of every bound computed (the carrier ones may be absent)."""
        return [(n, getattr(self, n)) for n in self.NAMES if getattr(self, n) is not None]

    def to_json(self) -> dict:
        return {"scenario_sha256": self.scenario_sha256, "domain": self.domain,
                "seconds": self.seconds, "cached": self.cached,
                "bounds": {n: _bound_json(b) for n, b in self.items()}}

    @classmethod
    def from_json(cls, doc: dict) -> "Bounds":
        bounds = {n: Bound(**{**b, "variables": tuple(b["variables"])}) for n, b in doc["bounds"].items()}
        return cls(**bounds, scenario_sha256=doc["scenario_sha256"], domain=doc["domain"],
                   seconds=doc["seconds"], cached=True)


def _bound_json(b: Bound) -> dict:
    out = asdict(b)
    out["variables"] = list(b.variables)
    return out


def _interval_bound(name, sense, fn, space, lo, hi, *, sampled, formula, variables,
                    max_evaluations, rtol, max_seconds=None, enough=None, needed=None,
                    enclose=None) -> Bound:
    """``fn`` bounded over the command space by branch and bound, its mean-value form
    (:func:`centred`); ``enclose(space, x) -> (enclosure, smear, slope)`` replaces that
    form when given (for a ``sup`` only). ``enough``: stop once the bound is at least this
    good; ``needed``: stop once a point of the domain is worse than this (the proof needs
    the bound beyond it, and that point shows it cannot be)."""
    sign = 1.0 if sense == "sup" else -1.0
    if enclose is None:
        def f(x):
            return centred(lambda y: sign * fn(space, y), x, balls=(COMMAND_BALL,))
    else:
        def f(x):
            return enclose(space, x)
    m = maximize(f, lo, hi, contract=space.contract, feasible=space.feasible,
                 project=space.project, collapsible=space.collapsible, scale=space.scale(),
                 rtol=rtol, max_evaluations=max_evaluations, max_seconds=max_seconds,
                 enough=None if enough is None else sign * enough,
                 beyond=None if needed is None else sign * needed)
    attained = sign * m.lower if math.isfinite(m.lower) else None
    return Bound(name=name, sense=sense, value=sign * m.upper, attained=attained,
                 sampled=sampled, method="interval", evaluations=m.evaluations,
                 converged=m.converged, variables=variables, formula=formula, stopped=m.stopped)


def _sup_abs(fn, lo, hi, balls, **opts) -> Maximum:
    """``sup |fn|`` by branch and bound on both signs, mean-value form (:func:`centred`);
    the second sign stops once it is proven below the first."""
    top = maximize(lambda x: centred(fn, x, balls=balls), lo, hi, **opts)
    low = maximize(lambda x: centred(lambda y: -fn(y), x, balls=balls), lo, hi,
                   enough=top.upper, **opts)
    best = top if top.lower >= low.lower else low
    return Maximum(upper=max(top.upper, low.upper), lower=best.lower, argmax=best.argmax,
                   evaluations=top.evaluations + low.evaluations,
                   converged=top.converged and low.converged,
                   stopped=top.stopped if top.stopped != "converged" else low.stopped)


def carrier_bounds(scenario: Scenario, domain: ProofDomain, *, sampled=None,
                   max_evaluations: int = CARRIER_EVALUATIONS,
                   rtol: float = CARRIER_RTOL,
                   reference_evaluations: int = CARRIER_REFERENCE_EVALUATIONS) -> dict:
    """The bounds on the carrier command's derivatives over a domain with Omega_beta.

    - ``beta_c_ddot_sup``: ``sup |beta^c''|`` over ``(t, w_e, w_b)``, mean-value form;
    - ``jerk_reference``: ``sup_t |beta^c'''(t, 0, 0)|``, mean-value form in t;
    - ``jerk_sector_e``: ``sup |d beta^c''' / d w_e|`` over ``(t, w_e, w_b = 0)``, so
      ``|beta^c'''(t, e, 0) - beta^c'''(t, 0, 0)| <= it |zeta_e|`` (mean value theorem along
      the segment from 0, ``|w_e| = |zeta_e|``);
    - ``jerk_sector_beta``: ``sup |d beta^c''' / d w_b|`` over ``(t, w_e, w_b)``.

    The gradient norms are mean-value enclosures of the dual partials
    (:meth:`CarrierSpace.jerk_gradient`: second derivatives by nested duals), bisected along
    the variable that widens them most.

    Parameters
    ----------
    scenario : Scenario
    domain : ProofDomain
        With ``P_beta``.
    sampled : dict, optional
        Sampled values of the same names, to go beside the proven ones.
    max_evaluations : int
        Boxes per branch and bound (per sign for ``beta_c_ddot_sup``).
    rtol : float
    reference_evaluations : int
        Boxes per sign for ``jerk_reference`` (to :data:`CARRIER_REFERENCE_RTOL`).

    Returns
    -------
    dict of str to Bound
    """
    sampled = sampled or {}
    space = CarrierSpace(scenario, domain.P_e, domain.c_e, domain.P_beta, domain.c_beta)
    opts = dict(feasible=space.feasible, project=space.project, scale=space.scale(),
                rtol=rtol, max_evaluations=max_evaluations)

    def fixed(columns):
        lo, hi = space.lo.copy(), space.hi.copy()
        lo[:, columns] = hi[:, columns] = 0.0
        return lo, hi

    second = _sup_abs(space.second, space.lo, space.hi, CARRIER_BALLS,
                      collapsible=space.collapsible, **opts)
    runs = {
        "beta_c_ddot_sup": (
            second, CARRIER_VARIABLES,
            "sup |beta^c''| of the state-feedback loop in error coordinates (jets), mean-value "
            "form over (t, w_e, w_b)"),
        "jerk_reference": (
            _sup_abs(space.third, *fixed(slice(1, None)), (),
                     **{**opts, "max_evaluations": reference_evaluations,
                        "rtol": CARRIER_REFERENCE_RTOL}), ("t",),
            "sup_t |beta^c'''(t, 0, 0)|: d/dt beta^c'' along the vector field (duals), "
            "mean-value form in t"),
    }
    if not math.isfinite(second.upper):
        # The sector gains differentiate beta^c''' = d/dt beta^c'', whose formula holds every
        # division of beta^c'': where that one is unbounded on the domain, so are they. They
        # are not attempted; their sampled values stay in use, and say so.
        return _carrier_results(runs, sampled)
    runs.update({
        "jerk_sector_e": (
            maximize(lambda x: space.jerk_gradient(x, CARRIER_BALLS[0]), *fixed(slice(7, None)),
                     **opts),
            CARRIER_VARIABLES[:7],
            "sup |d beta^c'''(t, w_e, 0) / d w_e| over t and |w_e| <= 1 (w_e = zeta_e; mean-value "
            "enclosures of the dual partials)"),
        "jerk_sector_beta": (
            maximize(lambda x: space.jerk_gradient(x, CARRIER_BALLS[1]), space.lo, space.hi,
                     **opts),
            CARRIER_VARIABLES,
            "sup |d beta^c'''(t, w_e, w_b) / d w_b| over the domain (w_b = zeta_beta; mean-value "
            "enclosures of the dual partials)"),
    })
    return _carrier_results(runs, sampled)


def _carrier_results(runs: dict, sampled: dict) -> dict:
    """The :class:`Bound` of each ``name: (Maximum, variables, formula)`` of ``runs``."""
    return {name: Bound(name=name, sense="sup", value=m.upper,
                        attained=m.lower if math.isfinite(m.lower) else None,
                        sampled=sampled.get(name), method="interval", evaluations=m.evaluations,
                        converged=m.converged, variables=variables, formula=formula,
                        stopped=m.stopped)
            for name, (m, variables, formula) in runs.items()}


def _max_abs(a: Bound, b: Bound, name: str, formula: str, sampled) -> Bound:
    """``sup |x|`` from ``sup x`` (``a``) and ``inf x`` (``b``)."""
    value = max(a.value, -b.value)
    attained = None if a.attained is None or b.attained is None else max(a.attained, -b.attained)
    stopped = a.stopped if a.stopped != "converged" else b.stopped
    return Bound(name=name, sense="sup", value=value, attained=attained, sampled=sampled,
                 method="interval", evaluations=a.evaluations + b.evaluations,
                 converged=a.converged and b.converged, variables=a.variables, formula=formula,
                 stopped="converged" if a.converged and b.converged else stopped)


def compute_bounds(scenario: Scenario, domain: ProofDomain, *,
                   max_evaluations: int = MAX_EVALUATIONS, rtol: float = RTOL,
                   max_seconds: float | None = None, samples=None, carrier_sampled=None,
                   carrier_evaluations: int = CARRIER_EVALUATIONS) -> Bounds:
    """:class:`Bounds` by branch and bound on ``scenario`` itself, without the cache (see
    :func:`proven_bounds`).

    ``samples``: the :class:`lrctl.stability.domain.DomainSamples` whose sampled values go
    beside the proven ones; default, the scenario's own sampler on ``domain``. When
    ``domain`` has an Omega_beta, the carrier bounds (:func:`carrier_bounds`) are computed
    too, ``carrier_evaluations`` boxes each, with ``carrier_sampled`` beside them.
    """
    proven = _prove(scenario, domain, max_evaluations=max_evaluations, rtol=rtol,
                    max_seconds=max_seconds, carrier_evaluations=carrier_evaluations)
    return _beside(proven, scenario, domain, samples, carrier_sampled)


def _beside(proven: Bounds, scenario: Scenario, domain: ProofDomain, samples,
            carrier_sampled) -> Bounds:
    """``proven`` with the sampled values of ``scenario`` on ``samples`` beside each bound
    (see :func:`compute_bounds`) and ``scenario``'s digest."""
    # Imported here: lrctl.stability's certificate is meant to import this package.
    from ..stability.domain import DomainSampler, evaluate_domain
    from ..stability.plant_eps import attitude_allocation_gain

    if samples is None:
        samples = DomainSampler(scenario, domain.P_e)(domain.c_e, domain.delta)
    ev = evaluate_domain(samples, scenario)
    sampled = {**(carrier_sampled or {}), "u1_sup": ev.u1_sup, "u1_inf": ev.u1_inf,
               "beta_c_sup": ev.beta_c_sup, "lipschitz": ev.lipschitz}
    if domain.force_error_max is not None:
        sampled["attitude_gain"] = attitude_allocation_gain(samples, scenario,
                                                            domain.force_error_max)[0]
    return replace(proven, scenario_sha256=scenario.digest(),
                   **{name: replace(b, sampled=sampled.get(name)) for name, b in proven.items()})


def _prove(scenario: Scenario, domain: ProofDomain, *, max_evaluations: int, rtol: float,
           max_seconds: float | None, carrier_evaluations: int) -> Bounds:
    """The proven part of :func:`compute_bounds`: every ``sampled`` None, and no digest
    (what :func:`proven_bounds` caches)."""
    start = time.perf_counter()
    space = CommandSpace(scenario, domain)
    lo, hi = space.lo, space.hi
    variables = COMMAND_VARIABLES
    opts = dict(max_evaluations=max_evaluations, rtol=rtol, max_seconds=max_seconds)
    u1_sup = _interval_bound("u1_sup", "sup", thrust, space, lo, hi, sampled=None,
                             formula="u1^c = |(A, B)| of (6) in the platform's frame, A and B "
                                     "by their mean-value forms", variables=variables,
                             enclose=thrust_enclosure,
                             **{**opts, "max_evaluations": max_evaluations // 4})
    # beta^c = atan2 of the world-frame thrust has no cut where its vertical component is
    # positive: prove that first (loosely: only a positive floor is needed), then bound the
    # angle with the floor in every box's enclosure.
    vertical = _interval_bound("vertical_thrust_inf", "inf", vertical_thrust, space, lo, hi,
                               sampled=None, variables=variables,
                               formula="u1^c cos beta^c, the thrust's vertical component",
                               needed=0.0, **{**opts, "rtol": max(rtol, FLOOR_RTOL)})
    # Where the vertical part is negative at a point (a domain far thicker than the proof can
    # use: Assumption 2 fails there), inf u1^c gets a quarter of the budget, as sup u1^c does:
    # it is sound either way, and such a domain would otherwise cost the full budget.
    thin = vertical.stopped != "exceeded"
    u1_inf = _interval_bound("u1_inf", "inf", thrust_floor, space, lo, hi, sampled=None,
                             formula="u1^c of (6) over the domain, below by the thrust's "
                                     "component along its direction at each box centre",
                             variables=variables, needed=0.0,
                             **{**opts, "rtol": max(rtol, FLOOR_RTOL),
                                "max_evaluations": max_evaluations if thin else max_evaluations // 4})
    if u1_inf.value < 0.0:  # the floor may dip below 0 on a wide box; u1^c never does
        u1_inf = replace(u1_inf, value=0.0)
    floor = max(vertical.value, 0.0)
    level = math.pi / 2 - domain.delta  # Assumption 2 needs sup |beta^c| below it
    b_hi = _interval_bound("beta_c_max", "sup", lambda sp, x: attitude(sp, x, floor), space,
                           lo, hi, sampled=None, formula="", variables=variables, needed=level,
                           **opts)
    # Only sup |beta^c| is needed: the lower side stops once it is proven above -sup.
    b_lo = _interval_bound("beta_c_min", "inf", lambda sp, x: attitude(sp, x, floor), space,
                           lo, hi, sampled=None, formula="", variables=variables,
                           enough=-b_hi.value, needed=-level, **opts)
    beta_c_sup = _max_abs(b_hi, b_lo, "beta_c_sup",
                          "max(sup beta^c, -inf beta^c), beta^c = atan2(-u1 sin, u1 cos) of the "
                          f"world-frame thrust, its vertical part proven >= {floor:.6g}",
                          None)
    turn = direction_factor(scenario)
    ell = Bound(name="lipschitz", sense="sup", value=u1_sup.value * turn.upper,
                attained=None, sampled=None, method="interval",
                evaluations=u1_sup.evaluations + turn.evaluations,
                converged=u1_sup.converged and turn.converged, stopped=u1_sup.stopped,
                variables=variables + ("beta_tilde1",),
                formula=f"sup u1^c x sup_gamma |M(0)^-1 tau(1, 0, gamma + pi/2, 0)| = "
                        f"sup u1^c x {turn.upper:.6g} (mean value theorem in beta~1: ell of (14))")
    gain = Bound(name="attitude_gain", sense="sup", value=allocation_gain(scenario),
                 attained=None, sampled=None,
                 method="analytic", evaluations=0, converged=True, variables=("alpha", "tau", "beta"),
                 formula="K_c <= 2 ||M^-1 W|| ||Pi||, for every force error (allocation_gain)")
    carrier = {}
    if domain.P_beta is not None:
        # An unbounded enclosure (a box where the thrust may vanish, or beta^c at atan2's
        # cut) proves nothing: that bound is left out, and its sampled value stays in use.
        carrier = {name: b for name, b in carrier_bounds(
            scenario, domain, max_evaluations=carrier_evaluations).items()
            if math.isfinite(b.value)}
    return Bounds(u1_sup=u1_sup, u1_inf=u1_inf, beta_c_sup=beta_c_sup, lipschitz=ell,
                  vertical_thrust_inf=vertical,
                  attitude_gain=gain, scenario_sha256="", domain=domain.key(),
                  seconds=time.perf_counter() - start, **carrier)


# --------------------------------------------------------------------------- cached


def proven_bounds(scenario: Scenario, domain: ProofDomain, *, cache: bool = True,
                  max_evaluations: int = MAX_EVALUATIONS, rtol: float = RTOL,
                  max_seconds: float | None = None, samples=None,
                  carrier_sampled=None) -> Bounds:
    """The domain's constants of the proof, proven, with the sampled values beside them.

    The bounds are computed on :func:`lrctl.intervals.cache.proof_inputs` of ``scenario``
    (the tables they read; fixed values in the others), so that scenarios that differ only
    in the observer, eps, the eps grid, the integrator's or the sampler's settings share
    them; the sampled values are ``scenario``'s own, computed on every call.

    Parameters
    ----------
    scenario : Scenario
    domain : ProofDomain
    cache : bool, optional
        Read and write the proven part under :func:`~lrctl.intervals.cache.cache_dir`
        (``proven-bounds/<key>.json``, the key a hash of every argument of the computation:
        the scenario's proof inputs, the domain, the budgets, and the source of
        :mod:`lrctl.intervals` and of the modules it imports). Written atomically (a
        temporary file, then rename); an unreadable entry is recomputed.
    max_evaluations : int, optional
        Branch-and-bound budget per bound. The bounds are sound whatever the budget; a
        larger one only tightens them (``Bound.converged`` says whether the tolerance was
        reached).
    rtol : float, optional
        Relative gap at which a branch and bound stops.
    max_seconds : float, optional
        Wall-clock budget per bound. A result in which any bound stopped on it is returned
        but not cached (the cache holds only results that the box budget determines).
    samples : lrctl.stability.domain.DomainSamples, optional
        The points whose sampled values go beside the proven ones (``verify`` passes its
        own); default, the scenario's sampler on ``domain``.
    carrier_sampled : dict, optional
        The sampled values beside the carrier bounds (:func:`carrier_bounds`), computed on
        ``samples``.
    """
    inputs = dict(scenario=proof_inputs(scenario), domain=domain,
                  max_evaluations=max_evaluations, rtol=rtol, max_seconds=max_seconds,
                  carrier_evaluations=CARRIER_EVALUATIONS)
    proven, hit = cached("proven-bounds", _prove, inputs, encode=Bounds.to_json,
                         decode=Bounds.from_json, cache=cache,
                         keep=lambda b: not any(x.stopped == "time" for _, x in b.items()))
    return replace(_beside(proven, scenario, domain, samples, carrier_sampled), cached=hit)


def _maximum_json(m: Maximum) -> dict:
    return {"upper": m.upper, "lower": m.lower, "argmax": [float(x) for x in m.argmax],
            "evaluations": int(m.evaluations), "converged": bool(m.converged),
            "stopped": m.stopped}


def _maximum_from_json(doc: dict) -> Maximum:
    return Maximum(**{**doc, "argmax": tuple(doc["argmax"])})


def cached_maximum(kind: str, compute, inputs: dict, cache: bool) -> Maximum:
    """``compute(**inputs)``, a :class:`Maximum`, through :func:`cached` under ``kind`` (one
    that stopped on a wall clock is not written)."""
    return cached(kind, compute, inputs, encode=_maximum_json, decode=_maximum_from_json,
                  keep=lambda m: m.stopped != "time", cache=cache)[0]


def proven_jerk_residual(scenario: Scenario, P_e, c_e: float, P_beta, c_beta: float, h0, *,
                         max_evaluations: int, rtol: float, cache: bool = True) -> Maximum:
    """:func:`lrctl.intervals.jerk_residual_bound` on the proof inputs of ``scenario``,
    cached as :func:`proven_bounds` is (the key: every argument, and the code).

    Parameters
    ----------
    scenario : Scenario
    P_e, c_e, P_beta, c_beta, h0, max_evaluations, rtol
        As :func:`~lrctl.intervals.jerk_residual_bound`.
    cache : bool, optional
        False: compute it, and read and write nothing.

    Returns
    -------
    Maximum
    """
    inputs = dict(scenario=proof_inputs(scenario), P_e=np.asarray(P_e, dtype=float),
                  c_e=float(c_e), P_beta=np.asarray(P_beta, dtype=float), c_beta=float(c_beta),
                  h0=np.asarray(h0, dtype=float), max_evaluations=int(max_evaluations),
                  rtol=float(rtol))
    return cached_maximum("jerk-residual", jerk_residual_bound, inputs, cache)


def command_rate_bound(scenario: Scenario, P_e, c_e: float, delta: float, thrust_floor: float, *,
                       max_evaluations: int = RATE_EVALUATIONS, rtol: float = RATE_RTOL) -> Maximum:
    """``sup |beta^c'|`` along the state-feedback field over ``[0, t_final] x Omega_e x
    {|beta - beta^c| <= delta}``: branch and bound on both signs of the mean-value form of
    :meth:`lrctl.intervals.command_rate.RateSpace.rate`.

    Parameters
    ----------
    scenario : Scenario
    P_e, c_e : ndarray (6, 6), float
        ``Omega_e = {e^T P_e e <= c_e}``.
    delta : float
        Bound on ``|beta - beta^c|`` [rad].
    thrust_floor : float
        A proven lower bound on ``u1^c`` over the domain [N], or 0 (none).
    max_evaluations : int
        Boxes per sign.
    rtol : float

    Returns
    -------
    Maximum
        ``upper`` the proven bound [rad/s] (``inf`` when an enclosure stays unbounded, e.g.
        without a thrust floor), ``lower`` the largest ``|beta^c'|`` found at a point of the
        domain.
    """
    space = RateSpace(scenario, P_e, c_e, delta, thrust_floor)
    return _sup_abs(space.rate, space.lo, space.hi, CARRIER_BALLS, feasible=space.feasible,
                    contract=space.contract, project=space.project, collapsible=space.collapsible, scale=space.scale(),
                    rtol=rtol, max_evaluations=max_evaluations)


def proven_command_rate(scenario: Scenario, P_e, c_e: float, delta: float, thrust_floor: float, *,
                        max_evaluations: int = RATE_EVALUATIONS, rtol: float = RATE_RTOL,
                        cache: bool = True) -> Maximum:
    """:func:`command_rate_bound` on the proof inputs of ``scenario``, cached as
    :func:`proven_bounds` is (the key: every argument, and the code).

    Parameters
    ----------
    scenario, P_e, c_e, delta, thrust_floor, max_evaluations, rtol
        As :func:`command_rate_bound`.
    cache : bool, optional
        False: compute it, and read and write nothing.

    Returns
    -------
    Maximum
    """
    inputs = dict(scenario=proof_inputs(scenario), P_e=np.asarray(P_e, dtype=float),
                  c_e=float(c_e), delta=float(delta), thrust_floor=float(thrust_floor),
                  max_evaluations=int(max_evaluations), rtol=float(rtol))
    return cached_maximum("command-rate", command_rate_bound, inputs, cache)
