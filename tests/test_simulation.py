"""Closed-loop simulation: the issue's "done when" criteria on the default scenario,
Lemma 1 in state mode, divergence handling, the integrator against scipy, and the output
files.

Every run is made once (session or module fixtures); the heaviest single check is the
tight scipy reference of the ehgo loop (about 3 s).
"""

from __future__ import annotations

import os
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lrctl import output
from lrctl.model import generalized_force, mass_solve
from lrctl.output import atomic_write_bytes, atomic_write_text, tracking_errors, write_timeseries
from lrctl.reference import ReferenceTrajectory
from lrctl.closed_loop import ESTIMATE_STATES, PLANT_STATES, ehgo_args, ehgo_closed_loop, initial_state
from lrctl.simulation import simulate

AXES = ("x", "y", "alpha")


def post_settle_max(result, axis):
    """max |q - q^d| for t >= settle_time, with q^d recomputed from the reference."""
    ref = ReferenceTrajectory(result.scenario.reference)(result.t)
    j = AXES.index(axis)
    err = np.abs(result.series[axis] - ref[:, 0, j])
    return err[result.t >= result.scenario.simulation.settle_time].max()


@pytest.fixture(scope="module")
def eps_runs(default_sc, ehgo_default):
    runs = {0.01: ehgo_default}
    for eps in (0.02, 0.005):
        r = simulate(default_sc.replace(**{"observer.eps": eps}), mode="ehgo")
        assert r.ok, r.message
        runs[eps] = r
    return runs


@pytest.fixture(scope="module")
def nominal_default(default_sc):
    r = simulate(default_sc, mode="nominal")
    assert r.ok, r.message
    return r


# --------------------------------------------------------------------------- done-when criteria


def test_ehgo_default_error_within_0_012(ehgo_default):
    assert ehgo_default.status == "ok" and ehgo_default.t_stop == 10.0
    assert ehgo_default.t[-1] == 10.0 and np.all(np.isfinite(ehgo_default.t))
    for axis in AXES:
        assert post_settle_max(ehgo_default, axis) <= 0.012, axis


@pytest.mark.parametrize("axis", AXES)
def test_error_is_order_eps(eps_runs, axis):
    e = {eps: post_settle_max(r, axis) for eps, r in eps_runs.items()}
    for big, small in ((0.02, 0.01), (0.01, 0.005)):
        ratio = e[big] / e[small]
        assert 1.6 <= ratio <= 2.6, (axis, big, small, ratio, e)


@pytest.mark.parametrize("axis", AXES)
def test_nominal_is_at_least_3x_worse(ehgo_default, nominal_default, axis):
    assert post_settle_max(nominal_default, axis) >= 3 * post_settle_max(ehgo_default, axis)


@pytest.mark.parametrize("axis", AXES)
def test_state_feedback_no_worse_than_ehgo(ehgo_default, state_default, axis):
    assert post_settle_max(state_default, axis) <= post_settle_max(ehgo_default, axis)


def test_eps_0_001_runs_to_the_end(default_sc, eps_runs):
    r = simulate(default_sc.replace(**{"observer.eps": 0.001}))
    assert r.status == "ok" and r.t_stop == 10.0, r.message
    assert all(np.all(np.isfinite(v)) for v in r.series.values())
    # and the O(eps) trend continues (a 5x smaller eps than 0.005)
    for axis in AXES:
        assert post_settle_max(r, axis) <= post_settle_max(eps_runs[0.005], axis) / 3


def test_summary_errors_match_the_series(ehgo_default):
    """tracking_errors recomputed independently from the logged states and the reference."""
    errs = tracking_errors(ehgo_default)
    r = ehgo_default
    after = r.t >= r.scenario.simulation.settle_time
    for axis in AXES:
        ref = ReferenceTrajectory(r.scenario.reference)(r.t)[:, 0, AXES.index(axis)]
        np.testing.assert_allclose(r.series[f"{axis}_d"], ref, atol=1e-14)
        e = np.abs(r.series[axis] - ref)
        assert np.isclose(errs[axis]["max"], e.max(), rtol=1e-12)
        assert np.isclose(errs[axis]["rms"], np.sqrt(np.mean(e**2)), rtol=1e-12)
        assert np.isclose(errs[axis]["max_after_settle"], e[after].max(), rtol=1e-12)
    eb = np.abs(r.series["beta"] - r.series["beta_c"])
    assert np.isclose(errs["beta"]["max"], eb.max(), rtol=1e-12)
    assert np.all(r.series["u1"] > 0)


