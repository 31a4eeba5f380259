"""The numpy re-check of a bounded-mode LMI answer (:func:`verify_bounded`), and the
scalings of the input blocks it shares with the posed LMI of
:mod:`~lrctl.stability.singular.bounded_lmi` (:func:`block_scales`)."""

from __future__ import annotations

import math

import numpy as np

from ..lmi import check_negative_definite, check_positive_definite
from .exact import restrict, vertices
from .lmi_form import derivative_form, fast_part
from .problem import SingularSystem, impulse_kick, level_in_domain

__all__ = ["block_scales", "input_scale", "recheck_scale", "scaled_fast_part", "verify_bounded"]


def block_scales(system: SingularSystem, terms, eps: float):
    """How the bounded LMI scales the input blocks, per block of :func:`derivative_form`.

    Returns ``(active, s, g)`` per term then per constant input: ``active`` (gain or bound
    > 0), ``s`` (the variable the LMI uses is ``u = s phi``: 1 for a slow or a fast_rate
    input, ``eps`` for a fast one, so that every coupling block is ``P_x G``, ``Q F`` or
    ``Q E`` with ``Q = P_f / eps``, of order one) and ``g = s k`` (or ``s b``), the
    coefficient that then multiplies the S-procedure's ``S^T S`` block (or the input's share
    of ``gamma_w``).
    """
    out = []
    for t in terms:
        s = input_scale(t.enters, eps)
        out.append((t.gain > 0.0, s, s * t.gain, t.input_matrix.shape[1]))
    for c in system.constant_inputs:
        s = input_scale(c.enters, eps)
        out.append((c.bound > 0.0, s, s * c.bound, c.input_matrix.shape[1]))
    return out


def input_scale(enters: str, eps: float) -> float:
    """``s`` of :func:`block_scales`: ``eps`` for a fast input (``eps eta' += eps F phi``),
    else 1."""
    return eps if enters == "fast" else 1.0


def recheck_scale(system: SingularSystem, terms, eps: float):
    """``(keep, scale)`` over the rows of the bounded-mode ``M`` of :func:`derivative_form`.

    The LMI is posed as ``T M T <= -m D`` with ``T = diag(1, 1, 1/s_i)`` (the variables
    ``u = s phi``) and ``D = diag(1, 1, 1/max(1, g_i^2))``: the margin of an input block is
    relative to its coefficient, so that a large gain does not turn the margin into a large
    constraint (and a small one does not make it vanish). ``scale = T D^{-1/2}``; rows of
    terms with zero gain and inputs with zero bound are dropped (their variables are
    identically zero).
    """
    keep, scale = [True] * (system.n + system.N), [1.0] * (system.n + system.N)
    for active, s, g, width in block_scales(system, terms, eps):
        keep += [active] * width
        scale += [math.sqrt(max(1.0, g * g)) / s] * width
    return np.array(keep), np.array(scale)


def scaled_fast_part(system, terms, P_f, taus, eps: float) -> np.ndarray:
    """``F1 / eps`` (:func:`~.lmi_form.fast_part`, as it appears in ``M`` at ``eps``) with its
    fast_rate rows scaled as :func:`recheck_scale` scales them in ``M``, whose principal
    block it is bounded by."""
    rows = [math.sqrt(max(1.0, t.gain**2)) for t in terms if t.enters == "fast_rate" and t.gain > 0.0
            for _ in range(t.input_matrix.shape[1])]
    active = [(t, tau) for t, tau in zip(terms, taus) if t.enters != "fast_rate" or t.gain > 0.0]
    F1 = fast_part(system, [t for t, _ in active], P_f, [tau for _, tau in active], eps) / eps
    scale = np.concatenate([np.ones(system.N), rows])
    return F1 * scale[:, None] * scale[None, :]


