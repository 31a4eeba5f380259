"""The loop at rest and its linearization (lrctl.rest_point), held against the simulator.

The Jacobian's eigenvalues are a numerical linearization; what makes them trustworthy here is
that a simulation of the full nonlinear loop, started next to the rest point, grows or decays
at the rate its largest real part predicts.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from lrctl.closed_loop import ehgo_args, ehgo_integrated_loop
from lrctl.rest_point import max_real, rest_limit, rest_point
from lrctl.scenario import default_scenario, load
from lrctl.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]
CERTIFIABLE = load(ROOT / "analysis" / "certifiable.toml")


def _residual(scenario, rest, eps):
    dx = np.zeros(len(rest.state))
    ehgo_integrated_loop(rest.t, np.array(rest.state), ehgo_args(scenario.replace(**{"observer.eps": eps})), dx)
    return float(np.max(np.abs(dx)))


@pytest.fixture(scope="module")
def certifiable_rest():
    return rest_limit(CERTIFIABLE, eps_lo=1e-3, eps_hi=2.0)


def test_the_rest_point_is_an_equilibrium_at_every_eps(certifiable_rest):
    """At the target, at rest, in the integrated coordinates: a root of the right-hand side
    at the eps it was solved at and, since nothing there depends on eps, at every other."""
    rest = certifiable_rest
    assert rest.applies and rest.t == 10.0
    assert np.allclose(rest.state[0:3], [0.0, 0.0, 0.0], atol=1e-12)
    for eps in (0.002, 0.05, 0.3, 1.0):
        assert _residual(CERTIFIABLE, rest, eps) < 1e-9


def test_a_constant_disturbance_is_estimated_at_rest():
    """Known answer: at rest the platform observer's extended state equals the constant
    lumped term, ``amplitude sin(phase) + offset`` (omega = 0), and the pose is the target."""
    sc = CERTIFIABLE.replace(**{"disturbance.x": [{"amplitude": 0.5, "omega": 0.0, "phase": 1.0, "offset": 0.3}]})
    rest = rest_point(sc)
    assert rest.applies
    assert rest.state[14] == pytest.approx(0.5 * math.sin(1.0) + 0.3, rel=1e-9)
    assert np.allclose(rest.state[0:3], 0.0, atol=1e-9)


def test_a_time_varying_disturbance_has_no_rest_point():
    rest = rest_point(default_scenario())
    assert not rest.applies and rest.eps_limit is None
    assert "disturbance varies in time" in rest.reason and "omega = 2 rad/s" in rest.reason


def test_the_limit_is_where_the_largest_real_part_crosses_zero(certifiable_rest):
    limit = certifiable_rest.eps_limit
    assert 0.2 < limit < 0.3
    assert max_real(CERTIFIABLE, certifiable_rest, limit * (1 - 3e-4)) < 0.0
    assert max_real(CERTIFIABLE, certifiable_rest, limit * (1 + 3e-4)) >= 0.0
    assert "loses Hurwitz-ness" in certifiable_rest.reason


def test_the_filter_design_rests_on_its_command():
    """The eps-scaled filter's two states are part of the equilibrium (beta_f = beta^c = beta
    at rest) and the limit is the loop's own."""
    sc = CERTIFIABLE.replace(**{"observer.carrier": "filter", "observer.carrier_bandwidth_ratio": 2.0})
    rest = rest_limit(sc, eps_lo=1e-3, eps_hi=2.0)
    assert rest.applies and len(rest.state) == 22
    assert rest.state[20] == pytest.approx(rest.state[6], abs=1e-12) and rest.state[21] == pytest.approx(0.0, abs=1e-12)
    assert _residual(sc, rest, 0.3) < 1e-9
    assert rest.eps_limit is not None and max_real(sc, rest, 0.5 * rest.eps_limit) < 0.0


@pytest.mark.parametrize("eps", [0.2, 0.3])
def test_the_simulated_loop_grows_at_the_predicted_rate(certifiable_rest, eps):
    """A still reference at the rest pose, a 1e-4 rad error in beta, 60 s of the nonlinear
    ehgo loop: the slope of log |q1 - q^d| + |beta - beta(rest)| over the last 30 s is the
    Jacobian's largest real part, to 3 % (measured: 0.4 % and 0.6 %; about -0.224 1/s at 0.2: it decays; +0.094 1/s at
    0.3: it grows, although a 10 s run of the manoeuvre stays in Omega up to 0.488)."""
    predicted = max_real(CERTIFIABLE, certifiable_rest, eps)
    still = CERTIFIABLE.replace(**{
        "reference.segments": [{"target": [0.0, 0.0, 0.0], "duration": 60.0}],
        "simulation.t_final": 60.0, "simulation.initial_state.beta": 1e-4,
        "simulation.rtol": 1e-9, "simulation.atol": 1e-12})
    run = simulate(still, mode="ehgo", eps=eps)
    assert run.ok, run.message
    s = run.series
    size = np.abs(s["x"]) + np.abs(s["y"]) + np.abs(s["alpha"]) + np.abs(s["beta"] - certifiable_rest.state[6])
    late = run.t >= 30.0
    # the envelope: the running maximum over each oscillation, one point per 5 s window
    edges = np.arange(30.0, 60.0 + 1e-9, 5.0)
    peaks = [np.max(size[(run.t >= a) & (run.t < b)]) for a, b in zip(edges, edges[1:])]
    slope = np.polyfit(0.5 * (edges[1:] + edges[:-1]), np.log(peaks), 1)[0]
    assert np.all(np.isfinite(size[late]))
    assert slope == pytest.approx(predicted, rel=0.03)
