"""How every constant of the certificate was obtained, and whether the verdict rests on a
sampled one.

Every number ``lrctl verify`` reports carries one of the :data:`METHODS` tags:

``analytic``
    a closed-form bound or an exact computation over the whole domain (eigenvalues, a
    Lyapunov solve checked by its residual, the extent of an ellipsoid, a formula whose
    reference part is enclosed over every time);
``interval``
    proven by outward-rounded interval arithmetic and branch and bound over the whole
    domain, time included (:mod:`lrctl.intervals`);
``lmi``
    a semidefinite program's answer, re-checked by eigenvalues;
``sampled``
    the largest value over sample points of the domain: a lower estimate of the supremum,
    not a bound;
``simulation``
    measured on simulated trajectories.

:func:`constants` lists the certificate's scalar constants with their tag, the formula or
procedure, and the sampled and interval values beside them where both exist;
:func:`sampled_in_verdict` names the sampled numbers the verdict depends on: the checks
whose value is sampled (except the consistency checks that hold a sample against a proven
bound, :data:`CONSISTENCY_PREFIX`) and the comparison system's terms and inputs whose gain is
sampled (they enter the LMI's eps*).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CONSISTENCY_PREFIX", "METHODS", "Constant", "constants", "method_tag",
           "sampled_in_verdict"]

#: The provenance tags and what each one means (the ``provenance.methods`` block of the JSON).
METHODS = {
    "analytic": "a closed-form bound or an exact computation over the whole domain (eigenvalues, "
                "a Lyapunov solve checked by its residual, an ellipsoid's extent, a formula whose "
                "reference part is enclosed over every time)",
    "interval": "proven by outward-rounded interval arithmetic and branch and bound over the whole "
                "domain, time included",
    "lmi": "a semidefinite program's answer, re-checked by eigenvalues",
    "sampled": "the largest value over sample points of the domain: a lower estimate of the "
               "supremum, not a bound",
    "simulation": "measured on simulated trajectories",
}

#: Checks whose name starts with this hold a sample against a proven bound (a failure is a
#: bug); their sampled value is not a constant of the proof.
CONSISTENCY_PREFIX = "sampled "


def method_tag(method: str) -> str:
    """The :data:`METHODS` tag of a method text: its first word (``"LMI (CLARABEL)"`` ->
    ``"lmi"``, ``"sampled (20000 points)"`` -> ``"sampled"``).

    Raises
    ------
    ValueError
        For a text whose first word is not a tag.
    """
    word = method.strip().split(" ")[0].split("(")[0].lower()
    if word not in METHODS:
        raise ValueError(f"method {method!r}: its first word must be one of {sorted(METHODS)}")
    return word


@dataclass(frozen=True)
class Constant:
    """One constant of the certificate and how it was obtained.

    Attributes
    ----------
    name : str
        A stable key (``"lipschitz"``, ``"terms.attitude_1"``, ...).
    value : float or None
        The value the certificate uses.
    method : str
        Its :data:`METHODS` tag.
    how : str
        The formula or procedure.
    sampled : float or None
        The sampled estimate of the same quantity, when there is one (for a supremum it must
        not exceed ``value``; ``lrctl verify`` checks it).
    interval : float or None
        The interval branch and bound's value of the same quantity, when it was computed.
    """

    name: str
    value: float | None
    method: str
    how: str
    sampled: float | None = None
    interval: float | None = None

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"Constant {self.name}: method {self.method!r}; allowed: {sorted(METHODS)}")


#: Said of a sampled constant whose interval bound was attempted on the domain.
_UNPROVEN = ("; not proven by intervals on this domain (an enclosure unbounded there; the sector "
             "gains are not attempted where sup |beta^c''| is)")


def _interval(proven, name):
    bound = None if proven is None else getattr(proven, name)
    return None if bound is None else bound.value


def constants(construction, eps_star, checks) -> tuple:
    """The scalar constants of one construction (the certificate's, normally) with their tags.

    Parameters
    ----------
    construction : lrctl.stability.construction.Construction
    eps_star : lrctl.stability.certificate.EpsStar
    checks : sequence of Check
        The checks on ``construction`` (the domain's inf u1^c and sup |beta^c| take the
        value and method their check used).
    """
    om, dom, plant = construction.omega, construction.domain, construction.plant
    ev, proven, b, jerk = dom.evaluation, dom.proven, plant.bounds, plant.jerk
    checks = {c.name: c for c in checks}
    assumption, positive = checks["sup |beta^c| < pi/2 - delta"], checks["inf u1^c > 0"]
    out = [
        Constant("c_e", om.c_e, "analytic", f"level of Omega_e: {om.rule.formula} ({om.domain_source})"),
        Constant("c_beta", om.c_beta, "analytic", om.c_beta_formula),
        Constant("delta_max", om.delta_max.value, "analytic",
                 "largest delta whose fixed point converges (bisection)"),
        Constant("u1_sup", om.u1_bound, "analytic",
                 "max(m, a/L) |v~| + sqrt(a^2 w^4 + (J |v_alpha| / L)^2), the reference enclosed "
                 "over every time box", ev.u1_sup, _interval(proven, "u1_sup")),
        Constant("lipschitz", om.lipschitz, "analytic",
                 "ell of (14): sup u1 times the direction factor" if om.direction else
                 "ell of (14): sup u1 sqrt(1 + L^2) / lambda_min(M)", ev.lipschitz,
                 _interval(proven, "lipschitz")),
        Constant("u1_inf", positive.value, method_tag(positive.method),
                 "inf u1^c over the domain (the check 'inf u1^c > 0')", ev.u1_inf,
                 _interval(proven, "u1_inf")),
        Constant("beta_c_sup", assumption.value, method_tag(assumption.method),
                 "sup |beta^c| over the domain (Assumption 2)", ev.beta_c_sup,
                 _interval(proven, "beta_c_sup")),
        Constant("attitude_gain", b.attitude_gain, "analytic",
                 "K_c <= 2 ||M^-1 W|| ||Pi|| of the attitude allocation, for every force error",
                 b.attitude_gain_sampled),
        Constant("force_error_max", b.force_error_max, "analytic",
                 "largest |tau^c-hat - tau^c| the saturation allows"),
        Constant("rate_hat", b.rate_hat, "analytic", "sat_e2 + sup |alpha_dot^d|"),
        Constant("rate_true", b.rate_true, "analytic", "sup |alpha_dot^d| + sup_Omega_e |e2_alpha|"),
        Constant("beta_c_ddot_sup", dom.beta_c_ddot,
                 "sampled" if dom.beta_c_ddot_bound is None else "interval",
                 (f"sup |beta^c''| over {dom.beta_c_ddot_points} points (jets)"
                  if dom.beta_c_ddot_bound is None else
                  "sup |beta^c''| by interval branch and bound over the domain, time included")
                 + _UNPROVEN * (proven is not None and dom.beta_c_ddot_bound is None)
                 + (", behind the varsigma_beta saturation level" if jerk is not None else
                    " (reported: the command filter's saturation levels and certificate do not "
                    "use it)"), dom.beta_c_ddot_sampled,
                 _interval(proven, "beta_c_ddot_sup")),
        Constant("lemma1_rate", construction.lemma1.rate, "analytic",
                 "Lemma 1: rate of V = d V_e + V_beta"),
        Constant("initial_V_e", dom.initial_levels[0], "analytic", "e(0)^T P e(0)"),
        Constant("initial_V_beta", dom.initial_levels[1], "analytic", "V_beta(0) (jets for beta^c')"),
        Constant("eps_star_khalil", eps_star.khalil, "analytic", "Khalil's composite-Lyapunov bound"),
        Constant("eps_star_lmi", eps_star.lmi, "lmi", "bounded LMI certificate for (0, eps*]"),
    ]
    if eps_star.empirical is not None:
        out.append(Constant("eps_star_empirical", eps_star.empirical, "simulation",
                            "exit from Omega, bisected"))
    if jerk is not None:
        out.append(Constant("carrier_jerk_domain", jerk.domain, "sampled",
                            f"sup |beta^c'''| over {jerk.points} points (reported, not used)"))
        for part in jerk.PARTS:
            bound = None if proven is None else getattr(proven, f"jerk_{part}")
            method = jerk.method(part)
            out.append(Constant(
                f"carrier.jerk_{part}", getattr(jerk, part), method,
                (bound.formula if method == "interval" else f"sampled over {jerk.points} "
                 "points (central differences of the jets)" + _UNPROVEN * (proven is not None)),
                None if bound is None else bound.sampled, None if bound is None else bound.value))
    for s in dom.saturation:
        out.append(Constant(f"saturation.{s.name}", s.sup, method_tag(s.method), s.formula))
    for t in plant.terms:
        out.append(Constant(f"terms.{t.label}", t.gain, t.method, t.formula))
    for c in plant.inputs:
        out.append(Constant(f"inputs.{c.label}", c.bound, c.method, c.formula))
    return tuple(out)


def sampled_in_verdict(checks, plant) -> tuple:
    """Names of the sampled numbers the verdict depends on (see the module docstring)."""
    names = [c.name for c in checks
             if method_tag(c.method) == "sampled" and not c.name.startswith(CONSISTENCY_PREFIX)]
    names += [f"terms.{t.label}" for t in plant.terms if t.method == "sampled"]
    names += [f"inputs.{c.label}" for c in plant.inputs if c.method == "sampled"]
    return tuple(dict.fromkeys(names))
