"""eps* for a singularly perturbed comparison system with norm-bounded couplings.

The system (analysis.md §5; Khalil, *Nonlinear Systems*, 3rd ed., §11.5) is::

    slow:   x'       = A_x x   + sum_i G_i phi_i          x in R^n   (e.g. n = 8: e, beta~)
    fast:   eps eta' = A_f eta + eps sum_j F_j psi_j      eta in R^N (e.g. N = 12: 4 channels)

with Hurwitz ``A_x`` and ``A_f`` (block-diagonal ``A0`` per observer channel for the
plant). Every coupling is a :class:`NormBound` ``|phi_i| <= k_i |S_i x|`` or
``|phi_i| <= k_i |S_i eta|``: ``S_i`` is a selector or weighting matrix acting on one of the
two states. A bound ``|w| <= b_x |x| + b_eta |eta|`` is written as two terms (``w`` split
into a part bounded by each), each with its own S-procedure multiplier.

The bounds may depend on eps (the slow system sees ``eta`` through ``(k1 eps^2, k2 eps, 1)``
in the validation case). A :class:`SingularSystem` therefore carries a callable
``terms(eps_bar)`` that returns terms valid for *every* ``eps`` in ``(0, eps_bar]``; the
gains must be nondecreasing in ``eps_bar`` (true whenever each gain is the supremum of the
bound over ``(0, eps_bar]``).

Two lower bounds on the true eps*:

- :func:`khalil_eps_star`: the scalar composite-Lyapunov bound
  ``eps* = alpha1 alpha2 / (alpha1 gamma + beta1 beta2)`` (Theorems 11.3/11.4);
- :func:`lmi_eps_star`: an S-procedure LMI with ``V = x^T P_x x + eta^T P_f eta`` whose
  feasibility at ``eps_bar`` certifies the whole interval ``(0, eps_bar]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..exceptions import ConfigError
from .lmi import check_negative_definite, check_positive_definite, solve_lmi
from .lyapunov import (LyapunovSolution, _check_hurwitz, _check_square, _symmetric,
                       lyapunov_solution)

_ENTERS = ("slow", "fast")
_ACTS_ON = ("x", "eta")
_METHODS = ("analytic", "sampled")


def _frozen_matrix(value, what: str) -> np.ndarray:
    M = np.array(value, dtype=float)
    if M.ndim != 2 or M.size == 0 or not np.all(np.isfinite(M)):
        raise ValueError(f"{what} must be a non-empty finite 2-D array, got shape {M.shape}")
    M.setflags(write=False)
    return M


@dataclass(frozen=True)
class NormBound:
    """One norm-bounded coupling ``|phi| <= gain * |selector @ v|``, ``v`` = x or eta.

    Attributes
    ----------
    label : str
        Short name, e.g. ``"phi_eta3"``.
    enters : {"slow", "fast"}
        The equation ``phi`` enters: ``x' += input_matrix @ phi`` (slow) or
        ``eta' += input_matrix @ phi`` (fast; the ``eps`` of ``eps eta'`` cancels).
    input_matrix : ndarray, shape (n, m) or (N, m)
        ``G_i`` or ``F_j``.
    acts_on : {"x", "eta"}
        The state the bound is in.
    selector : ndarray, shape (p, n) or (p, N)
        ``S_i``.
    gain : float
        ``k_i >= 0``.
    formula : str
        The bound in words, for the report.
    method : {"analytic", "sampled"}
        How the gain was obtained.
    """

    label: str
    enters: str
    input_matrix: np.ndarray
    acts_on: str
    selector: np.ndarray
    gain: float
    formula: str
    method: str

    def __post_init__(self):
        if self.enters not in _ENTERS:
            raise ValueError(f"{self.label}: enters must be one of {_ENTERS}")
        if self.acts_on not in _ACTS_ON:
            raise ValueError(f"{self.label}: acts_on must be one of {_ACTS_ON}")
        if self.method not in _METHODS:
            raise ValueError(f"{self.label}: method must be one of {_METHODS}")
        if not (math.isfinite(self.gain) and self.gain >= 0.0):
            raise ValueError(f"{self.label}: gain must be finite and >= 0, got {self.gain}")
        object.__setattr__(self, "gain", float(self.gain))
        object.__setattr__(self, "input_matrix",
                           _frozen_matrix(self.input_matrix, f"{self.label}: input_matrix"))
        object.__setattr__(self, "selector",
                           _frozen_matrix(self.selector, f"{self.label}: selector"))


@dataclass(frozen=True)
class SingularSystem:
    """The comparison system; see the module docstring.

    Attributes
    ----------
    A_x : ndarray, shape (n, n)
        Hurwitz slow matrix.
    A_f : ndarray, shape (N, N)
        Hurwitz fast matrix.
    terms : callable
        ``terms(eps_bar) -> sequence of NormBound``, valid for every ``eps`` in
        ``(0, eps_bar]``, with gains nondecreasing in ``eps_bar``. Use :meth:`terms_at`,
        which checks the shapes.
    name : str
        Used in messages.
    """

    A_x: np.ndarray
    A_f: np.ndarray
    terms: Callable[[float], Sequence[NormBound]]
    name: str = "comparison system"

    def __post_init__(self):
        for field in ("A_x", "A_f"):
            A = _check_square(getattr(self, field), field)
            _check_hurwitz(A, field)
            A = A.copy()
            A.setflags(write=False)
            object.__setattr__(self, field, A)
        if not callable(self.terms):
            raise TypeError("terms must be callable: terms(eps_bar) -> sequence of NormBound")

    @property
    def n(self) -> int:
        """Dimension of the slow state."""
        return self.A_x.shape[0]

    @property
    def N(self) -> int:
        """Dimension of the fast state."""
        return self.A_f.shape[0]

    def terms_at(self, eps_bar: float) -> tuple[NormBound, ...]:
        """``terms(eps_bar)`` as a tuple, each term's shapes checked against ``n`` and ``N``."""
        terms = tuple(self.terms(eps_bar))
        for term in terms:
            rows = self.n if term.enters == "slow" else self.N
            cols = self.n if term.acts_on == "x" else self.N
            if term.input_matrix.shape[0] != rows or term.selector.shape[1] != cols:
                raise ConfigError(
                    term.label, f"input_matrix {term.input_matrix.shape} must have {rows} rows "
                                f"and selector {term.selector.shape} {cols} columns")
        return terms


