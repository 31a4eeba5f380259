"""The residual of the carrier jerk's linear part, bounded by interval arithmetic.

The comparison system keeps the linear part ``h0 beta~`` of the carrier command's jerk
exactly (:mod:`lrctl.stability.singular.exact`) and bounds only the residual
``r = beta^c'''(t, e, beta~) - beta^c'''(t, e, 0) - h0 beta~``. With the error coordinates of
:class:`~lrctl.intervals.carrier.CarrierSpace` (``beta~ = R_b w_b``, ``|w_b| = |zeta_beta|``)
and ``g(t, w_e, w_b) = d beta^c''' / d w_b``, the mean value theorem along the segment from
``w_b = 0`` gives ::

    r = int_0^1 (g(t, w_e, s w_b) - h0 R_b) ds  w_b,
    |r| <= sup_Omega |g - h0 R_b| |zeta_beta|

(``s w_b`` stays in the unit ball). :func:`jerk_residual_bound` encloses that supremum over
every time box and the whole of both balls, each partial of ``g`` by its mean-value form
(:meth:`~lrctl.intervals.carrier.CarrierSpace.jerk_gradient`: second derivatives by nested
duals, the same enclosures as the sector gain ``sup |g|`` of
:func:`~lrctl.intervals.bounds.carrier_bounds`), shifted by the constant ``h0 R_b`` before
the norm. ``g`` varies little over the domain and ``h0 R_b`` cancels most of it; the natural
enclosures of the partials are some 6 % of ``|g|`` wide and hid that cancellation (on
certifiable.toml 0.0168 with them, 4.5e-4 with the mean-value form, one pass over the same
boxes). Nothing is sampled; the branch and bound's lower value is attained at a point of
the domain.
"""

from __future__ import annotations

import numpy as np

from ..scenario import Scenario
from .branch_and_bound import Maximum, maximize
from .carrier import CARRIER_BALLS, CarrierSpace

__all__ = ["jerk_residual_bound"]


def jerk_residual_bound(scenario: Scenario, P_e, c_e: float, P_beta, c_beta: float, h0, *,
                        max_evaluations: int, rtol: float) -> Maximum:
    """``sup |d beta^c''' / d w_b - h0 R_b|`` over ``(t, w_e, w_b)`` (module docstring).

    Parameters
    ----------
    scenario : Scenario
    P_e, c_e, P_beta, c_beta
        ``Omega_e = {e^T P_e e <= c_e}``, ``Omega_beta = {beta~^T P_beta beta~ <= c_beta}``.
    h0 : array_like (2,)
        The linear part's gradient in ``beta~``.
    max_evaluations : int
        Boxes of the branch and bound.
    rtol : float

    Returns
    -------
    Maximum
        ``upper`` bounds ``|r| / |zeta_beta|`` on Omega (infinite where ``beta^c`` may touch
        atan2's branch cut).
    """
    space = CarrierSpace(scenario, P_e, c_e, P_beta, c_beta)
    shift = np.asarray(h0, dtype=float) @ space.R_b   # d (h0 beta~) / d w_b

    def residual(x):
        return space.jerk_gradient(x, CARRIER_BALLS[1], shift)

    return maximize(residual, space.lo, space.hi, feasible=space.feasible, project=space.project,
                    scale=space.scale(), rtol=rtol, max_evaluations=max_evaluations)
