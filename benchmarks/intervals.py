#!/usr/bin/env python
"""Benchmark: lrctl's vectorized intervals against python-flint's arb and mpmath's iv.

The same bound on the same boxes: the enclosure of the thrust command ``u1^c`` of the
allocation (6), ``lrctl.control.commanded_force`` then ``allocate`` run on intervals, over
boxes of the proof's domain (default scenario, c_e = 0.004; the inputs alpha, alpha_dot,
the error terms and the reference acceleration are enclosed once by lrctl.intervals and
handed to each library). Each library runs lrctl's own kernels through a thin adapter that
maps ``np.sin``, ``np.cos``, ``np.sqrt``, ``np.arctan2`` and arithmetic to it; arb and iv
take one box at a time (they are scalar types), lrctl's type all boxes at once.
The script prints the time per box of each and the ratio, and checks that every library's
upper bound is finite and above the value at a point of its box. It also prints how much
narrower the same enclosure is with the allocation written in the platform's frame
(:mod:`lrctl.intervals.allocation`, what the bounds use): the formulation, not the library,
decides the width.

Usage: ``python benchmarks/intervals.py [--boxes N]``. python-flint is optional
(``pip install python-flint``); without it, that row is skipped.
"""

from __future__ import annotations

import argparse
import time

import mpmath
import numpy as np

from lrctl.control import allocate, commanded_force
from lrctl.intervals import CommandSpace, Interval, ProofDomain
from lrctl.scenario import default_scenario
from lrctl.simulation import lyapunov_weights


class Scalar:
    """An interval of another library behind the numpy ufunc protocol the kernels use."""

    __array_priority__ = 300
    lib = None  # set per subclass: (make, sin, cos, sqrt, atan2, upper)

    def __init__(self, x):
        self.x = x

    @classmethod
    def box(cls, lo, hi):
        return cls(cls.lib["make"](lo, hi))

    def _lift(self, o):
        return o.x if isinstance(o, Scalar) else o

    def __add__(self, o):
        return type(self)(self.x + self._lift(o))

    __radd__ = __add__

    def __sub__(self, o):
        return type(self)(self.x - self._lift(o))

    def __rsub__(self, o):
        return type(self)(self._lift(o) - self.x)

    def __mul__(self, o):
        return type(self)(self.x * self._lift(o))

    __rmul__ = __mul__

    def __truediv__(self, o):
        return type(self)(self.x / self._lift(o))

    def __rtruediv__(self, o):
        return type(self)(self._lift(o) / self.x)

    def __neg__(self):
        return type(self)(-self.x)

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        lib = type(self).lib
        args = [self._lift(a) for a in inputs]
        if ufunc is np.sin:
            return type(self)(lib["sin"](args[0]))
        if ufunc is np.cos:
            return type(self)(lib["cos"](args[0]))
        if ufunc is np.sqrt:
            return type(self)(lib["sqrt"](args[0]))
        if ufunc is np.arctan2:
            return type(self)(lib["atan2"](args[0], args[1]))
        ops = {np.add: "__add__", np.subtract: "__sub__", np.multiply: "__mul__",
               np.true_divide: "__truediv__"}
        if ufunc in ops:
            a, b = (x if isinstance(x, Scalar) else type(self)(x) for x in inputs)
            return getattr(a, ops[ufunc])(b)
        if ufunc is np.negative:
            return -self
        return NotImplemented

    def upper(self) -> float:
        return type(self).lib["upper"](self.x)


class MpmathIv(Scalar):
    lib = {"make": lambda lo, hi: mpmath.iv.mpf([lo, hi]), "sin": mpmath.iv.sin,
           "cos": mpmath.iv.cos, "sqrt": mpmath.iv.sqrt, "atan2": mpmath.iv.atan2,
           "upper": lambda x: float(x.b)}


def arb_class():
    try:
        from flint import arb
    except ImportError:
        return None

    class Arb(Scalar):
        lib = {"make": lambda lo, hi: arb(0.5 * (lo + hi), 0.5 * (hi - lo)) if hi > lo else arb(lo),
               "sin": lambda x: x.sin(), "cos": lambda x: x.cos(), "sqrt": lambda x: x.sqrt(),
               "atan2": arb.atan2, "upper": lambda x: float(x.upper())}

    return Arb


