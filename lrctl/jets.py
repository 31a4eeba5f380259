"""Second-order Taylor jets: exact first and second time derivatives along a trajectory.

A :class:`Jet` carries ``(value, d/dt, d^2/dt^2)`` of a scalar signal. Arithmetic and the
ufuncs the model and the control laws use (``np.sin``, ``np.cos``, ``np.sqrt``,
``np.arctan2``) propagate them by the chain rule, so running the pure-Python original of a
compiled kernel (``kernel.py_func``) on jets differentiates it exactly, to rounding, with
no symbolic algebra and no finite differences.
"""

from __future__ import annotations

import numpy as np

from .operators import ARITHMETIC


class Jet:
    """``(v, d1, d2)``: a value with its first and second time derivatives."""

    __slots__ = ("v", "d1", "d2")
    __array_priority__ = 100

    def __init__(self, v, d1=0.0, d2=0.0):
        # Scalars or equally shaped arrays (many samples at once).
        self.v, self.d1, self.d2 = v, d1, d2

    def __repr__(self):
        return f"Jet({self.v!r}, {self.d1!r}, {self.d2!r})"

    @staticmethod
    def lift(x) -> "Jet":
        return x if isinstance(x, Jet) else Jet(x)

    def __add__(self, o):
        o = Jet.lift(o)
        return Jet(self.v + o.v, self.d1 + o.d1, self.d2 + o.d2)

    __radd__ = __add__

    def __neg__(self):
        return Jet(-self.v, -self.d1, -self.d2)

    def __sub__(self, o):
        return self + (-Jet.lift(o))

    def __rsub__(self, o):
        return Jet.lift(o) - self

    def __mul__(self, o):
        o = Jet.lift(o)
        return Jet(
            self.v * o.v,
            self.d1 * o.v + self.v * o.d1,
            self.d2 * o.v + 2.0 * self.d1 * o.d1 + self.v * o.d2,
        )

    __rmul__ = __mul__

    def reciprocal(self) -> "Jet":
        r = 1.0 / self.v
        return Jet(r, -self.d1 * r * r, 2.0 * self.d1**2 * r**3 - self.d2 * r * r)

    def __truediv__(self, o):
        return self * Jet.lift(o).reciprocal()

    def __rtruediv__(self, o):
        return Jet.lift(o) * self.reciprocal()

    def __pow__(self, n):
        if n != 2:
            raise ValueError("only squares are supported")
        return self * self

    def __array_ufunc__(self, ufunc, method, *inputs, **kwargs):
        if method != "__call__" or kwargs:
            return NotImplemented
        rule = _UFUNCS.get(ufunc)
        if rule is None:
            return NotImplemented
        return rule(*(Jet.lift(x) for x in inputs))


def _sin(x: Jet) -> Jet:
    s, c = np.sin(x.v), np.cos(x.v)
    return Jet(s, c * x.d1, c * x.d2 - s * x.d1**2)


def _cos(x: Jet) -> Jet:
    s, c = np.sin(x.v), np.cos(x.v)
    return Jet(c, -s * x.d1, -s * x.d2 - c * x.d1**2)


def _sqrt(x: Jet) -> Jet:
    r = np.sqrt(x.v)
    return Jet(r, x.d1 / (2 * r), x.d2 / (2 * r) - x.d1**2 / (4 * r**3))


def _arctan2(y: Jet, x: Jet) -> Jet:
    r2 = x.v**2 + y.v**2
    num = x.v * y.d1 - y.v * x.d1
    num_d = x.v * y.d2 - y.v * x.d2
    r2_d = 2.0 * (x.v * x.d1 + y.v * y.d1)
    return Jet(np.arctan2(y.v, x.v), num / r2, (num_d * r2 - num * r2_d) / r2**2)


_UFUNCS = {
    np.sin: _sin,
    np.cos: _cos,
    np.sqrt: _sqrt,
    np.arctan2: _arctan2,
    **ARITHMETIC,
}
