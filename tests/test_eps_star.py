"""eps*: the exact validation case, Khalil's bound and the LMI certificate."""

import math

import numpy as np
import pytest
import scipy.linalg
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from lrctl.exceptions import ConfigError
from lrctl.observer import fast_matrix, observer_coefficients
from lrctl.stability.singular import (ConstantBound, DomainFactor, InitialCondition, NormBound,
                                      SingularSystem, derivative_form, khalil_eps_star,
                                      level_in_domain, lmi_eps_star)
from lrctl.stability.validation import (benchmark, closed_loop_matrix, comparison_system,
                                        exact_eps_star, scaled_closed_loop_matrix)

K, THETA, RHO = (4.0, 4.0), (1.0, 0.5), (3.0, 3.0, 1.0)


def hurwitz(M):
    return np.max(np.linalg.eigvals(M).real) < 0


@pytest.fixture(scope="module")
def default_benchmark():
    return benchmark(*K, *THETA, (-1, -1, -1))


@pytest.fixture(scope="module")
def plain_benchmark():
    return benchmark(*K, *THETA, (-1, -1, -1), split="norm")


# --------------------------------------------------------------------- exact case


def test_exact_eps_star_value():
    assert exact_eps_star(K, THETA, RHO) == pytest.approx(0.6176, abs=5e-4)


def test_exact_eps_star_is_the_first_loss_of_hurwitz():
    eps = exact_eps_star(K, THETA, RHO)
    assert hurwitz(closed_loop_matrix(K, THETA, RHO, 0.99 * eps))
    assert not hurwitz(closed_loop_matrix(K, THETA, RHO, 1.01 * eps))
    for e in np.geomspace(1e-3, 0.99 * eps, 60):
        assert hurwitz(closed_loop_matrix(K, THETA, RHO, e))


def test_closed_loop_with_model_error_is_hurwitz_at_small_eps():
    for theta in [(1.0, 0.5), (5.0, -3.0), (-2.0, 2.0)]:
        for eps in [1e-3, 1e-2]:
            assert hurwitz(closed_loop_matrix(K, theta, RHO, eps))
        # ... and its slow spectrum tends to eig(A_x) = {-2, -2}, a defective double
        # pole, so at the rate sqrt(eps) (scaled coordinates keep eps = 1e-6 accurate).
        eig = np.linalg.eigvals(scaled_closed_loop_matrix(K, theta, RHO, 1e-6))
        slow = eig[np.abs(eig) < 100]
        np.testing.assert_allclose(slow, [-2, -2], atol=0.02)


def test_scaled_coordinates_have_the_same_spectrum():
    for eps in [1e-2, 0.1, 0.6]:
        a = np.sort_complex(np.linalg.eigvals(closed_loop_matrix(K, THETA, RHO, eps)))
        b = np.sort_complex(np.linalg.eigvals(scaled_closed_loop_matrix(K, THETA, RHO, eps)))
        np.testing.assert_allclose(a, b, atol=1e-8 / eps)


def test_without_model_error_the_loop_is_hurwitz_for_every_eps():
    assert exact_eps_star(K, (0.0, 0.0), RHO) == math.inf


# --------------------------------------------------------------------- the benchmark


def test_validation_ordering_and_values(default_benchmark):
    b = default_benchmark
    assert b.khalil <= b.lmi <= b.exact
    assert b.lmi >= b.exact / 5
    assert b.exact == pytest.approx(0.6176, abs=5e-4)
    assert b.lmi == pytest.approx(0.186, rel=0.02)
    assert b.khalil == pytest.approx(0.0671, rel=0.01)
    assert b.hurwitz_small_eps


def test_plain_norm_bound_lmi_reproduces_analysis(plain_benchmark):
    b = plain_benchmark
    assert b.lmi == pytest.approx(0.165, rel=0.02)
    assert b.khalil <= b.lmi <= b.exact