def verify_bounded(system, terms, P_x, P_f, taus, sigmas, alpha, eps, margin, impulse=None):
    """Re-check a bounded-mode answer with numpy; returns (ok, note, summary dict).

    In the z coordinates the LMI was posed in: ``P_x``, ``P_f / eps`` positive definite,
    ``F1 < 0`` (:func:`~.lmi_form.fast_part`, scaled as ``M``), the ``M`` of
    :func:`derivative_form` (in the physical variables) scaled as in :func:`recheck_scale`
    below ``-margin/2``, and ``max(V(0), gamma_w / alpha) < c_max`` with ``c_max`` from the
    eigenvalues of ``P_x``.

    With ``impulse`` (the :func:`impulse_gains`, Remark 1) the fast state is split as
    ``eta = zeta + eta_h``: ``eta_h`` the homogeneous solution from ``eta(0)``, ``zeta(0) = 0``.
    The certificate holds for ``(x, zeta)`` with the couplings through ``eta_h`` as extra
    inputs, so ``V' <= -alpha V + gamma_w + 2 sqrt(V) sum_i ||P^1/2 G_i|| |phi_i^h|`` and,
    with ``W = sqrt(V)``, ``W' <= sum_i ||P^1/2 G_i|| |phi_i^h|`` wherever
    ``W >= sqrt(gamma_w/alpha)``. Hence ``W(t) <= max(W(0), sqrt(gamma_w/alpha)) + kick``,
    ``kick = sum_i ||P^1/2 G_i|| m_i``, and the level to fit below ``c_max`` is the square of
    that, with ``V(0) = x0^T P_x x0``.
    """
    half = 0.5 * margin
    ok_x, min_x = check_positive_definite(P_x, half)
    ok_f, min_f = check_positive_definite(P_f / eps, half)
    ok_fast, max_fast = check_negative_definite(scaled_fast_part(system, terms, P_f, taus, eps), half)
    ok_mult = bool(np.all(taus >= 0.0) and np.all(sigmas >= 0.0))
    # Exact couplings: no S-procedure term (exact.py), substituted at every vertex in eps.
    taus = np.where([t.exact for t in terms], 0.0, taus) if len(terms) else taus
    M = derivative_form(system, terms, P_x, P_f, taus, eps, sigmas=sigmas, alpha=alpha)
    keep, scale = recheck_scale(system, terms, eps)
    ok_M, max_M = True, -math.inf
    for lam in vertices(terms):
        M_v, rows = restrict(M, terms, system.n, system.N, lam)
        M_v = (M_v * scale[rows][:, None] * scale[rows][None, :])[np.ix_(keep[rows], keep[rows])]
        ok_v, max_v = check_negative_definite(M_v, half)
        ok_M, max_M = ok_M and ok_v, max(max_M, max_v)
    summary = dict(max_M=max_M, max_fast=eps * max_fast, min_P=min(min_x, eps * min_f))
    if not (ok_x and ok_f):
        return False, f"re-check failed: lambda_min(P_x)={min_x:.3g}, lambda_min(P_f/eps)={min_f:.3g}", summary
    c_max, ratios = level_in_domain(system.domain, P_x)
    V0 = float(system.initial.x0 @ P_x @ system.initial.x0)
    gamma_w = sum(s * c.bound**2 for s, c in zip(sigmas, system.constant_inputs))
    ultimate = gamma_w / alpha
    if impulse is None:
        V0 += system.initial.fast_level(P_f)
        kick, level = None, max(V0, ultimate)
    else:
        kick = impulse_kick(terms, P_x, P_f, impulse)
        level = (math.sqrt(max(V0, ultimate)) + kick) ** 2
    summary.update(c_max=c_max, ratios=ratios, V0=V0, ultimate=ultimate, kick=kick, level=level)
    ok_level = level < c_max
    if ok_fast and ok_mult and ok_M and ok_level:
        extra = "" if kick is None else f", impulse kick {kick:.4g} (level {level:.4g})"
        return True, (f"verified (alpha = {alpha:.4g}: V(0) = {V0:.4g}, ultimate {ultimate:.4g}"
                      f"{extra} < c_max = {c_max:.4g})"), summary
    return False, (f"re-check failed (margin/2 = {half:.3g}): lambda_max(M)={max_M:.3g}, "
                   f"lambda_max(F1)={max_fast:.3g}, multipliers >= 0: "
                   f"{ok_mult}, V(0)={V0:.4g}, ultimate={ultimate:.4g}, kick={kick}, "
                   f"c_max={c_max:.4g}"), summary
