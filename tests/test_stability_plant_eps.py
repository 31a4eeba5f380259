"""The plant's comparison system (lrctl.stability.plant_eps)."""

from pathlib import Path

import numpy as np
import pytest

from lrctl.control import allocate, commanded_force
from lrctl.model import bias_force, mass_solve
from lrctl.observer import observer_coefficients
from lrctl.reference import ReferenceTrajectory, disturbance_derivatives
from lrctl.scenario import default_scenario, load
from lrctl.simulation import ehgo_args, ehgo_closed_loop
from lrctl.stability import domain as D, invariant as I, plant_eps as PE
from lrctl.stability.lyapunov import lyapunov_solution

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def scenario():
    return default_scenario()


@pytest.fixture(scope="module")
def certifiable(verified):
    return verified(load(ROOT / "analysis" / "certifiable.toml"))


@pytest.fixture(scope="module")
def setup(scenario):
    P_e = lyapunov_solution(scenario.gains.platform_matrix(), name="A_e")
    sampler = D.DomainSampler(scenario, P_e.P, samples=1000)
    fp = I.fixed_point(scenario, P_e, 1e-4, grid=sampler.grid)
    samples = sampler(fp.c_e, 1e-4)
    return P_e, fp, samples


def test_error_dynamics_match_the_simulator(scenario):
    """The decomposition of e2' and of the observer's x~2' in the module docstring is exact."""
    args = ehgo_args(scenario)
    p, g = scenario.plant.as_array(), scenario.gains
    ref = ReferenceTrajectory(scenario.reference)
    rho = observer_coefficients(scenario.observer.poles)
    eps = scenario.observer.eps
    rng = np.random.default_rng(0)
    for _ in range(5):
        t = rng.uniform(0.0, 10.0)
        qd = ref(t)
        e = rng.normal(scale=0.05, size=6)
        q1, q2 = qd[0] + e[:3], qd[1] + e[3:]
        sig = disturbance_derivatives(t, scenario.disturbance.as_array(), 0)[0]
        u1, u3, bc = allocate(*commanded_force(q1[2], q2[2], *e, *sig[:3], *qd[2], g.k1, g.k2, p),
                              q1[2], p)
        beta = bc + rng.uniform(-0.05, 0.05)
        est = np.concatenate([e + rng.normal(scale=0.01, size=6),
                              sig[:3] + rng.normal(scale=0.1, size=3), rng.normal(scale=0.01, size=3)])
        dx = np.zeros(20)
        ehgo_closed_loop(t, np.concatenate([q1, q2, [beta, 0.3], est]), args, dx)
        x1, x2, x3 = e[:3] - est[:3], e[3:] - est[3:6], sig[:3] - est[6:9]
        w_hat = est[5] + qd[1, 2]
        d_bias = np.subtract(bias_force(q1[2], w_hat, p), bias_force(q1[2], q2[2], p))
        coriolis = np.array(mass_solve(q1[2], *d_bias, p))
        u1h, u3h, bch = allocate(*commanded_force(q1[2], w_hat, *est[:9], *qd[2], g.k1, g.k2, p), q1[2], p)
        e_beta = D.attitude_coupling(u1, u3, beta, bc, q1[2], p)
        e_beta_hat = D.attitude_coupling(u1h, u3h, beta, bch, q1[2], p)
        e2_dot = dx[3:6] - qd[2]
        predicted = (-g.k1 * e[:3] - g.k2 * e[3:] + e_beta + (g.k1 * x1 + g.k2 * x2 + x3)
                     + coriolis + (e_beta_hat - e_beta))
        assert np.allclose(predicted, e2_dot, atol=1e-12)
        # |M^-1 (s, -c, 0)| = 1/m: the Coriolis difference has no alpha component.
        assert np.linalg.norm(coriolis) == pytest.approx(
            p[0] * p[2] / (p[0] + p[1]) * abs(w_hat**2 - q2[2] ** 2), rel=1e-9)
        # The observer's model mismatch in x~2' is the same Coriolis term.
        x2_dot = e2_dot - dx[11:14]
        assert np.allclose(x2_dot, x3 - rho[1] / eps**2 * x1 + coriolis, atol=1e-9)