def test_khalil_scalars_are_reported(default_benchmark):
    k = default_benchmark.khalil_bound
    assert k.feasible and not k.capped
    assert k.alpha1 == 1.0 and k.alpha2 == 1.0   # no slow term acts on x here
    assert k.beta1 > 0 and k.beta2 > 0 and k.gamma > 0
    assert k.d == pytest.approx(k.beta1 / (k.beta1 + k.beta2))
    assert k.eps_star <= k.alpha1 * k.alpha2 / (k.alpha1 * k.gamma + k.beta1 * k.beta2) * (1 + 1e-9)
    assert {role for _, role, _ in k.contributions} == {"beta1", "beta2", "gamma"}
    assert all(t.method == "analytic" and t.formula for t in k.terms)


def test_lmi_certificate_record(default_benchmark):
    cert = default_benchmark.lmi_certificate
    assert cert.feasible and not cert.capped and cert.solver in ("CLARABEL", "SCS")
    assert 2 < len(cert.history) <= 25
    assert all(step.solver and step.status for step in cert.history)
    assert any(step.certified and step.eps == cert.eps_star for step in cert.history)
    assert all(step.eps <= cert.eps_star for step in cert.history if step.certified)
    assert cert.lambda_max_derivative < 0 and cert.lambda_max_fast < 0 and cert.lambda_min_P > 0
    assert [label for label, _ in cert.multipliers] == [t.label for t in cert.terms]
    assert all(tau >= 0 for _, tau in cert.multipliers)


def test_lmi_certificate_reverified_independently(default_benchmark):
    cert = default_benchmark.lmi_certificate
    system = comparison_system(K, THETA, RHO)
    taus = np.array([tau for _, tau in cert.multipliers])
    F = derivative_form(system, cert.terms, cert.P_x, cert.P_f, taus, cert.eps_star)
    assert np.linalg.eigvalsh(F)[-1] < 0
    fast = cert.P_f @ system.A_f + system.A_f.T @ cert.P_f
    assert np.linalg.eigvalsh(fast)[-1] < 0   # F1 <= 0
    # Monotone in mu = 1/eps: the same certificate holds at every smaller eps.
    for eps in np.geomspace(1e-4, 1.0, 9) * cert.eps_star:
        terms = system.terms_at(cert.eps_star)   # bounds valid on the whole interval
        F = derivative_form(system, terms, cert.P_x, cert.P_f, taus, eps)
        assert np.linalg.eigvalsh(F)[-1] < 0


def test_certificate_proves_the_true_linear_loop_on_the_interval(default_benchmark):
    """The S-procedure argument itself: diag(P_x, P_f) is a Lyapunov matrix of the exact
    closed loop for every eps in (0, eps_star], not only the LMI algebra."""
    cert = default_benchmark.lmi_certificate
    P = scipy.linalg.block_diag(cert.P_x, cert.P_f)
    for eps in np.geomspace(1e-4, 1.0, 25) * cert.eps_star:
        M = scaled_closed_loop_matrix(K, THETA, RHO, eps)
        assert np.linalg.eigvalsh(P @ M + M.T @ P)[-1] < 0


def test_terms_are_sound_bounds_on_the_interval():
    rng = np.random.default_rng(3)
    system = comparison_system(K, THETA, RHO)
    eps_bar = 0.3
    terms = system.terms_at(eps_bar)
    k1, k2 = K
    a = np.array([-THETA[1] * k1, THETA[0] - THETA[1] * k2])
    for _ in range(200):
        x, eta, eps = rng.normal(size=2), rng.normal(size=3), rng.uniform(0, eps_bar)
        c = np.array([k1 * eps**2, k2 * eps, 1.0])
        parts = {"phi": c * eta, "w_eta": THETA[1] * c * eta}
        for t in terms:
            v = x if t.acts_on == "x" else eta
            bound = t.gain * np.linalg.norm(t.selector @ v)
            if t.label == "w_x":
                assert abs(a @ x) <= bound + 1e-12
            else:
                kind, i = t.label.rstrip("123"), int(t.label[-1]) - 1
                assert abs(parts["phi" if kind == "phi_" else "w_eta"][i]) <= bound + 1e-12


def test_gains_nondecreasing_in_eps_bar():
    for split in ("components", "norm"):
        system = comparison_system(K, THETA, RHO, split=split)
        gains = np.array([[t.gain for t in system.terms_at(e)] for e in np.geomspace(1e-4, 2, 30)])
        assert np.all(np.diff(gains, axis=0) >= 0)


