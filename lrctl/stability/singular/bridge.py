"""Khalil's bounded certificate written as a point of the bounded LMI.

The bridge is why ``khalil <= lmi`` holds by construction: the LMI search starts from this
point (re-checked by eigenvalues like any solver answer) before it looks further.
"""

from __future__ import annotations

import math

import numpy as np

from ..lyapunov import LyapunovSolution
from .problem import SingularSystem

#: Share of Khalil's diagonal margins kept back when his certificate is written as an LMI
#: point, so that the point is strictly feasible (see :func:`khalil_lmi_point`).
_KHALIL_RESERVE = 1e-3


#: Each input's share of the triangle bound in Khalil's point is floored at this fraction of
#: the group's total (see :func:`_group_bound`).
_SHARE_FLOOR = 1e-9


def _group_bound(P: np.ndarray, inputs) -> tuple[float, float, str, dict]:
    """``(X, Y, kind, beta)``: Young's multipliers for a group of inputs, which cost
    ``X / t`` in the quadratic form and ``t Y`` in ``gamma_w``.

    Stacked: ``sigma_k = t``, ``X = ||P [M]||^2``, ``Y = |b|^2``. Triangle:
    ``sigma_k = t g_k / beta_k`` (``beta`` maps an input's label to ``beta_k``), which costs
    ``X = sum g_k beta_k`` and ``Y = sum g_k b_k^2 / beta_k``; with ``beta_k = b_k`` that is
    ``X = Y = sum g_k b_k``, the triangle bound. ``beta_k`` is floored at
    :data:`_SHARE_FLOOR` of the group's triangle bound (per unit ``g_k``): an input whose bound
    is negligible next to the others' (a disturbance amplitude of 1e-309) would otherwise get
    ``sigma_k ~ 1/b_k``, which overflows, or leaves the re-check's matrix a dynamic range
    no eigenvalue computation resolves. The floor is still a Young split (sound), and raises
    ``X Y`` above the triangle bound squared by a relative ``_SHARE_FLOOR`` per input at most.
    """
    inputs = [c for c in inputs if c.bound > 0.0]
    if not inputs:
        return 0.0, 0.0, "none", {}
    g = [float(np.linalg.norm(P @ c.input_matrix, 2)) for c in inputs]
    triangle = sum(gk * c.bound for gk, c in zip(g, inputs))
    stacked = np.linalg.norm(P @ np.hstack([c.input_matrix for c in inputs]), 2)
    b2 = sum(c.bound**2 for c in inputs)
    if triangle <= stacked * math.sqrt(b2):
        beta = {c.label: max(c.bound, _SHARE_FLOOR * triangle / gk) if gk > 0.0 else c.bound
                for gk, c in zip(g, inputs)}
        X = sum(gk * beta[c.label] for gk, c in zip(g, inputs))
        Y = sum(gk * c.bound**2 / beta[c.label] for gk, c in zip(g, inputs))
        return X, Y, "triangle", beta
    return stacked**2, b2, "stacked", {}


