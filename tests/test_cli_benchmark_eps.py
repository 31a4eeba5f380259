"""`lrctl benchmark-eps`: the validation case through the CLI, and its exit codes."""

import json

from lrctl.cli import main


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_json_has_the_three_estimates_in_order(capsys):
    code, out, err = run(capsys, "benchmark-eps", "--k1", "4", "--k2", "4", "--theta1", "1",
                         "--theta2", "0.5", "--poles=-1,-1,-1", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["schema_version"] == 1
    assert doc["khalil"] <= doc["lmi"] <= doc["exact"]
    assert doc["lmi"] >= doc["exact"] / 5
    # The exact value is where the 5x5 closed loop first loses Hurwitz-ness (docs/theory.md §7).
    assert abs(doc["exact"] - 0.619) < 0.01


def test_bad_poles_and_gains_are_usage_errors(capsys):
    code, _, err = run(capsys, "benchmark-eps", "--poles=1,-1,-1")
    assert code == 2 and "--poles" in err and "Traceback" not in err
    code, _, err = run(capsys, "benchmark-eps", "--k1=-1")
    assert code == 2 and err.count("\n") == 1 and "k1" in err


def test_the_cli_prints_the_librarys_typed_result(capsys):
    """The document is built in the library (ValidationCase.to_json); the CLI only prints
    it. The keys and schema are those of schema 1."""
    import dataclasses

    from lrctl.stability.validation import benchmark

    case = benchmark(4.0, 4.0, 1.0, 0.5, (-1.0, -1.0, -1.0))
    code, out, _ = run(capsys, "benchmark-eps", "--json")
    assert code == 0
    doc, expected = json.loads(out), case.to_json()
    assert doc.pop("lmi_seconds") > 0 and expected.pop("lmi_seconds") > 0  # wall times differ
    assert doc == expected
    assert list(doc) == ["schema_version", "k", "theta", "poles", "rho", "exact", "khalil", "lmi",
                         "khalil_constants", "lmi_solver", "lmi_bisection"]
    assert (doc["exact"], doc["khalil"], doc["lmi"]) == (case.exact, case.khalil_bound.eps_star,
                                                         case.lmi_certificate.eps_star)
    assert doc["khalil_constants"]["gamma"] == case.khalil_bound.gamma
    assert case.ordered and not dataclasses.replace(case, exact=case.lmi / 2).ordered
