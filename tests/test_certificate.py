"""lrctl.stability.certificate.verify on the default scenario and on scenarios built to fail."""

import dataclasses
import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from lrctl.exceptions import ConfigError
from lrctl.scenario import default_scenario, load
from lrctl.held_set import used
from lrctl.simulation import simulate
from lrctl.stability import certificate as C, plant_eps as PE
from lrctl.stability.hypotheses import Check
from lrctl.stability.singular import lmi_eps_star
from lrctl.stability.validation import comparison_system

ROOT = Path(__file__).resolve().parents[1]

REQUIRED = {"schema_version", "P_e", "P_beta", "c_e", "c_beta", "lipschitz_e_beta",
            "fixed_point_converged", "delta", "delta_max", "d_range", "eps", "eps_star",
            "checks", "passed", "caveats", "sampled_used", "provenance"}


@pytest.fixture(scope="module")
def scenario():
    return default_scenario()


@pytest.fixture(scope="module")
def certifiable(verified):
    return verified(load(ROOT / "analysis" / "certifiable.toml"))


@pytest.fixture(scope="module")
def result(scenario, verified):
    return verified(scenario)


def _check(result, name):
    (check,) = [c for c in result.checks if c.name == name]
    return check


def _strict(doc):
    """The document through strict JSON text and back (no NaN, no Infinity)."""
    def refuse(token):
        raise ValueError(f"non-standard JSON constant {token}")
    return json.loads(json.dumps(doc, allow_nan=False), parse_constant=refuse)


def test_json_schema_without_nan(result):
    doc = _strict(result.to_json())
    assert REQUIRED <= set(doc)
    assert doc["schema_version"] == 10 and doc["construction"] == "tight"
    # The paper's construction under "paper", with the same keys as the top level has.
    for key in ("P_e", "c_e", "c_beta", "lipschitz_e_beta", "fixed_point_converged",
                "delta_max", "d_range", "fixed_point", "khalil", "lmi", "saturation"):
        assert key in doc["paper"], key
    assert set(doc["paper"]["eps_star"]) == {"khalil", "lmi"}
    assert all(set(f) == {"name", "paper", "tight", "improvement", "why"}
               for f in doc["factors"])
    assert np.array(doc["P_e"]).shape == (6, 6) and np.array(doc["P_beta"]).shape == (2, 2)
    assert set(doc["lipschitz_e_beta"]) >= {"analytic", "sampled"}
    assert set(doc["eps_star"]) == {"khalil", "lmi", "empirical"}
    assert doc["eps_star"]["empirical"] is None
    assert len(doc["d_range"]) == 2
    for check in doc["checks"]:
        assert set(check) >= {"name", "reference", "value", "threshold", "passed", "method"}
        assert isinstance(check["passed"], bool)
    assert doc["passed"] == all(c["passed"] for c in doc["checks"])
    assert {"sharpened", "fixed_point", "observer", "comparison_system", "lemma1"} <= set(doc)
    for term in doc["comparison_system"]["terms"]:
        assert term["formula"] and term["method"] in ("analytic", "interval", "sampled")
    for c in doc["comparison_system"]["constant_inputs"]:
        assert c["formula"] and c["method"] in ("analytic", "interval", "sampled") and c["bound"] >= 0
    assert [f["label"] for f in doc["comparison_system"]["domain"]] == ["Omega_e", "Omega_beta"]
    assert doc["caveats"] and all(set(c) == {"name", "reference", "detail"} for c in doc["caveats"])
    # The caveats are not checks: passed reflects the checks alone.
    assert not any("covers the implemented loop" in c["name"] for c in doc["checks"])


def test_nonfinite_numbers_become_null_with_a_message(result):
    # A finite document has no messages; an inf put into a typed part is written as null
    # with a message naming where it was.
    assert result.to_json()["messages"] == []
    broken = dataclasses.replace(result, timings={"stage": math.inf, "other": 1.0})
    doc = _strict(broken.to_json())
    assert doc["timings"] == {"stage": None, "other": 1.0}
    assert doc["messages"] == ["timings.stage: inf is not representable in JSON; written as null"]
    check = Check("x", "eq. (1)", math.inf, 1.0, False, "analytic", id="x")
    assert check.value is None and "inf" in check.note


