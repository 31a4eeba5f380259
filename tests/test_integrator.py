"""Both integrators on small models written in Python (they run as plain Python for them,
the same source the EHGO loop compiles): known solutions, step control against scipy's
implementations of the same methods, stiffness, the model's domain codes, the budgets and
every failure path; the tableaus' own checks; compiled dispatch by model class."""

from typing import NamedTuple

import numpy as np
import pytest
from lrctl.jit import njit
from numba.core.errors import TypingError
from scipy.integrate import solve_ivp

from lrctl import dopri5 as D
from lrctl import integrator as I
from lrctl import radau5 as R
from lrctl import tableau as TB

METHODS = {
    "radau5": (R.radau5, TB.RADAU5),
    "dopri5": (D.dopri5, TB.DOPRI5),
}
#: A domain code of the test models (the integrator passes positive codes through).
OUTSIDE = 7


class Loop:
    """x' = f(t, x); the domain guard returns OUTSIDE where ``inside(t, x)`` is false."""

    def __init__(self, f, inside=lambda t, x: True):
        self.f, self.inside = f, inside
        self.calls = 0

    def rhs(self, t, x, dx):
        self.calls += 1
        dx[:] = self.f(t, x)
        return 0 if self.inside(t, x) else OUTSIDE


def run(method, loop, x0, t_end=1.0, n=11, max_steps=100_000, rtol=1e-8, atol=1e-10, max_step=0.05,
        **options):
    """``(x, status, t_stop, counts)`` of :func:`lrctl.integrator.integrate`."""
    fn, tableau = METHODS[method]
    t_out = np.linspace(0.0, t_end, n)
    sol = I.integrate(fn, loop, np.asarray(x0, float), t_out, rtol=rtol, atol=atol, max_step=max_step,
                      max_steps=max_steps, tableau=tableau, **options)
    return sol.x, sol.status, sol.t_stop, [sol.counts[name] for name in I.COUNT_NAMES]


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
    # integrate() evaluates a Python model once before its clock starts (its first call may
    # load the compiled helpers it uses), outside the counts.
    assert counted(counts)["rhs_evaluations"] == loop.calls - 1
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
    """The loop of a plain ODE ``f``, behind a constant state entry 0."""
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
def test_the_models_domain_code_stops_the_run_with_nan_after_it(method):
    # x' = 1 from 1.5 leaves the domain x < pi/2 at t = 0.0708: the run stops at the first
    # accepted step past it, with the model's own code.
    loop = Loop(lambda t, x: np.ones(1), inside=lambda t, x: abs(x[0]) < np.pi / 2)
    x, status, t_stop, _ = run(method, loop, [1.5])
    assert status == OUTSIDE
    assert np.pi / 2 - 1.5 <= t_stop < 0.2
    assert np.all(np.isnan(x[2:]))  # samples after the failure are never extrapolated


def test_a_domain_code_off_the_accepted_states_does_not_stop_the_run():
    """Only accepted states are judged. x1' = 0 keeps x1 = 0 exactly on every accepted state,
    but Radau's finite-difference Jacobian perturbs it: the guard says 'outside' on those
    evaluations, and the run must ignore them."""
    flagged = []

    def inside(t, x):
        if x[1] != 0.0:
            flagged.append(t)
        return x[1] == 0.0

    loop = Loop(lambda t, x: np.array([-x[0], 0.0]), inside=inside)
    _, status, t_stop, counts = run("radau5", loop, [1.0, 0.0])
    assert status == I.STATUS_OK and t_stop == 1.0
    assert len(flagged) == counts[3]  # once per Jacobian, each of them ignored


@pytest.mark.parametrize("method", METHODS)
def test_outside_the_domain_at_the_start_stops_at_once(method):
    loop = Loop(lambda t, x: np.zeros(1), inside=lambda t, x: t > 0.5)
    x, status, t_stop, counts = run(method, loop, [0.0])
    assert status == OUTSIDE and t_stop == 0.0 and np.all(np.isnan(x[1:]))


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