# --------------------------------------------------------------------------- Khalil


@dataclass(frozen=True)
class KhalilBound:
    """Khalil's scalar bound, with every constant it is made of.

    ``V = x^T P_x x`` and ``W = eta^T P_f eta`` solve the Lyapunov equations with ``-I``,
    ``psi1 = |x|``, ``psi2 = |eta|``; each term contributes ``c = 2 ||P M|| k ||S||``
    (``P``, ``M`` its equation's Lyapunov and input matrices) to one of
    ``alpha1 = 1 - sum c`` (slow, on x), ``beta1`` (slow, on eta), ``beta2`` (fast, on x)
    or ``gamma`` (fast, on eta); ``alpha2 = 1``.

    Attributes
    ----------
    eps_star : float
        Every ``eps < eps_star`` is certified (0 when none is).
    feasible : bool
    capped : bool
        True when the bound reached ``eps_hi`` and was stopped there.
    alpha1, alpha2, beta1, beta2, gamma : float
        The constants, evaluated with ``terms(eps_star)``.
    d : float
        The optimal weight ``beta1 / (beta1 + beta2)`` of ``nu = (1 - d) V + d W`` (a limit
        when it is 0 or 1; 0.5 when both betas vanish and any weight works).
    contributions : tuple of (label, role, c)
    terms : tuple of NormBound
        The bounds it was computed from (for the report).
    P_x, P_f : LyapunovSolution
    message : str
    """

    eps_star: float
    feasible: bool
    capped: bool
    alpha1: float
    alpha2: float
    beta1: float
    beta2: float
    gamma: float
    d: float
    contributions: tuple
    terms: tuple
    P_x: LyapunovSolution
    P_f: LyapunovSolution
    message: str

    def __post_init__(self):
        if not self.eps_star >= 0.0 or self.feasible != (self.eps_star > 0.0):
            raise ValueError("feasible means eps_star > 0")
        if min(self.beta1, self.beta2, self.gamma) < 0.0 or not 0.0 <= self.d <= 1.0:
            raise ValueError("beta1, beta2, gamma must be >= 0 and d in [0, 1]")


