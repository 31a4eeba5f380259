"""The eps-scaled command filter's certificate (lrctl.stability.fast_filter), on the default
scenario flown with ``carrier = "filter"``, ``carrier_bandwidth_ratio = 2``.

What it claims, held against the simulator at the certified eps* and below: the slow state
stays in the certificate's Omega (Omega_e and Omega_b in the filter's coordinates
``b = (beta - beta_f, beta_dot - beta_f')``), ``|beta_f - beta^c|`` stays under the lag
bound, and the platform observer's errors under their a-priori bounds. And what it is: no
caveat, no sampled constant, the cascade coupling at the fast rate in its terms.
"""

import numpy as np
import pytest

from fast_filter_checks import held
from lrctl.scenario import default_scenario
from lrctl.stability.fast_filter import FAST_FILTER_SPLITS, filter_lag_bound

RATIO = 2.0
SCENARIO = default_scenario().replace(**{"observer.carrier": "filter",
                                         "observer.carrier_bandwidth_ratio": RATIO})


@pytest.fixture(scope="module")
def cert(verified):
    return verified(SCENARIO)


def test_the_certificate_covers_the_loop_as_built(cert):
    lmi = cert.plant.lmi
    assert lmi.feasible and 0.0 < cert.eps_star.lmi < SCENARIO.observer.eps
    assert cert.caveats == () and cert.sampled_in_verdict == ()
    assert [c.name for c in cert.failed] == ["eps <= certified eps* (LMI)"]
    rate_terms = [t for t in cert.plant.terms if t.enters == "fast_rate"]
    assert [t.label for t in rate_terms] == ["nu_1", "nu_2", "nu_3", "nu_coriolis"]
    assert {t.label for t in cert.plant.excluded}.isdisjoint({"varsigma_beta_rate", "beta_measurement"})
    second = next(c for c in cert.constants if c.name == "beta_c_ddot_sup")
    assert "varsigma_beta" not in second.how and "do not use it" in second.how
    lag = cert.tight.carrier_lag
    assert lag.holds and lag.eps_bar == cert.eps_star.lmi and lag.ratio == RATIO
    assert lag.total == pytest.approx(lag.initial + lag.lag + lag.nu)
    assert lag.room in [pytest.approx((1 - s) * SCENARIO.certificate.delta) for s in FAST_FILTER_SPLITS]


def test_the_lag_bound_grows_with_eps(cert):
    """Each part is nondecreasing in eps_bar, so holding at eps* covers (0, eps*]."""
    system, lag = cert.plant.system, cert.tight.carrier_lag
    from lrctl.stability.carrier_constants import filter_constants

    consts = filter_constants(SCENARIO, cert.tight)
    values = [filter_lag_bound(system, consts, RATIO, lag.room, e) for e in
              np.geomspace(1e-3, 1.0, 5) * lag.eps_bar]
    for a, b in zip(values, values[1:]):
        assert a.total <= b.total and np.all(a.eta <= b.eta)
    assert values[-1].total == pytest.approx(lag.total, rel=1e-12)


def test_the_tight_thrust_bounds_hold_a_dense_sample(cert):
    """The filter's inf u1^c and sup u1^c (lrctl.intervals.proven_thrust_floor / _sup on the
    certificate's domain): the floor below, the sup above every u1^c of a dense sample of that
    domain drawn by lrctl.stability's own sampler (the simulator's allocation, independently
    of lrctl.intervals); the floor at least the loose bound of proven_bounds and within its
    5 % tolerance of its own lowest point, the sup below the loose one; the filter's constants
    use the floor, and ell at the sup when it is below the domain's ell."""
    from lrctl.intervals import FLOOR_TIGHT_RTOL, proven_thrust_floor, proven_thrust_sup
    from lrctl.stability.carrier_constants import filter_constants
    from lrctl.stability.domain import DomainSampler, evaluate_domain, lipschitz_from_thrust

    om = cert.tight.omega
    m = proven_thrust_floor(SCENARIO, om.rule.P, om.c_e, om.delta)
    top = proven_thrust_sup(SCENARIO, om.rule.P, om.c_e, om.delta)
    floor, lowest = -m.upper, -m.lower
    dense = evaluate_domain(DomainSampler(SCENARIO, om.rule.P, samples=20_000, seed=3)(om.c_e, om.delta), SCENARIO)
    assert 0.0 < floor <= lowest <= dense.u1_inf * (1 + 1e-12)
    assert m.converged and lowest <= (1 + FLOOR_TIGHT_RTOL) * floor * (1 + 1e-12)
    assert top.lower <= top.upper and dense.u1_sup <= top.upper * (1 + 1e-12)
    loose = cert.tight.domain.proven
    assert loose.u1_inf.value < floor and top.upper < loose.u1_sup.value
    consts = filter_constants(SCENARIO, cert.tight)
    assert consts.u1_inf == floor
    ell = lipschitz_from_thrust(top.upper, SCENARIO, direction=True)
    assert consts.lipschitz == min(ell, cert.tight.plant.bounds.lipschitz) < cert.tight.plant.bounds.lipschitz


@pytest.mark.parametrize("fraction", [1.0, 0.5])
def test_the_loop_stays_where_the_certificate_says(cert, fraction):
    margins = held(SCENARIO, cert.plant, cert.tight.carrier_lag, fraction * cert.eps_star.lmi)
    # The observer's errors reach their bounds (a slow sinusoidal sigma' is nearly the
    # constant input that attains an L1 bound): the slack is the integrator's rtol.
    if fraction == 1.0:
        assert margins.platform > 0.99


def test_unused_room_goes_to_omega_b():
    """A lag bound using less than half its room frees the rest for Omega_b (one more split,
    keeping twice the bound for |zeta1|); one using more leaves the split alone."""
    from lrctl.stability.fast_filter import FilterLagBound, _unused_room_split

    def lag(total, room):
        return FilterLagBound(eps_bar=1e-3, ratio=RATIO, initial=0.0, lag=total, nu=0.0, room=room,
                              eta=np.zeros(9))

    assert _unused_room_split(lag(0.02, 0.0875), 0.1) == pytest.approx(0.6)
    assert _unused_room_split(lag(0.05, 0.0875), 0.1) is None
