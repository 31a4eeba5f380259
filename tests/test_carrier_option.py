"""``observer.carrier``: the paper's carrier channel or the command filter, in the loop as built.

Checks: strict loading (unknown values, a missing or out-of-range bandwidth, a bandwidth
with the paper's design are one-line config errors naming the field, exit 2 from the CLI);
the filter's linear part against the analytic step response of a critically damped
second-order system (sympy solves the ODE) and its exact discretization against the same
closed form; the carrier observer's error in the filter design is the standard EHGO error
whatever the platform estimates are (the feed-forward of ``beta_f''`` cancels: a residual at
random states); the paper's design is unchanged by the key (bit-identical right-hand side);
the filter loop converges to the paper's as the bandwidth grows; the sampled-data filter
loop converges to the continuous one as f_s grows; ``simulate`` logs the filter states.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import sympy as smp

from lrctl.closed_loop import (CARRIER_FILTER, CARRIER_PAPER, FILTER_AT, ehgo_args, ehgo_closed_loop,
                               filter_acceleration, initial_state)
from lrctl.exceptions import ConfigError
from lrctl.reference import disturbance_derivatives
from lrctl.sampled import filter_step
from lrctl.scenario import dumps, from_dict, loads, to_dict
from lrctl.simulation import simulate

FILTER = {"observer.carrier": "filter", "observer.carrier_bandwidth": 60.0}


def filtered(sc, omega=60.0, **changes):
    return sc.replace(**{"observer.carrier": "filter", "observer.carrier_bandwidth": omega, **changes})


# --------------------------------------------------------------------------- loading


@pytest.mark.parametrize("observer, field, words", [
    ({"carrier": "filtr"}, "observer.carrier", "allowed: paper, filter"),
    ({"carrier": 3}, "observer.carrier", "wrong type"),
    ({"carrier": "filter"}, "observer.carrier_bandwidth", "missing key"),
    ({"carrier": "filter", "carrier_bandwidth": 0.0}, "observer.carrier_bandwidth", "0.01 <= carrier_bandwidth"),
    ({"carrier": "filter", "carrier_bandwidth": float("nan")}, "observer.carrier_bandwidth", "allowed"),
    ({"carrier": "filter", "carrier_bandwidth": 1e5}, "observer.carrier_bandwidth", "<= 10000 rad/s"),
    ({"carrier": "paper", "carrier_bandwidth": 20.0}, "observer.carrier_bandwidth", "only with carrier = 'filter'"),
    ({"carrier_bandwidth": 20.0}, "observer.carrier_bandwidth", "only with carrier = 'filter'"),
])
def test_bad_carrier_settings_name_the_field(default_sc, observer, field, words):
    data = to_dict(default_sc)
    data["observer"].update(observer)
    with pytest.raises(ConfigError) as err:
        from_dict(data)
    text = str(err.value)
    assert text.startswith(f"{field}:") and words in text and "\n" not in text


def test_an_absent_key_is_the_papers_design_and_round_trips(default_sc):
    # Absent, the canonical text (and so every scenario's digest) is what it was before the key.
    assert default_sc.observer.carrier is None and "carrier" not in dumps(default_sc)
    explicit = default_sc.replace(**{"observer.carrier": "paper"})
    assert loads(dumps(explicit)) == explicit and 'carrier = "paper"' in dumps(explicit)
    sc = filtered(default_sc, 20.0)
    assert loads(dumps(sc)) == sc and sc.observer.carrier_bandwidth == 20.0


def test_cli_rejects_a_bad_carrier_with_exit_2(tmp_path, default_sc):
    text = dumps(default_sc).replace('platform_force = "applied"', 'platform_force = "applied"\ncarrier = "kalman"')
    path = tmp_path / "bad.toml"
    path.write_text(text)
    proc = subprocess.run([sys.executable, "-m", "lrctl.cli", "simulate", str(path), "--no-plots"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.strip().count("\n") == 0 and "observer.carrier: 'kalman'" in proc.stderr


# --------------------------------------------------------------------------- the filter's linear part


def test_filter_matches_the_analytic_step_response():
    t, w, c = smp.symbols("t omega c", positive=True)
    f = smp.Function("f")
    ode = smp.Eq(f(t).diff(t, 2), w**2 * (c - f(t)) - 2 * w * f(t).diff(t))
    sol = smp.dsolve(ode, f(t), ics={f(0): 0, f(t).diff(t).subs(t, 0): 0}).rhs
    assert smp.simplify(sol - c * (1 - (1 + w * t) * smp.exp(-w * t))) == 0
    step = smp.lambdify((t, w, c), sol)
    rate = smp.lambdify((t, w, c), sol.diff(t))
    # The compiled filter acceleration is the ODE's right-hand side on its solution...
    for tk in (0.0, 0.01, 0.05, 0.3):
        ft, fdt = step(tk, 40.0, 0.7), rate(tk, 40.0, 0.7)
        assert np.isclose(filter_acceleration(0.7, ft, fdt, 40.0), float(sol.diff(t, 2).subs({t: tk, w: 40.0, c: 0.7})),
                          rtol=1e-12, atol=1e-12)
    # ...and the sampled loop's exact step reproduces the solution sample by sample.
    Phi, Gam = filter_step(40.0, 1e-3)
    z = np.zeros(2)
    for k in range(1, 201):
        z = Phi @ z + Gam * 0.7
        if k % 50 == 0:
            assert np.allclose(z, [step(k * 1e-3, 40.0, 0.7), rate(k * 1e-3, 40.0, 0.7)], rtol=1e-10, atol=1e-13)


def test_filter_states_in_the_loop(default_sc):
    sc = filtered(default_sc, 30.0)
    args = ehgo_args(sc)
    assert args.carrier == CARRIER_FILTER and args.omega == 30.0 and ehgo_args(default_sc).carrier == CARRIER_PAPER
    x0 = initial_state(sc, "ehgo")
    assert x0.size == FILTER_AT + 2 == 22 and initial_state(default_sc, "ehgo").size == 20
    assert x0[FILTER_AT] == x0[6] and x0[FILTER_AT + 1] == 0.0  # at rest on the measured attitude
    dx = np.zeros(22)
    beta_c = ehgo_closed_loop(0.0, x0, args, dx)[3]
    assert dx[FILTER_AT] == 0.0 and dx[FILTER_AT + 1] == 30.0**2 * (beta_c - x0[6])


# --------------------------------------------------------------------------- the carrier observer's error


def test_filter_carrier_error_is_the_standard_ehgo_error_whatever_the_platform_estimates(default_sc):
    """e1 = (beta - beta_f) - beta~1^, e2 = (beta_dot - beta_f') - beta~2^ obey
    e1' = e2 - g1 e1, e2' = (sigma_beta - sigma_beta^) - g2 e1, with no term from nu: the
    residual is round-off at random states with large platform estimation errors."""
    sc = filtered(default_sc, 45.0)
    args = ehgo_args(sc)
    rng = np.random.default_rng(3)
    g1, g2, g3 = args.rho / np.array([args.eps, args.eps**2, args.eps**3])
    for _ in range(20):
        x = initial_state(sc, "ehgo") + rng.normal(scale=0.3, size=22)
        t = rng.uniform(0.0, 10.0)
        dx = np.zeros(22)
        ehgo_closed_loop(t, x, args, dx)
        sig_beta = disturbance_derivatives(t, args.terms, 0)[0, 3]
        e1 = (x[6] - x[20]) - x[17]
        e2 = (x[7] - x[21]) - x[18]
        scale = g2 * abs(e1) + abs(x[19]) + abs(dx[7])
        assert np.isclose((dx[6] - dx[20]) - dx[17], e2 - g1 * e1, rtol=0, atol=1e-12 * (g1 * abs(e1) + 1))
        assert np.isclose((dx[7] - dx[21]) - dx[18], (sig_beta - x[19]) - g2 * e1, rtol=0, atol=1e-12 * scale)
        assert np.isclose(dx[19], g3 * e1, rtol=1e-12)


def test_the_papers_design_is_untouched_by_the_key(default_sc):
    """Absent and explicit ``carrier = "paper"`` give the same right-hand side, bit for bit,
    and the paper's carrier channel is still driven by beta - beta^c-hat."""
    a, b = ehgo_args(default_sc), ehgo_args(default_sc.replace(**{"observer.carrier": "paper"}))
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = initial_state(default_sc, "ehgo") + rng.normal(scale=0.2, size=20)
        da, db = np.zeros(20), np.zeros(20)
        beta_c = ehgo_closed_loop(1.3, x, a, da)[3]
        ehgo_closed_loop(1.3, x, b, db)
        assert np.array_equal(da, db)
        assert da[19] == a.rho[2] / a.eps**3 * ((x[6] - beta_c) - x[17])


# --------------------------------------------------------------------------- closed loop


def test_filter_loop_approaches_the_papers_as_the_bandwidth_grows(default_sc):
    sc = default_sc.with_(t_final=3.0)
    paper = simulate(sc)
    gaps = []
    for omega in (30.0, 300.0):
        run = simulate(filtered(sc, omega))
        assert run.ok
        gaps.append(np.max(np.abs(run.series["x"] - paper.series["x"])))
    assert gaps[1] < 0.25 * gaps[0]


def test_sampled_filter_loop_converges_to_the_continuous_one(default_sc):
    sc = filtered(default_sc, 60.0).with_(t_final=2.0)
    cont = simulate(sc)
    gaps = []
    for rate in (1000.0, 10000.0):
        data = to_dict(sc)
        data["implementation"] = {"rate_hz": rate}
        run = simulate(from_dict(data))
        assert run.ok and run.integrator == "sampled"
        assert np.array_equal(run.series["beta_f"][:1], cont.series["beta_f"][:1])
        gaps.append(np.max(np.abs(run.series["x"] - cont.series["x"])))
    assert gaps[1] < 0.3 * gaps[0] and gaps[1] < 1e-3


def test_simulate_logs_the_filter_states(default_sc):
    run = simulate(filtered(default_sc, 60.0), t_final=1.5)
    assert run.ok and run.estimates.shape[1] == 12
    f, fd = run.series["beta_f"], run.series["beta_f_dot"]
    # beta_f' is the derivative of beta_f along the run (central differences).
    t = run.t
    assert np.allclose(np.gradient(f, t)[5:-5], fd[5:-5], atol=2e-3 * np.max(np.abs(fd)))
    assert "beta_f" not in simulate(default_sc, t_final=1.5).series
