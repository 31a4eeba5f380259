"""The carrier command's rate ``beta^c'`` along the state-feedback field, enclosed over the
domain (part of :mod:`lrctl.intervals`): :class:`RateSpace`, whose supremum
:func:`lrctl.intervals.bounds.command_rate_bound` bounds.

``beta^c'`` is what the command filter's lag is driven by (``z1' = z2 - beta^c'``,
:mod:`lrctl.stability.carrier`). Its domain is the proof's: ``t`` in ``[0, t_final]``,
``e`` in ``Omega_e = {e^T P_e e <= c_e}`` and ``beta = beta^c + beta~1`` with ``|beta~1| <=
delta`` (``q2'`` depends on ``beta``; nothing depends on ``beta_dot``).

Coordinates
-----------
:class:`~lrctl.intervals.carrier.CarrierSpace`'s ``e = R w`` mixes every error into every
entry, and on a thick domain (the default scenario's ``|e1| <= 0.71``) the enclosures of the
rate stay hundreds of times too wide whatever the branch and bound does. Here the errors are
``y = (e1_alpha, e2_alpha, u_x, u_y, e2_x, e2_y)`` with ``u = k1 e1 + k2 e2``, in that order,
and ``y = sqrt(c_e) R w`` with ``R R^T = T P_e^-1 T^T`` (``y = T e``) lower triangular, so
``|w| <= 1`` is exactly Omega_e. The allocation (6) reads ``alpha = alpha^d + e1_alpha``,
``alpha_dot = alpha^d' + e2_alpha`` and ``v = q_ddot^d - sigma_q - u`` (``u_alpha = k1
e1_alpha + k2 e2_alpha``): the first four entries of ``y``, hence of ``w``. ``e2_x`` and
``e2_y`` enter only ``v' = q_dddot^d - sigma_q' - k1 e2 - k2 e2'``, linearly, which the
mean-value form over the ball holds exactly. Every linear part (``u_alpha``, and ``-k1 e2 + k2
u`` in ``v'``) is one combination of ``w``, so that each ``w_j`` appears once in it (an exact
enclosure), and ``e_beta = 2 sin(h) M^-1 r'`` takes its factor once, after ``M^-1``
reduced by hand to one factor ``A cos h - B sin h`` per entry. Along the state-feedback field ``e2' = -u +
e_beta`` with ``e_beta = M^-1 (tau(u1, u3, beta^c + beta~1) - tau(u1, u3, beta^c))``, written
with ``(A, B)`` of :func:`~lrctl.intervals.allocation.polar_parts` (``u1 (cos, sin)(beta^c +
h) = (A c - B s, A s + B c)`` at the angle ``alpha + h``, ``u1 cos(beta^c + h - alpha) = A cos
h - B sin h``, ``h = beta~1 / 2``) so that no angle is formed, and
``beta^c' = alpha_dot + (A B' - B A') / (A^2 + B^2)`` (``beta^c = alpha + atan2(B, A)``; the
same derivative on every branch). ``A^2 + B^2 = (u1^c)^2`` is
:func:`~lrctl.intervals.arithmetic.floored` to the square of a proven ``inf u1^c``.

The same closed loop as :class:`lrctl.closed_loop.StateFeedback` (the model, the known
disturbance): the tests hold :meth:`RateSpace.rate` against its ``beta^c'`` at points.
"""

from __future__ import annotations

import numpy as np

from ..jets import Jet
from ..model import mass_terms
from ..scenario import Scenario
from .arithmetic import Interval, floored, intersect
from .branch_and_bound import ball_contract
from .carrier import CARRIER_BALLS, CarrierSpace, IntervalLoop, time_pieces
from .allocation import polar_parts

#: Longest time box the rate's branch and bound starts from [s]: a hundred times
#: :data:`~lrctl.intervals.carrier.CARRIER_TIME_PIECE`, since on a thick domain the errors,
#: not the time, widen the enclosures, and every starting box must be cut in those first.
#: Measured on 20 000 boxes a sign (before the last rewrite of e_beta): the default
#: scenario's bound 64.3 (from 0.1 s: 83.6);
#: analysis/certifiable.toml's converges either way.
RATE_TIME_PIECE = 1.0
#: Names of the branch-and-bound variables (``wb2`` is held at 0: the rate does not depend on
#: ``beta~2``; it keeps :class:`CarrierSpace`'s layout and geometry).
RATE_VARIABLES = ("t", "w1", "w2", "w3", "w4", "w5", "w6", "wb1", "wb2")


