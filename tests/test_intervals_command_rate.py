"""The carrier command's rate over intervals and its proven supremum
(lrctl.intervals.command_rate, lrctl.intervals.command_rate_bound / proven_command_rate).

:meth:`RateSpace.rate` is held against the simulator's own state-feedback loop
(:class:`lrctl.closed_loop.StateFeedback`, the model) at points; its enclosures over boxes
against points drawn in them; the bound against a dense sample drawn from the simulator's
loop, independently of lrctl.intervals (sampled <= proven, always).
"""

from __future__ import annotations

import numpy as np
import pytest

from lrctl.closed_loop import StateFeedback
from lrctl.intervals import Interval, RateSpace, command_rate_bound, floored, proven_command_rate
from lrctl.intervals import bounds as bounds_module
from lrctl.intervals import cache as cache_module
from lrctl.intervals.arithmetic import centred
from lrctl.intervals.carrier import CARRIER_BALLS
from lrctl.intervals.command_rate import angle_rate, error_coordinates
from lrctl.intervals.dual import MEAN_VALUE, Dual
from lrctl.scenario import default_scenario, load
from lrctl.simulation import lyapunov_weights

RNG = np.random.default_rng(20261216)
CERTIFIABLE = "analysis/certifiable.toml"
#: (scenario, c_e, delta): the default's thick domain (|e1_alpha| up to about 0.7 rad, as
#: verify's) and certifiable.toml's thin one.
DOMAINS = [(None, 4.6, 0.1), (CERTIFIABLE, 8e-6, 2.5e-4)]


def _scenario(path, **changes):
    sc = default_scenario() if path is None else load(path)
    return sc.with_(**changes) if changes else sc


def _points(n, t_final):
    """n points (t, w (6), wb1, 0): half on the sphere |w| = 1, |wb1| = 1 for a quarter."""
    t = RNG.uniform(0.0, t_final, n)
    w = RNG.standard_normal((n, 6))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    w *= np.where(RNG.random(n) < 0.5, 1.0, RNG.random(n) ** (1 / 6))[:, None]
    wb = np.where(RNG.random(n) < 0.25, RNG.choice([-1.0, 1.0], n), RNG.uniform(-1.0, 1.0, n))
    return np.column_stack([t, w, wb, np.zeros(n)])


def _simulator_rate(sc, space, x):
    """``beta^c'`` of the simulator's state-feedback loop (on [plant]) at the points x, at the
    state they stand for: ``e = T^-1 R_y w``, ``beta = beta^c + delta wb1``."""
    loop = StateFeedback(sc.with_(true_plant=None), disturbance_known=True)
    t = x[:, 0]
    e = np.linalg.solve(error_coordinates(sc.gains.k1, sc.gains.k2), space.R_y @ x[:, 1:7].T)
    qd = loop.ref(t)
    X = np.zeros((8, t.size))
    X[0:3], X[3:6] = qd[:, 0].T + e[:3], qd[:, 1].T + e[3:]
    X[6] = loop.carrier_command(t, X)[2] + space.delta * x[:, 7]
    return loop.carrier_command(t, X)[3], e


