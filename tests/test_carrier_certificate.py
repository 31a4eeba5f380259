"""The carrier channel in the certificate (lrctl.stability.carrier).

Checks: the allocation's ``||Pi|| = max(1, 1/L)`` against the SVD of the linear map
``tau -> v``; ``||Pi M||`` (steering_gain) against the allocation map and the mass matrix
on a dense alpha grid; the Lipschitz bound of the command angle ``nu`` (alone and through
the steered force error) and the bound on
``d beta^c / d q2`` are never exceeded on dense random samples (and the angle bound tends
to the local derivative as the force error vanishes); the filter's slow coordinates
``z = (beta_f - beta^c, beta_f')`` obey ``z2' = -w^2 z1 - 2 w z2 - w^2 nu`` along a simulated
filter run (a residual); the paper's coupling ratio scales like 1/eps^2 and its caveat
carries the number; ``verify`` on the filter design puts the carrier coupling inside the
comparison system (no caveat says the carrier channel is left out, the new couplings are
terms, the LMI's verdict is reported).
"""

from __future__ import annotations


import numpy as np
import pytest

from lrctl.control import allocate
from lrctl.simulation import StateFeedback, simulate
from lrctl.stability import carrier as C
from lrctl.stability.carrier_design import carrier_design
from lrctl.stability.certificate import verify
from lrctl.stability.construction import Construction, DomainFacts
from lrctl.stability.domain import DomainEvaluation
from lrctl.stability.plant_eps import PlantEpsStar, excluded_terms


def _v(tau, alpha, p):
    u1, _, beta_c = allocate(*tau, alpha, p)
    return np.array([u1 * np.sin(beta_c), u1 * np.cos(beta_c)])  # (num, den) of the allocation


@pytest.mark.parametrize("L", [0.4, 1.0, 2.5])
def test_allocation_map_norm_is_max_of_one_and_one_over_L(default_sc, L):
    p = default_sc.plant.as_array().copy()
    p[2] = L
    for alpha in (0.0, 0.3, -1.1):
        Pi = np.column_stack([_v(np.eye(3)[i], alpha, p) for i in range(3)])
        assert np.allclose(_v(np.array([0.3, -1.2, 0.7]), alpha, p), Pi @ [0.3, -1.2, 0.7])  # linear
        assert np.isclose(np.linalg.norm(Pi, 2), max(1.0, 1.0 / L))


def _Pi(alpha, p):
    return np.column_stack([_v(np.eye(3)[i], alpha, p) for i in range(3)])


def test_command_angle_bound_is_never_exceeded(default_sc):
    """|Delta beta^c| <= angle_lipschitz(inf u1, A) |Pi d| for every force error d with
    |Pi d| <= A, where the allocation's u1 >= inf u1."""
    p = default_sc.plant.as_array()
    rng = np.random.default_rng(7)
    u1_inf, worst = 6.0, 0.0
    for A in (0.5, 3.0, 20.0):
        gain = C.angle_lipschitz(u1_inf, A)
        for _ in range(3000):
            alpha = rng.uniform(-1.0, 1.0)
            tau = rng.normal(size=3) * 10.0
            if allocate(*tau, alpha, p)[0] < u1_inf:
                continue
            d = rng.normal(size=3)
            d *= A * rng.uniform() ** 0.3 / np.linalg.norm(_Pi(alpha, p) @ d)
            dbeta = allocate(*(tau + d), alpha, p)[2] - allocate(*tau, alpha, p)[2]
            dbeta = abs((dbeta + np.pi) % (2 * np.pi) - np.pi)
            ratio = dbeta / np.linalg.norm(_Pi(alpha, p) @ d) / gain
            assert ratio <= 1.0 + 1e-12
            worst = max(worst, ratio)
    assert worst > 0.5  # the bound is not vacuous
    assert np.isclose(C.angle_lipschitz(6.0, 1e-9), 1.0 / 6.0)
    assert C.angle_lipschitz(6.0, 100.0) == pytest.approx(np.pi / 6.0)


