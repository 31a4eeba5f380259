"""Tight proven ``inf u1^c`` and ``sup u1^c`` for the command filter's couplings.

:func:`~lrctl.intervals.proven_bounds` proves ``inf u1^c > 0`` to the loose tolerance
:data:`~lrctl.intervals.bounds.FLOOR_RTOL` (the allocation (6) only needs it positive). The
command filter's couplings divide by it (the angle's Lipschitz constant ``1 / inf u1^c``, the
bound on ``d beta^c / d q2``, and the floor of :func:`~lrctl.intervals.command_rate_bound`),
so :mod:`lrctl.stability.carrier_constants` asks for a tighter one here: the same enclosure
(:func:`~lrctl.intervals.constants.thrust_floor`, the thrust's component along its
direction at each box centre, in its mean-value form) and the same branch and bound over
``[0, t_final] x Omega_e`` (``u1^c`` does not depend on beta), to :data:`FLOOR_TIGHT_RTOL`
with :data:`FLOOR_TIGHT_EVALUATIONS` boxes, cached as the other proven results are.

On the default scenario's domain: 5.419 N (converged, about 36 000 boxes, 1.8 s of CPU), where the
loose bound is 4.458 N and the lowest point found 5.683 N.

``sup u1^c`` likewise (:func:`thrust_sup_bound`): :func:`~lrctl.intervals.proven_bounds`
gives it a quarter of its budget and reports it only (the proof's ell of (14) comes from
the analytic :class:`~lrctl.stability.domain.ThrustBound`); the filter's couplings ``ell
|beta - beta^c|`` take the smaller of the two ells (:mod:`lrctl.stability.carrier_constants`).
Its enclosure is :func:`~lrctl.intervals.constants.thrust_enclosure`, the same as there. On
the default's domain, :data:`SUP_TIGHT_EVALUATIONS` boxes: 28.59 N (not converged; the
largest point found 25.65 N, 2.6 s of CPU), against 36.27 N at 3 000 boxes.
"""

from __future__ import annotations

import numpy as np

from ..scenario import Scenario
from .arithmetic import centred
from .bounds import cached_maximum
from .branch_and_bound import Maximum, maximize
from .cache import proof_inputs
from .constants import thrust_enclosure, thrust_floor
from .domain import COMMAND_BALL, CommandSpace, ProofDomain

__all__ = ["FLOOR_TIGHT_EVALUATIONS", "FLOOR_TIGHT_RTOL", "SUP_TIGHT_EVALUATIONS", "proven_thrust_floor",
           "proven_thrust_sup", "thrust_floor_bound", "thrust_sup_bound"]

#: Budget (boxes) and relative tolerance of :func:`thrust_floor_bound`.
FLOOR_TIGHT_EVALUATIONS = 48_000
FLOOR_TIGHT_RTOL = 0.05
#: Budget (boxes) of :func:`thrust_sup_bound` (to :data:`FLOOR_TIGHT_RTOL`).
SUP_TIGHT_EVALUATIONS = 48_000


def _space(scenario: Scenario, P_e, c_e: float, delta: float) -> CommandSpace:
    return CommandSpace(scenario, ProofDomain(np.asarray(P_e, dtype=float), float(c_e), float(delta)))


def _maximize(f, space: CommandSpace, **opts) -> Maximum:
    """``sup f`` over ``space`` by branch and bound, with its contraction and scaling."""
    return maximize(f, space.lo, space.hi, contract=space.contract, feasible=space.feasible,
                    project=space.project, collapsible=space.collapsible, scale=space.scale(), **opts)


def thrust_floor_bound(scenario: Scenario, P_e, c_e: float, delta: float, *,
                       max_evaluations: int = FLOOR_TIGHT_EVALUATIONS,
                       rtol: float = FLOOR_TIGHT_RTOL) -> Maximum:
    """``inf u1^c`` over ``[0, t_final] x Omega_e``, ``Omega_e = {e^T P_e e <= c_e}``, by branch
    and bound on ``-u1^c`` (module docstring).

    Returns
    -------
    Maximum
        Of ``-u1^c``: ``-upper`` is the proven floor [N], ``-lower`` the lowest ``u1^c`` found
        at a point of the domain.
    """
    space = _space(scenario, P_e, c_e, delta)
    return _maximize(lambda x: centred(lambda y: -thrust_floor(space, y), x, balls=(COMMAND_BALL,)),
                     space, rtol=rtol, max_evaluations=max_evaluations, beyond=0.0)


def thrust_sup_bound(scenario: Scenario, P_e, c_e: float, delta: float, *,
                     max_evaluations: int = SUP_TIGHT_EVALUATIONS,
                     rtol: float = FLOOR_TIGHT_RTOL) -> Maximum:
    """``sup u1^c`` over ``[0, t_final] x Omega_e`` by branch and bound (module docstring).

    Returns
    -------
    Maximum
        ``upper`` the proven bound [N], ``lower`` the largest ``u1^c`` found at a point.
    """
    space = _space(scenario, P_e, c_e, delta)
    return _maximize(lambda x: thrust_enclosure(space, x), space, rtol=rtol, max_evaluations=max_evaluations)


def _cached(kind: str, compute, scenario: Scenario, P_e, c_e: float, delta: float,
            max_evaluations: int, rtol: float, cache: bool) -> Maximum:
    inputs = dict(scenario=proof_inputs(scenario), P_e=np.asarray(P_e, dtype=float), c_e=float(c_e),
                  delta=float(delta), max_evaluations=int(max_evaluations), rtol=float(rtol))
    return cached_maximum(kind, compute, inputs, cache)


def proven_thrust_floor(scenario: Scenario, P_e, c_e: float, delta: float, *,
                        max_evaluations: int = FLOOR_TIGHT_EVALUATIONS, rtol: float = FLOOR_TIGHT_RTOL,
                        cache: bool = True) -> Maximum:
    """:func:`thrust_floor_bound` on the proof inputs of ``scenario``, cached (the key: every
    argument, and the code).

    Parameters
    ----------
    scenario, P_e, c_e, delta, max_evaluations, rtol
        As :func:`thrust_floor_bound`.
    cache : bool, optional
        False: compute it, and read and write nothing.

    Returns
    -------
    Maximum
    """
    return _cached("thrust-floor", thrust_floor_bound, scenario, P_e, c_e, delta, max_evaluations, rtol, cache)


def proven_thrust_sup(scenario: Scenario, P_e, c_e: float, delta: float, *,
                      max_evaluations: int = SUP_TIGHT_EVALUATIONS, rtol: float = FLOOR_TIGHT_RTOL,
                      cache: bool = True) -> Maximum:
    """:func:`thrust_sup_bound` on the proof inputs of ``scenario``, cached; parameters and
    result as :func:`proven_thrust_floor`'s."""
    return _cached("thrust-sup", thrust_sup_bound, scenario, P_e, c_e, delta, max_evaluations, rtol, cache)