def test_terms_are_labelled_and_nondecreasing(scenario, setup):
    P_e, fp, samples = setup
    bounds = PE.plant_bounds(scenario, P_e.P, fp.c_e, fp.lipschitz, samples)
    system = PE.comparison_system(scenario, bounds,
                                  weight=PE.slow_weight(scenario, fp.lipschitz))
    small, large = system.terms_at(0.01), system.terms_at(0.1)
    assert [t.label for t in small] == [t.label for t in large]
    for a, b in zip(small, large):
        assert a.gain <= b.gain
        assert a.formula and a.method in ("analytic", "interval", "sampled")
    # K_c is the analytic bound now: no term of the vanishing part is sampled.
    assert {t.label for t in small if t.method == "sampled"} == set()
    assert bounds.attitude_points == samples.n
    assert 0.0 < bounds.attitude_gain_sampled <= bounds.attitude_gain


def test_attitude_gain_bounds_small_force_errors(scenario, setup):
    """K_c covers the local derivative: a finite difference at a tiny force error."""
    P_e, fp, samples = setup
    K_c, _ = PE.attitude_allocation_gain(samples, scenario, 10.0)
    p, g = scenario.plant.as_array(), scenario.gains
    i = 5
    q1, q2, e, s, qdd = samples.q1[i], samples.q2[i], samples.e[i], samples.sigma[i], samples.q_d[i, 2]
    tau = np.array(commanded_force(q1[2], q2[2], *e, *s, *qdd, g.k1, g.k2, p))
    u1, u3, bc = allocate(*tau, q1[2], p)
    beta = bc + samples.beta_tilde1[i]
    for direction in np.eye(3):
        d = 1e-7 * direction
        u1h, u3h, bch = allocate(*(tau + d), q1[2], p)
        diff = (D.attitude_coupling(u1h, u3h, beta, bch, q1[2], p)
                - D.attitude_coupling(u1, u3, beta, bc, q1[2], p))
        assert np.linalg.norm(diff) / 1e-7 <= K_c * 1.01


def test_constant_inputs_and_excluded_terms(scenario):
    inputs = {c.label: c for c in PE.constant_inputs(scenario, 0.25)}
    for ch in ("x", "y", "alpha", "beta"):
        assert inputs[f"b0_{ch}"].bound == scenario.disturbance.derivative_bound(ch, 1)
        assert inputs[f"b0_{ch}"].method == "analytic" and inputs[f"b0_{ch}"].enters == "fast"
        # each enters the eta3 row of its own channel
        assert np.flatnonzero(inputs[f"b0_{ch}"].input_matrix[:, 0]).tolist() == \
            [PE.eta_index(("x", "y", "alpha", "beta").index(ch), 2)]
    assert inputs["b0_beta_command"].bound == 0.25 and inputs["b0_beta_command"].method == "sampled"
    excluded = {t.label: t for t in PE.excluded_terms(scenario)}
    assert set(excluded) == {"varsigma_beta_rate", "beta_measurement"}
    assert all(t.covered_by == "not covered" and t.reference for t in excluded.values())
    commanded = scenario.replace(**{"observer.platform_force": "commanded"})
    assert "commanded_force" in {t.label for t in PE.excluded_terms(commanded)}


def test_initial_condition_in_scaled_coordinates(scenario):
    """eta(0) = (x~1/eps^2, x~2/eps, x~3) per channel: the default starts with the true
    beta~2(0) = -beta^c'(0) != 0 and a zero estimate, so the carrier channel peaks."""
    errors = PE.initial_errors(scenario)
    assert np.all(errors.chi0[:6] == 0.0) and errors.beta_tilde0[1] != 0.0
    ini = PE.initial_condition(errors, weight=0.5)
    assert ini.eta0[1][PE.eta_index(3, 1)] == errors.error[10]     # x~2 of beta / eps
    assert ini.eta0[0][PE.eta_index(3, 2)] == errors.error[11]     # x~3 of beta
    assert ini.peaking == ("x~2 (beta~2_beta) ~ eps^-1",)
    exact = scenario.replace(**{"simulation.initial_estimate.beta2": float(errors.chi0[10]),
                                "simulation.initial_estimate.varsigma_beta": float(errors.chi0[11])})
    assert PE.initial_condition(PE.initial_errors(exact), weight=0.5).peaking == ()