# --------------------------------------------------------------------------- Lemma 1 (state mode)


def _lyap(A):
    """P with P A + A^T P = -I, by python-control (not the code's scipy call)."""
    import control

    return np.asarray(control.lyap(A.T, np.eye(A.shape[0])))


def test_state_mode_lyapunov_functions_follow_lemma_1(state_default):
    """In state mode, beta~ obeys beta~' = A_beta beta~ exactly, so
    V_beta(t) <= V_beta(s) exp(-(t - s)/lambda_max(P_beta)); and
    W = sqrt(V_e) obeys W' <= -W/(2 lambda_max) + lambda_max |e_beta| / sqrt(lambda_min)
    (from (13)), so W stays under the comparison solution driven by the actual e_beta."""
    r = state_default
    sc = r.scenario
    g = sc.gains
    P_e, P_b = _lyap(g.platform_matrix()), _lyap(g.carrier_matrix())
    s, t = r.series, r.t
    p = sc.plant.as_array()
    ref = ReferenceTrajectory(sc.reference)(t)
    # recompute V_e, V_beta from the states
    e = np.column_stack([np.column_stack([s[a] for a in AXES]) - ref[:, 0, :],
                         np.column_stack([s[f"{a}_dot"] for a in AXES]) - ref[:, 1, :]])
    V_e = np.einsum("ni,ij,nj->n", e, P_e, e)
    np.testing.assert_allclose(s["V_e"], V_e, rtol=1e-9, atol=1e-18)
    V_b = s["V_beta"]
    # V_beta >= lambda_min(P_beta) beta~1^2 with beta~1 = beta - beta^c from the log
    assert np.all(V_b >= np.linalg.eigvalsh(P_b)[0] * (s["beta"] - s["beta_c"]) ** 2 * (1 - 1e-9) - 1e-18)
    lam_b = np.linalg.eigvalsh(P_b).max()
    floor = 1e-9 * V_b.max()
    assert V_b.max() > 1e-6  # the initial beta~2 = -beta^c'(0) makes it non-trivial
    i0 = int(np.argmax(V_b))
    for i in range(i0, len(t), 25):
        bound = V_b[i] * np.exp(-(t[i:] - t[i]) / lam_b)
        assert np.all(V_b[i:] <= bound * (1 + 1e-6) + floor), t[i]
    assert V_b[-1] <= 1e-12 * V_b.max()  # exponential convergence
    # V_e: comparison bound with e_beta = M^-1 (tau(u1, u3, beta) - tau(u1, u3, beta^c))
    e_beta = np.zeros(len(t))
    for i in range(len(t)):
        a = s["alpha"][i]
        d_tau = (np.array(generalized_force(s["u1"][i], s["u3"][i], s["beta"][i], a, p))
                 - np.array(generalized_force(s["u1"][i], s["u3"][i], s["beta_c"][i], a, p)))
        e_beta[i] = np.linalg.norm(mass_solve(a, *d_tau, p))
    lmin, lmax = np.linalg.eigvalsh(P_e)[[0, -1]]
    W = np.sqrt(V_e)
    Wb = np.zeros(len(t))
    Wb[0] = W[0]
    drive = lmax * e_beta / np.sqrt(lmin)
    for i in range(len(t) - 1):
        h = t[i + 1] - t[i]
        decay = np.exp(-h / (2 * lmax))
        Wb[i + 1] = Wb[i] * decay + 0.5 * h * (drive[i] * decay + drive[i + 1])
    assert np.all(W <= 1.02 * Wb + 1e-10)
    assert W.max() > 1e-4  # the bound is not vacuous: e really is excited by e_beta
    assert V_e[-1] <= 1e-9 * V_e.max()


# --------------------------------------------------------------------------- divergence

