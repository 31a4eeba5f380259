"""Omega in the loop's logged coordinates (lrctl.held_set, carrier_design.held_set).

Each coordinate is re-derived here from the run's states (and, for beta^c', by differencing
the logged beta^c), each factor's level and weight from the certificate it came from.
"""

import numpy as np
import pytest
from test_fast_filter import SCENARIO as FILTER_SCENARIO

from lrctl.held_set import HeldFactor, coordinates, factor_values, inside_samples, used
from lrctl.reference import ReferenceTrajectory
from lrctl.simulation import simulate


@pytest.fixture(scope="module")
def filter_cert(verified):
    return verified(FILTER_SCENARIO)


@pytest.fixture(scope="module")
def filter_run():
    return simulate(FILTER_SCENARIO, mode="ehgo")


def _e(run) -> np.ndarray:
    qd = ReferenceTrajectory(run.scenario.reference)(run.t)
    s = run.series
    return np.column_stack([s[k] - qd[:, i // 3, i % 3] for i, k in
                            enumerate(("x", "y", "alpha", "x_dot", "y_dot", "alpha_dot"))])


def test_the_paper_design_is_held_to_its_construction(verified, default_sc, ehgo_default):
    """Omega_e of e with the construction's P (not the Lyapunov P_e of the simulator's V_e)
    and Omega_beta of beta~ with P_beta: the same set as ``cert.omega``."""
    cert = verified(default_sc)
    om, held = cert.omega, cert.held
    assert [(f.label, f.coordinates) for f in held] == [("Omega_e", "e"), ("Omega_beta", "beta~")]
    assert np.array_equal(held[0].weight, om.rule.P) and held[0].level == om.c_e
    assert np.allclose(held[1].weight, cert.lyapunov.P_beta.P) and held[1].level == om.c_beta
    e = _e(ehgo_default)
    assert np.allclose(factor_values(ehgo_default, held[0]), np.einsum("ni,ij,nj->n", e, om.rule.P, e))
    # The simulator's V_beta weighs beta~ with the same Lyapunov P_beta.
    assert np.allclose(factor_values(ehgo_default, held[1]), ehgo_default.series["V_beta"], rtol=1e-9, atol=1e-15)
    # ... but its V_e is another quadratic form (the Lyapunov P_e): not a level of Omega_e.
    assert not np.allclose(om.rule.P, cert.lyapunov.P_e.P)


def test_the_logged_command_rate_is_the_derivative_of_the_command(ehgo_default):
    """``beta_c_true_dot`` (beta~'s second coordinate) against central differences of
    ``beta_c_true`` along the run, away from the reference's segment switches."""
    s, t = ehgo_default.series, ehgo_default.t
    diff = np.gradient(s["beta_c_true"], t)
    scale = np.max(np.abs(s["beta_c_true_dot"]))
    inner = np.abs(diff - s["beta_c_true_dot"]) <= 1e-3 * scale
    assert scale > 0.0 and np.mean(inner) > 0.99


def test_the_filter_design_is_held_in_the_filters_coordinates(filter_cert, filter_run):
    """Omega_beta of b = (beta - beta_f, beta_dot - beta_f') at the filter's level, and
    |beta_f - beta^c| within the room of the lag bound: the factors of the certificate's
    comparison system."""
    held = filter_cert.held
    lag = filter_cert.tight.carrier_lag
    assert [(f.label, f.coordinates) for f in held] == [("Omega_e", "e"), ("Omega_beta", "b"), ("filter_room", "z1")]
    domain = {f.label: f for f in filter_cert.plant.domain}
    assert held[1].level == domain["Omega_beta"].level < filter_cert.omega.c_beta
    assert held[2].level == pytest.approx(lag.room**2, rel=1e-15) and lag.total <= lag.room
    s = filter_run.series
    b = np.column_stack([s["beta"] - s["beta_f"], s["beta_dot"] - s["beta_f_dot"]])
    assert np.array_equal(coordinates(filter_run, "b"), b)
    assert np.allclose(factor_values(filter_run, held[1]), np.einsum("ni,ij,nj->n", b, held[1].weight, b))
    assert np.allclose(factor_values(filter_run, held[2]), (s["beta_f"] - s["beta_c_true"])**2)
    ratios = used(filter_run, held)
    assert set(ratios) == {"Omega_e", "Omega_beta", "filter_room"}
    assert ratios["filter_room"] == pytest.approx(np.max((s["beta_f"] - s["beta_c_true"])**2) / lag.room**2)
    assert np.array_equal(inside_samples(filter_run, held),
                          np.all([factor_values(filter_run, f) <= f.level for f in held], axis=0))


def test_a_run_without_the_filter_has_no_filter_coordinates(ehgo_default):
    with pytest.raises(ValueError, match="command filter's states"):
        coordinates(ehgo_default, "b")


def test_nan_samples_are_outside():
    factor = HeldFactor("Omega_z2", "z2", np.eye(1), 1.0)
    run = simulate(FILTER_SCENARIO.replace(**{"simulation.t_final": 0.2, "simulation.settle_time": 0.1}), mode="ehgo")
    run.series["beta_f_dot"][3] = np.nan
    inside = inside_samples(run, (factor,))
    assert not inside[3] and inside[2] == (run.series["beta_f_dot"][2] ** 2 <= 1.0)
    assert used(run, (factor,))["Omega_z2"] == pytest.approx(np.nanmax(run.series["beta_f_dot"] ** 2))


@pytest.mark.parametrize("kwargs, match", [
    ({"coordinates": "q"}, "coordinates 'q' is not one of"),
    ({"weight": np.eye(3)}, "finite symmetric 2x2"),
    ({"weight": np.array([[1.0, 0.5], [0.0, 1.0]])}, "finite symmetric 2x2"),
    ({"weight": np.diag([1.0, -1.0])}, "positive definite"),
    ({"level": 0.0}, "level must be positive and finite"),
    ({"level": float("nan")}, "level must be positive and finite"),
])
def test_a_bad_factor_is_refused_with_its_name(kwargs, match):
    args = {"label": "Omega_beta", "coordinates": "b", "weight": np.eye(2), "level": 1.0} | kwargs
    with pytest.raises(ValueError, match=match) as info:
        HeldFactor(**args)
    assert "'Omega_beta'" in str(info.value) or "coordinates" in kwargs