def test_domain_factors_describe_omega(scenario, setup):
    P_e, fp, samples = setup
    P_beta = lyapunov_solution(scenario.gains.carrier_matrix(), name="A_beta")
    w = 0.01
    f_e, f_b = PE.domain_factors(P_e.P, fp.c_e, P_beta.P, 1e-6, w)
    rng = np.random.default_rng(1)
    for _ in range(20):
        e, b = rng.normal(size=6), rng.normal(size=2)
        x = np.concatenate([w * e, b])
        assert x @ f_e.matrix @ x == pytest.approx(e @ P_e.P @ e / fp.c_e, rel=1e-9)
        assert x @ f_b.matrix @ x == pytest.approx(b @ P_beta.P @ b / 1e-6, rel=1e-9)


def test_peaking_default_is_covered_by_the_lmi_only(scenario, setup):
    """The default scenario peaks (x~2 of the carrier channel): Khalil's bound has no
    impulse term and certifies nothing, saying why; the LMI covers the peaking with the
    impulse bound of Remark 1."""
    P_e, fp, samples = setup
    P_beta = lyapunov_solution(scenario.gains.carrier_matrix(), name="A_beta")
    res = PE.plant_eps_star(scenario, P_e.P, fp.c_e, fp.lipschitz, samples, P_beta=P_beta.P,
                            c_beta=I.c_beta(P_beta, 1e-4), eps_hi=1e-3)
    assert res.khalil.alpha1 == pytest.approx(0.5) and res.khalil.bounded and res.lmi.bounded
    assert res.khalil.beta2 > 0.0  # the beta^c''' sector terms couple x into eta
    assert res.initial.peaking == ("x~2 (beta~2_beta) ~ eps^-1",)
    assert not res.khalil.feasible and "peak" in res.khalil.message
    labels = {t.label for t in res.terms}
    assert {"command_jerk_e", "command_jerk_beta"} <= labels


def test_khalil_below_lmi_on_the_plant(certifiable):
    """On a scenario both engines certify, Khalil's eps* is positive and the LMI's at least
    as large (the LMI starts from Khalil's certificate)."""
    plant = certifiable.plant
    assert plant.khalil.feasible and plant.lmi.feasible
    assert 0.0 < plant.khalil.eps_star <= plant.lmi.eps_star * (1 + PE.LMI_TOL)
    # The certificate the LMI kept is re-checkable: its P_x is positive definite and its
    # levels lie below the level that keeps x in Omega.
    assert np.linalg.eigvalsh(plant.lmi.P_x)[0] > 0.0
    assert max(plant.lmi.initial_level, plant.lmi.ultimate_level) < plant.lmi.level


