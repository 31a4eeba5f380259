"""Dual numbers with levels, the carrier command's derivatives over intervals and their
proven bounds (lrctl.intervals.dual, lrctl.intervals.carrier, lrctl.intervals.carrier_bounds).

The error-form loop is held against the simulator's own state-feedback loop
(:class:`lrctl.closed_loop.StateFeedback`) at points, ``beta^c'''`` against central
differences of its ``beta^c''``; the bounds against a dense sample drawn from that loop,
independently of lrctl.intervals and lrctl.stability (sampled <= proven, always).
"""

from __future__ import annotations

import mpmath
import numpy as np
import pytest

from lrctl.closed_loop import StateFeedback
from lrctl.intervals import Interval, ProofDomain, carrier_bounds
from lrctl.intervals.carrier import CarrierSpace
from lrctl.intervals.dual import FLOW, MEAN_VALUE, Dual
from lrctl.jets import Jet
from lrctl.scenario import default_scenario, load
from lrctl.simulation import lyapunov_weights

RNG = np.random.default_rng(20261217)
CERTIFIABLE = "analysis/certifiable.toml"


def f_xy(x, y):
    return x * np.sin(y) / np.sqrt(1.0 + x * x) + np.arctan2(y, x + 3.0) + (x * y) ** 3


def test_nested_duals_give_the_mixed_partial_without_confusion():
    """d^2 f / dx dy from a FLOW dual in x around a MEAN_VALUE dual in y, against mpmath;
    the same function of one variable seeded at both levels gives f'' (no confusion)."""
    for x0, y0 in RNG.uniform(-1.0, 1.0, (20, 2)):
        out = f_xy(Dual(Dual(x0, 0.0, MEAN_VALUE), Dual(1.0, 0.0, MEAN_VALUE), FLOW),
                   Dual(y0, 1.0, MEAN_VALUE))
        exact = mpmath.diff(lambda a, b: f_xy(a, b) if False else
                            a * mpmath.sin(b) / mpmath.sqrt(1 + a * a) + mpmath.atan2(b, a + 3)
                            + (a * b) ** 3, (x0, y0), (1, 1))
        assert abs(out.d.d - float(exact)) <= 1e-10 * (1 + abs(float(exact)))
        g = lambda s: s * np.sin(s) / np.sqrt(1.0 + s * s)
        twice = g(Dual(Dual(x0, 1.0, MEAN_VALUE), Dual(1.0, 0.0, MEAN_VALUE), FLOW))
        exact2 = mpmath.diff(lambda s: s * mpmath.sin(s) / mpmath.sqrt(1 + s * s), x0, 2)
        assert abs(twice.d.d - float(exact2)) <= 1e-10 * (1 + abs(float(exact2)))


def test_jets_wrap_duals_of_intervals():
    """A time jet of ``sin(x t)`` with x a dual of an interval: d/dx of the time derivative
    ``x cos(x t)`` is ``cos(x t) - x t sin(x t)``, enclosed."""
    x = Interval(np.array([0.7]), np.array([0.7 + 1e-9]))
    t = 1.3
    out = np.sin(Dual(x, 1.0, MEAN_VALUE) * Jet(t, 1.0, 0.0))
    d = Interval.lift(out.d1.d)
    for xv in (0.7, 0.7 + 1e-9):
        exact = mpmath.cos(xv * t) - xv * t * mpmath.sin(xv * t)
        assert d.lo[0] <= exact <= d.hi[0]


def _domain(sc, c_e):
    P_e, P_beta = lyapunov_weights(sc.gains)
    return ProofDomain(P_e, c_e, sc.certificate.delta, P_beta=P_beta,
                       c_beta=sc.certificate.delta ** 2 / np.linalg.inv(P_beta)[0, 0])


def _points(space, n, *, radius=(0.0, 1.0), t_final):
    """n points (t, w_e, w_b): t uniform, each w with |w| in ``radius``, uniform direction."""
    t = RNG.uniform(0.0, t_final, n)
    out = [t]
    for k in (6, 2):
        z = RNG.standard_normal((n, k))
        z /= np.linalg.norm(z, axis=1, keepdims=True)
        out.append(z * RNG.uniform(*radius, (n, 1)))
    return np.column_stack(out)


