"""The arithmetic shared by lrctl's number types that wrap numbers.

:class:`lrctl.jets.Jet` (time derivatives), :class:`lrctl.intervals.Dual` (directional
derivatives) and :class:`lrctl.intervals.Interval` (enclosures) each implement the numpy
ufunc protocol, so that the scalar kernels run on them unchanged. For the arithmetic ufuncs
the rule is the same for every type: call the operator, which the type defines.
:data:`ARITHMETIC` is that part of their ufunc tables; :func:`integer_power` is their
``**`` by repeated squaring.
"""

from __future__ import annotations

import operator

import numpy as np

#: The arithmetic ufuncs and the operators they stand for.
ARITHMETIC = {
    np.add: operator.add,
    np.subtract: operator.sub,
    np.multiply: operator.mul,
    np.true_divide: operator.truediv,
    np.negative: operator.neg,
}


def integer_power(x, n):
    """``x ** n`` for an integer ``n >= 1``, by repeated squaring.

    Even powers use ``x.square()``, so a type whose square is tighter than a product of a
    value with itself (an interval's square is never negative) keeps that.

    Raises
    ------
    ValueError
        For ``n`` not a positive integer.
    """
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise ValueError(f"{type(x).__name__} supports positive integer powers only")
    if n == 1:
        return x
    if n % 2 == 0:
        return integer_power(x, n // 2).square()
    return x * integer_power(x, n - 1)
