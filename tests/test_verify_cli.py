"""``lrctl verify`` end to end: the two shipped scenarios, a clip level below what the proof
needs, a scenario built to break Assumption 2, and the order of the eps* estimates."""

import contextlib
import io
import json
import math
from pathlib import Path

import pytest

import lrctl
from lrctl.cli import main
from lrctl.reporting import terminal
from lrctl.scenario import dumps, load
from lrctl.stability.plant_eps import LMI_TOL

CERTIFIABLE = Path(__file__).resolve().parents[1] / "analysis" / "certifiable.toml"


def _run(capsys, *args):
    code = main(["verify", *map(str, args)])
    out = capsys.readouterr()
    return code, out.out, out.err


def _check(doc, name):
    (check,) = [c for c in doc["checks"] if c["name"] == name]
    return check


@pytest.fixture(scope="module", autouse=True)
def shared_certificates(verified):
    """The CLI's ``lrctl.verify`` returns the certificates computed once per test run
    (conftest.verified): test_certificate.py verifies the same two scenarios. What this module
    tests, the CLI's loading, table, --json and exit codes, runs in full on them."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(lrctl, "verify", verified)
        yield


def test_the_shared_stand_in_takes_every_option_of_verify(verified):
    """conftest.verified stands in for lrctl.verify here and in the report's tests: it must
    accept every keyword verify accepts (the CLI passes them all)."""
    import inspect

    from lrctl.stability.certificate import verify

    wanted = {n for n, p in inspect.signature(verify).parameters.items() if p.kind is p.KEYWORD_ONLY}
    taken = set(inspect.signature(verified).parameters)
    assert wanted <= taken, wanted - taken


@pytest.fixture(scope="module")
def certifiable_doc():
    """``lrctl verify analysis/certifiable.toml --json``, run once for the module (capsys is
    function-scoped, so stdout is captured by hand here)."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["verify", str(CERTIFIABLE), "--json"])
    return code, json.loads(buf.getvalue())


def test_certifiable_scenario_passes_every_check(certifiable_doc):
    code, doc = certifiable_doc
    failed = [c["name"] for c in doc["checks"] if not c["passed"]]
    assert code == 0 and doc["passed"] is True, failed
    assert doc["scenario"]["name"] == "certifiable"
    assert doc["fixed_point_converged"] and doc["delta"] <= doc["delta_max"]
    es = doc["eps_star"]
    assert 0 < es["khalil"] <= es["lmi"] and doc["eps"] <= es["lmi"]
    # The certificate is the bounded one: V(0) and the ultimate bound inside Omega.
    lmi = doc["lmi"]
    assert lmi["bounded"] and lmi["initial_level"] < lmi["level"] and lmi["ultimate_level"] < lmi["level"]
    assert doc["comparison_system"]["initial_condition"]["peaking"] == []


def test_caveats_are_reported_not_checked(certifiable_doc, capsys):
    _, doc = certifiable_doc
    names = {c["name"] for c in doc["caveats"]}
    assert {"comparison system leaves out varsigma_beta_rate",
            "comparison system leaves out beta_measurement"} <= names
    # Every constant of certifiable.toml's verdict is proven (the jerk residual by
    # intervals too), so the caveat about sampled bounds is not emitted.
    assert "sampled constants are used as bounds" not in names
    for caveat in doc["caveats"]:
        assert set(caveat) == {"name", "reference", "detail"} and caveat["detail"]
    assert not any("covers the implemented loop" in c["name"] for c in doc["checks"])
    code, out, _ = _run(capsys, CERTIFIABLE)
    assert code == 0
    table, _, block = out.partition("CAVEATS")
    assert "24 of 24 checks passed: PASS" in table
    # The verdict says that it uses no sampled number, in the table as in --json.
    assert doc["sampled_used"] is False and doc["provenance"]["sampled_in_verdict"] == []
    assert "sampled constants in the verdict: none" in table
    methods = set(doc["provenance"]["methods"])
    assert methods == {"analytic", "interval", "lmi", "sampled", "simulation"}
    assert all(c["provenance"] in methods for c in doc["checks"] + doc["saturation"])
    assert all(c["method"] in methods for c in doc["provenance"]["constants"])
    by_name = {c["name"]: c for c in doc["provenance"]["constants"]}
    # On certifiable.toml the interval bounds decide Assumption 2 and inf u1^c > 0.
    assert by_name["beta_c_sup"]["method"] == by_name["u1_inf"]["method"] == "interval"
    assert by_name["attitude_gain"]["method"] == "analytic"
    assert "varsigma_beta_rate" in block and "beta_measurement" in block


