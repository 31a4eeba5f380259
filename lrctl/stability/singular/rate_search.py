"""The search over the rate alpha of the bounded LMI at one candidate eps.

The LMI is bilinear in alpha (``alpha P``), so alpha is searched outside it: each rate is
one solve, re-checked by eigenvalues, whose answer is the level ratio
``rho = max(V(0), gamma_w / alpha) / c_max`` (certified when ``rho < 1``). Each solve costs
about 0.2 s on the plant, so the search is local where it can be: from the rate predicted
by the neighbouring candidates, :meth:`RateSearch.around` brackets the minimum of
``ln rho`` in ``ln alpha`` and refines it by parabolas until the predicted gain is below
:data:`RHO_TOL` (about four solves). Without a prediction, or when it finds no finite
``rho``, the search is global (:meth:`RateSearch.global_`: a log grid, then a bounded Brent
minimization), so that "not certified at this eps" does not depend on where the grid
points fall.
"""

from __future__ import annotations

import math

import numpy as np

#: The global search over log(alpha): grid points over the searched decades, then a bounded
#: Brent minimization between the neighbours of the best one, to about RATE_TOL (in
#: ln alpha). rho is smooth in ln alpha and its minimum lies where the feasible rates end
#: or inside them; measured on the default scenario, a rate off by 0.1 in ln alpha raises
#: the minimum of ln rho by about 0.01, and near eps* ln rho grows like 6 ln eps, so eps*
#: moves by about 0.2 %, well under the outer search's 1 %.
RATE_GRID_POINTS = 6
RATE_TOL = 0.2
#: First step (in ln alpha) of :meth:`RateSearch.around` on each side of the predicted
#: rate; it grows by the golden ratio while ``rho`` keeps decreasing. On the default the
#: minimum of ln rho has a curvature of about 2-7 in ln alpha, so 0.3 to each side
#: brackets it with a rise of about 0.1-0.3, large against the solver's noise (~0.003).
RATE_STEP = 0.3
#: :meth:`RateSearch.around` stops when the parabola through the bracket predicts less than
#: this gain in ``ln rho``: near eps* ln rho grows like 2-7 ln eps, so eps* is then within
#: about 0.25 % of the exact minimum's (the outer search's tolerance is 1 %).
RHO_TOL = 0.005
#: Statuses of a rate that is proven infeasible (by the solver, or skipped because a smaller
#: rate at a smaller eps was): every larger rate is too, since ``alpha P`` only adds to
#: the semidefinite part.
INFEASIBLE = ("infeasible", "infeasible_inaccurate", "skipped")
#: ``ln rho`` charged to a rate without a re-checked answer inside a minimization.
_INFEASIBLE_COST = 50.0
_GOLDEN = 1.618
#: At most this many rates of :meth:`RateSearch.around` after the first three.
_LOCAL_STEPS = 12
#: A bracketed minimum whose parabola predicts ``ln rho`` above this (rho > 1.05) is not
#: refined: it cannot certify, and the outer search only needs its rough size.
_CLEAR = 0.05


def rate_bounds(A_x: np.ndarray, decades: float) -> tuple[float, float]:
    """``(lo, hi)`` of the searched ``log alpha``: ``hi`` just below
    ``log alpha_max``, ``alpha_max = 2 min(-Re eig(A_x))`` (the x block of ``M <= 0`` needs
    ``A_x + alpha/2 I`` Hurwitz), ``lo`` ``decades`` below it."""
    alpha_max = 2.0 * float(np.min(-np.linalg.eigvals(A_x).real))
    hi = math.log(alpha_max * (1.0 - 1e-3))
    return hi - decades * math.log(10.0), hi


class _Certified(Exception):
    """Stops a minimization at the first re-checked rate with ``rho < 1``."""


