"""Interval arithmetic, branch and bound and the proven constants (lrctl.intervals).

Every primitive is checked for inclusion against mpmath at 50 digits at random points of
random intervals; the branch and bound on functions with a known maximum; the proven
constants against dense samples of the domain (sampled <= proven, always).
"""

from __future__ import annotations

import json
import math

import mpmath
import numpy as np
import pytest

from lrctl.control import allocate, commanded_force
from lrctl.exceptions import ConfigError
from lrctl.intervals import (HALF_PI, Interval, IntervalReference, ProofDomain,
                             allocation_gain, attitude_direction, cache_dir, centred,
                             direction_factor, maximize, proven_bounds)
from lrctl.jets import Jet
from lrctl.model import mass_matrix
from lrctl.reference import ReferenceTrajectory
from lrctl.scenario import default_scenario, load
from lrctl.simulation import lyapunov_weights

mpmath.mp.dps = 50
RNG = np.random.default_rng(20261216)


def random_intervals(n, scale):
    """n intervals of mixed sign and width, magnitude ~ scale."""
    a = RNG.standard_normal(n) * scale
    w = np.abs(RNG.standard_normal(n)) * scale * 10.0 ** RNG.uniform(-12, 0, n)
    return Interval(a, a + w)


def points_in(x: Interval, k=5):
    """k points per interval: both ends and random interior points."""
    s = np.concatenate([[0.0, 1.0], RNG.random(k - 2)])
    return [x.lo + si * (x.hi - x.lo) for si in s]


def assert_encloses(result: Interval, exact_values, i):
    exact = exact_values
    lo, hi = mpmath.mpf(float(result.lo[i])), mpmath.mpf(float(result.hi[i]))
    assert lo <= exact <= hi, (float(result.lo[i]), exact, float(result.hi[i]))


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3])
@pytest.mark.parametrize("op", ["add", "sub", "mul", "div", "square", "cube"])
def test_arithmetic_encloses_mpmath(op, scale):
    n = 200
    x, y = random_intervals(n, scale), random_intervals(n, scale)
    if op == "div":  # keep the divisor away from 0
        y = Interval(np.abs(y.lo) + scale * 0.1, np.abs(y.lo) + y.width + scale * 0.1)
    fn = {"add": lambda a, b: a + b, "sub": lambda a, b: a - b, "mul": lambda a, b: a * b,
          "div": lambda a, b: a / b, "square": lambda a, b: a * a, "cube": lambda a, b: a ** 3}[op]
    out = fn(x, y) if op not in ("square", "cube") else fn(x, None)
    for px in points_in(x):
        for py in points_in(y, 3):
            for i in range(n):
                a, b = mpmath.mpf(float(px[i])), mpmath.mpf(float(py[i]))
                exact = fn(a, b) if op not in ("square", "cube") else fn(a, None)
                assert_encloses(out, exact, i)


@pytest.mark.parametrize("scale", [0.1, 3.0, 300.0])
@pytest.mark.parametrize("name", ["sin", "cos"])
def test_periodic_functions_enclose_mpmath(name, scale):
    n = 300
    x = random_intervals(n, scale)
    out = getattr(np, name)(x)
    ref = getattr(mpmath, name)
    for p in points_in(x, 6):
        for i in range(n):
            assert_encloses(out, ref(mpmath.mpf(float(p[i]))), i)
    # Extremes inside the interval are included.
    wide = np.sin(Interval(np.array([1.0]), np.array([2.0])))
    assert wide.hi[0] == 1.0


def test_sqrt_and_abs_enclose_mpmath():
    n = 300
    x = random_intervals(n, 10.0)
    x = Interval(np.abs(x.lo), np.abs(x.lo) + x.width)
    out = np.sqrt(x)
    for p in points_in(x):
        for i in range(n):
            assert_encloses(out, mpmath.sqrt(mpmath.mpf(float(p[i]))), i)
    y = random_intervals(n, 1.0)
    out = abs(y)
    for p in points_in(y):
        for i in range(n):
            assert_encloses(out, abs(mpmath.mpf(float(p[i]))), i)


