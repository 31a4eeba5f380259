"""The cross-term LMI (lrctl.stability.singular.cross_term): its form is the derivative of
V_eps along the system, its three vertices are the Bernstein coefficients of the interval,
and what it certifies holds at every eps of the interval, in eigenvalues and in simulation."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import scipy.integrate

from lrctl.scenario import load
from lrctl.stability.singular import (ConstantBound, DomainFactor, InitialCondition, NormBound,
                                      SingularSystem, level_in_domain, lmi_eps_star)
from lrctl.stability.singular.cross_term import (CrossTermOptions, balanced, bernstein_coefficients,
                                                 cross_form, extended, form_size, vertex_values)
from lrctl.stability.singular.lmi_form import LMICertificate

ROOT = Path(__file__).resolve().parents[1]


def _random_system(rng, n=2, N=3):
    """A system with every kind of term the form handles: slow and fast, on x and on eta,
    norm-bounded and exact (eps power 0 and 1), a slow and a fast constant input."""
    A_x = -np.eye(n) + 0.3 * rng.standard_normal((n, n))
    A_f = -np.eye(N) + 0.3 * np.triu(rng.standard_normal((N, N)), 1)

    def term(label, enters, acts_on, exact=False, power=0):
        rows, cols = (n if enters == "slow" else N), (n if acts_on == "x" else N)
        return NormBound(label, enters, rng.standard_normal((rows, 1)), acts_on,
                         rng.standard_normal((1, cols)), float(rng.uniform(0.2, 1.0)), "", "analytic",
                         exact, power)

    terms = [term("slow_eta", "slow", "eta"), term("slow_exact1", "slow", "eta", True, 1),
             term("fast_x", "fast", "x"), term("fast_exact0", "fast", "x", True, 0),
             term("slow_x_exact0", "slow", "x", True, 0), term("fast_eta", "fast", "eta")]
    inputs = (ConstantBound("w_slow", "slow", rng.standard_normal((n, 1)), 0.3, "", "analytic"),
              ConstantBound("w_fast", "fast", rng.standard_normal((N, 2)), 0.2, "", "analytic"))
    domain = (DomainFactor("ball", np.eye(n), np.eye(n), 1.0),)
    return SingularSystem(A_x=A_x, A_f=A_f, terms=lambda eps: terms, constant_inputs=inputs,
                          domain=domain, initial=InitialCondition(np.zeros(n), (np.zeros(N),)))


def test_form_is_the_derivative_of_V_along_the_system():
    """y^T M(eps) y = V_eps' + alpha V_eps + S-procedure terms - sigma |w|^2, with V_eps' from
    the vector field itself (exact terms substituted, fast inputs scaled by b)."""
    rng = np.random.default_rng(3)
    system = _random_system(rng)
    n, N, b = system.n, system.N, 0.2
    terms = system.terms_at(b)
    for _ in range(5):
        P = np.cov(rng.standard_normal((n, 3 * n)))
        Q = np.cov(rng.standard_normal((N, 3 * N)))
        Nm = rng.standard_normal((n, N))
        free = [t for t in terms if not t.exact]
        taus, sigmas = rng.uniform(0.1, 2.0, len(free)), rng.uniform(0.1, 2.0, 2)
        eps, alpha = float(rng.uniform(0.05, b)), float(rng.uniform(0.1, 1.0))
        M = cross_form(system, terms, P, Nm, Q, taus, sigmas, eps, alpha, b)
        assert M.shape == (form_size(system, terms),) * 2
        y = rng.standard_normal(M.shape[0])
        x, eta = y[:n], y[n:n + N]
        dx, deta = system.A_x @ x, system.A_f @ eta / eps
        start, spro = n + N, 0.0
        for t, tau in zip(free, taus):
            u = y[start:start + t.input_matrix.shape[1]]
            start += u.size
            v = x if t.acts_on == "x" else eta
            scale = 1.0 if t.enters == "slow" else b
            if t.enters == "slow":
                dx = dx + t.input_matrix @ u
            else:
                deta = deta + t.input_matrix @ (u / b)
            spro += tau * ((scale * t.gain) ** 2 * np.sum((t.selector @ v) ** 2) - u @ u)
        for t in terms:
            if t.exact:
                v = x if t.acts_on == "x" else eta
                phi = (eps / b) ** t.eps_power * t.gain * (t.selector @ v)
                if t.enters == "slow":
                    dx = dx + t.input_matrix @ phi
                else:
                    deta = deta + t.input_matrix @ phi
        for c, sigma in zip(system.constant_inputs, sigmas):
            u = y[start:start + c.input_matrix.shape[1]]
            start += u.size
            if c.enters == "slow":
                dx = dx + c.input_matrix @ u
            else:
                deta = deta + c.input_matrix @ (u / b)
            spro -= sigma * (u @ u)
        V = x @ P @ x + 2 * eps * x @ Nm @ eta + eps * eta @ Q @ eta
        dV = 2 * (P @ x + eps * Nm @ eta) @ dx + 2 * (eps * Nm.T @ x + eps * Q @ eta) @ deta
        assert y @ M @ y == pytest.approx(dV + alpha * V + spro, rel=1e-10, abs=1e-10)


def test_vertices_are_the_bernstein_coefficients_of_the_interval():
    """M(eps) = M0 + eps M1 + eps^2 M2 on [a, b]: the forms at the three vertices are the
    Bernstein coefficients recovered from M(a), M(mid), M(b), and M(eps) is their convex
    combination with the Bernstein weights."""
    rng = np.random.default_rng(5)
    M0, M1, M2 = (rng.standard_normal((4, 4)) for _ in range(3))
    a, b = 0.08, 0.11

    def M(e):
        return M0 + e * M1 + e * e * M2

    C = bernstein_coefficients(M(a), M(0.5 * (a + b)), M(b))
    for C_j, (t1, t2) in zip(C, vertex_values(a, b)):
        assert np.allclose(C_j, M0 + t1 * M1 + t2 * M2, rtol=1e-12, atol=1e-12)
    for s in rng.uniform(0.0, 1.0, 7):
        weights = ((1 - s) ** 2, 2 * s * (1 - s), s * s)
        assert np.allclose(sum(w * C_j for w, C_j in zip(weights, C)), M(a + (b - a) * s))


K3, K4, H, B0 = 100.0, 20.0, np.array([3.0, 1.0]), 1e-3
A0 = np.array([[-3.0, 1.0, 0.0], [-3.0, 0.0, 1.0], [-1.0, 0.0, 0.0]])


def _carrier_like_system():
    """The carrier channel's shape: beta~'' = -k3 beta~1 - k4 beta~2 + k3 eps^2 eta1 (a norm
    bound) + k4 eps eta2 + eta3 (exact), eps eta' = A0 eta + eps e3 (h beta~ + w) with the
    jerk's linear part h beta~ exact and |w| <= b0, on |beta~| <= 1."""
    G, e3 = np.array([[0.0], [1.0]]), np.array([[0.0], [0.0], [1.0]])

    def terms(eps):
        return [NormBound("eta1", "slow", G, "eta", np.array([[1.0, 0.0, 0.0]]), K3 * eps * eps,
                          "", "analytic"),
                NormBound("eta2", "slow", G, "eta", np.array([[0.0, 1.0, 0.0]]), K4 * eps, "",
                          "analytic", True, 1),
                NormBound("eta3", "slow", G, "eta", np.array([[0.0, 0.0, 1.0]]), 1.0, "",
                          "analytic", True, 0),
                NormBound("jerk", "fast", e3, "x", H[None, :], 1.0, "", "analytic", True, 0)]

    return SingularSystem(
        A_x=np.array([[0.0, 1.0], [-K3, -K4]]), A_f=A0, terms=terms,
        constant_inputs=(ConstantBound("w", "fast", e3, B0, "", "analytic"),),
        domain=(DomainFactor("ball", np.eye(2), np.eye(2), 1.0),),
        initial=InitialCondition(np.array([0.01, 0.0]), (np.zeros(3),)))