def test_exact_linear_part_is_the_sympy_jacobian(certifiable):
    """The exact couplings of the tight construction are the linear maps of an independent
    derivation: x = (s e, beta~), e2_j' gets k1 x~1 + k2 x~2 + x~3 and beta~2' gets
    k3 x~1 + k4 x~2 + x~3 with x~ = (eps^2 eta1, eps eta2, eta3) per channel, and eta3 of the
    carrier channel gets -h0 beta~ (varsigma_beta' = sigma_beta' - beta^c'''); checked at
    eps_bar and inside the interval (the eps-power of each term). The k eps^2 eta1 parts are
    norm bounds whose gain covers them."""
    import sympy as sp

    plant, g = certifiable.plant, certifiable.scenario.gains
    eps, s = sp.symbols("eps s", positive=True)
    eta = sp.symbols("eta0:12")
    bt = sp.symbols("bt1 bt2")
    h = sp.symbols("h1 h2")

    def xt(ch, k):
        return (eps**2, eps, 1)[k] * eta[3 * ch + k]

    slow = [0] * 8
    for ch in range(3):
        slow[3 + ch] = s * (g.k1 * xt(ch, 0) + g.k2 * xt(ch, 1) + xt(ch, 2))
    slow[7] = g.k3 * xt(3, 0) + g.k4 * xt(3, 1) + xt(3, 2)
    fast = [0] * 12
    fast[11] = -(h[0] * bt[0] + h[1] * bt[1])
    J_slow = sp.Matrix(slow).jacobian(eta)
    J_fast = sp.Matrix(fast).jacobian(bt)
    h0 = plant.jerk_linear.jacobian
    eps_bar = 0.05
    terms = plant.system.terms_at(eps_bar)
    exact = [t for t in terms if t.exact]
    assert {t.label for t in exact} == {f"estimate_{c}_{k}" for c in ("x", "y", "alpha", "beta")
                                        for k in (2, 3)} | {"command_jerk_beta_linear"}
    first = [t for t in terms if t.label.startswith("estimate_") and t.label.endswith("_1")]
    assert len(first) == 4 and not any(t.exact for t in first)
    for value in (eps_bar, eps_bar / 3):
        subs = {eps: value, s: plant.weight, h[0]: h0[0], h[1]: h0[1]}
        expected_slow = np.array(J_slow.subs(subs), dtype=float)
        expected_fast = np.zeros((12, 8))
        expected_fast[:, 6:] = np.array(J_fast.subs(subs), dtype=float)
        slow_map, fast_map = np.zeros((8, 12)), np.zeros((12, 8))
        for t in exact:
            M = (value / eps_bar) ** t.eps_power * t.gain * t.input_matrix @ t.selector
            if t.enters == "slow":
                slow_map += M
            else:
                fast_map += M
        eta1 = [3 * ch for ch in range(4)]
        rest = [i for i in range(12) if i not in eta1]
        assert np.allclose(slow_map[:, rest], expected_slow[:, rest], rtol=1e-12, atol=1e-12)
        assert not slow_map[:, eta1].any()
        assert np.allclose(fast_map, expected_fast, rtol=1e-12, atol=1e-12)
        for t in first:
            column = 3 * ("x", "y", "alpha", "beta").index(t.label.split("_")[1])
            assert np.max(np.abs(expected_slow[:, column])) <= \
                t.gain * np.max(np.abs(t.input_matrix)) * (1 + 1e-12)


def _carrier_jerk_points(scenario, t, q1, q2, tilde):
    """The carrier jerk at states with beta = beta^c + tilde_1, beta_dot = beta^c' + tilde_2,
    placed here independently of lrctl.stability.command_derivatives."""
    from lrctl.simulation import StateFeedback
    from lrctl.stability.command_derivatives import carrier_jerk_at

    loop = StateFeedback(scenario.with_(true_plant=None), disturbance_known=True)
    X = np.zeros((8, t.size))
    X[0:3], X[3:6] = q1, q2
    X[6] = loop.carrier_command(t, X)[2] + tilde[:, 0]
    X[7] = loop.carrier_command(t, X)[3] + tilde[:, 1]
    return carrier_jerk_at(loop, t, X)


def test_jerk_jacobian_is_the_least_squares_gradient(certifiable):
    """h0 by central differences agrees with a least-squares fit of the jerk over random
    small beta~ around the start of the reference."""
    from lrctl.stability.command_derivatives import FD_STEP

    sc = certifiable.scenario
    ref = ReferenceTrajectory(sc.reference)(FD_STEP)
    rng = np.random.default_rng(3)
    tilde = rng.normal(scale=2e-5, size=(40, 2))
    t = np.full(41, FD_STEP)
    q1, q2 = np.repeat(ref[0][:, None], 41, axis=1), np.repeat(ref[1][:, None], 41, axis=1)
    J = _carrier_jerk_points(sc, t, q1, q2, np.vstack([tilde, np.zeros((1, 2))]))
    grad = np.linalg.lstsq(tilde, J[:40] - J[40], rcond=None)[0]
    assert np.allclose(grad, certifiable.plant.jerk_linear.jacobian, rtol=1e-4)