def error_coordinates(k1: float, k2: float) -> np.ndarray:
    """``T`` with ``y = T e``, ``e = (e1_x, e1_y, e1_alpha, e2_x, e2_y, e2_alpha)`` and ``y =
    (e1_alpha, e2_alpha, u_x, u_y, e2_x, e2_y)``, ``u = k1 e1 + k2 e2`` (module docstring)."""
    T = np.zeros((6, 6))
    T[0, 2] = T[1, 5] = T[4, 3] = T[5, 4] = 1.0
    T[2, 0], T[2, 3] = k1, k2
    T[3, 1], T[3, 4] = k1, k2
    return T


class RateSpace(CarrierSpace):
    """``beta^c'`` over boxes of :data:`RATE_VARIABLES` (module docstring), with
    :class:`CarrierSpace`'s geometry (a unit ball of ``w``; ``wb1`` in ``[-1, 1]``).

    Parameters
    ----------
    scenario : Scenario
    P_e, c_e : ndarray (6, 6), float
        ``Omega_e``.
    delta : float
        ``|beta - beta^c| <= delta`` [rad].
    thrust_floor : float
        A proven lower bound on ``u1^c`` over the domain [N] (0: none; the enclosures are
        then unbounded wherever ``A^2 + B^2`` may reach 0).
    """

    def __init__(self, scenario: Scenario, P_e, c_e: float, delta: float, thrust_floor: float = 0.0):
        super().__init__(scenario, P_e, c_e, np.eye(2), float(delta) ** 2)
        g = scenario.gains
        self.k1, self.k2 = k1, k2 = g.k1, g.k2
        T = error_coordinates(g.k1, g.k2)
        G = T @ np.linalg.inv(np.asarray(P_e, dtype=float)) @ T.T
        self.R_y = np.sqrt(max(c_e, 0.0)) * np.linalg.cholesky(0.5 * (G + G.T))
        self.delta, self.floor = float(delta), float(thrust_floor)
        m, a, J = mass_terms(self.loop.p)
        self.kappa = (self.loop.p[2] - a / m) / (J - a * a / m)
        # The linear parts, each one combination of w (every w_j once: exact enclosures):
        # rows e1_alpha, e2_alpha, u_x, u_y, u_alpha, and v' + k2 e_beta - (q_dddot^d - sigma') =
        # -k1 e2 + k2 u (e2 = (e2_x, e2_y, e2_alpha)).
        Y = self.R_y
        u_alpha = k1 * Y[0] + k2 * Y[1]
        e2, u = (Y[4], Y[5], Y[1]), (Y[2], Y[3], u_alpha)
        self.linear = np.vstack([Y[0], Y[1], Y[2], Y[3], u_alpha] +
                                [-k1 * e2[j] + k2 * u[j] for j in range(3)])
        pieces = np.concatenate([time_pieces(a, b, RATE_TIME_PIECE)
                                 for a, b in self.loop.interval_reference.pieces])
        self.lo = np.column_stack([pieces[:, 0], np.tile(self.lo[0, 1:], (len(pieces), 1))])
        self.hi = np.column_stack([pieces[:, 1], np.tile(self.hi[0, 1:], (len(pieces), 1))])
        self.lo[:, 8] = self.hi[:, 8] = 0.0

    def scale(self) -> np.ndarray:
        """Sizes for blind bisection: :data:`RATE_TIME_PIECE` in t, the ball elsewhere."""
        return np.concatenate([[RATE_TIME_PIECE], super().scale()[1:]])

    @staticmethod
    def contract(lo, hi) -> tuple:
        """Boxes shrunk to the bounding box of their part in the unit balls (exact,
        :func:`~lrctl.intervals.branch_and_bound.ball_contract`). On the default scenario's
        thick domain the boxes that hold the bound sit on the sphere ``|w| = 1``, where a box
        keeps corners up to ``sqrt(6)`` from the centre without it: measured on 20 000
        boxes a sign, the bound 30.0 without, 18.9 with."""
        return ball_contract(lo, hi, CARRIER_BALLS)

    def rate(self, x):
        """``beta^c'`` along the state-feedback field over boxes (a list of nine intervals,
        or duals of them)."""
        loop: IntervalLoop = self.loop
        k2, p = self.k2, loop.p
        m, a, _ = mass_terms(p)
        t, w, b1 = x[0], x[1:7], self.delta * x[7]
        e1a, e2a, ux, uy, ua, *shear = [_combination(row, w) for row in self.linear]
        qd, sig = loop.signals(t)
        u = (ux, uy, ua)
        alpha, alpha_dot = qd[0, 2] + e1a, qd[1, 2] + e2a
        v = [qd[2, j] - sig[0, j] - u[j] for j in range(3)]
        A, B, _ = polar_parts(alpha, alpha_dot, *v, p)
        half = 0.5 * b1
        c, s = np.cos(alpha + half), np.sin(alpha + half)
        # e_beta = 2 sin(h) M^-1 r', r' = (-(A c - B s), -(A s + B c), L K) at the angle
        # alpha + h, K = A cos h - B sin h: with (cos alpha, sin alpha) . (r'_0, r'_1) = -K,
        # M^-1 (lrctl.model.mass_solve) reduces to x2 = kappa K, kappa = (L - a/m) / (J - a^2/m),
        # and (r'_0 + a cos(alpha) x2, r'_1 + a sin(alpha) x2) / m: K enters once per entry.
        step = 2.0 * np.sin(half)
        K = A * np.cos(half) - B * np.sin(half)
        x2 = self.kappa * K
        e_beta = [step * ((a * np.cos(alpha) * x2 - (A * c - B * s)) / m),
                  step * ((a * np.sin(alpha) * x2 - (A * s + B * c)) / m), step * x2]
        e2_rate = [e_beta[j] - u[j] for j in range(3)]
        v_rate = [qd[3, j] - sig[1, j] + shear[j] - k2 * e_beta[j] for j in range(3)]
        alpha_j = Jet(alpha, alpha_dot, 0.0)
        alpha_dot_j = Jet(alpha_dot, qd[2, 2] + e2_rate[2], 0.0)
        Aj, Bj, _ = polar_parts(alpha_j, alpha_dot_j, *(Jet(v[j], v_rate[j], 0.0) for j in range(3)), p)
        turn = A * Bj.d1 - B * Aj.d1
        quotient = turn / floored(A * A + B * B, self.floor * self.floor)
        if isinstance(quotient, Interval):  # not on the mean-value form's duals
            quotient = angle_rate(quotient, A, B, Aj.d1, Bj.d1)
        return alpha_dot + quotient


