"""Branch and bound and the allocation's interval forms (lrctl.intervals.branch_and_bound,
lrctl.intervals.allocation, the thrust and attitude functions of lrctl.intervals.constants).

Each is held against something computed without it: the simulator's float allocation, a
polynomial whose maximum is known in closed form, random points of boxes and balls.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from lrctl.control import allocate, commanded_force
from lrctl.intervals import CommandSpace, Interval, ProofDomain, centred, maximize
from lrctl.intervals.allocation import polar_allocation
from lrctl.intervals.branch_and_bound import ball_contract
from lrctl.intervals.constants import attitude, thrust, thrust_floor, vertical_thrust
from lrctl.intervals.domain import COMMAND_BALL
from lrctl.scenario import default_scenario
from lrctl.simulation import lyapunov_weights

RNG = np.random.default_rng(20261216)


def test_polar_allocation_is_the_simulators_allocation():
    sc = default_scenario()
    p, g = sc.plant.as_array(), sc.gains
    n = 5000
    alpha, alpha_dot = RNG.uniform(-1.4, 1.4, n), RNG.uniform(-3, 3, n)
    e = RNG.normal(size=(6, n))
    s = RNG.uniform(-2, 2, (3, n))
    qdd = RNG.normal(size=(3, n))
    tau = commanded_force(alpha, alpha_dot, *e, *s, *qdd, g.k1, g.k2, p)
    u1, u3, beta = allocate(*tau, alpha, p)
    v = [qdd[j] - g.k1 * e[j] - g.k2 * e[3 + j] - s[j] for j in range(3)]
    pu1, pu3, pbeta = polar_allocation(alpha, alpha_dot, *v, p)
    scale = 1.0 + np.abs(u1)
    assert np.all(np.abs(pu1 - u1) <= 1e-12 * scale)
    assert np.all(np.abs(pu3 - u3) <= 1e-12 * (1.0 + np.abs(u3)))
    # The same angle (mod 2 pi): the polar form is alpha + atan2, not wrapped.
    turn = np.angle(np.exp(1j * (pbeta - beta)))
    assert np.all(np.abs(turn) <= 1e-11)


def test_ball_contract_keeps_every_point_of_the_ball():
    lo = RNG.uniform(-1.2, 1.0, (400, 3))
    hi = lo + RNG.uniform(0.0, 1.0, (400, 3))
    a, b = ball_contract(lo, hi, [(0, 1, 2)])
    assert np.all(a >= lo) and np.all(b <= hi)
    empty = np.any(a > b, axis=1)
    nearest = np.clip(0.0, lo, hi)
    outside = np.einsum("ij,ij->i", nearest, nearest) > 1.0 + 1e-12
    assert np.all(empty[outside]) and not np.any(empty[~outside & (np.einsum(
        "ij,ij->i", nearest, nearest) < 1.0 - 1e-12)])
    for _ in range(50):
        x = lo + RNG.random(lo.shape) * (hi - lo)
        inside = np.einsum("ij,ij->i", x, x) <= 1.0
        assert np.all((a[inside] <= x[inside]) & (x[inside] <= b[inside]))
    # A box inside the ball is left alone; one corner box is cut to the ball's extent.
    a, b = ball_contract(np.array([[-0.3, 0.1, 0.0], [0.5, 0.5, 0.5]]),
                         np.array([[0.2, 0.4, 0.3], [2.0, 2.0, 2.0]]), [(0, 1, 2)])
    assert np.allclose(a[0], [-0.3, 0.1, 0.0]) and np.allclose(b[0], [0.2, 0.4, 0.3])
    assert np.allclose(b[1], math.sqrt(0.5), rtol=1e-12)


def test_branch_and_bound_on_a_polynomial_with_a_known_maximum():
    """x y - x^4 - y^4 on [-2, 2]^2: maximum 1/8 at +-(1/2, 1/2) (x = y, x^2 = 1/4)."""
    f = lambda v: v[0] * v[1] - v[0] ** 4 - v[1] ** 4
    m = maximize(lambda x: centred(f, x), [-2.0, -2.0], [2.0, 2.0], rtol=1e-6,
                 max_evaluations=100_000)
    assert m.converged and m.stopped == "converged"
    assert m.lower <= 0.125 <= m.upper
    assert m.upper - m.lower <= 1e-6 * abs(m.lower)
    assert min(abs(abs(m.argmax[0]) - 0.5), abs(abs(m.argmax[1]) - 0.5)) < 1e-2
    # A budget too small to converge says so, and the bound is still sound.
    short = maximize(lambda x: centred(f, x), [-2.0, -2.0], [2.0, 2.0], rtol=1e-6,
                     max_evaluations=8)
    assert not short.converged and short.stopped == "boxes"
    assert short.upper >= 0.125 and short.upper - short.lower > 1e-6 * abs(short.lower)


@pytest.fixture(scope="module")
def wide_space():
    """The default scenario on a thick Omega_e (the Lyapunov P_e at c_e = 0.1: |e1_alpha| up
    to 0.31 rad, |k1 e1 + k2 e2| up to 3.2 m/s^2), where the world-frame allocation's
    enclosures are unbounded on boxes of a tenth of the domain. (At c_e = 0.5 the thrust's
    vertical part does reach below 0: -3.4 N at a point.)"""
    sc = default_scenario()
    P_e, _ = lyapunov_weights(sc.gains)
    return CommandSpace(sc, ProofDomain(P_e, 0.1, sc.certificate.delta))


def _points_of(lo, hi, k):
    """k random points of each box (one array (n, 8) per draw) and whether their w part is
    in the unit ball (the domain)."""
    for _ in range(k):
        x = lo + RNG.random(lo.shape) * (hi - lo)
        yield x, np.einsum("ij,ij->i", x[:, 1:5], x[:, 1:5]) <= 1.0


def test_thrust_floor_is_below_the_thrust_and_equal_at_the_centre(wide_space):
    space = wide_space
    c = space.project(np.column_stack([RNG.uniform(0, 10, 300), RNG.uniform(-0.6, 0.6, (300, 4)),
                                       RNG.uniform(-1, 1, (300, 3))]))
    half = np.concatenate([[0.05], np.full(4, 0.05), np.full(3, 0.05)])
    lo, hi = c - half, c + half
    box = [Interval(lo[:, j], hi[:, j]) for j in range(8)]
    floor, natural = thrust_floor(space, box), thrust(space, box)
    assert np.all(floor.lo <= natural.hi)
    for x, _ in _points_of(lo, hi, 20):
        point = [Interval(x[:, j]) for j in range(8)]
        assert np.all(floor.lo <= thrust(space, point).lo + 1e-9)
    at_centre = thrust_floor(space, [Interval(c[:, j]) for j in range(8)])
    u1 = thrust(space, [Interval(c[:, j]) for j in range(8)])
    assert np.allclose(at_centre.mid, u1.mid, rtol=1e-12)


def test_attitude_with_a_proven_vertical_floor_encloses_the_samples(wide_space):
    space = wide_space
    lo, hi = space.lo, space.hi
    vertical = maximize(lambda x: centred(lambda y: -vertical_thrust(space, y), x,
                                          balls=(COMMAND_BALL,)), lo, hi,
                        contract=space.contract, project=space.project,
                        collapsible=space.collapsible, scale=space.scale(), rtol=0.25,
                        max_evaluations=8000)
    floor = -vertical.upper
    assert floor > 0.0
    # Boxes of the domain: the enclosures with the floor contain every sampled value.
    cut = np.column_stack([np.linspace(0, 9.5, 40), RNG.uniform(-0.6, 0.3, (40, 4)),
                           RNG.uniform(-1, 0.5, (40, 3))])
    box_lo, box_hi = space.contract(cut, cut + np.concatenate([[0.5], np.full(7, 0.4)]))
    keep = np.all(box_lo <= box_hi, axis=1)
    box_lo, box_hi = box_lo[keep], box_hi[keep]
    box = [Interval(box_lo[:, j], box_hi[:, j]) for j in range(8)]
    beta = attitude(space, box, floor)
    assert np.all(np.isfinite(beta.lo)) and np.all(beta.hi - beta.lo < np.pi)
    for x, inside in _points_of(box_lo, box_hi, 30):
        point = [Interval(x[:, j]) for j in range(8)]
        b = attitude(space, point).mid[inside]
        assert np.all(vertical_thrust(space, point).mid[inside] >= floor)
        assert np.all((beta.lo[inside] <= b + 1e-12) & (b <= beta.hi[inside] + 1e-12))
        assert np.all(thrust(space, point).mid[inside] > 0.0)


def test_maximize_stops_once_a_point_exceeds_what_the_caller_needs():
    f = lambda v: v[0] * v[1] - v[0] ** 4 - v[1] ** 4
    m = maximize(lambda x: centred(f, x), [-2.0, -2.0], [2.0, 2.0], rtol=1e-9,
                 max_evaluations=100_000, beyond=0.1)
    assert m.stopped == "exceeded" and not m.converged
    assert 0.1 < m.lower <= 0.125 <= m.upper


def test_reference_enclosures_kept_per_box_are_the_fresh_ones():
    from lrctl.intervals import IntervalReference

    sc = default_scenario()
    t = Interval(np.array([0.1, 2.3, 5.0]), np.array([0.3, 2.4, 5.5]))
    kept = IntervalReference(sc.reference, sc.simulation.t_final)
    for order in (1, 4, 2, 0):
        got = kept(t, order)
        fresh = IntervalReference(sc.reference, sc.simulation.t_final)(t, order)
        assert len(got) == order + 1
        for k in range(order + 1):
            for j in range(3):
                assert np.array_equal(got[k][j].lo, fresh[k][j].lo)
                assert np.array_equal(got[k][j].hi, fresh[k][j].hi)
    # Another box with other values is not served from the first one's entry.
    other = Interval(t.lo + 1.0, t.hi + 1.0)
    assert not np.array_equal(kept(other, 1)[0][0].lo, kept(t, 1)[0][0].lo)


def test_integer_power_of_intervals_and_duals():
    from lrctl.intervals import Dual

    x = Interval(np.array([-1.5, 0.5]), np.array([0.5, 2.0]))
    cube, fourth = x ** 3, x ** 4
    for s in np.linspace(0.0, 1.0, 11):
        v = x.lo + s * (x.hi - x.lo)
        assert np.all((cube.lo <= v ** 3) & (v ** 3 <= cube.hi))
        assert np.all((fourth.lo <= v ** 4) & (v ** 4 <= fourth.hi))
    assert np.all(fourth.lo >= 0.0)  # an even power of an interval around 0 is a square
    d = Dual(1.7, 1.0) ** 5
    assert math.isclose(d.v, 1.7 ** 5) and math.isclose(d.d, 5 * 1.7 ** 4)
    with pytest.raises(ValueError, match="positive integer powers"):
        x ** 0


def test_command_space_functions_are_the_simulators_allocation_at_points(wide_space):
    """thrust, attitude (world frame, with and without a floor) and vertical_thrust at points
    of the domain against lrctl.control on the same inputs (tau^c from commanded_force)."""
    space = wide_space
    n = 2000
    x = space.project(np.column_stack([RNG.uniform(0, 10, n), RNG.normal(size=(n, 4)),
                                       RNG.uniform(-1, 1, (n, 3)) * space.sigma]))
    point = [Interval(x[:, j]) for j in range(8)]
    e1a, e2a, zx, zy = space.error_image([x[:, j] for j in range(1, 5)])
    q = space.reference(Interval(x[:, 0]), 2)
    alpha, alpha_dot = q[0][2].mid + e1a, q[1][2].mid + e2a
    zero = np.zeros(n)
    tau = commanded_force(alpha, alpha_dot, zero, zero, e1a, zero, zero, e2a, zx + x[:, 5],
                          zy + x[:, 6], x[:, 7], q[2][0].mid, q[2][1].mid, q[2][2].mid,
                          space.k1, space.k2, space.p)
    u1, _, beta = allocate(*tau, alpha, space.p)
    assert np.allclose(thrust(space, point).mid, u1, rtol=1e-12, atol=1e-12)
    assert np.allclose(attitude(space, point).mid, beta, rtol=0, atol=1e-12)
    assert np.allclose(vertical_thrust(space, point).mid, u1 * np.cos(beta), rtol=1e-12, atol=1e-11)
    above = vertical_thrust(space, point).mid > 1.0
    assert np.allclose(attitude(space, point, 1.0).mid[above], beta[above], rtol=0, atol=1e-12)
