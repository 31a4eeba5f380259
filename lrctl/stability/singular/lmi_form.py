"""What both LMI families share: the certificate type, one bisection step, the derivative
form rebuilt with numpy (the independent re-check of every solver answer) and the block
embedding used to pose it in cvxpy."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..matrices import frozen_matrix
from .problem import SingularSystem

@dataclass(frozen=True)
class BisectionStep:
    """One LMI solve of the bisection: the candidate, what the solver said, the verdict."""

    eps: float
    status: str
    solver: str
    certified: bool
    note: str


@dataclass(frozen=True)
class LMICertificate:
    """The LMI certificate for ``(0, eps_star]``.

    Attributes
    ----------
    eps_star : float
        Largest certified ``eps_bar`` (0.0 when none is).
    feasible : bool
    capped : bool
        True when ``eps_hi`` itself was certified.
    reason : str
    margin : float
        The margin ``m`` of the inequalities, in ``P_x`` and ``Q_f = P_f / eps_star``,
        re-checked with ``m/2`` (the bounded search poses them with ten times ``m``, see
        :data:`~.bounded_lmi.POSED_MARGIN`).
    solver : str
        Solver of the kept certificate ("" when none).
    P_x, P_f : ndarray or None
        The certificate ``V = x^T P_x x + eta^T P_f eta``.
    multipliers : tuple of (label, tau)
        S-procedure multipliers, one per term.
    lambda_max_derivative : float or None
        ``lambda_max(F(1/eps_star))`` of the derivative form, rebuilt with numpy.
    lambda_max_fast : float or None
        ``lambda_max(F1)`` of :func:`fast_part` (``P_f A_f + A_f^T P_f`` when no term enters
        at the fast rate): negative, so ``F1 <= 0``.
    lambda_min_P : float or None
        ``min(lambda_min(P_x), lambda_min(P_f))`` (``P_f`` scales with ``eps_star``).
    terms : tuple of NormBound
        The bounds at ``eps_star`` (for the report).
    history : tuple of BisectionStep
    bounded : bool
        The system has a domain; the fields below describe the invariance certificate
        (``lambda_max_derivative`` is then that of ``M``, in the normalized variables
        ``phi_i / k_i`` and ``w_k / b_k`` the LMI was posed in).
    rate : float or None
        ``alpha``: ``V' <= -alpha V + gamma_w`` on Omega.
    input_multipliers : tuple of (label, sigma)
        S-procedure multipliers of the constant inputs (``sigma_k (b_k^2 - |w_k|^2) >= 0``).
    level : float or None
        ``c_max = min_l c_l / r_l`` for the certificate's ``P_x`` (about 1 by construction).
    domain_ratios : tuple of (label, r_l)
    initial_level, ultimate_level : float or None
        ``V(0)`` (sup over the interval) and ``gamma_w / alpha``; certified when both are
        below ``level``.
    impulse_kick : float or None
        With an initial estimation error that peaks (Remark 1): the bound on the growth of
        ``sqrt(V)`` caused by the homogeneous fast solution; certified when
        ``(sqrt(max(V(0), gamma_w/alpha)) + impulse_kick)^2`` is below ``level``.
    configured : ~.configured.ConfiguredSolve or None
        The direct solve at the eps the search was asked about (bounded mode with
        ``eps_check``); None otherwise.
    extension : ~.cross_term.CrossTermCertificate or None
        The cross-term LMI's certificate of its first interval ``[a, b]``
        (:func:`~.cross_term.extended`, when it certified beyond the block-diagonal LMI):
        ``P_x``, ``P_f`` and the fields above then certify ``(0, a]``, the extension and
        ``chain`` the rest.
    chain : tuple of ~.cross_term.CrossTermCertificate
        Further cross-term pieces, each with its own Lyapunov function, each starting where
        the last ended; ``eps_star`` is the end of the last.
    """

    eps_star: float
    feasible: bool
    capped: bool
    reason: str
    margin: float
    solver: str
    P_x: np.ndarray | None
    P_f: np.ndarray | None
    multipliers: tuple
    lambda_max_derivative: float | None
    lambda_max_fast: float | None
    lambda_min_P: float | None
    terms: tuple
    history: tuple
    bounded: bool = False
    rate: float | None = None
    input_multipliers: tuple = ()
    level: float | None = None
    domain_ratios: tuple = ()
    initial_level: float | None = None
    ultimate_level: float | None = None
    impulse_kick: float | None = None
    configured: object | None = None
    extension: object | None = None
    chain: tuple = ()

    def __post_init__(self):
        if not self.eps_star >= 0.0 or self.feasible != (self.eps_star > 0.0):
            raise ValueError("feasible means eps_star > 0")
        pieces = ([] if self.extension is None else [self.extension]) + list(self.chain)
        if pieces and pieces[-1].b != self.eps_star:
            raise ValueError("with an extension, eps_star is the end of its last interval")
        if any(p.b != q.a for p, q in zip(pieces, pieces[1:])) or (self.chain and self.extension is None):
            raise ValueError("the chain's intervals must follow the extension's, end to start")
        if self.feasible and (self.P_x is None or self.P_f is None):
            raise ValueError("a feasible certificate carries P_x and P_f")
        for field in ("P_x", "P_f"):
            if getattr(self, field) is not None:
                object.__setattr__(self, field, frozen_matrix(getattr(self, field), field))


def embedding(terms, n: int, N: int):
    """Row blocks of the derivative form: x, eta, then one block per term."""
    offsets = np.cumsum([n + N] + [t.input_matrix.shape[1] for t in terms])
    return int(offsets[-1]), offsets[:-1]


def derivative_form(system: SingularSystem, terms, P_x, P_f, taus, eps: float, *,
                    sigmas=None, alpha: float = 0.0) -> np.ndarray:
    """The matrix ``F(1/eps)`` with ``V' + sum tau_i (k_i^2 |S_i v|^2 - |phi_i|^2) = w^T F w``.

    ``w = (x, eta, phi_1, ..., phi_q)``, ``F = F0 + (1/eps) F1``,
    ``F1 = diag(0, P_f A_f + A_f^T P_f, 0)``. Built with numpy alone, as the independent
    re-check of a solver answer.

    With ``sigmas`` (one per ``system.constant_inputs``) it is the bounded-mode ``M`` of the
    module docstring instead: ``w`` is extended by the constant inputs ``w_k``, and
    ``z^T M z = V' + alpha V - sum sigma_k |w_k|^2 + sum tau_i (...)``.
    """
    n, N = system.n, system.N
    size, offsets = embedding(terms, n, N)
    if sigmas is not None:
        consts = system.constant_inputs
        if len(sigmas) != len(consts):
            raise ValueError(f"need {len(consts)} sigmas, got {len(sigmas)}")
        F = derivative_form(system, terms, P_x, P_f, taus, eps)
        F[:n, :n] += alpha * P_x
        F[n:n + N, n:n + N] += alpha * P_f
        extra = sum(c.input_matrix.shape[1] for c in consts)
        M = np.zeros((size + extra, size + extra))
        M[:size, :size] = F
        start = size
        for c, sigma in zip(consts, sigmas):
            m = c.input_matrix.shape[1]
            rows = slice(0, n) if c.enters == "slow" else slice(n, n + N)
            P = P_x if c.enters == "slow" else P_f
            M[rows, start:start + m] = P @ c.input_matrix
            M[start:start + m, rows] = (P @ c.input_matrix).T
            M[start:start + m, start:start + m] = -sigma * np.eye(m)
            start += m
        return M
    F = np.zeros((size, size))
    F[:n, :n] = P_x @ system.A_x + system.A_x.T @ P_x
    F[n:n + N, n:n + N] = (P_f @ system.A_f + system.A_f.T @ P_f) / eps
    for term, tau, start in zip(terms, taus, offsets):
        m = term.input_matrix.shape[1]
        block = slice(0, n) if term.acts_on == "x" else slice(n, n + N)
        F[block, block] += tau * term.gain**2 * term.selector.T @ term.selector
        rows = slice(0, n) if term.enters == "slow" else slice(n, n + N)
        coupling = _coupling(term, P_x, P_f, eps)
        F[rows, start:start + m] += coupling
        F[start:start + m, rows] += coupling.T
        F[start:start + m, start:start + m] -= tau * np.eye(m)
    return F


def _coupling(term, P_x, P_f, eps: float) -> np.ndarray:
    """The block of ``V'`` between the state ``term`` enters and ``phi``: ``P_x G`` (slow),
    ``P_f F`` (fast: ``eta' += F phi``) or ``P_f E / eps`` (fast_rate: ``eps eta' += E phi``)."""
    if term.enters == "slow":
        return P_x @ term.input_matrix
    if term.enters == "fast":
        return P_f @ term.input_matrix
    return P_f @ term.input_matrix / eps


def fast_part(system: SingularSystem, terms, P_f, taus, eps: float) -> np.ndarray:
    """``F1``: the coefficient of ``1/eps`` in the derivative form, on ``(eta, phi_r)``.

    ``F1 = P_f A_f + A_f^T P_f`` when no term enters at the fast rate; each fast_rate term
    ``r`` (``eps eta' += E_r phi_r``, multiplier ``tau_r`` at ``eps``) adds its block
    ``[[t_r k_r^2 S_r^T S_r, P_f E_r], [E_r^T P_f, -t_r I]]`` with ``t_r = eps tau_r`` (the
    multiplier that keeps the form affine in ``1/eps`` is ``tau_r = t_r / eps``, ``t_r``
    fixed). ``F(1/eps') = F(1/eps) + (1/eps' - 1/eps) F1`` for the same ``t_r``, so
    ``F1 <= 0`` carries a certificate at ``eps`` to every ``eps' < eps``; the rows are
    ``eta`` then each fast_rate term's ``phi_r``, in the order of ``terms``.
    """
    N = system.N
    rate = [(t, tau) for t, tau in zip(terms, taus) if t.enters == "fast_rate"]
    size = N + sum(t.input_matrix.shape[1] for t, _ in rate)
    out = np.zeros((size, size))
    out[:N, :N] = P_f @ system.A_f + system.A_f.T @ P_f
    start = N
    for t, tau in rate:
        m = t.input_matrix.shape[1]
        out[:N, :N] += eps * tau * t.gain**2 * t.selector.T @ t.selector
        out[:N, start:start + m] = P_f @ t.input_matrix
        out[start:start + m, :N] = (P_f @ t.input_matrix).T
        out[start:start + m, start:start + m] = -eps * tau * np.eye(m)
        start += m
    return out


def place_block(block, rows, cols, size: int):
    """``block`` (numpy or cvxpy) embedded at ``rows`` x ``cols`` of a size x size matrix."""
    E_r = np.zeros((size, block.shape[0]))
    E_r[rows, np.arange(block.shape[0])] = 1.0
    E_c = np.zeros((size, block.shape[1]))
    E_c[cols, np.arange(block.shape[1])] = 1.0
    return E_r @ block @ E_c.T


def structure_key(terms) -> tuple:
    return tuple((t.enters, t.acts_on, t.input_matrix.shape, t.input_matrix.tobytes(),
                  t.selector.shape, t.selector.tobytes()) for t in terms)
