"""Couplings inside the fast subsystem at its own rate (``NormBound(enters="fast_rate")``).

A one-way cascade of two fast subsystems, ``eps eta1' = A0 eta1 + eps B w`` (an EHGO error)
and ``eps eta2' = A_z eta2 + E phi`` with ``|phi| <= g |eta1_3|`` (a filter at the observer's
speed driven by the observer's error), the filter's output reaching the slow state. The
tests: the derivative form against ``V'`` computed from the vector field, the split
``F(1/eps) = F0 + F1 / eps`` the certificate of the interval rests on, the LMI's answer
re-checked on the interval and simulated with the worst coupling, Khalil's ``alpha2``, the
small-gain limit, and the engines that refuse such a system instead of ignoring it.
"""

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from lrctl.observer import fast_matrix, observer_coefficients
from lrctl.stability.singular import (ConstantBound, DomainFactor, InitialCondition, NormBound,
                                      SingularSystem, derivative_form, khalil_eps_star,
                                      level_in_domain, lmi_eps_star)
from lrctl.stability.singular.cross_term import CrossTermOptions, extended
from lrctl.stability.singular.lmi_form import fast_part

A0 = fast_matrix(observer_coefficients((-1.0, -1.0, -1.0)))
C_FILTER = 2.0
A_Z = np.array([[0.0, 1.0], [-C_FILTER**2, -2.0 * C_FILTER]])
A_X = np.array([[0.0, 1.0], [-4.0, -4.0]])
THETA, G_NU, B0 = 1.0, 0.5, 1.0
N = 5


def _rows(n, rows):
    out = np.zeros((n, len(rows)))
    out[list(rows), range(len(rows))] = 1.0
    return out


def cascade(g=G_NU, *, x0=(0.2, 0.0), eta0=(np.zeros(N),), theta=THETA, back=0.0):
    """Slow ``x' = A_x x + theta zeta1 e2``; fast ``eta = (eta1 (3), zeta (2))`` with
    ``eps zeta2' += C^2 phi``, ``|phi| <= g |eta1_3|``, and ``|w| <= B0`` into ``eta1_3``;
    held to the unit ball of x. ``back > 0`` closes the cascade into a loop:
    ``eps eta1_3' += psi``, ``|psi| <= back |zeta1|``."""
    A_f = scipy.linalg.block_diag(A0, A_Z)

    def terms(eps_bar):
        out = [NormBound("zeta_to_x", "slow", _rows(2, [1]), "eta", _rows(N, [3]).T, theta,
                         "x2' gets theta zeta1", "analytic"),
               NormBound("nu", "fast_rate", C_FILTER**2 * _rows(N, [4]), "eta",
                         _rows(N, [2]).T, g, "eps zeta2' gets C^2 phi", "analytic")]
        if back:
            out.append(NormBound("back", "fast_rate", _rows(N, [2]), "eta", _rows(N, [3]).T,
                                 back, "eps eta1_3' gets psi", "analytic"))
        return out

    return SingularSystem(
        A_x=A_X, A_f=A_f, terms=terms, name="cascade",
        constant_inputs=(ConstantBound("w", "fast", _rows(N, [2]), B0, "|w| <= B0", "analytic"),),
        domain=(DomainFactor("ball", np.eye(2), np.eye(2), 1.0),),
        initial=InitialCondition(np.array(x0), eta0))


@pytest.fixture(scope="module")
def certified():
    system = cascade()
    return system, lmi_eps_star(system, eps_hi=10.0), khalil_eps_star(system, eps_hi=10.0)


def _vector_field(system, terms, x, eta, phis, eps):
    """``(x', eta')`` of the comparison system with the coupling values ``phis``."""
    dx, deta = system.A_x @ x, system.A_f @ eta / eps
    for t, phi in zip(terms, phis):
        if t.enters == "slow":
            dx = dx + t.input_matrix @ phi
        elif t.enters == "fast":
            deta = deta + t.input_matrix @ phi
        else:
            deta = deta + t.input_matrix @ phi / eps
    return dx, deta