DIVERGING = {"disturbance.beta": [{"amplitude": 2000.0, "omega": 4.0, "phase": 0.0, "offset": 0.0}]}


@pytest.fixture(scope="module")
def diverged(default_sc):
    return simulate(default_sc.replace(**DIVERGING))


def test_diverging_run_reports_time_and_reason(diverged):
    r = diverged
    assert r.status == "diverged" and not r.ok
    m = re.fullmatch(r"diverged at t = ([0-9.e+-]+) s: (.+)", r.message)
    assert m, r.message
    assert np.isclose(float(m.group(1)), r.t_stop, rtol=1e-5)
    assert "pi/2" in m.group(2)
    assert 0 < r.t_stop < r.scenario.simulation.t_final
    assert r.t[-1] <= r.t_stop
    assert all(np.all(np.isfinite(v)) for v in r.series.values())
    assert tracking_errors(r) is None
    assert output.summary(r)["errors"] is None


def _scipy_rhs(sc):
    """The compiled EHGO right-hand side of ``sc`` as a scipy ``fun(t, x)``."""
    args = ehgo_args(sc)

    def rhs(t, x):
        dx = np.empty(20)
        ehgo_closed_loop(t, x, args, dx)
        return dx

    return rhs


def test_divergence_time_agrees_with_scipy(diverged):
    """An independent integration of the same right-hand side reaches |beta| = pi/2 at
    (just before) the reported time: lrctl checks after each accepted step."""
    sc = diverged.scenario
    rhs = _scipy_rhs(sc)

    def hits(t, x):
        return abs(x[6]) - np.pi / 2

    hits.terminal = True
    sol = solve_ivp(rhs, (0, 10), initial_state(sc, "ehgo"), method="DOP853", rtol=1e-10,
                    atol=1e-12, events=hits)
    (t_event,) = sol.t_events[0]
    assert t_event <= diverged.t_stop + 1e-9 <= t_event + 0.01, (t_event, diverged.t_stop)


# --------------------------------------------------------------------------- integrator vs scipy


def _deviation_within(run, sol, *, plant, estimates):
    """Plant states within ``plant`` (absolute), estimates within ``estimates`` of their peaks."""
    X = np.column_stack([run.states, run.estimates])
    dev = np.abs(sol.y.T - X).max(axis=0)
    peak = np.maximum(np.abs(X).max(axis=0), 1e-12)
    assert dev[:8].max() <= plant, dict(zip(PLANT_STATES, dev[:8]))
    assert np.all(dev[8:] <= estimates * peak[8:]), dict(zip(ESTIMATE_STATES, dev[8:] / peak[8:]))


def test_dense_output_equals_a_tight_scipy_solution(ehgo_default):
    """lrctl's Radau dense output on the 0.002 s grid against scipy DOP853 at
    rtol 1e-10, atol 1e-12 of the same loop on the raw estimates (ehgo_closed_loop, a
    formulation lrctl does not integrate), called from Python. The estimates' tolerances
    are in the observer's scale (atol / eps^(k-1)): measured 7.6e-5 of its peak on
    beta~2^, below 5e-5 on the others; the plant 1.0e-6 (beta_dot)."""
    sc = ehgo_default.scenario
    sol = solve_ivp(_scipy_rhs(sc), (0.0, sc.simulation.t_final), initial_state(sc, "ehgo"),
                    method="DOP853", rtol=1e-10, atol=1e-12, t_eval=ehgo_default.t)
    assert sol.success
    _deviation_within(ehgo_default, sol, plant=1e-5, estimates=1e-3)


def test_small_eps_agrees_with_scipy(default_sc):
    """eps = 3e-4 over the first 0.3 s (the observer's transient) against a tight scipy
    solution of the same loop. The estimates of level 3 have atol / eps^2 = 0.33 here (the
    observer's scale, :func:`lrctl.closed_loop.absolute_tolerances`), so they are held to
    1e-3 of their peaks (measured 4.9e-5 on e1_alpha^, below 3.1e-5 on the others); the
    plant to 1e-5 (measured 4.5e-7 on beta_dot). The reference integrates the raw
    estimates (ehgo_closed_loop), lrctl the scaled error coordinates."""
    sc = default_sc.replace(**{"observer.eps": 3e-4, "simulation.t_final": 0.3, "simulation.settle_time": 0.1})
    run = simulate(sc, mode="ehgo")
    assert run.ok and run.integrator == "radau5"
    sol = solve_ivp(_scipy_rhs(sc), (0.0, 0.3), initial_state(sc, "ehgo"), method="DOP853",
                    rtol=1e-10, atol=1e-12, t_eval=run.t)
    assert sol.success
    _deviation_within(run, sol, plant=1e-5, estimates=1e-3)


