"""Model mismatch: ``[true_plant]`` changes the plant the loop integrates, not its model.

Checks: without the table, or with every mismatched field equal to ``[plant]``, every loop
(ehgo continuous and sampled-data, state, nominal) is bit-identical to the plain scenario;
the compiled loops' plant derivative is the plant model (tests/test_model.py derives it
from the Euler-Lagrange equations with sympy) evaluated with the true parameters, while the
controller and the observer keep the nominal ones (a known answer: with I_Q mismatched the
true beta_ddot is u2 / I_Q_true, the observer's model u2 / I_Q); a mass mismatch enters the
platform as a lumped disturbance, which the EHGO absorbs: the post-settle error keeps its
O(eps) slope, while the state-feedback loop, which knows the external disturbance but not
the model error, does not shrink with eps; strict loading.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import lrctl
from lrctl.closed_loop import StateFeedback, ehgo_args, ehgo_closed_loop, initial_state
from lrctl.exceptions import ConfigError
from lrctl.model import forward_dynamics
from lrctl.reference import disturbance_derivatives
from lrctl.sampled import simulate_sampled
from lrctl.scenario import default_scenario, dumps, from_dict, loads, to_dict
from lrctl.simulation import simulate

from conftest import run_lrctl

MASS_MISMATCH = {"true_plant.m_P": 0.36, "true_plant.m_Q": 1.8}  # +20 % on both masses


@pytest.fixture(scope="module")
def sc():
    return default_scenario().with_(t_final=2.0, settle_time=1.0)


def sampled(sc, rate=1000.0):
    data = to_dict(sc)
    data["implementation"] = {"rate_hz": rate}
    return from_dict(data)


def plant_equal_to_model(sc):
    """A ``[true_plant]`` that names every field with the model's own value."""
    return sc.replace(**{f"true_plant.{k}": v for k, v in to_dict(sc.plant).items()})


# --------------------------------------------------------------------------- zero mismatch


@pytest.mark.parametrize("mode", ["ehgo", "sampled", "state", "nominal"])
def test_a_true_plant_equal_to_the_model_is_bit_identical(sc, mode):
    base = sampled(sc) if mode == "sampled" else sc.with_(mode=mode)
    same = plant_equal_to_model(base)
    assert same.true_plant is not None and same.digest() != base.digest()
    a, b = simulate(base), simulate(same)
    assert a.ok and b.ok
    assert np.array_equal(a.states, b.states)
    if a.estimates is not None:
        assert np.array_equal(a.estimates, b.estimates)
    for name in ("u1", "u2", "u3", "V_e"):
        assert np.array_equal(a.series[name], b.series[name]), name


def test_no_table_keeps_the_text_the_digest_and_the_plant(sc):
    assert sc.true_plant is None and sc.actual_plant is sc.plant
    assert "true_plant" not in dumps(default_scenario())
    np.testing.assert_array_equal(ehgo_args(sc).p_true, ehgo_args(sc).p)


# --------------------------------------------------------------------------- which parameters


def random_states(sc, n=5, seed=3):
    rng = np.random.default_rng(seed)
    x0 = initial_state(sc, "ehgo")
    return [(float(rng.uniform(0, 2)), x0 + rng.normal(0, 0.05, x0.size)) for _ in range(n)]


@pytest.mark.parametrize("mismatch", [MASS_MISMATCH, {"true_plant.L": 1.2, "true_plant.I_P": 0.013},
                                      {"true_plant.I_Q": 0.04, "true_plant.g": 9.7}])
def test_the_ehgo_plant_derivative_is_the_model_with_the_true_parameters(sc, mismatch):
    true = sc.replace(**mismatch)
    p_true, p = true.actual_plant.as_array(), sc.plant.as_array()
    assert not np.array_equal(p_true, p)
    args, nominal_args = ehgo_args(true), ehgo_args(sc)
    for t, x in random_states(sc):
        dx, dx_nominal = np.empty(20), np.empty(20)
        u1, u2, u3, _ = ehgo_closed_loop(t, x, args, dx)
        assert (u1, u2, u3) == ehgo_closed_loop(t, x, nominal_args, dx_nominal)[:3]  # the model's controller
        sigma = disturbance_derivatives(t, true.disturbance.as_array(), 0)[0]
        np.testing.assert_allclose(dx[:8], forward_dynamics(x[:8], (u1, u2, u3), p_true, sigma), rtol=1e-12, atol=1e-12)
        assert not np.allclose(dx[:8], forward_dynamics(x[:8], (u1, u2, u3), p, sigma), rtol=1e-9, atol=0)
        # The observer keeps the model: its raw derivative is the matched loop's (up to the
        # rounding of the map from the scaled error coordinates, which passes through q1_ddot).
        np.testing.assert_allclose(dx[8:], dx_nominal[8:], rtol=1e-9, atol=1e-9)


