"""The bounded LMI at the scenario's own eps, decided apart from the search's precision.

The search over eps (:class:`~.bounded_lmi.BoundedSearch`) ends with a bracket ``[lo, hi]``
of relative width ``tol``: ``lo`` certified, ``hi`` not. An eps strictly inside it is
neither; the check "eps <= eps*" would then depend on where the search stopped (on the
default scenario an intermediate search gave 0.9996e-2 for a true value above 1.004e-2, and
flipped the check of eps = 0.01). :func:`configured_solve` solves that eps directly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["ConfiguredSolve", "configured_solve"]


@dataclass(frozen=True)
class ConfiguredSolve:
    """The bounded LMI solved at one given eps (the scenario's), outside the search.

    A search over eps ends with a bracket ``[lo, hi]`` (``lo`` certified, ``hi`` not) of
    relative width ``tol``; a configured eps inside it would be called "not certified" by
    the search's precision alone. It is then solved directly (the full search over the rate
    alpha at that eps), and certified there it is the certificate's ``eps_star`` (a
    certificate at ``eps_bar = eps`` covers ``(0, eps]``).

    Attributes
    ----------
    eps : float
        The eps asked about.
    solved : bool
        True when it lay strictly inside the final bracket and was solved; False when the
        search decided it already (``eps <= lo``: certified; ``eps >= hi`` or nothing
        certified: not).
    certified : bool
    rho : float or None
        ``max(V(0), gamma_w / alpha) / c_max`` of the best rate at ``eps`` (certified when
        < 1; infinite when no rate has a re-checked answer); None when not solved.
    rate : float or None
        That best rate alpha; None when not solved.
    bracket : tuple of (float or None, float or None)
        The search's final ``(lo, hi)`` before the solve (``hi`` None when no candidate
        failed).
    note : str
    """

    eps: float
    solved: bool
    certified: bool
    rho: float | None
    rate: float | None
    bracket: tuple
    note: str


def configured_solve(search, lo: float | None, hi: float | None) -> ConfiguredSolve | None:
    """The direct solve at ``search.eps_check`` after the search over eps
    (a :class:`~.bounded_lmi.BoundedSearch`) ended with ``(lo, hi)`` (``lo`` None:
    nothing certified; ``hi`` None: no candidate failed); None without ``eps_check``.

    Solved (:meth:`~.bounded_lmi.BoundedSearch.attempt`: the local search over alpha from
    the neighbours' rates, else the global one) only when ``lo < eps_check < hi``: at or below ``lo`` the
    search's certificate covers it, at or above ``hi`` a candidate at most as large
    failed (the certified set is an interval). Certified, ``search.best`` is the
    certificate at ``eps_check``.
    """
    eps = search.eps_check
    if eps is None:
        return None
    bracket = (lo, hi)
    if lo is None:
        return ConfiguredSolve(eps, False, False, None, None, bracket,
                               "not solved: the search certified no eps")
    if eps <= lo:
        return ConfiguredSolve(eps, False, True, None, None, bracket,
                               f"not solved: eps <= the certified {lo:.6g}")
    if eps > search.eps_hi:
        return ConfiguredSolve(eps, False, False, None, None, bracket,
                               f"not solved: eps > the largest candidate {search.eps_hi:.6g}")
    if hi is not None and eps >= hi:
        return ConfiguredSolve(eps, False, False, None, None, bracket,
                               f"not solved: eps >= the failed candidate {hi:.6g}")
    certified = bool(search.attempt(eps))
    rate = math.exp(search.ridge[math.log(eps)]) if math.log(eps) in search.ridge else None
    verdict = "certified" if certified else "not certified"
    return ConfiguredSolve(
        eps, True, certified, search.last_rho, rate, bracket,
        f"solved directly inside the search's bracket [{lo:.6g}, "
        f"{'-' if hi is None else f'{hi:.6g}'}]: {verdict}, "
        f"max(V(0), gamma_w/alpha)/c_max = {search.last_rho:.4g}")
