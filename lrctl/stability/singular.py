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

Non-vanishing inputs and the domain (the *bounded* mode)
--------------------------------------------------------
For the real plant the bounds hold only on a set ``Omega`` of the slow state, and some
inputs do not vanish at the origin (the disturbance derivatives)::

    x'       = A_x x   + sum_i G_i phi_i       + sum_k G0_k w_k
    eps eta' = A_f eta + eps sum_j F_j psi_j   + eps sum_k F0_k w_k,     |w_k| <= b_k
    Omega    = intersection over l of {x : (S_l x)^T W_l (S_l x) <= c_l}

(:class:`ConstantBound`, :class:`DomainFactor`). Exponential stability of the vanishing
part is then not enough for Theorem 1: the trajectory has to *stay in Omega*, where the
bounds hold, although the ``w_k`` keep pushing it. A :class:`SingularSystem` with a
``domain`` (and then an ``initial`` condition, :class:`InitialCondition`) is certified in
this sense by both engines, and only in this sense; without a domain nothing changes (the
validation case of :mod:`lrctl.stability.validation` takes exactly the old code path).

*The LMI* (:func:`lmi_eps_star`). A certificate at ``eps_bar`` (``mu_bar = 1/eps_bar``) is
``(P_x, P_f, tau_i >= 0, sigma_k >= 0)`` and a rate ``alpha > 0`` with ::

    M(mu_bar) = [ F(mu_bar) + alpha diag(P_x, P_f, 0)    C_w              ]  <= 0
                [ C_w^T                                  -diag(sigma_k I) ]
    P_x >= S_l^T W_l S_l / c_l                  for every l
    V(0) = x0^T P_x x0 + sup_{eps in (0, eps_bar]} eta0(eps)^T P_f eta0(eps) < 1
    gamma_w = sum_k sigma_k b_k^2 < alpha

where ``F`` is the derivative form of :func:`derivative_form` and ``C_w`` holds
``P_x G0_k`` in the x rows and ``P_f F0_k`` in the eta rows (the ``eps`` of ``eps eta'``
cancels). Along the system, with ``z = (x, eta, phi, w)``,
``z^T M z = V' + alpha V - sum_k sigma_k |w_k|^2 + sum_i tau_i (k_i^2 |S_i v|^2 - |phi_i|^2)``,
so while ``x`` is in Omega (where the S-procedure terms are >= 0 and ``|w_k| <= b_k``)::

    V' <= -alpha V + gamma_w,    hence    V(t) <= max(V(0), gamma_w / alpha) < 1

(comparison lemma). The second condition says ``{x^T P_x x <= 1}`` lies in Omega, and
``x^T P_x x <= V``, so ``x(t)`` stays in the closed set ``{x^T P_x x <= max(...)}`` strictly
inside Omega: by continuity it never reaches Omega's boundary, and the bounds hold for all
``t``. ``V`` then enters ``{V <= gamma_w / alpha}`` at rate ``alpha``: the O(eps) ultimate
bound (``gamma_w`` is O(eps) for a fast input, since ``sigma_k`` must dominate
``|P_f F0_k|^2 / (mu ...)``).

It is still affine in ``mu`` with ``M(mu) = M0 + mu M1``, ``M1 = diag(0, P_f A_f + A_f^T P_f,
0, 0) <= 0`` (implied by the eta block of ``M <= 0`` and re-checked), so
``M(mu) <= M(mu_bar)`` for every ``eps <= eps_bar``; ``terms(eps_bar)`` bounds every such
eps, ``b_k`` and Omega do not depend on eps, and ``V(0)`` is a sup over the interval. One
certificate covers ``(0, eps_bar]``, and the certified set is an interval (bisection is
exact). ``alpha`` multiplies ``P`` (bilinear), so it is searched: a log grid below
``alpha_max = 2 min(-Re eig(A_x))`` (necessary: the x block of ``M <= 0`` makes
``A_x + alpha/2 I`` Hurwitz), led by Khalil's rate at ``eps_bar`` so that Khalil's
certificate is always among the candidates.

This contains the simpler form ``F(mu_bar) <= -diag(m_x I, mu_bar m_f I, 0)``,
``P_f A_f + A_f^T P_f <= -m_f I``, which gives
``V' <= -m_x |x|^2 - mu m_f |eta|^2 + 2 |P_f F0 w| |eta| <= -V/nu + eps K`` with
``nu = max(lambda_max(P_x)/m_x, 2 eps lambda_max(P_f)/m_f)``, ``K = 2 b^2 ||P_f F0||^2 / m_f``:
it is the point ``alpha = 1/nu`` with ``sigma`` from Young's inequality, and the S-procedure
does not lose Young's factor 2.

*Shape of P_x.* There is no objective. The containment ``{x^T P_x x <= 1}`` in Omega is a
constraint of the LMI, not a consequence checked afterwards, so a ``P_x`` that is badly
shaped for Omega (``r_l = lambda_max(P_x^{-1/2} S_l^T W_l S_l P_x^{-1/2})`` large) is
simply infeasible, and every ``P_x`` the solver may return is as good as any other. The
answer is re-checked by eigenvalues: ``c_max = min_l c_l / r_l`` from the returned ``P_x``,
and the certificate is held to ``max(V(0), gamma_w / alpha) < c_max``. (The LMI is solved in
coordinates ``x = R z``, ``R = (sum_l S_l^T W_l S_l / c_l)^{-1/2}``, in which Omega is O(1)
in every direction; the certificate is coordinate-free.)

*The initial fast state.* ``eta0(eps) = sum_k eps^{-k} eta0_k``: for an EHGO channel
``eta = (x~1/eps^2, x~2/eps, x~3)``. Its quadratic form is a polynomial in ``1/eps`` whose
leading coefficient ``eta0_K^T P_f eta0_K`` is > 0, so the sup over ``(0, eps_bar]`` is
infinite as soon as some ``eta0_k`` with ``k >= 1`` is nonzero (an initial estimation error
in ``x1`` or ``x2``: peaking). The level-set argument cannot cover that for any
``eps_bar``; the paper's Remark 1 argues differently (saturated control, a peaking interval
``T(eps) -> 0``), which is not implemented. Otherwise ``V(0)`` does not depend on eps.

*Khalil* (:func:`khalil_eps_star`). ``V = x^T P_x x``, ``W = eta^T P_f eta`` from the
Lyapunov equations, ``nu = (1-d) V + d W``, ``xi = (|x|, |eta|)``::

    nu' <= -xi^T Lambda xi + 2 g^T xi,   nu <= xi^T D xi,
    Lambda = [[(1-d) alpha1, -((1-d) beta1 + d beta2)/2], [., d (1/eps - gamma)]],
    D = diag((1-d) lambda_max(P_x), d lambda_max(P_f)),   g = ((1-d) b_x, d b_eta)

