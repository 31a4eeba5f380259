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
from .arithmetic import HALF_PI, Interval, centred, floored, intersect
from .branch_and_bound import Maximum, maximize
from .domain import COMMAND_BALL, CommandSpace
from .dual import Dual, innermost


def thrust(space: CommandSpace, x):
    """``u1^c`` over boxes of :data:`COMMAND_VARIABLES`."""
    return space.command(x)[0]


def thrust_floor(space: CommandSpace, x):
    """A function below ``u1^c`` on each box and equal to it at the box centre: the
    thrust vector's component along its direction at the centre.

    ``u1^c = |(A, B)| >= (A_m A + B_m B) / |(A_m, B_m)|`` (Cauchy-Schwarz), ``(A_m, B_m)``
    at the centre of the box (:meth:`CommandSpace.thrust_parts`). Unlike ``sqrt(A^2 + B^2)``
    it is smooth wherever the centre's thrust is not 0, so its mean-value form stays finite
    on boxes whose enclosure of ``(A, B)`` straddles 0, and its infimum over a box is a
    lower bound on ``inf u1^c`` there. The direction only has to be the same for every
    point of one box; it is a plain number, so the bound stays rigorous.
    """
    a_m, b_m = space.centre_thrust(x)
    # Shortened by 2^-50 so that the rounded direction is never longer than 1.
    norm = np.hypot(a_m, b_m) * (1.0 + 2.0 ** -50)
    norm = np.where(norm > 0.0, norm, 1.0)
    A, B = space.thrust_parts(x)
    return A * (a_m / norm) + B * (b_m / norm)


def vertical_thrust(space: CommandSpace, x):
    """``u1^c cos beta^c``, the thrust's vertical component, over boxes: smooth, and where
    it is positive ``beta^c = atan2(-u1^c sin beta^c, u1^c cos beta^c)`` has no cut."""
    return space.world_thrust(x)[1]


def attitude(space: CommandSpace, x, vertical_floor: float = 0.0):
    """``beta^c = atan2(u1^c (-sin, cos) beta^c)`` over boxes of :data:`COMMAND_VARIABLES`.

    ``vertical_floor``: a proven lower bound on :func:`vertical_thrust` over the domain;
    when it is positive the vertical component is replaced by ``max(it, vertical_floor)``
    (:func:`~lrctl.intervals.arithmetic.floored`; the same on the domain), which keeps
    atan2 away from its cut (the enclosure inside ``(-pi/2, pi/2)``) and its derivative
    finite (denominator ``>= vertical_floor^2``) on every box, also where a box reaches
    outside the domain. Without it a box whose vertical component may be negative gets
    ``[-pi, pi]`` where the angle may wrap.
    """
    num, den = space.world_thrust(x)
    if vertical_floor > 0.0:
        den = floored(den, vertical_floor)
    return _wrap_guard(np.arctan2(num, den))


def _wrap_guard(beta):
    """``beta`` where its enclosure lies inside ``(-pi, pi)``, else ``[-pi, pi]`` with an
    unbounded derivative (the representative of the angle there may wrap)."""
    value = Interval.lift(innermost(beta))
    wraps = (value.lo <= -np.pi) | (value.hi >= np.pi)
    if not wraps.any():
        return beta
    pi = np.nextafter(np.pi, 4.0)  # above the real pi
    if isinstance(beta, Dual):
        d = Interval.lift(beta.d)
        return Dual(_wrap_guard(beta.v), Interval(np.where(wraps, -np.inf, d.lo),
                                                  np.where(wraps, np.inf, d.hi)), beta.level)
    return Interval(np.where(wraps, -pi, value.lo), np.where(wraps, pi, value.hi))


def _parts(space: CommandSpace, x) -> tuple:
    """Mean-value enclosures of ``A`` and ``B`` (:meth:`CommandSpace.thrust_parts`) over the
    boxes ``x``, and the sum of their smears (``u1^c`` widens with both)."""
    A, sa, _ = centred(lambda y: space.thrust_parts(y)[0], x, balls=(COMMAND_BALL,))
    B, sb, _ = centred(lambda y: space.thrust_parts(y)[1], x, balls=(COMMAND_BALL,))
    return A, B, sa + sb


def thrust_enclosure(space: CommandSpace, x) -> tuple:
    """``u1^c`` over boxes as ``|(A, B)|`` of the mean-value enclosures of A and B.

    ``A`` and ``B`` are smooth everywhere, so their mean-value forms shrink quadratically
    with the box even where ``(A, B)`` may vanish, where the mean-value form of
    ``sqrt(A^2 + B^2)`` itself is unbounded. Returns ``(enclosure, smear, slope)`` as
    :func:`~lrctl.intervals.arithmetic.centred` does (the slope unknown: nan).
    """
    A, B, smear = _parts(space, x)
    natural = thrust(space, x)
    u1 = intersect(natural, (A.square() + B.square()).sqrt())
    return u1, smear, np.full((2,) + smear.shape, np.nan)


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