def test_arctan2_encloses_mpmath():
    n = 400
    y, x = random_intervals(n, 1.0), random_intervals(n, 1.0)
    out = np.arctan2(y, x)
    for py in points_in(y, 4):
        for px in points_in(x, 4):
            for i in range(n):
                assert_encloses(out, mpmath.atan2(mpmath.mpf(float(py[i])), mpmath.mpf(float(px[i]))), i)


def test_jets_of_intervals_enclose_the_derivative():
    """The kernels' Taylor jets run on intervals: d/dx [x sin(x) / sqrt(1 + x^2)]."""
    x = random_intervals(200, 2.0)
    f = lambda v: v * np.sin(v) / np.sqrt(1.0 + v * v)
    d = f(Jet(x, 1.0, 0.0))
    for p in points_in(x):
        for i in range(200):
            exact = mpmath.diff(lambda s: s * mpmath.sin(s) / mpmath.sqrt(1 + s * s), mpmath.mpf(float(p[i])))
            assert_encloses(Interval.lift(d.d1), exact, i)


def test_kernels_run_on_intervals_and_enclose_point_values():
    """allocate(commanded_force(...)) on boxes contains the float kernel at points of them."""
    sc = default_scenario()
    p = sc.plant.as_array()
    n = 500
    lo = RNG.uniform(-1, 1, (n, 5)) * np.array([0.5, 1.0, 3.0, 3.0, 3.0])
    hi = lo + RNG.uniform(0, 0.05, (n, 5))
    box = [Interval(lo[:, j], hi[:, j]) for j in range(5)]
    zero = Interval(np.zeros(n))

    def run(alpha, alpha_dot, vx, vy, va):
        tau = commanded_force(alpha, alpha_dot, zero * 0 if isinstance(alpha, Interval) else 0.0,
                              0.0, 0.0, 0.0, 0.0, 0.0, -vx, -vy - 0.0, -va, 0.0, 0.0, 0.0, 4.0, 4.0, p)
        return allocate(*tau, alpha, p)

    out = run(*box)
    for s in RNG.random((5, 5)):
        point = [lo[:, j] + s[j] * (hi[:, j] - lo[:, j]) for j in range(5)]
        values = run(*point)
        for enclosure, v in zip(out, values):
            tol = 1e-12 * (1.0 + np.abs(v))
            assert np.all(enclosure.lo - tol <= v) and np.all(v <= enclosure.hi + tol)


@pytest.mark.parametrize("path", [None, "analysis/certifiable.toml"])
def test_interval_reference_encloses_a_dense_sample(path):
    sc = default_scenario() if path is None else load(path)
    ref = IntervalReference(sc.reference, sc.simulation.t_final)
    exact = ReferenceTrajectory(sc.reference)
    a = RNG.uniform(0.0, sc.simulation.t_final, 300)
    w = RNG.uniform(0.0, 0.2, 300)
    boxes = []
    for ai, wi in zip(a, w):  # keep every box inside one piece
        piece = ref.pieces[np.searchsorted(ref.pieces[:, 1], ai)]
        boxes.append((max(ai, piece[0]), min(ai + wi, piece[1])))
    t = Interval(np.array([b[0] for b in boxes]), np.array([b[1] for b in boxes]))
    q = ref(t, 5)
    for s in np.linspace(0.0, 1.0, 21):
        qs = exact(t.lo + s * (t.hi - t.lo))
        # The 5th derivative of a degree-9 segment jumps at the segment's ends; a box there
        # encloses the one-sided value of its own segment.
        for k in range(6 if 0.0 < s < 1.0 else 5):
            for j in range(3):
                v = qs[:, k, j]
                tol = 1e-9 * (1.0 + np.abs(v))
                assert np.all(q[k][j].lo - tol <= v) and np.all(v <= q[k][j].hi + tol), (k, j)


# --------------------------------------------------------------------------- branch and bound