_ROLES = {("slow", "x"): "alpha1", ("slow", "eta"): "beta1",
          ("fast", "x"): "beta2", ("fast", "eta"): "gamma"}


def _khalil_constants(terms, P_x: np.ndarray, P_f: np.ndarray):
    sums = {"alpha1": 0.0, "beta1": 0.0, "beta2": 0.0, "gamma": 0.0}
    contributions = []
    for term in terms:
        P = P_x if term.enters == "slow" else P_f
        c = (2.0 * np.linalg.norm(P @ term.input_matrix, 2) * term.gain
             * np.linalg.norm(term.selector, 2))
        role = _ROLES[term.enters, term.acts_on]
        sums[role] += c
        contributions.append((term.label, role, float(c)))
    alpha1, alpha2 = 1.0 - sums["alpha1"], 1.0
    beta1, beta2, gamma = sums["beta1"], sums["beta2"], sums["gamma"]
    if alpha1 <= 0.0:
        bound = 0.0
    else:
        denominator = alpha1 * gamma + beta1 * beta2
        bound = math.inf if denominator == 0.0 else alpha1 * alpha2 / denominator
    d = beta1 / (beta1 + beta2) if beta1 + beta2 > 0.0 else 0.5
    return bound, dict(alpha1=alpha1, alpha2=alpha2, beta1=beta1, beta2=beta2, gamma=gamma,
                       d=d, contributions=tuple(contributions))


def khalil_eps_star(system: SingularSystem, *, eps_hi: float = 1.0, eps_lo: float | None = None,
                    rtol: float = 1e-6) -> KhalilBound:
    """Khalil's composite-Lyapunov bound, at the fixed point of its eps-dependent bounds.

    With constants evaluated from ``terms(eps)`` the bound is
    ``f(eps) = alpha1 alpha2 / (alpha1 gamma + beta1 beta2)`` (0 when ``alpha1 <= 0``);
    ``f`` is nonincreasing because the gains are nondecreasing. The result is the largest
    ``eps`` (to ``rtol``, by bisection on a log scale) with ``eps <= f(eps)``: since
    ``terms(eps)`` holds on ``(0, eps]``, Khalil's condition ``eps' < f`` holds for every
    ``eps' < eps``.

    Parameters
    ----------
    system : SingularSystem
    eps_hi : float, optional
        Largest eps considered; a bound beyond it is reported as ``eps_hi`` (``capped``).
    eps_lo : float, optional
        Smallest eps considered (default ``1e-9 * eps_hi``); below it, "not certified".
    rtol : float, optional
        Relative bisection tolerance.

    Returns
    -------
    KhalilBound
        Never raises for an uncertifiable system: ``eps_star = 0`` with the reason.
    """
    eps_lo = 1e-9 * eps_hi if eps_lo is None else eps_lo
    if not 0.0 < eps_lo < eps_hi:
        raise ConfigError("eps_lo", f"need 0 < eps_lo < eps_hi, got {eps_lo}, {eps_hi}")
    P_x = lyapunov_solution(system.A_x, name="A_x")
    P_f = lyapunov_solution(system.A_f, name="A_f")

    def evaluate(eps):
        terms = system.terms_at(eps)
        bound, constants = _khalil_constants(terms, P_x.P, P_f.P)
        return bound, constants, terms

    def result(eps, constants, terms, feasible, capped, message):
        return KhalilBound(eps_star=eps if feasible else 0.0, feasible=feasible, capped=capped,
                           terms=terms, P_x=P_x, P_f=P_f, message=message, **constants)

    bound, constants, terms = evaluate(eps_hi)
    if eps_hi <= bound:
        return result(eps_hi, constants, terms, True, True,
                      f"bound {bound:.6g} >= eps_hi; capped at eps_hi")
    lo = eps_lo
    bound, constants, terms = evaluate(lo)
    if lo > bound:
        why = "alpha1 <= 0: the slow x-couplings alone defeat V" if constants["alpha1"] <= 0.0 \
            else f"bound {bound:.6g} < eps_lo {lo:.6g}"
        return result(lo, constants, terms, False, False, f"not certified: {why}")
    hi = eps_hi
    while hi / lo > 1.0 + rtol:
        mid = math.sqrt(lo * hi)
        mid_bound, mid_constants, mid_terms = evaluate(mid)
        if mid <= mid_bound:
            lo, bound, constants, terms = mid, mid_bound, mid_constants, mid_terms
        else:
            hi = mid
    return result(lo, constants, terms, True, False,
                  f"fixed point eps <= f(eps): f({lo:.6g}) = {bound:.6g}")