# --------------------------------------------------------------------- hypothesis


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(k1=st.floats(0.5, 10.0), k2=st.floats(0.5, 10.0),
       theta1=st.floats(-2.0, 2.0), theta2=st.floats(-2.0, 2.0),
       poles=st.lists(st.floats(-5.0, -0.5), min_size=3, max_size=3))
# Found by hypothesis: no model error, so exact = inf and Khalil reaches its cap; near the
# cap CLARABEL calls every answer inaccurate, and the LMI stopped at 9.04 < 10 while it
# discarded them instead of re-checking them.
@example(k1=4.0, k2=1.0, theta1=0.0, theta2=0.0, poles=[-0.5, -0.5, -0.5])
def test_ordering_holds_for_random_cases(k1, k2, theta1, theta2, poles):
    b = benchmark(k1, k2, theta1, theta2, poles)
    assert b.hurwitz_small_eps
    assert 0 < b.khalil <= b.lmi <= b.exact
    if math.isfinite(b.exact):
        assert hurwitz(closed_loop_matrix((k1, k2), (theta1, theta2), b.rho, 0.999 * b.lmi))


# --------------------------------------------------------------------- engine edge cases


def _system_with_slow_x_gain(gain):
    A0 = fast_matrix((3.0, 3.0, 1.0))

    def terms(eps_bar):
        return [NormBound("huge", "slow", np.eye(2), "x", np.eye(2), gain,
                          "|phi| <= gain |x|", "sampled"),
                NormBound("w", "fast", np.array([[0.0], [0.0], [1.0]]), "eta", np.eye(3),
                          1.0, "|w| <= |eta|", "analytic")]

    return SingularSystem(np.array([[0.0, 1.0], [-4.0, -4.0]]), A0, terms, name="huge bound")


def test_infeasible_lmi_is_reported_not_raised():
    system = _system_with_slow_x_gain(1e3)
    cert = lmi_eps_star(system, eps_hi=1.0, tol=0.01)
    assert not cert.feasible and cert.eps_star == 0.0
    assert "not certified" in cert.reason
    assert cert.P_x is None and len(cert.history) == 2
    assert all(not step.certified for step in cert.history)
    khalil = khalil_eps_star(system)
    assert not khalil.feasible and khalil.eps_star == 0.0 and "alpha1" in khalil.message


def test_capped_when_eps_hi_is_certified():
    system = comparison_system(K, (0.0, 0.0), RHO)   # no model error: w = 0
    cert = lmi_eps_star(system, eps_hi=0.05, tol=0.01)
    assert cert.feasible and cert.capped and cert.eps_star == 0.05 and len(cert.history) == 1
    khalil = khalil_eps_star(system, eps_hi=0.05)
    assert khalil.capped and khalil.eps_star == 0.05


def test_plant_sized_block_diagonal_system():
    """8 slow states, 4 observer channels (N = 12), grouped per-channel bounds."""
    A_e = np.block([[np.zeros((3, 3)), np.eye(3)], [-4 * np.eye(3), -4 * np.eye(3)]])
    A_x = scipy.linalg.block_diag(A_e, np.array([[0.0, 1.0], [-100.0, -20.0]]))
    A_f = scipy.linalg.block_diag(*[fast_matrix(observer_coefficients((-1, -1, -1)))] * 4)

    def terms(eps_bar):
        out = []
        for ch, (ka, kb) in enumerate([(4, 4)] * 3 + [(100, 20)]):
            G = np.zeros((8, 1))
            G[3 + ch if ch < 3 else 7] = 1
            B = np.zeros((12, 1))
            B[3 * ch + 2] = 1
            S = np.zeros((3, 12))
            S[:, 3 * ch:3 * ch + 3] = np.eye(3)
            c = np.linalg.norm([ka * eps_bar**2, kb * eps_bar, 1.0])
            out += [NormBound(f"phi{ch}", "slow", G, "eta", S, c, "|c^T eta_ch|", "analytic"),
                    NormBound(f"w_eta{ch}", "fast", B, "eta", S, 0.5 * c, "sampled", "sampled"),
                    NormBound(f"w_x{ch}", "fast", B, "x", np.eye(8), 0.3, "sampled", "sampled")]
        return out + [NormBound("lip", "slow", np.eye(8), "x", np.eye(8), 0.05, "Lipschitz",
                                "analytic")]

    system = SingularSystem(A_x, A_f, terms, name="plant-like")
    khalil = khalil_eps_star(system)
    cert = lmi_eps_star(system, eps_hi=1.0, tol=0.01)
    assert 0 < khalil.eps_star <= cert.eps_star < 1.0
    assert khalil.alpha1 < 1.0   # the slow Lipschitz term lowers alpha1
    assert len(cert.history) <= 25