def test_branch_and_bound_finds_a_known_maximum():
    """sin x + sin y on [0, 7]^2: maximum 2 at (pi/2, pi/2), a second peak at 5 pi/2."""
    f = lambda v: np.sin(v[0]) + np.sin(v[1])
    m = maximize(lambda x: centred(f, x), [0.0, 0.0], [7.0, 7.0], rtol=1e-6,
                 max_evaluations=200_000)
    assert m.converged
    assert m.lower <= 2.0 <= m.upper
    assert m.upper - 2.0 < 3e-6
    assert min(abs(m.argmax[0] - c) for c in (math.pi / 2, 5 * math.pi / 2)) < 1e-2


def test_branch_and_bound_on_the_unit_ball():
    """w1 + 2 w2 on |w| <= 1: maximum sqrt(5), with the exact box test of the ball."""
    f = lambda v: v[0] + 2.0 * v[1]
    feasible = lambda a, b: np.einsum("ij,ij->i", np.clip(0.0, a, b), np.clip(0.0, a, b)) <= 1.0
    project = lambda x: x / np.maximum(np.linalg.norm(x, axis=1), 1.0)[:, None]
    m = maximize(lambda x: centred(f, x, balls=((0, 1),)), [-1.0, -1.0], [1.0, 1.0],
                 feasible=feasible, project=project, rtol=1e-6, max_evaluations=100_000)
    assert m.lower <= math.sqrt(5.0) <= m.upper
    assert m.upper - math.sqrt(5.0) < 1e-5
    # Without the ball, the box maximum 3 is the answer.
    box = maximize(lambda x: centred(f, x), [-1.0, -1.0], [1.0, 1.0], rtol=1e-9)
    assert abs(box.upper - 3.0) < 1e-9


def test_centred_form_contains_the_range_and_is_inside_the_natural_one():
    # Each variable appears several times: the natural enclosure overestimates (dependency).
    f = lambda v: v[0] * (1.0 - v[0]) + v[1] * (v[0] - v[1]) + np.sin(v[0] - v[1])
    lo = RNG.uniform(-2, 2, (300, 2))
    hi = lo + RNG.uniform(0, 0.05, (300, 2))
    x = [Interval(lo[:, j], hi[:, j]) for j in range(2)]
    natural = f(x)
    enc, smear, slope = centred(f, x)
    assert np.all(enc.lo >= natural.lo) and np.all(enc.hi <= natural.hi)
    assert np.mean(enc.width) < 0.8 * np.mean(natural.width)
    for s in RNG.random((50, 2)):
        v = f([lo[:, 0] + s[0] * (hi[:, 0] - lo[:, 0]), lo[:, 1] + s[1] * (hi[:, 1] - lo[:, 1])])
        assert np.all(enc.lo - 1e-12 <= v) and np.all(v <= enc.hi + 1e-12)


def test_maximize_rejects_an_inverted_box():
    with pytest.raises(ValueError, match="lo <= hi"):
        maximize(lambda x: x[0], [1.0], [0.0])


# --------------------------------------------------------------------------- the constants


def _domain(sc, c_e, force=None):
    P_e, _ = lyapunov_weights(sc.gains)
    return ProofDomain(P_e, c_e, sc.certificate.delta, force)


def test_proof_domain_rejects_bad_input():
    P_e, _ = lyapunov_weights(default_scenario().gains)
    with pytest.raises(ConfigError, match="P_e"):
        ProofDomain(np.eye(5), 1.0, 0.1)
    with pytest.raises(ConfigError, match="P_e"):
        ProofDomain(-np.eye(6), 1.0, 0.1)
    with pytest.raises(ConfigError, match="c_e"):
        ProofDomain(P_e, -1.0, 0.1)
    with pytest.raises(ConfigError, match="delta"):
        ProofDomain(P_e, 1.0, 2.0)
    with pytest.raises(ConfigError, match="force_error_max"):
        ProofDomain(P_e, 1.0, 0.1, float("nan"))


