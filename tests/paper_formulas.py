"""The paper's M and C q_dot + G written out independently of lrctl.model (eq. (2)), for
tests that check lrctl's control laws against the printed formulas."""

import numpy as np


def mass_matrix(alpha, p):
    m_Q, m_P, L, _, I_P, _ = p
    m, a, J = m_P + m_Q, m_Q * L, I_P + m_Q * L**2
    c, s = np.cos(alpha), np.sin(alpha)
    return np.array([[m, 0, -a * c], [0, m, -a * s], [-a * c, -a * s, J]])


def coriolis_gravity(alpha, alpha_dot, p):
    """``C(q1, q1_dot) q1_dot + G(alpha)``."""
    m_Q, m_P, L, _, _, g = p
    m, a = m_P + m_Q, m_Q * L
    c, s = np.cos(alpha), np.sin(alpha)
    return a * alpha_dot**2 * np.array([s, -c, 0.0]) + np.array([0.0, m * g, -a * g * s])