@pytest.mark.parametrize("path, c_e, delta", DOMAINS)
def test_rate_matches_the_simulator_at_points_and_covers_omega_e(path, c_e, delta):
    sc = _scenario(path)
    P_e = lyapunov_weights(sc.gains)[0]
    space = RateSpace(sc, P_e, c_e, delta)
    x = _points(60, sc.simulation.t_final)
    want, e = _simulator_rate(sc, space, x)
    got = space.rate([Interval(x[:, i]) for i in range(9)])
    tol = 1e-9 * (1.0 + np.abs(want))
    assert np.all((got.lo <= want + tol) & (want - tol <= got.hi))
    assert np.max(got.width) < 1e-8 * (1.0 + np.max(np.abs(want)))
    # The coordinates are Omega_e's: |w| <= 1 is e^T P_e e <= c_e (equality on the sphere).
    level = np.einsum("in,ij,jn->n", e, P_e, e) / c_e
    radius = np.linalg.norm(x[:, 1:7], axis=1) ** 2
    assert np.allclose(level, radius, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("path, c_e, delta", DOMAINS)
@pytest.mark.parametrize("half", [0.02, 0.2, 0.5])
def test_enclosures_hold_every_point_of_their_box(path, c_e, delta, half):
    """Natural and mean-value enclosures over random boxes (cut to the domain's ranges) hold
    the simulator's rate at points drawn inside them."""
    sc = _scenario(path)
    P_e = lyapunov_weights(sc.gains)[0]
    space = RateSpace(sc, P_e, c_e, delta, thrust_floor=1.0)
    centre = _points(12, sc.simulation.t_final - 0.05)
    lo, hi = centre - half, centre + half
    lo[:, 0], hi[:, 0] = centre[:, 0], centre[:, 0] + 0.05
    lo[:, 8] = hi[:, 8] = 0.0
    boxes = [Interval(lo[:, i], hi[:, i]) for i in range(9)]
    natural = space.rate(boxes)
    mean_value = centred(space.rate, boxes, balls=CARRIER_BALLS)[0]
    for _ in range(20):
        x = lo + RNG.random(lo.shape) * (hi - lo)
        x = space.project(x)  # the rate is claimed on the domain
        inside = np.all((x >= lo) & (x <= hi), axis=1)
        want, _ = _simulator_rate(sc, space, x)
        for enc in (natural, mean_value):
            tol = 1e-9 * (1.0 + np.abs(want))
            assert np.all(((enc.lo <= want + tol) & (want - tol <= enc.hi)) | ~inside)


def test_angle_rate_holds_every_point_of_random_boxes_and_tightens_the_quotient():
    """Random boxes of (A, B, A', B'), some straddling 0 in A or B (that form is then
    unbounded) and some of points: the intersection with the two divided-through forms holds
    (A B' - B A') / (A^2 + B^2) at points drawn in each box, sampled <= enclosed always; it
    is never wider than the quotient's natural enclosure, and narrower on most boxes."""
    n = 400
    centre = RNG.uniform(-5.0, 5.0, (4, n))
    half = RNG.uniform(0.0, 3.0, (4, n)) * (RNG.random((4, n)) < 0.9)
    lo, hi = centre - half, centre + half
    A, B, Ad, Bd = (Interval(lo[k], hi[k]) for k in range(4))
    natural = (A * Bd - B * Ad) / (A * A + B * B)
    out = angle_rate(natural, A, B, Ad, Bd)
    assert np.all(out.lo >= natural.lo) and np.all(out.hi <= natural.hi)
    far = (A.lo > 0) | (A.hi < 0) | (B.lo > 0) | (B.hi < 0)
    assert np.mean(out.width[far] < 0.9 * natural.width[far]) > 0.5
    for _ in range(50):
        a, b, ad, bd = lo + RNG.random(lo.shape) * (hi - lo)
        q = (a * bd - b * ad) / (a * a + b * b)
        tol = 1e-12 * (1.0 + np.abs(q))
        assert np.all((out.lo <= q + tol) & (q - tol <= out.hi))
    # at a point: one number, the quotient's, up to rounding
    x = [Interval(np.array([v])) for v in (1.5, -2.0, 0.3, 4.0)]
    point = angle_rate((x[0] * x[3] - x[1] * x[2]) / (x[0] * x[0] + x[1] * x[1]), *x)
    assert abs(point.lo[0] - (1.5 * 4.0 + 2.0 * 0.3) / 6.25) < 1e-14 and point.width[0] < 1e-14


def _dense_sup(sc, space, n):
    x = _points(n, sc.simulation.t_final)
    return float(np.max(np.abs(_simulator_rate(sc, space, x)[0])))


def test_bound_on_the_thin_domain_is_never_below_a_dense_sample_and_is_tight():
    """certifiable.toml over its first 0.6 s (the Lyapunov P_e, not verify's): the bound lies
    above a dense sample of 20 000 points and within 3 % of the best point it found (1.7 %
    measured on 6 000 boxes a sign; the dense sample is 2.8 % below that point)."""
    sc = _scenario(CERTIFIABLE, t_final=0.6, settle_time=0.1)
    P_e = lyapunov_weights(sc.gains)[0]
    c_e, delta = DOMAINS[1][1:]
    m = command_rate_bound(sc, P_e, c_e, delta, 17.0, max_evaluations=6000, rtol=0.01)
    dense = _dense_sup(sc, RateSpace(sc, P_e, c_e, delta), 20_000)
    assert dense <= m.upper < 1.03 * m.lower


def test_bound_on_the_thick_domain_is_never_below_a_dense_sample():
    """The default scenario's thick domain over its first second: finite with a thrust floor
    below inf u1^c (proven on this domain: 4.458 N on verify's), above a dense sample; it
    stops on its box budget far above it (README)."""
    sc = _scenario(None, t_final=1.0, settle_time=0.1)
    P_e = lyapunov_weights(sc.gains)[0]
    c_e, delta = DOMAINS[0][1:]
    m = command_rate_bound(sc, P_e, c_e, delta, 4.0, max_evaluations=3000, rtol=0.01)
    dense = _dense_sup(sc, RateSpace(sc, P_e, c_e, delta), 20_000)
    assert np.isfinite(m.upper) and dense <= m.upper
    assert m.lower <= dense * (1 + 1e-9)  # the best box centre is a point of the domain


def test_floored_is_the_identity_above_its_floor_and_widens_the_derivative_where_it_acts():
    v = Interval(np.array([1.0, 4.0, -1.0]), np.array([3.0, 5.0, 2.0]))
    out = floored(v, 2.0)
    assert list(out.lo) == [2.0, 4.0, 2.0] and list(out.hi) == [3.0, 5.0, 2.0]
    d = floored(Dual(v, Interval(np.array([0.5, 0.5, -3.0]), np.array([1.0, 1.0, -1.0])), MEAN_VALUE), 2.0)
    assert list(d.d.lo) == [0.0, 0.5, -3.0] and list(d.d.hi) == [1.0, 1.0, 0.0]


def test_cache_reads_back_and_every_input_is_in_the_key(monkeypatch, tmp_path):
    """A second call reads the stored Maximum back exactly; a changed Omega_e, delta, floor,
    budget or plant computes again; the observer (not an input) does not."""
    monkeypatch.setattr(cache_module, "cache_dir", lambda: tmp_path)
    calls = []

    def stand_in(*args, **kwargs):  # each call a new number: a read-back must return the stored one
        calls.append(kwargs)
        return bounds_module.Maximum(upper=1.0 + len(calls), lower=0.5, argmax=(0.0,) * 9,
                                     evaluations=len(calls), converged=True)

    monkeypatch.setattr(bounds_module, "command_rate_bound", stand_in)
    sc = _scenario(CERTIFIABLE)
    P_e = lyapunov_weights(sc.gains)[0]
    args = (P_e, 8e-6, 2.5e-4, 17.0)
    first = proven_command_rate(sc, *args)
    assert proven_command_rate(sc.with_(eps=0.05), *args) == first and len(calls) == 1
    changed = [(sc, (2 * P_e, *args[1:]), {}), (sc, (P_e, 9e-6, *args[2:]), {}),
               (sc, (P_e, 8e-6, 3e-4, 17.0), {}), (sc, (P_e, 8e-6, 2.5e-4, 16.0), {}),
               (sc, args, {"max_evaluations": 7}), (sc.with_(plant={"m_Q": 2.0}), args, {})]
    for n, (s, a, kw) in enumerate(changed, start=2):
        assert proven_command_rate(s, *a, **kw).upper == 1.0 + n and len(calls) == n


def test_tight_thrust_floor_cache_reads_back_and_its_inputs_are_in_the_key(monkeypatch, tmp_path):
    """lrctl.intervals.proven_thrust_floor: read back exactly; a changed Omega_e, delta, budget,
    tolerance or plant computes again; the observer does not."""
    from lrctl.intervals import proven_thrust_floor
    from lrctl.intervals import tight_thrust

    monkeypatch.setattr(cache_module, "cache_dir", lambda: tmp_path)
    calls = []

    def stand_in(*args, **kwargs):
        calls.append(kwargs)
        return bounds_module.Maximum(upper=-1.0 - len(calls), lower=-9.0, argmax=(0.0,) * 8,
                                     evaluations=len(calls), converged=True)

    monkeypatch.setattr(tight_thrust, "thrust_floor_bound", stand_in)
    sc = _scenario(CERTIFIABLE)
    P_e = lyapunov_weights(sc.gains)[0]
    args = (P_e, 8e-6, 2.5e-4)
    first = proven_thrust_floor(sc, *args)
    assert proven_thrust_floor(sc.with_(eps=0.05), *args) == first and len(calls) == 1
    changed = [(sc, (2 * P_e, *args[1:]), {}), (sc, (P_e, 9e-6, 2.5e-4), {}), (sc, (P_e, 8e-6, 3e-4), {}),
               (sc, args, {"max_evaluations": 7}), (sc, args, {"rtol": 0.1}), (sc.with_(plant={"m_Q": 2.0}), args, {})]
    for n, (s, a, kw) in enumerate(changed, start=2):
        assert proven_thrust_floor(s, *a, **kw).upper == -1.0 - n and len(calls) == n