class RateSearch:
    """The search over ``log(alpha)`` at one candidate eps.

    ``solve(log_alpha) -> (rho, record)`` poses and re-checks the LMI at that rate; ``rho``
    is ``max(V(0), gamma_w / alpha) / c_max`` of the re-checked answer (infinite when there
    is none), certified when ``rho < 1``; ``record[0]`` is the solver's status. Each rate is
    solved once (:attr:`tried`). Any point it keeps is a re-checked certificate, and a rate
    it misses only lowers eps*.

    Parameters
    ----------
    solve : callable
    lo, hi : float
        The bounds on ``log(alpha)``; every rate asked for is clamped to them.
    """

    def __init__(self, solve, lo: float, hi: float):
        self._solve = solve
        self.lo, self.hi = lo, hi
        self.tried: dict = {}

    def _clamp(self, log_alpha: float) -> float:
        return min(max(log_alpha, self.lo), self.hi)

    def rho(self, log_alpha: float) -> float:
        log_alpha = self._clamp(log_alpha)
        if log_alpha not in self.tried:
            self.tried[log_alpha] = self._solve(log_alpha)
        return self.tried[log_alpha][0]

    def proven_infeasible(self, log_alpha: float) -> bool:
        """Whether the rate (solved already) is proven infeasible, see :data:`INFEASIBLE`."""
        return self.tried[self._clamp(log_alpha)][1][0] in INFEASIBLE

    def minimize(self, a: float, b: float, tol: float = RATE_TOL) -> bool:
        """The smallest ``rho`` on ``[a, b]`` (in ``ln alpha``) by bounded Brent
        (:func:`scipy.optimize.minimize_scalar`) to ``tol``; True at the first ``rho < 1``.

        ``ln rho`` is minimized (an infinite ``rho`` counts as a large finite value, so that
        an interval of infeasible rates is a plateau that Brent's golden steps leave).
        """
        from scipy.optimize import minimize_scalar

        a, b = max(a, self.lo), min(b, self.hi)
        if not b > a:
            return self.rho(a) < 1.0

        def cost(s):
            value = self.rho(s)
            if value < 1.0:
                raise _Certified
            return math.log(value) if math.isfinite(value) else _INFEASIBLE_COST

        try:
            minimize_scalar(cost, bounds=(a, b), method="bounded", options={"xatol": tol})
        except _Certified:
            return True
        return False

    def global_(self, points: int = RATE_GRID_POINTS, tol: float = RATE_TOL) -> bool:
        """A global search: a log grid of ``points`` rates over ``[lo, hi]``, then
        :meth:`minimize` between the grid neighbours of the best grid point; stopped at the
        first ``rho < 1``.

        The grid is scanned downwards. The semidefinite part of the LMI only gets harder as
        alpha grows (``alpha P`` is added to ``M``), so the feasible rates are an interval
        ``(0, alpha_crit)``: the scan passes the infeasible top, then follows ``rho`` down
        while it decreases and stops when it grows again (the level ``gamma_w / alpha``
        only grows as alpha shrinks). When the two top rates are proven infeasible the
        bottom is solved next: proven infeasible too, every rate is, and the search ends
        there (not after the top alone: a feasible bottom would certify with its poor rate,
        which the next candidates start from). The
        refinement always runs to ``tol``, whatever ``rho`` the grid found, so that the
        answer "not certified at this eps" does not depend on where the grid points fall.
        """
        grid = np.linspace(self.lo, self.hi, points)[::-1]
        values = []
        for i, g in enumerate(grid):
            values.append(self.rho(g))
            if values[-1] < 1.0:
                return True
            if i == 1 and self.proven_infeasible(grid[0]) and self.proven_infeasible(g) \
                    and points > 3:
                if self.rho(grid[-1]) < 1.0:
                    return True
                if self.proven_infeasible(grid[-1]):
                    return False
            finite = [v for v in values if math.isfinite(v)]
            if len(finite) >= 2 and finite[-1] > finite[-2]:
                break
        finite = [i for i, v in enumerate(values) if math.isfinite(v)]
        if not finite:
            # No point re-checked at any rate down to 1e-7 alpha_max: the semidefinite part
            # is infeasible there, hence at every larger rate too.
            return False
        best = min(finite, key=lambda i: values[i])
        a, b = grid[min(best + 1, points - 1)], grid[max(best - 1, 0)]
        return self.minimize(a, b, tol)

    def around(self, centre: float, step: float = RATE_STEP, tol: float = RHO_TOL,
               side: float = 1.0) -> bool | None:
        """A local search from a predicted rate: True at the first ``rho < 1``, False when
        a minimum of ``rho`` (>= 1) is bracketed and refined (or no rate has an answer),
        None when the predicted rate has no answer without a proof of infeasibility but
        the bottom of the range has one (the caller then searches globally).

        ``centre``, ``centre + side step`` and, unless that was lower, ``centre - side step``
        first (``side``: where the last candidate's best rate lay from its prediction, which
        saves a solve when a step that way certifies), then one rate at a time
        (:meth:`_next_rate`): parabolas in ``ln rho`` through the best rate and its
        neighbours, golden steps downhill while the minimum is not bracketed, bisection of
        the edge of the feasible rates when the best rate lies next to it, until the gain a
        parabola predicts is below ``tol`` or its minimum is clearly above 1
        (:data:`_CLEAR`). When the predicted rate has no answer, the bottom of the range
        is solved: no answer there either, and no rate is certified (proven when both are
        proven infeasible, since ``alpha P`` only adds to the semidefinite part; a solver
        failure at both only lowers eps*, as every rate the search misses does); an answer
        there, and a predicted rate proven infeasible sends the search down by growing
        steps.
        """
        def cost(s):
            value = self.rho(s)
            if value < 1.0:
                raise _Certified
            return math.log(value) if math.isfinite(value) else math.inf

        try:
            c = self._clamp(centre)
            if not math.isfinite(cost(c)):
                if not math.isfinite(cost(self.lo)):
                    return False
                if not self.proven_infeasible(c):
                    return None
                c = self._walk_down(c, step, cost)
            if cost(c + math.copysign(step, side)) >= cost(c):
                cost(c - math.copysign(step, side))   # else downhill is known already
            for _ in range(_LOCAL_STEPS):
                s = self._next_rate(step, tol)
                if s is None:
                    break
                cost(s)
        except _Certified:
            return True
        return False

    def _walk_down(self, c: float, step: float, cost) -> float:
        """From a rate proven infeasible (with an answer at ``lo``), the first rate below
        it with an answer, by steps growing by the golden ratio."""
        while True:
            step *= _GOLDEN
            c = max(c - step, self.lo)
            if math.isfinite(cost(c)):
                return c

    def _next_rate(self, step: float, tol: float) -> float | None:
        """The next rate of :meth:`around`, or None when it is done."""
        finite = sorted((s, math.log(v[0])) for s, v in self.tried.items()
                        if math.isfinite(v[0]))
        i = min(range(len(finite)), key=lambda k: finite[k][1])
        best, f_best = finite[i]
        above = [s for s in self.tried if s > best]
        edge = min(above) if above else None
        if edge is not None and not math.isfinite(self.tried[edge][0]):
            # rho may fall up to the edge of the feasible rates: bisect it until what the
            # slope below the best rate could still gain there is below tol.
            slope = (f_best - finite[i - 1][1]) / (best - finite[i - 1][0]) if i > 0 else 0.0
            gap = edge - best
            return 0.5 * (best + edge) if gap * abs(slope) > tol or gap > RATE_TOL else None
        if 0 < i < len(finite) - 1:
            points = finite[i - 1:i + 2]
        elif len(finite) >= 3:
            points = finite[:3] if i == 0 else finite[-3:]
        else:
            points = None
        vertex = _parabola(points) if points else None
        if 0 < i < len(finite) - 1:               # bracketed
            if vertex is None:
                return None
            s, gain = vertex
            if gain < tol or f_best - gain > _CLEAR:
                return None
        else:                                     # downhill towards a bound
            if best in (self.lo, self.hi):
                return None
            other = finite[1][0] if i == 0 else finite[-2][0]
            spacing = abs(best - other)
            far = best + math.copysign(_GOLDEN * max(spacing, step), best - other)
            # The parabola's vertex, up to the golden step beyond the best rate; or between
            # it and its neighbour (the minimum of two nearly equal ends), but only while
            # that neighbour is a full step away, so that a vertex that misleads there is
            # followed by a step outwards instead of ever shorter ones.
            near = 0.5 * (best + other) if spacing >= step * (1.0 - 1e-9) else best
            s = far if vertex is None else min(max(vertex[0], min(far, near)), max(far, near))
            s = self._clamp(s)
        if min(abs(s - t) for t in self.tried) < 0.01:
            return None
        return s

    def best(self):
        """``(log_alpha, rho, record)`` of the smallest ``rho`` tried."""
        key = min(self.tried, key=lambda k: self.tried[k][0])
        return key, *self.tried[key]


def _parabola(points):
    """``(vertex, gain)`` of the parabola through three ``(s, f)`` points (``gain`` = the
    drop it predicts below the smallest ``f``), or None when it is not convex."""
    xs, fs = zip(*points)
    f_min = min(fs)
    s0 = xs[fs.index(f_min)]
    a, b, _ = np.polyfit([x - s0 for x in xs], fs, 2)
    if not a > 0.0:
        return None
    return s0 - b / (2.0 * a), b * b / (4.0 * a)