@pytest.mark.parametrize("L, m_Q, m_P, I_P", [(1.0, None, None, None), (0.4, 2.0, 0.5, 0.02), (2.5, 1.0, 0.8, 0.005)])
def test_steering_gain_is_the_sup_over_alpha_of_Pi_M(default_sc, L, m_Q, m_P, I_P):
    """||Pi(alpha) M(alpha)|| from the allocation map and the model's mass matrix, on a dense
    alpha grid, equals steering_gain at every alpha (rotation invariance) and is below the
    product ||Pi|| lambda_max(M) it replaces; |Pi (s, -c, 0)| = 1 (the Coriolis direction)."""
    from lrctl.model import mass_matrix

    p = default_sc.plant.as_array().copy()
    p[2] = L
    names = list(default_sc.plant.__dataclass_fields__)
    for name, value in (("m_Q", m_Q), ("m_P", m_P), ("I_P", I_P)):
        if value is not None:
            p[names.index(name)] = value
    gain = C.steering_gain(p)
    norms = []
    for alpha in np.linspace(-np.pi, np.pi, 361):
        Pi, M = _Pi(alpha, p), mass_matrix(alpha, p)
        norms.append(np.linalg.norm(Pi @ M, 2))
        assert np.isclose(np.linalg.norm(Pi @ [np.sin(alpha), -np.cos(alpha), 0.0]), 1.0)
    assert np.allclose(norms, gain, rtol=1e-12)
    assert gain < max(1.0, 1.0 / L) * np.linalg.eigvalsh(mass_matrix(0.0, p))[-1]


def test_nu_bound_chain_is_never_exceeded(default_sc):
    """End to end: the command angle moves by at most angle_lipschitz(inf u1, A) A for the force
    error d = M u + a (w_hat^2 - w^2) (s, -c, 0) of an estimate error u in v and a rate error,
    with A = ||Pi M|| |u| + a |w_hat^2 - w^2| (the bound nu_terms and steered_error_bound use)."""
    from lrctl.model import mass_matrix, mass_terms

    p = default_sc.plant.as_array()
    a = mass_terms(p)[1]
    steering = C.steering_gain(p)
    rng = np.random.default_rng(5)
    u1_inf, worst = 5.0, 0.0
    for _ in range(4000):
        alpha = rng.uniform(-np.pi, np.pi)
        tau = rng.normal(size=3) * 8.0
        if allocate(*tau, alpha, p)[0] < u1_inf:
            continue
        u = rng.normal(size=3) * rng.choice([0.01, 0.1, 1.0])
        w, w_hat = rng.normal(size=2) * 2.0
        d = mass_matrix(alpha, p) @ u + a * (w_hat**2 - w**2) * np.array([np.sin(alpha), -np.cos(alpha), 0.0])
        A = steering * np.linalg.norm(u) + a * abs(w_hat**2 - w**2)
        nu = allocate(*(tau + d), alpha, p)[2] - allocate(*tau, alpha, p)[2]
        nu = abs((nu + np.pi) % (2 * np.pi) - np.pi)
        ratio = nu / (C.angle_lipschitz(u1_inf, A) * A)
        assert ratio <= 1.0 + 1e-12
        worst = max(worst, ratio)
    assert worst > 0.3


def test_filter_slow_coordinates_along_a_run(default_sc):
    """z2 = beta_f', z1 = beta_f - beta^c: z2' = -w^2 z1 - 2 w z2 - w^2 nu with nu = beta^c -
    beta^c-hat, on the logged trajectory (derivative by central differences)."""
    w = 60.0
    run = simulate(default_sc.replace(**{"observer.carrier": "filter", "observer.carrier_bandwidth": w}), t_final=2.0)
    s, t = run.series, run.t
    z1, z2 = s["beta_f"] - s["beta_c_true"], s["beta_f_dot"]
    nu = s["beta_c_true"] - s["beta_c"]
    rhs = -w * w * z1 - 2 * w * z2 - w * w * nu
    lhs = np.gradient(z2, t)
    assert np.max(np.abs(lhs - rhs)[5:-5]) < 1e-2 * np.max(np.abs(rhs))


def _paper_construction(sc, u1_inf):
    """A stand-in with what :func:`carrier_design` reads for the paper's design."""
    ev = DomainEvaluation(u1_sup=20.0, u1_inf=u1_inf, beta_c_sup=0.3, lipschitz=1.0, n=1, c_e=1.0, delta=0.1)
    plant = PlantEpsStar(khalil=None, lmi=None, bounds=None, weight=1.0, terms=(), excluded=excluded_terms(sc))
    return Construction("tight", None, DomainFacts(ev, 0.0, 1, (), (0.0, 0.0), None), None, plant)


def test_paper_caveat_carries_the_coupling_ratio(default_sc):
    a = C.paper_coupling_ratio(default_sc, 12.57)
    assert np.isclose(C.paper_coupling_ratio(default_sc.with_(eps=0.005), 12.57), 4 * a)
    assert np.isclose(C.paper_coupling_ratio(default_sc, 2 * 12.57), a / 2)
    assert 2400 < a < 2500  # |rho| lambda_max(M) / (eps^2 ||A0|| 12.57 N) at eps = 0.01
    out = carrier_design(default_sc, _paper_construction(default_sc, 12.57), None)
    text = {t.label: t.reason for t in out.plant.excluded}["beta_measurement"]
    assert f"{a:.4g}" in text and "1/eps^2" in text and "observer.carrier = 'filter'" in text