def test_jerk_residual_bound_holds_on_dense_samples(certifiable):
    """|Delta_beta - h0 beta~| <= sector |zeta_beta| at 4000 points drawn here (uniform in
    time, half on the boundaries of Omega_e and Omega_beta), independently of the sampler
    the bound was computed on."""
    sc, om, lin = certifiable.scenario, certifiable.omega, certifiable.plant.jerk_linear
    from lrctl.stability.command_derivatives import FD_STEP

    P_beta = lyapunov_solution(sc.gains.carrier_matrix(), name="A_beta").P
    rng = np.random.default_rng(123)
    n = 4000

    def draw(P, c, dim, boundary):
        z = rng.standard_normal((n // 2, dim))
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        r = np.ones(n // 2) if boundary else rng.random(n // 2) ** (1.0 / dim)
        w, V = np.linalg.eigh(P)
        return np.sqrt(c) * (z * r[:, None]) @ ((V / np.sqrt(w)) @ V.T)

    t = rng.uniform(FD_STEP, sc.simulation.t_final - FD_STEP, n)
    e = np.vstack([draw(om.rule.P, om.c_e, 6, True), draw(om.rule.P, om.c_e, 6, False)])
    bt = np.vstack([draw(P_beta, om.c_beta, 2, True), draw(P_beta, om.c_beta, 2, False)])
    ref = ReferenceTrajectory(sc.reference)
    qd = np.array([ref(ti) for ti in t])
    q1, q2 = (qd[:, 0] + e[:, :3]).T, (qd[:, 1] + e[:, 3:]).T
    delta = _carrier_jerk_points(sc, t, q1, q2, bt) - _carrier_jerk_points(sc, t, q1, q2, 0 * bt)
    zeta = np.sqrt(np.einsum("ij,jk,ik->i", bt, P_beta, bt) / om.c_beta)
    worst = np.max(np.abs(delta - bt @ lin.jacobian) / zeta)
    assert worst <= lin.sector
    assert lin.sector == pytest.approx(lin.linear + lin.remainder)
    # The interval bound is the one used (no sampled number left), and no sample exceeds it.
    assert lin.method == "interval" and lin.bound == lin.proven
    assert lin.proven_lower <= lin.proven
    # (The sampled sector, a triangle inequality over e at sample times, is no lower bound:
    # the mean-value enclosures prove less than it on certifiable.toml, 4.5e-4 < 7.8e-4.)
    assert worst <= lin.proven
    residual = [t for t in certifiable.plant.lmi.terms if t.label == "command_jerk_beta_residual"]
    assert residual[0].gain == lin.proven and residual[0].method == "interval"


def test_jerk_residual_bound_without_shift_is_the_sector_gain(certifiable):
    """With h0 = 0 the residual is the whole change in beta~, and its interval bound is the
    proven sector gain in zeta_beta (the same enclosures, computed apart by carrier_bounds),
    above the sampled sector gain."""
    from lrctl.intervals import CARRIER_EVALUATIONS, jerk_residual_bound
    from lrctl.stability.command_derivatives import RESIDUAL_RTOL

    sc, om = certifiable.scenario, certifiable.omega
    found = jerk_residual_bound(sc, om.rule.P, om.c_e, om.beta_shape, om.c_beta, np.zeros(2),
                                max_evaluations=CARRIER_EVALUATIONS, rtol=RESIDUAL_RTOL)
    sector = certifiable.plant.jerk.sector_beta
    assert certifiable.plant.jerk.method("sector_beta") == "interval"
    assert found.upper == pytest.approx(sector, rel=1e-9)
    assert certifiable.domain.proven.jerk_sector_beta.sampled <= found.upper
    assert found.lower <= found.upper


def test_jerk_linear_part_uses_the_proven_residual_only_when_it_is_finite():
    """bound and method follow proven: finite -> interval, None or inf -> the sampled sector."""
    from lrctl.stability.command_derivatives import JerkLinearPart

    base = JerkLinearPart(jacobian=np.zeros(2), sector=0.3, linear=0.2, remainder=0.1, points=5)
    assert (base.method, base.bound, base.proven_text) == ("sampled", 0.3, "not computed")
    unbounded = JerkLinearPart(np.zeros(2), 0.3, 0.2, 0.1, 5, proven=np.inf)
    assert (unbounded.method, unbounded.bound, unbounded.proven_text) == ("sampled", 0.3, "inf")
    proven = JerkLinearPart(np.zeros(2), 0.3, 0.2, 0.1, 5, proven=0.0167902364)
    assert (proven.method, proven.bound, proven.proven_text) == ("interval", 0.0167902364, "0.0167902")
