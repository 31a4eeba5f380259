"""Plant model of paper §II (with the geometry of docs/theory.md §1).

Generalized coordinates ``q1 = (x_P, y_P, alpha)`` and ``beta``. The carrier sits at
``x_Q = x_P - L sin(alpha)``, ``y_Q = y_P + L cos(alpha)``; its thrust ``u1`` acts along
``(-sin beta, cos beta)``, the platform thrust ``u3`` along ``(cos alpha, sin alpha)``.
With ``m = m_P + m_Q``, ``a = m_Q L`` and ``J = I_P + m_Q L^2``::

    M(alpha)   = [[m, 0, -a c], [0, m, -a s], [-a c, -a s, J]]
    C q1_dot   = a alpha_dot^2 (s, -c, 0)
    G(alpha)   = (0, m g, -a g s)
    tau        = (u3 c - u1 sin(beta), u3 s + u1 cos(beta), u1 L sin(beta - alpha))

The functions take the plant as the array ``p = Plant.as_array()`` =
``[m_Q, m_P, L, I_Q, I_P, g]`` and are compiled with numba, because the simulator calls them
in its inner loop; each is written on scalars (``np.sin`` and arithmetic only) so that its
pure-Python original (``.py_func``) also runs on the Taylor jets of :mod:`lrctl.jets`.
"""

from __future__ import annotations

import numpy as np
from .jit import register_jitable


@register_jitable
def mass_terms(p):
    """``(m, a, J)`` of the plant array ``p``."""
    m_Q, m_P, L, I_Q, I_P, g = p[0], p[1], p[2], p[3], p[4], p[5]
    return m_P + m_Q, m_Q * L, I_P + m_Q * L * L


@register_jitable
def mass_matrix(alpha, p):
    """Inertia matrix M(alpha) (3x3)."""
    m, a, J = mass_terms(p)
    c, s = np.cos(alpha), np.sin(alpha)
    out = np.empty((3, 3))
    out[0, 0], out[0, 1], out[0, 2] = m, 0.0, -a * c
    out[1, 0], out[1, 1], out[1, 2] = 0.0, m, -a * s
    out[2, 0], out[2, 1], out[2, 2] = -a * c, -a * s, J
    return out


@register_jitable
def coriolis_matrix(alpha, alpha_dot, p):
    """C(q1, q1_dot) of (2) (3x3): only the third column is non-zero."""
    _, a, _ = mass_terms(p)
    out = np.zeros((3, 3))
    out[0, 2] = a * alpha_dot * np.sin(alpha)
    out[1, 2] = -a * alpha_dot * np.cos(alpha)
    return out


@register_jitable
def gravity_vector(alpha, p):
    """G(alpha) of (2)."""
    m, a, _ = mass_terms(p)
    g = p[5]
    return np.array([0.0, m * g, -a * g * np.sin(alpha)])


@register_jitable
def bias_force(alpha, alpha_dot, p):
    """``C(q1, q1_dot) q1_dot + G(alpha)`` as a scalar triple."""
    m, a, _ = mass_terms(p)
    g = p[5]
    c, s = np.cos(alpha), np.sin(alpha)
    w2 = alpha_dot * alpha_dot
    return a * w2 * s, -a * w2 * c + m * g, -a * g * s


@register_jitable
def mass_times(alpha, v0, v1, v2, p):
    """``M(alpha) v`` as a scalar triple."""
    m, a, J = mass_terms(p)
    c, s = np.cos(alpha), np.sin(alpha)
    return m * v0 - a * c * v2, m * v1 - a * s * v2, -a * c * v0 - a * s * v1 + J * v2


@register_jitable
def mass_solve(alpha, r0, r1, r2, p):
    """``M(alpha)^{-1} r`` in closed form, as a scalar triple.

    Uses ``det M = m (m J - a^2)``, which does not depend on alpha.
    """
    m, a, J = mass_terms(p)
    c, s = np.cos(alpha), np.sin(alpha)
    # Eliminate the first two rows: r2 + (a c r0 + a s r1)/m = (J - a^2/m) x2.
    x2 = (r2 + a * (c * r0 + s * r1) / m) / (J - a * a / m)
    return (r0 + a * c * x2) / m, (r1 + a * s * x2) / m, x2


@register_jitable
def generalized_force(u1, u3, beta, alpha, p):
    """tau(u1, u3, beta, alpha) of paper §II-A, as a scalar triple."""
    L = p[2]
    return (
        u3 * np.cos(alpha) - u1 * np.sin(beta),
        u3 * np.sin(alpha) + u1 * np.cos(beta),
        u1 * L * np.sin(beta - alpha),
    )


@register_jitable
def platform_acceleration(alpha, alpha_dot, tau0, tau1, tau2, p):
    """``M^{-1} (tau - C q1_dot - G)``: q1_ddot of (1a) without disturbance."""
    b0, b1, b2 = bias_force(alpha, alpha_dot, p)
    return mass_solve(alpha, tau0 - b0, tau1 - b1, tau2 - b2, p)


def forward_dynamics(state, u, p, sigma=(0.0, 0.0, 0.0, 0.0)):
    """Time derivative of the plant state ``(q1, q1_dot, beta, beta_dot)`` (8 entries).

    Parameters
    ----------
    state : array_like, shape (8,)
    u : array_like, shape (3,)
        ``(u1, u2, u3)`` in N, N m, N.
    p : ndarray
        ``Plant.as_array()``.
    sigma : array_like, shape (4,)
        Lumped disturbances ``(sigma_q, sigma_beta)`` of (3) and (4).
    """
    x = np.asarray(state, dtype=float)
    u1, u2, u3 = (float(v) for v in u)
    tau = generalized_force(u1, u3, x[6], x[2], p)
    acc = platform_acceleration(x[2], x[5], tau[0], tau[1], tau[2], p)
    return np.array([
        x[3], x[4], x[5],
        acc[0] + sigma[0], acc[1] + sigma[1], acc[2] + sigma[2],
        x[7], u2 / p[3] + sigma[3],
    ])


def total_energy(state, p) -> float:
    """Kinetic plus potential energy ``T + U`` of paper §II-A [J]."""
    x = np.asarray(state, dtype=float)
    m_Q, m_P, L, I_Q, I_P, g = p
    alpha, xd, yd, ad, bd = x[2], x[3], x[4], x[5], x[7]
    kinetic = (
        0.5 * (m_P + m_Q) * (xd**2 + yd**2)
        - m_Q * L * (xd * ad * np.cos(alpha) + yd * ad * np.sin(alpha))
        + 0.5 * I_Q * bd**2
        + 0.5 * (I_P + m_Q * L**2) * ad**2
    )
    potential = m_Q * g * (x[1] + L * np.cos(alpha)) + m_P * g * x[1]
    return float(kinetic + potential)


def lambda_min_mass(p) -> float:
    """Smallest eigenvalue of M, which does not depend on alpha (docs/theory.md §1).

    ``lambda_min(M) = (m + J)/2 - sqrt(((m - J)/2)^2 + a^2)``.
    """
    m, a, J = mass_terms(np.asarray(p, dtype=float))
    return float((m + J) / 2 - np.sqrt(((m - J) / 2) ** 2 + a**2))


def hover_inputs(p) -> tuple[float, float, float, float]:
    """``(beta, u1, u2, u3)`` that hold the plant at rest at q1 = 0: (0, m g, 0, 0)."""
    m, _, _ = mass_terms(np.asarray(p, dtype=float))
    return 0.0, float(m * p[5]), 0.0, 0.0