@pytest.mark.parametrize("method", METHODS)
def test_wall_clock_budget_stops_the_run_with_its_status(method):
    """A slow right-hand side (a sleep) against a 0.05 s budget: the run stops early with
    STATUS_BUDGET, its samples end there, and a generous budget changes nothing."""
    import time

    def slow(t, x):
        time.sleep(2e-4)
        return -x

    x, status, t_stop, counts = run(method, Loop(slow), [1.0], t_end=10.0, n=101, max_wall_s=0.05)
    assert status == I.STATUS_BUDGET and 0.0 < t_stop < 10.0
    assert np.all(np.isnan(x[int(t_stop * 10) + 2:]))
    assert sum(counts[:2]) >= I.CHECK_EVERY  # it was looked at on the step-count schedule
    free = run(method, Loop(lambda t, x: -x), [1.0], t_end=2.0)
    budget = run(method, Loop(lambda t, x: -x), [1.0], t_end=2.0, max_wall_s=1e6)
    assert budget[1] == I.STATUS_OK and np.array_equal(free[0], budget[0])


@pytest.mark.parametrize("method", METHODS)
def test_progress_is_reported_with_the_time_reached(method):
    seen = []
    _, status, _, counts = run(method, Loop(lambda t, x: -x), [1.0], t_end=50.0, n=11, max_step=0.01,
                               progress=lambda t, t_end: seen.append((t, t_end)))
    assert status == I.STATUS_OK
    attempts = counts[0] + counts[1]
    assert len(seen) == (attempts - 1) // I.CHECK_EVERY + 1  # at attempts 0, 64, 128, ...
    times = [t for t, _ in seen]
    assert times == sorted(times) and times[0] == 0.0 and 0 < times[-1] < 50.0
    assert {t_end for _, t_end in seen} == {50.0}


def _codes(module, prefix: str, ok: str) -> list[int]:
    """Every ``PREFIX_*`` constant of ``module`` but the OK one and the text table: a new
    code is found without anyone listing it here."""
    return [v for k, v in vars(module).items()
            if k.startswith(prefix) and k not in (ok, prefix + "TEXT") and isinstance(v, int)]


def test_every_integrator_status_is_negative_and_has_a_message():
    """Positive codes belong to models: the integrator's own are negative, and each is explained."""
    codes = _codes(I, "STATUS_", "STATUS_OK")
    assert len(codes) >= 4 and len(set(codes)) == len(codes) and all(c < 0 for c in codes)
    assert set(I.STATUS_TEXT) == {I.STATUS_OK, *codes}
    assert all(len(I.STATUS_TEXT[c]) > 10 for c in codes)


def test_every_domain_code_of_the_closed_loops_is_positive_and_has_a_message():
    from lrctl import closed_loop

    codes = _codes(closed_loop, "DOMAIN_", "DOMAIN_OK")
    assert len(codes) >= 2 and len(set(codes)) == len(codes) and all(c > 0 for c in codes)
    assert set(closed_loop.DOMAIN_TEXT) == set(codes)
    assert all(len(closed_loop.DOMAIN_TEXT[c]) > 10 for c in codes)


# --------------------------------------------------------------------------- tableaus


def test_the_shipped_tableaus_meet_their_order_conditions_to_rounding():
    """An independent check in exact arithmetic: the Radau IIA tableau is the collocation
    method on the given nodes (A c^(k-1) = c^k / k, k = 1..3), derived here with sympy."""
    import sympy as sp

    s6 = sp.sqrt(6)
    c = [(4 - s6) / 10, (4 + s6) / 10, sp.Integer(1)]
    A = sp.Matrix(3, 3, lambda i, j: sp.Symbol(f"a{i}{j}"))
    eqs = [sum(A[i, j] * c[j] ** (k - 1) for j in range(3)) - c[i] ** k / k for i in range(3) for k in (1, 2, 3)]
    sol = sp.solve(eqs, list(A))
    exact = np.array([[float(sol[A[i, j]]) for j in range(3)] for i in range(3)])
    np.testing.assert_allclose(TB.RADAU5.a, exact, rtol=0, atol=1e-15)


def _dopri_parts(**changes):
    t = TB.DOPRI5
    parts = dict(name="broken", order=5, explicit=True, a=t.a, b=t.b, c=t.c, error=t.error, dense=t.dense)
    parts.update(changes)
    return parts


@pytest.mark.parametrize("what, change", [
    ("row sums", lambda p: p["a"].__setitem__((3, 0), p["a"][3, 0] + 1e-6)),
    ("b . c^0 = 1/1", lambda p: p["b"].__setitem__(0, p["b"][0] + 1e-6)),
    ("order condition b . c^", lambda p: (p["b"].__setitem__(2, p["b"][2] + 1e-6),
                                                 p["b"].__setitem__(3, p["b"][3] - 1e-6))),
    ("error weights summing to 0", lambda p: p["error"].__setitem__(6, 0.0)),
    ("dense output ending at the step", lambda p: p["dense"].__setitem__((2, 3), 0.0)),
    ("strictly lower triangular", lambda p: p["a"].__setitem__((1, 1), 0.1)),
])
def test_a_broken_dormand_prince_tableau_is_refused_naming_the_condition(what, change):
    parts = _dopri_parts(**{k: np.array(v, dtype=float) for k, v in _dopri_parts().items()
                            if isinstance(v, np.ndarray)})
    change(parts)
    with pytest.raises(TB.TableauError, match=what.replace("^", r"\^").replace(".", r"\.")):
        TB.ButcherTableau(**parts)


