"""Control laws (6)/(10), the EHGO gains and structure (9) with its errata, and the jets.

The allocation is checked as the inverse of the generalized force, the platform law by
the exact feedback linearization it must produce on the plant, the gains against
python-control's Ackermann formula, and the Taylor jets against sympy.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from paper_formulas import coriolis_gravity, mass_matrix

from lrctl.control import allocate, carrier_torque, commanded_force
from lrctl.exceptions import ConfigError
from lrctl.jets import Jet
from lrctl.model import forward_dynamics, generalized_force
from lrctl.observer import (CHAIN_A, CHAIN_C, fast_matrix, observer_coefficients, observer_gain,
                            observer_gain_acker)
from lrctl.reference import ReferenceTrajectory, disturbance_derivatives
from lrctl.closed_loop import ehgo_args, ehgo_closed_loop


def _plants(rng, n):
    return [np.array([rng.uniform(0.2, 5), rng.uniform(0.05, 2), rng.uniform(0.2, 3),
                      rng.uniform(0.005, 0.5), rng.uniform(0.001, 0.3), rng.uniform(1, 20)])
            for _ in range(n)]


# --------------------------------------------------------------------------- allocation


def test_allocate_inverts_the_generalized_force():
    rng = np.random.default_rng(11)
    for p in _plants(rng, 200):
        tau = rng.normal(scale=20, size=3)
        alpha = rng.uniform(-np.pi, np.pi)
        u1, u3, beta_c = allocate(*tau, alpha, p)
        assert u1 > 0
        np.testing.assert_allclose(generalized_force(u1, u3, beta_c, alpha, p), tau,
                                   rtol=1e-11, atol=1e-11 * np.abs(tau).max())


def test_allocate_recovers_the_inputs():
    """The other direction: the inputs are unique given tau (u1 > 0, beta mod 2 pi)."""
    rng = np.random.default_rng(12)
    for p in _plants(rng, 200):
        u1, u3, beta = rng.uniform(0.1, 50), rng.normal(scale=10), rng.uniform(-3.1, 3.1)
        alpha = rng.uniform(-np.pi, np.pi)
        got = allocate(*generalized_force(u1, u3, beta, alpha, p), alpha, p)
        np.testing.assert_allclose(got, (u1, u3, beta), rtol=1e-9, atol=1e-9)


def test_commanded_force_is_the_paper_formula():
    """tau^c = M (qdd^d - k1 e1 - k2 e2 - sigma) + C q2 q2 + G, i.e. M[... - f] of (6)."""
    rng = np.random.default_rng(13)
    for p in _plants(rng, 50):
        alpha, alpha_dot = rng.uniform(-2, 2), rng.normal(scale=3)
        e1, e2, sig, qdd = (rng.normal(size=3) for _ in range(4))
        k1, k2 = rng.uniform(0.5, 10, 2)
        got = commanded_force(alpha, alpha_dot, *e1, *e2, *sig, *qdd, k1, k2, p)
        expected = mass_matrix(alpha, p) @ (qdd - k1 * e1 - k2 * e2 - sig) + coriolis_gravity(alpha, alpha_dot, p)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_state_feedback_linearizes_the_platform_exactly():
    """With true states, the true disturbance and beta = beta^c, the law (6) applied to the
    plant gives e'' = -k1 e1 - k2 e2 (A_e of (7a)), and (10d) with varsigma gives
    beta~'' = -k3 beta~1 - k4 beta~2 (A_beta of (7b))."""
    rng = np.random.default_rng(14)
    for p in _plants(rng, 50):
        q1, q2 = rng.normal(size=3), rng.normal(size=3)
        qd, qd_dot, qd_ddot = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        sigma_q, sigma_beta = rng.normal(size=3), rng.normal()
        k1, k2, k3, k4 = rng.uniform(0.5, 10), rng.uniform(0.5, 10), rng.uniform(10, 200), rng.uniform(5, 30)
        e1, e2 = q1 - qd, q2 - qd_dot
        tau = commanded_force(q1[2], q2[2], *e1, *e2, *sigma_q, *qd_ddot, k1, k2, p)
        u1, u3, beta_c = allocate(*tau, q1[2], p)
        b1, b2 = rng.normal(scale=0.1, size=2)
        beta_c_dot, beta_c_ddot = rng.normal(size=2)
        varsigma = sigma_beta - beta_c_ddot
        u2 = carrier_torque(b1, b2, varsigma, k3, k4, p[3])
        # the platform sees beta = beta^c; the carrier error is (b1, b2) separately
        state = np.r_[q1, q2, beta_c, beta_c_dot + b2]
        dx = forward_dynamics(state, (u1, u2, u3), p, (*sigma_q, sigma_beta))
        np.testing.assert_allclose(dx[3:6] - qd_ddot, -k1 * e1 - k2 * e2, rtol=1e-9, atol=1e-9)
        assert np.isclose(dx[7] - beta_c_ddot, -k3 * b1 - k4 * b2, rtol=1e-10, atol=1e-10)


# --------------------------------------------------------------------------- observer gains

POLE_SETS = [
    ((-1.0, -1.0, -1.0), (3.0, 3.0, 1.0)),          # docs/theory.md §3: rho = (3, 3, 1)
    ((-1.0, -2.0, -3.0), (6.0, 11.0, 6.0)),
    ((-2.0, -2.0, -0.5), (4.5, 6.0, 2.0)),
    ((-1 + 1j, -1 - 1j, -2.0), (4.0, 6.0, 4.0)),    # (s^2 + 2 s + 2)(s + 2)
]


@pytest.mark.parametrize("poles,rho", POLE_SETS, ids=["repeated", "distinct", "double", "complex"])
def test_observer_coefficients_known_answer(poles, rho):
    np.testing.assert_allclose(observer_coefficients(poles), rho, rtol=1e-12)


@pytest.mark.parametrize("poles,rho", POLE_SETS, ids=["repeated", "distinct", "double", "complex"])
@pytest.mark.parametrize("eps", [0.1, 0.01, 0.005, 0.001])
def test_observer_gain_equals_ackermann(poles, rho, eps):
    H = observer_gain(observer_coefficients(poles), eps)
    H_acker = observer_gain_acker(poles, eps)
    np.testing.assert_allclose(H, H_acker, rtol=1e-8)
    np.testing.assert_allclose(H, np.array(rho) / np.array([eps, eps**2, eps**3]), rtol=1e-12)
    # the physical observer error matrix A - H C has the characteristic polynomial of p/eps
    A_err = CHAIN_A - H.reshape(3, 1) @ CHAIN_C
    np.testing.assert_allclose(np.poly(A_err), np.poly(np.array(poles) / eps).real,
                               rtol=1e-9)


@pytest.mark.parametrize("poles,rho", POLE_SETS, ids=["repeated", "distinct", "double", "complex"])
def test_fast_matrix_eigenvalues_are_the_normalized_poles(poles, rho):
    A0 = fast_matrix(observer_coefficients(poles))
    np.testing.assert_allclose(A0, [[-rho[0], 1, 0], [-rho[1], 0, 1], [-rho[2], 0, 0]], rtol=1e-12)
    eig = np.sort_complex(np.linalg.eigvals(A0))
    expected = np.sort_complex(np.array(poles, dtype=complex))
    repeated = len(set(poles)) < 3
    # a triple eigenvalue is a defective (Jordan) block: eigvals is accurate to eps^(1/3)
    np.testing.assert_allclose(eig, expected, atol=1e-4 if repeated else 1e-10)
    # exact: prod(A0 - p_i I) = 0 (Cayley-Hamilton with the pole polynomial)
    prod = np.eye(3, dtype=complex)
    for pole in poles:
        prod = prod @ (A0 - pole * np.eye(3))
    np.testing.assert_allclose(prod, 0, atol=1e-12)


@pytest.mark.parametrize("poles", [(-1.0, 0.0, -1.0), (-1.0, -1.0, 0.5), (-1 + 1j, -1 + 1j, -2.0),
                                   (-1.0, -2.0)])
def test_observer_coefficients_reject_bad_poles(poles):
    with pytest.raises(ConfigError) as err:
        observer_coefficients(poles)
    assert err.value.field == "observer.poles"


# --------------------------------------------------------------------------- EHGO structure


def _consistent_state(sc, t, rng, *, beta_at_command):
    """A plant state and the estimates equal to the true (e1, e2, sigma_q) at time t."""
    args = ehgo_args(sc)
    ref = ReferenceTrajectory(sc.reference)
    d = ref(t)
    q1 = d[0] + rng.normal(scale=0.05, size=3)
    q2 = d[1] + rng.normal(scale=0.2, size=3)
    sig = disturbance_derivatives(t, sc.disturbance.as_array(), 0)[0]
    x = np.zeros(20)
    x[0:3], x[3:6], x[6], x[7] = q1, q2, rng.normal(scale=0.05), rng.normal(scale=0.2)
    x[8:11], x[11:14], x[14:17] = q1 - d[0], q2 - d[1], sig[:3]
    dx = np.zeros(20)
    beta_c = ehgo_closed_loop(t, x, args, dx)[3]
    if beta_at_command:
        x[6] = beta_c
    x[17] = x[6] - beta_c  # beta channel residual zero
    x[18], x[19] = rng.normal(scale=0.2), rng.normal()
    return x, args, d, sig


@pytest.mark.parametrize("force", ["applied", "commanded"])
def test_ehgo_with_exact_estimates_predicts_the_true_error_derivatives(default_sc, force):
    """When the estimates equal the true (e1, e2, sigma_q), (8) says e1' = e2 and
    e2' = f + M^-1 tau + sigma_q - qdd^d: the observer must predict exactly the true
    derivatives. This is erratum 1 of docs/theory.md §4 (the -qdd^d that (9) drops). With
    the commanded force, this holds when beta = beta^c (then tau = tau^c)."""
    sc = default_sc.replace(**{"observer.platform_force": force})
    rng = np.random.default_rng(21)
    for t in rng.uniform(0.2, 9.8, 20):
        x, args, d, sig = _consistent_state(sc, t, rng, beta_at_command=(force == "commanded"))
        dx = np.zeros(20)
        u1, u2, u3, beta_c = ehgo_closed_loop(t, x, args, dx)
        true_e2_dot = dx[3:6] - d[2]
        np.testing.assert_allclose(dx[8:11], x[3:6] - d[1], atol=1e-12)
        np.testing.assert_allclose(dx[11:14], true_e2_dot, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(dx[14:17], 0.0, atol=1e-12)
        # beta channel: residual zero, so beta~1' = beta~2^, beta~2' = u2/I_Q + varsigma^
        assert np.isclose(dx[17], x[18]) and dx[19] == 0.0
        assert np.isclose(dx[18], u2 / sc.plant.I_Q + x[19])
        # the plant part obeys the model with the true disturbance
        ref_dx = forward_dynamics(x[:8], (u1, u2, u3), sc.plant.as_array(), sig)
        np.testing.assert_allclose(dx[:8], ref_dx, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("eps", [0.02, 0.005])
def test_ehgo_injection_gains_are_the_ackermann_gains(default_sc, eps):
    """d(dx)/d(estimate of e1) in each channel is -H of python-control's acker, with
    H = (rho1/eps, rho2/eps^2, rho3/eps^3), as in A - H C. Only the rows of the first and
    third observer states are read: they depend on the estimate of e1 only through the
    output injection."""
    sc = default_sc.replace(**{"observer.eps": eps})
    rng = np.random.default_rng(22)
    x, args, _, _ = _consistent_state(sc, 2.3, rng, beta_at_command=False)
    H = observer_gain_acker(sc.observer.poles, eps)
    for rows, col in (((8, 14), 8), ((9, 15), 9), ((10, 16), 10), ((17, 19), 17)):
        h = 1e-7
        xp, xm = x.copy(), x.copy()
        xp[col] += h
        xm[col] -= h
        dp, dm = np.zeros(20), np.zeros(20)
        ehgo_closed_loop(2.3, xp, args, dp)
        ehgo_closed_loop(2.3, xm, args, dm)
        jac = (dp - dm) / (2 * h)
        np.testing.assert_allclose(jac[list(rows)], -H[[0, 2]], rtol=1e-5)


# --------------------------------------------------------------------------- jets


def test_jets_match_sympy_on_a_composite_function():
    t = sp.Symbol("t")
    x = 0.3 + 1.1 * t - 0.7 * t**2 + 0.2 * t**3
    y = sp.cos(2 * t) + 0.5 * t
    z = 2.0 + sp.sin(t) ** 2

    def f(X, Y, Z, lib):
        atan2 = lib.atan2 if lib is sp else np.arctan2
        return (atan2(lib.sin(X) * Y - 0.3, lib.sqrt(Z) + X**2) * lib.cos(Y) / (Z - 0.5)
                + 3.0 / Z - (1.5 - X) * Y + lib.sqrt(X * X + Z))

    expr = f(x, y, z, sp)
    d1, d2 = sp.diff(expr, t), sp.diff(expr, t, 2)
    for tv in (-0.7, 0.0, 0.4, 1.3, 2.2):
        def jet(e):
            return Jet(float(e.subs(t, tv)), float(sp.diff(e, t).subs(t, tv)), float(sp.diff(e, t, 2).subs(t, tv)))

        out = f(jet(x), jet(y), jet(z), np)
        assert isinstance(out, Jet)
        expected = [float(e.subs(t, tv)) for e in (expr, d1, d2)]
        np.testing.assert_allclose([out.v, out.d1, out.d2], expected, rtol=1e-11, atol=1e-12)


def test_jets_through_the_allocation_match_sympy():
    """beta^c(t) = allocate(tau(t)) differentiated by jets equals sympy's derivative."""
    t = sp.Symbol("t")
    p = np.array([1.5, 0.3, 1.0, 0.03, 0.01, 9.81])
    taus = [0.4 * sp.sin(1.3 * t), 17.0 + 2 * sp.cos(t), 0.3 * t - 0.1 * t**2]
    alpha = 0.2 + 0.5 * sp.sin(0.7 * t)
    c, s, L = sp.cos(alpha), sp.sin(alpha), p[2]
    u3 = taus[0] * c + taus[1] * s + taus[2] / L
    beta = sp.atan2(u3 * c - taus[0], taus[1] - u3 * s)
    u1 = sp.sqrt((u3 * c - taus[0]) ** 2 + (taus[1] - u3 * s) ** 2)
    for tv in (0.0, 0.8, 2.5):
        def jet(e):
            return Jet(*(float(sp.diff(e, t, k).subs(t, tv)) for k in range(3)))

        ju1, ju3, jb = allocate(*(jet(e) for e in taus), jet(alpha), p)
        for j, e in ((ju1, u1), (ju3, u3), (jb, beta)):
            expected = [float(sp.diff(e, t, k).subs(t, tv)) for k in range(3)]
            np.testing.assert_allclose([j.v, j.d1, j.d2], expected, rtol=1e-10, atol=1e-12)
