"""Khalil and Praly's peaking interval: the time to leave, T(eps), and the impulse bound of
every channel, against direct integration."""

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from lrctl.observer import fast_matrix, observer_coefficients
from lrctl.stability.peaking import peaking_time, time_to_leave
from lrctl.stability.singular import InitialCondition

A0 = fast_matrix(observer_coefficients((-1.0, -1.0, -1.0)))


@pytest.mark.parametrize("mu, b", [(-2.0, 3.0), (0.0, 1.5), (1.0, 0.5), (-4.0, 0.5)])
def test_time_to_leave_against_the_comparison_ode(mu, b):
    W0, c = 0.2, 1.0
    T = time_to_leave(W0, c, mu, b)
    sol = scipy.integrate.solve_ivp(lambda t, w: [mu / 2 * w[0] + b], (0.0, 50.0), [W0],
                                    events=lambda t, w: w[0] - 1.0, rtol=1e-11, atol=1e-13)
    hit = sol.t_events[0]
    if hit.size:
        assert T == pytest.approx(hit[0], rel=1e-7)
    else:  # W_inf = -2b/mu <= sqrt(c): never reached
        assert math.isinf(T) and -2 * b / mu <= 1.0
    assert time_to_leave(1.0, c, mu, b) == 0.0


def test_a_worst_case_input_does_not_leave_before_T0():
    """x' = A x + B u with |u| <= U pushing outward as hard as it can: x^T P x stays below c
    until T0 (the sampled trajectory reaches the boundary no earlier)."""
    A = np.array([[0.0, 1.0], [-4.0, -4.0]])
    B = np.array([[0.0], [1.0]])
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -np.eye(2))
    root = np.real(scipy.linalg.sqrtm(P))
    inv = np.linalg.inv(root)
    mu = np.linalg.eigvalsh(inv @ (P @ A + A.T @ P) @ inv)[-1]
    U, c = 3.0, 0.5
    x0 = np.array([0.05, -0.1])
    T0 = time_to_leave(math.sqrt(x0 @ P @ x0), c, mu, np.linalg.norm(root @ B, 2) * U)

    def rhs(_, x):
        g = B.T @ P @ x
        return A @ x + B @ (U * g / np.linalg.norm(g))

    sol = scipy.integrate.solve_ivp(rhs, (0.0, 5.0), x0, events=lambda t, x: x @ P @ x - c,
                                    rtol=1e-10, atol=1e-12)
    first = sol.t_events[0][0] if sol.t_events[0].size else math.inf
    assert 0.0 < T0 <= first


@pytest.mark.parametrize("eps", [1e-2, 1e-3, 1e-4])
def test_T_eps_known_answer_and_the_decay_it_claims(eps):
    P = scipy.linalg.solve_continuous_lyapunov(A0.T, -np.eye(3))
    lam = np.linalg.eigvalsh(P)[-1]
    v = np.array([0.0, 0.084, 0.0])                      # an x~2 error: eta2(0) = x~2/eps
    eta0 = (np.zeros(3), v, np.zeros(3))
    T = peaking_time(eps, P, eta0)
    assert T == pytest.approx(2 * lam * eps * math.log(math.sqrt(v @ P @ v) / eps**2), rel=1e-12)
    for t in (T, 1.5 * T):   # the homogeneous solution is within eps from T(eps) on
        eta = scipy.linalg.expm(A0 * t / eps) @ (v / eps)
        assert math.sqrt(eta @ P @ eta) <= eps * (1 + 1e-9)
    assert peaking_time(2 * eps, P, eta0) > T             # it shrinks with eps


@pytest.mark.parametrize("channel", range(4))
def test_impulse_bound_covers_every_channel(channel):
    """An x~2 (or x~3) error in any of the four channels has a finite L1 injection, at least
    the integral of the homogeneous solution at every eps <= eps_bar; an x~1 error does not."""
    A_f = np.kron(np.eye(4), A0)
    S = np.zeros((1, 12))
    S[0, 3 * channel:3 * channel + 3] = (2.0, 1.0, 0.5)
    for k, value in ((1, 0.084), (0, 0.3)):
        eta0 = [np.zeros(12) for _ in range(3)]
        eta0[k][3 * channel + (2 - k)] = value
        ic = InitialCondition(x0=np.zeros(8), eta0=tuple(eta0))
        bound = ic.impulse(S, A_f, 0.01)
        assert 0.0 < bound < math.inf
        for eps in (0.01, 0.003):
            eta = sum(v * eps ** (-j) for j, v in enumerate(eta0))
            t = np.linspace(0.0, 60 * eps, 6001)
            step = scipy.linalg.expm(A_f * (t[1] - t[0]) / eps)
            vals, x = [], eta
            for _ in t:
                vals.append(abs((S @ x)[0]))
                x = step @ x
            assert scipy.integrate.trapezoid(vals, t) <= bound * (1 + 1e-3)
    eta0 = [np.zeros(12) for _ in range(3)]
    eta0[2][3 * channel] = 0.01                          # x~1: grows like 1/eps
    assert math.isinf(InitialCondition(x0=np.zeros(8), eta0=tuple(eta0)).impulse(S, A_f, 0.01))