with ``b_x >= |P_x sum_k G0_k w_k|`` and ``b_eta >= |P_f sum_k F0_k w_k|`` (the smaller of the
triangle bound ``sum_k b_k ||P M_k||`` and ``||P [M_1 ...]|| |b|``). For ``a > 0`` with
``Lambda - a D > 0``: ``nu' + a nu <= g^T (Lambda - a D)^{-1} g =: s``, so
``nu(t) <= max(nu(0), s/a)``; and ``{nu <= (1-d) c_max} ⊂ {x^T P_x x <= c_max} ⊂ Omega`` with
``c_max = min_l c_l / r_l(P_x)``. Certified at eps iff some ``(d, a)`` (searched on a grid)
has ``(1-d) V(0) + d sup W(0) < (1-d) c_max`` and ``s/a < (1-d) c_max``. With no input and no
domain this is ``Lambda > 0`` for some d, i.e. the classical bound. Khalil's point is a
feasible point of the LMI (``P = diag((1-d) P_x, d P_f) / ((1-d) c_max)``, ``alpha = a``,
multipliers from Young's inequality at a common ratio), which is why
``khalil <= lmi`` still holds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..exceptions import ConfigError, SolverError
from .lmi import LMIOutcome, check_negative_definite, check_positive_definite, solve_lmi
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


def _check_term(term, *, acts_on: bool) -> None:
    """Shared invariants of :class:`NormBound` and :class:`ConstantBound` (freezes the input
    matrix)."""
    choices = [("enters", _ENTERS), ("method", _METHODS)] + ([("acts_on", _ACTS_ON)] if acts_on else [])
    for name, allowed in choices:
        if getattr(term, name) not in allowed:
            raise ValueError(f"{term.label}: {name} must be one of {allowed}")
    object.__setattr__(term, "input_matrix",
                       _frozen_matrix(term.input_matrix, f"{term.label}: input_matrix"))


def _nonnegative(label: str, name: str, value) -> float:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{label}: {name} must be finite and >= 0, got {value}")
    return float(value)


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
        _check_term(self, acts_on=True)
        object.__setattr__(self, "gain", _nonnegative(self.label, "gain", self.gain))
        object.__setattr__(self, "selector",
                           _frozen_matrix(self.selector, f"{self.label}: selector"))


@dataclass(frozen=True)
class ConstantBound:
    """A non-vanishing input ``|w| <= bound`` (it does not vanish at the origin).

    Attributes
    ----------
    label : str
    enters : {"slow", "fast"}
        ``x' += input_matrix @ w`` or ``eps eta' += eps input_matrix @ w``.
    input_matrix : ndarray, shape (n, m) or (N, m)
        ``G0_k`` or ``F0_k``.
    bound : float
        ``b_k >= 0``, a bound on the Euclidean norm of ``w`` valid on the domain and for
        every eps.
    formula : str
    method : {"analytic", "sampled"}
    """

    label: str
    enters: str
    input_matrix: np.ndarray
    bound: float
    formula: str
    method: str

    def __post_init__(self):
        _check_term(self, acts_on=False)
        object.__setattr__(self, "bound", _nonnegative(self.label, "bound", self.bound))


@dataclass(frozen=True)
class DomainFactor:
    """One factor ``{x : (S x)^T W (S x) <= level}`` of the set Omega the bounds hold on.

    Attributes
    ----------
    label : str
    selector : ndarray, shape (p, n)
        ``S``.
    weight : ndarray, shape (p, p)
        ``W``, symmetric positive definite.
    level : float
        ``c > 0``.
    """

    label: str
    selector: np.ndarray
    weight: np.ndarray
    level: float

    def __post_init__(self):
        S = _frozen_matrix(self.selector, f"{self.label}: selector")
        W = _frozen_matrix(self.weight, f"{self.label}: weight")
        if W.shape != (S.shape[0], S.shape[0]) or not np.allclose(W, W.T, rtol=1e-12, atol=0.0):
            raise ValueError(f"{self.label}: weight must be symmetric ({S.shape[0]}x{S.shape[0]})")
        if not np.linalg.eigvalsh(W)[0] > 0.0:
            raise ValueError(f"{self.label}: weight must be positive definite")
        if not (math.isfinite(self.level) and self.level > 0.0):
            raise ValueError(f"{self.label}: level must be finite and > 0, got {self.level}")
        object.__setattr__(self, "selector", S)
        object.__setattr__(self, "weight", W)
        object.__setattr__(self, "level", float(self.level))

    @property
    def matrix(self) -> np.ndarray:
        """``H = S^T W S / level``: the factor is ``{x : x^T H x <= 1}``."""
        return self.selector.T @ self.weight @ self.selector / self.level


@dataclass(frozen=True)
class InitialCondition:
    """The initial state ``x(0) = x0``, ``eta(0) = sum_k eps^{-k} eta0[k]``.

    For an EHGO channel ``eta = (x~1/eps^2, x~2/eps, x~3)``: ``x~3`` goes in ``eta0[0]``,
    ``x~2`` in ``eta0[1]``, ``x~1`` in ``eta0[2]``.

    Attributes
    ----------
    x0 : ndarray (n,)
    eta0 : tuple of ndarray (N,)
        ``eta0[k]`` multiplies ``eps^-k``.
    labels : tuple of str, optional
        A name for each component of eta, used to say which ones peak.
    """

    x0: np.ndarray
    eta0: tuple
    labels: tuple = ()

    def __post_init__(self):
        x0 = np.array(self.x0, dtype=float).reshape(-1)
        parts = tuple(np.array(v, dtype=float).reshape(-1) for v in self.eta0)
        if not parts:
            raise ValueError("eta0 needs at least the eps-independent part eta0[0]")
        if any(v.shape != parts[0].shape for v in parts):
            raise ValueError("every eta0[k] must have the same length")
        if not (np.all(np.isfinite(x0)) and all(np.all(np.isfinite(v)) for v in parts)):
            raise ValueError("the initial condition must be finite")
        if self.labels and len(self.labels) != parts[0].size:
            raise ValueError(f"labels must name all {parts[0].size} components of eta")
        for v in (x0, *parts):
            v.setflags(write=False)
        object.__setattr__(self, "x0", x0)
        object.__setattr__(self, "eta0", parts)
        object.__setattr__(self, "labels", tuple(self.labels))

    @property
    def peaking(self) -> tuple[str, ...]:
        """The components of eta(0) that grow like ``eps^-k``, ``k >= 1`` (empty: none)."""
        out = []
        for k, v in enumerate(self.eta0[1:], start=1):
            for i in np.flatnonzero(v):
                name = self.labels[i] if self.labels else f"eta[{i}]"
                out.append(f"{name} ~ eps^-{k}")
        return tuple(out)

    def fast_level(self, P_f: np.ndarray) -> float:
        """``sup over eps > 0 of eta0(eps)^T P_f eta0(eps)``: infinite when anything peaks,
        else the eps-independent ``eta0[0]^T P_f eta0[0]``."""
        if self.peaking:
            return math.inf
        v = self.eta0[0]
        return float(v @ P_f @ v)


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
    constant_inputs : tuple of ConstantBound, optional
        Inputs that do not vanish at the origin. They need a ``domain``.
    domain : tuple of DomainFactor, optional
        The set Omega of the slow state on which the terms' bounds hold. With a domain
        (the *bounded* mode) both engines certify that the trajectory from ``initial``
        stays in Omega, see the module docstring; without one they certify exponential
        stability of the (then global) comparison system.
    initial : InitialCondition, optional
        Required with a domain.
    """

    A_x: np.ndarray
    A_f: np.ndarray
    terms: Callable[[float], Sequence[NormBound]]
    name: str = "comparison system"
    constant_inputs: tuple = ()
    domain: tuple = ()
    initial: InitialCondition | None = None

    def __post_init__(self):
        for field in ("A_x", "A_f"):
            A = _check_square(getattr(self, field), field)
            _check_hurwitz(A, field)
            A = A.copy()
            A.setflags(write=False)
            object.__setattr__(self, field, A)
        if not callable(self.terms):
            raise TypeError("terms must be callable: terms(eps_bar) -> sequence of NormBound")
        object.__setattr__(self, "constant_inputs", tuple(self.constant_inputs))
        object.__setattr__(self, "domain", tuple(self.domain))
        n, N = self.A_x.shape[0], self.A_f.shape[0]
        for c in self.constant_inputs:
            if not isinstance(c, ConstantBound):
                raise TypeError("constant_inputs must be ConstantBound instances")
            rows = n if c.enters == "slow" else N
            if c.input_matrix.shape[0] != rows:
                raise ConfigError(c.label, f"input_matrix {c.input_matrix.shape} must have {rows} rows")
        for f in self.domain:
            if not isinstance(f, DomainFactor):
                raise TypeError("domain must be DomainFactor instances")
            if f.selector.shape[1] != n:
                raise ConfigError(f.label, f"selector {f.selector.shape} must have {n} columns")
        if self.constant_inputs and not self.domain:
            raise ConfigError("constant_inputs", "a non-vanishing input needs a domain: without "
                                                 "one there is nothing to hold its ultimate bound to")
        if self.domain:
            if self.initial is None:
                raise ConfigError("initial", "a system with a domain needs an initial condition")
            if self.initial.x0.shape != (n,) or self.initial.eta0[0].shape != (N,):
                raise ConfigError("initial", f"x0 must have {n} and eta0[k] {N} entries")

    @property
    def bounded(self) -> bool:
        """True when the system has a domain (see the module docstring)."""
        return bool(self.domain)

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
    bounded : bool
        The system has a domain: the remaining fields describe the invariance argument of
        the module docstring (``d`` is then the weight that argument found).
    rate : float or None
        ``a``: ``nu' <= -a nu + s`` on the domain.
    level : float or None
        ``(1-d) c_max``: ``{nu <= level}`` lies in Omega.
    initial_level, ultimate_level : float or None
        ``nu(0)`` (sup over the interval) and ``s / a``; certified when both are below
        ``level``.
    c_max : float or None
        ``min_l c_l / r_l`` for the Lyapunov ``P_x``.
    input_slow, input_fast : float
        ``b_x``, ``b_eta``: the bounds on ``|P_x sum G0_k w_k|`` and ``|P_f sum F0_k w_k|``.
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
    bounded: bool = False
    rate: float | None = None
    level: float | None = None
    initial_level: float | None = None
    ultimate_level: float | None = None
    c_max: float | None = None
    input_slow: float = 0.0
    input_fast: float = 0.0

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


def level_in_domain(domain, P_x: np.ndarray) -> tuple[float, tuple]:
    """``(c_max, (r_1, ...))``: ``{x^T P_x x <= c}`` lies in Omega iff ``c <= c_max``.

    ``r_l = lambda_max(P_x^{-1/2} S_l^T W_l S_l P_x^{-1/2})`` (the sup of
    ``(S_l x)^T W_l (S_l x)`` on ``{x^T P_x x <= 1}``) and ``c_max = min_l c_l / r_l``
    (infinite without a domain). ``P_x`` must be positive definite.
    """
    import scipy.linalg

    L = np.linalg.cholesky(0.5 * (P_x + P_x.T))
    ratios = []
    for f in domain:
        B = scipy.linalg.solve_triangular(L, f.selector.T, lower=True)   # L^-1 S^T
        # eig(P_x^{-1/2} S^T W S P_x^{-1/2}) = eig(L^-1 S^T W S L^-T) = eig(B W B^T).
        ratios.append(float(np.linalg.eigvalsh(B @ f.weight @ B.T)[-1]))
    c_max = min((f.level / r if r > 0.0 else math.inf) for f, r in zip(domain, ratios)) \
        if domain else math.inf
    return float(c_max), tuple(ratios)


def input_bound(P: np.ndarray, inputs) -> float:
    """A bound on ``|P sum_k M_k w_k|`` for ``|w_k| <= b_k``.

    The smaller of the triangle bound ``sum_k b_k ||P M_k||`` and
    ``||P [M_1 ... M_r]|| |(b_1, ..., b_r)|``; both are also what the LMI's per-input
    multipliers reproduce (Young's inequality with ratios ``∝ ||P M_k|| / b_k``, or a common
    ratio), which keeps Khalil's bound below the LMI's.
    """
    inputs = [c for c in inputs if c.bound > 0.0]
    if not inputs:
        return 0.0
    triangle = sum(c.bound * np.linalg.norm(P @ c.input_matrix, 2) for c in inputs)
    stacked = np.linalg.norm(P @ np.hstack([c.input_matrix for c in inputs]), 2) \
        * math.hypot(*[c.bound for c in inputs])
    return float(min(triangle, stacked))


#: Khalil's weight d (logit-spaced: d and 1 - d both reach 1e-26) and the rate a as a
#: fraction of the largest admissible one, for the bounded-mode search.
_D_GRID = 1.0 / (1.0 + np.exp(-np.linspace(-60.0, 30.0, 901)))
_A_FRACTIONS = np.geomspace(1e-4, 0.999, 60)


def _khalil_scan(constants: dict, lam_x: float, lam_f: float, eps: float, c_max: float,
                 V0: float, W0: float, b_x: float, b_f: float) -> dict | None:
    """The best ``(d, a)`` of the bounded Khalil argument at ``eps`` (None: none works).

    "Best" maximizes ``1 - max(nu(0), s/a) / ((1-d) c_max)``; the point is certified when
    that slack is positive. See the module docstring for the inequalities.
    """
    alpha1, beta1, beta2, gamma = (constants[k] for k in ("alpha1", "beta1", "beta2", "gamma"))
    if alpha1 <= 0.0 or not math.isfinite(W0) or not V0 < c_max:
        return None
    d = _D_GRID
    L11 = (1.0 - d) * alpha1
    L12 = -0.5 * ((1.0 - d) * beta1 + d * beta2)
    L22 = d * (1.0 / eps - gamma)
    det = L11 * L22 - L12**2
    D1, D2 = (1.0 - d) * lam_x, d * lam_f
    ok = (L22 > 0.0) & (det > 0.0)
    B = L11 * D2 + L22 * D1
    with np.errstate(invalid="ignore", divide="ignore"):
        a_max = np.where(ok, 2.0 * det / (B + np.sqrt(np.maximum(B**2 - 4.0 * D1 * D2 * det, 0.0))),
                         np.nan)
        a = a_max[:, None] * _A_FRACTIONS[None, :]
        A11 = L11[:, None] - a * D1[:, None]
        A22 = L22[:, None] - a * D2[:, None]
        A12 = L12[:, None]
        det_a = A11 * A22 - A12**2
        g1, g2 = ((1.0 - d) * b_x)[:, None], (d * b_f)[:, None]
        s = (g1**2 * A22 - 2.0 * g1 * g2 * A12 + g2**2 * A11) / det_a
        ultimate = s / a
        level = ((1.0 - d) * c_max)[:, None]
        initial = ((1.0 - d) * V0 + d * W0)[:, None]
        slack = 1.0 - np.maximum(initial, ultimate) / level
    slack = np.where(np.isfinite(slack) & (det_a > 0.0), slack, -np.inf)
    i, j = np.unravel_index(int(np.argmax(slack)), slack.shape)
    if not slack[i, j] > 0.0:
        return None
    return dict(d=float(d[i]), rate=float(a[i, j]), level=float(level[i, 0]),
                initial_level=float(initial[i, 0]), ultimate_level=float(ultimate[i, j]),
                slack=float(slack[i, j]))


class _KhalilBounded:
    """The bounded Khalil argument of a system, evaluated at any eps."""

    def __init__(self, system: SingularSystem, P_x: LyapunovSolution, P_f: LyapunovSolution):
        self.system = system
        self.P_x, self.P_f = P_x, P_f
        self.c_max, _ = level_in_domain(system.domain, P_x.P)
        self.V0 = float(system.initial.x0 @ P_x.P @ system.initial.x0)
        self.W0 = system.initial.fast_level(P_f.P)
        slow = [c for c in system.constant_inputs if c.enters == "slow"]
        fast = [c for c in system.constant_inputs if c.enters == "fast"]
        self.b_x, self.b_f = input_bound(P_x.P, slow), input_bound(P_f.P, fast)

    def __call__(self, eps: float):
        terms = self.system.terms_at(eps)
        _, constants = _khalil_constants(terms, self.P_x.P, self.P_f.P)
        point = _khalil_scan(constants, self.P_x.lambda_max, self.P_f.lambda_max, eps,
                             self.c_max, self.V0, self.W0, self.b_x, self.b_f)
        return point, constants, terms

    def obstruction(self, constants: dict) -> str:
        """Why no eps is certified (for the message)."""
        peaking = self.system.initial.peaking
        if peaking:
            return ("the initial estimation error peaks (" + ", ".join(peaking) + "): "
                    "V(0) is unbounded on (0, eps_bar] for every eps_bar")
        if constants["alpha1"] <= 0.0:
            return "alpha1 <= 0: the slow x-couplings alone defeat V"
        if not self.V0 < self.c_max:
            return (f"V(0) = {self.V0:.4g} >= c_max = {self.c_max:.4g}: the largest level set "
                    "of V inside Omega does not contain the initial state")
        return "no weight d and rate a keep both nu(0) and the ultimate bound s/a below (1-d) c_max"


def _khalil_bounded(system, P_x, P_f, eps_hi, eps_lo, rtol) -> KhalilBound:
    model = _KhalilBounded(system, P_x, P_f)

    def result(eps, point, constants, terms, capped, message):
        extra = dict(bounded=True, c_max=model.c_max, input_slow=model.b_x, input_fast=model.b_f)
        if point is not None:
            constants = dict(constants, d=point["d"])
            extra.update(rate=point["rate"], level=point["level"],
                         initial_level=point["initial_level"],
                         ultimate_level=point["ultimate_level"])
        return KhalilBound(eps_star=eps if point is not None else 0.0,
                           feasible=point is not None, capped=capped, terms=terms, P_x=P_x,
                           P_f=P_f, message=message, **constants, **extra)

    point, constants, terms = model(eps_hi)
    if point is not None:
        return result(eps_hi, point, constants, terms, True,
                      f"certified at eps_hi (slack {point['slack']:.3g}); capped at eps_hi")
    lo_point, lo_constants, lo_terms = model(eps_lo)
    if lo_point is None:
        return result(eps_lo, None, lo_constants, lo_terms, False,
                      f"not certified: {model.obstruction(lo_constants)}")
    lo, hi = eps_lo, eps_hi
    best = (lo_point, lo_constants, lo_terms)
    while hi / lo > 1.0 + rtol:
        mid = math.sqrt(lo * hi)
        point, constants, terms = model(mid)
        if point is not None:
            lo, best = mid, (point, constants, terms)
        else:
            hi = mid
    point = best[0]
    return result(lo, *best, False,
                  f"largest certified eps (Omega kept by the level {point['level']:.4g}: "
                  f"nu(0) = {point['initial_level']:.4g}, ultimate s/a = "
                  f"{point['ultimate_level']:.4g}, d = {point['d']:.3g}, a = {point['rate']:.3g})")


#: Share of Khalil's diagonal margins kept back when his certificate is written as an LMI
#: point, so that the point is strictly feasible (see :func:`_khalil_lmi_point`).
_KHALIL_RESERVE = 1e-3


def _group_bound(P: np.ndarray, inputs) -> tuple[float, float, str]:
    """``(X, Y, kind)`` with ``X Y = input_bound(P, inputs)^2``: the multipliers
    ``sigma_k = t g_k / b_k`` (triangle, ``X = Y = sum g_k b_k``) or ``sigma_k = t`` (stacked,
    ``X = ||P [M]||^2``, ``Y = |b|^2``) cost ``X / t`` in the quadratic form and ``t Y`` in
    ``gamma_w``."""
    inputs = [c for c in inputs if c.bound > 0.0]
    if not inputs:
        return 0.0, 0.0, "none"
    g = [np.linalg.norm(P @ c.input_matrix, 2) for c in inputs]
    triangle = sum(gk * c.bound for gk, c in zip(g, inputs))
    stacked = np.linalg.norm(P @ np.hstack([c.input_matrix for c in inputs]), 2)
    b2 = sum(c.bound**2 for c in inputs)
    if triangle <= stacked * math.sqrt(b2):
        return triangle, triangle, "triangle"
    return stacked**2, b2, "stacked"


def _khalil_lmi_point(system: SingularSystem, P_x: LyapunovSolution, P_f: LyapunovSolution,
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
    alpha1, beta1, beta2, gamma = (constants[k] for k in ("alpha1", "beta1", "beta2", "gamma"))
    A11 = (1.0 - d) * (alpha1 - a * P_x.lambda_max)
    A22 = d * (1.0 / eps - gamma - a * P_f.lambda_max)
    b = 0.5 * ((1.0 - d) * beta1 + d * beta2)
    if not (A11 > 0.0 and A22 > 0.0 and b * b < A11 * A22):
        return None
    # Keep back a share of the diagonal, never more than ``share`` of what the determinant
    # leaves (at Khalil's eps* Lambda - a D may be nearly singular, and the level nearly met).
    reserve = min(_KHALIL_RESERVE, share * (1.0 - b * b / (A11 * A22)))
    A11, A22 = A11 * (1.0 - reserve), A22 * (1.0 - reserve)
    slow = [c for c in system.constant_inputs if c.enters == "slow"]
    fast = [c for c in system.constant_inputs if c.enters == "fast"]
    X_x, Y_x, kind_x = _group_bound(P_x.P, slow)
    X_f, Y_f, kind_f = _group_bound(P_f.P, fast)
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
        P, t, kind = (P_x.P, t_x, kind_x) if c.enters == "slow" else (P_f.P, t_f, kind_f)
        g = np.linalg.norm(P @ c.input_matrix, 2)
        sigmas[k] = t * g / c.bound if kind == "triangle" else t
    scale = 1.0 / level
    return ((1.0 - d) * P_x.P * scale, d * P_f.P * scale, taus * scale, sigmas * scale, a)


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
    if system.bounded:
        return _khalil_bounded(system, P_x, P_f, eps_hi, eps_lo, rtol)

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
    size, offsets = _embedding(terms, n, N)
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
            return _place(block, rows, cols, size)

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


def _place(block, rows, cols, size: int):
    """``block`` (numpy or cvxpy) embedded at ``rows`` x ``cols`` of a size x size matrix."""
    E_r = np.zeros((size, block.shape[0]))
    E_r[rows, np.arange(block.shape[0])] = 1.0
    E_c = np.zeros((size, block.shape[1]))
    E_c[cols, np.arange(block.shape[1])] = 1.0
    return E_r @ block @ E_c.T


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


# --------------------------------------------------------------------------- LMI, bounded

#: Margin of the strict inequalities of the bounded LMI (posed in coordinates where Omega is
#: O(1) and in the normalized variables phi_i / k_i, w_k / b_k), re-checked at half.
BOUNDED_MARGIN = 1e-6
#: The levels are posed as V(0) <= 1 - m and gamma_w <= alpha (1 - m); the re-check asks
#: for max(V(0), gamma_w / alpha) < c_max computed from the returned P_x.
LEVEL_MARGIN = 1e-6


#: The search over log(alpha) spans this many decades below alpha_max.
ALPHA_DECADES = 7.0
#: Golden-section steps of the search over log(alpha) (about a factor 1.3 in alpha at the end).
ALPHA_STEPS = 10
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def _solve_fast(problem, margin):
    """One solve inside the search over alpha: CLARABEL alone when it is installed.

    An SCS fallback costs 0.1-1.5 s a solve on these problems, and a failed or inaccurate
    answer only means "not certified at this alpha" (the search moves on; every kept point
    is re-checked by eigenvalues anyway), so a solver failure is returned as an outcome with
    status "solver_error" instead of raising. Without CLARABEL the usual order is used.
    """
    import cvxpy as cp

    solvers = ("CLARABEL",) if "CLARABEL" in cp.installed_solvers() else None
    try:
        if solvers is None:
            return solve_lmi(problem, margin=margin)
        return solve_lmi(problem, margin=margin, solvers=solvers)
    except SolverError as exc:
        return LMIOutcome("solver_error", "CLARABEL", False, None, str(exc), margin)


def _search_alpha(rho, starts, lo: float, hi: float) -> bool:
    """Look for ``log(alpha)`` in ``[lo, hi]`` with ``rho < 1``; stop at the first one.

    ``rho`` is infinite where the LMI is infeasible, which happens for every alpha above a
    critical rate (``M`` grows with alpha for fixed ``P``), so an infinite value moves the
    bracket left. The warm ``starts`` (Khalil's rate, the last certified rate) are tried
    first, then a golden-section search for the minimum of ``rho``. A heuristic: any point
    it returns is a re-checked certificate, and missing one only lowers eps*.
    """
    for s in starts:
        if rho(s) < 1.0:
            return True
    a, b = lo, hi
    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc, fd = rho(c), rho(d)
    for _ in range(ALPHA_STEPS):
        if min(fc, fd) < 1.0:
            return True
        if fc <= fd:          # also when fd is infinite: the minimum is left of d
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = rho(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = rho(d)
    return min(fc, fd) < 1.0


def _preconditioner(system: SingularSystem) -> np.ndarray:
    """``R = H^{-1/2}``, ``H = sum_l S_l^T W_l S_l / c_l`` (identity if H is singular)."""
    H = sum(f.matrix for f in system.domain)
    w, V = np.linalg.eigh(0.5 * (H + H.T))
    if not w[0] > 1e-12 * w[-1]:
        return np.eye(system.n)
    return (V / np.sqrt(w)) @ V.T


def _in_coordinates(system: SingularSystem, R: np.ndarray) -> SingularSystem:
    """The same system in ``z`` with ``x = R z`` (terms, inputs, domain and x0 moved)."""
    R_inv = np.linalg.inv(R)

    def move(term: NormBound) -> NormBound:
        G = R_inv @ term.input_matrix if term.enters == "slow" else term.input_matrix
        S = term.selector @ R if term.acts_on == "x" else term.selector
        return NormBound(term.label, term.enters, G, term.acts_on, S, term.gain, term.formula,
                         term.method)

    consts = tuple(ConstantBound(c.label, c.enters,
                                 R_inv @ c.input_matrix if c.enters == "slow" else c.input_matrix,
                                 c.bound, c.formula, c.method) for c in system.constant_inputs)
    domain = tuple(DomainFactor(f.label, f.selector @ R, f.weight, f.level) for f in system.domain)
    initial = InitialCondition(R_inv @ system.initial.x0, system.initial.eta0, system.initial.labels)
    return SingularSystem(A_x=R_inv @ system.A_x @ R, A_f=system.A_f,
                          terms=lambda eps: [move(t) for t in system.terms_at(eps)],
                          name=f"{system.name} (preconditioned)", constant_inputs=consts,
                          domain=domain, initial=initial)


def _block_scales(system: SingularSystem, terms, eps: float):
    """How the bounded LMI scales the input blocks, per block of :func:`derivative_form`.

    Returns ``(active, s, g)`` per term then per constant input: ``active`` (gain or bound
    > 0), ``s`` (the variable the LMI uses is ``u = s phi``: 1 for a slow input, ``eps`` for
    a fast one, so that every coupling block is ``P_x G`` or ``Q F`` with ``Q = P_f / eps``,
    of order one) and ``g = s k`` (or ``s b``), the coefficient that then multiplies the
    S-procedure's ``S^T S`` block (or the input's share of ``gamma_w``).
    """
    out = []
    for t in terms:
        s = 1.0 if t.enters == "slow" else eps
        out.append((t.gain > 0.0, s, s * t.gain, t.input_matrix.shape[1]))
    for c in system.constant_inputs:
        s = 1.0 if c.enters == "slow" else eps
        out.append((c.bound > 0.0, s, s * c.bound, c.input_matrix.shape[1]))
    return out


def _recheck_scale(system: SingularSystem, terms, eps: float):
    """``(keep, scale)`` over the rows of the bounded-mode ``M`` of :func:`derivative_form`.

    The LMI is posed as ``T M T <= -m D`` with ``T = diag(1, 1, 1/s_i)`` (the variables
    ``u = s phi``) and ``D = diag(1, 1, 1/max(1, g_i^2))``: the margin of an input block is
    relative to its coefficient, so that a large gain does not turn the margin into a large
    constraint (and a small one does not make it vanish). ``scale = T D^{-1/2}``; rows of
    terms with zero gain and inputs with zero bound are dropped (their variables are
    identically zero).
    """
    keep, scale = [True] * (system.n + system.N), [1.0] * (system.n + system.N)
    for active, s, g, width in _block_scales(system, terms, eps):
        keep += [active] * width
        scale += [math.sqrt(max(1.0, g * g)) / s] * width
    return np.array(keep), np.array(scale)


class _BoundedFamily:
    """The bounded-mode LMI of the module docstring for one term structure (in z).

    Variables: ``P`` (``P_x`` in z), ``Q = P_f / eps_bar`` (see :class:`_Family`), one
    ``tau`` per term, one ``sigma`` per constant input and ``rho``. Each input block uses the
    variable ``u = s phi`` of :func:`_block_scales`: its coupling is ``P G`` (slow) or
    ``Q F`` (fast) exactly, and its gain goes into the S-procedure,
    ``tau (g^2 |S v|^2 - |u|^2)`` (``g = s k``), resp. into ``gamma_w = sum sigma g_w^2``. Every
    row of the semidefinite constraint then holds entries of order one, which the solver's
    equilibration needs (with the gains in the couplings, a row of a term with a tiny gain
    held tiny entries only, and CLARABEL failed numerically). Margins: ``T M T << -m D``,
    see :func:`_recheck_scale`. Terms with ``k_i = 0`` and inputs with ``b_k = 0`` are left
    out. Parameters: ``eps_bar``, ``alpha``, ``alpha eps_bar``, the ``g^2`` and the margin
    diagonal.
    """

    def __init__(self, system: SingularSystem, terms, margin: float, level_margin: float):
        import cvxpy as cp

        n, N = system.n, system.N
        self.key = _bounded_key(terms)
        self.margin = margin
        self.active = [i for i, t in enumerate(terms) if t.gain > 0.0]
        self.inputs = [k for k, c in enumerate(system.constant_inputs) if c.bound > 0.0]
        used = [terms[i] for i in self.active]
        consts = [system.constant_inputs[k] for k in self.inputs]
        widths = [t.input_matrix.shape[1] for t in used] + [c.input_matrix.shape[1] for c in consts]
        size = n + N + sum(widths)
        self.P = cp.Variable((n, n), symmetric=True)
        self.Q = cp.Variable((N, N), symmetric=True)
        self.taus = cp.Variable(len(used), nonneg=True)
        self.sigmas = cp.Variable(len(consts), nonneg=True)
        self.rho = cp.Variable(nonneg=True)
        self.eps = cp.Parameter(nonneg=True)
        self.alpha = cp.Parameter(nonneg=True)
        self.alpha_eps = cp.Parameter(nonneg=True)
        self.gains_sq = cp.Parameter(len(used), nonneg=True)
        self.bounds_sq = cp.Parameter(len(consts), nonneg=True)
        self.margins = cp.Parameter(size, nonneg=True)

        def place(block, rows, cols):
            return _place(block, rows, cols, size)

        x_idx, eta_idx = np.arange(n), np.arange(n, n + N)
        M = place(self.P @ system.A_x + system.A_x.T @ self.P + self.alpha * self.P, x_idx, x_idx)
        M = M + place(self.Q @ system.A_f + system.A_f.T @ self.Q + self.alpha_eps * self.Q,
                      eta_idx, eta_idx)
        start = n + N
        for i, term in enumerate(used):
            m = term.input_matrix.shape[1]
            idx = np.arange(start, start + m)
            v_idx = x_idx if term.acts_on == "x" else eta_idx
            M = M + self.gains_sq[i] * self.taus[i] * place(term.selector.T @ term.selector,
                                                             v_idx, v_idx)
            if term.enters == "slow":
                coupling = place(self.P @ term.input_matrix, x_idx, idx)
            else:
                coupling = place(self.Q @ term.input_matrix, eta_idx, idx)
            M = M + coupling + coupling.T - self.taus[i] * place(np.eye(m), idx, idx)
            start += m
        for k, c in enumerate(consts):
            m = c.input_matrix.shape[1]
            idx = np.arange(start, start + m)
            if c.enters == "slow":
                coupling = place(self.P @ c.input_matrix, x_idx, idx)
            else:
                coupling = place(self.Q @ c.input_matrix, eta_idx, idx)
            M = M + coupling + coupling.T - self.sigmas[k] * place(np.eye(m), idx, idx)
            start += m
        M = 0.5 * (M + M.T)
        x0, eta0 = system.initial.x0, system.initial.eta0[0]
        # rho = max(V(0), gamma_w / alpha) relative to the level 1 that P >= H puts inside
        # Omega; certified when rho < 1. Minimizing it (rather than asking rho <= 1) tells
        # the search over alpha how far each candidate is.
        constraints = [self.P >> margin * np.eye(n), self.Q >> margin * np.eye(N),
                       M + cp.diag(self.margins) << 0]
        constraints += [self.P >> f.matrix for f in system.domain]
        if np.any(x0) or np.any(eta0):
            constraints.append(x0 @ self.P @ x0 + self.eps * (eta0 @ self.Q @ eta0)
                               <= (1.0 - level_margin) * self.rho)
        if consts:
            constraints.append(self.bounds_sq @ self.sigmas
                               <= (1.0 - level_margin) * self.alpha * self.rho)
        self.problem = cp.Problem(cp.Minimize(self.rho), constraints)

    def set(self, system: SingularSystem, terms, eps: float, alpha: float) -> None:
        self.eps.value = eps
        self.alpha.value = alpha
        self.alpha_eps.value = alpha * eps
        scales = _block_scales(system, terms, eps)
        g = [scales[i][2] for i in self.active]
        b = [scales[len(terms) + k][2] for k in self.inputs]
        self.gains_sq.value = np.array([v * v for v in g])
        self.bounds_sq.value = np.array([v * v for v in b])
        margins = [1.0] * (system.n + system.N)
        for i in self.active:
            margins += [1.0 / max(1.0, scales[i][2] ** 2)] * scales[i][3]
        for k in self.inputs:
            margins += [1.0 / max(1.0, scales[len(terms) + k][2] ** 2)] * scales[len(terms) + k][3]
        self.margins.value = self.margin * np.array(margins)

    def point(self, system: SingularSystem, terms):
        """``(P_x, P_f, taus, sigmas)`` of the solver answer, multipliers in the physical
        variables (``tau s^2``, ``sigma s^2`` with ``s`` of :func:`_block_scales`; 0 for
        left-out terms and inputs)."""
        eps = float(self.eps.value)
        taus = np.zeros(len(terms))
        values = np.asarray(self.taus.value, dtype=float).reshape(-1)
        for i, v in zip(self.active, values):
            taus[i] = v * (1.0 if terms[i].enters == "slow" else eps) ** 2
        sigmas = np.zeros(len(system.constant_inputs))
        values = np.asarray(self.sigmas.value, dtype=float).reshape(-1) if self.inputs else ()
        for k, v in zip(self.inputs, values):
            sigmas[k] = v * (1.0 if system.constant_inputs[k].enters == "slow" else eps) ** 2
        return _symmetric(self.P.value), eps * _symmetric(self.Q.value), taus, sigmas


def _bounded_key(terms) -> tuple:
    return _structure(terms), tuple(t.gain > 0.0 for t in terms)


def _verify_bounded(system, terms, P_x, P_f, taus, sigmas, alpha, eps, margin):
    """Re-check a bounded-mode answer with numpy; returns (ok, note, summary dict).

    In the z coordinates the LMI was posed in: ``P_x``, ``P_f / eps`` positive definite,
    ``P_f A_f + A_f^T P_f < 0`` (``M1 <= 0``), the ``M`` of :func:`derivative_form` (in the
    physical variables) scaled as in :func:`_recheck_scale` below ``-margin/2``, and
    ``max(V(0), gamma_w / alpha) < c_max`` with ``c_max`` from the eigenvalues of ``P_x``.
    """
    half = 0.5 * margin
    ok_x, min_x = check_positive_definite(P_x, half)
    ok_f, min_f = check_positive_definite(P_f / eps, half)
    ok_fast, max_fast = check_negative_definite((P_f @ system.A_f + system.A_f.T @ P_f) / eps, half)
    ok_mult = bool(np.all(taus >= 0.0) and np.all(sigmas >= 0.0))
    M = derivative_form(system, terms, P_x, P_f, taus, eps, sigmas=sigmas, alpha=alpha)
    keep, scale = _recheck_scale(system, terms, eps)
    M = (M * scale[:, None] * scale[None, :])[np.ix_(keep, keep)]
    ok_M, max_M = check_negative_definite(M, half)
    summary = dict(max_M=max_M, max_fast=eps * max_fast, min_P=min(min_x, eps * min_f))
    if not (ok_x and ok_f):
        return False, f"re-check failed: lambda_min(P_x)={min_x:.3g}, lambda_min(P_f/eps)={min_f:.3g}", summary
    c_max, ratios = level_in_domain(system.domain, P_x)
    V0 = float(system.initial.x0 @ P_x @ system.initial.x0) + system.initial.fast_level(P_f)
    gamma_w = sum(s * c.bound**2 for s, c in zip(sigmas, system.constant_inputs))
    ultimate = gamma_w / alpha
    summary.update(c_max=c_max, ratios=ratios, V0=V0, ultimate=ultimate)
    ok_level = max(V0, ultimate) < c_max
    if ok_fast and ok_mult and ok_M and ok_level:
        return True, (f"verified (alpha = {alpha:.4g}: V(0) = {V0:.4g}, ultimate {ultimate:.4g} "
                      f"< c_max = {c_max:.4g})"), summary
    return False, (f"re-check failed (margin/2 = {half:.3g}): lambda_max(M)={max_M:.3g}, "
                   f"lambda_max(P_f A_f + A_f^T P_f)/eps={max_fast:.3g}, multipliers >= 0: "
                   f"{ok_mult}, V(0)={V0:.4g}, ultimate={ultimate:.4g}, c_max={c_max:.4g}"), summary


def _lmi_bounded(system: SingularSystem, *, eps_hi, tol, eps_lo, max_steps) -> LMICertificate:
    """:func:`lmi_eps_star` for a system with a domain (see the module docstring).

    The search is economical, because each solve costs 0.1-0.5 s on the plant:

    1. Khalil's bounded certificate (cheap, scalar) gives ``eps_K`` and its rate ``a``. The
       LMI is first solved at ``eps_K`` with ``alpha = a``: Khalil's point is feasible there,
       so this normally certifies ``eps_K`` at once and ``lmi >= khalil`` holds by
       construction. Without a Khalil certificate the search starts at ``eps_lo`` with a
       golden-section search over alpha; if that fails, nothing is certified.
    2. From the largest certified eps the bracket is expanded by factors of 4, then bisected
       (geometrically) to ``tol``.
    3. At each candidate eps only a local search over alpha is run (:func:`_local_alpha`):
       the last certified rate, twice and half of it, and the vertex of the parabola through
       those three values of ``log rho``. Missing a better alpha only lowers eps* (every
       candidate is a feasible point, re-checked by eigenvalues); it never certifies wrongly.
    """
    history = []
    margin = BOUNDED_MARGIN

    def failed(reason):
        return LMICertificate(0.0, False, False, reason, margin, "", None, None, (), None, None,
                              None, (), tuple(history), bounded=True)

    peaking = system.initial.peaking
    if peaking:
        return failed("not certified for any eps_bar: the initial estimation error peaks ("
                      + ", ".join(peaking) + "), so V(0) is unbounded on (0, eps_bar]; the "
                      "level-set argument cannot cover it (no LMI was solved)")
    R = _preconditioner(system)
    zsys = _in_coordinates(system, R)
    R_inv = np.linalg.inv(R)
    alpha_max = 2.0 * float(np.min(-np.linalg.eigvals(system.A_x).real))
    log_hi = math.log(alpha_max * (1.0 - 1e-3))
    log_lo = log_hi - ALPHA_DECADES * math.log(10.0)
    P_x0 = lyapunov_solution(system.A_x, name="A_x")
    P_f0 = lyapunov_solution(system.A_f, name="A_f")
    khalil_model = _KhalilBounded(system, P_x0, P_f0)
    # The same computation as khalil_eps_star with its defaults, so that the LMI starts from
    # exactly Khalil's eps*.
    khalil = _khalil_bounded(system, P_x0, P_f0, eps_hi, 1e-9 * eps_hi, 1e-6)
    state = dict(family=None, best=None, log_alpha=None, solves=0)

    def evaluator(eps):
        terms = zsys.terms_at(eps)
        family = state["family"]
        if family is None or family.key != _bounded_key(terms):
            family = state["family"] = _BoundedFamily(zsys, terms, margin, LEVEL_MARGIN)
        tried = {}

        def rho(log_alpha):
            """max(V(0), gamma_w/alpha) / c_max of the re-checked answer (inf: none)."""
            log_alpha = min(max(log_alpha, log_lo), log_hi)
            if log_alpha in tried:
                return tried[log_alpha][0]
            alpha = math.exp(log_alpha)
            family.set(zsys, terms, eps, alpha)
            outcome = _solve_fast(family.problem, margin)
            state["solves"] += 1
            value, record = math.inf, (outcome.status, outcome.solver, None)
            if outcome.feasible:
                P_z, P_f, taus, sigmas = family.point(zsys, terms)
                ok, _, summary = _verify_bounded(zsys, terms, P_z, P_f, taus, sigmas, alpha, eps,
                                                 margin)
                if summary.get("c_max"):
                    value = max(summary["V0"], summary["ultimate"]) / summary["c_max"]
                if ok:
                    record = (outcome.status, outcome.solver,
                              dict(eps=eps, solver=outcome.solver, P_x=R_inv.T @ P_z @ R_inv,
                                   P_f=P_f, taus=taus, sigmas=sigmas, alpha=alpha,
                                   terms=system.terms_at(eps), summary=summary))
                else:
                    value = max(value, 1.0)   # a point that fails the re-check certifies nothing
            tried[log_alpha] = (value, record)
            return value

        return rho, tried

    def attempt(eps, starts, full):
        rho, tried = evaluator(eps)
        found = False
        for s in starts:
            if rho(s) < 1.0:
                found = True
                break
        if not found:
            found = (_search_alpha(rho, (), log_lo, log_hi) if full
                     else _local_alpha(rho, state["log_alpha"], log_lo, log_hi))
        best_log = min(tried, key=lambda k: tried[k][0])
        value, (status, solver, point) = tried[best_log]
        certified = found and point is not None and value < 1.0
        if certified:
            state["best"], state["log_alpha"] = point, best_log
        history.append(BisectionStep(
            eps, status, solver, certified,
            f"alpha = {math.exp(best_log):.4g}: max(V(0), gamma_w/alpha)/c_max = {value:.4g} "
            f"({len(tried)} rates tried)"))
        return certified

    def embed(eps):
        """Khalil's certificate at eps as an LMI point, re-checked like a solver answer."""
        k_point, constants, k_terms = khalil_model(eps)
        if k_point is None:
            return False
        ok, note = False, "Khalil's point: the reserve leaves no strict certificate"
        for share in (1e-2, 1e-4, 1e-6, 1e-8):   # the smaller the reserve, the closer to his
            built = _khalil_lmi_point(system, P_x0, P_f0, k_point, constants, k_terms, eps,
                                      share)
            if built is None:
                continue
            P_x, P_f, taus, sigmas, alpha = built
            ok, note, summary = _verify_bounded(system, k_terms, P_x, P_f, taus, sigmas, alpha,
                                                eps, margin)
            note = f"Khalil's certificate as an LMI point (reserve share {share:g}): {note}"
            if ok:
                state["best"] = dict(eps=eps, solver="Khalil (no solver)", P_x=P_x, P_f=P_f,
                                     taus=taus, sigmas=sigmas, alpha=alpha, terms=k_terms,
                                     summary=summary)
                state["log_alpha"] = math.log(alpha)
                break
        history.append(BisectionStep(eps, "optimal" if ok else "infeasible", "", ok, note))
        return ok

    def warm(eps):
        k_point = khalil_model(eps)[0]
        out = [math.log(k_point["rate"])] if k_point is not None else []
        if state["log_alpha"] is not None:
            out.insert(0, state["log_alpha"])
        return out

    lo = hi = None
    if khalil.feasible and embed(khalil.eps_star):
        lo = khalil.eps_star
    elif khalil.feasible and attempt(khalil.eps_star, warm(khalil.eps_star), full=False):
        lo = khalil.eps_star
    elif khalil.feasible and attempt(khalil.eps_star, (), full=True):
        lo = khalil.eps_star
    elif attempt(eps_lo, warm(eps_lo), full=True):
        lo = eps_lo
    if lo is None:
        return failed(f"not certified for any eps_bar >= {eps_lo:.3g}: no rate alpha made the "
                      "LMI feasible with V(0) and the ultimate bound inside Omega "
                      f"({history[-1].note if history else 'no candidate'})")
    if hi is None:
        eps = lo
        while len(history) < max_steps:
            nxt = min(4.0 * eps, eps_hi)
            if nxt <= eps:
                break
            if attempt(nxt, warm(nxt), full=False):
                lo = eps = nxt
                if nxt >= eps_hi:
                    break
            else:
                hi = nxt
                break
    capped = hi is None and lo >= eps_hi
    if hi is not None:
        while hi / lo > 1.0 + tol and len(history) < max_steps:
            mid = math.sqrt(lo * hi)
            if attempt(mid, warm(mid), full=False):
                lo = mid
            else:
                hi = mid
    best = state["best"]
    s = best["summary"]
    labels = [f.label for f in system.domain]
    if capped:
        reason = "eps_hi itself is certified; capped at eps_hi"
    else:
        bracket = "" if hi is None or hi / lo <= 1.0 + tol else \
            f" (max_steps reached; bracket [{lo:.6g}, {hi:.6g}])"
        reason = (f"largest certified eps_bar ({state['solves']} LMI solves); the next candidate "
                  f"{hi:.6g} failed{bracket}" if hi is not None else
                  f"largest certified eps_bar ({state['solves']} LMI solves; max_steps reached)")
    return LMICertificate(
        eps_star=best["eps"], feasible=True, capped=capped, reason=reason, margin=margin,
        solver=best["solver"], P_x=_symmetric(best["P_x"]), P_f=best["P_f"],
        multipliers=tuple((t.label, float(tau)) for t, tau in zip(best["terms"], best["taus"])),
        lambda_max_derivative=s["max_M"], lambda_max_fast=s["max_fast"], lambda_min_P=s["min_P"],
        terms=best["terms"], history=tuple(history), bounded=True, rate=best["alpha"],
        input_multipliers=tuple((c.label, float(v)) for c, v in
                                zip(system.constant_inputs, best["sigmas"])),
        level=s["c_max"], domain_ratios=tuple(zip(labels, s["ratios"])),
        initial_level=s["V0"], ultimate_level=s["ultimate"])


def _local_alpha(rho, center, lo: float, hi: float) -> bool:
    """A local search over ``log(alpha)`` around ``center``: ``center +- log 2``, then the
    vertex of the parabola through the three values of ``log rho`` (when it is a minimum and
    within ``+- log 8``). Stops at the first ``rho < 1``; gives up early when ``rho`` at the
    center is above 2 (a different rate is then unlikely to help enough)."""
    if center is None:
        return _search_alpha(rho, (), lo, hi)
    f0 = rho(center)
    if f0 < 1.0:
        return True
    if not f0 <= 2.0:
        return False
    h = math.log(2.0)
    fm, fp = rho(center - h), rho(center + h)
    if min(fm, fp) < 1.0:
        return True
    if not (math.isfinite(fm) and math.isfinite(fp)):
        step = -2.0 * h if not math.isfinite(fp) else 2.0 * h
        return rho(center + step) < 1.0 if math.isfinite(fm) or math.isfinite(fp) else False
    ym, y0, yp = math.log(fm), math.log(f0), math.log(fp)
    curvature = ym - 2.0 * y0 + yp
    if curvature <= 0.0:
        return rho(center + (2.0 * h if yp < ym else -2.0 * h)) < 1.0
    vertex = center + 0.5 * h * (ym - yp) / curvature
    vertex = min(max(vertex, center - 3.0 * h), center + 3.0 * h)
    return rho(vertex) < 1.0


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

    With a domain (``system.bounded``) the certificate is the invariance LMI of the module
    docstring instead, with a search over the rate alpha (:func:`_search_alpha`: Khalil's
    rate first, then golden section on ``log alpha``); ``margin`` is then :data:`BOUNDED_MARGIN`, since the level
    normalization removes the homogeneity. ``max_steps`` counts candidate eps, not solves.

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
    if system.bounded:
        return _lmi_bounded(system, eps_hi=eps_hi, tol=tol, eps_lo=eps_lo, max_steps=max_steps)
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
