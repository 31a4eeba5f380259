"""The joint (e, beta~) certificate: re-check, scaling, a known answer, sampled invariance."""

import numpy as np
import pytest
import scipy.integrate
import scipy.optimize

from lrctl.stability.domain import DomainSampler, ellipsoid_extent
from lrctl.stability.invariant import delta_max
from lrctl.stability.joint import (MARGIN, joint_certificate, joint_ellipsoid,
                                   sector_derivative_matrix, thrust_functionals)
from lrctl.stability.lyapunov import lyapunov_solution
from lrctl.stability.construction import tight_rule
from lrctl.stability.domain import ThrustBound, lipschitz_from_thrust
from lrctl.stability.plant_eps import initial_errors
from lrctl.stability.tight import platform_input_matrix


@pytest.fixture(scope="module")
def default_joint(default_sc):
    sc = default_sc
    grid = DomainSampler(sc, lyapunov_solution(sc.gains.platform_matrix(), name="A_e").P).grid
    er = initial_errors(sc)
    return sc, grid, joint_certificate(sc, grid, np.concatenate([er.e0, er.beta_tilde0]))


def test_recheck_by_eigenvalues_at_every_ell(default_joint):
    """The P form of the S-procedure is < 0 for the ell = 1 answer and, scaled by
    T = diag(ell I, I) with tau = 1/(ell^2 sigma), for any ell (the scaling claim)."""
    sc, _, jc = default_joint
    ell = jc.ellipsoid
    assert ell.status in ("optimal", "optimal_inaccurate")
    assert np.linalg.eigvalsh(ell.Q)[0] >= MARGIN * (1 - 1e-6)
    A_e, A_b, B_e = sc.gains.platform_matrix(), sc.gains.carrier_matrix(), platform_input_matrix()
    for lip in (1.0, 3.7, 15.56):
        N = sector_derivative_matrix(A_e, A_b, B_e, ell.P_at(lip), 1.0 / (lip**2 * ell.sigma),
                                     lipschitz=lip)
        top = np.linalg.eigvalsh(N)[-1]
        assert top < 0.0
        assert top < -1e3 * np.finfo(float).eps * np.linalg.norm(N, 2)  # not round-off
    assert ell.valid and ell.max_eig_derivative < 0.0


def test_projections_and_beta_level(default_joint):
    """|beta~1| <= delta exactly on Omega_joint, and the e projection is the rule's ellipsoid."""
    sc, _, jc = default_joint
    delta, lip = 0.1, 12.3
    Qz = np.linalg.inv(jc.ellipsoid.P_at(lip))
    assert np.sqrt(delta**2 * Qz[6, 6]) == pytest.approx(delta, rel=1e-9)
    G = np.random.default_rng(3).standard_normal((5, 6))
    proj = np.sqrt(delta**2 * np.einsum("ij,jk,ik->i", G, Qz[:6, :6], G))
    assert ellipsoid_extent(jc.rule.P, (lip * delta) ** 2, G) == pytest.approx(proj, rel=1e-8)
    Gb = np.eye(2)
    assert ellipsoid_extent(jc.beta_shape, delta**2, Gb) == pytest.approx(
        np.sqrt(delta**2 * np.diag(Qz[6:, 6:])), rel=1e-8)


def _least_q1(a, b):
    """Known answer, 2 states: e' = -a e + w, b~' = -b b~, |w| <= |b~|. With
    Q = [[q1, r], [r, 1]], the SDP's constraint is q1 >= r^2 (Q >= 0) and, with
    D = 2 b sigma - 1 > 0, q1 >= (sigma + r^2 (sigma (a+b)^2 - 2a) / D) / (2a) (Schur
    complement of the 2x2 block by hand): minimized over (r, sigma) by Nelder-Mead."""
    def q1(v):
        D = np.exp(np.clip(v[1], -30.0, 30.0))
        r, s = v[0], (1.0 + D) / (2 * b)
        return max(r * r, (s + r * r * (s * (a + b) ** 2 - 2 * a) / D) / (2 * a))
    best = min((scipy.optimize.minimize(q1, x0, method="Nelder-Mead",
                                        options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 4000})
                for x0 in ([0.0, 0.0], [-0.3, -1.0], [0.3, 1.0])), key=lambda r: r.fun)
    return best.fun


