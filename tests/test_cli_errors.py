"""One error path (issue 12): every error a user can cause is one line on stderr with exit
2 (bad input) or 1 (a failed check or a run that did not finish); a bug is one line naming
the saved traceback, exit 70.

In-process through :func:`lrctl.cli.main` (fast) where nothing is simulated; the
subprocess runs are the ones that simulate.
"""

from __future__ import annotations

import json
import time

import pytest

import lrctl.scenario
from lrctl.cli import main

from conftest import run_lrctl


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def assert_one_line(err: str):
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert "Traceback" not in err


# --------------------------------------------------------------------------- click's usage errors (item 7)

def _usage_cases(tmp_path):
    a_file = tmp_path / "a-file"
    a_file.write_text("")
    return [
        (["simulate", "--format", "xyz"], "--format"),
        (["simulate", "--mode", "bogus"], "--mode"),
        (["simulate", "--eps", "abc"], "--eps"),
        (["simulate", "--out", a_file], "--out"),
        (["simulate", tmp_path], "is a directory"),
        (["simulate", "--bogus"], "--bogus"),
        (["bogus"], "bogus"),
        (["report", "--format", ""], "--format"),
        (["benchmark-eps", "--poles", "1,1,1"], "--poles"),
        (["verify", "--delta"], "--delta"),
    ]


@pytest.mark.parametrize("index", range(10))
def test_usage_errors_are_one_line_exit_2(capsys, tmp_path, index):
    args, named = _usage_cases(tmp_path)[index]
    code, out, err = run(capsys, *args)
    assert code == 2, (args, err)
    assert_one_line(err)
    assert named in err and "error" in err
    assert out == ""


def test_usage_errors_are_one_line_under_clirunner():
    """The formatter lives in the group's main, so CliRunner sees it too."""
    from click.testing import CliRunner

    from lrctl.cli import cli

    result = CliRunner().invoke(cli, ["simulate", "--format", "xyz"])
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and "--format" in result.stderr


def test_a_bare_group_prints_its_help(capsys):
    """Without a command, click prints the group's help (exit 2); it is not squeezed into
    an error line."""
    for args in ([], ["scenario"]):
        code, _, err = run(capsys, *args)
        assert code == 2 and err.startswith("Usage: lrctl") and "Commands:" in err and "error:" not in err


def test_help_and_version_still_exit_0(capsys):
    assert run(capsys, "--help")[0] == 0
    code, out, _ = run(capsys, "--version")
    assert code == 0 and "lrctl" in out


# --------------------------------------------------------------------------- options (items 5, 9, 11)

@pytest.mark.parametrize("args, option", [
    (["--theta1", "inf"], "--theta1"), (["--k1", "1e300"], "--k1"), (["--theta2", "1e300"], "--theta2"),
    (["--k1", "nan"], "--k1"), (["--poles", "nan,-1,-1"], "--poles"), (["--k2", "-inf"], "--k2"),
])
def test_benchmark_eps_options_are_validated_naming_the_option(capsys, args, option):
    """Issue 12 item 5: tracebacks, an OverflowError, and messages naming no option."""
    code, _, err = run(capsys, "benchmark-eps", *args)
    assert code == 2, err
    assert_one_line(err)
    assert option in err


def test_t_final_shorter_than_settle_names_t_final(capsys, tmp_path):
    """Issue 12 item 9: --t-final 1 named only simulation.settle_time."""
    code, _, err = run(capsys, "simulate", "--t-final", "1", "--out", tmp_path / "o")
    assert code == 2
    assert_one_line(err)
    assert "simulation.settle_time" in err and "--t-final" in err
    assert not (tmp_path / "o").exists()


def test_empty_out_is_rejected(capsys, tmp_path, monkeypatch):
    """Issue 12 item 11: --out '' was accepted and wrote into the current folder."""
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, "simulate", "--out", "")
    assert code == 2
    assert_one_line(err)
    assert "--out" in err
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- bugs and warnings

def _boom(*args, **kwargs):
    raise ZeroDivisionError("an injected bug")


def test_an_internal_error_is_one_line_exit_70_with_the_traceback_saved(capsys, monkeypatch):
    monkeypatch.setattr(lrctl.scenario, "dumps", _boom)
    code, _, err = run(capsys, "scenario", "show")
    assert code == 70
    assert_one_line(err)
    assert "bug" in err and "ZeroDivisionError" in err and "--debug" in err
    saved = err.split("traceback saved to ")[1].split(" (")[0]
    with open(saved) as fh:
        text = fh.read()
    assert "Traceback" in text and "_boom" in text


def test_debug_prints_the_traceback(capsys, monkeypatch):
    monkeypatch.setattr(lrctl.scenario, "dumps", _boom)
    code, _, err = run(capsys, "--debug", "scenario", "show")
    assert code == 70
    assert "Traceback" in err and "_boom" in err