def test_engine_input_checks():
    with pytest.raises(ConfigError, match="A_x"):
        SingularSystem(np.eye(2), fast_matrix(RHO), lambda e: [])
    with pytest.raises(ValueError):
        NormBound("bad", "middle", np.eye(2), "x", np.eye(2), 1.0, "", "analytic")
    with pytest.raises(ValueError):
        NormBound("bad", "slow", np.eye(2), "x", np.eye(2), -1.0, "", "analytic")
    with pytest.raises(ValueError):
        NormBound("bad", "slow", np.eye(2), "x", np.eye(2), 1.0, "", "guessed")
    wrong = SingularSystem(np.array([[0.0, 1.0], [-4.0, -4.0]]), fast_matrix(RHO),
                           lambda e: [NormBound("wrong", "slow", np.eye(3), "x", np.eye(2), 1.0,
                                                "", "analytic")])
    with pytest.raises(ConfigError, match="wrong"):
        wrong.terms_at(0.1)
    with pytest.raises(ConfigError, match="split"):
        comparison_system(K, THETA, RHO, split="other")
    with pytest.raises(ConfigError, match="k"):
        comparison_system((0.0, 1.0), THETA, RHO)


# --------------------------------------------------------------------- bounded mode

B3 = np.array([[0.0], [0.0], [1.0]])
X0 = np.array([0.3, 0.0])


def _bounded(b0, level=1.0, x0=X0, eta0=(np.zeros(3),)):
    """The validation case with a non-vanishing input |w| <= b0 in the eta3 row, held to
    the ball |x|^2 <= level (the bounds of the validation case hold everywhere, so any
    domain is legitimate)."""
    import dataclasses

    return dataclasses.replace(
        comparison_system(K, THETA, RHO),
        constant_inputs=(ConstantBound("w", "fast", B3, b0, "|w| <= b0", "analytic"),),
        domain=(DomainFactor("ball", np.eye(2), np.eye(2), level),),
        initial=InitialCondition(x0, eta0))


@pytest.fixture(scope="module")
def bounded_pair():
    system = _bounded(1.0)
    return system, khalil_eps_star(system, eps_hi=10.0), lmi_eps_star(system, eps_hi=10.0)


def test_bounded_mode_orders_and_tightens(bounded_pair, default_benchmark):
    system, khalil, cert = bounded_pair
    assert khalil.bounded and cert.bounded and khalil.feasible and cert.feasible
    assert 0 < khalil.eps_star <= cert.eps_star <= default_benchmark.lmi * (1 + 0.01)
    # Khalil's level argument: nu(0) and the ultimate bound below (1-d) c_max.
    assert khalil.initial_level < khalil.level and khalil.ultimate_level < khalil.level
    assert cert.initial_level < cert.level and cert.ultimate_level < cert.level
    assert cert.rate > 0 and [label for label, _ in cert.input_multipliers] == ["w"]


def test_bounded_mode_without_input_keeps_the_old_numbers(default_benchmark):
    """b0 = 0 and a domain that the initial state sits well inside: the same eps* as the
    plain (unbounded) engines, which the validation case uses."""
    system = _bounded(0.0, level=10.0)
    assert khalil_eps_star(system, eps_hi=10.0).eps_star == pytest.approx(
        default_benchmark.khalil, rel=1e-3)
    assert lmi_eps_star(system, eps_hi=10.0).eps_star == pytest.approx(
        default_benchmark.lmi, rel=0.02)