@pytest.fixture(scope="module")
def small_extension():
    system = _carrier_like_system()
    lmi = lmi_eps_star(system, eps_hi=10.0, tol=0.01)
    calls = []
    out = extended(system, lmi, CrossTermOptions(30, progress=lambda *a: calls.append(a)),
                   eps_hi=10.0)
    # one per solve, counted over the whole chain (a last piece that certifies nothing spends some too)
    assert calls == [(k, 30) for k in range(1, len(calls) + 1)]
    assert sum(p.solves for p in (out.extension, *out.chain)) <= len(calls) <= 30
    return system, lmi, out


def test_extension_certifies_beyond_the_block_diagonal_lmi(small_extension):
    system, lmi, out = small_extension
    ext = out.extension
    assert lmi.feasible and ext is not None
    assert ext.a == lmi.eps_star < ext.b == out.eps_star and ext.rho < 1.0
    assert "cross-term LMI" in out.reason and np.array_equal(out.P_x, lmi.P_x)


def test_extension_holds_at_every_eps_of_its_interval(small_extension):
    """A dense grid of eps in [a, b] (not only the vertices): M(eps) < 0 by eigenvalues, and
    the level (V(0), gamma_w/alpha) below c_max of the Schur complement at b."""
    system, _, out = small_extension
    ext = out.extension
    terms = system.terms_at(ext.b)
    for eps in np.linspace(ext.a, ext.b, 41):
        M = cross_form(system, terms, ext.P_x, ext.N, ext.Q, ext.multipliers, ext.input_multipliers,
                       float(eps), ext.rate, ext.b)
        assert np.linalg.eigvalsh(M)[-1] < 0.0, eps
    P_s = ext.P_x - ext.b * ext.N @ np.linalg.solve(ext.Q, ext.N.T)
    c_max, _ = level_in_domain(system.domain, P_s)
    x0 = system.initial.x0
    gamma = ext.input_multipliers[0] * (ext.b * B0) ** 2
    assert max(x0 @ ext.P_x @ x0, gamma / ext.rate) < c_max