def test_derivative_form_is_v_dot_plus_the_s_procedure():
    rng = np.random.default_rng(3)
    system = cascade()
    terms = system.terms_at(0.1)
    for eps in (0.3, 0.05, 1e-3):
        A = rng.normal(size=(2, 2))
        B = rng.normal(size=(N, N))
        P_x, P_f = A @ A.T + np.eye(2), B @ B.T + np.eye(N)
        taus = rng.uniform(0.1, 2.0, len(terms))
        F = derivative_form(system, terms, P_x, P_f, taus, eps)
        for _ in range(5):
            x, eta = rng.normal(size=2), rng.normal(size=N)
            phis = [rng.normal(size=t.input_matrix.shape[1]) for t in terms]
            dx, deta = _vector_field(system, terms, x, eta, phis, eps)
            v_dot = 2 * x @ P_x @ dx + 2 * eta @ P_f @ deta
            s_proc = sum(tau * (t.gain**2 * np.sum((t.selector @ (x if t.acts_on == "x" else eta))**2)
                                - phi @ phi) for t, tau, phi in zip(terms, taus, phis))
            z = np.concatenate([x, eta, *phis])
            assert z @ F @ z == pytest.approx(v_dot + s_proc, rel=1e-10, abs=1e-9)


def test_fast_part_is_what_scales_with_one_over_eps():
    """``F(1/eps') = F(1/eps) + (1/eps' - 1/eps) F1`` with the fast_rate multiplier scaled as
    ``tau_r eps / eps'`` (the multiplier ``t_r / eps`` of the certificate's interval)."""
    rng = np.random.default_rng(5)
    system = cascade()
    terms = system.terms_at(0.1)
    A, B = rng.normal(size=(2, 2)), rng.normal(size=(N, N))
    P_x, P_f = A @ A.T + np.eye(2), B @ B.T + np.eye(N)
    taus = np.array([0.7, 1.3])
    eps, eps2 = 0.05, 0.01
    rate = np.array([t.enters == "fast_rate" for t in terms])
    F_a = derivative_form(system, terms, P_x, P_f, taus, eps)
    F_b = derivative_form(system, terms, P_x, P_f, np.where(rate, taus * eps / eps2, taus), eps2)
    F1 = fast_part(system, terms, P_f, taus, eps)
    rows = np.r_[2:2 + N, 2 + N + 1]          # eta, then the fast_rate term's phi
    expected = np.zeros_like(F_a)
    expected[np.ix_(rows, rows)] = (1 / eps2 - 1 / eps) * F1
    np.testing.assert_allclose(F_b - F_a, expected, rtol=1e-10, atol=1e-8)


def test_certificate_is_rechecked_on_the_whole_interval(certified):
    system, cert, khalil = certified
    assert cert.feasible and cert.bounded and 0.0 <= khalil.eps_star <= cert.eps_star
    terms = system.terms_at(cert.eps_star)
    taus = np.array([tau for _, tau in cert.multipliers])
    sigmas = np.array([s for _, s in cert.input_multipliers])
    rate = np.array([t.enters == "fast_rate" for t in terms])
    assert np.linalg.eigvalsh(fast_part(system, terms, cert.P_f, taus, cert.eps_star))[-1] < 0
    for eps in np.geomspace(1e-4, 1.0, 9) * cert.eps_star:
        scaled = np.where(rate, taus * cert.eps_star / eps, taus)
        M = derivative_form(system, terms, cert.P_x, cert.P_f, scaled, eps, sigmas=sigmas,
                            alpha=cert.rate)
        assert np.linalg.eigvalsh(M)[-1] < 0
    c_max, _ = level_in_domain(system.domain, cert.P_x)
    assert max(cert.initial_level, cert.ultimate_level) < c_max


def test_the_coupling_matters(certified):
    """Without the cascade term the same system certifies more, with a stronger one less (a
    one-way cascade stays certifiable at any gain: the downstream weight can shrink); closed
    into a loop with a loop gain far above one, the fast subsystem's small-gain condition
    ``F1 <= 0`` fails and neither engine certifies anything (a linear loop with that gain is
    unstable at every eps)."""
    system, cert, _ = certified
    loose = dataclasses.replace(system, terms=lambda e: system.terms_at(e)[:1])
    assert lmi_eps_star(loose, eps_hi=10.0).eps_star > 1.02 * cert.eps_star
    assert lmi_eps_star(cascade(g=10 * G_NU), eps_hi=10.0).eps_star < cert.eps_star
    looped = cascade(back=10.0)
    assert not lmi_eps_star(looped, eps_hi=10.0).feasible
    k = khalil_eps_star(looped, eps_hi=10.0)
    assert not k.feasible and k.alpha2 <= 0.0 and "alpha2" in k.message
    A_f = looped.A_f.copy()
    A_f[4, 2] += C_FILTER**2 * G_NU
    A_f[2, 3] += 10.0
    assert np.max(np.linalg.eigvals(A_f).real) > 0     # that loop, linear: unstable


