"""Both integrators on small closed loops written in Python (they run as plain Python for
them, the same source the EHGO loop compiles): known solutions, step control against
scipy's implementations of the same methods, stiffness, and every failure path."""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from lrctl import integrator as I

METHODS = {
    "radau5": (I.integrate_radau5, I.RADAU5),
    "dopri5": (I.integrate_dopri5, I.DOPRI54),
}


class Loop:
    """x' = f(t, x) on a state whose index 0 plays beta; rhs returns u1."""

    def __init__(self, f, u1=lambda t, x: 1.0):
        self.f, self.u1 = f, u1
        self.calls = 0

    def rhs(self, t, x, dx):
        self.calls += 1
        dx[:] = self.f(t, x)
        return self.u1(t, x)


def run(method, loop, x0, t_end=1.0, n=11, max_steps=100_000, rtol=1e-8, atol=1e-10, max_step=0.05):
    fn, tableau = METHODS[method]
    t_out = np.linspace(0.0, t_end, n)
    return fn(loop, np.asarray(x0, float), t_out, rtol, atol, max_step, max_steps, 0, tableau)


def counted(counts):
    return dict(zip(I.COUNT_NAMES, counts))


# --------------------------------------------------------------------------- known solutions


@pytest.mark.parametrize("method", METHODS)
def test_linear_decay_matches_the_exponential_with_dense_output(method):
    # Radau's dense output is the cubic collocation polynomial, Dormand-Prince's quartic;
    # both measure about 1e-9 here.
    x, status, t_stop, counts = run(method, Loop(lambda t, x: -2.0 * x), [0.1, -0.3], n=101)
    t = np.linspace(0, 1, 101)
    assert status == I.STATUS_OK and t_stop == 1.0
    np.testing.assert_allclose(x, np.outer(np.exp(-2 * t), [0.1, -0.3]), rtol=1e-7, atol=1e-10)


def test_dopri5_spends_six_new_stages_a_step():
    _, _, _, counts = run("dopri5", Loop(lambda t, x: -2.0 * x), [0.1, -0.3])
    c = counted(counts)
    assert c["rhs_evaluations"] == 6 * (c["accepted_steps"] + c["rejected_steps"]) + 1  # FSAL
    assert c["jacobian_evaluations"] == c["lu_factorizations"] == 0


def test_counts_are_the_right_hand_side_calls():
    loop = Loop(lambda t, x: np.array([0.0, -x[1] + np.sin(t)]))
    _, status, _, counts = run("radau5", loop, [0.0, 1.0], t_end=3.0)
    assert status == I.STATUS_OK
    assert counted(counts)["rhs_evaluations"] == loop.calls
    assert counted(counts)["jacobian_evaluations"] >= 1


def test_radau5_solves_a_stiff_linear_system_that_dopri5_must_crawl_through():
    """x' = A x with eigenvalues -1 and -1e4 (a rotated diagonal, so the modes are coupled):
    Radau's steps follow the slow mode; Dormand-Prince's stay in its stability region
    (|h lambda| <= 3.3), so it needs about 1e4 / 3.3 steps a second (measured: 174 and 6090)."""
    R = np.array([[0.8, -0.6], [0.6, 0.8]])
    A = R @ np.diag([-1.0, -1e4]) @ R.T
    x0 = np.array([0.0, 1.0, 2.0])
    loop = Loop(lambda t, x: np.concatenate([[0.0], A @ x[1:]]))
    t = np.linspace(0, 2, 21)
    exact = np.array([R @ (np.exp(np.array([-1.0, -1e4]) * ti) * (R.T @ x0[1:])) for ti in t])
    x, status, _, counts = run("radau5", loop, x0, t_end=2.0, n=21, rtol=1e-8, atol=1e-12, max_step=1.0)
    assert status == I.STATUS_OK
    np.testing.assert_allclose(x[1:, 1:], exact[1:], rtol=1e-6, atol=1e-9)
    radau_steps = counted(counts)["accepted_steps"]
    _, status, _, counts = run("dopri5", loop, x0, t_end=2.0, n=21, rtol=1e-8, atol=1e-12, max_step=1.0)
    assert status == I.STATUS_OK
    dopri_steps = counted(counts)["accepted_steps"]
    assert radau_steps < 500 and dopri_steps > 2 * 1e4 / 4, (radau_steps, dopri_steps)