def test_default_scenario_passes_and_still_prints_its_caveats(capsys):
    """On the tight construction the fixed point converges, delta <= delta_max, Assumption 2
    holds, the peaking is covered, every clip level lies above what it clips on Omega and
    the configured eps = 0.01 lies below the certified eps* (1.00e-2). Exit 0 is the
    comparison system's verdict: the caveats (the carrier channel) are still printed."""
    code, out, _ = _run(capsys)
    assert code == 0
    assert not any(line.startswith("failed (") for line in out.splitlines())
    assert "CAVEATS" in out
    # The default's verdict still rests on sampled suprema, and the table names them.
    assert "sampled constants in the verdict (" in out and "not proven" in out
    assert "sampled constants are used as bounds" in out


def test_a_clip_level_below_its_supremum_fails_with_the_level_it_needs(certifiable_doc):
    """certifiable.toml's e1 bound with its level lowered below sup |e1| over its Omega: the
    check fails and names the field, its value and the level the proof needs (the exit code
    of a failed check is the Assumption 2 test's, below)."""
    from lrctl.stability.domain import SaturationBound
    from lrctl.stability.hypotheses import saturation_checks

    _, doc = certifiable_doc
    (e1,) = [b for b in doc["saturation"] if b["name"] == "e1"]
    fields = {k: e1[k] for k in ("name", "sup", "suggested", "formula", "method")}
    (check,) = saturation_checks([SaturationBound(**fields, level=1e-6)])
    assert not check.passed and check.threshold == 1e-6 < check.value == check.cause["required"]
    assert check.note.startswith(
        f"observer.saturation.e1 = 1e-06 is below sup |e1| over Omega = {e1['sup']:.6g}, "
        f"allowed: a level >= {e1['sup']:.6g}")


def test_breaking_assumption_2_fails_that_check(tmp_path, capsys):
    """A descent faster than free fall needs the thrust reversed: sup |beta^c| reaches pi."""
    steep = load(CERTIFIABLE).replace(**{
        "name": "steep-descent",
        "reference.segments": [{"target": [0.0, -3.0, 0.0], "duration": 1.0},
                               {"target": [0.0, 0.0, 0.0], "duration": 1.0}],
        "simulation.t_final": 2.0})
    path = tmp_path / "steep.toml"
    path.write_text(dumps(steep))
    code, out, _ = _run(capsys, path, "--json")
    doc = json.loads(out)
    assert code == 1 and doc["passed"] is False
    check = _check(doc, "sup |beta^c| < pi/2 - delta")
    assert check["reference"] == "Assumption 2" and not check["passed"]
    assert check["value"] >= math.pi / 2 - doc["delta"]


@pytest.mark.parametrize("name", ["paper", "certifiable"])
def test_eps_star_order_on_both_scenarios(name, reduced_grid_scenarios, verified):
    """certified (Khalil) <= LMI <= empirical, the empirical exit bisected from a reduced grid
    (doubled past it when every grid run stays inside, as on certifiable's). The scenarios and
    their certificates are the ones test_report.py reports (conftest.reduced_grid_scenarios)."""
    base = reduced_grid_scenarios["default" if name == "paper" else "certifiable"]
    result = verified(base, empirical=True)
    khalil, lmi = result.plant.khalil.eps_star, result.plant.lmi.eps_star
    emp = result.empirical.eps_star
    assert emp is not None, "the reduced grid must reach a run that leaves Omega"
    assert khalil <= lmi * (1 + LMI_TOL)
    assert lmi <= emp
    (order,) = [c for c in result.checks if c.name == "eps* order: LMI <= empirical"]
    assert order.passed and order.value == lmi and order.threshold == emp
    # The terminal says which Omega the runs were held to, within its width.
    text = terminal.render_table(result, terminal.WIDTH)
    assert "empirical runs held to Omega: Omega_e: v^T W v <=" in " ".join(text.split())
    assert all(f"{f.label}:" in text for f in result.empirical.held)
    assert max(map(len, text.splitlines())) <= terminal.WIDTH
    if name == "certifiable":
        assert lmi > 0 and result.passed