def test_every_check_has_a_unique_snake_case_id_and_round_trips_through_json(result):
    """The id is what scripts and the report key on: unique, snake_case, in the JSON, and a
    check's JSON is exactly its fields (Check(**doc) rebuilds it)."""
    ids = [c.id for c in result.checks]
    assert len(set(ids)) == len(ids)
    assert all(re.fullmatch(r"[a-z][a-z0-9]*(_[a-z0-9]+)*", i) for i in ids), ids
    doc = result.to_json()
    assert [c["id"] for c in doc["checks"]] == ids
    fields = [f.name for f in dataclasses.fields(Check)]
    assert all(list(c) == [*fields, "provenance"] for c in doc["checks"])  # provenance: from method
    assert [Check(**{k: c[k] for k in fields}) for c in doc["checks"]] == list(result.checks)
    with pytest.raises(ValueError, match="Check.id: 'Not an id' is not allowed"):
        Check("x", "eq. (1)", 1.0, 1.0, True, "analytic", id="Not an id")


def test_the_causes_hold_the_facts_their_checks_are_about(result):
    """cause: the structured facts behind a verdict, equal to the certificate's own numbers."""
    by_id = {c.id: c for c in result.checks}
    fp = result.omega.fixed_point
    assert by_id["fixed_point_converges"].cause == {"iterations": len(fp.history), "delta": result.delta}
    for bound in result.domain.saturation:
        assert by_id[f"saturation_{bound.name}"].cause == {
            "estimate": bound.name, "suggested": bound.suggested, "required": bound.sup}
    assert by_id["initial_estimation_covered"].cause == {"peaking": list(result.plant.initial.peaking)}
    lmi = result.plant.lmi
    # The default's eps = 0.01 lies below the search's certified end, so it is not solved apart.
    assert lmi.configured is not None and not lmi.configured.solved and lmi.configured.certified
    assert by_id["eps_certified"].cause == {"lmi_feasible": lmi.feasible, "lmi_reason": lmi.reason,
                                            "configured_solved": False}
    # The fixed point converges on this scenario: no check is marked as on the one-shot domain.
    assert fp.converged and not any("domain" in c.cause for c in result.checks)


def test_joint_certificate_reported_beside_the_cascade(result):
    """On the default the cascade converges at delta = 0.1, so the chain stays on it; the
    joint certificate converges further and is reported with the domain the chain uses."""
    doc = _strict(result.to_json())
    j = doc["joint"]
    assert j["domain_used_by_chain"] == "tight" == doc["construction"]
    assert j["delta_max_cascade"] == doc["delta_max"] < j["delta_max"]["value"]
    assert j["certifies_larger_delta"] is result.joint_certifies_larger_delta is True
    assert j["ellipsoid"]["valid"] and j["ellipsoid"]["max_eig_derivative"] < 0
    assert np.array(j["P_e"]).shape == (6, 6) and len(j["e_extent"]) == 2
    assert not any(c.id.startswith("joint_") for c in result.checks)  # only when it is used
    from lrctl.reporting.terminal import render_table
    assert "joint (e, beta~) certificate: delta_max" in render_table(result, width=200)