def kernel_inputs(space, x):
    """The arguments of commanded_force over the boxes x, as lrctl intervals."""
    t, sx, sy, sa = x[0], x[5], x[6], x[7]
    e1a, e2a, zx, zy = space.error_image(x[1:5])
    q = space.reference(t, 2)
    return [q[0][2] + e1a, q[1][2] + e2a, e1a, e2a, zx + sx, zy + sy, sa, q[2][0], q[2][1], q[2][2]]


def thrust_of(space, args, zero):
    alpha, alpha_dot, e1a, e2a, dx, dy, sa, q0, q1, q2 = args
    tau = commanded_force(alpha, alpha_dot, zero, zero, e1a, zero, zero, e2a, dx, dy, sa,
                          q0, q1, q2, space.k1, space.k2, space.p)
    return allocate(*tau, alpha, space.p)[0]


def scalar_bounds(cls, space, inputs, m) -> np.ndarray:
    out = np.empty(m)
    for i in range(m):
        args = [cls.box(float(a.lo[i]), float(a.hi[i])) for a in inputs]
        out[i] = thrust_of(space, args, cls.box(0.0, 0.0)).upper()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--boxes", type=int, default=20_000, help="boxes for lrctl's intervals")
    parser.add_argument("--scalar-boxes", type=int, default=300, help="boxes for arb and iv")
    args = parser.parse_args()

    sc = default_scenario()
    P_e, _ = lyapunov_weights(sc.gains)
    space = CommandSpace(sc, ProofDomain(P_e, 0.004, sc.certificate.delta))
    rng = np.random.default_rng(0)
    n = args.boxes
    span = space.hi[0] - space.lo[0]
    lo = space.lo[0] + rng.random((n, span.size)) * span * 0.98
    lo[:, 0] = rng.uniform(0.0, sc.simulation.t_final - 0.02, n)
    hi = lo + 0.01 * span * rng.random((n, span.size))
    hi[:, 0] = lo[:, 0] + 0.01

    inputs = kernel_inputs(space, [Interval(lo[:, j], hi[:, j]) for j in range(span.size)])
    zero = Interval(np.zeros(n))
    thrust_of(space, [a[:10] for a in inputs], zero[:10])  # warm-up
    start = time.perf_counter()
    ours = thrust_of(space, inputs, zero).hi
    ours_s = (time.perf_counter() - start) / n

    corner = thrust_of(space, [Interval(a.lo) for a in inputs], Interval(np.zeros(n))).lo
    ok = bool(np.all(np.isfinite(ours)) and np.all(ours >= corner))
    m = args.scalar_boxes
    rows = [("lrctl.intervals (numpy, vectorized)", ours_s, None)]
    for name, cls in (("mpmath.iv (scalar)", MpmathIv), ("python-flint arb (scalar)", arb_class())):
        if cls is None:
            print(f"{name}: not installed, skipped")
            continue
        start = time.perf_counter()
        theirs = scalar_bounds(cls, space, inputs, m)
        per_box = (time.perf_counter() - start) / m
        # The same set, enclosed by inf-sup (lrctl, iv) or midpoint-radius (arb) arithmetic:
        # the upper bounds differ by the enclosures' own overestimation, and each must lie
        # above the value at the boxes' lower corners.
        scale = np.maximum(np.abs(ours[:m]), 1.0)
        agree = float(np.max(np.abs(theirs - ours[:m]) / scale))
        ok &= bool(np.all(theirs >= corner[:m]))
        rows.append((name, per_box, agree))
    print(f"enclosure of u1^c over {n} boxes (default scenario, c_e = 0.004)")
    for name, per_box, agree in rows:
        extra = "" if agree is None else f", {per_box / ours_s:6.0f} x lrctl's time; upper bounds differ by {agree:.1e} (relative)"
        print(f"  {name:38s} {per_box * 1e6:9.2f} us per box{extra}")
    # The formulation matters more than the library: the same boxes through the allocation
    # written in the platform's frame (lrctl.intervals.allocation), which the bounds use.
    box = [Interval(lo[:, j], hi[:, j]) for j in range(span.size)]
    world = thrust_of(space, inputs, zero)
    polar = space.command(box)[0]
    ok &= bool(np.all(polar.hi >= corner))
    ratio = float(np.median((world.hi - world.lo) / np.maximum(polar.hi - polar.lo, 1e-300)))
    print(f"  width of the enclosure, world-frame allocation / platform-frame one: {ratio:.2f} (median)")
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
