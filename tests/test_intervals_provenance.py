"""Provenance of the certificate's numbers: which constant is interval-proven, which sampled.

The checks that the interval bounds decide (Assumption 2, inf u1^c > 0) are taken from the
branch and bound when it proves them and fall back to the samples, marked ``sampled``, when
its budget is too small; the verdict then names them. A budget of one round on the default
scenario's reference (c_e = 0) cannot prove either; 2 000 boxes prove both (measured: the
search closes there in about 1 000 boxes).
"""

from __future__ import annotations

import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest

from lrctl.intervals import IntervalReference, ProofDomain, maximize, proven_bounds
from lrctl.scenario import default_scenario
from lrctl.simulation import lyapunov_weights
from lrctl.stability.domain import DomainSampler, evaluate_domain
from lrctl.stability.hypotheses import assumption_2, consistency_check, thrust_positive
from lrctl.stability.provenance import METHODS, Constant, method_tag, sampled_in_verdict

NAMES = ("sup |beta^c| < pi/2 - delta", "inf u1^c > 0")


def test_method_tags():
    assert method_tag("analytic (eigenvalues)") == "analytic"
    assert method_tag("LMI (CLARABEL)") == "lmi"
    assert method_tag("sampled (20000 points)") == "sampled"
    assert method_tag("interval (branch and bound, 10 boxes)") == "interval"
    assert method_tag("simulation") == "simulation"
    with pytest.raises(ValueError, match="first word"):
        method_tag("guessed")
    with pytest.raises(ValueError, match="allowed"):
        Constant("x", 1.0, "guessed", "")
    assert set(METHODS) == {"analytic", "interval", "lmi", "sampled", "simulation"}


def test_maximize_says_why_it_stopped():
    """sin on [0, 7]: maximum 1. Every stop leaves a sound upper bound."""
    f = lambda v: np.sin(v[0])
    full = maximize(f, [0.0], [7.0], rtol=1e-9, max_evaluations=100_000)
    assert full.stopped == "converged" and full.converged and full.upper - 1.0 < 1e-8
    enough = maximize(f, [0.0], [7.0], rtol=1e-12, enough=1.5)
    assert enough.stopped == "enough" and enough.converged and 1.0 <= enough.upper <= 1.5
    short = maximize(f, [0.0], [7.0], rtol=1e-12, max_evaluations=4)
    assert short.stopped == "boxes" and not short.converged and short.upper >= 1.0
    timed = maximize(f, [0.0], [7.0], rtol=1e-15, max_seconds=0.0, max_evaluations=10**9)
    assert timed.stopped == "time" and timed.upper >= 1.0


@pytest.fixture(scope="module")
def reference_domain():
    """The default scenario on its reference (c_e = 0), with 2 000 samples of it."""
    sc = default_scenario()
    P_e, _ = lyapunov_weights(sc.gains)
    delta = sc.certificate.delta
    samples = DomainSampler(sc, P_e, samples=2000)(0.0, delta)
    return sc, ProofDomain(P_e, 0.0, delta), samples, evaluate_domain(samples, sc)


@pytest.mark.parametrize("budget, c_e, proven", [(1, 0.1, False), (2000, 0.0, True)])
def test_budget_decides_between_interval_and_sampled(reference_domain, budget, c_e, proven):
    # On the reference itself (c_e = 0) the first pass over the time pieces decides both;
    # on a thicker domain one box per piece does not (the enclosures touch 0 and pi).
    sc, domain, samples, ev = reference_domain
    if c_e:
        domain = ProofDomain(domain.P_e, c_e, domain.delta)
        samples = DomainSampler(sc, domain.P_e, samples=2000)(c_e, domain.delta)
        ev = evaluate_domain(samples, sc)
    bounds = proven_bounds(sc, domain, cache=False, max_evaluations=budget, samples=samples)
    checks = (assumption_2(ev, domain.delta, bounds), thrust_positive(ev, bounds))
    assert [c.name for c in checks] == list(NAMES)
    no_terms = SimpleNamespace(terms=(), inputs=())
    if proven:
        assert all(method_tag(c.method) == "interval" for c in checks)
        assert checks[0].value == bounds.beta_c_sup.value >= ev.beta_c_sup
        assert checks[1].value == bounds.u1_inf.value <= ev.u1_inf
        assert all(c.passed for c in checks)
        assert sampled_in_verdict(checks, no_terms) == ()
    else:
        assert all(method_tag(c.method) == "sampled" for c in checks)
        assert checks[0].value == ev.beta_c_sup and checks[1].value == ev.u1_inf
        assert all("NOT proven" in c.note and "boxes" in c.note for c in checks)
        assert sampled_in_verdict(checks, no_terms) == NAMES
    # A sampled term of the comparison system is named too; a consistency check never is.
    consistency = consistency_check(bounds, SimpleNamespace(attitude_gain=1.0,
                                                             attitude_gain_sampled=0.5))
    sampled_term = SimpleNamespace(terms=(SimpleNamespace(label="jerk", method="sampled"),),
                                   inputs=())
    assert consistency.passed and consistency.name.startswith("sampled ")
    names = sampled_in_verdict((*checks, consistency), sampled_term)
    assert "terms.jerk" in names and consistency.name not in names


