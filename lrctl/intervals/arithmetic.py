"""Outward-rounded interval arithmetic: the :class:`Interval` type, its primitives and the
mean-value enclosure :func:`centred` (part of :mod:`lrctl.intervals`).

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

Why a home-made interval type and not python-flint's arb or mpmath's iv: the branch and bound
evaluates the same formula on tens of thousands of boxes at once, which numpy arrays do in
one pass, while arb and iv are scalar Python objects; ``benchmarks/intervals.py`` measures
the ratio on the same bound. The tests check every primitive against mpmath at random points.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from ..jets import Jet
from ..operators import ARITHMETIC, integer_power
from .dual import CENTRE, MEAN_VALUE, Dual, innermost

#: Absolute widening of sin, cos and arctan2 results: about 8 ulps of 1 (numpy's SIMD sin/cos
#: are documented to within 4 ulps; glibc's within 1).
LIBM_ABS_ERROR = 2e-15
_INF = np.inf
_MAX = np.finfo(np.float64).max
#: The types that wrap intervals (an operation with one of them is theirs to do).
_WRAPPERS = (Jet, Dual)
#: Number types multiplied by :meth:`Interval.__mul__`'s two-product way.
_SCALARS = frozenset({float, int, np.float64})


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
        if isinstance(o, _WRAPPERS):
            return NotImplemented
        o = Interval.lift(o)
        return Interval(_down(self.lo + o.lo), _up(self.hi + o.hi))

    __radd__ = __add__

    def __neg__(self):
        return Interval(-self.hi, -self.lo)

    def __pos__(self):
        return self

    def __sub__(self, o):
        if isinstance(o, _WRAPPERS):
            return NotImplemented
        o = Interval.lift(o)
        return Interval(_down(self.lo - o.hi), _up(self.hi - o.lo))

    def __rsub__(self, o):
        return Interval.lift(o) - self

    def __mul__(self, o):
        if isinstance(o, _WRAPPERS):
            return NotImplemented
        if o is self:  # the same variable: x * x is a square, never negative
            return self.square()
        if type(o) in _SCALARS and (o > 0.0 or o < 0.0):
            # By a nonzero number (most products of the kernels: gains, masses): the same
            # bits as the four products below, in two (which of lo c, hi c is the smaller
            # depends only on the sign of c; rounding to nearest is monotone). 0 and nan
            # take the general way (0 * inf is nan there, and handled).
            c = float(o)
            lo, hi = (self.lo * c, self.hi * c) if c > 0.0 else (self.hi * c, self.lo * c)
            return Interval(_down(lo), _up(hi))
        o = Interval.lift(o)
        with np.errstate(invalid="ignore"):
            p1, p2, p3, p4 = self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi
            lo = np.minimum(np.minimum(p1, p2), np.minimum(p3, p4))
            hi = np.maximum(np.maximum(p1, p2), np.maximum(p3, p4))
            unsure = np.isnan(lo + hi).any()  # a nan in either (or -inf + inf: the general way too)
        if unsure:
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

    __pow__ = integer_power

    def reciprocal(self) -> "Interval":
        """``{1/x}``; unbounded when the interval contains 0.

        ``1/x`` overflows to ``+-inf`` for ``0 < |x| < 1/DBL_MAX`` (about 5.6e-309, the
        subnormals): at the endpoint far from 0 the infinite bound is right; at the near one
        (``1/hi`` of a positive interval, ``1/lo`` of a negative one) the rounding step would
        make it ``inf - inf = nan``, and ``+-DBL_MAX`` is a sound bound there (the exact
        ``1/x`` lies beyond it). Entries that contain 0 overflow too (``_down(0)`` is
        ``-2^-1073``), and are replaced by the whole line."""
        zero = (self.lo <= 0.0) & (self.hi >= 0.0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            lo, hi = _down(1.0 / self.hi), _up(1.0 / self.lo)
        lo = np.where(zero, -_INF, np.where(np.isnan(lo) & ~np.isnan(self.hi), _MAX, lo))
        hi = np.where(zero, _INF, np.where(np.isnan(hi) & ~np.isnan(self.lo), -_MAX, hi))
        return Interval(lo, hi)

    def __truediv__(self, o):
        if isinstance(o, _WRAPPERS):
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
        if any(isinstance(x, _WRAPPERS) for x in inputs):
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
    **ARITHMETIC,
    np.absolute: abs,
    np.square: Interval.square,
}


def intersect(a: Interval, b: Interval) -> Interval:
    """Elementwise intersection of two enclosures of the same quantity."""
    return Interval(np.maximum(a.lo, b.lo), np.minimum(a.hi, b.hi))


def floored(v, floor: float):
    """``max(v, floor)`` over boxes: the enclosure raised to at least ``floor``.

    On the domain ``v >= floor`` (proven), so this is ``v`` there; on the parts of a box
    outside the domain it is the Lipschitz function ``max(v, floor)``, whose generalized
    derivative lies between 0 and ``v'``: where the floor acts on a box, the derivative
    enclosure is widened to hold 0, so the mean-value form (Clarke's mean value theorem)
    stays sound on the whole box, not only on its part in the domain.
    """
    if isinstance(v, Dual):
        acts = Interval.lift(innermost(v.v)).lo < floor
        d = Interval.lift(v.d)
        d = Interval(np.where(acts, np.minimum(d.lo, 0.0), d.lo),
                     np.where(acts, np.maximum(d.hi, 0.0), d.hi))
        return Dual(floored(v.v, floor), d, v.level)
    v = Interval.lift(v)
    return Interval(np.maximum(v.lo, floor), np.maximum(v.hi, floor))


def centred(f: Callable[[list], Interval], x: Sequence[Interval], *,
            balls: Sequence[Sequence[int]] = (), level: int = MEAN_VALUE) -> tuple:
    """Natural enclosure of ``f`` over the boxes ``x``, intersected with its mean-value form.

    ``f(X) subset f(m) + sum_i D_i f(X) (X_i - m_i)`` (mean value theorem, ``m`` the box
    centre), where the partial derivatives ``D_i f(X)`` are enclosed by running ``f`` on a
    :class:`~lrctl.intervals.dual.Dual` (level :data:`~lrctl.intervals.dual.MEAN_VALUE`) of
    intervals seeded in direction i: forward differentiation of the same formulas, one pass
    per variable of non-zero width. (One pass with the derivative parts stacked, shape
    (d, n), measured 3x slower: the jets' second-derivative parts then become stacked
    intervals too.) The mean-value form shrinks quadratically with the box, the natural one
    linearly. ``f`` must be differentiable on the box wherever its derivative enclosure is
    finite (the kernels are; a jump such as atan2's branch cut is the caller's to exclude).
    ``f`` may differentiate internally (time jets, duals of a higher level): the seeds are
    of their own level.

    Parameters
    ----------
    f : callable
        As for :func:`maximize`; it must also accept duals of intervals.
    x : list of Interval
    balls : sequence of sequences of int
        Groups of variables each constrained to its unit ball ``|w| <= 1`` (besides their
        box). A group's part of the mean-value form, ``sum D_i (w_i - m_i)`` with
        ``D_i = c_i + [-r_i, r_i]``, is bounded by ``min(|c| -+ c.m, sum |c_i| h_i) +
        sum r_i h_i`` (``h_i`` the half widths): the linear part exactly over the ball, so a
        box that straddles the sphere is not charged for its corners outside it.
    level : int
        The level of the seeds (:mod:`lrctl.intervals.dual`): :data:`MEAN_VALUE`, or
        :data:`CENTRE` when ``f`` itself differentiates at :data:`MEAN_VALUE`
        (:func:`centred_partial`).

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
    grouped = {i for group in balls for i in group}
    for i, xi in enumerate(x):
        if not np.any(xi.width > 0):
            continue
        d = partial(f, x, i, level=level)
        if d is None:
            continue
        smear[:, i] = np.maximum(np.abs(d.lo), np.abs(d.hi)) * xi.width
        slope[0, :, i], slope[1, :, i] = d.lo, d.hi
        if i not in grouped:
            form = form + d * (xi - mid[i])
    for group in balls:
        form = form + _ball_part([x[i] for i in group], [mid[i] for i in group],
                                 slope[:, :, list(group)])
    bad = ~np.isfinite(form.lo) | ~np.isfinite(form.hi)
    smear[bad] = np.nan  # no derivative bound: the caller bisects the widest side
    return Interval(np.where(bad, natural.lo, np.maximum(natural.lo, form.lo)),
                    np.where(bad, natural.hi, np.minimum(natural.hi, form.hi))), smear, slope


def partial(f: Callable[[list], Interval], x: Sequence[Interval], i: int, *,
            level: int = MEAN_VALUE):
    """Enclosure of ``D_i f`` over the boxes ``x``: ``f`` on a dual of level ``level``
    (:data:`~lrctl.intervals.dual.MEAN_VALUE` by default) seeded in variable i; None when
    ``f`` does not depend on it. Where ``x`` holds duals of a lower level, so does the
    result (the derivative's own derivatives in those directions)."""
    seeded = list(x)
    seeded[i] = Dual(x[i], 1.0, level)
    d = f(seeded)
    if not (isinstance(d, Dual) and d.level == level):
        return None
    if isinstance(d.d, Dual):
        return d.d
    shape = np.shape(_innermost_lo(x[i]))
    return Interval.lift(d.d) if not np.isscalar(d.d) else Interval(np.full(shape, float(d.d)))


def _innermost_lo(x):
    return Interval.lift(innermost(x)).lo


def centred_partial(f: Callable[[list], Interval], x: Sequence[Interval], i: int, *,
                    balls: Sequence[Sequence[int]] = ()) -> tuple:
    """Mean-value enclosure of the partial derivative ``D_i f`` over the boxes ``x``.

    :func:`centred` applied to ``g = D_i f`` (:func:`partial`), whose own partials
    ``D_j D_i f(X)`` come from a dual of level :data:`~lrctl.intervals.dual.CENTRE` inside
    the dual of level :data:`~lrctl.intervals.dual.MEAN_VALUE` that differentiates ``f``:
    ``D_i f(X) subset D_i f(m) + sum_j D_j D_i f(X) (X_j - m_j)``, intersected with the
    natural enclosure ``D_i f(X)``. Where ``D_i f`` varies little over a box compared to the
    dependency width of its natural enclosure (a long formula over a thin domain) this is
    far narrower. ``f`` must be twice differentiable on the box wherever the enclosures are
    finite.

    Parameters
    ----------
    f : callable
        As for :func:`centred`.
    x : list of Interval
    i : int
        The variable of the derivative.
    balls : sequence of sequences of int
        As for :func:`centred`.

    Returns
    -------
    enclosure, smear, slope
        As :func:`centred` returns them, for ``D_i f``.
    """
    def derivative(y):
        d = partial(f, y, i)
        return Interval(np.zeros(np.shape(_innermost_lo(y[i])))) if d is None else d

    return centred(derivative, x, balls=balls, level=CENTRE)


def _ball_part(x, mid, slope) -> Interval:
    """``sum_i D_i (w_i - m_i)`` over the part of the boxes inside the unit ball, ``D_i``
    in ``slope`` (2, n, k) (nan: not computed, i.e. 0)."""
    lo, hi = (np.where(np.isnan(v), 0.0, v) for v in slope)
    k = len(x)
    c = 0.5 * (lo + hi)
    r = _up(np.maximum(hi - c, c - lo))
    h = [Interval(_up(0.5 * xi.width)) for xi in x]
    ci = [Interval(c[:, j]) for j in range(k)]
    norm = sum((cj.square() for cj in ci[1:]), ci[0].square()).sqrt()
    dot = sum((cj * mj for cj, mj in zip(ci[1:], mid[1:])), ci[0] * mid[0])
    box = sum((abs(cj) * hj for cj, hj in zip(ci[1:], h[1:])), abs(ci[0]) * h[0])
    spread = sum((Interval(r[:, j]) * h[j] for j in range(1, k)), Interval(r[:, 0]) * h[0])
    top = np.minimum((norm - dot).hi, box.hi) + spread.hi
    bottom = np.minimum((norm + dot).hi, box.hi) + spread.hi
    return Interval(-_up(bottom), _up(top))


#: pi/2 enclosed: ``tau(u1, 0, beta + pi/2, alpha) = d tau / d beta`` (the thrust direction
#: turned by a right angle), so the kernel itself gives the attitude derivative of (14).
HALF_PI = Interval(_down(0.5 * np.pi), _up(0.5 * np.pi))