def test_carrier_inertia_known_answer(sc):
    """beta_ddot = u2 / I_Q_true + sigma_beta; the observer's beta channel predicts u2 / I_Q."""
    true = sc.replace(**{"true_plant.I_Q": 0.045})
    args = ehgo_args(true)
    g1, g2 = args.rho[0] / args.eps, args.rho[1] / args.eps ** 2
    for t, x in random_states(sc):
        dx = np.empty(20)
        u2, beta_c = ehgo_closed_loop(t, x, args, dx)[1::2]
        sigma_beta = disturbance_derivatives(t, true.disturbance.as_array(), 0)[0, 3]
        assert math.isclose(dx[7], u2 / 0.045 + sigma_beta, rel_tol=1e-13, abs_tol=1e-13)
        yb = (x[6] - beta_c) - x[17]
        assert math.isclose(dx[18], u2 / 0.03 + x[19] + g2 * yb, rel_tol=1e-13, abs_tol=1e-9)
        assert math.isclose(dx[17], x[18] + g1 * yb, rel_tol=1e-13, abs_tol=1e-9)


@pytest.mark.parametrize("known", [True, False])
def test_state_feedback_loops_integrate_the_true_plant_under_the_model_law(sc, known):
    true = sc.replace(**MASS_MISMATCH, **{"true_plant.I_Q": 0.04})
    loop, model_loop = StateFeedback(true, disturbance_known=known), StateFeedback(sc, disturbance_known=known)
    for t, x in random_states(sc):
        dx = np.empty(8)
        u1, u2, u3, _ = loop.closed_loop(t, x[:8], dx)
        qd, sig = loop.signals(t)
        # The law (6) is the model's: the same command as the loop without mismatch at this state.
        assert np.allclose((u1, u3), model_loop.command(qd, model_loop.model(sig), x[0:3], x[3:6], order=0)[:2],
                           rtol=1e-13, atol=0)
        np.testing.assert_allclose(dx, forward_dynamics(x[:8], (u1, u2, u3), true.actual_plant.as_array(), sig[0]),
                                   rtol=1e-12, atol=1e-12)


