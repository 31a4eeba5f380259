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
