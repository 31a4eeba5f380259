"""c_beta, c_e (16), the fixed point of ell and Omega_e, delta_max, and Lemma 1."""

import math

import numpy as np
import pytest
from scipy.linalg import solve_continuous_lyapunov

from lrctl.model import lambda_min_mass
from lrctl.scenario import default_scenario
from lrctl.stability import domain as D, invariant as I
from lrctl.stability.hypotheses import lemma1
from lrctl.stability.lyapunov import lyapunov_solution


@pytest.fixture(scope="module")
def scenario():
    return default_scenario()


@pytest.fixture(scope="module")
def P_e(scenario):
    return lyapunov_solution(scenario.gains.platform_matrix(), name="A_e")


@pytest.fixture(scope="module")
def P_beta(scenario):
    return lyapunov_solution(scenario.gains.carrier_matrix(), name="A_beta")


@pytest.fixture(scope="module")
def grid(scenario):
    return D.reference_grid(scenario, 501)


def _independent(A):
    P = solve_continuous_lyapunov(A.T, -np.eye(A.shape[0]))
    return np.linalg.eigvalsh(0.5 * (P + P.T))


def test_levels_against_their_definitions(scenario, P_e, P_beta):
    lam_b = _independent(scenario.gains.carrier_matrix())
    lam_e = _independent(scenario.gains.platform_matrix())
    assert I.c_beta(P_beta, 0.1) == pytest.approx(lam_b[0] * 0.01, rel=1e-10)
    ell = 123.0
    assert I.c_e_required(P_e, ell, 0.1) == pytest.approx(
        lam_e[-1] * (2 * lam_e[-1] * ell * 0.1) ** 2, rel=1e-10)


def test_first_iterate_is_the_one_shot_construction(scenario, P_e, grid):
    fp = I.fixed_point(scenario, P_e, 0.1, grid=grid)
    first = fp.first
    assert first.c_e_in == 0.0
    u1 = D.ThrustBound(scenario, P_e.P, grid)(0.0)
    rod = scenario.plant.L
    assert first.lipschitz == pytest.approx(u1 * math.sqrt(1 + rod**2)
                                            / lambda_min_mass(scenario.plant.as_array()))
    assert first.c_e_out == pytest.approx(I.c_e_required(P_e, first.lipschitz, 0.1))


def test_default_delta_diverges_and_says_so(scenario, P_e, grid):
    fp = I.fixed_point(scenario, P_e, 0.1, grid=grid)
    assert not fp.converged
    assert fp.status == I.DIVERGED_CAP
    assert fp.history[-1].c_e_out > I.C_E_CAP
    c = [h.c_e_out for h in fp.history]
    assert all(b > a for a, b in zip(c, c[1:]))


def test_small_delta_converges_to_a_fixed_point(scenario, P_e, grid):
    fp = I.fixed_point(scenario, P_e, 1e-4, grid=grid)
    assert fp.converged and fp.status == I.CONVERGED
    ell = D.lipschitz_from_thrust(D.ThrustBound(scenario, P_e.P, grid)(fp.c_e), scenario)
    assert fp.c_e == pytest.approx(I.c_e_required(P_e, ell, 1e-4), rel=1e-5)
    c = [h.c_e_out for h in fp.history]
    assert all(b >= a for a, b in zip(c, c[1:]))  # monotone from e = 0


def test_sampling_along_the_iteration(scenario, P_e, grid):
    sampler = D.DomainSampler(scenario, P_e.P, samples=400)
    fp = I.fixed_point(scenario, P_e, 1e-4, grid=sampler.grid, sampler=sampler)
    for h in fp.history:
        assert h.u1_sampled <= h.u1_bound
        assert h.lipschitz_sampled <= h.lipschitz


def test_delta_max_brackets_the_convergence(scenario, P_e, grid):
    dm = I.delta_max(scenario, P_e, grid=grid, rtol=1e-2)
    assert 0.0 < dm.value < 0.1 and not dm.capped
    assert dm.diverged_at / dm.value <= 1.0 + 1e-2
    assert I.fixed_point(scenario, P_e, dm.value, grid=grid).converged
    assert not I.fixed_point(scenario, P_e, dm.diverged_at, grid=grid).converged
    assert [s.delta for s in dm.history][:2] == [pytest.approx(math.pi / 2, rel=1e-6), 1e-9]
    sharp = I.delta_max(scenario, P_e, grid=grid, rtol=1e-2, direction=True)
    assert sharp.value > dm.value  # the direction-exact bound is the smaller ell


def test_lemma1_range_choice_and_rate(P_e, P_beta):
    ell = 200.0
    res = lemma1(P_e, P_beta, ell)
    k = P_e.lambda_max * ell
    assert res.d_range == (0.0, pytest.approx(1.0 / k**2))
    assert 0.0 < res.d < res.d_range[1]

    def rate(d):
        Q = np.array([[d, -d * k], [-d * k, 1.0]])
        return np.linalg.eigvalsh(Q)[0] / max(d * P_e.lambda_max, P_beta.lambda_max)

    assert res.rate == pytest.approx(rate(res.d), rel=1e-9)
    assert res.rate > 0.0
    for f in (0.01, 0.1, 0.3, 0.7, 0.99):
        assert rate(f * res.d_range[1]) <= res.rate * (1 + 1e-6)
    assert rate(1.01 * res.d_range[1]) < 0.0  # outside the range Q is indefinite
