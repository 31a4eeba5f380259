"""``lrctl sweep``: study loading, draws, the table, resuming after a kill, executors.

Sweeps here are small: at most 12 runs of 2 s of simulated time, and the verify = true
sweeps a few runs of scenarios whose certificates the suite computes anyway (conftest's
``verified``).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from conftest import LRCTL, run_lrctl

from lrctl.exceptions import ConfigError
from lrctl.output import tracking_errors
from lrctl.scenario import dumps, from_dict, to_dict
from lrctl.simulation import simulate
from lrctl.study import loads as load_study_text
from lrctl.sweeping import sweep

SPEC = """\
name = "small"
base = "base.toml"
verify = false

[grid]
"observer.eps" = [0.005, 0.01, 0.02]

[monte_carlo]
draws = 2
seed = 7
[monte_carlo.relative]
"plant.m_Q" = 0.2
[monte_carlo.uniform]
"disturbance.x[0].phase" = [0.0, 6.283185307179586]
[monte_carlo.normal]
"simulation.initial_state.q1[0]" = 0.01
"""


@pytest.fixture(scope="module")
def folder(tmp_path_factory, default_sc):
    """A folder with a 2 s base scenario and the study SPEC."""
    path = tmp_path_factory.mktemp("sweep")
    (path / "base.toml").write_text(dumps(default_sc.replace(**{"simulation.t_final": 2.0})))
    (path / "small.toml").write_text(SPEC)
    return path


def study(folder, text=SPEC):
    return load_study_text(text, root=folder)


@pytest.fixture(scope="module")
def reference_table(folder):
    """The SPEC sweep run in this process, uninterrupted."""
    return sweep(folder / "small.toml", out=folder / "reference")


# --------------------------------------------------------------------------- loading


@pytest.mark.parametrize("edit, field, words", [
    (lambda s: s.replace('"observer.eps" =', '"observer.epss" ='), "grid.observer.epss", "did you mean 'observer.eps'"),
    (lambda s: s.replace('"observer.eps" =', 'eps ='), "grid.eps", "did you mean 'observer.eps'"),
    (lambda s: s.replace("[0.005, 0.01, 0.02]", "[]"), "grid.observer.eps", "is empty"),
    (lambda s: s.replace('"simulation.initial_state.q1[0]" = 0.01', '"simulation.initial_state.q1[0]" = -0.01'),
     "monte_carlo.normal.simulation.initial_state.q1[0]", "standard deviation >= 0"),
    (lambda s: s.replace('"plant.m_Q" = 0.2', '"plant.m_Q" = 1.5'), "monte_carlo.relative.plant.m_Q", "0 <= x < 1"),
    (lambda s: s.replace("[0.0, 6.283185307179586]", "[1.0, 0.0]"), "monte_carlo.uniform.disturbance.x[0].phase", "lo <= hi"),
    (lambda s: s.replace("verify = false\n", ""), "verify", "missing key"),
    (lambda s: s.replace("seed = 7\n", ""), "monte_carlo.seed", "missing key"),
    (lambda s: s.replace("draws = 2", "draws = 0"), "monte_carlo.draws", "integer >= 1"),
    (lambda s: s.replace("verify = false", "verify = false\nworkers = 2"), "workers", "unknown key"),
    (lambda s: s.replace("[monte_carlo.uniform]", "[monte_carlo.uniformly]"), "monte_carlo.uniformly", "did you mean 'uniform'"),
    (lambda s: s.replace("[0.005, 0.01, 0.02]", "[0.005, -0.01]"), "grid.observer.eps[1] (observer.eps)", "> 0"),
    (lambda s: s.replace('"plant.m_Q" = 0.2', '"observer.platform_force" = 0.2'), "monte_carlo.relative.observer.platform_force", "not a number"),
    (lambda s: s.replace('base = "base.toml"', 'base = "missing.toml"'), "", "cannot read scenario file"),
])
def test_bad_study_names_the_field(folder, edit, field, words):
    with pytest.raises(ConfigError) as info:
        study(folder, edit(SPEC)).runs()
    assert info.value.field.startswith(field) if field else True
    assert words in str(info.value)


def test_a_study_needs_an_axis(folder):
    with pytest.raises(ConfigError, match="needs a \\[grid\\] or a \\[monte_carlo\\]"):
        study(folder, 'name = "x"\nbase = "default"\nverify = false\n')


def test_bad_study_exits_2_with_one_line(folder):
    bad = folder / "bad.toml"
    bad.write_text(SPEC.replace('"observer.eps" =', '"observer.esp" ='))
    proc = run_lrctl("sweep", bad, "--out", folder / "bad-out")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "grid.observer.esp" in lines[0] and "Traceback" not in proc.stderr


RATIO_AXIS = 'name = "ratio"\nbase = "{base}"\nverify = false\n[grid]\n"observer.carrier_bandwidth_ratio" = [1.0, 2.0]\n'


def test_an_axis_the_base_leaves_out_is_named_absent_not_unknown(folder):
    """The paper's design leaves carrier_bandwidth_ratio out: the error says it is a field the
    base does not set, and what the base needs for it, in one line with exit 2."""
    bad = folder / "ratio.toml"
    bad.write_text(RATIO_AXIS.format(base="default"))
    proc = run_lrctl("sweep", bad, "--out", folder / "ratio-out")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert "grid.observer.carrier_bandwidth_ratio:" in lines[0] and "unknown axis" not in lines[0]
    assert "leaves out (absent)" in lines[0] and "only with carrier = 'filter'" in lines[0]
    # A draw has no value to probe: the same words without the base's rule; a field that is
    # not in the scenario at all is still an unknown axis.
    mc = 'name = "r"\nbase = "default"\nverify = false\n[monte_carlo]\ndraws = 2\nseed = 1\n[monte_carlo.relative]\n'
    with pytest.raises(ConfigError, match="leaves out \\(absent\\); a study varies only fields its base sets"):
        study(folder, mc + '"observer.carrier_bandwidth_ratio" = 0.1\n')
    with pytest.raises(ConfigError, match="unknown axis 'observer.carrier_ratio'"):
        study(folder, mc + '"observer.carrier_ratio" = 0.1\n')
    # A field of an optional table the base leaves out is named with its table.
    with pytest.raises(ConfigError, match=r"a field of the \[implementation\] table, which the base leaves out"):
        study(folder, mc + '"implementation.rate_hz" = 0.1\n')
    with pytest.raises(ConfigError, match="unknown axis 'implementation.rate'"):
        study(folder, mc + '"implementation.rate" = 0.1\n')


def test_a_base_that_sets_the_ratio_sweeps_it(folder, default_sc):
    base = default_sc.replace(**{"observer.carrier": "filter", "observer.carrier_bandwidth_ratio": 0.5})
    (folder / "filter.toml").write_text(dumps(base))
    runs = study(folder, RATIO_AXIS.format(base="filter.toml")).runs()
    assert [r.scenario.observer.carrier_bandwidth_ratio for r in runs] == [1.0, 2.0]
    assert [r.scenario.observer.filter_bandwidth for r in runs] == [100.0, 200.0]


# --------------------------------------------------------------------------- draws


def test_runs_are_the_grid_times_the_draws_with_common_draws(folder):
    runs = study(folder).runs()
    assert len(runs) == 3 * 2
    assert [r.scenario.observer.eps for r in runs] == [0.005, 0.005, 0.01, 0.01, 0.02, 0.02]
    # Draw d is the same at every grid point (common random numbers across eps).
    for d in range(2):
        drawn = {(r.scenario.plant.m_Q, r.scenario.disturbance.x[0].phase) for r in runs if r.draw == d}
        assert len(drawn) == 1


def test_draws_are_reproducible_and_follow_their_distribution(folder, default_sc):
    text = SPEC.replace("draws = 2", "draws = 400").replace("[0.005, 0.01, 0.02]", "[0.01]")
    a, b = study(folder, text).runs(), study(folder, text).runs()
    assert [r.scenario.digest() for r in a] == [r.scenario.digest() for r in b]
    m_Q = np.array([r.scenario.plant.m_Q for r in a]) / default_sc.plant.m_Q - 1
    phase = np.array([r.scenario.disturbance.x[0].phase for r in a])
    x0 = np.array([r.scenario.simulation.initial_state.q1[0] for r in a])
    assert np.all(np.abs(m_Q) <= 0.2) and m_Q.max() > 0.19 and m_Q.min() < -0.19
    assert np.all((phase >= 0) & (phase <= 2 * math.pi))
    # Normal with sigma 0.01: the sample std within 4 standard errors (n = 400: ~3.5 %).
    assert abs(x0.std(ddof=1) / 0.01 - 1) < 4 * 0.036
    # The seed is the only source: another seed gives other scenarios.
    other = study(folder, text.replace("seed = 7", "seed = 8")).runs()
    assert other[0].scenario.digest() != a[0].scenario.digest()


# --------------------------------------------------------------------------- the table


def test_table_rows_are_the_runs_simulate_summaries(folder, reference_table):
    df = reference_table
    runs = study(folder).runs()
    assert list(df["run"]) == list(range(len(runs)))
    assert set(df["status"]) == {"ok"}
    assert {"observer.eps", "plant.m_Q", "disturbance.x[0].phase", "simulation.initial_state.q1[0]"} <= set(df.columns)
    # An independent check of one row: simulate its scenario here and compare.
    run = runs[3]
    row = df.iloc[3]
    assert row["scenario_sha256"] == run.scenario.digest()
    assert row["observer.eps"] == run.scenario.observer.eps
    errors = tracking_errors(simulate(run.scenario))
    for ch in ("x", "y", "alpha", "beta"):
        assert row[f"{ch}_max_after_settle"] == errors[ch]["max_after_settle"]
    # The parquet file holds the same table.
    pd.testing.assert_frame_equal(pd.read_parquet(folder / "reference" / "small.parquet"), df)


def test_a_diverged_run_is_a_row(folder):
    text = ('name = "div"\nbase = "base.toml"\nverify = false\n'
            '[grid]\n"disturbance.beta[0].amplitude" = [1.0, 2000.0]\n')
    df = sweep(study(folder, text), out=folder / "div")
    assert list(df["status"]) == ["ok", "diverged"]
    bad = df.iloc[1]
    assert bad["message"].startswith("diverged at t = ") and math.isnan(bad["x_max_after_settle"])
    assert pd.read_parquet(folder / "div" / "div.parquet")["status"].tolist() == ["ok", "diverged"]


def test_a_grown_grid_reuses_the_runs_it_has(folder, reference_table, tmp_path):
    out = tmp_path / "grow"
    first = SPEC.replace("[0.005, 0.01, 0.02]", "[0.01]")
    info = {}
    sweep(study(folder, first), out=out, info=info)
    assert info["ran"] == 2
    info = {}
    df = sweep(study(folder), out=out, info=info)
    assert (info["reused"], info["ran"]) == (2, 4)
    pd.testing.assert_frame_equal(df, reference_table)


def test_a_torn_index_line_is_redone(folder, reference_table, tmp_path):
    out = tmp_path / "torn"
    sweep(study(folder), out=out)
    index = out / "small.index.jsonl"
    lines = index.read_text().splitlines(keepends=True)
    index.write_text("".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2])  # a kill mid-write
    info = {}
    df = sweep(study(folder), out=out, info=info)
    assert (info["reused"], info["ran"]) == (5, 1)
    pd.testing.assert_frame_equal(df, reference_table)
    assert len(index.read_text().splitlines()) == 6


def test_kill_9_then_rerun_completes_without_redoing_runs(folder, reference_table, tmp_path):
    """A real SIGKILL of the CLI in the middle of a sweep, then the same command again."""
    spec = folder / "twelve.toml"
    spec.write_text(SPEC.replace("draws = 2", "draws = 4").replace('name = "small"', 'name = "twelve"'))
    out = tmp_path / "killed"
    index = out / "twelve.index.jsonl"
    cmd = [*LRCTL, "sweep", str(spec), "--out", str(out), "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if index.exists() and len(index.read_text().splitlines()) >= 4:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the sweep ended before it could be killed"
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    done_before = len([ln for ln in index.read_text().splitlines() if ln.endswith("}")])
    assert 4 <= done_before < 12
    table = out / "twelve.parquet"
    if table.exists():  # whatever table is there is complete and readable
        assert len(pd.read_parquet(table)) <= done_before
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    doc = json.loads(again.stdout)
    assert doc["schema_version"] == 1
    assert doc["reused"] >= done_before - 1 and doc["reused"] + doc["ran"] == 12
    df = pd.read_parquet(table)
    # Finished runs; a few draws start far enough off to miss the angle tolerance at 2 s.
    assert list(df["run"]) == list(range(12)) and set(df["status"]) <= {"ok", "not tracking"}
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]  # a killed write's temp is cleared
    # Draws 0 and 1 of the same seed are the SPEC study's: those six runs match its table.
    ref = reference_table.set_index("scenario_sha256")
    common = df[df["scenario_sha256"].isin(ref.index)]
    assert len(common) == 6
    for _, row in common.iterrows():
        assert row["x_max_after_settle"] == ref.loc[row["scenario_sha256"], "x_max_after_settle"]


# --------------------------------------------------------------------------- executors


def test_two_local_processes_give_the_same_table(folder, reference_table, tmp_path):
    df = sweep(study(folder), out=tmp_path / "two", workers=2)
    pd.testing.assert_frame_equal(df, reference_table)


def test_a_dask_local_cluster_gives_the_same_table(folder, reference_table, tmp_path):
    import distributed  # the test extra installs it (lrctl[dask] for users)

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None) as cluster:
        info = {}
        df = sweep(study(folder), out=tmp_path / "dask", scheduler=cluster.scheduler_address, info=info)
    assert info["execution"]["backend"] == "dask"
    pd.testing.assert_frame_equal(df, reference_table)


def test_an_unreachable_scheduler_exits_2_before_any_run(folder, tmp_path):
    proc = run_lrctl("sweep", folder / "small.toml", "--out", tmp_path / "none", "--scheduler", "tcp://127.0.0.1:9")
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert "--scheduler" in lines[-1] and "unreachable" in lines[-1] and "Traceback" not in proc.stderr
    assert not (tmp_path / "none" / "small.index.jsonl").exists()


def test_workers_must_be_positive(folder, tmp_path):
    with pytest.raises(ConfigError, match="--workers"):
        sweep(study(folder), out=tmp_path, workers=0)


def test_dask_is_imported_only_when_asked_for():
    code = ("import sys, lrctl.sweeping, lrctl.cli; from lrctl.study import loads; "
            "assert 'distributed' not in sys.modules and 'dask' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_a_rate_below_the_loop_bandwidth_names_the_grid_value(folder):
    base = folder / "sampled.toml"
    base.write_text((folder / "base.toml").read_text() + "\n[implementation]\nrate_hz = 1000.0\n")
    text = ('name = "fs"\nbase = "sampled.toml"\nverify = false\n'
            '[grid]\n"implementation.rate_hz" = [500.0, 2.0]\n')
    with pytest.raises(ConfigError) as info:
        study(folder, text).runs()
    assert info.value.field == "grid.implementation.rate_hz[1] (implementation.rate_hz)"
    assert "twice the loop bandwidth" in str(info.value)


def test_an_unreachable_scheduler_in_the_study_names_its_table(folder, tmp_path):
    text = SPEC + '\n[dask]\nscheduler = "tcp://127.0.0.1:9"\n'
    with pytest.raises(ConfigError) as info:
        sweep(study(folder, text), out=tmp_path)
    assert info.value.field == "dask.scheduler" and "unreachable" in str(info.value)


#: The default scenario flown at 1 kHz with the platform rotors' thrust floored at -0.5 N:
#: the verdict sweep's base. Its axis changes only the loop as built, so every run shares
#: the default's certificate (conftest's ``verified``, which the suite computes anyway).
AS_BUILT = {"implementation": {"rate_hz": 1000.0},
            "actuators": {"carrier_arm": 0.2, "thrust_min": [0.0, 0.0, -0.5, -0.5],
                          "thrust_max": [12.0, 12.0, 3.0, 3.0]}}
#: Three ceilings: the loop stays inside Omega; at 1 N on the platform rotors it leaves
#: Omega_e while the simulator's Lyapunov V_e stays below c_e (what the old test missed);
#: at 9 N on the carrier rotors it diverges.
VERDICT_SPEC = ('name = "cert"\nbase = "built.toml"\nverify = true\n[grid]\n"actuators.thrust_max" = '
                '[[12.0, 12.0, 3.0, 3.0], [12.0, 12.0, 1.0, 1.0], [9.0, 9.0, 1.0, 1.0]]\n')


def as_built(sc, **tables):
    data = to_dict(sc)
    data.update(tables)
    return from_dict(data)


@contextlib.contextmanager
def shared_verify(verified):
    """Within it a sweep's verify is conftest's ``verified`` and its certificate cache empty."""
    import lrctl.stability.certificate as certificate
    import lrctl.sweeping as sweep_module

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(certificate, "verify", lambda sc, **kwargs: verified(sc, **kwargs))
        mp.setattr(sweep_module, "_certificates", {})
        yield sweep_module._certificates


@pytest.fixture(scope="module")
def verdicts(folder, default_sc, verified):
    """The VERDICT_SPEC sweep, resumed from an index that holds run 0 under the key of the
    old verdict rule (its row says it left Omega): ``(runs, table, info, certificate)``."""
    import hashlib

    (folder / "built.toml").write_text(dumps(as_built(default_sc, **AS_BUILT)))
    spec = study(folder, VERDICT_SPEC)
    runs = spec.runs()
    old_key = hashlib.sha256(f"{runs[0].scenario.digest()}|verify=True".encode()).hexdigest()
    stale = {"status": "ok", "c_e": 1.0, "c_beta": 1.0, "left_omega": True}
    (folder / "cert").mkdir()
    (folder / "cert" / "cert.index.jsonl").write_text(json.dumps({"key": old_key, "row": stale}) + "\n")
    info = {}
    with shared_verify(verified):
        df = sweep(spec, out=folder / "cert", info=info)
    return runs, df, info, verified(default_sc)


def held_here(sc, cert):
    """A fresh simulation of ``sc`` and, per sample, ``e^T P e / c_e`` (P the certificate's
    ``omega.rule.P``) and ``beta~^T P_beta beta~ / c_beta`` (P_beta its ``omega.beta_shape``),
    with e and beta~ computed here from the logged states and the reference."""
    from lrctl.reference import ReferenceTrajectory

    run = simulate(sc)
    s = run.series
    qd = ReferenceTrajectory(sc.reference)(run.t)
    e = np.column_stack([s["x"] - qd[:, 0, 0], s["y"] - qd[:, 0, 1], s["alpha"] - qd[:, 0, 2],
                         s["x_dot"] - qd[:, 1, 0], s["y_dot"] - qd[:, 1, 1], s["alpha_dot"] - qd[:, 1, 2]])
    bt = np.column_stack([s["beta"] - s["beta_c_true"], s["beta_dot"] - s["beta_c_true_dot"]])
    om = cert.omega
    return run, np.einsum("ni,ij,nj->n", e, om.rule.P, e) / om.c_e, np.einsum("ni,ij,nj->n", bt, om.beta_shape, bt) / om.c_beta


def test_the_certificate_verdict_where_asked(verdicts):
    """verify = true: each row carries the shared verdict, and its own run held to Omega in
    the certificate's coordinates and weights, re-derived here from the run's states."""
    runs, df, info, cert = verdicts
    assert len(df) == 3 and df["certificate_sha256"].nunique() == 1
    assert "c_e" not in df and "c_beta" not in df
    row = df.iloc[0]
    assert bool(row["verify_passed"]) == (row["verify_message"] == "every check passed") == cert.passed
    assert 0 <= row["eps_star_khalil"] <= row["eps_star_lmi"]  # the ordering verify reports
    left = []
    for run, (_, row) in zip(runs, df.iterrows()):
        sim, V_e, V_b = held_here(run.scenario, cert)
        assert (row["status"] != "diverged") == sim.ok  # "not tracking" is a run that finished
        left.append(not sim.ok or not bool(np.all((V_e <= 1.0) & (V_b <= 1.0))))
        top = max(np.nanmax(V_e), np.nanmax(V_b))  # over the samples before a divergence
        assert row["omega_used"] == pytest.approx(top, rel=1e-9)
    assert left == [False, True, True] == list(df["left_omega"])
    assert list(df["status"] == "diverged") == [False, False, True]
    # Run 1 left Omega_e, yet the simulator's Lyapunov V_e and V_beta stay below c_e and
    # c_beta: the comparison left_omega was once computed by.
    assert df["V_e_max"][1] < cert.omega.c_e and df["V_beta_max"][1] < cert.omega.c_beta


def test_a_verdict_row_of_the_old_rule_is_run_again(verdicts):
    _, df, info, _ = verdicts
    assert info["reused"] == 0 and info["ran"] == 3
    assert not df["left_omega"][0] and "c_e" not in df


def test_a_filter_designs_run_is_held_to_its_own_three_factors(folder, default_sc, verified):
    """With observer.carrier = "filter" Omega_beta is taken in b = beta - beta_f and the filter's
    room |beta_f - beta^c| is a third factor. At m_P = 0.5 kg on the real plant the run stays
    inside; beta~ = beta - beta^c, the paper's coordinates, against the same factor would
    put it far outside."""
    from lrctl.reporting.carrier import RATIO, Design, design_scenario

    flown = design_scenario(default_sc, Design(ratio=RATIO))  # what conftest's filter_certified verifies
    (folder / "flown.toml").write_text(dumps(flown))
    text = 'name = "flown"\nbase = "flown.toml"\nverify = true\n[grid]\n"true_plant.m_P" = [0.5]\n'
    spec = study(folder, text)
    with shared_verify(verified) as cached:
        df = sweep(spec, out=folder / "flown")
        (found,) = cached.values()
    cert = verified(flown)
    assert [(f.label, f.coordinates) for f in found.held] == [("Omega_e", "e"), ("Omega_beta", "b"), ("filter_room", "z1")]
    domain = {f.label: f for f in cert.tight.plant.domain}
    sim, V_e, _ = held_here(spec.runs()[0].scenario, cert)
    s = sim.series
    b = np.column_stack([s["beta"] - s["beta_f"], s["beta_dot"] - s["beta_f_dot"]])
    bt = np.column_stack([s["beta"] - s["beta_c_true"], s["beta_dot"] - s["beta_c_true_dot"]])
    W, level = domain["Omega_beta"].weight, domain["Omega_beta"].level
    V_b = np.einsum("ni,ij,nj->n", b, W, b) / level
    room = (s["beta_f"] - s["beta_c_true"]) ** 2 / cert.tight.carrier_lag.room ** 2
    expected = max(V_e.max(), V_b.max(), room.max())
    row = df.iloc[0]
    assert row["status"] != "diverged" and row["omega_used"] == pytest.approx(expected, rel=1e-9)
    assert expected <= 1.0 and not row["left_omega"]
    assert np.einsum("ni,ij,nj->n", bt, W, bt).max() / level > 1.0


def test_a_run_that_does_not_log_a_factors_coordinates_has_no_verdict(default_sc, verified):
    """A filter design simulated in state-feedback mode logs no beta_f: omega_used is NaN and
    left_omega None (not a guess). The cache is filled by hand with the filter design's held
    set, so no second certificate is computed."""
    import lrctl.sweeping as sweep_module
    from lrctl.reporting.carrier import RATIO, Design, design_scenario

    flown = design_scenario(default_sc, Design(ratio=RATIO))
    state = flown.replace(**{"simulation.mode": "state"})
    columns = {"verify_passed": True, "verify_message": "every check passed", "eps_star_khalil": 0.0,
               "eps_star_lmi": 0.0, "certificate_sha256": sweep_module.certificate_key(state)}
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(sweep_module, "_certificates",
                   {sweep_module.certificate_key(state): sweep_module._Certified(columns, verified(flown).held)})
        row = sweep_module.run_one(dumps(state), True)
    assert row["status"] != "diverged" and row["left_omega"] is None and math.isnan(row["omega_used"])
    assert row["verify_message"] == "every check passed"


def test_noise_seeds_and_list_axes(folder):
    """seeds = [...] gives every draw its own integer seed; a list field is one grid axis."""
    base = Path(__file__).resolve().parent.parent / "analysis" / "studies" / "paper_1khz.toml"
    text = (f'name = "seeds"\nbase = "{base.as_posix()}"\nverify = false\n'
            '[grid]\n"measurement.std" = [[0.0, 0.0, 0.0, 0.0], [0.001, 0.001, 0.001, 0.001]]\n'
            '[monte_carlo]\ndraws = 3\nseed = 5\nseeds = ["measurement.seed"]\n')
    runs = study(folder, text).runs()
    seeds = [r.scenario.measurement.seed for r in runs]
    assert len(runs) == 6 and len(set(seeds[:3])) == 3 and seeds[:3] == seeds[3:]
    assert all(isinstance(s, int) and 0 <= s < 2**63 for s in seeds)
    assert [r.scenario.measurement.std for r in runs[::3]] == [(0.0,) * 4, (0.001,) * 4]
    assert runs[3].values["measurement.std"] == "[0.001, 0.001, 0.001, 0.001]"
    with pytest.raises(ConfigError, match="not an integer seed"):
        study(folder, text.replace('seeds = ["measurement.seed"]', 'seeds = ["observer.eps"]'))