# --------------------------------------------------------------------------- LMI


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
        The margin ``m`` of the posed inequalities, in ``P_x`` and ``Q_f = P_f / eps_star``
        (re-checked with ``m/2``).
    solver : str
        Solver of the kept certificate ("" when none).
    P_x, P_f : ndarray or None
        The certificate ``V = x^T P_x x + eta^T P_f eta``.
    multipliers : tuple of (label, tau)
        S-procedure multipliers, one per term.
    lambda_max_derivative : float or None
        ``lambda_max(F(1/eps_star))`` of the derivative form, rebuilt with numpy.
    lambda_max_fast : float or None
        ``lambda_max(P_f A_f + A_f^T P_f)``: negative, so ``F1 <= 0``.
    lambda_min_P : float or None
        ``min(lambda_min(P_x), lambda_min(P_f))`` (``P_f`` scales with ``eps_star``).
    terms : tuple of NormBound
        The bounds at ``eps_star`` (for the report).
    history : tuple of BisectionStep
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

    def __post_init__(self):
        if not self.eps_star >= 0.0 or self.feasible != (self.eps_star > 0.0):
            raise ValueError("feasible means eps_star > 0")
        if self.feasible and (self.P_x is None or self.P_f is None):
            raise ValueError("a feasible certificate carries P_x and P_f")
        for field in ("P_x", "P_f"):
            if getattr(self, field) is not None:
                object.__setattr__(self, field, _frozen_matrix(getattr(self, field), field))


def _embedding(terms, n: int, N: int):
    """Row blocks of the derivative form: x, eta, then one block per term."""
    offsets = np.cumsum([n + N] + [t.input_matrix.shape[1] for t in terms])
    return int(offsets[-1]), offsets[:-1]


def derivative_form(system: SingularSystem, terms, P_x, P_f, taus, eps: float) -> np.ndarray:
    """The matrix ``F(1/eps)`` with ``V' + sum tau_i (k_i^2 |S_i v|^2 - |phi_i|^2) = w^T F w``.

    ``w = (x, eta, phi_1, ..., phi_q)``, ``F = F0 + (1/eps) F1``,
    ``F1 = diag(0, P_f A_f + A_f^T P_f, 0)``. Built with numpy alone, as the independent
    re-check of a solver answer.
    """
    n, N = system.n, system.N
    size, offsets = _embedding(terms, n, N)
    F = np.zeros((size, size))
    F[:n, :n] = P_x @ system.A_x + system.A_x.T @ P_x
    F[n:n + N, n:n + N] = (P_f @ system.A_f + system.A_f.T @ P_f) / eps
    for term, tau, start in zip(terms, taus, offsets):
        m = term.input_matrix.shape[1]
        block = slice(0, n) if term.acts_on == "x" else slice(n, n + N)
        F[block, block] += tau * term.gain**2 * term.selector.T @ term.selector
        rows = slice(0, n) if term.enters == "slow" else slice(n, n + N)
        P = P_x if term.enters == "slow" else P_f
        F[rows, start:start + m] += P @ term.input_matrix
        F[start:start + m, rows] += (P @ term.input_matrix).T
        F[start:start + m, start:start + m] -= tau * np.eye(m)
    return F


