"""First-order forward differentiation with levels, for derivative chains over intervals
(part of :mod:`lrctl.intervals`).

:class:`Dual` ``(v, d)`` carries a value and its derivative in one direction, by the chain
rule, through arithmetic and the ufuncs the kernels use. Unlike :class:`lrctl.jets.Jet`
(time derivatives along a trajectory, which the simulator's laws build internally), a dual
number has a *level*: duals of different levels are independent directions, so a
derivative can be taken of a computation that itself differentiates, without mistaking one
direction for the other ("perturbation confusion"). A dual of a higher level wraps those of
lower levels (its ``v`` and ``d`` may be duals of lower level); a :class:`~lrctl.jets.Jet`
wraps every dual (a dual returns ``NotImplemented`` against a jet), and a dual wraps
intervals (an :class:`~lrctl.intervals.Interval` returns ``NotImplemented`` against it).

Levels used by :mod:`lrctl.intervals`: :data:`MEAN_VALUE` for the partial derivatives of
the mean-value form (:func:`~lrctl.intervals.centred`), :data:`FLOW` for the derivative of
a state function along the closed-loop vector field (:mod:`lrctl.intervals.carrier`),
:data:`CENTRE` for the mean-value form of a partial derivative itself (second derivatives,
:func:`~lrctl.intervals.centred_partial`).
"""

from __future__ import annotations

import numpy as np

from ..jets import Jet
from ..operators import ARITHMETIC, integer_power

#: The level of the directions of the mean-value form of a derivative
#: (:func:`~lrctl.intervals.arithmetic.centred_partial`): the innermost, wrapped by the
#: derivative's own :data:`MEAN_VALUE` direction.
CENTRE = 0
#: The level of the mean-value form's directions.
MEAN_VALUE = 1
#: The level of the closed-loop flow direction (wraps the mean-value one).
FLOW = 2


class Dual:
    """``v + d dx`` in the direction of level ``level`` (``v``, ``d``: numbers, arrays,
    intervals or duals of a lower level)."""

    __slots__ = ("v", "d", "level")
    __array_priority__ = 150

    def __init__(self, v, d=0.0, level: int = MEAN_VALUE):
        self.v, self.d, self.level = v, d, level

    def __repr__(self):
        return f"Dual({self.v!r}, {self.d!r}, level={self.level})"

    def _split(self, o):
        """``(v, d)`` of ``o`` at this level, or None when ``o`` must take the operation
        (a jet, or a dual of a higher level)."""
        if isinstance(o, Jet) or (isinstance(o, Dual) and o.level > self.level):
            return None
        if isinstance(o, Dual) and o.level == self.level:
            return o.v, o.d
        return o, 0.0

    def __add__(self, o):
        s = self._split(o)
        if s is None:
            return _higher(o, "__radd__", self)
        return Dual(self.v + s[0], _plus(self.d, s[1]), self.level)

    __radd__ = __add__

    def __neg__(self):
        return Dual(-self.v, _minus(0.0, self.d), self.level)

    def __pos__(self):
        return self

    def __sub__(self, o):
        s = self._split(o)
        if s is None:
            return _higher(o, "__rsub__", self)
        return Dual(self.v - s[0], _minus(self.d, s[1]), self.level)

    def __rsub__(self, o):
        s = self._split(o)
        if s is None:
            return _higher(o, "__sub__", self)
        return Dual(s[0] - self.v, _minus(s[1], self.d), self.level)

    def __mul__(self, o):
        s = self._split(o)
        if s is None:
            return _higher(o, "__rmul__", self)
        if o is self:
            return self.square()
        return Dual(self.v * s[0], _plus(_times(self.d, s[0]), _times(self.v, s[1])), self.level)

    __rmul__ = __mul__

    def square(self) -> "Dual":
        """``x^2`` with the value squared as one operation (an interval square is never
        negative, a product of an interval with itself may be)."""
        return Dual(_square(self.v), _times(2.0 * self.v, self.d), self.level)

    def reciprocal(self) -> "Dual":
        r = 1.0 / self.v
        return Dual(r, _times(_minus(0.0, self.d), _square(r)), self.level)

    def __truediv__(self, o):
        s = self._split(o)
        if s is None:
            return _higher(o, "__rtruediv__", self)
        if isinstance(o, Dual):
            return self * o.reciprocal()
        return Dual(self.v / o, 0.0 if _zero(self.d) else self.d / o, self.level)

    def __rtruediv__(self, o):
        s = self._split(o)
        if s is None:
            return _higher(o, "__truediv__", self)
        return s[0] * self.reciprocal()

    __pow__ = integer_power

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if method != "__call__" or kwargs or any(isinstance(x, Jet) for x in inputs):
            return NotImplemented
        # numpy calls this once per type, so the dual of the highest level among the
        # inputs is handled here whichever operand this is.
        level = max(x.level for x in inputs if isinstance(x, Dual))
        rule = _UFUNCS.get(ufunc)
        if rule is None:
            return NotImplemented
        return rule(*(x if isinstance(x, Dual) and x.level == level else Dual(x, 0.0, level)
                      for x in inputs))


def _higher(o, reflected: str, self: Dual):
    """The operation handed to ``o`` when ``o`` must take it (:meth:`Dual._split` said so).

    A jet takes it through Python's reflected operator (another type). A dual of a higher
    level is the same type, for which Python never tries the reflected operator: it is
    called here, or the operation would fail whenever the lower level is on the left."""
    if isinstance(o, Dual):
        return getattr(o, reflected)(self)
    return NotImplemented


def innermost(x):
    """The value inside duals of duals (an interval, for duals of intervals)."""
    while isinstance(x, Dual):
        x = x.v
    return x


def _square(x):
    return x.square() if hasattr(x, "square") else x * x


def _zero(x) -> bool:
    """A structural zero: the derivative part of a number that does not depend on the
    direction (a Python 0, never a computed interval or array). Its products are exactly 0
    and its sums the other term, whatever the other factor encloses, so they are skipped:
    most derivative parts of the carrier's chains are such zeros, and multiplying intervals
    by them was about half of all products."""
    return type(x) in (float, int) and x == 0


def _times(a, b):
    return 0.0 if _zero(a) or _zero(b) else a * b


def _plus(a, b):
    return b if _zero(a) else a if _zero(b) else a + b


def _minus(a, b):
    return a if _zero(b) else -b if _zero(a) else a - b


def _sin(x: Dual) -> Dual:
    return Dual(np.sin(x.v), 0.0 if _zero(x.d) else np.cos(x.v) * x.d, x.level)


def _cos(x: Dual) -> Dual:
    return Dual(np.cos(x.v), 0.0 if _zero(x.d) else -np.sin(x.v) * x.d, x.level)


def _sqrt(x: Dual) -> Dual:
    r = np.sqrt(x.v)
    return Dual(r, 0.0 if _zero(x.d) else x.d / (2.0 * r), x.level)


def _arctan2(y: Dual, x: Dual) -> Dual:
    top = _minus(_times(x.v, y.d), _times(y.v, x.d))
    return Dual(np.arctan2(y.v, x.v), 0.0 if _zero(top) else top / (_square(x.v) + _square(y.v)),
                x.level)


_UFUNCS = {
    np.sin: _sin,
    np.cos: _cos,
    np.sqrt: _sqrt,
    np.arctan2: _arctan2,
    **ARITHMETIC,
    np.square: Dual.square,
}