def dense_sample(sc, domain: ProofDomain, n=60_000):
    """u1^c, beta^c and the secant |e_beta(beta^c + b) - e_beta(beta^c)| / |b| at random points
    of the domain, from the float kernels, drawn independently of lrctl.intervals and of
    lrctl.stability: t uniform, e on and inside the 6-D ellipsoid, sigma_q at the vertices and
    inside its box, |b| <= delta."""
    from lrctl.stability.domain import attitude_coupling

    p = sc.plant.as_array()
    g = sc.gains
    t = RNG.uniform(0.0, sc.simulation.t_final, n)
    z = RNG.standard_normal((n, 6))
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    z *= np.where(RNG.random(n) < 0.5, 1.0, RNG.random(n) ** (1 / 6))[:, None]
    w, V = np.linalg.eigh(domain.P_e)
    e = np.sqrt(domain.c_e) * z @ ((V / np.sqrt(w)) @ V.T).T
    bounds = np.array([sc.disturbance.bound(ch) for ch in ("x", "y", "alpha")])
    s = np.where(RNG.random((n, 1)) < 0.5, RNG.choice([-1.0, 1.0], (n, 3)), RNG.uniform(-1, 1, (n, 3))) * bounds
    qd = ReferenceTrajectory(sc.reference)(t)
    alpha, alpha_dot = qd[:, 0, 2] + e[:, 2], qd[:, 1, 2] + e[:, 5]
    tau = commanded_force(alpha, alpha_dot, *e.T, *s.T, *qd[:, 2].T, g.k1, g.k2, p)
    u1, u3, beta_c = allocate(*tau, alpha, p)
    b = RNG.uniform(-1, 1, n) * domain.delta
    secant = np.linalg.norm(attitude_coupling(u1, u3, beta_c + b, beta_c, alpha, p), axis=1) / np.abs(b)
    return u1, beta_c, secant


@pytest.mark.parametrize("path, c_e, budget", [(None, 0.004, 3000), (None, 0.1, 600),
                                               ("analysis/certifiable.toml", 0.0164, 3000)])
def test_proven_bounds_are_never_below_a_dense_sample(path, c_e, budget):
    # c_e = 0.1 on the default: a thick domain (|e1_alpha| up to 0.31 rad) where the
    # bounds are finite only on small boxes; a small budget keeps it cheap (sound anyway).
    sc = default_scenario() if path is None else load(path)
    domain = _domain(sc, c_e, force=100.0)
    b = proven_bounds(sc, domain, cache=False, max_evaluations=budget)
    for name, bound in b.items():
        assert bound.method in ("interval", "analytic")
        assert bound.consistent, (name, bound)  # the sampler of lrctl.stability
        if bound.attained is not None:
            assert (bound.attained <= bound.value) if bound.sense == "sup" else (bound.attained >= bound.value)
    u1, beta, ell = dense_sample(sc, domain)
    assert u1.max() <= b.u1_sup.value
    assert u1.min() >= b.u1_inf.value
    assert np.abs(beta).max() <= b.beta_c_sup.value
    assert ell.max() <= b.lipschitz.value


def test_attitude_direction_is_the_derivative_of_e_beta():
    """u1 x attitude_direction(beta - alpha) equals a central difference of |e_beta| in beta,
    and its proven supremum is the analytic sqrt(lambda_max(B^T M(0)^-2 B))."""
    from lrctl.stability.domain import attitude_coupling, lipschitz_from_thrust

    sc = load("analysis/certifiable.toml")
    p = sc.plant.as_array()
    n = 500
    u1, u3 = RNG.uniform(1, 30, n), RNG.uniform(-5, 5, n)
    alpha, beta_c = RNG.uniform(-3, 3, n), RNG.uniform(-1.5, 1.5, n)
    beta = beta_c + RNG.uniform(-0.3, 0.3, n)
    h = 1e-6
    fd = (attitude_coupling(u1, u3, beta + h, beta_c, alpha, p)
          - attitude_coupling(u1, u3, beta - h, beta_c, alpha, p)) / (2 * h)
    direction = attitude_direction(p, Interval(beta - alpha)).mid
    assert np.allclose(np.linalg.norm(fd, axis=1), u1 * direction, rtol=1e-6)
    turn = direction_factor(sc)
    exact = lipschitz_from_thrust(1.0, sc, direction=True)
    assert turn.lower <= exact <= turn.upper and turn.upper - exact < 1e-8
    assert HALF_PI.lo < math.pi / 2 < HALF_PI.hi


