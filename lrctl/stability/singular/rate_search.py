"""The search over the rate alpha of the bounded LMI at one candidate eps.

The LMI is bilinear in alpha (``alpha P``), so alpha is searched outside it: each rate is
one solve, re-checked by eigenvalues, whose answer is the level ratio
``rho = max(V(0), gamma_w / alpha) / c_max`` (certified when ``rho < 1``). The search is
global (a log grid) and then refined by a bounded Brent minimization of ``ln rho`` to a
fixed width, so that "not certified at this eps" does not depend on where the grid points
fall.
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
#: Half-width (in ln alpha) of the window around the best rate of the last candidate eps
#: that :meth:`RateSearch.global_` refines first (the best rate moves slowly with eps).
RATE_WINDOW = 0.5
#: ``ln rho`` charged to a rate without a re-checked answer inside a minimization.
_INFEASIBLE_COST = 50.0


class _Certified(Exception):
    """Stops a minimization at the first re-checked rate with ``rho < 1``."""


class RateSearch:
    """The search over ``log(alpha)`` at one candidate eps.

    ``solve(log_alpha) -> (rho, record)`` poses and re-checks the LMI at that rate; ``rho``
    is ``max(V(0), gamma_w / alpha) / c_max`` of the re-checked answer (infinite when there
    is none), certified when ``rho < 1``. Each rate is solved once (:attr:`tried`). Any
    point it keeps is a re-checked certificate, and a rate it misses only lowers eps*.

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

    def rho(self, log_alpha: float) -> float:
        log_alpha = min(max(log_alpha, self.lo), self.hi)
        if log_alpha not in self.tried:
            self.tried[log_alpha] = self._solve(log_alpha)
        return self.tried[log_alpha][0]

    def any_certifies(self, starts) -> bool:
        """True at the first of ``starts`` with ``rho < 1``."""
        return any(self.rho(s) < 1.0 for s in starts)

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

    def global_(self, points: int = RATE_GRID_POINTS, tol: float = RATE_TOL,
                centre: float | None = None) -> bool:
        """A global search: a log grid of ``points`` rates over ``[lo, hi]``, then
        :meth:`minimize` between the grid neighbours of the best grid point; stopped at the
        first ``rho < 1``.

        The grid is scanned downwards. The semidefinite part of the LMI only gets harder as
        alpha grows (``alpha P`` is added to ``M``), so the feasible rates are an interval
        ``(0, alpha_crit)``: the scan passes the infeasible top, then follows ``rho`` down
        while it decreases and stops when it grows again (the level ``gamma_w / alpha``
        only grows as alpha shrinks). The refinement always runs to ``tol``, whatever
        ``rho`` the grid found, so that the answer "not certified at this eps" does not
        depend on where the grid points fall. ``centre`` (the best rate at a neighbouring
        eps) only saves solves: when it lies in the best grid cell, the window of
        half-width :data:`RATE_WINDOW` around it is searched first, and the whole cell only
        if the minimum lies on that window's edge.
        """
        grid = np.linspace(self.lo, self.hi, points)[::-1]
        values = []
        for g in grid:
            values.append(self.rho(g))
            if values[-1] < 1.0:
                return True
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
        if centre is not None and a + RATE_WINDOW < centre < b - RATE_WINDOW:
            answer = self.local(centre, tol=tol)
            if answer is not None:
                return answer
        return self.minimize(a, b, tol)

    def local(self, centre: float, width: float = RATE_WINDOW,
              tol: float = RATE_TOL) -> bool | None:
        """:meth:`minimize` on ``centre +- width``: True when it certifies, False when the
        window holds a minimum of ``rho`` (>= 1) inside it, None when the smallest ``rho``
        lies on the window's edge (the minimum is outside: search wider)."""
        if self.minimize(centre - width, centre + width, tol):
            return True
        inside = self.best()[0]
        return False if centre - width + 0.5 * tol < inside < centre + width - 0.5 * tol else None

    def best(self):
        """``(log_alpha, rho, record)`` of the smallest ``rho`` tried."""
        key = min(self.tried, key=lambda k: self.tried[k][0])
        return key, *self.tried[key]
