"""Feedback-linearizing control laws (6) and (10) of paper §III.

The platform law asks for the generalized force

    tau^c = M(alpha) (q_ddot^d - k1 e1 - k2 e2 - sigma_q) + C(q1, q2) q2 + G(alpha),

(``-M f`` written out: ``f = M^{-1}(-C q2 - G)``) with ``q2 = e2 + q_dot^d``; the allocation
(6) turns it into the thrusts u1, u3 and the carrier attitude command beta^c such that
``tau(u1, u3, beta^c) = tau^c``. The carrier law is
``u2 = I_Q (-k3 beta~1 - k4 beta~2 - varsigma_beta)``. Output feedback (10) is the same
with estimates in place of the true values, so one set of functions serves both.

Erratum: (10b) flips the sign inside its second square relative to (6); it is squared, so
both are the same number.

Like :mod:`lrctl.model`, the functions are compiled on scalars and their ``.py_func`` runs on
:class:`lrctl.jets.Jet`.
"""

from __future__ import annotations

import numpy as np
from .jit import register_jitable

from .model import bias_force, mass_times


@register_jitable
def commanded_force(alpha, alpha_dot, e1_0, e1_1, e1_2, e2_0, e2_1, e2_2,
                    s0, s1, s2, qdd0, qdd1, qdd2, k1, k2, p):
    """tau^c (or its estimate tau-hat^c) as a scalar triple.

    ``alpha_dot`` is the (estimated) platform angular rate that enters ``C q2``; ``e1_*``,
    ``e2_*`` and ``s*`` are the (estimated) errors and platform disturbance, ``qdd*`` the
    reference acceleration.
    """
    v0 = qdd0 - k1 * e1_0 - k2 * e2_0 - s0
    v1 = qdd1 - k1 * e1_1 - k2 * e2_1 - s1
    v2 = qdd2 - k1 * e1_2 - k2 * e2_2 - s2
    m0, m1, m2 = mass_times(alpha, v0, v1, v2, p)
    b0, b1, b2 = bias_force(alpha, alpha_dot, p)
    return m0 + b0, m1 + b1, m2 + b2


@register_jitable
def allocate(tau0, tau1, tau2, alpha, p):
    """Allocation (6): ``(u1, u3, beta^c)`` with ``tau(u1, u3, beta^c) = tau``."""
    L = p[2]
    c, s = np.cos(alpha), np.sin(alpha)
    u3 = tau0 * c + tau1 * s + tau2 / L
    num = u3 * c - tau0
    den = tau1 - u3 * s
    return np.sqrt(num * num + den * den), u3, np.arctan2(num, den)


@register_jitable
def carrier_torque(b1, b2, varsigma, k3, k4, I_Q):
    """u2 of (10d) (or of the state-feedback law with true values)."""
    return I_Q * (-k3 * b1 - k4 * b2 - varsigma)