# --------------------------------------------------------------------------- against scipy


def van_der_pol(mu):
    return lambda t, x: np.array([x[1], mu * (1 - x[0] ** 2) * x[1] - x[0]])


def with_beta(f):
    """The loop of a plain ODE ``f``, behind a state entry 0 that plays a constant beta."""
    return Loop(lambda t, x: np.concatenate([[0.0], f(t, x[1:])]))


def test_dopri5_step_control_is_scipy_rk45():
    """The same tableau, error norm and step-size rule as scipy's RK45: the same number of
    evaluations (within 2 %; the first step is chosen differently) on a nonlinear loop."""
    f = van_der_pol(1.0)
    _, status, _, counts = run("dopri5", with_beta(f), [0.0, 2.0, 0.0], t_end=10.0, rtol=1e-6, atol=1e-9)
    sol = solve_ivp(f, (0, 10), [2.0, 0.0], method="RK45",
                    rtol=1e-6, atol=1e-9, max_step=0.05)
    assert status == I.STATUS_OK and sol.success
    ours = counted(counts)["rhs_evaluations"]
    assert abs(ours - sol.nfev) <= 0.02 * sol.nfev, (ours, sol.nfev)


def test_radau5_is_scipy_radau_on_a_stiff_van_der_pol():
    """Van der Pol at mu = 1000 (stiff, with fast transitions): the port takes the steps of
    scipy's Radau (within 10 %: the first step and the Jacobian's differences differ) and
    lands on the same solution."""
    f = van_der_pol(1000.0)
    t_end = 2000.0
    x, status, _, counts = run("radau5", with_beta(f), [0.0, 2.0, 0.0], t_end=t_end, n=201,
                               rtol=1e-6, atol=1e-6, max_step=np.inf)
    sol = solve_ivp(f, (0, t_end), [2.0, 0.0], method="Radau", rtol=1e-6, atol=1e-6)
    assert status == I.STATUS_OK and sol.success
    steps = counted(counts)["accepted_steps"]
    assert abs(steps - (sol.t.size - 1)) <= 0.1 * (sol.t.size - 1), (steps, sol.t.size - 1)
    ref = solve_ivp(f, (0, t_end), [2.0, 0.0], method="Radau",
                    rtol=1e-10, atol=1e-10, t_eval=np.linspace(0, t_end, 201))
    np.testing.assert_allclose(x[:, 1:], ref.y.T, atol=1e-4)


# --------------------------------------------------------------------------- failure paths


@pytest.mark.parametrize("method", METHODS)
def test_beta_reaching_half_pi_stops_the_run_with_nan_after_it(method):
    # beta' = 1 from 1.5 reaches pi/2 at t = 0.0708
    x, status, t_stop, _ = run(method, Loop(lambda t, x: np.ones(1)), [1.5])
    assert status == I.STATUS_BETA
    assert np.pi / 2 - 1.5 <= t_stop < 0.2
    assert np.all(np.isnan(x[2:]))  # samples after the failure are never extrapolated


@pytest.mark.parametrize("method", METHODS)
def test_thrust_at_or_below_zero_stops_the_run(method):
    loop = Loop(lambda t, x: np.zeros(1), u1=lambda t, x: 1.0 - 2.0 * t)
    _, status, t_stop, _ = run(method, loop, [0.0])
    assert status == I.STATUS_THRUST and 0.5 <= t_stop < 0.6


@pytest.mark.parametrize("method", METHODS)
def test_finite_time_blow_up_is_a_failure_not_a_result(method):
    # x' = x^2 from x(0) = 1 (index 0 is the 'beta' that stays 0): blows up at t = 1
    loop = Loop(lambda t, x: np.array([0.0, x[1] ** 2]))
    x, status, t_stop, _ = run(method, loop, [0.0, 1.0], t_end=2.0, n=21)
    assert status in (I.STATUS_NONFINITE, I.STATUS_STEP_UNDERFLOW, I.STATUS_TOO_MANY_STEPS)
    assert t_stop <= 1.0 + 1e-6  # the singularity, to integration accuracy
    assert np.all(np.isnan(x[11:]))