def _simulator(sc, space, x, zero_b=False):
    """``(beta^c'', beta^c''')`` of the simulator's state-feedback loop at the points x:
    its carrier_command at the state the carrier bounds place (``beta = beta^c + beta~1``,
    ``beta_dot = beta^c' + beta~2``), beta^c''' by central differences along its vector field."""
    loop = StateFeedback(sc, disturbance_known=True)
    t = x[:, 0]
    e = space.R_e @ x[:, 1:7].T
    b = space.R_b @ x[:, 7:9].T * (0.0 if zero_b else 1.0)
    qd = loop.ref(t)
    X = np.zeros((8, t.size))
    X[0:3], X[3:6] = qd[:, 0].T + e[:3], qd[:, 1].T + e[3:]
    X[6] = loop.carrier_command(t, X)[2] + b[0]
    X[7] = loop.carrier_command(t, X)[3] + b[1]
    h = 1e-4
    dX = np.empty_like(X)
    loop.closed_loop(t, X, dX)
    third = (loop.carrier_command(t + h, X + h * dX)[4]
             - loop.carrier_command(t - h, X - h * dX)[4]) / (2 * h)
    return loop.carrier_command(t, X), third


@pytest.mark.parametrize("path, c_e", [(None, 0.004), (CERTIFIABLE, 8e-6)])
def test_error_form_loop_matches_the_simulator_at_points(path, c_e):
    """beta^c, beta^c', beta^c'' of the error-form loop on point intervals enclose the
    simulator's (to its rounding); beta^c''' (duals along the flow) agrees with central
    differences of the simulator's beta^c'' to O(h^2). The default scenario has a
    disturbance on every channel."""
    sc = default_scenario() if path is None else load(path)
    space = CarrierSpace(sc, *_domain(sc, c_e).key_matrices()) if False else \
        CarrierSpace(sc, _domain(sc, c_e).P_e, c_e, _domain(sc, c_e).P_beta, _domain(sc, c_e).c_beta)
    x = _points(space, 40, t_final=sc.simulation.t_final)
    (u1, u3, bc, bc1, bc2), third = _simulator(sc, space, x)
    boxes = [Interval(x[:, i]) for i in range(9)]
    t, q1, q2, b = space.state(boxes)
    mine = space.loop.command_derivatives(t, q1, q2, b)
    for got, want in zip(mine[:3], (bc, bc1, bc2)):
        tol = 1e-9 * (1.0 + np.abs(want))
        assert np.all((got.lo <= want + tol) & (want - tol <= got.hi))
        assert np.max(got.width) < 1e-6 * (1.0 + np.max(np.abs(want)))
    jerk = space.third(boxes)
    assert np.allclose(jerk.mid, third, rtol=1e-5, atol=1e-6 * (1 + np.abs(third).max()))


@pytest.fixture(scope="module")
def short_certifiable():
    """certifiable.toml over its first 0.4 s (the manoeuvre starts there) and its proven
    carrier bounds on a small budget."""
    sc = load(CERTIFIABLE).with_(t_final=0.4, settle_time=0.1)
    domain = _domain(sc, 8e-6)
    return sc, domain, carrier_bounds(sc, domain, max_evaluations=100)


def test_carrier_bounds_are_never_below_a_dense_sample(short_certifiable):
    sc, domain, bounds = short_certifiable
    space = CarrierSpace(sc, domain.P_e, domain.c_e, domain.P_beta, domain.c_beta)
    for b in bounds.values():
        assert b.method == "interval" and np.isfinite(b.value)
        assert b.attained is None or b.attained <= b.value
    x = _points(space, 3000, t_final=0.4)
    (_, _, _, _, second), third = _simulator(sc, space, x)
    assert np.abs(second).max() <= bounds["beta_c_ddot_sup"].value
    ref = x.copy()
    ref[:, 1:] = 0.0
    _, on_reference = _simulator(sc, space, ref)
    assert np.abs(on_reference).max() <= bounds["jerk_reference"].value
    # Sector ratios away from 0 (the central differences' error is divided by |w| there).
    away = _points(space, 3000, radius=(0.2, 1.0), t_final=0.4)
    e_only = away.copy()
    e_only[:, 7:] = 0.0
    at_e = _simulator(sc, space, e_only)[1]
    origin = e_only.copy()
    origin[:, 1:7] = 0.0
    at_0 = _simulator(sc, space, origin)[1]
    ratio_e = np.abs(at_e - at_0) / np.linalg.norm(away[:, 1:7], axis=1)
    assert ratio_e.max() <= bounds["jerk_sector_e"].value
    at_b = _simulator(sc, space, away)[1]
    ratio_b = np.abs(at_b - at_e) / np.linalg.norm(away[:, 7:9], axis=1)
    assert ratio_b.max() <= bounds["jerk_sector_beta"].value
    # The bounds are not vacuous: within a factor 2 of the samples on this domain.
    assert bounds["jerk_sector_beta"].value <= 2.0 * ratio_b.max()
    assert bounds["jerk_reference"].value <= 2.0 * np.abs(on_reference).max()


def test_proof_domain_checks_omega_beta():
    sc = default_scenario()
    P_e, _ = lyapunov_weights(sc.gains)
    with pytest.raises(Exception, match="P_beta"):
        ProofDomain(P_e, 1.0, 0.1, P_beta=-np.eye(2), c_beta=1.0)
    with pytest.raises(Exception, match="c_beta"):
        ProofDomain(P_e, 1.0, 0.1, P_beta=np.eye(2), c_beta=-1.0)


