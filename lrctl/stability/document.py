"""The ``lrctl verify --json`` document of a :class:`~lrctl.stability.certificate.Certificate`.

One systematic mapping instead of a hand-kept one: every dataclass becomes the dict of its
fields (:func:`to_plain`, recursively), except where a :class:`View` in :data:`VIEWS` says
which fields a type leaves out (internal matrices, the terms a report does not need),
renames, converts or adds (properties and derived numbers such as eigenvalues). Arrays become
lists and tuples lists; :func:`lrctl.output.json_clean` then replaces a NaN or inf by null,
and each such place is listed in ``messages``. The keys of :func:`document` are the
document's contract (:data:`SCHEMA_VERSION`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..held_set import HeldFactor
from ..output import json_clean
from .domain import SaturationBound
from .hypotheses import Check, Lemma1
from .invariant import DeltaMax, FixedPoint
from .joint import JointCertificate, JointEllipsoid
from .lyapunov import LyapunovSolution
from .observer_constants import ObserverConstants
from .provenance import METHODS, method_tag
from .singular import ConstantBound, DomainFactor, KhalilBound, LMICertificate, NormBound
from .singular.cross_term import CrossTermCertificate

__all__ = ["SCHEMA_VERSION", "VIEWS", "View", "document", "to_plain"]

#: 2: the top-level constants are the tight construction's, the paper's moved under
#: ``paper`` (same keys); ``P_e`` is the matrix of Omega_e; ``construction``, ``factors``,
#: ``omega_e_formula``, ``c_beta_formula`` and ``lipschitz_e_beta.paper_formula`` are new.
#: 3: provenance. ``sampled_used`` (next to ``passed``); the ``provenance`` block
#: (``methods``: the tags and their meaning; ``constants``: every scalar constant of the
#: certificate as ``{name, value, method, how, sampled, interval}``; ``sampled_in_verdict``:
#: the names of the sampled numbers the verdict uses); ``provenance`` (the tag) on every
#: check and every saturation row; ``domain.proven`` (the interval bounds, with the sampled
#: values beside them); ``comparison_system.bounds.attitude_gain`` is the analytic K_c, its
#: sampled ratio ``attitude_gain_sampled``; each check's stable ``id`` and its structured
#: ``cause``.
#: 4: ``joint``, the joint (e, beta~) certificate (:mod:`lrctl.stability.joint`): its
#: ellipsoid's re-check, fixed point, ``delta_max`` and e extents, with
#: ``delta_max_cascade``, ``certifies_larger_delta`` and ``domain_used_by_chain``
#: (``"tight"``, the cascade, or ``"joint"``; the top-level ``construction`` says the same);
#: ``peaking``, Khalil and Praly's T(eps) against T0 (:mod:`lrctl.stability.peaking`).
#: 5: exact linear couplings. Each term of ``comparison_system.terms`` (and of
#: ``lmi.terms`` where listed) carries ``exact`` (the coupling is known and substituted in
#: the LMI's linear part, not bounded; its ``gain`` is then its size at eps*) and
#: ``eps_power`` (it scales with ``eps^eps_power``); ``comparison_system.carrier_jerk_linear``
#: (``jacobian`` h0, ``sector``, ``linear``, ``remainder``, ``points``; null for the paper's
#: construction); ``comparison_system.lmi_eps_star_norm_bounds`` (the LMI's eps* with every
#: coupling a norm bound, when the exact system was tried; null otherwise). Where the exact
#: system is kept, the terms ``command_jerk_beta_linear`` and ``command_jerk_beta_residual``
#: replace ``command_jerk_beta``.
#: 6: ``lmi.configured`` (and ``paper.lmi.configured``): the LMI solved directly at the
#: scenario's eps when it lies strictly inside the search's final bracket
#: (:class:`~lrctl.stability.singular.configured.ConfiguredSolve`: ``eps``, ``solved``,
#: ``certified``, ``rho``, ``rate``, ``bracket``, ``note``); certified there, ``eps_star.lmi``
#: is that eps. ``checks[eps_certified].cause.configured_solved`` is new.
#: ``comparison_system.carrier_jerk_linear`` gains ``proven`` (the interval bound on the
#: jerk residual, used by ``command_jerk_beta_residual`` when finite), ``proven_lower`` and
#: ``evaluations``; ``sector`` stays the sampled bound beside it.
#: 7: ``lmi.extension`` (null unless ``certificate.cross_term_solves`` is set and the
#: cross-term LMI certified beyond the block-diagonal one): ``a``, ``b`` (the interval
#: ``[a, b]`` it certifies; ``eps_star.lmi`` is then ``b``, and the block-diagonal
#: certificate covers ``(0, a]``), ``rate``, ``rho``, ``level``, ``lambda_max_vertices``,
#: ``columns``, ``solves``, ``history`` (``[b, certified, rho, rates tried]`` per candidate)
#: and ``reason``. The scenario's ``certificate`` table may hold ``cross_term_solves``.
#: 8: ``carrier_lag`` (null unless ``observer.carrier = "filter"`` with
#: ``carrier_bandwidth_ratio``): the bound on ``|beta_f - beta^c|`` along the loop that is
#: part of the eps-scaled filter's certificate (``eps_bar``, ``ratio``, ``initial``, ``lag``,
#: ``nu``, ``total``, ``room``, ``holds``, ``eta``); a term's ``enters`` may be
#: ``"fast_rate"`` (a coupling inside the fast subsystem at its own rate).
#: 9: ``empirical.rest`` (the loop at rest after the last segment, :mod:`lrctl.rest_point`:
#: ``applies``, ``reason``, ``t``, ``state``, ``residual``, ``eps_limit``, ``eps_lo``,
#: ``eps_hi``) and each run's ``rest_max_real``. ``empirical.eps_star`` changes meaning: a run
#: that stays in Omega to t_final while the loop at rest is unstable at its eps counts as
#: leaving (on certifiable.toml 0.488 -> 0.26). ``lmi.chain``: further cross-term pieces after
#: ``lmi.extension`` (same fields), each starting where the last ended; ``eps_star.lmi`` is the
#: end of the last. Their ``multipliers`` are for the terms as given (the pieces are solved with
#: each term's input rescaled, ``cross_term.balanced``).
#: 10: ``empirical.held`` replaces ``empirical.c_e`` and ``c_beta``: the factors of Omega the
#: runs are held to (``label``, ``coordinates``, ``level``, ``formula``; :mod:`lrctl.held_set`),
#: in the coordinates of the carrier design (for a command filter Omega_beta is a set of ``b =
#: (beta - beta_f, beta_dot - beta_f')`` and ``|beta_f - beta^c|`` is held to its room; schema
#: 9 held every design to the paper's ``beta~``). Each run's ``used`` (label -> ``max v^T W v /
#: level``) replaces ``V_e_max`` and ``V_beta_max``; a run that leaves names the factors.
SCHEMA_VERSION = 10


def _complex(z) -> list:
    """Real poles as numbers; a complex set as ``[re, im]`` pairs (JSON has no complex)."""
    z = np.asarray(z)
    return z.real.tolist() if not np.iscomplexobj(z) or not np.any(z.imag) else \
        [[float(v.real), float(v.imag)] for v in z]


@dataclass(frozen=True)
class View:
    """How one dataclass appears in the document.

    Attributes
    ----------
    omit : tuple of str
        Fields left out.
    rename : dict
        ``field -> key``.
    convert : dict
        ``field -> function`` applied to the value before :func:`to_plain`.
    extra : callable, optional
        ``extra(obj) -> dict`` of keys added after the fields.
    """

    omit: tuple = ()
    rename: dict = field(default_factory=dict)
    convert: dict = field(default_factory=dict)
    extra: Callable | None = None


def _outcome(sol: LyapunovSolution) -> dict:
    o = sol.outcome
    return {"eigenvalues": np.linalg.eigvalsh(sol.P), "solver": o.solver if o else None,
            "status": o.status if o else None, "message": o.message if o else None}


#: The views of the types whose document differs from their fields.
VIEWS = {
    LyapunovSolution: View(omit=("name", "derivative_lambda_max", "outcome"), extra=_outcome),
    ObserverConstants: View(omit=("hinf_crosscheck", "crosscheck_note", "eps"),
                            rename={"lyapunov": "P0"},
                            convert={"normalized_poles": _complex, "physical_poles": _complex}),
    FixedPoint: View(omit=("direction",)),
    DeltaMax: View(omit=("direction",)),
    # ``estimate`` is in the check's cause and in the formula (the document keeps its keys).
    SaturationBound: View(omit=("estimate",), extra=lambda b: {"inactive": b.inactive,
                                           "provenance": method_tag(b.method)}),
    Check: View(extra=lambda c: {"provenance": method_tag(c.method)}),
    Lemma1: View(rename={"q_min": "lambda_min_Q"}, extra=lambda _: {
        "d_choice": "maximizes rate = lambda_min(Q)/max(d lambda_max(P_e), lambda_max(P_beta))"}),
    KhalilBound: View(omit=("contributions", "terms", "P_x", "P_f")),
    LMICertificate: View(omit=("P_x", "P_f", "lambda_max_fast", "lambda_min_P", "terms")),
    CrossTermCertificate: View(omit=("P_x", "N", "Q", "multipliers", "input_multipliers")),
    NormBound: View(omit=("input_matrix", "selector")),
    ConstantBound: View(omit=("input_matrix",)),
    DomainFactor: View(omit=("selector", "weight")),
    HeldFactor: View(omit=("weight",), extra=lambda f: {"formula": f.formula}),
    JointEllipsoid: View(omit=("Q", "n_e"), extra=lambda j: {"valid": j.valid, "P": j.P}),
    JointCertificate: View(omit=("rule",), extra=lambda j: {"formula": j.rule.formula,
                                                            "P_e": j.rule.P}),
}


def to_plain(obj):
    """``obj`` as dicts, lists and scalars: dataclasses through their :class:`View`."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        view = VIEWS.get(type(obj), View())
        out = {}
        for f in dataclasses.fields(obj):
            if f.name in view.omit:
                continue
            value = getattr(obj, f.name)
            if f.name in view.convert:
                value = view.convert[f.name](value)
            out[view.rename.get(f.name, f.name)] = to_plain(value)
        if view.extra is not None:
            out.update({k: to_plain(v) for k, v in view.extra(obj).items()})
        return out
    if isinstance(obj, dict):
        return {k: to_plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    return obj


def _nonfinite(doc, path: str = ""):
    """The paths of the NaN and inf numbers in a plain document."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _nonfinite(v, f"{path}.{k}" if path else k)
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _nonfinite(v, f"{path}[{i}]")
    elif isinstance(doc, float) and not math.isfinite(doc):
        yield f"{path}: {doc!r} is not representable in JSON; written as null"


def construction_document(cons, scenario) -> dict:
    """The keys one construction fills (the top level for the tight one, ``paper`` for the
    paper's): the same keys for both."""
    omega, dom, plant = cons.omega, cons.domain, cons.plant
    ev = dom.evaluation
    return {
        "P_e": omega.rule.P, "omega_e_formula": omega.rule.formula,
        "c_e": omega.c_e, "c_beta": omega.c_beta, "c_beta_formula": omega.c_beta_formula,
        "domain_source": omega.domain_source,
        "lipschitz_e_beta": omega.lipschitz_summary(ev, scenario),
        "fixed_point_converged": omega.fixed_point.converged,
        "delta": omega.delta, "delta_max": omega.delta_max.value,
        "d_range": cons.lemma1.d_range,
        "eps_star": {"khalil": plant.khalil.eps_star, "lmi": plant.lmi.eps_star},
        "fixed_point": omega.fixed_point,
        "delta_max_detail": omega.delta_max,
        "delta_max_direction_exact": omega.delta_max_direction,
        "domain": {"samples": ev.n, "seed": scenario.certificate.seed, "c_e": omega.c_e,
                   "delta": omega.delta, "u1_sup_sampled": ev.u1_sup,
                   "u1_sup_bound": omega.u1_bound, "u1_inf_sampled": ev.u1_inf,
                   "beta_c_sup_sampled": ev.beta_c_sup, "beta_c_ddot_sup_sampled": dom.beta_c_ddot_sampled,
                   "beta_c_ddot_points": dom.beta_c_ddot_points,
                   "proven": None if dom.proven is None else dom.proven.to_json()},
        "saturation": dom.saturation,
        "lemma1": cons.lemma1,
        "initial_levels": {"V_e": dom.initial_levels[0], "V_beta": dom.initial_levels[1]},
        "comparison_system": _comparison_system(plant),
        "khalil": plant.khalil,
        "lmi": plant.lmi,
        "carrier_lag": None if cons.carrier_lag is None else dict(
            to_plain(cons.carrier_lag), total=cons.carrier_lag.total, holds=cons.carrier_lag.holds),
    }


def document(cert) -> dict:
    """The JSON document (schema :data:`SCHEMA_VERSION`) of a certificate, as plain data.

    The top level is the certificate (the tight construction), with the summary keys a
    script reads first; ``paper`` holds the paper's construction under the same keys;
    ``factors`` the side-by-side factors of :func:`lrctl.stability.tight.factors`.
    """
    doc = {"schema_version": SCHEMA_VERSION,
           "scenario": {"name": cert.scenario.name, "digest": cert.scenario.digest()},
           "construction": cert.tight.name}
    doc.update(construction_document(cert.tight, cert.scenario))
    doc.update({
        "P_beta": cert.lyapunov.P_beta.P,
        "eps": cert.eps,
        "eps_star": cert.eps_star,
        "checks": cert.checks,
        "passed": cert.passed,
        "sampled_used": bool(cert.sampled_in_verdict),
        "provenance": {"methods": METHODS, "constants": cert.constants,
                       "sampled_in_verdict": cert.sampled_in_verdict},
        "caveats": cert.caveats,
        "factors": cert.factors,
        "paper": construction_document(cert.paper, cert.scenario),
        "lyapunov": {"P_e": cert.lyapunov.P_e, "P_beta": cert.lyapunov.P_beta},
        "observer": cert.lyapunov.observer,
        "empirical": cert.empirical,
        "sharpened": dict(to_plain(cert.sharpened), delta_max=cert.sharpened.delta_max.value),
        "joint": None if cert.joint is None else dict(
            to_plain(cert.joint), delta_max_cascade=cert.cascade_delta_max.value,
            certifies_larger_delta=cert.joint_certifies_larger_delta,
            domain_used_by_chain=cert.tight.name),
        "peaking": None if cert.peaking is None else dict(to_plain(cert.peaking),
                                                           note=cert.peaking.note),
        "timings": cert.timings,
    })
    plain = to_plain(doc)
    messages = list(_nonfinite(plain))
    clean = json_clean(plain)
    clean["messages"] = messages
    return clean


def _comparison_system(plant) -> dict:
    initial = plant.initial
    return {
        "weight": plant.weight, "bounds": plant.bounds, "terms": plant.terms,
        "constant_inputs": plant.inputs, "domain": plant.domain,
        "initial_condition": {"x0": initial.x0, "eta0_by_power": initial.eta0,
                              "eta_labels": initial.labels, "peaking": initial.peaking,
                              "chi0": plant.errors.chi0, "chi_hat0": plant.errors.chi_hat0},
        "carrier_jerk": plant.jerk, "carrier_jerk_linear": plant.jerk_linear,
        "lmi_eps_star_norm_bounds": plant.lmi_norm_bounds,
        "excluded": plant.excluded,
    }