@pytest.mark.parametrize("a, b", [(1.0, 3.0), (2.0, 0.7)])
def test_known_answer_two_states(a, b):
    ell = joint_ellipsoid(np.array([[-a]]), np.array([[-b]]), np.array([[1.0]]),
                          [np.array([[1.0]])], margin=1e-9)
    assert ell.valid
    assert ell.Q[0, 0] == pytest.approx(_least_q1(a, b), rel=2e-4)
    # By hand the minimum is at r = 0, sigma -> 1/(2b): q1 = 1/(4ab); and the set must hold
    # the reachable peak of e for w = |b~|, b~(0) = 1: (e^-bt - e^-at)/(a - b) at its max.
    assert ell.Q[0, 0] == pytest.approx(1.0 / (4 * a * b), rel=2e-4)
    t = np.log(b / a) / (b - a)
    assert (np.exp(-b * t) - np.exp(-a * t)) / (a - b) < np.sqrt(ell.Q[0, 0])


def test_sampled_trajectories_stay_in_the_set(default_joint):
    """Worst-case sector feedback w = ell |beta~1| B^T P z / |B^T P z| (the input that
    increases V fastest), from points on the boundary of Omega_joint: V never grows."""
    sc, _, jc = default_joint
    A_e, A_b, B_e = sc.gains.platform_matrix(), sc.gains.carrier_matrix(), platform_input_matrix()
    lip, delta = 15.56, 0.1
    P = jc.ellipsoid.P_at(lip)
    A = np.zeros((8, 8))
    A[:6, :6], A[6:, 6:] = A_e, A_b
    B = np.vstack([B_e, np.zeros((2, 3))])

    def rhs(_, z):
        g = B.T @ P @ z
        ng = np.linalg.norm(g)
        w = lip * abs(z[6]) * g / ng if ng > 0 else np.zeros(3)
        return A @ z + B @ w

    rng = np.random.default_rng(7)
    root = np.linalg.cholesky(np.linalg.inv(P))
    for _ in range(6):
        u = rng.standard_normal(8)
        z0 = delta * root @ (u / np.linalg.norm(u))
        sol = scipy.integrate.solve_ivp(rhs, (0.0, 6.0), z0, rtol=1e-10, atol=1e-13,
                                        dense_output=True)
        Z = sol.sol(np.linspace(0.0, 6.0, 3001))
        V = np.einsum("it,ij,jt->t", Z, P, Z)
        assert V[0] == pytest.approx(delta**2, rel=1e-9)
        assert np.max(V) <= delta**2 * (1.0 + 1e-7)
        assert np.max(np.abs(Z[6])) <= delta * (1.0 + 1e-7)


def test_default_joint_beats_the_cascade(default_joint):
    """On the default the joint fixed point converges at delta = 0.1 with an e projection
    far inside the cascade's tight Omega_e, and its delta_max is larger."""
    sc, grid, jc = default_joint
    P_e = lyapunov_solution(sc.gains.platform_matrix(), name="A_e")
    rule, _ = tight_rule(sc, grid, lipschitz_from_thrust(ThrustBound(sc, P_e.P, grid)(0.0), sc,
                                                         direction=True))
    cascade = delta_max(sc, rule, grid=grid, direction=True)
    assert jc.fixed_point.converged
    assert jc.delta_max.value > cascade.value
    assert jc.initial_level < 1.0
    g = thrust_functionals(sc)
    assert len(g) == 3 and g[0].shape == (2, 6)


def test_chain_domain_choice(default_joint, monkeypatch):
    """tight_construction keeps the cascade where it converges and switches to the joint
    domain (the projections' shapes, c_beta = delta^2) where it diverges; build is
    replaced by a recorder (the chain itself is tested elsewhere)."""
    import lrctl.stability.construction as construction

    sc, grid, _ = default_joint
    P_e = lyapunov_solution(sc.gains.platform_matrix(), name="A_e")
    P_b = lyapunov_solution(sc.gains.carrier_matrix(), name="A_beta")
    calls = []
    monkeypatch.setattr(construction, "build", lambda sc, name, **kw: calls.append((name, kw)))
    for delta in (0.1, 0.3):
        s = sc.with_(certificate={"delta": delta})
        er = initial_errors(s)
        jc = joint_certificate(s, grid, np.concatenate([er.e0, er.beta_tilde0]))
        construction.tight_construction(s, P_e, P_b, grid, joint=jc)
    (first, kw1), (second, kw2) = calls
    assert first == "tight" and kw1.get("beta_shape") is None
    assert second == "joint" and kw2["rule"] is not None and kw2["rule"].name == "joint"
    assert kw2["c_beta"] == pytest.approx(0.09)
    assert np.array_equal(kw2["beta_shape"], jc.beta_shape)
    assert kw2["cascade_delta_max"].value < 0.3 < jc.delta_max.value