@pytest.fixture(scope="module")
def filter_cert(default_sc):
    return verify(default_sc.replace(**{"observer.carrier": "filter", "observer.carrier_bandwidth": 200.0}))


def test_verify_puts_the_filter_coupling_inside_the_certificate(filter_cert):
    plant = filter_cert.tight.plant
    names = [c.name for c in filter_cert.caveats]
    assert not any("varsigma_beta_rate" in n or "beta_measurement" in n for n in names)
    labels = {t.label for t in plant.system.terms_at(1e-3)}
    assert {"e_beta_filter", "nu_1", "nu_2", "nu_3", "nu_coriolis"} <= labels
    assert any(label.startswith("rate_estimate_") for label in labels)
    assert not any(label.startswith("command_jerk") for label in labels)
    assert {c.label for c in plant.inputs} >= {"b0_beta", "b0_command_rate"}
    assert plant.system.n == 10 and plant.jerk is None
    check = next(c for c in filter_cert.checks if c.name == "eps <= certified eps* (LMI)")
    assert check.passed == (plant.lmi.feasible and filter_cert.eps <= plant.lmi.eps_star)
    # sup |beta^c'| is interval-proven (lrctl.intervals.proven_command_rate, read back from
    # the cache verify wrote), its sample beside it and below it; the saturation level of the
    # third carrier estimate is sigma_beta's analytic bound: nothing sampled is left.
    consts = C.filter_constants(filter_cert.scenario, filter_cert.tight)
    rate = next(c for c in plant.inputs if c.label == "b0_command_rate")
    assert (rate.method, rate.bound) == ("interval", consts.rate_sup) == ("interval", consts.rate_proven.upper)
    assert consts.rate_sampled <= consts.rate_sup and f"sampled {consts.rate_sampled:.6g}" in rate.formula
    assert filter_cert.sampled_in_verdict == ()
    assert not any(c.name == "sampled constants are used as bounds" for c in filter_cert.caveats)


# --------------------------------------------------------------------------- the filter's lag


def test_filter_lag_is_the_filters_peak_to_peak_gain():
    """``2 sup |beta^c'| / w``: the DC gain of ``(s + 2w)/(s + w)^2`` equals the L1 norm of its
    impulse response (sympy), a ramp command settles at that lag in the filter's own ODE, and
    no bounded rate drives the lag past it (sampled)."""
    import sympy as sp
    from scipy.integrate import solve_ivp

    s, t, w = sp.symbols("s t w", positive=True)
    h = sp.inverse_laplace_transform((s + 2 * w) / (s + w) ** 2, s, t)
    assert sp.simplify(h - (1 + w * t) * sp.exp(-w * t)) == 0
    assert sp.simplify(sp.integrate(h, (t, 0, sp.oo)) - 2 / w) == 0
    assert C.filter_lag(1.0, 2.0) == 1.0

    omega, rate = 60.0, 2.5

    def filt(time, x, command_rate):  # beta_f'' = w^2 (beta^c - beta_f) - 2 w beta_f', beta^c' given
        beta_c, f, f_dot = x
        return [command_rate(time), f_dot, omega**2 * (beta_c - f) - 2 * omega * f_dot]

    ramp = solve_ivp(filt, (0, 1.0), [0, 0, 0], args=(lambda _: rate,), rtol=1e-10, atol=1e-12)
    assert np.isclose(ramp.y[0, -1] - ramp.y[1, -1], C.filter_lag(rate, omega), rtol=1e-6)
    rng = np.random.default_rng(3)
    for _ in range(5):
        levels = rng.uniform(-rate, rate, 40)
        run = solve_ivp(filt, (0, 1.0), [0, 0, 0], args=(lambda tt: levels[min(int(tt * 40), 39)],),
                        max_step=1e-3, rtol=1e-9, atol=1e-12)
        assert np.max(np.abs(run.y[0] - run.y[1])) <= C.filter_lag(rate, omega) * (1 + 1e-6)


def test_lag_bandwidth_is_where_the_lag_fills_the_room():
    w = C.lag_bandwidth(2.4877, 0.075)
    assert np.isclose(C.filter_lag(2.4877, w), 0.075)
    assert C.filter_lag(2.4877, 0.99 * w) > 0.075 > C.filter_lag(2.4877, 1.01 * w)