@pytest.mark.parametrize("field, index, what", [
    ("ti", (0, 1), "TI T = I"),
    ("mu", (0,), "TI A\\^-1 T"),
    ("error", (0,), "error estimate exact"),
    ("dense", (1, 1), "dense output through the stages"),
])
def test_a_broken_radau_tableau_is_refused_naming_the_condition(field, index, what):
    t = TB.RADAU5
    parts = {k: np.array(getattr(t, k)) for k in ("a", "b", "c", "error", "dense", "t", "ti", "mu")}
    parts[field][index] += 1e-6
    with pytest.raises(TB.TableauError, match=what):
        TB.RadauTableau(name="broken", order=5, **parts)


def test_tableaus_are_frozen():
    with pytest.raises(ValueError):
        TB.RADAU5.b[0] = 1.0
    with pytest.raises(Exception):
        TB.RADAU5.order = 3


# --------------------------------------------------------------------------- compiled dispatch


class Decay(NamedTuple):
    rate: float


class Growth(NamedTuple):
    rate: float


@njit(cache=True)
def _decay_rhs(t, x, args, dx):
    dx[0] = -args.rate * x[0]
    return 0


@njit(cache=True)
def _growth_rhs(t, x, args, dx):
    dx[0] = args.rate * x[0]
    return OUTSIDE if x[0] > 2.0 else 0


I.register_model(Decay, _decay_rhs)
I.register_model(Growth, _growth_rhs)
_compiled_dopri5 = njit(D.dopri5)


def _compiled(args, t_end=1.0):
    return I.integrate(_compiled_dopri5, args, np.ones(1), np.linspace(0, t_end, 3), rtol=1e-9,
                       atol=1e-12, max_step=0.1, max_steps=10_000, tableau=TB.DOPRI5)


def test_compiled_dispatch_follows_the_model_class():
    """Two models with the same field layout compile into two integrators, each with its own
    right-hand side (and domain code); a tuple of no registered class is a typing error,
    never another model's right-hand side."""
    down, up = _compiled(Decay(1.0)), _compiled(Growth(1.0))
    assert down.status == I.STATUS_OK and down.x[-1, 0] == pytest.approx(np.exp(-1.0), rel=1e-8)
    assert up.status == OUTSIDE and up.t_stop == pytest.approx(np.log(2.0), abs=0.1)
    with pytest.raises(TypingError, match="rhs"):
        _compiled((1.0,))


def test_a_model_class_gets_one_right_hand_side():
    I.register_model(Decay, _decay_rhs)  # the same again is harmless
    with pytest.raises(TypeError, match="already has a right-hand side"):
        I.register_model(Decay, _growth_rhs)
    with pytest.raises(TypeError, match="not a NamedTuple"):
        I.register_model(tuple, _decay_rhs)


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
    R._lu_factor(lu, piv)
    R._lu_solve(lu, piv, x)
    np.testing.assert_allclose(A @ x, b, atol=1e-12)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10)


def test_the_paired_solve_is_two_single_solves_bit_for_bit():
    """Radau's Newton step solves its real and complex systems in one interleaved pass
    (_lu_solve_pair); each must get exactly _lu_solve's bits."""
    rng = np.random.default_rng(5)
    a_r = rng.standard_normal((9, 9))
    a_c = rng.standard_normal((9, 9)) + 1j * rng.standard_normal((9, 9))
    a_r[0, 0] = a_c[0, 0] = 0.0  # both need a row exchange
    b_r, b_c = rng.standard_normal(9), rng.standard_normal(9) + 1j * rng.standard_normal(9)
    piv_r, piv_c = np.empty(9, dtype=np.int64), np.empty(9, dtype=np.int64)
    R._lu_factor(a_r, piv_r)
    R._lu_factor(a_c, piv_c)
    single_r, single_c, pair_r, pair_c = b_r.copy(), b_c.copy(), b_r.copy(), b_c.copy()
    R._lu_solve(a_r, piv_r, single_r)
    R._lu_solve(a_c, piv_c, single_c)
    R._lu_solve_pair(a_r, piv_r, pair_r, a_c, piv_c, pair_c)
    assert np.array_equal(pair_r, single_r) and np.array_equal(pair_c, single_c)