def test_khalil_charges_the_coupling_to_alpha2():
    system = cascade()
    k = khalil_eps_star(system, eps_hi=10.0)
    P_f = scipy.linalg.solve_continuous_lyapunov(system.A_f.T, -np.eye(N))
    t = system.terms_at(1.0)[1]
    c = 2 * np.linalg.norm(P_f @ t.input_matrix, 2) * t.gain * np.linalg.norm(t.selector, 2)
    assert k.alpha2 == pytest.approx(1.0 - c, rel=1e-9)
    assert dict((label, role) for label, role, _ in k.contributions)["nu"] == "alpha2"


def _simulate(system, cert, eps, sign):
    """The linear cascade with phi = sign g eta1_3 and the input that pushes V up hardest,
    RK4 over 6 s; returns (max V, max |x|^2)."""
    A_f = system.A_f.copy()
    A_f[4, 2] += sign * C_FILTER**2 * G_NU
    A = scipy.linalg.block_diag(A_X, A_f / eps)
    A[1, 2 + 3] += THETA
    P = scipy.linalg.block_diag(cert.P_x, cert.P_f)
    E = np.zeros(2 + N)
    E[2 + 2] = 1.0
    z = np.concatenate([system.initial.x0, system.initial.eta0[0]])
    dt = eps / 40.0
    worst_V = worst_x = 0.0
    for _ in range(int(6.0 / dt)):
        def f(v):
            return A @ v + E * B0 * (np.sign(v @ P @ E) or 1.0)
        k1 = f(z)
        k2 = f(z + 0.5 * dt * k1)
        k3 = f(z + 0.5 * dt * k2)
        k4 = f(z + dt * k3)
        z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        worst_V, worst_x = max(worst_V, z @ P @ z), max(worst_x, z[:2] @ z[:2])
    return worst_V, worst_x


@pytest.mark.parametrize("fraction, sign", [(1.0, 1.0), (1.0, -1.0), (0.3, 1.0)])
def test_the_loop_stays_in_the_certified_level(certified, fraction, sign):
    system, cert, _ = certified
    eps = fraction * cert.eps_star
    worst_V, worst_x = _simulate(system, cert, eps, sign)
    assert worst_V <= max(cert.initial_level, cert.ultimate_level) * (1 + 1e-6)
    assert worst_x <= 1.0


def test_peaking_with_a_fast_rate_coupling_is_refused():
    eta0 = (np.zeros(N), np.array([0.0, 0.1, 0.0, 0.0, 0.0]))   # an error in x~2 peaks
    cert = lmi_eps_star(cascade(eta0=eta0), eps_hi=10.0)
    assert not cert.feasible and "couplings at the fast rate (nu)" in cert.reason
    assert "impulse bound" in cert.reason


def test_cross_term_extension_is_not_run_and_says_why(certified):
    system, cert, _ = certified
    out = extended(system, cert, CrossTermOptions(5, (2,)), eps_hi=10.0)
    assert out.eps_star == cert.eps_star and out.extension is None
    assert "cross-term LMI was not run" in out.reason and "nu" in out.reason


@pytest.mark.parametrize("kwargs, match", [
    (dict(acts_on="x", selector=np.eye(2)), "acts on eta"),
    (dict(exact=True), "acts on eta"),
])
def test_fast_rate_terms_are_norm_bounds_on_eta(kwargs, match):
    base = dict(label="t", enters="fast_rate", input_matrix=np.ones((N, 1)), acts_on="eta",
                selector=np.eye(N), gain=1.0, formula="", method="analytic")
    with pytest.raises(ValueError, match=match):
        NormBound(**{**base, **kwargs})


def test_a_constant_input_cannot_enter_at_the_fast_rate():
    with pytest.raises(ValueError, match="enters must be one of"):
        ConstantBound("w", "fast_rate", np.ones((N, 1)), 1.0, "", "analytic")


def test_global_lmi_takes_the_coupling():
    """Without a domain (the global LMI) the same coupling is posed and re-checked too."""
    system = dataclasses.replace(cascade(), constant_inputs=(), domain=(), initial=None)
    cert = lmi_eps_star(system, eps_hi=10.0)
    assert cert.feasible and not cert.bounded
    terms = system.terms_at(cert.eps_star)
    taus = np.array([tau for _, tau in cert.multipliers])
    assert np.linalg.eigvalsh(fast_part(system, terms, cert.P_f, taus, cert.eps_star))[-1] < 0
    assert math.isfinite(cert.eps_star)
