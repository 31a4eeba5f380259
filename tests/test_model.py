"""The plant of paper §II against an independent derivation.

M, C and G come from the paper's T and U by the Euler-Lagrange equations (sympy), the
generalized forces from the virtual work of the two thrusts, and the energy is checked to
be conserved by a tight scipy integration of lrctl's forward dynamics.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from lrctl.model import (coriolis_matrix, forward_dynamics, generalized_force, gravity_vector,
                         hover_inputs, lambda_min_mass, mass_matrix, mass_solve,
                         platform_acceleration, total_energy)

RNG_SEED = 20240611


# --------------------------------------------------------------------------- sympy derivation

t = sp.Symbol("t")
mQ, mP, L, IQ, IP, g = sp.symbols("m_Q m_P L I_Q I_P g", positive=True)
PARAMS = (mQ, mP, L, IQ, IP, g)
xf, yf, af, bf = (sp.Function(n)(t) for n in ("x", "y", "alpha", "beta"))
COORDS = [xf, yf, af, bf]
u1, u2, u3 = sp.symbols("u1 u2 u3")


def _paper_T():
    """T exactly as printed in the paper (§II-A)."""
    xd, yd, ad, bd = (sp.diff(q, t) for q in COORDS)
    return (sp.Rational(1, 2) * (mP + mQ) * (xd**2 + yd**2)
            - mQ * L * (xd * ad * sp.cos(af) + yd * ad * sp.sin(af))
            + sp.Rational(1, 2) * IQ * bd**2 + sp.Rational(1, 2) * (IP + mQ * L**2) * ad**2)


def _paper_U():
    return mQ * g * (yf + L * sp.cos(af)) + mP * g * yf


@pytest.fixture(scope="module")
def lagrange():
    """Numerical M(q), h(q, qd) = C qd + G and G(q) from the Euler-Lagrange equations."""
    T, U = _paper_T(), _paper_U()
    Lag = T - U
    qs = sp.symbols("x y alpha beta")
    qds = sp.symbols("xd yd alphad betad")
    qdds = sp.symbols("xdd ydd alphadd betadd")
    subs = {}
    for q, s, sd, sdd in zip(COORDS, qs, qds, qdds):
        subs[sp.diff(q, t, 2)] = sdd
        subs[sp.diff(q, t)] = sd
        subs[q] = s
    el = []
    for q in COORDS:
        expr = sp.diff(sp.diff(Lag, sp.diff(q, t)), t) - sp.diff(Lag, q)
        el.append(sp.expand(expr.subs(subs)))
    el = sp.Matrix(el)
    M = el.jacobian(qdds)
    h = sp.simplify(el - M * sp.Matrix(qdds))
    G = h.subs({s: 0 for s in qds})
    args = (qs, qds, PARAMS)
    return {
        "M": sp.lambdify(args, sp.simplify(M), "numpy"),
        "h": sp.lambdify(args, h, "numpy"),
        "G": sp.lambdify(args, G, "numpy"),
        "E": sp.lambdify(args, (T + U).subs(subs), "numpy"),
        "M_sym": M,
    }


def _random_plant(rng):
    """[m_Q, m_P, L, I_Q, I_P, g] with every entry positive."""
    return np.array([rng.uniform(0.2, 5), rng.uniform(0.05, 2), rng.uniform(0.2, 3),
                     rng.uniform(0.005, 0.5), rng.uniform(0.001, 0.3), rng.uniform(1, 20)])


def _random_state(rng):
    return rng.uniform(-3, 3, 4), rng.uniform(-4, 4, 4)


@pytest.fixture(scope="module")
def samples():
    rng = np.random.default_rng(RNG_SEED)
    return [(_random_plant(rng), *_random_state(rng)) for _ in range(40)]


def test_paper_T_is_the_kinetic_energy_of_the_geometry():
    """The carrier at (x_P - L sin a, y_P + L cos a) reproduces the paper's T and U."""
    xQ, yQ = xf - L * sp.sin(af), yf + L * sp.cos(af)
    T_geom = (sp.Rational(1, 2) * mP * (sp.diff(xf, t)**2 + sp.diff(yf, t)**2)
              + sp.Rational(1, 2) * mQ * (sp.diff(xQ, t)**2 + sp.diff(yQ, t)**2)
              + sp.Rational(1, 2) * IP * sp.diff(af, t)**2 + sp.Rational(1, 2) * IQ * sp.diff(bf, t)**2)
    assert sp.simplify(sp.expand(T_geom - _paper_T())) == 0
    assert sp.simplify(mQ * g * yQ + mP * g * yf - _paper_U()) == 0


