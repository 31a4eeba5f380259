"""Exact linear couplings in the bounded LMI: substituted, not bounded, on every eps of the
interval.

A :class:`~.problem.NormBound` with ``exact=True`` is a coupling that is known, not only
bounded: ``phi_i = (eps / eps_bar)^p_i g_i S_i v`` (``g_i`` its gain at ``eps_bar``,
``p_i = eps_power`` in {0, 1}, ``v`` = x or eta). For the plant these are the estimate
injections ``k2 eps eta2 + eta3`` (of ``k1 eps^2 eta1 + k2 eps eta2 + eta3``) into ``e2'`` and
``beta~2'`` and the Jacobian of the carrier command's jerk in ``beta~``
(:mod:`lrctl.stability.plant_eps`).
Bounding them by ``|phi_i| <= g_i |S_i v|`` throws their sign and direction away; here they
are part of the linear dynamics instead.

With ``z = (x, eta, phi, w)`` and the derivative form ``M`` of
:func:`~.lmi_form.derivative_form` built with ``tau_i = 0`` for every exact term (its
``phi_i``-block is then zero and ``phi_i`` enters ``z^T M z`` only linearly), the substitution
``z = T(lam) y``, ``y`` = z without the exact ``phi_i`` and ``phi_i = lam_i g_i S_i v``, gives
``y^T T^T M T y``, *affine* in ``lam`` (:func:`restrict`). Along the system at ``eps`` in
``(0, eps_bar]``, ``lam_i = t^p_i`` with ``t = eps / eps_bar`` in (0, 1]. So
``T^T M T <= 0`` at the vertices ``t = 0`` and ``t = 1`` (:func:`vertices`) implies it for
every ``eps`` of the interval; the ``(1/eps)`` fast block is handled as
before (``M1 <= 0``, re-checked). That is the whole-interval argument of the bounded LMI of
:mod:`lrctl.stability.singular`, extended to eps-dependent linear couplings.

Setting ``tau_i = 0`` for an exact term never loses a certificate of its norm bound: with
``phi_i = lam_i g_i S_i v``, ``lam_i <= 1``, the S-procedure term
``tau_i (g_i^2 |S_i v|^2 - |phi_i|^2)`` is ``>= 0``, so the restricted form without it is below
the restricted form with it. Khalil's certificate (which bounds every coupling) is therefore
still a certificate here, and ``khalil <= lmi`` survives.
"""

from __future__ import annotations

import numpy as np

from .lmi_form import embedding

__all__ = ["exact_indices", "restrict", "substituted_forms", "vertices"]


def vertices(terms) -> tuple:
    """The ``lam`` vectors (one entry per term) at which the substituted form is checked:
    ``lam_i = 1`` except for an exact term with ``eps_power = 1``, which gets ``t`` = 0 and
    1 (two vertices); a single vertex of ones when no exact term depends on eps."""
    scaled = [t.exact and t.eps_power == 1 and t.gain > 0.0 for t in terms]
    points = (0.0, 1.0) if any(scaled) else (1.0,)
    return tuple(np.where(scaled, t, 1.0) for t in points)


def exact_indices(terms, n: int, N: int) -> np.ndarray:
    """Boolean mask over the rows of the derivative form: True on the ``phi`` block of an
    exact term (the rows :func:`restrict` eliminates)."""
    size, offsets = embedding(terms, n, N)
    mask = np.zeros(size, dtype=bool)
    for t, start in zip(terms, offsets):
        if t.exact:
            mask[start:start + t.input_matrix.shape[1]] = True
    return mask


def restrict(M: np.ndarray, terms, n: int, N: int, lam) -> tuple[np.ndarray, np.ndarray]:
    """``(T^T M T, rows)``: ``M`` (a derivative form whose first blocks are those of
    ``terms``, possibly extended by constant inputs) with every exact ``phi_i`` replaced by
    ``lam_i g_i S_i v``; ``rows`` are the indices of ``y`` in ``z``.

    ``M`` must have been built with ``tau_i = 0`` for the exact terms for the result to be
    affine in ``lam`` (see the module docstring); the substitution itself is valid for any
    ``M``.
    """
    size = M.shape[0]
    mask = np.zeros(size, dtype=bool)
    eliminated = exact_indices(terms, n, N)
    mask[:eliminated.size] = eliminated
    rows = np.flatnonzero(~mask)
    position = {int(r): k for k, r in enumerate(rows)}
    T = np.zeros((size, rows.size))
    T[rows, np.arange(rows.size)] = 1.0
    _, offsets = embedding(terms, n, N)
    for t, start, scale in zip(terms, offsets, lam):
        if not t.exact:
            continue
        v = np.arange(n) if t.acts_on == "x" else np.arange(n, n + N)
        cols = [position[int(i)] for i in v]
        T[start:start + t.input_matrix.shape[1], cols] = scale * t.gain * t.selector
    return T.T @ M @ T, rows


def substituted_forms(M, exact_terms, coefs, P, Q, place, n: int, N: int, count: int) -> list:
    """The cvxpy forms ``M + sum_j coefs[v, j] sym(X_j)`` of the bounded LMI, one per vertex
    ``v < count``: ``X_j = P G_j S_j`` in the x rows of a slow exact term, ``Q G_j S_j`` in
    the eta rows of a fast one, in the columns of the state it acts on (``coefs`` holds
    ``lam g_j``, times ``eps_bar`` for a fast term, since ``P_f = eps_bar Q``)."""
    x_idx, eta_idx = np.arange(n), np.arange(n, n + N)
    forms = []
    for v in range(count):
        M_v = M
        for j, t in enumerate(exact_terms):
            B = (P if t.enters == "slow" else Q) @ (t.input_matrix @ t.selector)
            cross = place(B, x_idx if t.enters == "slow" else eta_idx,
                          x_idx if t.acts_on == "x" else eta_idx)
            M_v = M_v + coefs[v, j] * (cross + cross.T)
        forms.append(M_v)
    return forms