@pytest.mark.parametrize("where", [0.0, 0.5, 1.0])
def test_simulations_on_the_interval_stay_in_the_certified_level(small_extension, where):
    """The system itself at eps in [a, b], with the input pushing as hard as it may
    (w = b0 sign(eta3)): V_eps stays below the certified level and x inside Omega."""
    _, _, out = small_extension
    ext = out.extension
    eps = ext.a + where * (ext.b - ext.a)

    def field(t, z):
        x, eta = z[:2], z[2:]
        w = B0 * (1.0 if eta[2] >= 0.0 else -1.0)
        dx = np.array([x[1], -K3 * x[0] - K4 * x[1] + K3 * eps**2 * eta[0] + K4 * eps * eta[1] + eta[2]])
        deta = A0 @ eta / eps + np.array([0.0, 0.0, H @ x + w])
        return np.concatenate([dx, deta])

    sol = scipy.integrate.solve_ivp(field, (0.0, 10.0), [0.01, 0.0, 0.0, 0.0, 0.0], max_step=0.01,
                                    rtol=1e-9, atol=1e-12)
    assert sol.success
    x, eta = sol.y[:2], sol.y[2:]
    V = (np.einsum("it,ij,jt->t", x, ext.P_x, x) + 2 * eps * np.einsum("it,ij,jt->t", x, ext.N, eta)
         + eps * np.einsum("it,ij,jt->t", eta, ext.Q, eta))
    level = ext.rho * ext.level   # max(V(0), gamma_w / alpha)
    assert np.max(V) <= level * (1 + 1e-6) and np.max(np.linalg.norm(x, axis=0)) < 1.0