def test_khalil_praly_interval_beside_the_impulse_bound(result):
    """The default's carrier x~2 error peaks: the impulse bound decides the check, and the
    Khalil-Praly condition is reported beside it with all six clip levels it needs."""
    pk = result.peaking
    assert set(pk.levels) == {"e1", "e2", "sigma_q", "beta1", "beta2", "varsigma_beta"}
    assert all(level == getattr(result.scenario.observer.saturation, n)
               for n, (level, _) in pk.levels.items())
    assert 0.0 < pk.T0 == min(pk.T0_platform, pk.T0_carrier)
    assert pk.holds == (pk.T_eps <= pk.T0)
    assert 0.0 < pk.eps_max < result.eps and not pk.holds   # T(0.01) ~ 0.58 s > T0 ~ 3 ms
    check = next(c for c in result.checks if c.id == "initial_estimation_covered")
    assert check.passed and pk.note in check.note
    doc = _strict(result.to_json())
    assert doc["peaking"]["eps_max"] == pk.eps_max and doc["peaking"]["note"] == pk.note


def test_a_saturation_level_below_omega_says_what_is_needed(result):
    """The default's e1 clip level (0.5) lies below sup |e1| over the tight Omega_e: the
    failure reason names the field, its value and the level the proof needs."""
    bad = [c for c in result.checks if c.id.startswith("saturation_") and not c.passed]
    for c in bad:
        name = c.cause["estimate"]
        assert c.cause["required"] == c.value > c.threshold
        assert c.note.startswith(f"observer.saturation.{name} = {c.threshold:.6g} is below "
                                 f"sup |{name}| over Omega = {c.value:.6g}, allowed: a level >= ")
    from lrctl.reporting.terminal import render_table
    text = render_table(result, width=400)
    assert all(f"allowed: a level >= {c.value:.6g}" in text for c in bad)


def test_paper_levels_against_their_definitions(result, scenario):
    delta = scenario.certificate.delta
    P_b = solve_continuous_lyapunov(scenario.gains.carrier_matrix().T, -np.eye(2))
    P_e = solve_continuous_lyapunov(scenario.gains.platform_matrix().T, -np.eye(6))
    lam_b, lam_e = np.linalg.eigvalsh(P_b), np.linalg.eigvalsh(P_e)
    omega = result.paper.omega
    assert omega.c_beta == pytest.approx(lam_b[0] * delta**2, rel=1e-9)
    # The default fixed point diverges, so Omega_e is the paper's one-shot construction.
    assert not omega.fixed_point.converged
    assert omega.domain_source.startswith("first iterate")
    ell0 = omega.fixed_point.first.lipschitz
    assert omega.c_e == pytest.approx(lam_e[-1] * (2 * lam_e[-1] * ell0 * delta) ** 2, rel=1e-9)
    lo, hi = result.paper.lemma1.d_range
    assert lo == 0.0 and hi == pytest.approx(1 / (lam_e[-1] * omega.lipschitz) ** 2, rel=1e-9)


def test_tight_levels_against_their_definitions(result, scenario):
    delta = scenario.certificate.delta
    P_b = solve_continuous_lyapunov(scenario.gains.carrier_matrix().T, -np.eye(2))
    omega = result.omega
    assert omega.c_beta == pytest.approx(delta**2 / np.linalg.inv(P_b)[0, 0], rel=1e-9)
    # Boyd's inequality A Q + Q A^T + a Q + B B^T / a <= 0 (here = 0) for the ellipsoid.
    A, ell = scenario.gains.platform_matrix(), omega.ellipsoid
    B = np.vstack([np.zeros((3, 3)), np.eye(3)])
    R = A @ ell.Q + ell.Q @ A.T + ell.rate * ell.Q + B @ B.T / ell.rate
    assert np.max(np.linalg.eigvalsh(R)) <= 1e-9 * np.max(np.abs(ell.Q))
    # Self-consistent: ell on Omega_e builds a level (ell delta)^2 at most c_e (just below).
    level = (omega.fixed_point.lipschitz * delta) ** 2
    assert omega.fixed_point.converged and level <= omega.c_e <= level * (1 + 1e-4)
    assert omega.lipschitz == pytest.approx(omega.lipschitz_direction)
    assert omega.lipschitz < omega.lipschitz_paper