def test_ehgo_steps_no_more_than_scipys_radau_at_the_same_tolerances(default_sc):
    """scipy's Radau on the same (integrated) right-hand side, per-state tolerances and
    largest step, at eps = 1e-3 over 3 s: lrctl's port (RADAU5's Newton tests, see
    lrctl.radau5) takes no more steps and fewer LU factorizations, and lands on the same
    trajectory."""
    from lrctl.closed_loop import absolute_tolerances, ehgo_integrated_loop, integrated_state, raw_state
    from lrctl.simulation import MAX_STEP

    sc = default_sc.replace(**{"observer.eps": 1e-3, "simulation.t_final": 3.0, "simulation.settle_time": 0.5})
    run = simulate(sc)
    args = ehgo_args(sc)

    def rhs(t, x):
        dx = np.empty(20)
        ehgo_integrated_loop(t, x, args, dx)
        return dx

    x0 = integrated_state(sc, initial_state(sc, "ehgo"))
    options = dict(method="Radau", rtol=sc.simulation.rtol, atol=absolute_tolerances(sc, "ehgo"), max_step=MAX_STEP)
    steps = solve_ivp(rhs, (0.0, 3.0), x0, **options)
    assert steps.success
    assert run.counts["accepted_steps"] <= steps.t.size - 1, (run.counts, steps.t.size - 1)
    assert run.counts["lu_factorizations"] < steps.nlu, (run.counts, steps.nlu)
    sol = solve_ivp(rhs, (0.0, 3.0), x0, t_eval=run.t, **options)
    sol.y = raw_state(sc, sol.y.T, sol.t).T
    _deviation_within(run, sol, plant=1e-4, estimates=1e-2)


def test_absolute_tolerances_follow_the_observer_levels(default_sc):
    """On the integrated state: atol for the plant, atol / eps^2 for the platform chains'
    scaled errors and sigma^, atol / eps^(k-1) for the beta chain's level k. Mapped to the
    raw estimates (an error d in eta1 is eps^2 d in e1^, one in eta2 is eps d in e2^) that
    is atol / eps^(k-1) for level k in every chain (e1 and beta~1: 1, e2 and beta~2: 2,
    sigma and varsigma: 3)."""
    from lrctl.closed_loop import ESTIMATE_LEVELS, absolute_tolerances

    eps = 2e-3
    sc = default_sc.replace(**{"observer.eps": eps, "simulation.atol": 1e-8})
    atol = absolute_tolerances(sc, "ehgo")
    level = {"e1": 1, "beta1": 1, "e2": 2, "beta2": 2, "sigma": 3, "varsigma": 3}
    levels = [level[next(p for p in level if n.startswith(p + "_"))] for n in ESTIMATE_STATES]
    assert tuple(levels) == ESTIMATE_LEVELS
    np.testing.assert_allclose(atol[:8], 1e-8, rtol=0)
    np.testing.assert_allclose(atol[8:17], 1e-8 / eps**2, rtol=1e-15)
    np.testing.assert_allclose(atol[17:], [1e-8, 1e-8 / eps, 1e-8 / eps**2], rtol=1e-15)
    on_raw = atol[8:].copy()
    on_raw[0:3] *= eps**2
    on_raw[3:6] *= eps
    np.testing.assert_allclose(on_raw, [1e-8 / eps ** (k - 1) for k in levels], rtol=1e-15)
    assert np.array_equal(absolute_tolerances(sc, "state"), np.full(8, 1e-8))