def test_consistency_check_fails_on_a_sample_above_its_bound(reference_domain):
    sc, domain, samples, _ = reference_domain
    bounds = proven_bounds(sc, domain, cache=False, max_evaluations=200, samples=samples)
    plant = SimpleNamespace(attitude_gain=1.0, attitude_gain_sampled=0.5)
    assert consistency_check(bounds, plant).passed
    broken = dataclasses.replace(bounds, u1_sup=dataclasses.replace(
        bounds.u1_sup, sampled=bounds.u1_sup.value * 1.01))
    check = consistency_check(broken, plant)
    assert not check.passed and check.value == 1.0 and "BUG" in check.note and "u1_sup" in check.note
    check = consistency_check(bounds, SimpleNamespace(attitude_gain=1.0, attitude_gain_sampled=1.1))
    assert not check.passed and "attitude_gain" in check.note
    # An infimum is held the other way.
    low = dataclasses.replace(bounds, u1_inf=dataclasses.replace(
        bounds.u1_inf, sampled=bounds.u1_inf.value - 1.0))
    assert not consistency_check(low, plant).passed
    assert math.isfinite(bounds.u1_inf.value)


# --------------------------------------------------------------------------- every time


@pytest.mark.parametrize("path", [None, "analysis/certifiable.toml"])
def test_reference_grid_encloses_the_reference_between_its_points(path):
    """The grid's hull holds q^d, q^d', q^d'' at times between the grid points, and the
    analytic sup u1 built from it holds at those times too (it used to see the grid only)."""
    from lrctl.control import allocate, commanded_force
    from lrctl.reference import ReferenceTrajectory
    from lrctl.scenario import load
    from lrctl.stability.domain import ThrustBound, reference_grid

    sc = default_scenario() if path is None else load(path)
    grid = reference_grid(sc, 101)  # a coarse grid: 0.1 s between points
    t = np.random.default_rng(7).uniform(0.0, sc.simulation.t_final, 20_000)
    q = ReferenceTrajectory(sc.reference)(t)[:, :3]
    # The hull's time boxes, as reference_grid cuts them (grid points and segment ends).
    pieces = IntervalReference(sc.reference, sc.simulation.t_final).pieces
    cuts = np.unique(np.concatenate([grid.t, pieces.ravel()]))
    assert grid.hull_lo.shape == (cuts.size - 1, 3, 3)
    k = np.clip(np.searchsorted(cuts, t, side="right") - 1, 0, cuts.size - 2)
    tol = 1e-12 * (1.0 + np.abs(q))
    assert np.all(grid.hull_lo[k] - tol <= q) and np.all(q <= grid.hull_hi[k] + tol)
    # The analytic bound at c_e = 0 holds at every sampled time (sigma at the box vertices).
    P_e, _ = lyapunov_weights(sc.gains)
    bound = ThrustBound(sc, P_e, grid)(0.0)
    bounds = np.array([sc.disturbance.bound(ch) for ch in ("x", "y", "alpha")])
    p, g = sc.plant.as_array(), sc.gains
    zero = np.zeros_like(t)
    for signs in ((1, 1, 1), (-1, 1, -1), (1, -1, 1), (-1, -1, -1)):
        s = np.array(signs) * bounds
        qd = ReferenceTrajectory(sc.reference)(t)
        tau = commanded_force(qd[:, 0, 2], qd[:, 1, 2], *([zero] * 6), *(zero + si for si in s),
                              *qd[:, 2].T, g.k1, g.k2, p)
        assert allocate(*tau, qd[:, 0, 2], p)[0].max() <= bound