def test_the_sampled_loop_integrates_the_true_plant(sc):
    true = sampled(sc.replace(**MASS_MISMATCH, **{"true_plant.L": 1.1}))
    run = simulate_sampled(true, ehgo_args(true), initial_state(true, "ehgo"))
    matched = simulate_sampled(sampled(sc), ehgo_args(sc), initial_state(sc, "ehgo"))
    assert run.ok and matched.ok
    p_true, terms = true.actual_plant.as_array(), true.disturbance.as_array()
    for i in range(0, run.t.size, max(1, run.t.size // 7)):
        sigma = disturbance_derivatives(run.t[i], terms, 0)[0]
        # The logged q2' is the plant's own acceleration under the held controls.
        np.testing.assert_allclose(run.acc[i], forward_dynamics(run.x[i, :8], run.u[i, :3], p_true, sigma)[3:6],
                                   rtol=1e-12, atol=1e-12)
    assert not np.array_equal(run.x, matched.x)


# --------------------------------------------------------------------------- robustness


@pytest.fixture(scope="module")
def eps_errors():
    """Post-settle max(|x - x^d|, |y - y^d|) of the default scenario under a +20 % mass
    mismatch, at eps = 0.01 and 0.005, for the ehgo and the state-feedback loop."""
    base = default_scenario().replace(**MASS_MISMATCH)
    out = {}
    for mode in ("ehgo", "state"):
        for eps in (0.01, 0.005):
            run = simulate(base, mode=mode, eps=eps)
            assert run.ok, run.message
            out[mode, eps] = max(run.errors[c].max_after_settle for c in ("x", "y"))
    return out


def test_a_mass_mismatch_is_absorbed_with_error_of_order_eps(eps_errors):
    # The mismatch is part of the lumped disturbance the EHGO estimates: halving eps halves
    # the error (log2 of the ratio is the order, 1 within 0.15), as without mismatch.
    order = math.log2(eps_errors["ehgo", 0.01] / eps_errors["ehgo", 0.005])
    assert abs(order - 1.0) < 0.15, order
    tol = default_scenario().simulation.position_tolerance
    assert eps_errors["ehgo", 0.01] < tol


def test_state_feedback_does_not_absorb_the_model_error(eps_errors):
    # The state loop has no observer: eps does not enter, and its error (the model error it
    # does not cancel) stays above the ehgo loop's at either eps.
    assert eps_errors["state", 0.01] == eps_errors["state", 0.005]
    assert eps_errors["state", 0.01] > eps_errors["ehgo", 0.01] > eps_errors["ehgo", 0.005]


# --------------------------------------------------------------------------- loading


def test_loads_from_toml_and_round_trips(sc):
    text = dumps(sc) + "\n[true_plant]\nm_P = 0.36\n"
    loaded = loads(text)
    assert loaded.true_plant.m_P == 0.36 and loaded.true_plant.m_Q is None
    assert loaded.actual_plant.m_P == 0.36 and loaded.actual_plant.m_Q == sc.plant.m_Q
    assert loaded.plant == sc.plant
    assert loads(dumps(loaded)) == loaded


@pytest.mark.parametrize("table, message", [
    ("", "true_plant: is empty; allowed: at least one of m_Q, m_P, L, I_Q, I_P, g"),
    ("mass = 1.0", "true_plant.mass: unknown key"),
    ("m_P = -0.3", "true_plant.m_P: -0.3 is not allowed; must be a finite number > 0 kg"),
    ("m_P = 1e5", "true_plant.m_P: 100000.0 is outside the range lrctl is tested on"),
    ('L = "long"', "true_plant.L: 'long' has the wrong type; expected a number [m]"),
    ("g = nan", "true_plant.g: nan is not allowed"),
])
def test_bad_true_plant_tables_name_the_field(sc, table, message):
    with pytest.raises(ConfigError) as err:
        loads(dumps(sc) + f"\n[true_plant]\n{table}\n")
    assert str(err.value).startswith(message), str(err.value)


def test_rotor_limits_are_checked_against_the_true_plant(sc):
    data = to_dict(sc.replace(**{"true_plant.m_Q": 3.0}))
    data["implementation"] = {"rate_hz": 1000.0}
    data["actuators"] = {"carrier_arm": 0.2, "thrust_min": [0.0] * 4, "thrust_max": [12.0, 12.0, 3.0, 3.0]}
    with pytest.raises(ConfigError, match=r"actuators.thrust_max: .*cannot hold the system up; allowed: their sum > "
                                          r"\(m_P \+ m_Q\) g = 32.37 N"):
        from_dict(data)


def test_cli_exits_2_with_one_line(tmp_path, sc):
    path = tmp_path / "bad.toml"
    path.write_text(dumps(sc) + "\n[true_plant]\nI_Q = 0.0\n")
    proc = run_lrctl("simulate", path, "--json")
    assert proc.returncode == 2
    assert proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "true_plant.I_Q: 0.0 is not allowed" in lines[0], proc.stderr


def test_python_api_sees_the_table():
    assert lrctl.default_scenario().replace(**{"true_plant.g": 9.7}).actual_plant.g == 9.7


def test_the_report_lists_the_true_plant_apart_from_the_model():
    from lrctl.reporting.build import parameter_groups

    groups = {g["title"]: g["rows"] for g in parameter_groups(default_scenario().replace(**{"true_plant.m_P": 0.4}))}
    (row,) = groups["The real plant, where it differs from the model"]
    assert (row["path"], row["value"], row["source"]) == ("true_plant.m_P", 0.4, "scenario")
    assert {r["path"]: r["value"] for r in groups["Plant"]}["plant.m_P"] == 0.3