def test_integrated_and_raw_states_convert_both_ways(default_sc):
    """raw_state inverts integrated_state (rows at several times), the scaled errors are
    (e1 - e1^)/eps^2 and (e2 - e2^)/eps by their definition, and the two loops agree: the
    raw loop's derivative is the integrated one's mapped by the chain rule, checked by a
    central difference in time of raw_state along the integrated vector field."""
    from lrctl.closed_loop import ehgo_integrated_loop, integrated_state, raw_state
    from lrctl.reference import ReferenceTrajectory

    eps = 1e-3
    sc = default_sc.replace(**{"observer.eps": eps})
    rng = np.random.default_rng(5)
    t = rng.uniform(0.5, 9.5, 4)
    qd = ReferenceTrajectory(sc.reference)(t)
    raw = np.zeros((4, 20))
    raw[:, 0:3] = qd[:, 0] + rng.normal(scale=0.05, size=(4, 3))
    raw[:, 3:6] = qd[:, 1] + rng.normal(scale=0.2, size=(4, 3))
    raw[:, 6:8] = rng.normal(scale=0.05, size=(4, 2))
    raw[:, 8:] = rng.normal(scale=0.1, size=(4, 12))
    xi = integrated_state(sc, raw, t)
    np.testing.assert_allclose(xi[:, 8:11], (raw[:, 0:3] - qd[:, 0] - raw[:, 8:11]) / eps**2, rtol=1e-12)
    np.testing.assert_allclose(xi[:, 11:14], (raw[:, 3:6] - qd[:, 1] - raw[:, 11:14]) / eps, rtol=1e-12)
    assert np.array_equal(xi[:, 14:], raw[:, 14:]) and np.array_equal(xi[:, :8], raw[:, :8])
    np.testing.assert_allclose(raw_state(sc, xi, t), raw, rtol=1e-12, atol=1e-15)
    args = ehgo_args(sc)
    h = 1e-6
    for i in range(4):
        di, dr = np.empty(20), np.empty(20)
        ehgo_integrated_loop(t[i], xi[i], args, di)
        ehgo_closed_loop(t[i], raw[i], args, dr)
        central = (raw_state(sc, xi[i] + h * di, t[i] + h) - raw_state(sc, xi[i] - h * di, t[i] - h)) / (2 * h)
        np.testing.assert_allclose(dr, central, rtol=1e-6, atol=1e-6 * np.abs(dr).max())


# --------------------------------------------------------------------------- output files


def test_atomic_write_leaves_no_temp_and_keeps_old_file_on_failure(tmp_path, monkeypatch):
    target = tmp_path / "sub" / "result.txt"
    atomic_write_text(target, "old")
    assert target.read_text() == "old"

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(output.os, "replace", broken_replace)
    with pytest.raises(OSError):
        atomic_write_text(target, "new")
    monkeypatch.undo()
    assert target.read_text() == "old"
    with pytest.raises(TypeError):
        atomic_write_bytes(target, "not bytes")  # fails while writing the temp file
    assert target.read_text() == "old"
    assert sorted(p.name for p in target.parent.iterdir()) == ["result.txt"]


def test_output_files_get_the_usual_permissions(tmp_path):
    """A result file is as readable as any file the user creates (mode 0666 & ~umask).
    BUG: tempfile.mkstemp creates 0600 files and os.replace keeps that mode."""
    umask = os.umask(0)
    os.umask(umask)
    path = atomic_write_text(tmp_path / "summary.json", "{}")
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.parametrize("fmt", ["csv", "npz"])
def test_timeseries_files_round_trip(ehgo_default, tmp_path, fmt):
    path = write_timeseries(ehgo_default, tmp_path / f"ts.{fmt}", fmt)
    names = ["t", *ehgo_default.series]
    if fmt == "csv":
        with open(path) as fh:
            header = fh.readline().strip().split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1)
        assert header == names
        cols = {n: data[:, i] for i, n in enumerate(header)}
        rtol = 1e-9
    else:
        with np.load(path) as z:
            cols = {n: z[n] for n in z.files}
        assert sorted(cols) == sorted(names)
        rtol = 0
    np.testing.assert_allclose(cols["t"], ehgo_default.t, rtol=rtol)
    for n, v in ehgo_default.series.items():
        np.testing.assert_allclose(cols[n], v, rtol=rtol, atol=1e-300 if rtol == 0 else 1e-12)
    assert [p.name for p in tmp_path.iterdir()] == [path.name]