class _Family:
    """The LMI family for one term structure, in the scaled variable ``Q_f = P_f / eps_bar``.

    With ``P_f = eps_bar Q_f`` the fast block ``(1/eps_bar) (P_f A_f + A_f^T P_f)`` becomes
    ``Q_f A_f + A_f^T Q_f`` and the fast couplings ``eps_bar Q_f F_j``: every entry stays
    O(1) however small ``eps_bar`` is (posed in ``P_f`` the problem reaches entries of
    order ``1/eps_bar`` and solvers turn inaccurate). The problem is homogeneous, so
    normalizing ``Q_f >> m I`` instead of ``P_f >> m I`` changes nothing but the scale.
    ``eps_bar`` and the ``k_i^2`` are cvxpy parameters: a bisection re-solves without
    rebuilding (DPP cache).
    """

    def __init__(self, system: SingularSystem, terms, margin: float):
        import cvxpy as cp

        n, N = system.n, system.N
        size, offsets = _embedding(terms, n, N)
        self.key = _structure(terms)
        self.P_x = cp.Variable((n, n), symmetric=True)
        self.Q_f = cp.Variable((N, N), symmetric=True)
        self.taus = cp.Variable(len(terms), nonneg=True)
        self.eps = cp.Parameter(nonneg=True)
        self.gains_sq = cp.Parameter(len(terms), nonneg=True)

        def place(block, rows, cols):
            E_r = np.zeros((size, block.shape[0]))
            E_r[rows, np.arange(block.shape[0])] = 1.0
            E_c = np.zeros((size, block.shape[1]))
            E_c[cols, np.arange(block.shape[1])] = 1.0
            return E_r @ block @ E_c.T

        x_idx, eta_idx = np.arange(n), np.arange(n, n + N)
        fast = self.Q_f @ system.A_f + system.A_f.T @ self.Q_f
        F = place(self.P_x @ system.A_x + system.A_x.T @ self.P_x, x_idx, x_idx)
        F = F + place(fast, eta_idx, eta_idx)
        for i, (term, start) in enumerate(zip(terms, offsets)):
            m = term.input_matrix.shape[1]
            phi_idx = np.arange(start, start + m)
            idx = x_idx if term.acts_on == "x" else eta_idx
            S_sq = place(term.selector.T @ term.selector, idx, idx)
            F = F + self.gains_sq[i] * self.taus[i] * S_sq
            if term.enters == "slow":
                coupling = place(self.P_x @ term.input_matrix, x_idx, phi_idx)
            else:
                coupling = self.eps * place(self.Q_f @ term.input_matrix, eta_idx, phi_idx)
            F = F + coupling + coupling.T - self.taus[i] * place(np.eye(m), phi_idx, phi_idx)
        F = 0.5 * (F + F.T)
        # A pure feasibility problem: an objective (e.g. min t with P << t I) doubles the
        # interior-point iterations, and the re-check at m/2 already guards the scale.
        # F1 << -m I is not posed separately: the eta block of F << -m I is
        # Q_f A_f + A_f^T Q_f + (PSD multiplier terms) << -m I, which implies it.
        self.problem = cp.Problem(cp.Minimize(0), [
            self.P_x >> margin * np.eye(n), self.Q_f >> margin * np.eye(N),
            F << -margin * np.eye(size),
        ])


def _structure(terms) -> tuple:
    return tuple((t.enters, t.acts_on, t.input_matrix.shape, t.input_matrix.tobytes(),
                  t.selector.shape, t.selector.tobytes()) for t in terms)