def test_a_lower_level_dual_on_the_left_hands_the_operation_to_the_higher():
    """Python never tries the reflected operator of the same type: ``lower op higher`` must
    still give the higher level's result, for each operator (known answers)."""
    x, y = 0.7, -1.3
    low, high = Dual(x, 1.0, MEAN_VALUE), Dual(y, 1.0, FLOW)
    for got, value, d_high, d_low in [
            (low + high, x + y, 1.0, 1.0), (low - high, x - y, -1.0, 1.0),
            (low * high, x * y, x, y), (low / high, x / y, -x / y ** 2, 1.0 / y),
            (2.0 - low * high, 2.0 - x * y, -x, -y)]:
        def value_of(z):
            return z.v if isinstance(z, Dual) else z
        assert got.level == FLOW and got.v.level == MEAN_VALUE
        assert got.v.v == pytest.approx(value) and value_of(got.d) == pytest.approx(d_high)
        assert got.v.d == pytest.approx(d_low)
    # and f_xy with its lower level first, against mpmath's mixed partial
    out = f_xy(Dual(x, 1.0, MEAN_VALUE), Dual(Dual(y, 0.0, MEAN_VALUE), 1.0, FLOW))
    exact = mpmath.diff(lambda a, b: a * mpmath.sin(b) / mpmath.sqrt(1 + a * a)
                        + mpmath.atan2(b, a + 3) + (a * b) ** 3, (x, y), (1, 1))
    assert out.d.d == pytest.approx(float(exact), rel=1e-10)


def test_jerk_gradient_encloses_the_simulators_gradient(short_certifiable):
    """CarrierSpace.jerk_gradient on the starting boxes of certifiable.toml's first 0.4 s:
    each box's enclosure holds |d beta^c''' / d w_b - shift| at random points of the box
    (central differences in w_b of the simulator's beta^c''', independent of the duals),
    lies inside the natural enclosure, and is far narrower than it."""
    from lrctl.intervals import partial

    sc, domain, _ = short_certifiable
    space = CarrierSpace(sc, domain.P_e, domain.c_e, domain.P_beta, domain.c_beta)
    x = [Interval(space.lo[:, j], space.hi[:, j]) for j in range(9)]
    shift = np.array([0.05, 0.2])
    enc, smear, _ = space.jerk_gradient(x, (7, 8), shift)
    natural = sum((partial(space.third, x, i) - s).square() for i, s in zip((7, 8), shift)).sqrt()
    assert np.all(enc.hi <= natural.hi) and np.mean(enc.width) < 0.2 * np.mean(natural.width)
    assert smear.shape == (len(space.lo), 9)
    n, h = 200, 1e-2
    box = RNG.integers(0, len(space.lo), n)
    p = _points(space, n, t_final=1.0)
    p[:, 0] = RNG.uniform(space.lo[box, 0], space.hi[box, 0])
    p[:, 7:9] *= 1.0 - h  # keep the differences' points inside the ball
    grad = []
    for k in (7, 8):
        up, down = p.copy(), p.copy()
        up[:, k] += h
        down[:, k] -= h
        grad.append((_simulator(sc, space, up)[1] - _simulator(sc, space, down)[1]) / (2 * h))
    sampled = np.hypot(grad[0] - shift[0], grad[1] - shift[1])
    assert np.all(sampled <= enc.hi[box] + 1e-7)


def test_structural_zero_derivatives_stay_exact_zeros():
    """A dual whose derivative part is a literal 0 (no dependence on the direction) gives
    exactly 0 through products, sums, quotients and the ufuncs, whatever the interval it
    multiplies (even an unbounded one); a real derivative part still gets the product rule."""
    x = Interval(np.array([0.5, -np.inf]), np.array([0.75, np.inf]))
    c = Dual(x, 0.0, MEAN_VALUE)
    with np.errstate(invalid="ignore"):  # sin and cos of the unbounded entry
        outs = _structural_zero_cases(c, x)
    for out in outs:
        assert isinstance(out, Dual) and type(out.d) is float and out.d == 0.0
    y = Dual(Interval(np.array([2.0, 2.0])), 1.0, MEAN_VALUE)
    prod = c * y  # d = x * 1: the unbounded value stays unbounded in the derivative
    assert np.array_equal(Interval.lift(prod.d).lo[:1], Interval.lift(x * 1.0).lo[:1])
    assert Interval.lift(prod.d).hi[1] == np.inf


def _structural_zero_cases(c, x):
    return (c * x, x * c, c + 2.0, 2.0 - c, -c, c / 3.0, np.sin(c), np.cos(c),
            np.sqrt(c * c), np.arctan2(c, 1.0 + c * c), c.square(), (c * c).reciprocal())