def test_bounded_certificate_reverified_independently(bounded_pair):
    system, _, cert = bounded_pair
    taus = np.array([tau for _, tau in cert.multipliers])
    sigmas = np.array([s for _, s in cert.input_multipliers])
    terms = system.terms_at(cert.eps_star)
    for eps in np.geomspace(1e-3, 1.0, 7) * cert.eps_star:   # monotone in mu = 1/eps
        M = derivative_form(system, terms, cert.P_x, cert.P_f, taus, eps, sigmas=sigmas,
                            alpha=cert.rate)
        assert np.linalg.eigvalsh(M)[-1] < 0
    c_max, (r,) = level_in_domain(system.domain, cert.P_x)
    assert r == pytest.approx(1.0 / np.linalg.eigvalsh(cert.P_x)[0], rel=1e-9)  # the ball
    V0 = X0 @ cert.P_x @ X0
    gamma_w = sigmas[0] * 1.0**2
    assert max(V0, gamma_w / cert.rate) < c_max
    assert cert.initial_level == pytest.approx(V0) and cert.level == pytest.approx(c_max)


def test_bounded_certificate_holds_along_the_worst_input(bounded_pair):
    """The claim itself, on the exact linear loop: for eps in (0, eps*] and the input that
    maximizes V' (w = b0 sign(eta^T P_f B)), V(t) <= max(V(0), gamma_w/alpha) and x stays in
    the ball."""
    system, _, cert = bounded_pair
    sigma = cert.input_multipliers[0][1]
    bound = max(cert.initial_level, sigma / cert.rate)
    for eps in (cert.eps_star, 0.3 * cert.eps_star):
        A = scaled_closed_loop_matrix(K, THETA, RHO, eps)
        E = np.concatenate([np.zeros(2), B3[:, 0]])
        z = np.concatenate([X0, np.zeros(3)])
        P = scipy.linalg.block_diag(cert.P_x, cert.P_f)
        dt = eps / 200.0
        worst = 0.0
        for _ in range(int(6.0 / dt)):
            w = np.sign(z[2:] @ cert.P_f @ B3[:, 0]) or 1.0
            k1 = A @ z + E * w
            k2 = A @ (z + 0.5 * dt * k1) + E * w
            k3 = A @ (z + 0.5 * dt * k2) + E * w
            k4 = A @ (z + dt * k3) + E * w
            z = z + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            worst = max(worst, z @ P @ z)
            assert z[:2] @ z[:2] <= 1.0
        assert worst <= bound * (1 + 1e-6)


@pytest.fixture(scope="module")
def peaking_pair():
    system = _bounded(1.0, eta0=(np.zeros(3), np.array([0.0, 0.1, 0.0])))
    return system, khalil_eps_star(system, eps_hi=10.0), lmi_eps_star(system, eps_hi=10.0)


def test_peaking_from_x2_is_covered_by_the_impulse_bound(peaking_pair):
    """x~2(0) = 0.1: eta(0) ~ 1/eps, but the impulse bound (Remark 1) certifies an interval.
    Independent check: the exact linear loop, from that state, with the input w at 0 and
    at +-b0, stays in the ball |x| <= 1 at eps* and eps*/2, and x^T P_x x stays below the
    certificate's bound (sqrt(max(V(0), ultimate)) + kick)^2 on the whole run."""
    system, khalil, cert = peaking_pair
    assert system.initial.peaking == ("eta[1] ~ eps^-1",)
    assert not khalil.feasible and "peaks" in khalil.message   # Khalil has no impulse bound
    assert cert.feasible and cert.impulse_kick > 0.0
    bound = (math.sqrt(max(cert.initial_level, cert.ultimate_level)) + cert.impulse_kick) ** 2
    assert bound < cert.level
    for eps in (cert.eps_star, 0.5 * cert.eps_star):
        M = scaled_closed_loop_matrix(K, THETA, RHO, eps)
        for w in (0.0, 1.0, -1.0):
            A = np.zeros((6, 6))
            A[:5, :5] = M
            A[4, 5] = 1.0                    # eta3' += w (the eps of eps eta' cancels)
            z0 = np.concatenate([X0, [0.0, 0.1 / eps, 0.0, w]])
            for t in np.linspace(0.0, 12.0, 1200):
                z = scipy.linalg.expm(A * t) @ z0
                assert z[:2] @ z[:2] <= 1.0
                assert z[:2] @ cert.P_x @ z[:2] <= bound * (1 + 1e-9)


