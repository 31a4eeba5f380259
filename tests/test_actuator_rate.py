"""Rotor rate limits: ``actuators.thrust_rate_max`` (optional, per rotor, N/s).

Checks: absent, or so loose that it never acts, the run is bit-identical to the same rotor
limits without it; with a tight limit the applied rotor forces (recovered from the logged
u1, u2, u3 through the allocation) never change by more than ``thrust_rate_max / rate_hz``
from one sample to the next and stay inside the thrust limits (a sampled check of the
claimed bound), the time reported rate limited is the count of flagged samples times the
period, and the limit changes the run; strict loading; the sweep table's column.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lrctl.exceptions import ConfigError
from lrctl.output import summary
from lrctl.scenario import default_scenario, dumps, from_dict, loads, to_dict
from lrctl.simulation import simulate

RATE = 1000.0
ARM = 0.2
LIMITS = {"carrier_arm": ARM, "thrust_min": [0.0, 0.0, -3.0, -3.0], "thrust_max": [12.0, 12.0, 3.0, 3.0]}


def built(rates=None, *, t_final=3.0):
    data = to_dict(default_scenario().with_(t_final=t_final, settle_time=2.0))
    data["simulation"]["output_dt"] = 1.0 / RATE  # log every sample
    data["implementation"] = {"rate_hz": RATE}
    data["actuators"] = dict(LIMITS, **({} if rates is None else {"thrust_rate_max": rates}))
    return from_dict(data)


def rotor_forces(run):
    """``(n, 4)`` rotor forces of the applied controls: the allocation inverted."""
    u1, u2, u3 = run.series["u1"], run.series["u2"], run.series["u3"]
    return np.column_stack([0.5 * u1 - 0.5 * u2 / ARM, 0.5 * u1 + 0.5 * u2 / ARM, 0.5 * u3, 0.5 * u3])


@pytest.fixture(scope="module")
def plain():
    return simulate(built())


def fastest_rates(run):
    """Each rotor's largest |force step| between samples in ``run``, per second [N/s]."""
    return np.abs(np.diff(rotor_forces(run), axis=0)).max(axis=0) * RATE


@pytest.fixture(scope="module")
def limit(plain):
    """Half of the fastest force rate each rotor uses without a rate limit: a limit that
    must act."""
    return [float(v) for v in 0.5 * fastest_rates(plain)]


@pytest.fixture(scope="module")
def tight(limit):
    return simulate(built(limit))


def test_absent_or_inactive_is_bit_identical(plain):
    loose = simulate(built([1e12] * 4))
    assert plain.ok and loose.ok
    assert np.array_equal(plain.states, loose.states) and np.array_equal(plain.estimates, loose.estimates)
    assert loose.rate_limited_s == 0.0 and not loose.series["rate_limited"].any()
    assert plain.rate_limited_s is None and "rate_limited" not in plain.series
    assert "rate_limited_s" not in summary(plain) and summary(loose)["rate_limited_s"] == 0.0


def test_applied_forces_respect_the_rate_and_thrust_limits(tight, limit):
    assert tight.ok, tight.message
    f = rotor_forces(tight)
    step = np.abs(np.diff(f, axis=0))
    bound = np.array(limit) / RATE
    # Rounding: the forces are recovered from u1, u2, u3 (sums and differences of them).
    assert np.all(step <= bound * (1 + 1e-9) + 1e-12), step.max(axis=0)
    lo, hi = np.array(LIMITS["thrust_min"]), np.array(LIMITS["thrust_max"])
    assert np.all(f >= lo - 1e-12) and np.all(f <= hi + 1e-12)
    # The limit is active somewhere (the test is not vacuous) and some steps sit on it.
    assert np.isclose(step, bound, rtol=1e-9, atol=0).any()


def test_time_rate_limited_is_the_flagged_samples(tight):
    flags = tight.series["rate_limited"]
    assert set(np.unique(flags)) <= {0.0, 1.0}
    # Every control period but the last logged sample's counts.
    assert tight.rate_limited_s == pytest.approx(flags[:-1].sum() / RATE, abs=1e-12)
    assert 0 < tight.rate_limited_s < 3.0
    assert summary(tight)["rate_limited_s"] == tight.rate_limited_s


def test_a_rate_limit_changes_the_run(plain, tight, limit):
    assert not np.array_equal(plain.states, tight.states)
    assert np.all(fastest_rates(tight) <= np.array(limit) * (1 + 1e-9))
    assert plain.rate_limited_s is None and tight.saturated_s == plain.saturated_s == 0.0


def test_loads_and_round_trips():
    sc = built([5.0, 5.0, 0.5, 0.5])
    assert sc.actuators.thrust_rate_max == (5.0, 5.0, 0.5, 0.5)
    assert loads(dumps(sc)) == sc
    assert "thrust_rate_max" not in dumps(built())
    assert math.isinf(built().actuators.as_array()[-1])


@pytest.mark.parametrize("rates, message", [
    ([20.0, 20.0, 0.0, 20.0], "actuators.thrust_rate_max: 0.0 is not allowed; must be a finite number > 0 N/s"),
    ([20.0, -1.0, 20.0, 20.0], "actuators.thrust_rate_max: -1.0 is not allowed"),
    ([20.0, 20.0, 20.0], "actuators.thrust_rate_max: [20.0, 20.0, 20.0] has 3 entries; expected a list of 4"),
    ([20.0, 20.0, 20.0, math.inf], "actuators.thrust_rate_max: inf is not allowed"),
])
def test_bad_rate_limits_name_the_field(rates, message):
    with pytest.raises(ConfigError) as err:
        built(rates)
    assert str(err.value).startswith(message), str(err.value)


def test_the_sweep_row_reports_it(tight, limit):
    from lrctl.sweeping import run_one

    row = run_one(dumps(built(limit)), False)
    assert row["rate_limited_s"] == tight.rate_limited_s and row["saturated_s"] == tight.saturated_s
    assert math.isnan(run_one(dumps(built()), False)["rate_limited_s"])