# --------------------------------------------------------------------------- the Simulation object


def test_simulation_arrays_are_the_logged_states(ehgo_default):
    r = ehgo_default
    assert r.states.shape == (r.t.size, 8) and r.estimates.shape == (r.t.size, 12)
    for j, name in enumerate(PLANT_STATES):
        assert np.array_equal(r.states[:, j], r.signals[name])
    for j, name in enumerate(ESTIMATE_STATES):
        assert np.array_equal(r.estimates[:, j], r.signals[name])
    assert r.series is r.signals


def test_simulation_errors_are_typed_and_frozen(ehgo_default):
    from dataclasses import FrozenInstanceError

    errs = ehgo_default.errors
    assert set(errs) == {"x", "y", "alpha", "beta"}
    e = errs["x"]
    assert 0 < e.rms <= e.max and e.max_after_settle <= e.max
    with pytest.raises(FrozenInstanceError):
        e.max = 0.0
    assert tracking_errors(ehgo_default)["x"] == {"max": e.max, "rms": e.rms, "max_after_settle": e.max_after_settle}


def test_state_modes_have_no_estimates(state_default):
    assert state_default.estimates is None and state_default.states.shape[1] == 8
    with pytest.raises(ValueError, match="no observer"):
        state_default.plot("estimation")


def test_to_pandas_is_the_timeseries_table(ehgo_default):
    df = ehgo_default.to_pandas()
    assert df.index.name == "t" and np.array_equal(df.index.to_numpy(), ehgo_default.t)
    assert list(df.columns) == list(ehgo_default.signals)
    assert np.array_equal(df["beta"].to_numpy(), ehgo_default.signals["beta"])


