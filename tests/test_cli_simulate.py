"""``lrctl simulate`` as a user runs it: a subprocess, its exit code, stdout and files.

Four runs in all (default with figures, npz without figures, short with overrides, a
diverging one), each made once per session.
"""

from __future__ import annotations

import json
import shutil
import struct
import subprocess
import xml.etree.ElementTree as ET

import click
import numpy as np
import pytest

from lrctl.scenario import dumps
from lrctl.reference import ReferenceTrajectory
from lrctl.simulation import solver_for

from conftest import run_lrctl

ERROR_KEYS = {"max", "rms", "max_after_settle"}
CHANNELS = {"x", "y", "alpha", "beta"}
#: The documented top-level keys of the --json summary (schema_version 1).
DOCUMENTED = {"schema_version", "mode", "eps", "settle_time", "errors", "timing", "status", "message"}


@pytest.fixture(scope="session")
def cli_default(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "out"
    proc = run_lrctl("simulate", "--json", "--out", out)
    return proc, out


@pytest.fixture(scope="session")
def cli_npz(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli_npz") / "out"
    proc = run_lrctl("simulate", "--json", "--no-plots", "--format", "npz", "--out", out)
    return proc, out


@pytest.fixture(scope="session")
def cli_diverged(tmp_path_factory, default_sc):
    base = tmp_path_factory.mktemp("cli_div")
    sc = default_sc.replace(**{"name": "diverging", "disturbance.beta": [
        {"amplitude": 2000.0, "omega": 4.0, "phase": 0.0, "offset": 0.0}]})
    path = base / "diverging.toml"
    path.write_text(dumps(sc), encoding="utf-8")
    out = base / "out"
    out.mkdir()
    (out / "timeseries.csv").write_text("an older result\n")
    proc = run_lrctl("simulate", path, "--json", "--out", out)
    return proc, out


def _assert_shape(doc):
    assert DOCUMENTED <= set(doc), set(doc) ^ DOCUMENTED
    assert doc["schema_version"] == 1
    assert isinstance(doc["mode"], str) and isinstance(doc["status"], str)
    assert isinstance(doc["message"], str) and doc["message"]
    assert isinstance(doc["eps"], float) and isinstance(doc["settle_time"], float)
    assert set(doc["timing"]) == {"simulate_s"}
    expected = solver_for(doc["mode"])[0]
    assert doc["integrator"]["method"] == expected
    assert doc["integrator"]["rhs_evaluations"] >= doc["integrator"]["accepted_steps"] >= 0
    assert isinstance(doc["timing"]["simulate_s"], float) and doc["timing"]["simulate_s"] > 0
    if doc["status"] == "ok":
        assert set(doc["errors"]) == CHANNELS
        for channel, e in doc["errors"].items():
            assert set(e) == ERROR_KEYS, channel
            assert all(isinstance(v, float) and v >= 0 for v in e.values())
            assert e["max_after_settle"] <= e["max"] and e["rms"] <= e["max"]
    else:
        assert doc["errors"] is None


def test_default_run_meets_the_error_criterion(cli_default):
    proc, _ = cli_default
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["status"] == "ok" and doc["mode"] == "ehgo" and doc["eps"] == 0.01
    for axis in ("x", "y", "alpha"):
        assert doc["errors"][axis]["max_after_settle"] <= 0.012, axis


def test_json_summary_shape_and_pure_stdout(cli_default):
    proc, out = cli_default
    text = proc.stdout
    assert text.lstrip().startswith("{") and text.rstrip().endswith("}")
    doc = json.loads(text)  # the whole of stdout is one JSON document
    _assert_shape(doc)
    assert doc["settle_time"] == 1.0
    assert "simulating" in proc.stderr  # the log went to stderr
    assert json.loads((out / "summary.json").read_text()) == doc


def test_json_errors_match_the_written_timeseries(cli_default, default_sc):
    proc, out = cli_default
    doc = json.loads(proc.stdout)
    with open(out / "timeseries.csv") as fh:
        header = fh.readline().strip().split(",")
    data = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    col = {n: data[:, i] for i, n in enumerate(header)}
    t = col["t"]
    assert t[0] == 0.0 and np.isclose(t[-1], 10.0) and np.allclose(np.diff(t), 0.002)
    ref = ReferenceTrajectory(default_sc.reference)(t)
    for j, axis in enumerate(("x", "y", "alpha")):
        err = np.abs(col[axis] - ref[:, 0, j])
        e = doc["errors"][axis]
        assert np.isclose(e["max"], err.max(), rtol=1e-6)
        assert np.isclose(e["max_after_settle"], err[t >= 1.0].max(), rtol=1e-6)
        assert np.isclose(e["rms"], np.sqrt(np.mean(err**2)), rtol=1e-6)
    for name in ("x", "y", "alpha", "beta", "x_d", "beta_c", "u1", "u2", "u3", "V_e", "V_beta",
                 "e1_x_hat", "sigma_x_err"):
        assert name in col, name


def test_figures_are_written(cli_default):
    proc, out = cli_default
    doc = json.loads(proc.stdout)
    for stem in ("fig2_tracking", "estimation_errors"):
        png, svg = out / f"{stem}.png", out / f"{stem}.svg"
        data = png.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n"
        width, height = struct.unpack(">II", data[16:24])
        assert width > 200 and height > 200
        assert ET.parse(svg).getroot().tag.endswith("svg")
        assert str(png) in doc["outputs"] and str(svg) in doc["outputs"]


def test_no_leftover_temporary_files(cli_default, cli_npz):
    for _, out in (cli_default, cli_npz):
        names = [p.name for p in out.iterdir()]
        assert not [n for n in names if n.startswith(".") or n.endswith(".tmp")], names


def test_npz_format_and_no_plots(cli_npz):
    proc, out = cli_npz
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    _assert_shape(doc)
    assert sorted(p.name for p in out.iterdir()) == ["summary.json", "timeseries.npz"]
    with np.load(out / "timeseries.npz") as z:
        assert {"t", "x", "x_d", "beta", "beta_c", "u1"} <= set(z.files)
        assert z["t"].shape == z["x"].shape == (5001,)
        err = np.abs(z["x"] - z["x_d"])[z["t"] >= 1.0].max()
    assert np.isclose(err, doc["errors"]["x"]["max_after_settle"], rtol=1e-12)


def test_overrides_reach_the_run(tmp_path):
    out = tmp_path / "out"
    proc = run_lrctl("simulate", "--eps", "0.02", "--t-final", "2", "--settle", "0.5",
                     "--mode", "ehgo", "--no-plots", "--json", "--out", out)
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert (doc["eps"], doc["settle_time"], doc["status"]) == (0.02, 0.5, "ok")
    with open(out / "timeseries.csv") as fh:
        fh.readline()
        t = np.loadtxt(fh, delimiter=",", usecols=0)
    assert np.isclose(t[-1], 2.0) and len(t) == 1001


def test_diverging_run_exits_1_and_writes_nothing(cli_diverged):
    proc, out = cli_diverged
    assert proc.returncode == 1, proc.stderr
    assert "Traceback" not in proc.stderr
    doc = json.loads(proc.stdout)
    _assert_shape(doc)
    assert doc["status"] == "diverged"
    assert "t = " in doc["message"] and "pi/2" in doc["message"]
    assert "diverged at t = " in proc.stderr and "no results were written" in proc.stderr
    # nothing new was written, and the older result survived
    assert sorted(p.name for p in out.iterdir()) == ["timeseries.csv"]
    assert (out / "timeseries.csv").read_text() == "an older result\n"


def test_help_documents_every_option():
    from lrctl.cli import simulate

    proc = run_lrctl("simulate", "--help")
    assert proc.returncode == 0
    help_text = " ".join(proc.stdout.split())
    options = [p for p in simulate.params if isinstance(p, click.Option)]
    names = {o for p in options for o in p.opts}
    assert {"--mode", "--eps", "--t-final", "--settle", "--out", "--format", "--no-plots",
            "--json"} <= names
    for p in options:
        assert p.help and len(p.help) > 10, p.opts
        for opt in p.opts:
            assert opt in help_text, opt
        assert " ".join(p.help.split())[:30] in help_text, p.opts


def test_installed_console_script():
    exe = shutil.which("lrctl")
    if exe is None:
        pytest.skip("the lrctl console script is not on PATH")
    proc = subprocess.run([exe, "--version"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "lrctl" in proc.stdout


def test_override_error_names_only_options_that_were_given(tmp_path):
    """Only --t-final is given; the error (settle_time 1.0 >= t_final 0.5) must not blame
    --settle. BUG: apply_overrides maps the field to an option even when that option's
    value is None."""
    proc = run_lrctl("simulate", "--t-final", "0.5", "--no-plots", "--out", tmp_path / "out")
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "settle_time" in proc.stderr
    assert "--settle" not in proc.stderr


def test_unwritable_output_folder_is_a_one_line_error(tmp_path):
    """--out below a regular file cannot be created. BUG: the OSError escapes main() as a
    traceback (exit 1) after the whole simulation has run."""
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    proc = run_lrctl("simulate", "--t-final", "0.2", "--settle", "0.1", "--no-plots",
                     "--out", blocker / "sub")
    assert "Traceback" not in proc.stderr, proc.stderr[-300:]
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("lrctl: error:")
    assert len([ln for ln in proc.stderr.splitlines() if ln.startswith("lrctl")]) == 1
