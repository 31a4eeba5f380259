"""The loop as built: sampled-data controller and observer, sensor noise, rotor limits.

Checks: the exact discretization against scipy's expm of the plain matrix; convergence to
the continuous loop as f_s grows (the issue's 20 % at 1 kHz and 2 % at 10 kHz); the
tables off leave the default scenario untouched; a bias moves the true state by the bias;
noise is reproducible by seed; the applied rotor forces stay inside their limits; the
noisy eps trade-off has an interior minimum while the noise-free error keeps its O(eps)
slope.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from lrctl.exceptions import ConfigError
from lrctl.observer import observer_coefficients
from lrctl.sampled import noise_table, observer_step
from lrctl.scenario import Measurement, dumps, from_dict, loads, to_dict
from lrctl.simulation import simulate

NOISE = {"std": [1e-3] * 4, "bias": [0.0] * 4, "delay": 0.0, "seed": 1}
QUIET = {"std": [0.0] * 4, "bias": [0.0] * 4, "delay": 0.0, "seed": 1}
LIMITS = {"carrier_arm": 0.2, "thrust_min": [0.0, 0.0, -3.0, -3.0], "thrust_max": [12.0, 12.0, 3.0, 3.0]}


def built(sc, *, rate=1000.0, measurement=None, actuators=None, **changes):
    """``sc`` with the optional tables (and dotted-path changes) set."""
    data = to_dict(sc.replace(**changes) if changes else sc)
    data["implementation"] = {"rate_hz": float(rate)}
    data["measurement"] = measurement
    data["actuators"] = actuators
    return from_dict(data)


def after_settle(run, channel="x"):
    return run.errors[channel].max_after_settle


# --------------------------------------------------------------------------- discretization


@pytest.mark.parametrize("eps, period", [(0.05, 1e-3), (0.01, 1e-3), (0.01, 1e-4), (2e-3, 5e-4)])
def test_observer_step_is_the_exponential_of_the_plain_matrix(eps, period):
    rho = observer_coefficients((-1.0, -1.0, -1.0))
    g = rho / eps ** np.arange(1, 4)
    A = np.array([[-g[0], 1, 0], [-g[1], 0, 1], [-g[2], 0, 0]])
    B = np.column_stack([g, [0.0, 1.0, 0.0]])
    M = np.zeros((5, 5))
    M[:3, :3], M[:3, 3:] = A * period, B * period
    E = expm(M)
    Phi, Gam = observer_step(rho, eps, period)
    np.testing.assert_allclose(Phi, E[:3, :3], rtol=1e-9, atol=1e-12 * np.abs(E[:3, :3]).max())
    np.testing.assert_allclose(Gam, E[:3, 3:], rtol=1e-9, atol=1e-12 * np.abs(E[:3, 3:]).max())
    # Its eigenvalues are exp(p_i T / eps): stable at any rate.
    lam = np.sort(np.abs(np.linalg.eigvals(Phi)))
    np.testing.assert_allclose(lam, np.exp(-period / eps), rtol=1e-4)


def test_observer_step_stays_finite_and_stable_for_tiny_eps():
    Phi, Gam = observer_step(observer_coefficients((-1.0, -2.0, -3.0)), 1e-5, 1e-3)
    assert np.all(np.isfinite(Phi)) and np.all(np.isfinite(Gam))
    assert np.max(np.abs(np.linalg.eigvals(Phi))) < 1e-10


# --------------------------------------------------------------------------- the continuous limit


@pytest.fixture(scope="module")
def rates(default_sc):
    return {rate: simulate(built(default_sc, rate=rate)) for rate in (1000.0, 10000.0, 20000.0)}


def test_sampled_loop_converges_to_the_continuous_one(ehgo_default, rates):
    ref = after_settle(ehgo_default)
    gaps = {rate: abs(after_settle(run) / ref - 1) for rate, run in rates.items()}
    assert all(run.ok and run.integrator == "sampled" for run in rates.values())
    assert gaps[1000.0] < 0.20 and gaps[10000.0] < 0.02  # the targets
    # First order in T (zero-order hold): doubling the rate about halves the gap.
    assert 1.5 < gaps[10000.0] / gaps[20000.0] < 2.7
    for ch in ("y", "alpha", "beta"):
        assert abs(after_settle(rates[20000.0], ch) / after_settle(ehgo_default, ch) - 1) < 0.01


def test_quiet_measurement_is_the_same_run_as_none(default_sc, rates):
    quiet = simulate(built(default_sc, rate=1000.0, measurement=QUIET))
    np.testing.assert_array_equal(quiet.states, rates[1000.0].states)


def test_tables_off_keep_the_default_scenario(default_sc, ehgo_default):
    assert default_sc.measurement is None and default_sc.implementation is None and default_sc.actuators is None
    text = dumps(default_sc)
    assert "[implementation]" not in text and "[measurement]" not in text and "[actuators]" not in text
    assert ehgo_default.integrator in ("radau5", "dopri5") and ehgo_default.saturated_s is None


def test_sampled_tables_round_trip(default_sc):
    sc = built(default_sc, measurement=NOISE, actuators=LIMITS)
    assert loads(dumps(sc)) == sc and sc.digest() != default_sc.digest()


# --------------------------------------------------------------------------- measurement


def test_a_bias_moves_the_true_state_by_the_bias(default_sc):
    """The controller tracks the measured x = x + b, so the true x settles b away."""
    b = 0.01
    biased = simulate(built(default_sc, rate=2000.0, measurement={**QUIET, "bias": [b, 0.0, 0.0, 0.0]}))
    plain = simulate(built(default_sc, rate=2000.0))
    late = biased.t >= 5.0  # after the transient (the platform loop has a double pole at -2)
    shift = (biased.signals["x"] - plain.signals["x"])[late]
    np.testing.assert_allclose(shift, -b, atol=0.01 * b)


def test_noise_is_reproducible_by_seed(default_sc):
    sc = built(default_sc, measurement=NOISE, **{"simulation.t_final": 2.0})
    a, b = simulate(sc), simulate(sc)
    np.testing.assert_array_equal(a.states, b.states)
    other = simulate(built(default_sc, measurement={**NOISE, "seed": 2}, **{"simulation.t_final": 2.0}))
    assert not np.array_equal(a.states, other.states)


def test_noise_table_has_the_declared_std_per_channel():
    m = Measurement(std=(1e-3, 2e-3, 0.0, 5e-4), bias=(0.0,) * 4, delay=0.0, seed=9)
    table = noise_table(m, 20000)
    np.testing.assert_array_equal(table, noise_table(m, 20000))
    np.testing.assert_allclose(table.std(axis=0), m.std, rtol=0.03)  # 4 standard errors ~ 2 %
    assert np.all(table[:, 2] == 0)
    np.testing.assert_allclose(table.mean(axis=0), 0.0, atol=4 * 2e-3 / np.sqrt(20000))


def test_a_delay_costs_accuracy(default_sc):
    runs = [simulate(built(default_sc, rate=1000.0, measurement={**QUIET, "delay": d}))
            for d in (0.0, 0.002, 0.005)]
    errors = [after_settle(r) for r in runs]
    assert all(r.ok for r in runs) and errors[0] < errors[1] < errors[2]


def test_noisy_eps_trade_off_has_an_interior_minimum(default_sc):
    """With 1 mm / 1 mrad of noise at 1 kHz the error is smallest at an interior eps;
    without noise it keeps the O(eps) slope."""
    grid = [0.007, 0.01, 0.02, 0.04, 0.08]
    noisy = [simulate(built(default_sc, measurement=NOISE, **{"observer.eps": e})) for e in grid]
    quiet = [simulate(built(default_sc, **{"observer.eps": e})) for e in grid]
    err = np.array([after_settle(r) if r.ok else np.inf for r in noisy])
    best = int(np.argmin(err))
    assert 0 < best < len(grid) - 1, err
    assert np.isfinite(err[best]) and err[best - 1] > err[best] < err[best + 1]
    q = np.array([after_settle(r) for r in quiet])
    slopes = np.diff(np.log(q)) / np.diff(np.log(grid))
    assert np.all((slopes > 0.8) & (slopes < 1.2)), slopes


# --------------------------------------------------------------------------- actuators


def test_rotor_forces_stay_inside_their_limits(default_sc):
    limits = {**LIMITS, "thrust_max": [10.0, 10.0, 1.0, 1.0]}
    run = simulate(built(default_sc, actuators=limits))
    assert run.ok and run.saturated_s > 0
    s = run.signals
    d = limits["carrier_arm"]
    forces = np.stack([0.5 * s["u1"] - 0.5 * s["u2"] / d, 0.5 * s["u1"] + 0.5 * s["u2"] / d,
                       0.5 * s["u3"], 0.5 * s["u3"]], axis=1)
    tol = 1e-9
    assert np.all(forces >= np.array(limits["thrust_min"]) - tol)
    assert np.all(forces <= np.array(limits["thrust_max"]) + tol)
    hit = np.any(np.isclose(forces, limits["thrust_max"]) | np.isclose(forces, limits["thrust_min"]), axis=1)
    np.testing.assert_array_equal(hit, s["saturated"] == 1)
    # The logged flag, every 2nd sample of 1 ms, agrees with the exact saturated time.
    assert abs(s["saturated"].mean() * run.t_stop - run.saturated_s) < 0.05 * run.t_stop


def test_wide_limits_change_nothing(default_sc, rates):
    wide = {**LIMITS, "thrust_min": [-1e3] * 4, "thrust_max": [1e3] * 4}
    run = simulate(built(default_sc, actuators=wide))
    assert run.saturated_s == 0.0
    np.testing.assert_array_equal(run.states, rates[1000.0].states)


# --------------------------------------------------------------------------- bad tables


@pytest.mark.parametrize("changes, field, words", [
    ({"implementation": None, "measurement": NOISE}, "measurement", "needs an [implementation]"),
    ({"implementation": None, "actuators": LIMITS}, "actuators", "needs an [implementation]"),
    ({"implementation": {"rate_hz": 2.0}}, "implementation.rate_hz", "twice the loop bandwidth"),
    ({"implementation": {"rate_hz": -1.0}}, "implementation.rate_hz", "> 0"),
    # 1e9 Hz over 10 s would be 1e10 periods and a 320 GB noise table: refused before the run.
    ({"implementation": {"rate_hz": 1e9}}, "implementation.rate_hz", "rate_hz * t_final <= 1e+07"),
    ({"measurement": {**NOISE, "delay": 0.0015}}, "measurement.delay", "whole number of sample periods"),
    ({"measurement": {**NOISE, "std": [1e-3, -1e-3, 0.0, 0.0]}}, "measurement.std", ">= 0"),
    ({"measurement": {**NOISE, "sigma": 1.0}}, "measurement.sigma", "unknown key"),
    ({"measurement": {"std": [0.0] * 4, "bias": [0.0] * 4, "delay": 0.0}}, "measurement.seed", "missing key"),
    ({"actuators": {**LIMITS, "thrust_max": [5.0, 5.0, 3.0, 3.0]}}, "actuators.thrust_max", "cannot hold the system up"),
    ({"actuators": {**LIMITS, "thrust_min": [13.0, 0.0, -3.0, -3.0]}}, "actuators.thrust_max", "thrust_max > thrust_min"),
])
def test_bad_tables_name_the_field(default_sc, changes, field, words):
    data = to_dict(default_sc)
    data["implementation"] = {"rate_hz": 1000.0}
    for key, value in changes.items():
        data[key] = value
    with pytest.raises(ConfigError) as info:
        from_dict(data)
    assert info.value.field == field and words in str(info.value)


def test_the_reference_modes_stay_continuous(default_sc):
    """state and nominal read true states: the tables of the loop as built do not apply."""
    sc = built(default_sc, measurement=NOISE, actuators=LIMITS, **{"simulation.t_final": 2.0})
    plain = default_sc.replace(**{"simulation.t_final": 2.0})
    for mode in ("nominal", "state"):
        a, b = simulate(sc, mode=mode), simulate(plain, mode=mode)
        assert a.integrator == "dopri5" and a.saturated_s is None
        np.testing.assert_array_equal(a.states, b.states)
