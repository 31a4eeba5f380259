"""The domain sampler and the bounds computed over it (lrctl.stability.domain)."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.linalg import solve_continuous_lyapunov

from lrctl.scenario import default_scenario
from lrctl.stability import domain as D


@pytest.fixture(scope="module")
def scenario():
    return default_scenario()


@pytest.fixture(scope="module")
def P_e(scenario):
    A = scenario.gains.platform_matrix()
    return solve_continuous_lyapunov(A.T, -np.eye(6))


@pytest.fixture(scope="module")
def sampler(scenario, P_e):
    return D.DomainSampler(scenario, P_e, samples=2000)


def test_samples_lie_in_the_domain(scenario, P_e, sampler):
    c_e, delta = 0.3, 0.05
    s = sampler(c_e, delta)
    V = np.einsum("ni,ij,nj->n", s.e, P_e, s.e)
    assert np.all(V <= c_e * (1 + 1e-12))
    boundary = s.kind == D.KIND_BOUNDARY
    assert np.allclose(V[boundary], c_e, rtol=1e-10)
    assert np.all(V[s.kind == D.KIND_REFERENCE] == 0.0)
    assert np.all(np.abs(s.sigma) <= D.sigma_bounds(scenario) * (1 + 1e-12))
    assert np.all(np.abs(s.beta_tilde1) <= delta)
    assert s.n == 2000
    assert set(np.unique(s.t)) <= set(sampler.grid.t)


def test_sampler_is_reproducible(scenario, P_e):
    a = D.DomainSampler(scenario, P_e, samples=500, seed=7)(0.1, 0.1)
    b = D.DomainSampler(scenario, P_e, samples=500, seed=7)(0.1, 0.1)
    c = D.DomainSampler(scenario, P_e, samples=500, seed=8)(0.1, 0.1)
    assert np.array_equal(a.e, b.e) and np.array_equal(a.t, b.t)
    assert not np.array_equal(a.e, c.e)


def test_ellipsoid_extent_is_the_supremum(P_e, sampler):
    c = 0.2
    s = sampler(c, 0.1)
    extent = D.ellipsoid_extent(P_e, c, np.eye(6))
    assert np.all(np.max(np.abs(s.e), axis=0) <= extent * (1 + 1e-12))
    # The sampler places points at the maximizers, so the supremum is attained.
    assert np.allclose(np.max(np.abs(s.e), axis=0), extent, rtol=1e-9)


def test_reference_points_reproduce_the_flat_attitude(scenario, sampler):
    """At e = 0 and sigma = 0 the command (6) is the flatness map: beta^c = beta^d."""
    from flat_map import flat_inputs
    from lrctl.reference import ReferenceTrajectory

    s = sampler(0.0, 0.1)
    ref = s.kind == D.KIND_REFERENCE
    u1, _, beta_c = D.state_feedback_command(s, scenario)
    t = s.t[ref][::10]
    flat = flat_inputs(ReferenceTrajectory(scenario.reference), scenario.plant.as_array(), t)
    assert np.allclose(beta_c[ref][::10], flat["beta"], atol=1e-12)
    assert np.allclose(u1[ref][::10], flat["u1"], rtol=1e-12)


def test_lipschitz_bounds_on_the_default(scenario, P_e, sampler):
    for c_e in (0.0, 1e-3, 0.1):
        ev = D.evaluate_domain(sampler(c_e, 0.1), scenario)
        u1_bound = D.ThrustBound(scenario, P_e, sampler.grid)(c_e)
        assert ev.u1_sup <= u1_bound
        norm = D.lipschitz_from_thrust(u1_bound, scenario)
        direction = D.lipschitz_from_thrust(u1_bound, scenario, direction=True)
        assert ev.lipschitz <= direction <= norm


@settings(max_examples=8, deadline=None)
@given(m_Q=st.floats(0.5, 5.0), m_P=st.floats(0.05, 2.0), L=st.floats(0.2, 3.0),
       I_P=st.floats(0.001, 0.5), c_e=st.floats(0.0, 0.5), delta=st.floats(0.01, 1.0))
def test_sampled_lipschitz_never_exceeds_the_analytic_bound(scenario, m_Q, m_P, L, I_P, c_e, delta):
    sc = scenario.replace(**{"plant.m_Q": m_Q, "plant.m_P": m_P, "plant.L": L, "plant.I_P": I_P})
    P_e = solve_continuous_lyapunov(sc.gains.platform_matrix().T, -np.eye(6))
    sampler = D.DomainSampler(sc, P_e, samples=400)
    ev = D.evaluate_domain(sampler(c_e, delta), sc)
    u1_bound = D.ThrustBound(sc, P_e, sampler.grid)(c_e)
    assert ev.u1_sup <= u1_bound * (1 + 1e-12)
    assert ev.lipschitz <= D.lipschitz_from_thrust(ev.u1_sup, sc, direction=True) * (1 + 1e-9)
    assert ev.lipschitz <= D.lipschitz_from_thrust(u1_bound, sc) * (1 + 1e-12)


def test_attitude_coupling_vanishes_at_the_command(scenario, sampler):
    s = sampler(0.05, 0.1)
    u1, u3, beta_c = D.state_feedback_command(s, scenario)
    e_beta = D.attitude_coupling(u1, u3, beta_c, beta_c, s.q1[:, 2], scenario.plant.as_array())
    assert np.max(np.abs(e_beta)) == 0.0


def test_saturation_bounds(scenario, P_e):
    P_b = solve_continuous_lyapunov(scenario.gains.carrier_matrix().T, -np.eye(2))
    c_b = np.linalg.eigvalsh(P_b)[0] * 0.1**2
    bounds = {b.name: b for b in D.saturation_bounds(scenario, P_e, 0.2, P_b, c_b, 3.0, "sampled")}
    Pinv = np.linalg.inv(P_e)
    assert bounds["e1"].sup == pytest.approx(np.sqrt(0.2 * np.max(np.diag(Pinv)[:3])))
    assert bounds["beta1"].sup <= 0.1 * (1 + 1e-12)  # |beta~1| <= delta on Omega_beta
    assert bounds["varsigma_beta"].sup == pytest.approx(scenario.disturbance.bound("beta") + 3.0)
    assert all(b.suggested == pytest.approx(D.SATURATION_MARGIN * b.sup) for b in bounds.values())