def test_peaking_from_x1_is_not_certified():
    """x~1(0) != 0 injects an L1 amount that grows like 1/eps: no impulse bound."""
    system = _bounded(1.0, eta0=(np.zeros(3), np.zeros(3), np.array([0.01, 0.0, 0.0])))
    assert system.initial.impulse(np.eye(3), system.A_f, 0.1) == math.inf
    assert not lmi_eps_star(system, eps_hi=10.0).feasible


def test_initial_state_outside_every_level_set_is_not_certified():
    system = _bounded(0.0, level=0.05)        # |x0|^2 = 0.09 > 0.05: x0 is outside Omega
    assert not khalil_eps_star(system, eps_hi=10.0).feasible
    assert not lmi_eps_star(system, eps_hi=10.0).feasible


def test_bounded_inputs_checks():
    with pytest.raises(ConfigError, match="domain"):
        SingularSystem(np.array([[0.0, 1.0], [-4.0, -4.0]]), fast_matrix(RHO), lambda e: [],
                       constant_inputs=(ConstantBound("w", "fast", B3, 1.0, "", "analytic"),))
    with pytest.raises(ConfigError, match="initial"):
        SingularSystem(np.array([[0.0, 1.0], [-4.0, -4.0]]), fast_matrix(RHO), lambda e: [],
                       domain=(DomainFactor("ball", np.eye(2), np.eye(2), 1.0),))
    with pytest.raises(ValueError):
        DomainFactor("bad", np.eye(2), -np.eye(2), 1.0)
    with pytest.raises(ValueError):
        ConstantBound("bad", "fast", B3, -1.0, "", "analytic")


def test_level_in_domain_matches_sampling():
    rng = np.random.default_rng(5)
    P = np.array([[2.0, 0.3], [0.3, 0.5]])
    factor = DomainFactor("f", np.array([[1.0, 2.0]]), np.array([[3.0]]), 0.7)
    c_max, (r,) = level_in_domain((factor,), P)
    z = rng.normal(size=(20000, 2))
    x = z / np.sqrt(np.einsum("ij,jk,ik->i", z, P, z))[:, None]   # on x^T P x = 1
    sampled = np.max(3.0 * (x @ np.array([1.0, 2.0])) ** 2)
    assert sampled <= r * (1 + 1e-9) and sampled >= 0.999 * r
    assert c_max == pytest.approx(0.7 / r)


# --------------------------------------------------------------- the search over alpha

def _rates(log_min, rho_min, *, edge=None, curvature=1.5):
    """A RateSearch on a made-up rho: ``rho_min exp(curvature (s - log_min)^2)`` in
    ``s = ln alpha``, infinite above ``edge`` (the infeasible rates)."""
    from lrctl.stability.singular.rate_search import RateSearch

    def solve(s):
        if edge is not None and s > edge:
            return math.inf, ("infeasible", "", None)
        return rho_min * math.exp(curvature * (s - log_min) ** 2), ("optimal", "", {})

    return RateSearch(solve, math.log(4.0) - 7.0 * math.log(10.0), math.log(4.0))


@pytest.mark.parametrize("points", [4, 6, 7, 9, 12])
@pytest.mark.parametrize("log_min, edge, curvature",
                         [(-3.3, None, 1.5), (-0.35, -1.6, 0.1), (-11.0, None, 1.5)])
def test_rate_search_finds_the_minimum_whatever_the_grid(points, log_min, edge, curvature):
    """Between grid points, or on the edge of the feasible rates (with the slope measured on
    the default scenario, d ln rho / d ln alpha = -0.25): the refinement gets within
    RATE_TOL of the best rate for every grid size, so a rho_min 10 % below 1 is certified
    at every grid size (the old search stopped at the grid unless rho < 2 there)."""
    from lrctl.stability.singular.rate_search import RATE_TOL

    s_best = log_min if edge is None else edge
    scale = math.exp(curvature * (s_best - log_min) ** 2)   # rho at s_best is the given one
    assert _rates(log_min, 0.9 / scale, edge=edge, curvature=curvature).global_(points)
    above = _rates(log_min, 1.02 / scale, edge=edge, curvature=curvature)
    assert not above.global_(points)
    best, rho, _ = above.best()
    assert abs(best - s_best) <= RATE_TOL and rho <= 1.02 * 1.06