def khalil_lmi_point(system: SingularSystem, P_x: LyapunovSolution, P_f: LyapunovSolution,
                      point: dict, constants: dict, terms, eps: float, share: float = 0.01):
    """Khalil's bounded certificate at ``eps`` written as a point of the bounded LMI.

    ``P = diag((1-d) P_x, d P_f) / level``, ``alpha = a``; the multipliers are Young's
    inequality at a common ratio ``rho`` for every cross term (slow terms on eta and fast
    terms on x), ratio 1 for the others, and per-input multipliers as in
    :func:`_group_bound`, with ``rho`` minimizing ``gamma_w``
    (``min_rho g1^2/(A11 - b rho) + g2^2/(A22 - b/rho) = g^T (Lambda - a D)^{-1} g`` for
    ``A = Lambda - a D``, ``b = -A12``; a share of ``A11`` and ``A22`` (at most
    :data:`_KHALIL_RESERVE`) is kept back so that ``M`` is strictly negative). Returns
    ``(P_x, P_f, taus, sigmas, alpha)`` for :func:`_verify_bounded`, or None when the reserve
    leaves no certificate.
    """
    from scipy.optimize import minimize_scalar

    d, a, level = point["d"], point["rate"], point["level"]
    alpha1, alpha2, beta1, beta2, gamma = (constants[k] for k in
                                           ("alpha1", "alpha2", "beta1", "beta2", "gamma"))
    A11 = (1.0 - d) * (alpha1 - a * P_x.lambda_max)
    A22 = d * (alpha2 / eps - gamma - a * P_f.lambda_max)
    b = 0.5 * ((1.0 - d) * beta1 + d * beta2)
    if not (A11 > 0.0 and A22 > 0.0 and b * b < A11 * A22):
        return None
    # Keep back a share of the diagonal, never more than ``share`` of what the determinant
    # leaves (at Khalil's eps* Lambda - a D may be nearly singular, and the level nearly met).
    reserve = min(_KHALIL_RESERVE, share * (1.0 - b * b / (A11 * A22)))
    A11, A22 = A11 * (1.0 - reserve), A22 * (1.0 - reserve)
    slow = [c for c in system.constant_inputs if c.enters == "slow"]
    fast = [c for c in system.constant_inputs if c.enters == "fast"]
    X_x, Y_x, kind_x, beta_x = _group_bound(P_x.P, slow)
    X_f, Y_f, kind_f, beta_f = _group_bound(P_f.P, fast)
    g1sq, g2sq = (1.0 - d) ** 2 * X_x * Y_x, d**2 * X_f * Y_f

    def cost(log_rho):
        r = math.exp(log_rho)
        u, v = A11 - b * r, A22 - b / r
        return g1sq / u + g2sq / v if u > 0.0 and v > 0.0 else math.inf

    if b == 0.0:
        rho = 1.0
    else:
        lo, hi = math.log(b / A22), math.log(A11 / b)
        span = hi - lo
        if g1sq == 0.0 and g2sq == 0.0:
            rho = math.exp(0.5 * (lo + hi))
        else:
            res = minimize_scalar(cost, bounds=(lo + 1e-9 * span, hi - 1e-9 * span),
                                  method="bounded", options={"xatol": 1e-10 * max(span, 1.0)})
            rho = math.exp(res.x)
    u, v = A11 - b * rho, A22 - b / rho
    if not (u > 0.0 and v > 0.0):
        return None
    t_x = (1.0 - d) ** 2 * X_x / u if X_x > 0.0 else 0.0
    t_f = d**2 * X_f / v if X_f > 0.0 else 0.0
    taus = np.zeros(len(terms))
    for i, term in enumerate(terms):
        if term.gain == 0.0:
            continue
        P, weight = (P_x.P, 1.0 - d) if term.enters == "slow" else (P_f.P, d)
        pg = np.linalg.norm(P @ term.input_matrix, 2)
        s = np.linalg.norm(term.selector, 2)
        if pg == 0.0 or s == 0.0:
            continue
        if term.enters == "fast_rate":
            # 2 eta^T d P_f E phi / eps - tau |phi|^2 + tau k^2 |S eta|^2 <= (d c / eps) |eta|^2
            # with tau = d ||P_f E|| / (eps k ||S||): the share of alpha2 it took.
            taus[i] = weight * pg / (eps * term.gain * s)
            continue
        cross = (term.enters == "slow") != (term.acts_on == "x")
        # Young: 2 w v^T P G phi - tau |phi|^2 + tau k^2 |S v|^2 <= w||PG|| k||S|| (|x|^2/r + r|v|^2)
        # with tau = w ||PG|| r / (k ||S||); the cross terms share r = 1/rho (slow on eta) or
        # rho (fast on x), so that each contributes (c/2) (rho |x|^2 + |eta|^2 / rho).
        r = 1.0 if not cross else (1.0 / rho if term.enters == "slow" else rho)
        taus[i] = weight * pg * r / (term.gain * s)
    sigmas = np.zeros(len(system.constant_inputs))
    for k, c in enumerate(system.constant_inputs):
        if c.bound == 0.0:
            continue
        P, t, kind, beta = (P_x.P, t_x, kind_x, beta_x) if c.enters == "slow" else \
            (P_f.P, t_f, kind_f, beta_f)
        g = np.linalg.norm(P @ c.input_matrix, 2)
        sigmas[k] = t * g / beta[c.label] if kind == "triangle" else t
    scale = 1.0 / level
    return ((1.0 - d) * P_x.P * scale, d * P_f.P * scale, taus * scale, sigmas * scale, a)