def test_allocation_gain_bounds_the_sampled_ratio_for_any_force_error():
    """K_c: |e_beta(tau + D) - e_beta(tau)| <= K_c |D| for forces and errors of any size,
    including errors that flip the thrust."""
    from lrctl.stability.domain import attitude_coupling

    sc = default_scenario()
    p = sc.plant.as_array()
    K = allocation_gain(sc)
    n = 20000
    tau = RNG.standard_normal((n, 3)) * 20.0 + np.array([0.0, 17.0, 0.0])
    D = RNG.standard_normal((n, 3)) * 10.0 ** RNG.uniform(-6, 2, (n, 1))
    alpha = RNG.uniform(-3, 3, n)
    u1, u3, bc = allocate(*tau.T, alpha, p)
    u1h, u3h, bch = allocate(*(tau + D).T, alpha, p)
    beta = bc + RNG.uniform(-0.5, 0.5, n)
    ratio = (np.linalg.norm(attitude_coupling(u1h, u3h, beta, bch, alpha, p)
                            - attitude_coupling(u1, u3, beta, bc, alpha, p), axis=1)
             / np.linalg.norm(D, axis=1))
    assert ratio.max() <= K
    assert ratio.max() > 0.85 * K  # the factor 2 is approached by errors that flip the thrust
    # The norms do not depend on alpha.
    W = lambda a: np.array([[1, 0], [0, 1], [-p[2] * np.cos(a), -p[2] * np.sin(a)]])
    for a in (0.3, -1.2):
        assert math.isclose(np.linalg.norm(np.linalg.solve(mass_matrix(a, p), W(a)), 2),
                            np.linalg.norm(np.linalg.solve(mass_matrix(0.0, p), W(0.0)), 2),
                            rel_tol=1e-12)


def test_cache_is_written_atomically_and_read_back(tmp_path, monkeypatch):
    monkeypatch.setenv("LRCTL_CACHE_DIR", str(tmp_path))
    assert cache_dir() == tmp_path
    sc = load("analysis/certifiable.toml")
    domain = _domain(sc, 0.0)
    first = proven_bounds(sc, domain, max_evaluations=500)
    files = list((tmp_path / "proven-bounds").glob("*.json"))
    assert len(files) == 1 and not list((tmp_path / "proven-bounds").glob("*.tmp"))
    second = proven_bounds(sc, domain, max_evaluations=500)
    assert second.cached and not first.cached
    assert second.to_json()["bounds"] == first.to_json()["bounds"]
    # A corrupt entry is recomputed, not trusted.
    files[0].write_text("{not json")
    third = proven_bounds(sc, domain, max_evaluations=500)
    assert not third.cached and third.u1_sup.value == first.u1_sup.value
    json.loads(files[0].read_text())


def test_product_by_a_number_has_the_general_products_bits():
    """The two-product way of ``Interval * c`` (c a nonzero number) gives exactly the bits
    of the four-product way (the same product with c as a point interval), infinite bounds
    included; 0 and nan still take the general way (0 * inf is unbounded, not nan)."""
    x = random_intervals(500, 1.0)
    x = Interval(np.concatenate([x.lo, [-np.inf, -1.0, 2.0]]), np.concatenate([x.hi, [1.0, np.inf, np.inf]]))
    for c in (3.7, -0.25, 1e-300, -1e300, 7, np.float64(-2.5)):
        fast, general = x * c, x * Interval(np.float64(c))
        assert np.array_equal(fast.lo, general.lo) and np.array_equal(fast.hi, general.hi)
        assert np.array_equal((c * x).lo, fast.lo)
    zero = x * 0.0
    assert zero.lo[-3] == -np.inf and zero.hi[-3] == np.inf
    assert np.all(zero.lo[:500] <= 0.0) and np.all(zero.hi[:500] >= 0.0)
    assert np.all(np.isnan((x * np.nan).lo[:500]) | ((x * np.nan).lo[:500] == -np.inf))


