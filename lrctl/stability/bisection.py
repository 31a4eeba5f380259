"""Bisection on a logarithmic scale: the one search behind every eps* and delta_max.

Each bound lrctl computes (Khalil's and the LMI eps*, delta_max of the fixed point, the
exact eps* of the validation case, the empirical eps*) is the boundary of a set that is an
interval ``(0, x*]``, found by a predicate that is true below the boundary and false above
it. The quantities span many decades, so the midpoint is geometric, ``sqrt(lo hi)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

__all__ = ["Bracket", "log_bisect"]


@dataclass(frozen=True)
class Bracket:
    """The outcome of :func:`log_bisect`.

    Attributes
    ----------
    lo : float
        The largest accepted point.
    hi : float
        The smallest rejected point; the boundary lies in ``[lo, hi)``.
    steps : int
        Predicate evaluations made by the bisection.
    converged : bool
        ``hi / lo <= 1 + rtol`` (False when ``max_steps`` stopped it first).
    """

    lo: float
    hi: float
    steps: int
    converged: bool

    def __post_init__(self):
        if not 0.0 < self.lo <= self.hi:
            raise ValueError(f"need 0 < lo <= hi, got [{self.lo}, {self.hi}]")


def log_bisect(accept: Callable[[float], bool], lo: float, hi: float, *, rtol: float,
               max_steps: int | None = None) -> Bracket:
    """Shrink ``[lo, hi]`` around the boundary of ``accept`` by geometric midpoints.

    Parameters
    ----------
    accept : callable
        ``accept(x) -> bool``, true on ``(0, x*]`` and false above. It is *not* evaluated
        at ``lo`` or ``hi``: the caller has established ``accept(lo)`` and ``not
        accept(hi)`` (and usually keeps what the accepted probes computed).
    lo, hi : float
        ``0 < lo < hi``.
    rtol : float
        Stop when ``hi / lo <= 1 + rtol``.
    max_steps : int, optional
        At most this many evaluations (``<= 0``: none).

    Returns
    -------
    Bracket

    Examples
    --------
    >>> b = log_bisect(lambda x: x <= 2.0, 1.0, 8.0, rtol=1e-6)
    >>> abs(b.lo - 2.0) < 1e-5 and b.lo <= 2.0 < b.hi
    True
    """
    if not (0.0 < lo < hi and rtol > 0.0):
        raise ValueError(f"need 0 < lo < hi and rtol > 0, got lo={lo}, hi={hi}, rtol={rtol}")
    steps = 0
    while hi / lo > 1.0 + rtol and (max_steps is None or steps < max_steps):
        mid = math.sqrt(lo * hi)
        steps += 1
        if accept(mid):
            lo = mid
        else:
            hi = mid
    return Bracket(lo=lo, hi=hi, steps=steps, converged=hi / lo <= 1.0 + rtol)