def test_numerical_warnings_are_one_line_and_fail_a_passing_command(capsys, monkeypatch):
    """Issue 12 item 15: scipy RuntimeWarnings on stderr with exit 0."""
    import warnings

    real = lrctl.scenario.dumps

    def noisy(sc):
        for _ in range(5):
            warnings.warn("overflow encountered in\nmultiply", RuntimeWarning)
        return real(sc)

    monkeypatch.setattr(lrctl.scenario, "dumps", noisy)
    code, out, err = run(capsys, "scenario", "show")
    assert code == 1 and out
    lines = err.splitlines()
    assert all(line.startswith("lrctl: ") for line in lines)
    assert len(lines) == 4  # three warnings shown (the rest counted), one verdict
    assert "5 numerical warning(s)" in lines[-1]


# --------------------------------------------------------------------------- runs (items 6, 15)

def test_a_run_over_its_wall_clock_budget_is_status_budget(tmp_path):
    """Issue 12 item 6: runs went on for minutes with no limit. The budget is 1 us, far
    below what any run needs: the clock is read every ``CHECK_EVERY`` (64) step attempts,
    and the run takes hundreds of steps. (A 2 s budget on eps = 1e-5 no longer binds: with
    the observer in scaled error coordinates that run integrates in about 0.05 s.)"""
    out = tmp_path / "o"
    start = time.monotonic()
    proc = run_lrctl("simulate", "--eps", "1e-5", "--timeout", "1e-6", "--no-plots", "--json", "--out", out)
    elapsed = time.monotonic() - start
    assert proc.returncode == 1, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["status"] == "budget" and doc["errors"] is None
    assert "no results were written" in proc.stderr
    assert not out.exists()
    assert elapsed < 120  # the 2 s budget plus start-up, logging and a loaded machine


def test_a_finished_run_that_does_not_track_is_written_and_exits_1(tmp_path):
    """Issue 12 item 15: --eps 10 gave a 30 m error with status ok."""
    out = tmp_path / "o"
    proc = run_lrctl("simulate", "--eps", "10", "--t-final", "3", "--settle", "1", "--no-plots", "--json",
                     "--out", out)
    assert proc.returncode == 1, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["status"] == "not tracking"
    assert doc["errors"]["x"]["max_after_settle"] > 0.1
    assert "simulation.position_tolerance = 0.1 m" in doc["message"]
    assert json.loads((out / "summary.json").read_text())["status"] == "not tracking"
    assert (out / "timeseries.csv").exists()
    assert proc.stderr.splitlines()[-1].startswith("lrctl: not tracking: ")


def test_the_tolerance_is_read_from_the_scenario(tmp_path, default_sc):
    """The same run with a looser declared tolerance tracks."""
    from lrctl.scenario import dumps

    path = tmp_path / "loose.toml"
    path.write_text(dumps(default_sc.replace(**{"simulation.position_tolerance": 10.0,
                                                "simulation.angle_tolerance": 10.0})), encoding="utf-8")
    proc = run_lrctl("simulate", path, "--eps", "0.5", "--t-final", "3", "--settle", "1", "--no-plots",
                     "--json", "--out", tmp_path / "o")
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["status"] == "ok"


@pytest.mark.parametrize("section, key, value", [
    ("disturbance", "x", "[{ amplitude = 1e12, omega = 2.0, phase = 0.0, offset = 0.0 }]"),
    ("gains", "k2", "4e9"), ("observer", "eps", "1e-10"),
    ("disturbance", "alpha", "[{ amplitude = 0.0, omega = 1.0, phase = 0.0, offset = 1e11 }]"),
])
def test_the_unbounded_and_meaningless_runs_of_the_issue_are_config_errors(capsys, shown_text, tmp_path,
                                                                           section, key, value):
    """Issue 12 items 6 and 15: amplitude 1e12 said ok; k2 = 4e9, eps = 1e-10 and an offset
    of 1e11 ran for minutes."""
    from conftest import edit_toml

    path = tmp_path / "s.toml"
    path.write_text(edit_toml(shown_text, section, key, f"{key} = {value}"), encoding="utf-8")
    code, _, err = run(capsys, "simulate", path, "--out", tmp_path / "o")
    assert code == 2
    assert_one_line(err)
    assert "tested" in err


def test_the_readme_lists_every_status_and_every_exit_code():
    """The "Exit codes and statuses" section names every status a run can have and every
    code the command line returns."""
    import re
    from pathlib import Path

    from lrctl.errors import EXIT_BUG, EXIT_FAIL, EXIT_OK, EXIT_USAGE
    from lrctl.output import STATUSES

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
    section = readme.split("### Exit codes and statuses", 1)[1].split("\n## ", 1)[0].split("\n### ", 1)[0]
    for status in STATUSES:
        assert f"| `{status}` |" in section, status
    for code in (EXIT_OK, EXIT_FAIL, EXIT_USAGE, EXIT_BUG):
        assert re.search(rf"\| \*\*{code}\*\* \|", section), code


def test_the_step_budget_also_ends_a_run_as_budget(monkeypatch, default_sc):
    """Both budgets, wall-clock and steps, give status "budget" (not "diverged")."""
    import lrctl.simulation as simulation

    monkeypatch.setattr(simulation, "MAX_STEPS", 50)
    run = simulation.simulate(default_sc, t_final=2.0)
    assert run.status == "budget" and not run.ok and run.errors is None
    assert "step budget" in run.message and "50 step attempts" in run.message