def test_a_failed_newton_iteration_leaves_the_guess_for_the_retry():
    """After a failure with a stale Jacobian, the retry with a fresh one must start from the
    step's guess, as scipy's Radau does, not from the diverged iterate."""
    lam = -1e4
    loop = Loop(lambda t, x: np.array([0.0, lam * x[1] ** 3]))  # stiff and nonlinear
    n = 2
    x = np.array([0.0, 1.0])
    MU = TB.RADAU5.mu

    def newton(J, h, Z0):
        lu_r = MU[0] / h * np.eye(n) - J
        lu_c = complex(MU[1], MU[2]) / h * np.eye(n) - J.astype(complex)
        piv_r, piv_c = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        R._lu_factor(lu_r, piv_r)
        R._lu_factor(lu_c, piv_c)
        Z = np.empty((3, n))
        work = (np.empty((3, n)), np.empty((3, n)), np.empty(n), np.empty(n), np.empty(n, dtype=complex))
        scale = 1e-10 + 1e-8 * np.abs(x)
        converged, *_ = R.radau5_newton(loop, 0.0, x, h, Z0, Z, scale, 1e-3, 1.0, lu_r, piv_r, lu_c, piv_c,
                                        TB.RADAU5.arrays(), *work)
        return converged, Z

    Z0 = np.zeros((3, n))
    converged, _ = newton(np.zeros((n, n)), 1e-3, Z0)  # a stale Jacobian: that of x' = 0
    assert not converged and np.array_equal(Z0, np.zeros((3, n)))
    # The same guess, the Jacobian at x and a step the iteration can take.
    converged, Z = newton(np.diag([0.0, 3 * lam]), 1e-5, Z0)
    assert converged
    # x(h) of x' = lam x^3 is (1 - 2 lam h)^(-1/2); one Radau step of order 5 meets it closely.
    assert Z[2, 1] + 1.0 == pytest.approx((1 - 2 * lam * 1e-5) ** -0.5, rel=1e-6)


# --------------------------------------------------------------------------- Newton's tests


def _newton_on(J_true, J_stale, x, h, Z0, *, faccon=1.0, fnewt=1e-3, scale=None):
    """radau5_newton on x' = J_true x with the LU factors of a stale J_stale."""
    n = x.size
    tab = TB.RADAU5.arrays()
    lu_r, lu_c = np.empty((n, n)), np.empty((n, n), dtype=complex)
    piv_r, piv_c = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    R._factor_newton_matrices(J_stale, h, TB.RADAU5.mu, lu_r, piv_r, lu_c, piv_c)
    Z = np.empty((3, n))
    work = (np.empty((3, n)), np.empty((3, n)), np.empty(n), np.empty(n), np.empty(n, dtype=complex))
    scale = np.ones(n) if scale is None else scale
    loop = Loop(lambda t, y: J_true @ y)
    out = R.radau5_newton(loop, 0.0, x, h, Z0, Z, scale, fnewt, faccon, lu_r, piv_r, lu_c, piv_c, tab, *work)
    return out, Z, loop.calls


def _collocation(J, x, h):
    """The Radau IIA stage increments of x' = J x by one dense solve (stage-major)."""
    n = x.size
    K = np.kron(TB.RADAU5.a, J)
    return np.linalg.solve(np.eye(3 * n) - h * K, h * K @ np.tile(x, 3)).reshape(3, n)


def _nilpotent_case(c):
    """x' = J x with J = [[-1/eps, 0], [k, -1/eps]] and a stale Jacobian without k.

    The iteration matrix M = h L^-1 (A (x) (J - J_stale)) maps component 0 to component 1
    and kills component 1: M^2 = 0, spectral radius 0, yet |M| ~ h k. A guess error of the
    form u (x) e0 + (B u) (x) e1 gives increments u (x) e0, then (B u) (x) e1 (grown by about
    |B|), then 0: the growth-then-collapse of a non-normal iteration."""
    eps, h = 1e-3, 1e-3
    k = c / h
    J = np.array([[-1 / eps, 0.0], [k, -1 / eps]])
    J_stale = np.diag([-1 / eps, -1 / eps])
    x = np.array([1.0, 0.5])
    A = TB.RADAU5.a
    B = h * k * np.linalg.solve(np.eye(3) + (h / eps) * A, A)
    u = np.array([1e-4, -2e-4, 3e-4])
    exact = _collocation(J, x, h)
    Z0 = exact.copy()
    Z0[:, 0] += u
    Z0[:, 1] += B @ u
    return J, J_stale, x, h, Z0, exact


