"""Soundness of the eps-scaled command filter's certificate (``observer.carrier = "filter"``,
``carrier_bandwidth_ratio = c``, docs/theory.md §11) beyond the default scenario
(tests/test_fast_filter.py): on hypothesis-perturbed scenarios
(analysis/certifiable.toml flown with the filter: tests/test_fast_filter_certifiable.py).

Each certified eps* is held against the simulator at eps* and below it
(:func:`fast_filter_checks.held`: e in Omega_e, b in Omega_b, ``|beta_f - beta^c|`` under the
lag bound, the platform observers' errors under their a-priori bounds), and against the
empirical eps* (``verify --empirical``: the exit from Omega, on the scenario's eps grid and
bisected, held to the same Omega): certified <= empirical. The runs cost little (a fraction of a second each), the certificates
do.

A draw scales the default's masses, inertias, L and gains (x0.8-1.2) and draws what the
filter's own argument depends on: c, the observer's poles (the platform errors' a-priori
bounds, the fast subsystem) and the initial attitude (the filter's initial lag
``|beta(0) - beta^c(0)|``). Off the default a verdict may use a sampled constant (a thicker
domain can leave an interval bound undecided: sup |beta^c| with everything x0.8) or fail
another check (saturation of e1 there); the certificate says so, and its eps* is held to
the simulator all the same.

Cost: each draw is a full verify with its own interval bounds (a new plant is a new cache
key, ``lrctl.intervals.cache``): 100 s of one core for the two draws and the example with
an empty cache (load 1.2-1.9), so 2 draws by default;
``LRCTL_FILTER_SOUNDNESS_EXAMPLES=N`` draws N.
"""

import os

import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_fast_filter import SCENARIO
from test_stability_soundness import scale

from fast_filter_checks import held
from lrctl.stability.certificate import verify
from lrctl.stability.plant_eps import LMI_TOL

EXAMPLES = int(os.environ.get("LRCTL_FILTER_SOUNDNESS_EXAMPLES", "2"))
#: The check of :func:`lrctl.stability.certificate.verify` that fails when eps* is 0.
EPS_CHECK = "eps <= certified eps* (LMI)"
#: The one caveat a filter certificate may carry: a sampled constant in its verdict.
SAMPLED = "sampled constants are used as bounds"

#: The initial attitude [rad]: on the command or off it by up to 5 mrad.
initial_attitude = st.one_of(st.just(0.0), st.floats(-0.005, 0.005))
#: The factors on the plant and the gains (those of the draws run by hand before this test).
plant_factors = st.fixed_dictionaries({k: st.floats(0.8, 1.2) for k in ("m_Q", "m_P", "L", "I_Q", "I_P", "k12", "k34")})


def perturbed(*, ratio, pole, beta0, factors):
    """SCENARIO (the default with the filter) with ``c = ratio``, the observer's poles
    ``-pole`` (a triple pole), ``beta(0) = beta0`` and the plant and gain ``factors``."""
    p, g = SCENARIO.plant, SCENARIO.gains
    f = {k: 1.0 for k in ("m_Q", "m_P", "L", "I_Q", "I_P", "k12", "k34")} | factors
    return SCENARIO.replace(**{
        "observer.carrier_bandwidth_ratio": ratio, "observer.poles": [-pole] * 3,
        "simulation.initial_state.beta": beta0,
        "plant.m_Q": p.m_Q * f["m_Q"], "plant.m_P": p.m_P * f["m_P"], "plant.L": p.L * f["L"],
        "plant.I_Q": p.I_Q * f["I_Q"], "plant.I_P": p.I_P * f["I_P"],
        "gains.k1": g.k1 * f["k12"], "gains.k2": g.k2 * f["k12"],
        "gains.k3": g.k3 * f["k34"], "gains.k4": g.k4 * f["k34"]})


def sound(scenario) -> dict:
    """verify ``scenario`` and hold its certificate against the simulator: at eps* and eps*/2
    when certified, else check that the verdict says so and why."""
    cert = verify(scenario, empirical=True)
    es, lag, empirical = cert.eps_star, cert.tight.carrier_lag, cert.empirical.eps_star
    # verify --empirical holds the runs to the certificate's own Omega (Omega_b of b = (beta -
    # beta_f, beta_dot - beta_f'), |beta_f - beta^c| within the filter's room): certified <=
    # empirical also where the filter starts off the command.
    assert empirical is None or es.lmi < empirical, (es.lmi, empirical)
    assert [f.label for f in cert.empirical.held] == ["Omega_e", "Omega_beta", "filter_room"]
    assert es.khalil <= es.lmi * (1 + LMI_TOL)
    # No caveat says the loop is outside the certificate; a sampled constant in the verdict
    # is said (module docstring).
    assert [c.name for c in cert.caveats] == [SAMPLED] * bool(cert.sampled_in_verdict)
    assert lag.eps_bar == es.lmi or es.lmi == 0.0
    found = {"sampled": cert.sampled_in_verdict, "failed": [c.name for c in cert.failed], "lag": lag,
             "empirical": empirical}
    if es.lmi == 0.0:
        # Not certified: the verdict fails on eps*, and the reason names what binds.
        assert EPS_CHECK in [c.name for c in cert.failed]
        reason = cert.plant.lmi.reason
        if "lag bound" in reason:
            assert not lag.holds and f"{lag.total:.4g}" in reason
        else:
            assert lag.holds and reason
        return found | {"eps_star": 0.0, "reason": reason}
    assert lag.holds
    margins = [held(scenario, cert.plant, lag, f * es.lmi) for f in (1.0, 0.5)]
    return found | {"eps_star": es.lmi, "margins": margins}


@pytest.mark.slow
def test_perturbed_filter_is_sound():
    outcomes = []

    @settings(max_examples=EXAMPLES, deadline=None, database=None, derandomize=True,
              suppress_health_check=[HealthCheck.too_slow])
    @given(ratio=st.floats(1.0, 4.0), pole=scale, beta0=initial_attitude, factors=plant_factors)
    # An initial attitude 0.3 rad off the command leaves the lag bound no room at any eps: not
    # certified, and the reason says so (the search stops before the LMI, so it costs little).
    @example(ratio=2.0, pole=1.0, beta0=0.3, factors={})
    # A filter that starts 3.9 mrad off the command: held to the paper's Omega_beta of beta~ (schema
    # 9) the runs left it at eps = 0.00125, below the certified 2.12e-3; held to the certificate's
    # Omega_b the empirical value lies above it.
    @example(ratio=1.0, pole=1.3, beta0=0.0039, factors={})
    def draw(ratio, pole, beta0, factors):
        draws = dict(ratio=ratio, pole=pole, beta0=beta0, factors=factors)
        outcomes.append((draws, sound(perturbed(**draws))))

    draw()
    for draws, outcome in outcomes:
        print(draws, outcome)
    assert any(o["eps_star"] > 0.0 for _, o in outcomes), outcomes
    assert "lag bound" in next(o["reason"] for d, o in outcomes if d["beta0"] == 0.3)