def _verify(system, terms, P_x, P_f, taus, eps, margin):
    """Re-check a solver point with eigvalsh; returns (ok, note, eigenvalue summary).

    The margins were posed on ``P_x`` and ``Q_f = P_f / eps``; they are re-checked there, at
    half their size, with ``F`` rebuilt by :func:`derivative_form` from ``P_f`` itself.
    """
    half = 0.5 * margin
    fast = P_f @ system.A_f + system.A_f.T @ P_f
    ok_x, min_x = check_positive_definite(P_x, half)
    ok_f, min_f = check_positive_definite(P_f / eps, half)
    ok_fast, max_fast = check_negative_definite(fast / eps, half)
    ok_tau = bool(np.all(taus >= 0.0))
    ok_F, max_F = check_negative_definite(derivative_form(system, terms, P_x, P_f, taus, eps), half)
    summary = (max_F, eps * max_fast, min(min_x, eps * min_f))
    if ok_x and ok_f and ok_fast and ok_tau and ok_F:
        return True, "verified", summary
    return False, (f"re-check failed (need margin/2 = {half:.3g}): lambda_min(P_x)={min_x:.3g}, "
                   f"lambda_min(P_f/eps)={min_f:.3g}, lambda_max(F)={max_F:.3g}, "
                   f"lambda_max(P_f A_f + A_f^T P_f)/eps={max_fast:.3g}, "
                   f"min tau={np.min(taus) if taus.size else 0.0:.3g}"), summary