def test_newton_accepts_one_transient_growth_of_a_non_normal_iteration():
    J, J_stale, x, h, Z0, exact = _nilpotent_case(c=30.0)
    # The increments an independent simplified Newton takes (in the transformed
    # coordinates radau5_newton measures): they grow (by 6), then vanish; plain RADAU5 and
    # scipy stop at a ratio >= 0.99 or >= 1.
    n, TI = 2, np.kron(TB.RADAU5.ti, np.eye(2))
    L = np.eye(6) - h * np.kron(TB.RADAU5.a, J_stale)
    Z, norms = Z0.ravel().copy(), []
    for _ in range(3):
        G = Z - h * np.kron(TB.RADAU5.a, J) @ (np.tile(x, 3) + Z)
        dZ = np.linalg.solve(L, -G)
        norms.append(np.sqrt(np.mean((TI @ dZ) ** 2)))
        Z += dZ
    assert norms[1] / norms[0] > 3 and norms[2] < 1e-8 * norms[1], norms
    (converged, iterations, theta, faccon, _, evals), Z, calls = _newton_on(J, J_stale, x, h, Z0, fnewt=1e-6)
    assert converged and iterations == 3 and evals == calls == 9
    np.testing.assert_allclose(Z, exact, rtol=1e-9, atol=1e-12)


def test_newton_declares_divergence_when_growth_persists_or_is_huge():
    # Growth beyond NEWTON_FIRST_RATIO_MAX at the second iteration is divergence at once.
    J, J_stale, x, h, Z0, _ = _nilpotent_case(c=3e4)
    (converged, iterations, _, _, factor, _), _, _ = _newton_on(J, J_stale, x, h, Z0, fnewt=1e-6)
    assert not converged and iterations == 2 and factor == 0.5
    # A truly divergent iteration (spectral radius 2: the stale Jacobian has the wrong sign).
    lam = -1e4
    J, J_stale = np.array([[lam]]), np.array([[-3 * lam]])
    (converged, iterations, theta, _, factor, _), _, _ = _newton_on(J, J_stale, np.ones(1), 1e-2, np.zeros((3, 1)),
                                                                    fnewt=1e-9)
    assert not converged and iterations <= 3 and factor <= 0.5 and theta >= 0.99


def test_newton_predicts_slow_convergence_and_shortens_the_step_by_radau5s_factor():
    """A stale Jacobian 0.5 times as stiff contracts slowly (theta about 0.6): the predicted
    norm after the remaining iterations misses a tight fnewt by far, so the step is given up
    before the last iteration, shortened by 0.8 q^(-1/(4 + k_max - 1 - k)) with q = min(20, predicted / fnewt)."""
    lam = -1e4
    (converged, iterations, theta, faccon, factor, _), _, _ = _newton_on(
        np.array([[lam]]), np.array([[0.5 * lam]]), np.ones(1), 1e-3, np.zeros((3, 1)), fnewt=1e-12)
    assert not converged and iterations < R.NEWTON_MAXITER
    assert 0.1 < theta < 0.99 and faccon == pytest.approx(theta / (1 - theta))
    k = iterations
    assert factor == pytest.approx(0.8 * 20.0 ** (-1 / (4 + R.NEWTON_MAXITER - 1 - k)))


def test_newton_carries_the_contraction_across_steps():
    """With the exact Jacobian of a linear problem one iteration solves the collocation
    system; whether that is known after the first iteration depends on the contraction
    carried from the last step (faccon^0.8): small, converged at once; the cautious
    start value 1, one more iteration to see the increment vanish."""
    lam = -50.0
    J = np.array([[lam]])
    x, h = np.ones(1), 0.01
    exact = _collocation(J, x, h)
    (converged, iterations, *_), Z, _ = _newton_on(J, J, x, h, np.zeros((3, 1)), faccon=1e-6, fnewt=1e-2,
                                                   scale=np.full(1, 1e-3))
    assert converged and iterations == 1
    np.testing.assert_allclose(Z, exact, rtol=1e-12)
    (converged, iterations, *_), _, _ = _newton_on(J, J, x, h, np.zeros((3, 1)), faccon=1.0, fnewt=1e-2,
                                                   scale=np.full(1, 1e-3))
    assert converged and iterations == 2