def test_levels_do_what_they_are_for(result, scenario):
    """Sampled, not restated. Paper: Omega_beta keeps |beta~| <= delta, and on the boundary
    of Omega_e the worst case of (13), -|e|^2 + 2 |P_e e| ell delta, is <= 0. Tight:
    Omega_beta keeps |beta~1| <= delta, and on the boundary of Omega_e the worst derivative
    2 e^T P (A e + B w), |w| <= ell delta, is <= 0 (the ellipsoid is invariant)."""
    rng = np.random.default_rng(0)
    delta = scenario.certificate.delta

    def boundary(P, c, n):
        z = rng.standard_normal((4000, n))
        return z / np.sqrt(np.einsum("ij,jk,ik->i", z, P, z))[:, None] * np.sqrt(c)

    P_b = result.lyapunov.P_beta.P
    paper, tight = result.paper.omega, result.omega
    assert np.max(np.linalg.norm(boundary(P_b, paper.c_beta, 2), axis=1)) <= delta * (1 + 1e-9)
    b = boundary(P_b, tight.c_beta, 2)
    assert np.max(np.abs(b[:, 0])) <= delta * (1 + 1e-9)
    assert np.max(np.abs(b[:, 0])) >= 0.99 * delta            # and the level is the largest
    P_e = result.lyapunov.P_e.P
    ell0 = paper.fixed_point.first.lipschitz
    e = boundary(P_e, paper.c_e, 6)
    worst = -np.sum(e * e, axis=1) + 2 * np.linalg.norm(e @ P_e, axis=1) * ell0 * delta
    assert np.max(worst) <= 1e-9 * paper.c_e
    A, P = scenario.gains.platform_matrix(), tight.rule.P
    e = boundary(P, tight.c_e, 6)
    Pe = e @ P
    worst = 2 * np.einsum("ij,ij->i", Pe, e @ A.T) + 2 * np.linalg.norm(Pe[:, 3:], axis=1) \
        * tight.fixed_point.lipschitz * delta
    assert np.max(worst) <= 1e-9 * tight.c_e


def test_sampled_estimates_below_the_analytic_bounds(result):
    assert _check(result, "sampled ell <= analytic ell").passed
    assert _check(result, "sampled sup u1^c <= analytic bound").passed
    omega = result.omega
    assert result.domain.evaluation.lipschitz <= omega.lipschitz_direction <= omega.lipschitz


def test_configured_eps_against_the_lmi(certifiable):
    """Inside and outside the certified interval of a scenario the LMI certifies."""
    lmi = certifiable.plant.lmi.eps_star
    assert certifiable.plant.lmi.feasible and lmi > 0.0
    # Without the cross-term extension (tested in test_cross_term.py): the block-diagonal
    # certificate alone covers 0.5 eps*, and nothing covers 2 eps*.
    block = certifiable.scenario.replace(**{"certificate.cross_term_solves": None})
    inside = C.verify(block, eps=0.5 * lmi)
    outside = C.verify(block, eps=2.0 * lmi)
    assert _check(inside, "eps <= certified eps* (LMI)").passed
    assert not _check(outside, "eps <= certified eps* (LMI)").passed
    assert _check(certifiable, "eps* order: Khalil <= LMI").passed
    assert 0.0 < certifiable.eps_star.khalil <= certifiable.eps_star.lmi


def test_eps_above_the_certified_value_fails(scenario):
    r = C.verify(scenario, eps=5.0)
    check = _check(r, "eps <= certified eps* (LMI)")
    assert not check.passed and check.value == 5.0 and check.threshold == r.plant.lmi.eps_star
    assert not r.passed


def test_infeasible_lmi_is_reported_not_raised(scenario, monkeypatch):
    # The plant's comparison system is a cascade, so its LMI is feasible; substitute a
    # genuinely infeasible one (the validation case far above its exact eps* ~ 0.62).
    infeasible = comparison_system((4.0, 4.0), (1.0, 0.5), (3.0, 3.0, 1.0))
    monkeypatch.setattr(PE, "lmi_eps_star",
                        lambda system, **kw: lmi_eps_star(infeasible, eps_lo=5.0, eps_hi=10.0))
    r = C.verify(scenario)
    assert not r.plant.lmi.feasible and r.plant.lmi.eps_star == 0.0
    assert not _check(r, "eps <= certified eps* (LMI)").passed
    doc = _strict(r.to_json())
    assert doc["eps_star"]["lmi"] == 0.0 and not doc["passed"]