def _g(v):
    """A function of three variables, each appearing several times (dependency)."""
    return v[0] * np.sin(v[1] * v[2]) + np.sqrt(1.0 + v[0] * v[0]) * v[2] - np.arctan2(v[1], 2.0 + v[0])


def _g_mp(a, b, c):
    return a * mpmath.sin(b * c) + mpmath.sqrt(1 + a * a) * c - mpmath.atan2(b, 2 + a)


def test_centred_partial_contains_the_derivative_and_is_inside_the_natural_one():
    """centred_partial(g, x, i) holds d g / d x_i (mpmath, at random points of each box),
    lies inside the natural enclosure of the partial and, on small boxes, is narrower:
    its slopes (second derivatives by nested duals) do not carry the dependency of the
    partial's own formula."""
    from lrctl.intervals import centred_partial, partial

    for i in range(3):
        widths = []
        for size in (0.1, 0.01):
            lo = RNG.uniform(-1, 1, (40, 3))
            hi = lo + size * RNG.uniform(0.5, 1.0, (40, 3))
            x = [Interval(lo[:, j], hi[:, j]) for j in range(3)]
            natural = partial(_g, x, i)
            enc, smear, slope = centred_partial(_g, x, i)
            assert np.all(enc.lo >= natural.lo) and np.all(enc.hi <= natural.hi)
            assert smear.shape == (40, 3) and np.all(np.isfinite(slope))
            for k in range(0, 40, 4):
                for s in RNG.random((3, 3)):
                    p = [mpmath.mpf(float(lo[k, j] + s[j] * (hi[k, j] - lo[k, j]))) for j in range(3)]
                    exact = mpmath.diff(lambda *a: _g_mp(*a), p, tuple(int(j == i) for j in range(3)))
                    assert_encloses(enc, exact, k)
            widths.append((np.mean(enc.width), np.mean(natural.width)))
        (c1, n1), (c2, n2) = widths
        assert c1 <= n1 and c2 < n2
    # A partial whose formula cancels (d/dx0 of x0^2 x1 - x0 (x0 x1 - x2) is x2): the
    # natural enclosure carries the cancelled terms' width, the mean-value form does not.
    lo = RNG.uniform(1, 2, (40, 3))
    x = [Interval(lo[:, j], lo[:, j] + 0.01) for j in range(3)]
    h = lambda v: v[0] * v[0] * v[1] - v[0] * (v[0] * v[1] - v[2])
    enc, natural = centred_partial(h, x, 0)[0], partial(h, x, 0)
    assert np.all(enc.contains(lo[:, 2])) and np.all(enc.contains(lo[:, 2] + 0.01))
    assert np.max(enc.width) < 0.2 * np.min(natural.width)


def test_reciprocal_near_zero_is_sound_and_quiet():
    """1/x overflows for 0 < |x| < 1/DBL_MAX: the far bound is then infinite and the near
    one DBL_MAX (it was inf - inf = nan, with an overflow warning); an interval that contains
    0 gives the whole line. Each result encloses 1/x at the interval's ends (mpmath)."""
    lo = np.array([1e-320, -1e-310, 1e-300, -1.0, 0.0, -5e-324, 3e-309])
    hi = np.array([1e-310, -1e-320, 2e-300, 1e-320, 5e-324, 0.0, 1.0])
    with np.errstate(all="raise"):
        r = Interval(lo, hi).reciprocal()
    assert not np.any(np.isnan(r.lo) | np.isnan(r.hi))
    for i in range(len(lo)):
        for end in (lo[i], hi[i]):
            if end != 0.0:
                assert_encloses(r, 1 / mpmath.mpf(float(end)), i)
    assert r.lo[0] == np.finfo(np.float64).max and r.hi[0] == np.inf
    assert r.hi[1] == -np.finfo(np.float64).max and r.lo[1] == -np.inf
    assert np.all(r.lo[3:6] == -np.inf) and np.all(r.hi[3:6] == np.inf)
