"""The bounded LMI with an x-eta cross term, on an interval ``[a, b]`` of eps.

Why. The bounded LMI of :mod:`lrctl.stability.singular` uses a block-diagonal
``V = x^T P_x x + eta^T P_f eta``. Its derivative keeps the O(1) couplings of the estimate
errors into the slow state (``2 x^T P_x G eta3``) and can only dominate them with the fast
decay ``eta^T (P_f A_f + A_f^T P_f) eta / eps``; at some eps that is no longer enough, at any
rate alpha, although the system is stable well beyond (on ``analysis/certifiable.toml`` the
block-diagonal LMI is infeasible above eps ~ 0.09). A cross term ``2 x^T N eta`` adds
``2 x^T N A_f eta / eps`` to the derivative, of the same order as the fast decay, which can
reshape those couplings (with every column of ``N``, ``N A_f = -P_x G S`` cancels them: the
change of variables to the slow manifold). It must scale with eps to stay of order one, so
the Lyapunov function depends on eps::

    V_eps(x, eta) = x^T P x + 2 eps x^T N eta + eps eta^T Q eta

Its derivative along the system of :mod:`lrctl.stability.singular` at a fixed ``eps``, with
``zeta = (x, eta)``, ``P(eps) = [[P, eps N], [eps N^T, eps Q]]`` (so ``V = zeta^T P(eps)
zeta``) and the vector field ``(A_x x + G phi + G0 w, A_f eta / eps + F psi + F0 w)``, is
``2 zeta^T P(eps) (...)``: every entry is a polynomial in eps of degree at most two (the
``1/eps`` of the fast field meets the ``eps`` of ``P(eps)``; an exact coupling
``phi = (eps/b)^p g S v``, ``p <= 1``, adds one degree). With the S-procedure terms of the
norm bounds (gains at ``b``, valid for every ``eps <= b``) and the constant inputs, the
certificate's form is ``M(eps) = M0 + eps M1 + eps^2 M2``, affine in the decision variables.

The whole interval. On ``[a, b]`` the pair ``(eps, eps^2)`` lies in the triangle with
vertices ``(a, a^2)``, ``((a + b)/2, a b)``, ``(b, b^2)``: these are the Bernstein
coefficients of ``eps`` and ``eps^2`` on ``[a, b]`` (degree 2), so
``M(eps) = sum_j B_j(s) M(vertex_j)`` with Bernstein weights ``B_j(s) >= 0`` summing to
one. ``M <= 0`` at the three vertices therefore holds at every eps of ``[a, b]``: three LMIs,
no grid. (:func:`vertex_values`; :func:`bernstein_coefficients` recovers the same three
matrices from ``M`` evaluated at ``a``, the midpoint and ``b``, which is how the answer is
re-checked.)

The level. ``V_eps >= x^T (P - eps N Q^-1 N^T) x >= x^T P_s x`` with the Schur complement
``P_s = P - b N Q^-1 N^T`` (the smallest over the interval), so ``{V_eps <= c}`` lies in
Omega when ``{x^T P_s x <= c}`` does; ``P_s >= H_l`` for every domain factor is the LMI
``[[P - H_l, b N], [b N^T, b Q]] >= 0``. ``V_eps(0)`` is affine in eps (checked at ``a``
and ``b``); with an initial error that peaks the impulse split of
:mod:`lrctl.stability.singular` carries over unchanged (``|P(eps)^{1/2} [G; 0]|`` does not
depend on eps, ``|P(eps)^{1/2} [0; F]|^2 = eps |Q^{1/2} F|^2`` is largest at ``b``). So
``V_eps' <= -alpha V_eps + gamma_w`` on Omega keeps the trajectory in Omega at every eps of
``[a, b]``, exactly as for the block-diagonal LMI at one eps.

Each certificate covers its own interval: the block-diagonal one ``(0, a]``, this one
``[a, b]``, and together ``(0, b]``. :func:`extend` searches the largest ``b`` from
``a = `` the block-diagonal eps* (the same regula falsi on ``ln rho`` and the same search
over the rate alpha as :class:`~.bounded_lmi.BoundedSearch`); :func:`extended` returns the
block-diagonal certificate with it.

Cost. The cross term joins the x and eta blocks of the form, which CLARABEL's chordal
decomposition then cannot split into small cliques: a solve costs about 2-4 s on the plant
with ``N`` on four columns (:class:`CrossTermOptions`), about 10 s with all twelve, against
0.2-0.4 s for a block-diagonal solve. The extension therefore runs only when asked for
(``certificate.cross_term_solves``), with a budget of solves.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..bisection import log_illinois
from ..lmi import check_negative_definite, check_positive_definite
from ..matrices import frozen_matrix, symmetric
from .bounded_lmi import ALPHA_DECADES, BOUNDED_MARGIN, LEVEL_MARGIN, POSED_MARGIN, balance, solve_fast
from .lmi_form import LMICertificate, place_block, structure_key
from .problem import (SingularSystem, fast_rate_reason, impulse_gains, impulse_kick,
                      in_coordinates, level_in_domain, preconditioner)
from .rate_search import RateSearch, rate_bounds

__all__ = ["CrossTermCertificate", "CrossTermOptions", "bernstein_coefficients", "cross_form",
           "extend", "extended", "form_size", "recheck", "vertex_values"]

#: The extension's relative tolerance on b.
TOL = 0.01
#: First candidate: ``b = a * FIRST``; then growth by ``GROWTH`` until one fails.
FIRST = 1.1
GROWTH = 1.25
#: A chained piece's first candidate, from the end ``a`` of the last piece: ``b = a * CHAIN_FIRST``.
CHAIN_FIRST = 1.02


@dataclass(frozen=True)
class CrossTermOptions:
    """Whether and how :func:`extend` runs after the block-diagonal search.

    Attributes
    ----------
    max_solves : int
        LMI solves the extension may spend (the search over b and over alpha together;
        each solve costs several times a block-diagonal one: the cross term joins the x and
        eta blocks, which the solver's chordal decomposition then cannot split).
    columns : tuple of int or None
        The components of eta the cross term ``N`` acts on (its nonzero columns); None: all.
        Fewer columns keep the LMI sparse and the solves cheaper.
    progress : callable, optional
        ``progress(solves, max_solves)`` after each solve (for a progress bar).
    """

    max_solves: int
    columns: tuple | None = None
    progress: Callable[[int, int], None] | None = field(default=None, compare=False)

    def __post_init__(self):
        if not (isinstance(self.max_solves, int) and self.max_solves >= 1):
            raise ValueError(f"max_solves must be an integer >= 1, got {self.max_solves!r}")
        if self.columns is not None:
            columns = tuple(int(c) for c in self.columns)
            if not columns or len(set(columns)) != len(columns) or min(columns) < 0:
                raise ValueError(f"columns must be distinct indices >= 0, got {self.columns!r}")
            object.__setattr__(self, "columns", columns)


def vertex_values(a: float, b: float) -> tuple:
    """``((theta1, theta2), ...)``: the three vertices of the triangle that holds the curve
    ``(eps, eps^2)``, ``eps`` in ``[a, b]`` (the Bernstein coefficients of ``eps`` and
    ``eps^2`` on ``[a, b]``)."""
    return ((a, a * a), (0.5 * (a + b), a * b), (b, b * b))


def bernstein_coefficients(M_a, M_mid, M_b) -> tuple:
    """The Bernstein coefficients ``(C0, C1, C2)`` on ``[a, b]`` of a matrix polynomial of
    degree <= 2 from its values at ``a``, ``(a + b)/2`` and ``b``:
    ``M(mid) = C0/4 + C1/2 + C2/4``."""
    return M_a, 2.0 * M_mid - 0.5 * (M_a + M_b), M_b


@dataclass(frozen=True)
class _Piece:
    """One monomial of the form: ``coef eps^power alpha^rate block(P, N, Q, taus,
    sigmas)``, the block placed in the full form (numpy or cvxpy operands); ``coef``
    depends on b (gains, the input scaling), ``block`` only on the structure."""

    power: int
    rate: int
    coef: float
    block: object


def _pieces(system: SingularSystem, terms, b: float) -> tuple[list, np.ndarray]:
    """``(pieces, margins)``: the monomials of ``M(eps)`` (module docstring) and the
    diagonal the margin is scaled by, for the terms with a gain and the inputs with a bound.

    Rows: ``x``, ``eta``, then one block per non-exact term, then one per constant input.
    A fast input is scaled as ``u = b psi``, so that its coupling ``(eps/b) [N F; Q F]`` and
    its S-procedure term ``tau (b^2 g^2 |S v|^2 - |u|^2)`` are of order one (the margin of
    its rows is relative to ``max(1, (b g)^2)``, as in the block-diagonal LMI); an exact
    term is substituted (:mod:`.exact`) and has no row and no multiplier.
    """
    n, N = system.n, system.N
    x, eta = np.arange(n), np.arange(n, n + N)
    size = form_size(system, terms)
    A_x, A_f = system.A_x, system.A_f

    def place(block, rows, cols):
        return place_block(block, rows, cols, size)

    def sym(B):
        return B + B.T

    def coupling(enters, G, u):
        """``2 zeta^T P(eps) E u``: slow ``[P G; eps N^T G]``, fast ``(eps/b) [N G; Q G]``."""
        if enters == "slow":
            return [_Piece(0, 0, 1.0, lambda P, N_, Q, t, s: sym(place(P @ G, x, u))),
                    _Piece(1, 0, 1.0, lambda P, N_, Q, t, s: sym(place(N_.T @ G, eta, u)))]
        return [_Piece(1, 0, 1.0 / b, lambda P, N_, Q, t, s: sym(place(N_ @ G, x, u)
                                                              + place(Q @ G, eta, u)))]

    pieces = [
        _Piece(0, 0, 1.0, lambda P, N_, Q, t, s: place(P @ A_x + A_x.T @ P, x, x)
               + sym(place(N_ @ A_f, x, eta)) + place(Q @ A_f + A_f.T @ Q, eta, eta)),
        _Piece(1, 0, 1.0, lambda P, N_, Q, t, s: sym(place(A_x.T @ N_, x, eta))),
        _Piece(0, 1, 1.0, lambda P, N_, Q, t, s: place(P, x, x)),
        _Piece(1, 1, 1.0, lambda P, N_, Q, t, s: sym(place(N_, x, eta)) + place(Q, eta, eta)),
    ]
    margins = [1.0] * (n + N)
    start = n + N
    for i, term in enumerate(_active_terms(terms)):
        v = x if term.acts_on == "x" else eta
        S, G = term.selector, term.input_matrix
        if term.exact:   # phi = (eps/b)^p g S v, substituted
            c, p = term.gain / b**term.eps_power, term.eps_power
            if term.enters == "slow":
                pieces += [_Piece(p, 0, c, lambda P, N_, Q, t, s, G=G, S=S, v=v:
                                  sym(place(P @ G @ S, x, v))),
                           _Piece(p + 1, 0, c, lambda P, N_, Q, t, s, G=G, S=S, v=v:
                                  sym(place(N_.T @ G @ S, eta, v)))]
            else:
                pieces.append(_Piece(p + 1, 0, c, lambda P, N_, Q, t, s, G=G, S=S, v=v:
                                     sym(place(N_ @ G @ S, x, v) + place(Q @ G @ S, eta, v))))
            continue
        u = np.arange(start, start + G.shape[1])
        k = _tau_index(terms, i)
        g2 = ((1.0 if term.enters == "slow" else b) * term.gain) ** 2
        pieces += [_Piece(0, 0, g2, lambda P, N_, Q, t, s, S=S, v=v, k=k:
                          t[k] * place(S.T @ S, v, v)),
                   _Piece(0, 0, 1.0, lambda P, N_, Q, t, s, u=u, k=k:
                          -t[k] * place(np.eye(u.size), u, u))]
        pieces += coupling(term.enters, G, u)
        margins += [1.0 / max(1.0, g2)] * u.size
        start += u.size
    for k, c_in in enumerate(_active_inputs(system)):
        G = c_in.input_matrix
        u = np.arange(start, start + G.shape[1])
        pieces.append(_Piece(0, 0, 1.0, lambda P, N_, Q, t, s, u=u, k=k:
                             -s[k] * place(np.eye(u.size), u, u)))
        pieces += coupling(c_in.enters, G, u)
        margins += [1.0 / max(1.0, (_input_scale(c_in, b) * c_in.bound) ** 2)] * u.size
        start += u.size
    if max(p.power for p in pieces) > 2:   # the three vertices hold degree two only
        raise ValueError("an exact coupling of eps power > 1 makes M(eps) of degree > 2")
    return pieces, np.array(margins)


def _active_terms(terms) -> list:
    return [t for t in terms if t.gain > 0.0]


def _tau_index(terms, i: int) -> int:
    """The multiplier of the ``i``-th active term: its rank among the non-exact ones."""
    return sum(1 for t in _active_terms(terms)[:i] if not t.exact)


def _active_inputs(system: SingularSystem) -> list:
    return [c for c in system.constant_inputs if c.bound > 0.0]


def _input_scale(c_in, b: float) -> float:
    return 1.0 if c_in.enters == "slow" else b


def form_size(system: SingularSystem, terms) -> int:
    """Rows of ``M(eps)``: ``x``, ``eta``, the non-exact terms with a gain, the inputs
    with a bound."""
    return (system.n + system.N
            + sum(t.input_matrix.shape[1] for t in _active_terms(terms) if not t.exact)
            + sum(c.input_matrix.shape[1] for c in _active_inputs(system)))


def cross_form(system: SingularSystem, terms, P, N, Q, taus, sigmas, eps: float,
               alpha: float, b: float) -> np.ndarray:
    """``M(eps)`` of the module docstring in numpy: for
    ``y = (x, eta, u_i (non-exact terms), u_k (inputs))`` with ``u = phi`` (slow) or
    ``u = b psi`` (fast) and the exact terms substituted,
    ``y^T M y = V_eps' + alpha V_eps + sum_i tau_i (g_i^2 |S_i v|^2 - |u_i|^2)
    - sum_k sigma_k |u_k|^2`` (``g_i`` scaled like ``u_i``).

    ``taus`` and ``sigmas`` are those of the non-exact terms with a gain and of the inputs
    with a bound, in order; ``terms`` are the terms at ``b``.
    """
    pieces, _ = _pieces(system, terms, b)
    M = sum(p.coef * eps**p.power * alpha**p.rate * p.block(P, N, Q, taus, sigmas)
            for p in pieces)
    return 0.5 * (M + M.T)


@dataclass(frozen=True)
class CrossTermCertificate:
    """The certificate of :func:`extend` for the interval ``[a, b]`` of eps.

    Attributes
    ----------
    a, b : float
        The interval (``a``: the block-diagonal LMI's eps*, which covers ``(0, a]``).
    P_x, N, Q : ndarray
        ``V_eps = x^T P_x x + 2 eps x^T N eta + eps eta^T Q eta`` (in the system's own
        coordinates).
    rate : float
        ``alpha``.
    rho : float
        The level ratio ``(sqrt(max(V(0), gamma_w/alpha)) + kick)^2 / c_max`` (< 1).
    level : float
        ``c_max`` of the Schur complement ``P_x - b N Q^-1 N^T``.
    lambda_max_vertices : float
        The largest eigenvalue of the three Bernstein coefficients of ``M`` (margin-scaled;
        ``< -margin/2``).
    multipliers, input_multipliers : ndarray
        The S-procedure multipliers of the non-exact terms with a gain and of the inputs
        with a bound, in order, as :func:`cross_form` takes them (terms at ``b``).
    columns : tuple of int or None
        The eta components ``N`` acts on (None: all).
    solves : int
        LMI solves the extension spent.
    history : tuple of (b, certified, rho, rates tried)
        Every candidate ``b`` of the search.
    reason : str
    """

    a: float
    b: float
    P_x: np.ndarray
    N: np.ndarray
    Q: np.ndarray
    rate: float
    rho: float
    level: float
    lambda_max_vertices: float
    multipliers: np.ndarray
    input_multipliers: np.ndarray
    columns: tuple | None
    solves: int
    history: tuple
    reason: str

    def __post_init__(self):
        if not 0.0 < self.a < self.b:
            raise ValueError(f"need 0 < a < b, got [{self.a}, {self.b}]")
        if not self.rho < 1.0:
            raise ValueError(f"a certificate has rho < 1, got {self.rho}")
        for field in ("P_x", "N", "Q"):
            object.__setattr__(self, field, frozen_matrix(getattr(self, field), field))
        for field in ("multipliers", "input_multipliers"):
            values = np.array(getattr(self, field), dtype=float).reshape(-1)
            values.setflags(write=False)
            object.__setattr__(self, field, values)


class _CrossFamily:
    """The cvxpy problem of the module docstring for one term structure: ``M <= -m D`` at
    the three vertices, the containment LMIs, the levels; Parameters for everything that
    depends on ``(a, b, alpha)``, so that the problem is canonicalized once."""

    def __init__(self, system: SingularSystem, terms, margin: float, level_margin: float,
                 impulse: bool, columns: tuple | None):
        import cvxpy as cp

        n, N = system.n, system.N
        self.key = _structure(system, terms)
        size = form_size(system, terms)
        pieces, _ = _pieces(system, terms, 1.0)
        self.P = cp.Variable((n, n), symmetric=True)
        if columns is None:
            self.N = cp.Variable((n, N))
        else:   # N = N_J E_J: zero outside the columns, structurally (for the sparsity)
            if max(columns) >= N:
                raise ValueError(f"columns {columns} must be below N = {N}")
            E = np.zeros((len(columns), N))
            E[np.arange(len(columns)), columns] = 1.0
            self.N = cp.Variable((n, len(columns))) @ E
        self.Q = cp.Variable((N, N), symmetric=True)
        taus = sum(1 for t in _active_terms(terms) if not t.exact)
        self.taus = cp.Variable(taus, nonneg=True)
        self.sigmas = cp.Variable(len(_active_inputs(system)), nonneg=True)
        self.rho = cp.Variable(nonneg=True)
        self.coefs = cp.Parameter((3, len(pieces)))
        self.margins = cp.Parameter(size, nonneg=True)
        self.b = cp.Parameter(nonneg=True)
        self.ends = cp.Parameter(2, nonneg=True)         # (a, b) for V(0)
        self.alpha = cp.Parameter(nonneg=True)
        self.bounds_sq = cp.Parameter(len(_active_inputs(system)), nonneg=True)
        blocks = [p.block(self.P, self.N, self.Q, self.taus, self.sigmas) for p in pieces]
        constraints = [self.P >> margin * np.eye(n), self.Q >> margin * np.eye(N)]
        for v in range(3):
            M_v = sum(self.coefs[v, i] * B for i, B in enumerate(blocks))
            constraints.append(0.5 * (M_v + M_v.T) + cp.diag(self.margins) << 0)
        for f in system.domain:
            constraints.append(cp.bmat([[self.P - f.matrix, self.b * self.N],
                                        [self.b * self.N.T, self.b * self.Q]]) >> 0)
        x0 = system.initial.x0
        eta0 = np.zeros(N) if impulse else system.initial.eta0[0]
        if np.any(x0) or np.any(eta0):
            for j in range(2):
                constraints.append(x0 @ self.P @ x0 + self.ends[j] * (2.0 * x0 @ self.N @ eta0
                                                                      + eta0 @ self.Q @ eta0)
                                   <= (1.0 - level_margin) * self.rho)
        if _active_inputs(system):
            constraints.append(self.bounds_sq @ self.sigmas
                               <= (1.0 - level_margin) * self.alpha * self.rho)
        self.margin = margin
        self.problem = cp.Problem(cp.Minimize(self.rho), constraints)

    def set(self, system: SingularSystem, terms, a: float, b: float, alpha: float) -> None:
        pieces, margins = _pieces(system, terms, b)
        theta = [(1.0, t1, t2) for t1, t2 in vertex_values(a, b)]
        self.coefs.value = np.array([[p.coef * th[p.power] * alpha**p.rate for p in pieces]
                                     for th in theta])
        self.margins.value = self.margin * margins
        self.b.value, self.ends.value, self.alpha.value = b, np.array([a, b]), alpha
        self.bounds_sq.value = np.array([(_input_scale(c, b) * c.bound) ** 2
                                         for c in _active_inputs(system)])

    def point(self) -> tuple:
        """``(P, N, Q, taus, sigmas)`` of the solver's answer."""
        taus = np.asarray(self.taus.value, dtype=float).reshape(-1)
        sigmas = np.asarray(self.sigmas.value, dtype=float).reshape(-1)
        return (symmetric(self.P.value), np.asarray(self.N.value, dtype=float),
                symmetric(self.Q.value), taus, sigmas)


def _structure(system: SingularSystem, terms) -> tuple:
    return (structure_key(terms), tuple((t.gain > 0.0, t.exact, t.eps_power) for t in terms),
            tuple(c.bound > 0.0 for c in system.constant_inputs))


def recheck(system: SingularSystem, terms, point, a: float, b: float, alpha: float,
            margin: float, impulse) -> tuple[bool, dict]:
    """Re-check an answer with numpy: ``(ok, summary)``.

    ``M`` is evaluated at ``a``, the midpoint and ``b`` (:func:`cross_form`) and turned into
    its Bernstein coefficients (:func:`bernstein_coefficients`), each held below
    ``-margin/2`` in the margin's scaling; ``P``, ``Q`` and the Schur complement
    ``P - b N Q^-1 N^T`` positive definite; ``c_max`` from that complement; the level
    ``(sqrt(max(V(0), gamma_w/alpha)) + kick)^2 < c_max`` (``kick`` 0 without an impulse,
    ``V(0)`` the larger of its values at ``a`` and ``b``).
    """
    P, N, Q, taus, sigmas = point
    half = 0.5 * margin
    summary = dict(max_M=math.inf, rho=math.inf)
    ok_P, _ = check_positive_definite(P, half)
    ok_Q, _ = check_positive_definite(Q, half)
    if not (ok_P and ok_Q and np.all(taus >= 0.0) and np.all(sigmas >= 0.0)):
        return False, summary
    P_s = P - b * N @ np.linalg.solve(Q, N.T)
    ok_s, _ = check_positive_definite(P_s, 0.0)
    if not ok_s:
        return False, summary
    _, margins = _pieces(system, terms, b)
    scale = 1.0 / np.sqrt(margins)
    values = [cross_form(system, terms, P, N, Q, taus, sigmas, e, alpha, b)
              for e in (a, 0.5 * (a + b), b)]
    worst = max(float(check_negative_definite(C * scale[:, None] * scale[None, :], half)[1])
                for C in bernstein_coefficients(*values))
    c_max, ratios = level_in_domain(system.domain, P_s)
    x0, eta0 = system.initial.x0, system.initial.eta0[0]
    if impulse is None:
        V0 = max(float(x0 @ P @ x0 + e * (2.0 * x0 @ N @ eta0 + eta0 @ Q @ eta0)) for e in (a, b))
        kick = 0.0
    else:
        V0, kick = float(x0 @ P @ x0), impulse_kick(terms, P, b * Q, impulse)
    gamma_w = sum(s * (_input_scale(c, b) * c.bound) ** 2
                  for s, c in zip(sigmas, _active_inputs(system)))
    level = (math.sqrt(max(V0, gamma_w / alpha)) + kick) ** 2
    summary = dict(max_M=worst, c_max=c_max, ratios=ratios, V0=V0, ultimate=gamma_w / alpha,
                   kick=kick, level=level, rho=level / c_max if c_max > 0.0 else math.inf)
    return bool(worst < -half and level < c_max), summary


def balanced(system: SingularSystem, at: float) -> tuple[SingularSystem, dict]:
    """The same system with each non-exact term's input posed as ``a phi``: input matrix
    ``G / a``, gain ``a g`` (so ``(G / a)(a phi) = G phi`` and ``|a phi| <= a g |S v|``), with
    ``a = balance(g)`` of its gain at ``at`` (fixed, so the input matrices do not move with
    the interval's end), and ``{label: a}``.

    Why: the multiplier of a term with a tiny gain is about ``1/g`` in the plain posing, and
    CLARABEL stops short of it (as in the block-diagonal search,
    :func:`~.bounded_lmi.balance`). On analysis/certifiable.toml the plain posing certified
    [0.12, 0.1212] at rho 0.99 and nothing from 0.124, where the balanced one certifies
    [0.13, 0.1313] at rho 0.42. A multiplier ``tau'`` of the balanced term is ``tau' a^2`` of
    the plain one (:func:`extended` maps them back), so every certificate is re-checked on
    the system as it was given."""
    scales = {t.label: balance(t.gain) for t in system.terms_at(at) if t.gain > 0.0 and not t.exact}

    def terms(eps_bar):
        return [t if t.label not in scales else
                dataclasses.replace(t, input_matrix=t.input_matrix / scales[t.label],
                                    gain=t.gain * scales[t.label])
                for t in system.terms(eps_bar)]

    return dataclasses.replace(system, terms=terms), scales


def extend(system: SingularSystem, R_inv: np.ndarray, a: float, options: CrossTermOptions, *,
           eps_hi: float, impulse: bool, rate: float | None = None, first: float = FIRST,
           spent: int = 0) -> CrossTermCertificate | None:
    """The largest ``b`` (to :data:`TOL`, within the ``options.max_solves - spent`` solves
    left) whose interval ``[a, b]`` the cross-term LMI certifies; None when not even
    ``a * first`` is (or no solve is left).

    ``system`` is in the preconditioned coordinates ``x = R z`` of the block-diagonal
    search (``R_inv`` takes the certificate back). Margins, solver and the range of rates
    are the block-diagonal search's (:mod:`.bounded_lmi`); the search over alpha at the
    first candidate starts locally from ``rate`` (the block-diagonal certificate's) when
    given, globally otherwise.
    """
    margin, posed_margin, level_margin = BOUNDED_MARGIN, POSED_MARGIN, LEVEL_MARGIN
    budget = options.max_solves - spent
    log_alpha = rate_bounds(system.A_x, ALPHA_DECADES)
    state = dict(solves=0, family=None, best=None,
                 last_log=None if rate is None else math.log(rate))
    history = []

    def score(b: float) -> float:
        terms = system.terms_at(b)
        family = state["family"]
        if family is None or family.key != _structure(system, terms):
            family = state["family"] = _CrossFamily(system, terms, posed_margin, level_margin,
                                                    impulse, options.columns)
        gains = impulse_gains(system, terms, b) if impulse else None

        def at_rate(log_a):
            if state["solves"] >= budget:
                return math.inf, ("budget", "", None)
            alpha = math.exp(log_a)
            family.set(system, terms, a, b, alpha)
            outcome = solve_fast(family.problem, posed_margin)
            state["solves"] += 1
            if options.progress is not None:
                options.progress(spent + state["solves"], options.max_solves)
            if family.P.value is None or outcome.status not in ("optimal", "optimal_inaccurate"):
                return math.inf, (outcome.status, outcome.solver, None)
            point = family.point()
            ok, summary = recheck(system, terms, point, a, b, alpha, margin, gains)
            value = summary["rho"] if ok else max(summary["rho"], 1.0)
            return value, (outcome.status, outcome.solver,
                           (point, alpha, summary) if ok else None)

        rates = RateSearch(at_rate, *log_alpha)
        found = (rates.around(state["last_log"]) if state["last_log"] is not None else None)
        if found is None:
            found = rates.global_()
        best_log, value, (_, _, kept) = rates.best()
        certified = bool(found and kept is not None and value < 1.0)
        history.append((b, certified, value, len(rates.tried)))
        if math.isfinite(value):
            state["last_log"] = best_log
        if certified:
            state["best"] = (b, *kept)
            return min(math.log(value), -1e-12)
        return max(math.log(value), 0.0) if math.isfinite(value) else math.inf

    lo, f_lo, hi, f_hi = None, None, None, None
    b = min(a * first, eps_hi)
    while b > a and state["solves"] < budget:
        f = score(b)
        if f >= 0.0:
            hi, f_hi = b, f
            break
        lo, f_lo = b, f
        if b >= eps_hi:
            break
        b = min(b * GROWTH, eps_hi)
    if lo is None:
        return None
    converged = hi is None
    if hi is not None and state["solves"] < budget:
        bracket = log_illinois(score, lo, hi, f_lo=f_lo, f_hi=f_hi, rtol=TOL,
                               max_steps=budget)
        converged = bracket.converged
    b, (P, N, Q, taus, sigmas), alpha, summary = state["best"]
    reason = (f"largest certified b ({state['solves']} LMI solves)"
              + ("" if converged else "; the solve budget ended the search"))
    return CrossTermCertificate(a=a, b=b, P_x=R_inv.T @ P @ R_inv, N=R_inv.T @ N, Q=Q,
                                rate=alpha, rho=summary["rho"], level=summary["c_max"],
                                lambda_max_vertices=summary["max_M"], multipliers=taus,
                                input_multipliers=sigmas, columns=options.columns,
                                solves=state["solves"],
                                history=tuple(history), reason=reason)


def _plain_multipliers(piece: CrossTermCertificate, system: SingularSystem, scales: dict) -> CrossTermCertificate:
    """``piece`` found on :func:`balanced` ``system``, with its term multipliers mapped back
    to the plain posing (``tau = tau' a^2``, the terms at ``piece.b`` in order). A term with
    no scale (gain 0 where the balance was fixed, positive at ``piece.b``) was posed plainly."""
    a = np.array([scales.get(t.label, 1.0) for t in _active_terms(system.terms_at(piece.b)) if not t.exact])
    return dataclasses.replace(piece, multipliers=piece.multipliers * a**2)


def extended(system: SingularSystem, lmi: LMICertificate, options: CrossTermOptions, *,
             eps_hi: float) -> LMICertificate:
    """``lmi`` (the block-diagonal bounded certificate of ``system``) extended by
    :func:`extend` from its eps*, then chained: each further piece ``[b_k, b_(k+1)]`` has its
    own ``V_eps``, searched from the end of the last with a first step of
    :data:`CHAIN_FIRST`, until one certifies nothing or ``options.max_solves`` (for all the
    pieces together) is spent. Every piece is posed on the :func:`balanced` system and
    re-checked there; its multipliers are stored for ``system`` as given.

    Returns the same certificate with ``eps_star`` the end of the last piece, the first piece
    in ``extension`` and the others in ``chain``; ``lmi`` itself when nothing was certified,
    ``eps_hi`` was, or the extension certifies nothing beyond."""
    if not (system.bounded and lmi.feasible) or lmi.capped:
        return lmi
    beyond = fast_rate_reason(system.terms_at(lmi.eps_star))
    if beyond is not None:   # its form takes the fast part to be A_f alone
        return dataclasses.replace(lmi, reason=f"{lmi.reason}; the cross-term LMI was not run: "
                                               f"its form does not take {beyond}")
    R = preconditioner(system)
    R_inv = np.linalg.inv(R)
    posed, scales = balanced(in_coordinates(system, R), lmi.eps_star)
    impulse = bool(system.initial.peaking)
    pieces, spent, start, rate, first = [], 0, lmi.eps_star, lmi.rate, FIRST
    while spent < options.max_solves and start < eps_hi:
        piece = extend(posed, R_inv, start, options, eps_hi=eps_hi, impulse=impulse, rate=rate,
                       first=first, spent=spent)
        if piece is None:
            break
        pieces.append(_plain_multipliers(piece, system, scales))
        spent, start, rate, first = spent + piece.solves, piece.b, piece.rate, CHAIN_FIRST
    if not pieces:
        return lmi
    intervals = ", ".join(f"[{p.a:.6g}, {p.b:.6g}]" for p in pieces)
    ended = ("the solve budget ended the chain" if spent >= options.max_solves else
             "the next piece certified nothing")
    reason = (f"{lmi.reason}; extended to {pieces[-1].b:.6g} by the cross-term LMI on "
              f"{intervals} ({spent} LMI solves; {ended})")
    return dataclasses.replace(lmi, eps_star=pieces[-1].b, reason=reason, extension=pieces[0],
                               chain=tuple(pieces[1:]))