def test_assumption_2_breaks_with_a_steep_descent(scenario):
    """A reference that accelerates downwards faster than g needs the thrust reversed."""
    steep = scenario.replace(**{"reference.segments": [
        {"target": [0.0, -3.0, 0.0], "duration": 1.0}, {"target": [0.0, 0.0, 0.0], "duration": 1.0}]})
    r = C.verify(steep, delta=1e-5)
    check = _check(r, "sup |beta^c| < pi/2 - delta")
    assert check.reference == "Assumption 2"
    assert not check.passed and check.value >= math.pi / 2 - 1e-5


def test_assumption_2_breaks_with_a_huge_delta(scenario):
    r = C.verify(scenario, delta=1.5)
    check = _check(r, "sup |beta^c| < pi/2 - delta")
    assert not check.passed and check.threshold == pytest.approx(math.pi / 2 - 1.5)


@pytest.mark.parametrize("kw", [{"delta": 0.0}, {"delta": 2.0}, {"delta": math.nan},
                                {"eps": 0.0}, {"eps": -1.0}, {"eps": math.inf}])
def test_invalid_overrides(scenario, kw):
    with pytest.raises(ConfigError):
        C.verify(scenario, **kw)


def test_runs_at_the_certified_eps_stay_inside_the_certified_omega(result, scenario):
    """Soundness on the default: at the certified eps* and at eps*/2 the ehgo loop stays in
    the certified Omega (e^T P e <= c_e, V_beta <= c_beta: ``Certificate.held``) for the whole run."""
    assert _check(result, "initial e in Omega_e").passed
    assert _check(result, "initial beta~ in Omega_beta").passed
    assert result.eps_star.lmi > 0.0
    for eps in (result.eps_star.lmi, 0.5 * result.eps_star.lmi):
        run = simulate(scenario.replace(**{"observer.eps": eps}), mode="ehgo")
        assert run.ok
        assert max(used(run, result.held).values()) <= 1.0


def test_sharpened_constants_side_by_side(result):
    sharp = result.sharpened
    assert sharp.P_e.lambda_min >= result.lyapunov.P_e.lambda_min * (1 - 1e-9)
    assert sharp.P_e.condition_number <= result.lyapunov.P_e.condition_number * (1 + 1e-9)
    assert sharp.c_beta == pytest.approx(sharp.P_beta.lambda_min * result.delta**2)
    doc = result.to_json()["sharpened"]
    assert np.array(doc["P_e"]["P"]).shape == (6, 6) and doc["P_e"]["solver"]


@pytest.mark.slow
def test_empirical_order_check(certifiable):
    """certifiable.toml stays in its certified Omega at eps = 0.16 and leaves it at 0.32 (the
    loop at rest is unstable there): the exit is bisected between them, lies above the
    LMI's eps*, and the order check says so."""
    sc = certifiable.scenario.replace(**{"certificate.eps_grid": [0.16, 0.32],
                                         "certificate.cross_term_solves": None})
    r = C.verify(sc, empirical=True)
    emp = r.empirical
    assert [run.eps for run in emp.runs][:2] == [0.16, 0.32] and emp.grid_eps_star == 0.32
    assert 0.16 <= emp.largest_inside < emp.eps_star <= 0.32
    assert emp.eps_star / emp.largest_inside <= 1 + 1.01 * emp.rtol
    doc = _strict(r.to_json())
    assert doc["eps_star"]["empirical"] == emp.eps_star
    check = _check(r, "eps* order: LMI <= empirical")
    assert check.passed and check.value == r.eps_star.lmi < emp.eps_star