def angle_rate(natural: Interval, A: Interval, B: Interval, A_rate: Interval,
               B_rate: Interval) -> Interval:
    """``natural``, an enclosure of ``(A B' - B A') / (A^2 + B^2)`` (the rate of ``atan2(B,
    A)``), intersected with the same quotient divided through by ``B^2`` and by ``A^2``.

    ``(r B' - A') / (B (1 + r^2))`` with ``r = A / B``, and ``(B' - r A') / (A (1 + r^2))``
    with ``r = B / A``: equal to it at every point where ``B`` (``A``) is not 0, so each
    encloses it over a box whose ``B`` (``A``) excludes 0, and is unbounded otherwise. ``A``
    and ``B`` enter the numerator and the denominator of the quotient as one ratio, so the
    box is not charged for a large ``|A B'|`` at a small ``A^2 + B^2``. On the default
    scenario's thick domain the box that held the proven bound without it (20 000 boxes a
    sign) has ``beta^c'`` enclosed in [-11.7, 18.9] without, [-10.5, 11.8] with it, its
    points in [-1.3, 1.6]. Used on intervals only (the natural enclosure and the box
    centres): the mean-value form's duals keep the first form.

    Parameters
    ----------
    natural, A, B, A_rate, B_rate : Interval
        The quotient's enclosure, ``A``, ``B``, ``A'``, ``B'`` over the same boxes.

    Returns
    -------
    Interval
    """
    out = natural
    for top, bottom, top_rate, bottom_rate, sign in ((A, B, A_rate, B_rate, 1.0),
                                                     (B, A, B_rate, A_rate, -1.0)):
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):  # unbounded: nan, inf
            r = top / bottom
            q = (bottom_rate * r - top_rate) / (bottom * (1.0 + r.square())) * sign
        out = intersect(out, Interval(np.where(np.isnan(q.lo), -np.inf, q.lo),
                                      np.where(np.isnan(q.hi), np.inf, q.hi)))
    return out


def _combination(row: np.ndarray, w) -> object:
    """``sum_j row_j w_j`` over the entries of ``w``, skipping the zero coefficients."""
    terms = [w[j] * float(c) for j, c in enumerate(row) if c != 0.0]
    return sum(terms[1:], terms[0]) if terms else 0.0 * w[0]