def test_mass_coriolis_gravity_equal_euler_lagrange(lagrange, samples):
    for p, q, qd in samples:
        M4 = np.array(lagrange["M"](q, qd, p), dtype=float)
        h4 = np.array(lagrange["h"](q, qd, p), dtype=float).ravel()
        G4 = np.array(lagrange["G"](q, qd, p), dtype=float).ravel()
        # beta is decoupled: I_Q beta'' = u2
        assert np.allclose(M4[3, :3], 0) and np.allclose(M4[:3, 3], 0)
        assert np.isclose(M4[3, 3], p[3], rtol=1e-13)
        assert abs(h4[3]) < 1e-12
        alpha, alpha_dot = q[2], qd[2]
        np.testing.assert_allclose(mass_matrix(alpha, p), M4[:3, :3], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(gravity_vector(alpha, p), G4[:3], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(coriolis_matrix(alpha, alpha_dot, p) @ qd[:3], (h4 - G4)[:3],
                                   rtol=1e-11, atol=1e-11)


def test_coriolis_is_the_christoffel_matrix(lagrange, samples):
    """C_ij = sum_k c_ijk qd_k with the Christoffel symbols of M; then Mdot - 2C is skew."""
    qs = sp.symbols("x y alpha")
    qds = sp.symbols("xd yd alphad")
    M = lagrange["M_sym"][:3, :3].subs({sp.Symbol("alpha"): qs[2]})
    C = sp.zeros(3, 3)
    for i in range(3):
        for j in range(3):
            C[i, j] = sum(sp.Rational(1, 2) * (sp.diff(M[i, j], qs[k]) + sp.diff(M[i, k], qs[j])
                                               - sp.diff(M[j, k], qs[i])) * qds[k] for k in range(3))
    Mdot = sum((sp.diff(M, qs[k]) * qds[k] for k in range(3)), sp.zeros(3, 3))
    C_f = sp.lambdify((qs, qds, PARAMS), C, "numpy")
    Md_f = sp.lambdify((qs, qds, PARAMS), Mdot, "numpy")
    for p, q, qd in samples[:10]:
        Cc = coriolis_matrix(q[2], qd[2], p)
        np.testing.assert_allclose(Cc, np.array(C_f(q[:3], qd[:3], p), dtype=float), atol=1e-12)
        S = np.array(Md_f(q[:3], qd[:3], p), dtype=float) - 2 * Cc
        np.testing.assert_allclose(S, -S.T, atol=1e-12)


def test_spectrum_of_M_is_independent_of_alpha(samples):
    for p, *_ in samples:
        m, a, J = p[0] + p[1], p[0] * p[2], p[4] + p[0] * p[2] ** 2
        expected = np.sort(np.r_[m, np.linalg.eigvalsh([[m, -a], [-a, J]])])
        lam_min = (m + J) / 2 - np.sqrt(((m - J) / 2) ** 2 + a**2)
        for alpha in np.linspace(-np.pi, np.pi, 7):
            eig = np.linalg.eigvalsh(mass_matrix(alpha, p))
            np.testing.assert_allclose(eig, expected, rtol=1e-11)
            assert np.isclose(eig.min(), lam_min, rtol=1e-10)
            assert np.isclose(np.linalg.det(mass_matrix(alpha, p)), m * (m * J - a**2), rtol=1e-10)
        assert np.isclose(lambda_min_mass(p), lam_min, rtol=1e-12)
        assert lambda_min_mass(p) > 0


def test_det_M_symbolic(lagrange):
    M = lagrange["M_sym"][:3, :3]
    m, a, J = mP + mQ, mQ * L, IP + mQ * L**2
    assert sp.simplify(M.det() - m * (m * J - a**2)) == 0


def test_mass_solve_is_the_inverse(samples):
    rng = np.random.default_rng(1)
    for p, q, _ in samples:
        r = rng.normal(scale=10, size=3)
        x = np.array(mass_solve(q[2], *r, p))
        np.testing.assert_allclose(mass_matrix(q[2], p) @ x, r, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose(x, np.linalg.solve(mass_matrix(q[2], p), r), rtol=1e-9, atol=1e-11)


def test_generalized_forces_are_the_virtual_work_of_the_thrusts(samples):
    """u1 at Q along (-sin b, cos b), u3 at P along (cos a, sin a), u2 a torque on beta:
    Q_i = sum_forces F . d r / d q_i."""
    x, y, a, b = sp.symbols("x y alpha beta")
    q = sp.Matrix([x, y, a, b])
    rQ = sp.Matrix([x - L * sp.sin(a), y + L * sp.cos(a)])
    rP = sp.Matrix([x, y])
    F1 = u1 * sp.Matrix([-sp.sin(b), sp.cos(b)])
    F3 = u3 * sp.Matrix([sp.cos(a), sp.sin(a)])
    Q = rQ.jacobian(q).T * F1 + rP.jacobian(q).T * F3 + sp.Matrix([0, 0, 0, u2])
    Qf = sp.lambdify(((x, y, a, b), (u1, u2, u3), PARAMS), Q, "numpy")
    rng = np.random.default_rng(2)
    for p, qv, _ in samples:
        u = (rng.uniform(0, 40), rng.normal(), rng.normal(scale=5))
        expected = np.array(Qf(qv, u, p), dtype=float).ravel()
        got = generalized_force(u[0], u[2], qv[3], qv[2], p)
        np.testing.assert_allclose(got, expected[:3], rtol=1e-12, atol=1e-12)
        assert np.isclose(expected[3], u[1])


def test_forward_dynamics_solve_the_equations_of_motion(lagrange, samples):
    """M qdd + C qd + G = tau (and I_Q betadd = u2), plus the disturbances of (3), (4)."""
    rng = np.random.default_rng(3)
    for p, q, qd in samples:
        u = (rng.uniform(0, 40), rng.normal(), rng.normal(scale=5))
        sigma = rng.normal(size=4)
        state = np.r_[q[:3], qd[:3], q[3], qd[3]]
        dx = forward_dynamics(state, u, p, sigma)
        np.testing.assert_allclose(dx[[0, 1, 2, 6]], state[[3, 4, 5, 7]])
        M4 = np.array(lagrange["M"](q, qd, p), dtype=float)
        h4 = np.array(lagrange["h"](q, qd, p), dtype=float).ravel()
        tau = np.r_[generalized_force(u[0], u[2], q[3], q[2], p), u[1]]
        qdd = np.r_[dx[3:6] - sigma[:3], dx[7] - sigma[3]]
        np.testing.assert_allclose(M4 @ qdd + h4, tau, rtol=1e-10, atol=1e-10)
        acc = platform_acceleration(q[2], qd[2], *tau[:3], p)
        np.testing.assert_allclose(acc, qdd[:3], rtol=1e-12, atol=1e-12)


def test_total_energy_is_T_plus_U(lagrange, samples):
    for p, q, qd in samples:
        state = np.r_[q[:3], qd[:3], q[3], qd[3]]
        assert np.isclose(total_energy(state, p), float(lagrange["E"](q, qd, p)), rtol=1e-12, atol=1e-12)


def test_energy_is_conserved_without_inputs(default_sc):
    p = default_sc.plant.as_array()
    x0 = np.array([0.3, -0.2, 0.7, 0.5, -1.0, 2.0, 0.2, -1.5])

    def rhs(_t, x):
        return forward_dynamics(x, (0.0, 0.0, 0.0), p)

    sol = solve_ivp(rhs, (0.0, 10.0), x0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    E0 = total_energy(x0, p)
    energies = np.array([total_energy(sol.sol(ti), p) for ti in np.linspace(0, 10, 501)])
    drift = np.max(np.abs(energies - E0)) / abs(E0)
    assert abs(E0) > 1.0  # a normalization that is not close to zero
    assert drift <= 1e-8, drift
    # the motion is not trivial: the platform swings and energy is exchanged
    kinetic = energies - np.array([total_energy(np.r_[sol.sol(ti)[:3], 0, 0, 0, sol.sol(ti)[6], 0], p)
                                   for ti in np.linspace(0, 10, 501)])
    assert np.ptp(kinetic) > 10 * abs(E0)


def test_energy_check_detects_a_wrong_model(default_sc):
    """The same check fails for a slightly wrong model (the test can fail).

    With zero inputs the rod-platform-carrier body falls freely and alpha_dot stays
    constant, so the perturbation goes into the coupled x'' (centripetal term)."""
    p = default_sc.plant.as_array()
    x0 = np.array([0.3, -0.2, 0.7, 0.5, -1.0, 2.0, 0.2, -1.5])

    def rhs(_t, x):
        dx = forward_dynamics(x, (0.0, 0.0, 0.0), p)
        dx[3] *= 1.001
        return dx

    sol = solve_ivp(rhs, (0.0, 10.0), x0, method="DOP853", rtol=1e-12, atol=1e-12)
    E0 = total_energy(x0, p)
    assert abs(total_energy(sol.y[:, -1], p) - E0) / abs(E0) > 1e-6


def _inputs(t, m, g):
    return m * g * (1 + 0.3 * np.sin(1.3 * t)), 0.05 * np.sin(3.0 * t), 2.0 * np.cos(2.1 * t)


@pytest.mark.parametrize("perturb", [False, True])
def test_work_energy_theorem_with_inputs(default_sc, perturb):
    """d(T + U)/dt = tau . q1_dot + u2 beta_dot for any inputs: the energy gained equals
    the work of the thrusts (integrated alongside the state). A 0.1 % error in the
    platform's angular acceleration breaks it."""
    p = default_sc.plant.as_array()
    m, g_ = p[0] + p[1], p[5]
    x0 = np.array([0.3, -0.2, 0.7, 0.5, -1.0, 2.0, 0.2, -1.5, 0.0])

    def rhs(t_, z):
        x = z[:8]
        u1_, u2_, u3_ = _inputs(t_, m, g_)
        dx = forward_dynamics(x, (u1_, u2_, u3_), p)
        if perturb:
            dx[5] *= 1.001
        tau = generalized_force(u1_, u3_, x[6], x[2], p)
        power = tau[0] * x[3] + tau[1] * x[4] + tau[2] * x[5] + u2_ * x[7]
        return np.r_[dx, power]

    sol = solve_ivp(rhs, (0.0, 10.0), x0, method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    assert sol.success
    ts = np.linspace(0, 10, 201)
    E0 = total_energy(x0[:8], p)
    balance = np.array([total_energy(sol.sol(ti)[:8], p) - sol.sol(ti)[8] - E0 for ti in ts])
    alpha_ddot = [forward_dynamics(sol.sol(ti)[:8], _inputs(ti, m, g_), p)[5] for ti in ts]
    assert np.ptp(alpha_ddot) > 1.0  # the platform really swings
    scale = max(abs(E0), np.max(np.abs([sol.sol(ti)[8] for ti in ts])))
    drift = np.max(np.abs(balance)) / scale
    if perturb:
        assert drift > 1e-6
    else:
        assert drift <= 1e-8, drift


def test_hover_equilibrium(samples):
    for p, *_ in [(np.array([1.5, 0.3, 1.0, 0.03, 0.01, 9.81]),)] + samples[:10]:
        beta, u1_, u2_, u3_ = hover_inputs(p)
        assert (beta, u2_, u3_) == (0.0, 0.0, 0.0)
        assert np.isclose(u1_, (p[0] + p[1]) * p[5])  # docs/theory.md §1: u1 = m g
        state = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, beta, 0.0])
        np.testing.assert_allclose(forward_dynamics(state, (u1_, u2_, u3_), p), 0.0, atol=1e-12)
        # and it is not an equilibrium with a different thrust
        assert np.abs(forward_dynamics(state, (1.01 * u1_, 0.0, 0.0), p)).max() > 1e-3