@pytest.mark.parametrize("method", METHODS)
def test_non_finite_derivative_is_reported(method):
    loop = Loop(lambda t, x: np.array([0.0, np.nan if t > 0.3 else 1.0]))
    x, status, t_stop, _ = run(method, loop, [0.0, 0.0])
    assert status in (I.STATUS_NONFINITE, I.STATUS_STEP_UNDERFLOW)
    assert t_stop <= 0.3 + 1e-9
    assert np.all(np.isnan(x[4:]))


@pytest.mark.parametrize("method", METHODS)
def test_non_finite_initial_derivative_stops_at_once(method):
    loop = Loop(lambda t, x: np.array([0.0, np.inf]))
    x, status, t_stop, counts = run(method, loop, [0.0, 0.0])
    assert status == I.STATUS_NONFINITE and t_stop == 0.0
    assert counted(counts)["accepted_steps"] == 0 and np.all(np.isnan(x[1:]))


@pytest.mark.parametrize("method", METHODS)
def test_step_budget_is_enforced(method):
    loop = Loop(lambda t, x: np.cos(50 * t) * np.ones(1) * 0.01)
    _, status, _, counts = run(method, loop, [0.0], max_steps=5)
    c = counted(counts)
    assert status == I.STATUS_TOO_MANY_STEPS and c["accepted_steps"] + c["rejected_steps"] == 5


@pytest.mark.parametrize("code", sorted(I.STATUS_TEXT))
def test_every_status_has_a_message(code):
    assert I.STATUS_TEXT[code]


# --------------------------------------------------------------------------- linear algebra


@pytest.mark.parametrize("dtype", [float, complex])
def test_lu_solve_matches_numpy_with_pivoting(dtype):
    rng = np.random.default_rng(3)
    A = rng.standard_normal((7, 7)).astype(dtype)
    if dtype is complex:
        A = A + 1j * rng.standard_normal((7, 7))
    A[0, 0] = 0.0  # needs a row exchange
    b = rng.standard_normal(7).astype(dtype)
    lu, piv, x = A.copy(), np.empty(7, dtype=np.int64), b.copy()
    I._lu_factor(lu, piv)
    I._lu_solve(lu, piv, x)
    np.testing.assert_allclose(A @ x, b, atol=1e-12)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10)


def test_a_failed_newton_iteration_leaves_the_guess_for_the_retry():
    """After a failure with a stale Jacobian, the retry with a fresh one must start from the
    step's guess, as scipy's Radau does, not from the diverged iterate."""
    lam = -1e4
    loop = Loop(lambda t, x: np.array([0.0, lam * x[1] ** 3]))  # stiff and nonlinear
    n = 2
    x = np.array([0.0, 1.0])
    MU = I.RADAU5[2]

    def newton(J, h, Z0):
        lu_r = MU[0] / h * np.eye(n) - J
        lu_c = complex(MU[1], MU[2]) / h * np.eye(n) - J.astype(complex)
        piv_r, piv_c = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        I._lu_factor(lu_r, piv_r)
        I._lu_factor(lu_c, piv_c)
        Z = np.empty((3, n))
        work = (np.empty((3, n)), np.empty((3, n)), np.empty(n), np.empty(n), np.empty(n, dtype=complex))
        scale = 1e-10 + 1e-8 * np.abs(x)
        converged, *_ = I._newton(loop, 0.0, x, h, Z0, Z, scale, 1e-3, lu_r, piv_r, lu_c, piv_c,
                                  I.RADAU5, *work)
        return converged, Z

    Z0 = np.zeros((3, n))
    converged, _ = newton(np.zeros((n, n)), 1e-3, Z0)  # a stale Jacobian: that of x' = 0
    assert not converged and np.array_equal(Z0, np.zeros((3, n)))
    # The same guess, the Jacobian at x and a step the iteration can take.
    converged, Z = newton(np.diag([0.0, 3 * lam]), 1e-5, Z0)
    assert converged
    # x(h) of x' = lam x^3 is (1 - 2 lam h)^(-1/2); one Radau step of order 5 meets it closely.
    assert Z[2, 1] + 1.0 == pytest.approx((1 - 2 * lam * 1e-5) ** -0.5, rel=1e-6)