def test_the_balanced_system_is_a_congruence_of_the_same_form():
    """Each non-exact term's input posed as a phi (input G/a, gain a g): the balanced form with
    multipliers tau' is T M T of the plain form with tau' a^2, T = 1/a on the term's rows
    (so the two certify the same systems), the products G g unchanged, a fixed in eps."""
    rng = np.random.default_rng(11)
    system = _random_system(rng)
    b = 0.2
    posed, scales = balanced(system, b)
    plain, bal = system.terms_at(b), posed.terms_at(b)
    free = [t for t in plain if not t.exact]
    assert set(scales) == {t.label for t in free}
    for p, q in zip(plain, bal):
        assert np.allclose(p.input_matrix * p.gain, q.input_matrix * q.gain)
        assert p.exact or np.allclose(p.input_matrix, q.input_matrix * scales[p.label])
    assert np.array_equal(posed.terms_at(0.05)[0].input_matrix, bal[0].input_matrix)
    n, N = system.n, system.N
    P, Q = np.cov(rng.standard_normal((n, 3 * n))), np.cov(rng.standard_normal((N, 3 * N)))
    Nm = rng.standard_normal((n, N))
    taus, sigmas = rng.uniform(0.1, 2.0, len(free)), rng.uniform(0.1, 2.0, 2)
    a = np.array([scales[t.label] for t in free])
    T = np.ones(form_size(system, plain))
    row = n + N
    for t, scale in zip(free, a):
        T[row:row + t.input_matrix.shape[1]] = 1.0 / scale
        row += t.input_matrix.shape[1]
    for eps in (0.05, 0.2):
        M_bal = cross_form(posed, bal, P, Nm, Q, taus, sigmas, eps, 0.5, b)
        M_plain = cross_form(system, plain, P, Nm, Q, taus * a**2, sigmas, eps, 0.5, b)
        assert np.allclose(M_bal, T[:, None] * M_plain * T[None, :], rtol=1e-12, atol=1e-12)


def test_a_chain_must_follow_its_extension(small_extension):
    _, _, out = small_extension
    ext = out.extension
    later = dataclasses.replace(ext, a=ext.b, b=2.0 * ext.b)
    with pytest.raises(ValueError, match="end of its last interval"):
        dataclasses.replace(out, chain=(later,))
    with pytest.raises(ValueError, match="end to start"):
        dataclasses.replace(out, eps_star=later.b, chain=(dataclasses.replace(later, a=1.5 * ext.b),))
    assert dataclasses.replace(out, eps_star=later.b, chain=(later,)).chain == (later,)
    assert isinstance(out, LMICertificate)


def test_options_are_checked():
    with pytest.raises(ValueError, match="max_solves"):
        CrossTermOptions(0)
    with pytest.raises(ValueError, match="columns"):
        CrossTermOptions(5, (1, 1))


def test_certifiable_extension_holds_on_a_dense_eps_grid(verified):
    """analysis/certifiable.toml asks for the extension: eps* (LMI) is the end of its chain of
    intervals, which follow each other from the block-diagonal eps*, and each interval's form
    (in the system's own coordinates and the plain posing of its terms, terms at its b, with
    the multipliers as stored) is negative definite on a dense grid of eps, not only at the
    three vertices: the balanced solves re-checked independently of the balance."""
    cert = verified(load(ROOT / "analysis" / "certifiable.toml"))
    lmi, system = cert.plant.lmi, cert.plant.system
    pieces = (lmi.extension, *lmi.chain)
    assert lmi.extension is not None and len(lmi.chain) >= 1
    assert cert.eps_star.lmi == lmi.eps_star == pieces[-1].b
    assert all(p.a < p.b == q.a for p, q in zip(pieces, pieces[1:]))
    for piece in pieces:
        terms = system.terms_at(piece.b)
        for eps in np.linspace(piece.a, piece.b, 9):
            M = cross_form(system, terms, piece.P_x, piece.N, piece.Q, piece.multipliers,
                           piece.input_multipliers, float(eps), piece.rate, piece.b)
            assert np.linalg.eigvalsh(M)[-1] < 0.0, (piece.a, eps)
        assert piece.N[:, [c for c in range(system.N) if c not in piece.columns]].any() == False  # noqa: E712
