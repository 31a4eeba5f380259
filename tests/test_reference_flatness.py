"""The reference q^d(t) (paper §V) and the flatness map (paper §II-B).

The rest-to-rest polynomial is re-derived with sympy from its boundary conditions; the
reference's derivatives are checked against sympy and against finite differences; the
flat inputs are checked against the equations of motion and, finally, by flying them open
loop on the plant with a tight scipy integration.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from flat_map import flat_inputs
from paper_formulas import coriolis_gravity, mass_matrix
from scipy.integrate import solve_ivp

from lrctl.model import forward_dynamics, generalized_force
from lrctl.reference import ReferenceTrajectory, rest_to_rest_coefficients

tau_ = sp.Symbol("tau")


def _rest_to_rest_sympy(degree: int, r: int):
    """Solve s(0) = 0, s(1) = 1, s^(k)(0) = s^(k)(1) = 0 for k = 1..r over polynomials of
    ``degree``; returns the solution set (empty if inconsistent)."""
    c = sp.symbols(f"c0:{degree + 1}")
    s = sum(ci * tau_**i for i, ci in enumerate(c))
    eqs = [s.subs(tau_, 0), s.subs(tau_, 1) - 1]
    for k in range(1, r + 1):
        dk = sp.diff(s, tau_, k)
        eqs += [dk.subs(tau_, 0), dk.subs(tau_, 1)]
    return c, sp.linsolve(eqs, c)


@pytest.mark.parametrize("r", [1, 2, 3, 4, 5, 6])
def test_rest_to_rest_polynomial_boundary_conditions(r):
    c, sol = _rest_to_rest_sympy(2 * r + 1, r)
    (exact,) = list(sol)
    assert all(v.free_symbols == set() for v in exact)  # unique
    coeffs = rest_to_rest_coefficients(r)
    assert coeffs.size == 2 * r + 2  # degree 2r + 1
    expected = np.array([float(v) for v in exact])
    assert expected[-1] != 0
    np.testing.assert_allclose(coeffs, expected, rtol=1e-12, atol=1e-12 * np.abs(expected).max())


def test_degree_9_cannot_zero_five_derivatives():
    """The erratum in lrctl/reference.py: 9th order with derivatives 1-5 zero is 12
    conditions on 10 coefficients and has no solution; degree 11 has one."""
    _, sol = _rest_to_rest_sympy(9, 5)
    assert sol == sp.EmptySet
    _, sol = _rest_to_rest_sympy(11, 5)
    assert len(list(sol)) == 1


def _sympy_reference(reference):
    """Per segment: (t_start, t_end, 6 lambdified derivatives of the pose, rounding bound).

    The rounding bound of derivative k is what evaluating the expanded polynomial in
    floating point can lose to cancellation: eps * sum |coefficients of s^(k)| * |delta| /
    T^k (both sides of the comparison evaluate such a polynomial in doubles)."""
    t = sp.Symbol("t")
    out = []
    t_start = 0.0
    pose = np.array(reference.start, dtype=float)
    r = reference.zero_derivatives
    _, sol = _rest_to_rest_sympy(2 * r + 1, r)
    (exact,) = list(sol)
    s_tau = sp.Poly(sum(ci * tau_**i for i, ci in enumerate(exact)), tau_)
    l1 = [float(sum(abs(c) for c in s_tau.diff((tau_, k)).all_coeffs())) if k else
          float(sum(abs(c) for c in s_tau.all_coeffs())) for k in range(6)]
    for seg in reference.segments:
        T = sp.nsimplify(seg.duration)
        s = sum(ci * ((t - sp.nsimplify(t_start)) / T) ** i for i, ci in enumerate(exact))
        target = np.array(seg.target, dtype=float)
        exprs = [sp.Matrix([sp.nsimplify(a) + sp.nsimplify(b - a) * s for a, b in zip(pose, target)])]
        for _ in range(5):
            exprs.append(sp.diff(exprs[-1], t))
        size = np.abs(target - pose).max()
        bound = [8 * np.finfo(float).eps * l1[k] * size / seg.duration**k + 1e-14 for k in range(6)]
        out.append((t_start, t_start + seg.duration, [sp.lambdify(t, e, "numpy") for e in exprs], bound))
        t_start += seg.duration
        pose = target
    return out


@pytest.fixture(scope="module")
def paper_ref(default_sc):
    return ReferenceTrajectory(default_sc.reference)


def _three_segment_reference(default_sc):
    return default_sc.replace(**{
        "reference.start": [0.2, -0.1, 0.3],
        "reference.zero_derivatives": 5,
        "reference.segments": [
            {"target": [1.0, 2.0, -0.5], "duration": 2.0},
            {"target": [1.5, 0.0, 0.25], "duration": 3.5},
            {"target": [0.0, 0.0, 0.0], "duration": 1.25},
        ],
    }).reference


@pytest.mark.parametrize("which", ["paper", "three-segment"])
def test_reference_derivatives_match_sympy(default_sc, which):
    reference = (default_sc.reference if which == "paper"
                 else _three_segment_reference(default_sc))
    ref = ReferenceTrajectory(reference)
    rng = np.random.default_rng(5)
    for t_start, t_end, funcs, bound in _sympy_reference(reference):
        for ti in np.r_[t_start + 1e-9, rng.uniform(t_start, t_end, 25), t_end - 1e-9]:
            got = ref(ti)
            for k in range(6):
                expected = np.array(funcs[k](ti), dtype=float).ravel()
                np.testing.assert_allclose(got[k], expected, atol=bound[k], rtol=0)


def test_reference_derivatives_match_finite_differences(paper_ref):
    h = 1e-3
    for ti in np.linspace(0.05, 9.95, 37):
        if abs(ti - 5.0) < 3 * h:
            continue
        d = [paper_ref(ti + j * h) for j in (-2, -1, 1, 2)]
        fd = (d[0] - 8 * d[1] + 8 * d[2] - d[3]) / (12 * h)  # O(h^4) central stencil
        np.testing.assert_allclose(fd[:5], paper_ref(ti)[1:], atol=1e-7)


def test_paper_out_and_back(paper_ref):
    """0 -> (1, 1, 1) in 5 s, back to 0 in the next 5 s; derivatives 1-4 vanish at the
    ends of both segments (9th order), the pose is held outside [0, 10]."""
    np.testing.assert_allclose(paper_ref(0.0)[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(paper_ref(5.0)[0], 1.0, atol=1e-14)
    np.testing.assert_allclose(paper_ref(10.0)[0], 0.0, atol=1e-14)
    for ti in (0.0, 5.0, 10.0, 1e-12, 5.0 - 1e-12, 5.0 + 1e-12, 10.0 - 1e-12):
        np.testing.assert_allclose(paper_ref(ti)[1:5], 0.0, atol=1e-9)
    # the 5th derivative does not vanish at the ends of a 9th-order segment (erratum)
    assert np.all(np.abs(paper_ref(1e-9)[5]) > 1.0)
    for ti in (-1.0, -1e-9):
        np.testing.assert_array_equal(paper_ref(ti), np.zeros((6, 3)))
    held = paper_ref(11.0)
    np.testing.assert_array_equal(held, np.zeros((6, 3)))
    # monotone along each segment, symmetric in time: q^d(t) = q^d(10 - t)
    ts = np.linspace(0, 10, 1001)
    q = paper_ref(ts)[:, 0, 0]
    assert np.all(np.diff(q[:501]) >= 0) and np.all(np.diff(q[500:]) <= 0)
    np.testing.assert_allclose(q, q[::-1], atol=1e-12)
    # continuity of derivatives 0..4 across the junction at t = 5
    left, right = paper_ref(5.0 - 1e-9), paper_ref(5.0 + 1e-9)
    np.testing.assert_allclose(left[:5], right[:5], atol=1e-6)


# --------------------------------------------------------------------------- flatness


@pytest.fixture(scope="module")
def flat(paper_ref, default_sc):
    p = default_sc.plant.as_array()
    ts = np.linspace(0.0, 10.0, 401)
    return ts, flat_inputs(paper_ref, p, ts), p


def test_flat_inputs_produce_the_required_generalized_force(paper_ref, flat):
    """tau(u1^d, u3^d, beta^d) = M qdd^d + C qd^d + G (paper eq. (2) written out here)."""
    ts, f, p = flat
    for i, ti in enumerate(ts):
        d = paper_ref(ti)
        required = mass_matrix(d[0, 2], p) @ d[2] + coriolis_gravity(d[0, 2], d[1, 2], p)
        got = generalized_force(f["u1"][i], f["u3"][i], f["beta"][i], d[0, 2], p)
        np.testing.assert_allclose(got, required, rtol=1e-12, atol=1e-12)
    assert np.all(f["u1"] > 0)
    np.testing.assert_allclose(f["u2"], p[3] * f["beta_ddot"], rtol=1e-15)


def test_flat_inputs_satisfy_assumption_2_on_the_default_reference(flat, default_sc):
    _, f, _ = flat
    assert np.max(np.abs(f["beta"])) < np.pi / 2 - default_sc.certificate.delta


def test_beta_derivatives_match_finite_differences(paper_ref, default_sc):
    p = default_sc.plant.as_array()
    h = 1e-3
    for ti in np.linspace(0.1, 9.9, 23):
        if abs(ti - 5.0) < 0.01:
            continue
        fs = flat_inputs(paper_ref, p, ti + h * np.array([-2, -1, 0, 1, 2]))
        for name, deriv in (("beta", "beta_dot"), ("beta_dot", "beta_ddot")):
            v = fs[name]
            fd = (v[0] - 8 * v[1] + 8 * v[3] - v[4]) / (12 * h)
            assert abs(fd - fs[deriv][2]) < 1e-8, (ti, name, fd, fs[deriv][2])


def _fly_open_loop(ref, p, rtol, atol):
    def rhs(t, x):
        f = flat_inputs(ref, p, t)
        return forward_dynamics(x, (f["u1"][0], f["u2"][0], f["u3"][0]), p)

    d0, f0 = ref(0.0), flat_inputs(ref, p, 0.0)
    x0 = np.r_[d0[0], d0[1], f0["beta"][0], f0["beta_dot"][0]]
    ts = np.linspace(0.0, 10.0, 1001)
    sol = solve_ivp(rhs, (0.0, 10.0), x0, method="DOP853", rtol=rtol, atol=atol, t_eval=ts)
    assert sol.success
    d, f = ref(ts), flat_inputs(ref, p, ts)
    return {
        "q": np.abs(sol.y[:3].T - d[:, 0, :]).max(),
        "q_dot": np.abs(sol.y[3:6].T - d[:, 1, :]).max(),
        "beta": np.abs(sol.y[6] - f["beta"]).max(),
        "beta_dot": np.abs(sol.y[7] - f["beta_dot"]).max(),
    }


def test_feed_forward_open_loop_reproduces_the_reference(paper_ref, default_sc):
    """u^d of flat_inputs, evaluated at every t and applied open loop (no disturbance, no
    feedback) to forward_dynamics, flies q^d: to 1e-8 at rtol 1e-11 (about 5e-11 is
    achieved), and the deviation shrinks with the tolerance, i.e. it is integration
    error, not a modelling mismatch."""
    p = default_sc.plant.as_array()
    tight = _fly_open_loop(paper_ref, p, 1e-11, 1e-13)
    loose = _fly_open_loop(paper_ref, p, 1e-8, 1e-10)
    for key, err in tight.items():
        assert err <= 1e-8, (key, err)
        assert err < 0.1 * max(loose[key], 1e-12) or err < 1e-11, (key, err, loose[key])