def lmi_eps_star(system: SingularSystem, *, eps_hi: float = 1.0, tol: float = 0.01,
                 eps_lo: float | None = None, margin: float = 1.0,
                 max_steps: int = 25) -> LMICertificate:
    """The largest ``eps_bar`` whose LMI certifies every ``eps`` in ``(0, eps_bar]``.

    For a candidate ``eps_bar`` the variables are ``P_x >> 0``, ``P_f >> 0`` (so
    ``V = x^T P_x x + eta^T P_f eta``) and one multiplier ``tau_i >= 0`` per term, for the
    S-procedure ``tau_i (k_i^2 |S_i v|^2 - |phi_i|^2) >= 0``. With ``mu = 1/eps`` the
    derivative form is ``F(mu) = F0 + mu F1`` (:func:`derivative_form`), and the LMI asks
    ``F(1/eps_bar) << 0``. That includes ``P_f A_f + A_f^T P_f << 0``, i.e. ``F1 <= 0``
    strictly: the eta block of ``F`` is ``(1/eps_bar) (P_f A_f + A_f^T P_f)`` plus positive
    semidefinite multiplier terms, and every principal block of a negative definite matrix
    is negative definite. ``F1 <= 0`` is re-checked by eigenvalues with the rest. (Posed
    with margin ``m`` in the scaled variable ``Q_f = P_f / eps_bar``: see ``margin``.)

    Why one LMI covers the interval: for ``eps <= eps_bar``, ``mu >= 1/eps_bar`` and
    ``F1 <= 0`` give ``F(mu) <= F(1/eps_bar)``, and ``terms(eps_bar)`` bounds every such
    ``eps`` (the gains are nondecreasing). So the same ``V`` decreases along every system
    in the family with ``eps`` in ``(0, eps_bar]`` -- the whole interval, not a grid of it.
    For the same reason the certified set is an interval, which makes bisection exact.

    Khalil's certificate is a feasible point of this family: ``P = diag((1-d) P_x, d P_f)``
    with multipliers from Young's inequality at a common ratio reproduces his 2x2
    condition term by term (each term acts on x or on eta alone, which
    :class:`NormBound` enforces). So, up to ``tol`` and solver accuracy,
    ``lmi_eps_star >= khalil_eps_star`` for the same system and ``eps_hi``.

    Parameters
    ----------
    system : SingularSystem
    eps_hi : float, optional
        Largest candidate; certified, it is returned with ``capped=True``.
    tol : float, optional
        Relative tolerance of the log-scale bisection.
    eps_lo : float, optional
        Smallest candidate (default ``1e-6 * eps_hi``); if it is not certified the result
        is infeasible.
    margin : float, optional
        ``m`` of the strict inequalities ``P_x >> m I``, ``Q_f >> m I``, ``F << -m I``
        (hence ``Q_f A_f + A_f^T Q_f << -m I``). The problem is homogeneous, so ``m`` is a
        normalization; answers are re-checked with eigvalsh at ``m/2`` (``P_x``, ``Q_f``,
        ``F`` and ``Q_f A_f + A_f^T Q_f``), which leaves room for solver tolerances.
    max_steps : int, optional
        Cap on the number of LMI solves.

    Returns
    -------
    LMICertificate
        Infeasibility is a result (``eps_star = 0.0`` with the reason), never an exception.
        A step counts as certified only if the solver says "optimal" *and* the numpy
        re-check of :func:`derivative_form` passes.

    Raises
    ------
    SolverError
        Only when every solver fails to run on a step.
    """
    eps_lo = 1e-6 * eps_hi if eps_lo is None else eps_lo
    if not 0.0 < eps_lo < eps_hi:
        raise ConfigError("eps_lo", f"need 0 < eps_lo < eps_hi, got {eps_lo}, {eps_hi}")
    if not tol > 0.0:
        raise ConfigError("tol", f"must be > 0, got {tol}")
    family = None
    history = []
    best = None

    def attempt(eps):
        nonlocal family, best
        terms = system.terms_at(eps)
        if family is None or family.key != _structure(terms):
            family = _Family(system, terms, margin)
        family.eps.value = eps
        family.gains_sq.value = np.array([t.gain**2 for t in terms])
        outcome = solve_lmi(family.problem, margin=margin)
        certified, note = False, outcome.message
        if outcome.feasible:
            P_x, P_f = _symmetric(family.P_x.value), eps * _symmetric(family.Q_f.value)
            taus = np.asarray(family.taus.value, dtype=float).reshape(-1)
            certified, check, summary = _verify(system, terms, P_x, P_f, taus, eps, margin)
            note = f"{outcome.message}; {check}"
            if certified:
                best = dict(eps=eps, solver=outcome.solver, P_x=P_x, P_f=P_f, taus=taus,
                            terms=terms, summary=summary)
        history.append(BisectionStep(eps, outcome.status, outcome.solver, certified, note))
        return certified

    def result(capped, reason):
        if best is None:
            return LMICertificate(0.0, False, False, reason, margin, "", None, None, (), None,
                                  None, None, (), tuple(history))
        max_F, max_fast, min_P = best["summary"]
        return LMICertificate(
            eps_star=best["eps"], feasible=True, capped=capped, reason=reason, margin=margin,
            solver=best["solver"], P_x=best["P_x"], P_f=best["P_f"],
            multipliers=tuple((t.label, float(tau)) for t, tau in zip(best["terms"], best["taus"])),
            lambda_max_derivative=max_F, lambda_max_fast=max_fast, lambda_min_P=min_P,
            terms=best["terms"], history=tuple(history))

    if attempt(eps_hi):
        return result(True, "eps_hi itself is certified; capped at eps_hi")
    if not attempt(eps_lo):
        return result(False, f"not certified even at eps_lo = {eps_lo:.3g}: "
                             f"{history[-1].status} ({history[-1].note})")
    lo, hi = eps_lo, eps_hi
    while hi / lo > 1.0 + tol and len(history) < max_steps:
        mid = math.sqrt(lo * hi)
        if attempt(mid):
            lo = mid
        else:
            hi = mid
    bracket = "" if hi / lo <= 1.0 + tol else f" (max_steps reached; bracket [{lo:.6g}, {hi:.6g}])"
    return result(False, f"largest certified eps_bar; the next candidate {hi:.6g} failed{bracket}")
