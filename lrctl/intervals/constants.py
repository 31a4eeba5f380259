"""The functions whose suprema are the proof's constants (part of :mod:`lrctl.intervals`).

``u1^c`` and ``beta^c`` over boxes of :data:`~lrctl.intervals.domain.COMMAND_VARIABLES`
(:func:`thrust`, :func:`attitude`), the attitude derivative whose supremum is the factor of
ell of (14) (:func:`attitude_direction`, :func:`direction_factor`), and the analytic K_c
of the attitude allocation (:func:`allocation_gain`).
"""

from __future__ import annotations

import numpy as np

from ..model import generalized_force, mass_solve
from ..scenario import Scenario
from .arithmetic import HALF_PI, Interval, centred
from .branch_and_bound import Maximum, maximize
from .domain import CommandSpace
from .dual import Dual


def _cut_guard(beta, x):
    """Mark the derivative of ``beta^c`` unknown on boxes where atan2 may jump.

    The interval atan2 returns ``[-pi, pi]`` exactly on boxes that touch its branch cut or
    the origin, where the dual's derivative (finite) would not bound the jump.
    """
    if not isinstance(beta, Dual):
        return beta
    value = Interval.lift(beta.v)
    jump = (value.lo <= -np.pi) | (value.hi >= np.pi)
    if not jump.any():
        return beta
    d = Interval.lift(beta.d)
    return Dual(beta.v, Interval(np.where(jump, -np.inf, d.lo), np.where(jump, np.inf, d.hi)), beta.level)


def thrust(space: CommandSpace, x):
    """``u1^c`` over boxes of :data:`COMMAND_VARIABLES`."""
    return space.command(x)[3][0]


def attitude(space: CommandSpace, x):
    """``beta^c`` over boxes of :data:`COMMAND_VARIABLES`."""
    return _cut_guard(space.command(x)[3][2], x)


def attitude_direction(p, gamma):
    """``|M(0)^-1 tau(1, 0, gamma + pi/2, 0)|``: the attitude derivative of e_beta per unit
    thrust, as a function of ``gamma = beta - alpha``.

    ``e_beta = M^-1 (tau(u1, u3, beta) - tau(u1, u3, beta^c))`` (7a), so
    ``d e_beta / d beta = M(alpha)^-1 d tau / d beta`` with ``d tau / d beta =
    tau(u1, 0, beta + pi/2, alpha)`` (the thrust turned by a right angle; tau is linear in u1
    when u3 = 0). With ``M(alpha) = T M(0) T^T``, ``T = diag(R(alpha), 1)``, its norm is u1
    times this function of ``beta - alpha`` alone.
    """
    turned = generalized_force(1.0, 0.0, gamma + HALF_PI, 0.0, p)
    r = mass_solve(0.0, *turned, p)
    return np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])


def direction_factor(scenario: Scenario) -> Maximum:
    """``sup_gamma`` of :func:`attitude_direction` over a full turn, by branch and bound.

    ell of (14) is at most ``sup u1^c`` times it (the mean value theorem in beta~1); the
    supremum over every gamma is the analytic ``sqrt(lambda_max(B^T M(0)^-2 B))`` of the
    direction-exact bound, here proven by intervals instead.
    """
    p = scenario.plant.as_array()
    return maximize(lambda x: centred(lambda y: attitude_direction(p, y[0]), x),
                    [-np.pi - 0.1], [np.pi + 0.1], rtol=1e-9, max_evaluations=20_000)


def allocation_gain(scenario: Scenario) -> float:
    """A global bound on K_c, the Lipschitz constant of e_beta-hat in tau^c-hat (analytic).

    With the allocation (6), the thrust vector is linear in the force,
    ``f = u1 (-sin beta^c, cos beta^c) = Pi(alpha) tau``, ``Pi = [I - n n^T, -n / L]``,
    ``n = (cos alpha, sin alpha)``, and ``tau(u1, u3, beta) - tau = W(alpha) (|f| e(beta) - f)``
    with ``e(beta) = (-sin beta, cos beta)``, ``W = [I; -L n^T]``. So
    ``e_beta(tau) = M^-1 W (|Pi tau| e(beta) - Pi tau)`` at fixed beta and alpha, and since
    ``f -> |f| e - f`` is 2-Lipschitz, ``K_c <= 2 ||M^-1 W|| ||Pi||``. Both norms are the
    same for every alpha (``M(alpha) = T M(0) T^T``, ``T = diag(R(alpha), 1)``), and
    ``||Pi|| = max(1, 1/L)``. It holds for every force error, so it needs no bound on the
    estimates; the factor 2 is attained only when the estimated thrust points against the
    true one.
    """
    p = scenario.plant.as_array()
    from ..model import mass_matrix
    L = p[2]
    W = np.array([[1.0, 0.0], [0.0, 1.0], [-L, 0.0]])
    gain = np.linalg.norm(np.linalg.solve(mass_matrix(0.0, p), W), 2)
    # Outward by a relative 1e-12: the two norms come from an SVD in floating point.
    return float(2.0 * gain * max(1.0, 1.0 / L) * (1.0 + 1e-12))
