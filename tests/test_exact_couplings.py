"""Exact linear couplings in the bounded LMI (lrctl.stability.singular.exact).

The substitution is checked against the derivative of V computed directly along the
linear system, and the whole-interval claim against the physical form at many eps below
the certified one.
"""

import numpy as np
import pytest

from lrctl.observer import fast_matrix
from lrctl.stability.singular import (ConstantBound, DomainFactor, InitialCondition, NormBound,
                                      SingularSystem, derivative_form, khalil_eps_star,
                                      lmi_eps_star)
from lrctl.stability.singular.exact import restrict, vertices

A_X = np.array([[0.0, 1.0], [-4.0, -4.0]])
A_F = fast_matrix((3.0, 3.0, 1.0))
ETA3 = np.array([[0.0], [0.0], [1.0]])
X2 = np.array([[0.0], [1.0]])


def _terms(eps_bar, exact=True):
    """x2' gets -5 eps eta2 + eta3 exactly, eta3' gets -60 x1 exactly, and a norm bound."""
    return [
        NormBound("inject_eta2", "slow", X2, "eta", np.array([[0.0, -1.0, 0.0]]), 5.0 * eps_bar,
                  "-5 eps eta2", "analytic", exact, int(exact)),
        NormBound("inject_eta3", "slow", X2, "eta", np.array([[0.0, 0.0, 1.0]]), 1.0,
                  "eta3", "analytic", exact),
        NormBound("jacobian", "fast", ETA3, "x", np.array([[-1.0, 0.0]]), 60.0,
                  "-60 x1", "analytic", exact),
        NormBound("residual", "fast", ETA3, "x", np.eye(2), 0.05, "|r| <= 0.05 |x|", "sampled"),
    ]


def _system(exact=True):
    return SingularSystem(
        A_X, A_F, lambda e: _terms(e, exact), name="toy with exact couplings",
        constant_inputs=(ConstantBound("w", "fast", ETA3, 0.01, "|w| <= 0.01", "analytic"),),
        domain=(DomainFactor("ball", np.eye(2), np.eye(2), 1.0),),
        initial=InitialCondition(np.array([0.1, 0.0]), (np.zeros(3),)))


def test_restriction_is_the_derivative_along_the_linear_system():
    rng = np.random.default_rng(0)
    eps_bar, eps, alpha = 0.1, 0.04, 0.3
    terms = _terms(eps_bar)
    system = _system()
    Q = rng.standard_normal((2, 2))
    P_x = Q @ Q.T + np.eye(2)
    Q = rng.standard_normal((3, 3))
    P_f = eps * (Q @ Q.T + np.eye(3))
    tau = 2.5
    taus = np.array([0.0, 0.0, 0.0, tau])
    M = derivative_form(system, terms, P_x, P_f, taus, eps, sigmas=[0.0], alpha=alpha)
    t = eps / eps_bar
    (lam,) = [v for v in vertices(terms) if v[0] == 0.0]
    M0, rows = restrict(M, terms, 2, 3, lam)
    (lam,) = [v for v in vertices(terms) if v[0] == 1.0]
    M1, _ = restrict(M, terms, 2, 3, lam)
    M_t = (1.0 - t) * M0 + t * M1   # affine in lam
    for _ in range(5):
        x, eta, r, w = (rng.standard_normal(2), rng.standard_normal(3), rng.standard_normal(1),
                        rng.standard_normal(1))
        x_dot = A_X @ x + X2[:, 0] * (-5.0 * eps * eta[1] + eta[2])
        eta_dot = A_F @ eta / eps + ETA3[:, 0] * (-60.0 * x[0] + r[0] + w[0])
        V_dot = 2.0 * x @ P_x @ x_dot + 2.0 * eta @ P_f @ eta_dot
        V = x @ P_x @ x + eta @ P_f @ eta
        direct = V_dot + alpha * V + tau * (0.05**2 * x @ x - r @ r)
        y = np.concatenate([x, eta, r, w])
        assert y @ M_t @ y == pytest.approx(direct, rel=1e-10)
    assert rows.size == M.shape[0] - 3   # the three exact one-dimensional inputs are gone


def test_vertices():
    assert [v.tolist() for v in vertices(_terms(0.1))] == [[0.0, 1.0, 1.0, 1.0],
                                                           [1.0, 1.0, 1.0, 1.0]]
    assert [v.tolist() for v in vertices(_terms(0.1)[1:])] == [[1.0, 1.0, 1.0]]
    assert [v.tolist() for v in vertices(_terms(0.1, exact=False))] == [[1.0] * 4]
    with pytest.raises(ValueError, match="eps_power"):
        NormBound("bad", "slow", X2, "eta", np.eye(3), 1.0, "", "analytic", False, 1)
    with pytest.raises(ValueError, match="eps_power"):
        NormBound("bad", "slow", X2, "eta", np.eye(3), 1.0, "", "analytic", True, 2)


@pytest.fixture(scope="module")
def certificates():
    return lmi_eps_star(_system(), eps_hi=1.0, tol=0.01), \
        lmi_eps_star(_system(exact=False), eps_hi=1.0, tol=0.01)


def test_exact_certificate_holds_on_the_whole_interval(certificates):
    """The certificate at eps* is re-checked on the physical form at eps from eps*/1000 to
    eps*, with the exact couplings at their value at that eps (not at a vertex). (Checked
    at the vertex t = 1 alone, this toy's LMI certifies 0.22 where the interval holds up
    to about 0.117, and this test catches it at eps = 0.0029.)"""
    cert, _ = certificates
    assert cert.feasible
    system, es = _system(), cert.eps_star
    terms = system.terms_at(es)
    taus = np.array([tau for _, tau in cert.multipliers])
    taus[[t.exact for t in terms]] = 0.0
    sigmas = np.array([s for _, s in cert.input_multipliers])
    for eps in es * np.geomspace(1e-3, 1.0, 25):
        M = derivative_form(system, terms, cert.P_x, cert.P_f, taus, eps, sigmas=sigmas,
                            alpha=cert.rate)
        lam = np.array([(eps / es) ** t.eps_power if t.exact else 1.0 for t in terms])
        M_eps, _ = restrict(M, terms, 2, 3, lam)
        assert np.linalg.eigvalsh(M_eps)[-1] < 0.0, eps


def test_exact_couplings_certify_more_than_their_norm_bounds(certificates):
    """The same couplings as norm bounds lose their sign: the loop x1 -> eta3 -> x2 of gain
    60 is then a small-gain loop; exact, it is part of a stable linear system. Khalil's
    scalar bound, which bounds everything, stays below both."""
    exact, bounded = certificates
    assert exact.eps_star > bounded.eps_star
    assert khalil_eps_star(_system()).eps_star <= bounded.eps_star * 1.01
