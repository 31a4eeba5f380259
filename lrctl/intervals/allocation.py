"""The allocation (6) in the platform's frame, for interval arithmetic (part of
:mod:`lrctl.intervals`).

:func:`lrctl.control.allocate` forms ``tau^c = M(alpha) v + C q2 q2 + G`` in the world frame
and then turns it back (``u3 = n . tau_xy + tau2 / L``, ``f = (u3 c - tau0, tau1 - u3 s)``
with ``n = (c, s) = (cos alpha, sin alpha)``): in floating point the two rotations cancel,
in interval arithmetic they do not, and each multiplies the enclosure's width. Written out,
with ``V = (v0, v1 + g)``, ``n_perp = (-s, c)``, ``m = m_P + m_Q``, ``a = m_Q L``,
``J = I_P + m_Q L^2``::

    A    = n_perp . tau_xy  = m n_perp . V - a alpha_dot^2
    B    = tau2 / L         = (J v2 - a n . V) / L
    u1   = |f| = sqrt(A^2 + B^2)            (f is (B, A) turned by -alpha)
    u3   = n . tau_xy + tau2 / L = m n . V - a v2 + B
    beta^c = alpha + atan2(B, A)

The same numbers as :func:`~lrctl.control.allocate` up to rounding (the tests hold them
against it, and against a sympy derivation); ``beta^c`` is the same angle wherever
``alpha + atan2(B, A)`` lies in ``(-pi, pi]``, which is where the proof needs it
(Assumption 2 keeps it within pi/2 of vertical).
"""

from __future__ import annotations

import numpy as np

from ..model import mass_terms


def polar_parts(alpha, alpha_dot, v0, v1, v2, p) -> tuple:
    """``(A, B, n . V)`` of the module docstring: the thrust vector in the platform's frame.

    Parameters
    ----------
    alpha, alpha_dot : number, Interval, Jet or Dual
        The platform angle [rad] and its rate [rad/s] that enter ``M`` and ``C q2``.
    v0, v1, v2 : number, Interval, Jet or Dual
        The stabilizing input ``v = q_ddot^d - k1 e1 - k2 e2 - sigma_q`` [m/s^2, m/s^2,
        rad/s^2].
    p : ndarray
        ``Plant.as_array()``.
    """
    m, a, J = mass_terms(p)
    L, g = p[2], p[5]
    c, s = np.cos(alpha), np.sin(alpha)
    lift = v1 + g
    along = c * v0 + s * lift
    across = c * lift - s * v0
    A = m * across - a * (alpha_dot * alpha_dot)
    B = (J * v2 - a * along) / L
    return A, B, along


def polar_allocation(alpha, alpha_dot, v0, v1, v2, p) -> tuple:
    """``(u1, u3, beta^c)`` of the allocation (6) from ``v`` (module docstring)."""
    m, a, _ = mass_terms(p)
    A, B, along = polar_parts(alpha, alpha_dot, v0, v1, v2, p)
    u1 = np.sqrt(A * A + B * B)
    u3 = m * along - a * v2 + B
    return u1, u3, alpha + np.arctan2(B, A)