def test_to_pandas_without_pandas_says_what_to_install(ehgo_default, monkeypatch):
    import builtins

    real_import = builtins.__import__

    def no_pandas(name, *args, **kwargs):
        if name == "pandas":
            raise ImportError("No module named 'pandas'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pandas)
    with pytest.raises(ImportError, match="pip install pandas"):
        ehgo_default.to_pandas()


def test_plot_returns_the_figures(ehgo_default):
    import matplotlib.pyplot as plt

    fig = ehgo_default.plot()
    assert len(fig.axes) >= 4  # x, y, alpha, beta (with their error panels)
    plt.close(fig)
    fig = ehgo_default.plot("estimation")
    assert len(fig.axes) >= 1
    plt.close(fig)
    with pytest.raises(ValueError, match="allowed: 'tracking' or 'estimation'"):
        ehgo_default.plot("bode")


def test_keyword_overrides_go_through_the_scenario(default_sc):
    from lrctl.exceptions import ConfigError

    r = simulate(default_sc, mode="nominal", t_final=1.5, rtol=1e-6, atol=1e-8)
    sim = r.scenario.simulation
    assert (r.mode, sim.mode, sim.t_final, sim.rtol, sim.atol) == ("nominal", "nominal", 1.5, 1e-6, 1e-8)
    assert r.t[-1] == 1.5 and r.ok
    with pytest.raises(ConfigError, match="settle_time"):
        simulate(default_sc, t_final=0.5)  # the scenario's settle_time is 1 s
    with pytest.raises(ConfigError, match="observer.eps"):
        simulate(default_sc, eps=-1.0)
    with pytest.raises(ConfigError, match="simulation.mode"):
        simulate(default_sc, mode="open-loop")
    with pytest.raises(TypeError):
        simulate(default_sc, 0.01)  # keyword-only


def test_a_run_over_its_wall_clock_budget_says_so(default_sc):
    r = simulate(default_sc, mode="state", max_wall_s=0.05)
    assert r.status == "budget" and not r.ok and r.errors is None
    assert r.message.startswith(f"stopped at t = {r.t_stop:.6g} s: wall-clock budget exhausted")
    assert 0 < r.t_stop < default_sc.simulation.t_final and r.t[-1] <= r.t_stop
    assert all(np.all(np.isfinite(v)) for v in r.signals.values())


def test_stale_kernels_are_dropped_when_any_of_their_sources_changes(tmp_path):
    """numba's cache checks only the defining file: the guard drops the kernels' index
    files when any source they inline changes, and leaves them (and others) otherwise."""
    from lrctl.simulation import drop_stale_kernels

    for name in ("a.py", "b.py"):
        (tmp_path / name).write_text(f"# {name}\n")
    cache = tmp_path / "__pycache__"
    cache.mkdir()

    def indexes():
        for name in ("simulation._k-1.py311.nbi", "closed_loop.f-2.py311.nbi", "reference.g-3.py311.nbi"):
            (cache / name).write_text("")

    indexes()
    assert drop_stale_kernels(tmp_path, ("a.py", "b.py"))  # no stamp yet: dropped
    assert sorted(p.name for p in cache.glob("*.nbi")) == ["reference.g-3.py311.nbi"]
    indexes()
    assert not drop_stale_kernels(tmp_path, ("a.py", "b.py"))  # unchanged: kept
    assert len(list(cache.glob("*.nbi"))) == 3
    (tmp_path / "b.py").write_text("# b.py, edited\n")
    assert drop_stale_kernels(tmp_path, ("a.py", "b.py"))
    assert sorted(p.name for p in cache.glob("*.nbi")) == ["reference.g-3.py311.nbi"]


def test_simulate_cli_without_plots_imports_no_plotting_table_or_solver_library(tmp_path):
    """A whole ``lrctl simulate --no-plots --json`` run, in a fresh interpreter, loads none of
    the libraries it does not need (numba, scipy, matplotlib, pandas, cvxpy, python-control,
    sympy, the report's Jinja2 and WeasyPrint, Dask): the import set, not the time
    (``benchmarks/simulate_latency.py`` measures that). The check can fail: the same
    interpreter with an explicit ``import pandas`` after the run reports pandas."""
    import json
    import subprocess
    import sys

    heavy = {"matplotlib", "pandas", "cvxpy", "control", "sympy", "jinja2", "weasyprint", "dask", "distributed"}
    code = ("import sys, json\n"
            "from lrctl.cli import main\n"
            "code = main(sys.argv[2:])\n"
            "{extra}"
            "open(sys.argv[1], 'w').write(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}})))\n"
            "sys.exit(code)\n")

    def loaded(extra=""):
        listing = tmp_path / "modules.json"
        proc = subprocess.run([sys.executable, "-c", code.format(extra=extra), str(listing), "simulate",
                               "--no-plots", "--json", "--t-final", "0.2", "--settle", "0.1", "--out",
                               str(tmp_path / "out")],
                              capture_output=True, text=True, timeout=600)
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout)["status"] == "ok"
        return set(json.loads(listing.read_text()))

    # With the ahead-of-time kernels (the session fixture built them) a run needs neither
    # numba (its import and first call: 0.6-1.0 s) nor scipy (scipy.linalg: 0.3 s).
    heavy |= {"numba", "llvmlite", "scipy"}
    modules = loaded()
    assert "numpy" in modules and not modules & heavy, sorted(modules & heavy)
    assert "pandas" in loaded("import pandas\n")


def test_ehgo_cost_is_nearly_flat_in_eps_and_small_eps_stays_accurate(default_sc):
    """The integrated state (scaled error coordinates) makes the cost of the default run
    nearly independent of eps: at eps = 1e-4 at most twice the evaluations of eps = 1e-2
    (measured 7 613 against 5 423; on the raw estimates 800 313 against 8 726, 92x). The
    eps = 1e-4 run stays within 1e-5 of one at rtol 1e-9 / atol 1e-11 on the plant
    (measured 3.5e-6; benchmarks/eps_scaling.py compares with rtol 1e-10)."""
    coarse = simulate(default_sc, eps=1e-2)
    fine = simulate(default_sc, eps=1e-4)
    assert coarse.ok and fine.ok
    assert fine.counts["rhs_evaluations"] <= 2 * coarse.counts["rhs_evaluations"], (fine.counts, coarse.counts)
    tight = simulate(default_sc, eps=1e-4, rtol=1e-9, atol=1e-11)
    assert tight.ok
    assert np.abs(fine.states - tight.states).max() <= 1e-5