@pytest.mark.parametrize("centre", [-3.3, -3.0, -4.5, -1.0, -9.0])
@pytest.mark.parametrize("log_min, edge, curvature",
                         [(-3.3, None, 1.5), (-3.3, None, 6.0), (-0.35, -1.6, 0.1)])
def test_local_rate_search_finds_the_minimum_from_any_centre(centre, log_min, edge, curvature):
    """From a predicted rate near the minimum or far from it (on either side, or above the
    infeasible edge): certified when rho_min is 10 % below 1; otherwise not, with the
    smallest rho tried within RHO_TOL of the true minimum (in ln rho), and few solves when
    the prediction is close."""
    from lrctl.stability.singular.rate_search import RHO_TOL

    s_best = log_min if edge is None else edge
    scale = math.exp(curvature * (s_best - log_min) ** 2)
    assert _rates(log_min, 0.9 / scale, edge=edge, curvature=curvature).around(centre)
    above = _rates(log_min, 1.02 / scale, edge=edge, curvature=curvature)
    assert above.around(centre) is False
    _, rho, _ = above.best()
    assert math.log(rho / 1.02) <= 1.5 * RHO_TOL
    if abs(centre - s_best) <= 0.3:
        assert len(above.tried) <= 7


def test_local_rate_search_infeasible_and_unknown_rates():
    """Every rate infeasible: two solves prove it (the centre, then the bottom, by the
    monotonicity in alpha); a solver failure at both is "not certified" too. A failure at
    the centre alone, with an answer at the bottom, is no proof of anything: the global
    search takes over (None). A centre proven infeasible sends the search down."""
    from lrctl.stability.singular.rate_search import RateSearch

    none = _rates(-3.3, 1.02, edge=-20.0)
    assert none.around(-3.0) is False and len(none.tried) == 2
    errors = RateSearch(lambda s: (math.inf, ("solver_error", "", None)), -15.0, 1.4)
    assert errors.around(-3.0) is False and len(errors.tried) == 2

    def centre_fails(s):
        return (math.inf, ("solver_error", "", None)) if s == -3.0 else (2.0, ("optimal", "", {}))

    assert RateSearch(centre_fails, -15.0, 1.4).around(-3.0) is None
    down = _rates(-3.3, 0.98, edge=-2.0)
    assert down.around(0.5) and min(down.tried) > -15.0


def test_global_rate_search_stops_when_top_and_bottom_are_infeasible():
    """Top two rates proven infeasible: the bottom decides, proven infeasible too every
    rate is (three solves instead of the grid's six)."""
    none = _rates(-3.3, 1.02, edge=-20.0)
    assert not none.global_(6) and len(none.tried) == 3


def test_bounded_eps_star_does_not_depend_on_the_rate_grid(bounded_pair):
    """The converged search over alpha: two grid sizes give eps* within the outer tolerance
    (plus the rate tolerance's share); each answer is a re-checked certificate."""
    from lrctl.stability.singular.bounded_lmi import BoundedSearch

    system, _, cert = bounded_pair
    stars = [BoundedSearch(system, eps_hi=10.0, tol=0.01, eps_lo=1e-5, max_steps=25,
                           rate_points=points).run().eps_star for points in (4, 9)]
    assert all(s > 0 for s in stars)
    assert max(stars) / min(stars) <= 1.02
    assert abs(cert.eps_star / stars[1] - 1.0) <= 0.02


def test_bounded_eps_star_matches_a_dense_rate_grid(bounded_pair):
    """The local search over alpha against an exhaustive one: a dense grid of rates (1.0
    apart in ln alpha over all seven decades, then 0.1 apart around the best) certifies
    the search's eps* and nothing at 1.02 eps* (twice the outer tolerance above it), so the
    dense reference's eps* lies in [eps*, 1.02 eps*): the local search lost at most the
    tolerance."""
    from lrctl.stability.singular.bounded_lmi import BoundedSearch

    system, _, cert = bounded_pair
    search = BoundedSearch(system, eps_hi=10.0, tol=0.01, eps_lo=1e-5, max_steps=25)

    def dense_min(eps):
        rates = search.rates(eps)
        best = min(np.arange(rates.lo, rates.hi, 1.0), key=rates.rho)
        for s in best + np.arange(-1.0, 1.01, 0.1):
            rates.rho(s)
        return rates.best()[1]

    assert dense_min(cert.eps_star) < 1.0
    assert dense_min(cert.eps_star * 1.02) >= 1.0


