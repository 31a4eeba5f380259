"""Bisection on a logarithmic scale: the one search behind every eps* and delta_max.

Each bound lrctl computes (Khalil's and the LMI eps*, delta_max of the fixed point, the
exact eps* of the validation case, the empirical eps*) is the boundary of a set that is an
interval ``(0, x*]``, found by a predicate that is true below the boundary and false above
it. The quantities span many decades, so the midpoint is geometric, ``sqrt(lo hi)``.

When the predicate comes with a score that crosses zero at the boundary (the LMI's
``log rho``), :func:`log_illinois` uses it: a regula falsi in ``log x`` with the Illinois
modification, which keeps the bracket of the bisection and needs far fewer evaluations
when the score is smooth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

__all__ = ["Bracket", "log_bisect", "log_illinois"]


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


#: A regula falsi step is kept this far (as a share of the bracket, in log x) from its ends,
#: so that every step shrinks the bracket even when the score is badly scaled.
_SAFEGUARD = 0.1
#: Below this many tolerances of width the bracket's end game starts (see log_illinois).
_NARROW = 4.0


def log_illinois(score: Callable[[float], float], lo: float, hi: float, *, f_lo: float,
                 f_hi: float, rtol: float, max_steps: int | None = None) -> Bracket:
    """Shrink ``[lo, hi]`` around the zero of a score by Illinois steps in ``log x``.

    ``score(x) < 0`` accepts ``x`` (the boundary is where it crosses zero); the bracket is
    that of :func:`log_bisect` (``lo`` accepted, ``hi`` rejected), so the answer is as exact
    as a bisection's whatever the score does, and only the number of steps depends on how
    smooth it is. The next point is the zero of the line through ``(log lo, f_lo)`` and
    ``(log hi, f_hi)`` (the Illinois variant halves the value of an end that was kept twice,
    which stops the one-sided creep of a plain regula falsi), kept :data:`_SAFEGUARD` of the
    bracket from its ends; a geometric midpoint when an end's score is not finite. Once the
    bracket is within :data:`_NARROW` tolerances ``ln(1 + rtol)``, the steps are placed for
    the end: a tenth of a tolerance below the interpolated zero (so that the accepted end
    comes to lie just under it), or, when the zero is interpolated within a fifth of a
    tolerance of an end, one tolerance from that end, which closes the bracket if the
    interpolation was right (a regula falsi would creep there by tenths of the bracket,
    and a bisection would leave the accepted end anywhere in the last bracket).

    Parameters
    ----------
    score : callable
        ``score(x) -> float`` (``+inf`` allowed for a rejected point); not evaluated at
        ``lo`` or ``hi``.
    lo, hi : float
        ``0 < lo < hi``.
    f_lo, f_hi : float
        Their scores: ``f_lo < 0 <= f_hi``.
    rtol, max_steps
        As in :func:`log_bisect`.

    Returns
    -------
    Bracket

    Examples
    --------
    >>> b = log_illinois(lambda x: x**3 - 8.0, 1.0, 8.0, f_lo=-7.0, f_hi=504.0, rtol=1e-6)
    >>> b.lo <= 2.0 < b.hi and b.converged and b.steps < 15
    True
    """
    if not (0.0 < lo < hi and rtol > 0.0):
        raise ValueError(f"need 0 < lo < hi and rtol > 0, got lo={lo}, hi={hi}, rtol={rtol}")
    if not (f_lo < 0.0 <= f_hi):
        raise ValueError(f"need f_lo < 0 <= f_hi, got {f_lo}, {f_hi}")
    steps, kept = 0, None
    # Just under the tolerance, so that a bracket closed by one such step passes the test.
    close = 0.999 * math.log1p(rtol)
    while hi / lo > 1.0 + rtol and (max_steps is None or steps < max_steps):
        a, b = math.log(lo), math.log(hi)
        share = f_lo / (f_lo - f_hi) if math.isfinite(f_hi) else 0.5
        guess, width = a + share * (b - a), b - a
        if width > _NARROW * close or not math.isfinite(f_hi):
            guess = min(max(guess, a + _SAFEGUARD * width), b - _SAFEGUARD * width)
        elif guess - a < 0.2 * close:
            guess = a + close               # the zero just above lo: close the bracket up
        elif b - guess < 0.2 * close:
            guess = b - close               # just below hi: close it down
        else:
            guess -= 0.1 * close            # just below the zero, so lo ends close under it
        mid = math.exp(min(max(guess, a + 0.05 * close), b - 0.05 * close))
        steps += 1
        f = score(mid)
        if f < 0.0:
            lo, f_lo = mid, f
            if kept == "hi":
                f_hi *= 0.5
            kept = "hi"
        else:
            hi, f_hi = mid, f
            if kept == "lo":
                f_lo *= 0.5
            kept = "lo"
    return Bracket(lo=lo, hi=hi, steps=steps, converged=hi / lo <= 1.0 + rtol)
