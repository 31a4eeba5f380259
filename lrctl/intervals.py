"""Interval arithmetic and branch and bound: suprema over the proof's domain, proven.

A sampled supremum is a lower estimate of the true one. The constants of the proof that are
suprema over the domain (``sup u1^c``, ``inf u1^c``, ``sup |beta^c|``, the Lipschitz
constant ell of (14), the attitude allocation's K_c, ``sup |beta^c''|``) are bounded here from
above by interval arithmetic, and the bound is refined by branch and bound over the few
variables each one depends on. The reference time is one of those variables: the bound
covers every ``t`` in ``[0, t_final]``, not the points of a grid.

:class:`Interval`
    A vector of closed intervals ``[lo, hi]`` (numpy arrays, one entry per box), with
    outward rounding: every result of ``+ - * /`` is moved at least one ulp outwards
    (:func:`_down`, :func:`_up`), which makes it contain the exact result since numpy rounds
    to nearest; ``sin``, ``cos``, ``arctan2`` are widened by :data:`LIBM_ABS_ERROR` because the
    platform's libm (or numpy's SIMD loops) may be off by a few ulps. It implements the numpy
    ufunc protocol for ``np.sin``, ``np.cos``, ``np.sqrt``, ``np.arctan2`` and arithmetic, so
    the scalar kernels of :mod:`lrctl.model` and :mod:`lrctl.control` (plain Python when called
    from Python, compiled only inside numba code) run on it unchanged, and so do the Taylor
    jets of :mod:`lrctl.jets` built on it: the formulas are written once.
:func:`maximize`
    Vectorized branch and bound: the boxes of largest upper bound are bisected along their
    widest (relative) side, the upper bound is the largest over the live boxes (sound at any
    stopping point), the lower bound the best value at a feasible box centre (a point of the
    domain, so a genuine lower bound on the supremum).
:func:`proven_bounds`
    The domain's constants for a scenario and a domain (:class:`ProofDomain`), each as a
    :class:`Bound` with ``method = "interval"``, the proven value, the branch and bound's
    lower bound and the sampled value of :mod:`lrctl.stability.domain` beside it. Cached per
    scenario and domain (:func:`cache_dir`).

Why a home-made interval type and not python-flint's arb or mpmath's iv: the branch and bound
evaluates the same formula on tens of thousands of boxes at once, which numpy arrays do in
one pass, while arb and iv are scalar Python objects; ``benchmarks/intervals.py`` measures
the ratio on the same bound. The tests check every primitive against mpmath at random points.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from .control import allocate, commanded_force
from .exceptions import ConfigError
from .jets import Jet
from .model import generalized_force, mass_solve
from .reference import ReferenceTrajectory
from .scenario import Scenario

#: Absolute widening of sin, cos and arctan2 results: about 8 ulps of 1 (numpy's SIMD sin/cos
#: are documented to within 4 ulps; glibc's within 1).
LIBM_ABS_ERROR = 2e-15
_INF = np.inf


#: Outward rounding step: ``x -/+ (|x| 2^-51 + 2 * 2^-1074)`` is at least one ulp of the
#: rounded-to-nearest result away from it even after its own rounding (and after crossing
#: a binade), so it lies beyond the exact value. Twice as fast as ``np.nextafter``.
_ULPS = 2.0 ** -51
_TINY = 1e-323


def _down(x):
    return x - (np.abs(x) * _ULPS + _TINY)


def _up(x):
    return x + (np.abs(x) * _ULPS + _TINY)


class Interval:
    """Closed intervals ``[lo, hi]``, elementwise over equally shaped arrays.

    Parameters
    ----------
    lo, hi : array_like
        Bounds, ``lo <= hi``; ``hi`` defaults to ``lo`` (a point).
    """

    __slots__ = ("lo", "hi")
    __array_priority__ = 200

    def __init__(self, lo, hi=None):
        self.lo = np.asarray(lo, dtype=float)
        self.hi = self.lo if hi is None else np.asarray(hi, dtype=float)

    def __repr__(self):
        return f"Interval({self.lo!r}, {self.hi!r})"

    @staticmethod
    def lift(x) -> "Interval":
        return x if isinstance(x, Interval) else Interval(x)

    @property
    def mid(self) -> np.ndarray:
        return 0.5 * (self.lo + self.hi)

    @property
    def width(self) -> np.ndarray:
        return self.hi - self.lo

    def contains(self, x) -> np.ndarray:
        """Elementwise ``lo <= x <= hi``."""
        return (self.lo <= x) & (x <= self.hi)

    def __getitem__(self, index) -> "Interval":
        return Interval(self.lo[index], self.hi[index])

    # ------------------------------------------------------------------ arithmetic

    def __add__(self, o):
        if isinstance(o, Jet):
            return NotImplemented
        o = Interval.lift(o)
        return Interval(_down(self.lo + o.lo), _up(self.hi + o.hi))

    __radd__ = __add__

    def __neg__(self):
        return Interval(-self.hi, -self.lo)

    def __pos__(self):
        return self

    def __sub__(self, o):
        if isinstance(o, Jet):
            return NotImplemented
        o = Interval.lift(o)
        return Interval(_down(self.lo - o.hi), _up(self.hi - o.lo))

    def __rsub__(self, o):
        return Interval.lift(o) - self

    def __mul__(self, o):
        if isinstance(o, Jet):
            return NotImplemented
        if o is self:  # the same variable: x * x is a square, never negative
            return self.square()
        o = Interval.lift(o)
        with np.errstate(invalid="ignore"):
            p1, p2, p3, p4 = self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi
            lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
            hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
        if np.isnan(lo).any() or np.isnan(hi).any():
            # 0 * inf is nan; the product set is then unbounded on that side.
            p = np.stack([p1, p2, p3, p4])
            lo = np.where(np.isnan(p), -_INF, p).min(axis=0)
            hi = np.where(np.isnan(p), _INF, p).max(axis=0)
        return Interval(_down(lo), _up(hi))

    __rmul__ = __mul__

    def square(self) -> "Interval":
        """``{x^2}``: ``[0, max^2]`` when the interval contains 0."""
        a, b = np.abs(self.lo), np.abs(self.hi)
        straddles = (self.lo <= 0.0) & (self.hi >= 0.0)
        lo = np.where(straddles, 0.0, np.maximum(_down(np.minimum(a, b) ** 2), 0.0))
        return Interval(lo, _up(np.maximum(a, b) ** 2))

    def __pow__(self, n):
        if not (isinstance(n, (int, np.integer)) and n >= 1):
            raise ValueError("Interval supports positive integer powers only")
        if n == 1:
            return self
        if n % 2 == 0:
            return (self ** (n // 2)).square()
        return self * self ** (n - 1)

    def reciprocal(self) -> "Interval":
        """``{1/x}``; unbounded when the interval contains 0."""
        zero = (self.lo <= 0.0) & (self.hi >= 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            lo, hi = _down(1.0 / self.hi), _up(1.0 / self.lo)
        return Interval(np.where(zero, -_INF, lo), np.where(zero, _INF, hi))

    def __truediv__(self, o):
        if isinstance(o, Jet):
            return NotImplemented
        return self * Interval.lift(o).reciprocal()

    def __rtruediv__(self, o):
        return Interval.lift(o) * self.reciprocal()

    def __abs__(self):
        a, b = np.abs(self.lo), np.abs(self.hi)
        straddles = (self.lo <= 0.0) & (self.hi >= 0.0)
        return Interval(np.where(straddles, 0.0, np.minimum(a, b)), np.maximum(a, b))

    # ------------------------------------------------------------------ functions

    def sqrt(self) -> "Interval":
        """``{sqrt(x)}`` on the part of the interval where it is defined (``x >= 0``).

        The kernels take square roots of sums of squares only, whose true value is >= 0;
        the part of an enclosure below 0 is an artefact of the enclosure and is dropped.
        sqrt is correctly rounded (IEEE 754), so one ulp outwards suffices.
        """
        if np.any(self.hi < 0.0):
            raise ValueError("sqrt of an interval entirely below 0")
        return Interval(np.maximum(_down(np.sqrt(np.maximum(self.lo, 0.0))), 0.0),
                        _up(np.sqrt(self.hi)))

    def sin(self) -> "Interval":
        return _periodic(self, np.sin, peak=0.5 * np.pi)

    def cos(self) -> "Interval":
        return _periodic(self, np.cos, peak=0.0)

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if method != "__call__" or kwargs:
            return NotImplemented
        if any(isinstance(x, Jet) for x in inputs):
            return NotImplemented
        rule = _UFUNCS.get(ufunc)
        if rule is None:
            return NotImplemented
        return rule(*(Interval.lift(x) for x in inputs))


def _periodic(x: Interval, fn, *, peak: float) -> Interval:
    """Range of ``fn`` (sin or cos: maximum 1 at ``peak + 2 k pi``, minimum -1 at
    ``peak + pi + 2 k pi``) over each interval.

    The extremes are included whenever a maximizer lies in the interval up to a relative
    1e-12, which can only widen the result.
    """
    a, b = x.lo, x.hi
    ends = np.stack([fn(a), fn(b)])
    lo, hi = ends.min(axis=0) - LIBM_ABS_ERROR, ends.max(axis=0) + LIBM_ABS_ERROR
    tol = 1e-12 * (1.0 + np.maximum(np.abs(a), np.abs(b)))

    def hits(center):
        k = np.ceil((a - center - tol) / (2.0 * np.pi))
        return center + 2.0 * np.pi * k <= b + tol

    full = (b - a) >= 2.0 * np.pi
    hi = np.where(full | hits(peak), 1.0, np.minimum(hi, 1.0))
    lo = np.where(full | hits(peak + np.pi), -1.0, np.maximum(lo, -1.0))
    return Interval(lo, hi)


def _arctan2(y: Interval, x: Interval) -> Interval:
    """Range of ``atan2(y, x)`` over each box ``y x x``.

    On a box that contains neither the origin nor a point of the branch cut (``x < 0, y = 0``)
    the angle is continuous and its extremes over the (convex) box sit at corners; any other
    box gets ``[-pi, pi]``.
    """
    corners = np.stack([np.arctan2(yy, xx) for yy in (y.lo, y.hi) for xx in (x.lo, x.hi)])
    lo = corners.min(axis=0) - LIBM_ABS_ERROR
    hi = corners.max(axis=0) + LIBM_ABS_ERROR
    y0 = (y.lo <= 0.0) & (y.hi >= 0.0)
    bad = y0 & (x.lo <= 0.0)
    pi_up = _up(np.pi)
    return Interval(np.where(bad, -pi_up, np.maximum(lo, -pi_up)),
                    np.where(bad, pi_up, np.minimum(hi, pi_up)))


_UFUNCS = {
    np.sin: Interval.sin,
    np.cos: Interval.cos,
    np.sqrt: Interval.sqrt,
    np.arctan2: _arctan2,
    np.add: lambda a, b: a + b,
    np.subtract: lambda a, b: a - b,
    np.multiply: lambda a, b: a * b,
    np.true_divide: lambda a, b: a / b,
    np.negative: lambda a: -a,
    np.absolute: abs,
    np.square: Interval.square,
}


def intersect(a: Interval, b: Interval) -> Interval:
    """Elementwise intersection of two enclosures of the same quantity."""
    return Interval(np.maximum(a.lo, b.lo), np.minimum(a.hi, b.hi))


def centred(f: Callable[[list], Interval], x: Sequence[Interval], *,
            ball: Sequence[int] = ()) -> tuple:
    """Natural enclosure of ``f`` over the boxes ``x``, intersected with its mean-value form.

    ``f(X) subset f(m) + sum_i D_i f(X) (X_i - m_i)`` (mean value theorem, ``m`` the box
    centre), where the partial derivatives ``D_i f(X)`` are enclosed by running ``f`` on a
    :class:`~lrctl.jets.Jet` of intervals seeded in direction i: forward differentiation of
    the same formulas, one pass per variable of non-zero width. (One pass with the
    derivative parts stacked, shape (d, n), measured 3x slower: the jets' second-derivative
    parts then become stacked intervals too.) The mean-value form shrinks quadratically with
    the box, the natural one linearly. ``f`` must be differentiable on the box wherever its
    derivative enclosure is finite (the kernels are; a jump such as atan2's branch cut is
    the caller's to exclude).

    Parameters
    ----------
    f : callable
        As for :func:`maximize`; it must also accept jets of intervals.
    x : list of Interval
    ball : sequence of int
        Variables constrained to the unit ball ``|w| <= 1`` (besides their box). Their part
        of the mean-value form, ``sum D_i (w_i - m_i)`` with ``D_i = c_i + [-r_i, r_i]``, is
        bounded by ``min(|c| -+ c.m, sum |c_i| h_i) + sum r_i h_i`` (``h_i`` the half widths):
        the linear part exactly over the ball, so a box that straddles the sphere is not
        charged for its corners outside it.

    Returns
    -------
    enclosure : Interval
    smear : ndarray (n, d)
        ``sup |D_i f(X)| width(X_i)``: how much each variable widens the enclosure, the
        branch and bound's choice of the side to bisect; nan for a box whose derivative
        enclosure is unbounded.
    slope : ndarray (2, n, d)
        The derivative enclosures ``D_i f(X)`` (lower, upper); nan where not computed. A
        sign that holds on the whole box lets the branch and bound keep only one face.
    """
    natural = f(list(x))
    mid = [Interval(xi.mid) for xi in x]
    form = f(mid)
    n = natural.lo.size
    smear = np.zeros((n, len(x)))
    slope = np.full((2, n, len(x)), np.nan)
    ball = tuple(ball)
    c = np.zeros((n, len(ball)))
    r = np.zeros((n, len(ball)))
    for i, xi in enumerate(x):
        if not np.any(xi.width > 0):
            continue
        seeded = list(x)
        seeded[i] = Jet(xi, 1.0, 0.0)
        d = f(seeded)
        if not isinstance(d, Jet):
            continue
        d = Interval.lift(d.d1)
        smear[:, i] = np.maximum(np.abs(d.lo), np.abs(d.hi)) * xi.width
        slope[0, :, i], slope[1, :, i] = d.lo, d.hi
        if i in ball:
            k = ball.index(i)
            c[:, k] = d.mid
            r[:, k] = _up(np.maximum(d.hi - c[:, k], c[:, k] - d.lo))
        else:
            form = form + d * (xi - mid[i])
    if ball:
        h = [Interval(_up(0.5 * x[i].width)) for i in ball]
        ci = [Interval(c[:, k]) for k in range(len(ball))]
        norm = sum((ck.square() for ck in ci[1:]), ci[0].square()).sqrt()
        dot = sum((ck * mid[i] for ck, i in zip(ci[1:], ball[1:])), ci[0] * mid[ball[0]])
        box = sum((abs(ck) * hk for ck, hk in zip(ci[1:], h[1:])), abs(ci[0]) * h[0])
        spread = sum((Interval(r[:, k]) * h[k] for k in range(1, len(ball))), Interval(r[:, 0]) * h[0])
        top = np.minimum((norm - dot).hi, box.hi) + spread.hi
        bottom = np.minimum((norm + dot).hi, box.hi) + spread.hi
        form = form + Interval(-bottom, top)
    bad = ~np.isfinite(form.lo) | ~np.isfinite(form.hi)
    smear[bad] = np.nan  # no derivative bound: the caller bisects the widest side
    return Interval(np.where(bad, natural.lo, np.maximum(natural.lo, form.lo)),
                    np.where(bad, natural.hi, np.minimum(natural.hi, form.hi))), smear, slope


# --------------------------------------------------------------------------- branch and bound


@dataclass(frozen=True)
class Maximum:
    """Outcome of :func:`maximize`.

    Attributes
    ----------
    upper : float
        Proven: the function does not exceed it on the feasible part of the box.
    lower : float
        Attained (up to rounding, from below) at ``argmax``, a feasible point; ``-inf`` when
        no box centre was found feasible.
    argmax : tuple of float
    evaluations : int
        Boxes evaluated.
    converged : bool
        ``upper - lower <= max(atol, rtol |lower|)`` was reached within the budget.
    """

    upper: float
    lower: float
    argmax: tuple
    evaluations: int
    converged: bool

    @property
    def gap(self) -> float:
        return self.upper - self.lower


def maximize(f: Callable[[list], Interval], lo, hi, *,
             feasible: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
             project: Callable[[np.ndarray], np.ndarray] | None = None,
             collapsible: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
             scale=None, rtol: float = 1e-3, atol: float = 0.0, max_evaluations: int = 200_000,
             batch: int = 1024) -> Maximum:
    """Bound ``sup f`` over a box (or a union of boxes) by branch and bound.

    Parameters
    ----------
    f : callable
        ``f(x) -> Interval``: ``x`` is a list of one :class:`Interval` per variable, each of
        shape (n,) for n boxes; the result, of shape (n,), must enclose ``f`` over each box.
        It may return ``(Interval, smear)`` as :func:`centred` does; a box is then bisected
        along its side of largest smear, otherwise along its widest side relative to the
        search box.
    lo, hi : array_like, shape (d,) or (k, d)
        The search box, or k initial boxes (e.g. one per segment of the reference).
    feasible : callable, optional
        ``feasible(lo, hi) -> bool array``: False only for boxes proven to hold no point of
        the domain (they are dropped). Default: every box is feasible.
    project : callable, optional
        ``project(x) -> x'`` maps points (n, d) of the search box to points of the domain (the
        lower bound evaluates ``f`` there, so it is attained). Default: the identity, when
        every point of the box is in the domain.
    collapsible : callable, optional
        ``collapsible(lo, hi) -> bool array (n, d)``: True where each face ``x_i = lo_i`` and
        ``x_i = hi_i`` of the box lies in the domain wherever the box does (always, for a
        variable the domain constrains by an interval only). There, a derivative of one sign
        on the box (from :func:`centred`) reduces the box to one face. Default: never.
    scale : array_like, shape (d,), optional
        Size on which each variable matters: a box without a derivative bound is bisected
        along its side widest relative to it. Default: the search box.
    rtol, atol : float
        Stop when ``upper - lower <= max(atol, rtol |lower|)``.
    max_evaluations : int
        Budget of box evaluations; the upper bound is sound whenever it stops.
    batch : int
        Boxes bisected per round.
    """
    lo = np.atleast_2d(np.asarray(lo, dtype=float))
    hi = np.atleast_2d(np.asarray(hi, dtype=float))
    if lo.shape != hi.shape or np.any(hi < lo):
        raise ValueError("maximize: lo and hi must have the same shape and lo <= hi")
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        return _maximize(f, lo, hi, feasible, project, collapsible, scale, rtol, atol,
                         max_evaluations, batch)


def _maximize(f, lo, hi, feasible, project, collapsible, scale, rtol, atol, max_evaluations,
              batch):
    if scale is None:
        scale = hi.max(axis=0) - lo.min(axis=0)
    scale = np.asarray(scale, dtype=float)
    scale = np.where(scale > 0, scale, 1.0)
    feasible = feasible or (lambda a, b: np.ones(a.shape[0], dtype=bool))
    project = project or (lambda x: x)
    collapsible = collapsible or (lambda a, b: np.zeros(a.shape, dtype=bool))

    def bound(a, b):
        keep = feasible(a, b)
        a, b = a[keep], b[keep]
        out = f([Interval(a[:, j], b[:, j]) for j in range(a.shape[1])])
        if isinstance(out, tuple):
            enclosure, smear, slope = out
            # Monotonicity: where f increases (decreases) in x_i on the whole box, its
            # maximum over the box sits on the face x_i = hi (lo); keep that face, if the
            # face is still part of the domain. The upper bound of the box covers it.
            faces = collapsible(a, b)
            rising = faces & (slope[0] >= 0.0)
            falling = faces & (slope[1] <= 0.0) & ~rising
            a = np.where(rising, b, a)
            b = np.where(falling, a, b)
        else:
            enclosure, smear = out, (b - a) / scale
        smear = np.where(b > a, smear, -1.0)
        blind = np.isnan(smear).any(axis=1)
        smear[blind] = np.where(b > a, (b - a) / scale, -1.0)[blind]
        up = np.where(np.isnan(enclosure.hi), _INF, enclosure.hi)
        return a, b, up, smear

    centre0 = 0.5 * (lo.min(axis=0) + hi.max(axis=0))

    def centres(a, b):
        # Each box's centre and its vertex farthest from the search box's centre (extremes
        # of these functions often sit on the boundary, e.g. at a vertex of Sigma).
        c = project(np.concatenate([0.5 * (a + b), np.where(a + b >= 2.0 * centre0, b, a)]))
        out = f([Interval(c[:, j]) for j in range(c.shape[1])])
        val = (out[0] if isinstance(out, tuple) else out).lo
        val = np.where(np.isnan(val), -_INF, val)
        i = int(np.argmax(val))
        return float(val[i]), tuple(float(v) for v in c[i])

    a, b, up, smear = bound(lo, hi)
    evaluations = lo.shape[0]
    best, arg = centres(a, b)
    while a.shape[0]:
        top = float(up.max())
        if top - best <= max(atol, rtol * abs(best)) or evaluations >= max_evaluations:
            break
        # Drop the boxes that cannot hold the maximum, split the most promising ones along
        # the side that widens their enclosure most.
        alive = up >= best
        a, b, up, smear = a[alive], b[alive], up[alive], smear[alive]
        order = np.argsort(-up)
        pick, rest = order[:batch], order[batch:]
        pa, pb = a[pick], b[pick]
        axis = np.argmax(smear[pick], axis=1)
        rows = np.arange(pa.shape[0])
        cut = 0.5 * (pa[rows, axis] + pb[rows, axis])
        la, lb = pa.copy(), pb.copy()
        lb[rows, axis] = cut
        ra, rb = pa.copy(), pb.copy()
        ra[rows, axis] = cut
        ca, cb, cup, csmear = bound(np.concatenate([la, ra]), np.concatenate([lb, rb]))
        evaluations += 2 * pa.shape[0]
        value, where = centres(ca, cb)
        if value > best:
            best, arg = value, where
        a = np.concatenate([a[rest], ca])
        b = np.concatenate([b[rest], cb])
        up = np.concatenate([up[rest], cup])
        smear = np.concatenate([smear[rest], csmear])
    upper = float(up.max()) if up.size else -_INF
    return Maximum(upper=upper, lower=best, argmax=arg or (), evaluations=int(evaluations),
                   converged=bool(upper - best <= max(atol, rtol * abs(best))))


# --------------------------------------------------------------------------- the reference


#: Longest time box a branch and bound starts from [s]: the reference moves on a ~1 s scale,
#: and a box without a derivative bound (its u1 enclosure touching 0) is bisected blindly.
TIME_PIECE = 1.0


class IntervalReference:
    """Enclosures of the reference ``q^d`` and its derivatives over intervals of time.

    The same polynomial segments as :class:`lrctl.reference.ReferenceTrajectory` (its
    coefficient table holds small integers, exact in floating point), evaluated in interval
    arithmetic. A time box must not straddle a segment boundary: :attr:`pieces` (each
    segment cut into pieces of at most :data:`TIME_PIECE`) are the boxes to start a branch
    and bound from, and bisection keeps every box inside one of them. After the last segment
    the pose is held (derivatives 0).

    Parameters
    ----------
    reference : lrctl.scenario.Reference
    t_final : float
        End of the horizon [s].
    """

    def __init__(self, reference, t_final: float):
        self.starts, self.deltas, self.t0, self.table = ReferenceTrajectory(reference).arrays
        n = self.starts.shape[0]
        cuts = [0.0] + [float(c) for c in self.t0[1:] if 0.0 < c < t_final] + [float(t_final)]
        pieces = []
        for a, b in zip(cuts[:-1], cuts[1:]):
            if b > a:
                k = max(1, int(np.ceil((b - a) / TIME_PIECE)))
                edges = np.linspace(a, b, k + 1)
                edges[-1] = b
                pieces += list(zip(edges[:-1], edges[1:]))
        self.pieces = np.array(pieces)
        self._n = n

    def __call__(self, t, order: int) -> list:
        """``out[k][j]``: enclosure of ``d^k q^d_j / dt^k`` over ``t`` for ``k <= order``.

        ``t`` is an :class:`Interval`, or a :class:`~lrctl.jets.Jet` of one (its ``d1`` the
        rate of the time variable): then each entry is a jet whose ``d1`` is the next
        derivative of the reference times ``t.d1``, which is what a mean-value enclosure in
        the time direction needs.
        """
        if isinstance(t, Jet):
            q = self(t.v, order + 1)
            return [[Jet(q[k][j], q[k + 1][j] * t.d1, 0.0) for j in range(3)] for k in range(order + 1)]
        seg = np.searchsorted(self.t0, t.mid, side="right") - 1
        held = seg >= self._n
        seg = np.clip(seg, 0, self._n - 1)
        t_start = self.t0[seg]
        T = self.t0[seg + 1] - t_start
        tau = (t - t_start) / T
        # Centred (Taylor) form: s(tau) = sum_i a_i h^i with h = tau - tau_m in [-r, r] and
        # a_i = s^(i)(tau_m)/i!, enclosed by repeated synthetic division at the point tau_m;
        # then s^(k)(tau) = sum_i a_(i+k) (i+k)!/i! h^i (integer factors, exact). Much
        # tighter than Horner's rule on tau itself for a wide box.
        tau_m = Interval(tau.mid)
        h = tau - tau_m
        coeffs = [Interval(np.full_like(t.lo, c)) for c in self.table[0]]
        taylor = []
        while coeffs:
            acc = Interval(np.zeros_like(t.lo))
            quotient = []
            for c in reversed(coeffs):
                acc = acc * tau_m + c
                quotient.append(acc)
            taylor.append(quotient[-1])
            coeffs = list(reversed(quotient[:-1]))
        out = []
        inv_T = Interval(1.0)
        for k in range(order + 1):
            s = Interval(np.zeros_like(t.lo))
            for i in range(len(taylor) - 1 - k, -1, -1):
                s = s * h + taylor[i + k] * float(math.perm(i + k, k))
            row = []
            for j in range(3):
                value = s * inv_T * self.deltas[seg, j]
                if k == 0:
                    value = value + self.starts[seg, j]
                    final = self.starts[-1, j] + self.deltas[-1, j]
                    row.append(Interval(np.where(held, final, value.lo),
                                        np.where(held, final, value.hi)))
                else:
                    row.append(Interval(np.where(held, 0.0, value.lo), np.where(held, 0.0, value.hi)))
            out.append(row)
            inv_T = inv_T / T
        return out


# --------------------------------------------------------------------------- the domain


@dataclass(frozen=True)
class ProofDomain:
    """The compact set of paper §IV-A the suprema run over.

    ``[0, t_final] x Omega_e x {|beta~1| <= delta} x Sigma`` with
    ``Omega_e = {e : e^T P_e e <= c_e}`` and Sigma the box of declared bounds of sigma_q
    (:meth:`lrctl.scenario.Disturbance.bound`).

    Attributes
    ----------
    P_e : ndarray (6, 6)
        Symmetric positive definite.
    c_e : float
        Level of Omega_e, >= 0 (0: the reference itself, ``e = 0``).
    delta : float
        Bound on ``|beta~1|`` [rad], in ``(0, pi/2)``.
    force_error_max : float or None
        Largest ``|tau^c-hat - tau^c|`` the saturation allows [N, N, N m]: the range of the
        attitude allocation's K_c. None: K_c is not bounded.
    """

    P_e: np.ndarray
    c_e: float
    delta: float
    force_error_max: float | None = None

    def __post_init__(self):
        P = np.array(self.P_e, dtype=float)
        if P.shape != (6, 6):
            raise ConfigError("P_e", f"has shape {P.shape}; allowed: (6, 6)")
        if not np.allclose(P, P.T, rtol=1e-10, atol=0.0) or np.linalg.eigvalsh(0.5 * (P + P.T))[0] <= 0:
            raise ConfigError("P_e", "is not symmetric positive definite")
        object.__setattr__(self, "P_e", 0.5 * (P + P.T))
        if not (math.isfinite(self.c_e) and self.c_e >= 0):
            raise ConfigError("c_e", f"{self.c_e!r} is not allowed; allowed: a finite number >= 0")
        if not (math.isfinite(self.delta) and 0 < self.delta < math.pi / 2):
            raise ConfigError("delta", f"{self.delta!r} is not allowed; allowed: 0 < delta < pi/2 rad")
        if self.force_error_max is not None and not (
                math.isfinite(self.force_error_max) and self.force_error_max >= 0):
            raise ConfigError("force_error_max", f"{self.force_error_max!r} is not allowed; "
                              "allowed: a finite number >= 0 (N) or None")
        object.__setattr__(self, "c_e", float(self.c_e))
        object.__setattr__(self, "delta", float(self.delta))

    def key(self) -> dict:
        return {"P_e": self.P_e.tolist(), "c_e": self.c_e, "delta": self.delta,
                "force_error_max": self.force_error_max}


#: Names of the branch-and-bound variables of the attitude allocation's inputs.
COMMAND_VARIABLES = ("t", "w1", "w2", "w3", "w4", "sigma_x", "sigma_y", "sigma_alpha")


class CommandSpace:
    """The variables the allocation (6) depends on, over the domain, and their geometry.

    ``tau^c = M(alpha) v + C q2 q2 + G`` depends on the error only through
    ``alpha = alpha^d + e1_alpha``, ``alpha_dot = alpha_dot^d + e2_alpha`` and
    ``v = q_ddot^d - k1 e1 - k2 e2 - sigma_q``, i.e. through
    ``z = S e = (e1_alpha, e2_alpha, k1 e1_x + k2 e2_x, k1 e1_y + k2 e2_y)`` (the alpha entry
    of ``k1 e1 + k2 e2`` is a combination of the first two). The image of Omega_e is the
    ellipsoid ``{z : z^T G^-1 z <= c_e}``, ``G = S P_e^-1 S^T``, which is
    ``z = sqrt(c_e) R w`` with ``G = R R^T`` (Cholesky) and ``|w| <= 1``. The variables are
    :data:`COMMAND_VARIABLES`: ``t``, ``w`` in ``[-1, 1]^4`` (a box proven outside the unit
    ball, ``min |w| > 1``, is dropped: an exact test) and ``sigma_q`` in its box of declared
    bounds.
    """

    def __init__(self, scenario: Scenario, domain: ProofDomain):
        self.scenario, self.domain = scenario, domain
        self.p = scenario.plant.as_array()
        g = scenario.gains
        self.k1, self.k2 = g.k1, g.k2
        S = np.zeros((4, 6))
        S[0, 2] = S[1, 5] = 1.0
        S[2, 0], S[2, 3] = g.k1, g.k2
        S[3, 1], S[3, 4] = g.k1, g.k2
        G = S @ np.linalg.inv(domain.P_e) @ S.T
        self.R = np.sqrt(domain.c_e) * np.linalg.cholesky(0.5 * (G + G.T))
        self.sigma = np.array([scenario.disturbance.bound(ch) for ch in ("x", "y", "alpha")])
        self.reference = IntervalReference(scenario.reference, scenario.simulation.t_final)
        w = 1.0 if domain.c_e > 0 else 0.0
        half = np.array([w, w, w, w, *self.sigma])
        pieces = self.reference.pieces
        self.lo = np.column_stack([pieces[:, 0], np.tile(-half, (len(pieces), 1))])
        self.hi = np.column_stack([pieces[:, 1], np.tile(half, (len(pieces), 1))])

    def scale(self) -> np.ndarray:
        """Sizes for blind bisection: :data:`TIME_PIECE` / 10 in t, the whole range elsewhere
        (the reference moves the command more than any other variable)."""
        return np.concatenate([[TIME_PIECE / 10.0], self.hi[0, 1:] - self.lo[0, 1:]])

    @staticmethod
    def feasible(lo, hi) -> np.ndarray:
        """False for boxes whose ``w`` part lies outside the unit ball (exact)."""
        nearest = np.clip(0.0, lo[:, 1:5], hi[:, 1:5])
        return np.einsum("ij,ij->i", nearest, nearest) <= 1.0

    @staticmethod
    def collapsible(lo, hi) -> np.ndarray:
        """The faces of t and sigma_q always stay in the domain; those of w only when the
        box is inside the unit ball."""
        out = np.ones(lo.shape, dtype=bool)
        far = np.maximum(np.abs(lo[:, 1:5]), np.abs(hi[:, 1:5]))
        out[:, 1:5] = (np.einsum("ij,ij->i", far, far) <= 1.0)[:, None]
        return out

    @staticmethod
    def project(x) -> np.ndarray:
        """Points with their ``w`` part scaled into the unit ball."""
        out = x.copy()
        norm = np.sqrt(np.einsum("ij,ij->i", x[:, 1:5], x[:, 1:5]))
        out[:, 1:5] /= np.maximum(norm, 1.0)[:, None]
        return out

    def error_image(self, w: Sequence) -> list:
        """``z = sqrt(c_e) R w`` (R lower triangular), entry by entry."""
        return [sum((w[j] * float(self.R[i, j]) for j in range(1, i + 1)), w[0] * float(self.R[i, 0]))
                for i in range(4)]

    def command(self, x: Sequence[Interval]):
        """``(alpha, alpha_dot, tau^c, (u1, u3, beta^c))`` over boxes of the variables.

        ``commanded_force`` is called with the x and y errors folded into the disturbance
        argument (``e1_x = e2_x = 0``, ``sigma_x -> k1 e1_x + k2 e2_x + sigma_x``): the same
        ``v``, hence the same tau^c.
        """
        t, sx, sy, sa = x[0], x[5], x[6], x[7]
        e1a, e2a, zx, zy = self.error_image(x[1:5])
        dx, dy = zx + sx, zy + sy
        q = self.reference(t, 2)
        alpha = q[0][2] + e1a
        alpha_dot = q[1][2] + e2a
        zero = Interval(np.zeros_like((t.v if isinstance(t, Jet) else t).lo))
        tau = commanded_force(alpha, alpha_dot, zero, zero, e1a, zero, zero, e2a, dx, dy, sa,
                              q[2][0], q[2][1], q[2][2], self.k1, self.k2, self.p)
        return alpha, alpha_dot, tau, allocate(*tau, alpha, self.p)


# --------------------------------------------------------------------------- the constants

#: pi/2 enclosed: ``tau(u1, 0, beta + pi/2, alpha) = d tau / d beta`` (the thrust direction
#: turned by a right angle), so the kernel itself gives the attitude derivative of (14).
HALF_PI = Interval(_down(0.5 * np.pi), _up(0.5 * np.pi))
#: Branch-and-bound budget (boxes) and relative tolerance of each bound.
MAX_EVALUATIONS = 30_000
RTOL = 0.01
_BALL = (1, 2, 3, 4)


def _cut_guard(beta, x):
    """Mark the derivative of ``beta^c`` unknown on boxes where atan2 may jump.

    The interval atan2 returns ``[-pi, pi]`` exactly on boxes that touch its branch cut or
    the origin, where the jet's derivative (finite) would not bound the jump.
    """
    if not isinstance(beta, Jet):
        return beta
    value = Interval.lift(beta.v)
    jump = (value.lo <= -np.pi) | (value.hi >= np.pi)
    if not jump.any():
        return beta
    d1 = Interval.lift(beta.d1)
    return Jet(beta.v, Interval(np.where(jump, -_INF, d1.lo), np.where(jump, _INF, d1.hi)), beta.d2)


def thrust(space: CommandSpace, x):
    """``u1^c`` over boxes of :data:`COMMAND_VARIABLES`."""
    return space.command(x)[3][0]


def attitude(space: CommandSpace, x):
    """``beta^c`` over boxes of :data:`COMMAND_VARIABLES`."""
    return _cut_guard(space.command(x)[3][2], x)


def attitude_direction(p, gamma):
    """``|M(0)^-1 tau(1, 0, gamma + pi/2, 0)|``: the attitude derivative of e_beta per unit
    thrust, as a function of ``gamma = beta - alpha``.

    ``e_beta = M^-1 (tau(u1, u3, beta) - tau(u1, u3, beta^c))`` (7a), so
    ``d e_beta / d beta = M(alpha)^-1 d tau / d beta`` with ``d tau / d beta =
    tau(u1, 0, beta + pi/2, alpha)`` (the thrust turned by a right angle; tau is linear in u1
    when u3 = 0). With ``M(alpha) = T M(0) T^T``, ``T = diag(R(alpha), 1)``, its norm is u1
    times this function of ``beta - alpha`` alone.
    """
    turned = generalized_force(1.0, 0.0, gamma + HALF_PI, 0.0, p)
    r = mass_solve(0.0, *turned, p)
    return np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])


def direction_factor(scenario: Scenario) -> Maximum:
    """``sup_gamma`` of :func:`attitude_direction` over a full turn, by branch and bound.

    ell of (14) is at most ``sup u1^c`` times it (the mean value theorem in beta~1); the
    supremum over every gamma is the analytic ``sqrt(lambda_max(B^T M(0)^-2 B))`` of the
    direction-exact bound, here proven by intervals instead.
    """
    p = scenario.plant.as_array()
    return maximize(lambda x: centred(lambda y: attitude_direction(p, y[0]), x),
                    [-np.pi - 0.1], [np.pi + 0.1], rtol=1e-9, max_evaluations=20_000)


def allocation_gain(scenario: Scenario) -> float:
    """A global bound on K_c, the Lipschitz constant of e_beta-hat in tau^c-hat (analytic).

    With the allocation (6), the thrust vector is linear in the force,
    ``f = u1 (-sin beta^c, cos beta^c) = Pi(alpha) tau``, ``Pi = [I - n n^T, -n / L]``,
    ``n = (cos alpha, sin alpha)``, and ``tau(u1, u3, beta) - tau = W(alpha) (|f| e(beta) - f)``
    with ``e(beta) = (-sin beta, cos beta)``, ``W = [I; -L n^T]``. So
    ``e_beta(tau) = M^-1 W (|Pi tau| e(beta) - Pi tau)`` at fixed beta and alpha, and since
    ``f -> |f| e - f`` is 2-Lipschitz, ``K_c <= 2 ||M^-1 W|| ||Pi||``. Both norms are the
    same for every alpha (``M(alpha) = T M(0) T^T``, ``T = diag(R(alpha), 1)``), and
    ``||Pi|| = max(1, 1/L)``. It holds for every force error, so it needs no bound on the
    estimates; the factor 2 is attained only when the estimated thrust points against the
    true one.
    """
    p = scenario.plant.as_array()
    from .model import mass_matrix
    L = p[2]
    W = np.array([[1.0, 0.0], [0.0, 1.0], [-L, 0.0]])
    gain = np.linalg.norm(np.linalg.solve(mass_matrix(0.0, p), W), 2)
    # Outward by a relative 1e-12: the two norms come from an SVD in floating point.
    return float(2.0 * gain * max(1.0, 1.0 / L) * (1.0 + 1e-12))


@dataclass(frozen=True)
class Bound:
    """One constant of the proof: its proven value with the sampled one beside it.

    Attributes
    ----------
    name : str
    sense : ``"sup"`` or ``"inf"``
        ``value`` bounds the quantity from above (``sup``) or from below (``inf``).
    value : float
        The proven bound.
    attained : float or None
        The best value the branch and bound found at a point of the domain: the true
        supremum (infimum) lies in ``[attained, value]`` (``[value, attained]``).
    sampled : float or None
        The sampled estimate of :mod:`lrctl.stability.domain` on the same domain.
    method : str
        ``"interval"`` (branch and bound) or ``"analytic"``.
    evaluations : int
        Boxes the branch and bound evaluated.
    converged : bool
        The relative gap ``|value - attained|`` reached :data:`RTOL`.
    variables : tuple of str
    formula : str
    """

    name: str
    sense: str
    value: float
    attained: float | None
    sampled: float | None
    method: str
    evaluations: int
    converged: bool
    variables: tuple
    formula: str

    def __post_init__(self):
        if self.sense not in ("sup", "inf"):
            raise ValueError(f"Bound.sense: {self.sense!r}; allowed: 'sup', 'inf'")
        object.__setattr__(self, "variables", tuple(self.variables))

    @property
    def consistent(self) -> bool:
        """The sampled value does not beat the proven bound (sampled <= proven for a sup)."""
        if self.sampled is None:
            return True
        return self.sampled <= self.value if self.sense == "sup" else self.sampled >= self.value

    @property
    def gap(self) -> float | None:
        """Relative distance between the proven value and the best attained one."""
        if self.attained is None or not math.isfinite(self.value):
            return None
        return abs(self.value - self.attained) / max(abs(self.attained), 1e-300)


@dataclass(frozen=True)
class Bounds:
    """The proven constants of one scenario on one domain (:func:`proven_bounds`).

    Attributes
    ----------
    u1_sup, u1_inf : Bound
        ``sup u1^c`` and ``inf u1^c`` [N].
    beta_c_sup : Bound
        ``sup |beta^c|`` [rad] (Assumption 2).
    lipschitz : Bound
        ell of (14), ``sup |d e_beta / d beta|`` over the domain and ``|beta~1| <= delta``
        [m/s^2/rad].
    attitude_gain : Bound
        K_c of the attitude allocation: (m/s^2, m/s^2, rad/s^2) of e_beta per unit of force
        error.
    scenario_sha256 : str
    domain : dict
    seconds : float
        Wall time of the computation (for a cached result: the time it took then).
    cached : bool
    """

    u1_sup: Bound
    u1_inf: Bound
    beta_c_sup: Bound
    lipschitz: Bound
    attitude_gain: Bound
    scenario_sha256: str
    domain: dict
    seconds: float
    cached: bool = False

    NAMES = ("u1_sup", "u1_inf", "beta_c_sup", "lipschitz", "attitude_gain")

    def items(self):
        return [(n, getattr(self, n)) for n in self.NAMES]

    def to_json(self) -> dict:
        return {"scenario_sha256": self.scenario_sha256, "domain": self.domain,
                "seconds": self.seconds, "cached": self.cached,
                "bounds": {n: _bound_json(b) for n, b in self.items()}}

    @classmethod
    def from_json(cls, doc: dict) -> "Bounds":
        bounds = {n: Bound(**{**b, "variables": tuple(b["variables"])}) for n, b in doc["bounds"].items()}
        return cls(**bounds, scenario_sha256=doc["scenario_sha256"], domain=doc["domain"],
                   seconds=doc["seconds"], cached=True)


def _bound_json(b: Bound) -> dict:
    out = asdict(b)
    out["variables"] = list(b.variables)
    return out


def _interval_bound(name, sense, fn, space, lo, hi, *, sampled, formula, variables,
                    max_evaluations, rtol) -> Bound:
    sign = 1.0 if sense == "sup" else -1.0
    m = maximize(lambda x: centred(lambda y: sign * fn(space, y), x, ball=_BALL), lo, hi,
                 feasible=space.feasible, project=space.project, collapsible=space.collapsible,
                 scale=space.scale(), rtol=rtol,
                 max_evaluations=max_evaluations)
    attained = sign * m.lower if math.isfinite(m.lower) else None
    return Bound(name=name, sense=sense, value=sign * m.upper, attained=attained,
                 sampled=sampled, method="interval", evaluations=m.evaluations,
                 converged=m.converged, variables=variables, formula=formula)


def _max_abs(a: Bound, b: Bound, name: str, formula: str, sampled) -> Bound:
    """``sup |x|`` from ``sup x`` (``a``) and ``inf x`` (``b``)."""
    value = max(a.value, -b.value)
    attained = None if a.attained is None or b.attained is None else max(a.attained, -b.attained)
    return Bound(name=name, sense="sup", value=value, attained=attained, sampled=sampled,
                 method="interval", evaluations=a.evaluations + b.evaluations,
                 converged=a.converged and b.converged, variables=a.variables, formula=formula)


def compute_bounds(scenario: Scenario, domain: ProofDomain, *,
                   max_evaluations: int = MAX_EVALUATIONS, rtol: float = RTOL,
                   samples=None) -> Bounds:
    """:class:`Bounds` by branch and bound, without the cache (see :func:`proven_bounds`).

    ``samples``: the :class:`lrctl.stability.domain.DomainSamples` whose sampled values go
    beside the proven ones; default, the scenario's own sampler on ``domain``.
    """
    # Imported here: lrctl.stability's certificate is meant to import this module.
    from .stability.domain import DomainSampler, evaluate_domain
    from .stability.plant_eps import attitude_allocation_gain

    start = time.perf_counter()
    if samples is None:
        samples = DomainSampler(scenario, domain.P_e)(domain.c_e, domain.delta)
    ev = evaluate_domain(samples, scenario)
    space = CommandSpace(scenario, domain)
    lo, hi = space.lo, space.hi
    variables = COMMAND_VARIABLES
    opts = dict(max_evaluations=max_evaluations, rtol=rtol)
    u1_sup = _interval_bound("u1_sup", "sup", thrust, space, lo, hi, sampled=ev.u1_sup,
                             formula="u1^c = |(u3 c - tau1, tau2 - u3 s)| of (6), tau^c of the domain",
                             variables=variables, **opts)
    u1_inf = _interval_bound("u1_inf", "inf", thrust, space, lo, hi, sampled=ev.u1_inf,
                             formula="u1^c of (6) over the domain", variables=variables, **opts)
    b_hi = _interval_bound("beta_c_max", "sup", attitude, space, lo, hi, sampled=None,
                           formula="", variables=variables, **opts)
    b_lo = _interval_bound("beta_c_min", "inf", attitude, space, lo, hi, sampled=None,
                           formula="", variables=variables, **opts)
    beta_c_sup = _max_abs(b_hi, b_lo, "beta_c_sup",
                          "max(sup beta^c, -inf beta^c), beta^c = atan2(u3 c - tau1, tau2 - u3 s)",
                          ev.beta_c_sup)
    turn = direction_factor(scenario)
    ell = Bound(name="lipschitz", sense="sup", value=u1_sup.value * turn.upper,
                attained=None, sampled=ev.lipschitz, method="interval",
                evaluations=u1_sup.evaluations + turn.evaluations,
                converged=u1_sup.converged and turn.converged,
                variables=variables + ("beta_tilde1",),
                formula=f"sup u1^c x sup_gamma |M(0)^-1 tau(1, 0, gamma + pi/2, 0)| = "
                        f"sup u1^c x {turn.upper:.6g} (mean value theorem in beta~1: ell of (14))")
    K_c = allocation_gain(scenario)
    sampled_K = None
    if domain.force_error_max is not None:
        sampled_K = attitude_allocation_gain(samples, scenario, domain.force_error_max)[0]
    gain = Bound(name="attitude_gain", sense="sup", value=K_c, attained=None, sampled=sampled_K,
                 method="analytic", evaluations=0, converged=True, variables=("alpha", "tau", "beta"),
                 formula="K_c <= 2 ||M^-1 W|| ||Pi||, for every force error (allocation_gain)")
    return Bounds(u1_sup=u1_sup, u1_inf=u1_inf, beta_c_sup=beta_c_sup, lipschitz=ell,
                  attitude_gain=gain, scenario_sha256=scenario.digest(), domain=domain.key(),
                  seconds=time.perf_counter() - start)


# --------------------------------------------------------------------------- the cache


def cache_dir() -> Path:
    """Where proven bounds are cached: ``$LRCTL_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/lrctl``, else ``~/.cache/lrctl``."""
    if os.environ.get("LRCTL_CACHE_DIR"):
        return Path(os.environ["LRCTL_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "lrctl"


def _cache_key(scenario: Scenario, domain: ProofDomain, max_evaluations: int, rtol: float,
               samples) -> str:
    # The module's own source is part of the key: a change of method invalidates the cache.
    code = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()
    drawn = None if samples is None else [samples.n, samples.seed, samples.c_e, samples.delta]
    doc = {"scenario": scenario.digest(), "domain": domain.key(), "budget": max_evaluations,
           "rtol": rtol, "samples": drawn, "code": code}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def proven_bounds(scenario: Scenario, domain: ProofDomain, *, cache: bool = True,
                  max_evaluations: int = MAX_EVALUATIONS, rtol: float = RTOL,
                  samples=None) -> Bounds:
    """The domain's constants of the proof, proven, with the sampled values beside them.

    Parameters
    ----------
    scenario : Scenario
    domain : ProofDomain
    cache : bool, optional
        Read and write the result under :func:`cache_dir` (``proven-bounds/<key>.json``,
        the key a hash of the scenario, the domain, the budget and this module's source).
        Written atomically (a temporary file, then rename); an unreadable entry is
        recomputed.
    max_evaluations : int, optional
        Branch-and-bound budget per bound. The bounds are sound whatever the budget; a
        larger one only tightens them (``Bound.converged`` says whether the tolerance was
        reached).
    rtol : float, optional
        Relative gap at which a branch and bound stops.
    samples : lrctl.stability.domain.DomainSamples, optional
        The points whose sampled values go beside the proven ones (``verify`` passes its
        own); default, the scenario's sampler on ``domain``.
    """
    opts = dict(max_evaluations=max_evaluations, rtol=rtol, samples=samples)
    if not cache:
        return compute_bounds(scenario, domain, **opts)
    key = _cache_key(scenario, domain, max_evaluations, rtol, samples)
    path = cache_dir() / "proven-bounds" / f"{key}.json"
    try:
        return Bounds.from_json(json.loads(path.read_text()))
    except (OSError, ValueError, KeyError, TypeError):
        pass
    result = compute_bounds(scenario, domain, **opts)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile("w", dir=path.parent, suffix=".tmp", delete=False) as fh:
            json.dump(result.to_json(), fh)
        os.replace(fh.name, path)
    except OSError:
        pass  # a cache that cannot be written only costs time
    return result