def test_negligible_input_bound_keeps_khalils_point_finite():
    """Regression: a second input whose bound is negligible next to the first one (a
    disturbance amplitude of 2.2e-309, found by the perturbed soundness test) gave Young's
    multiplier sigma = t g / b ~ 1e308 in Khalil's LMI point, an overflow in the re-check and
    a RuntimeWarning (the CLI's exit 1). The floored split stays finite, Khalil's point still
    certifies his eps*, and the LMI's answer is re-verified independently."""
    import dataclasses
    import warnings

    B2 = np.array([[0.0], [1.0], [0.0]])
    for tiny in (2.225073858507203e-309, 1e-100):
        system = dataclasses.replace(_bounded(1.0), constant_inputs=(
            ConstantBound("w", "fast", B3, 1.0, "|w| <= 1", "analytic"),
            ConstantBound("tiny", "fast", B2, tiny, "|w2| <= tiny", "analytic")))
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            khalil = khalil_eps_star(system, eps_hi=10.0)
            cert = lmi_eps_star(system, eps_hi=10.0)
        assert khalil.feasible and "verified" in cert.history[0].note
        assert khalil.eps_star <= cert.eps_star * (1 + 0.01)
        sigmas = np.array([s for _, s in cert.input_multipliers])
        assert np.all(np.isfinite(sigmas)) and np.all(np.isfinite(cert.P_f))
        taus = np.array([t for _, t in cert.multipliers])
        M = derivative_form(system, system.terms_at(cert.eps_star), cert.P_x, cert.P_f, taus,
                            cert.eps_star, sigmas=sigmas, alpha=cert.rate)
        assert np.linalg.eigvalsh(M)[-1] < 0
        c_max, _ = level_in_domain(system.domain, cert.P_x)
        gamma_w = sigmas[0] * 1.0**2 + sigmas[1] * tiny**2
        assert max(X0 @ cert.P_x @ X0, gamma_w / cert.rate) < c_max


def test_balanced_blocks_pose_the_same_lmi(bounded_pair):
    """The balanced posing (``lmi_eps_star(balanced=True)``, bounded_lmi.BALANCE_FLOOR) is a
    congruence of the same LMI in rescaled multipliers: at each rate its smallest rho is the
    unbalanced one's (to the solver's accuracy), its answer passes the same re-check, and the
    search certifies the same eps* (to the outer tolerance)."""
    from lrctl.stability.singular.bounded_lmi import BALANCE_FLOOR, BoundedSearch, balance

    assert balance(4.0) == 0.5 and balance(1.0) == 1.0
    assert balance(1e-12) == balance(BALANCE_FLOOR) == pytest.approx(1.0 / math.sqrt(BALANCE_FLOOR))
    system, _, cert = bounded_pair
    plain = BoundedSearch(system, eps_hi=10.0, tol=0.01, eps_lo=1e-5, max_steps=25)
    balanced = BoundedSearch(system, eps_hi=10.0, tol=0.01, eps_lo=1e-5, max_steps=25, balanced=True)
    eps = 0.5 * cert.eps_star
    a, b = plain.rates(eps), balanced.rates(eps)
    assert balanced.family.balanced and not plain.family.balanced
    compared = 0
    for s in np.linspace(a.lo, a.hi, 7)[1:-1]:
        ra, rb = a.rho(s), b.rho(s)
        assert math.isfinite(ra) == math.isfinite(rb)
        if math.isfinite(ra):
            assert rb == pytest.approx(ra, rel=1e-3)
            compared += 1
        point = b.tried[s][1][2]
        assert (point is None) == (a.tried[s][1][2] is None)   # the same re-check passed, or failed
    assert compared >= 2
    assert np.any(np.abs(balanced.family.balance - 1.0) > 0.1) and np.all(plain.family.balance == 1.0)
    assert balanced.run().eps_star == pytest.approx(cert.eps_star, rel=0.02)
