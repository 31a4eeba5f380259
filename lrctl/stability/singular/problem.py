"""The comparison system's types: couplings, non-vanishing inputs, the domain Omega, the
initial condition, and the system itself (see :mod:`lrctl.stability.singular`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ...exceptions import ConfigError
from ..matrices import check_matrix, frozen_matrix
from ..tight import impulse_response, l1_of_response

_ENTERS = ("slow", "fast", "fast_rate")
#: A constant input enters at the rate of its equation only (no ``fast_rate``).
_CONSTANT_ENTERS = ("slow", "fast")
_ACTS_ON = ("x", "eta")
_METHODS = ("analytic", "interval", "sampled")
#: The powers of eps an exact coupling may scale with (:class:`NormBound`).
EPS_POWERS = (0, 1)


def _check_term(term, *, acts_on: bool) -> None:
    """Shared invariants of :class:`NormBound` and :class:`ConstantBound` (freezes the input
    matrix)."""
    choices = [("enters", _ENTERS if acts_on else _CONSTANT_ENTERS), ("method", _METHODS)] \
        + ([("acts_on", _ACTS_ON)] if acts_on else [])
    for name, allowed in choices:
        if getattr(term, name) not in allowed:
            raise ValueError(f"{term.label}: {name} must be one of {allowed}")
    object.__setattr__(term, "input_matrix",
                       frozen_matrix(term.input_matrix, f"{term.label}: input_matrix"))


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
    enters : {"slow", "fast", "fast_rate"}
        The equation ``phi`` enters: ``x' += input_matrix @ phi`` (slow),
        ``eta' += input_matrix @ phi`` (fast; the ``eps`` of ``eps eta'`` cancels), or
        ``eps eta' += input_matrix @ phi`` (fast_rate: a coupling inside the fast subsystem
        at its own rate, like ``A_f eta``, e.g. a one-way cascade of two fast subsystems).
        A fast_rate term acts on eta and is not exact: it enters the part of the derivative
        that scales with ``1/eps``, which must stay negative semidefinite (see
        :mod:`lrctl.stability.singular`).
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
    method : {"analytic", "interval", "sampled"}
        How the gain was obtained.
    exact : bool, optional
        The coupling is known exactly, ``phi = (eps / eps_bar)^eps_power gain selector @ v``
        at every ``eps`` in ``(0, eps_bar]`` (``gain`` is its value at ``eps_bar``): a
        linear part of the system, not a norm bound. The bounded LMI substitutes it instead
        of bounding it (:mod:`lrctl.stability.singular.exact`); every other engine uses the
        norm bound it implies, ``|phi| <= gain |selector @ v|``, which is true as well.
    eps_power : {0, 1}, optional
        The power of ``eps`` an exact coupling scales with (0 unless ``exact``).
    """

    label: str
    enters: str
    input_matrix: np.ndarray
    acts_on: str
    selector: np.ndarray
    gain: float
    formula: str
    method: str
    exact: bool = False
    eps_power: int = 0

    def __post_init__(self):
        _check_term(self, acts_on=True)
        object.__setattr__(self, "gain", _nonnegative(self.label, "gain", self.gain))
        if self.eps_power not in EPS_POWERS or (self.eps_power and not self.exact):
            raise ValueError(f"{self.label}: eps_power must be one of {EPS_POWERS}, and 0 "
                             f"unless exact; got {self.eps_power}")
        object.__setattr__(self, "exact", bool(self.exact))
        if self.enters == "fast_rate" and (self.acts_on != "eta" or self.exact):
            raise ValueError(f"{self.label}: a fast_rate term acts on eta and is a norm bound "
                             f"(acts_on 'eta', exact False); got acts_on {self.acts_on!r}, "
                             f"exact {self.exact}")
        object.__setattr__(self, "selector",
                           frozen_matrix(self.selector, f"{self.label}: selector"))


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
    method : {"analytic", "interval", "sampled"}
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
        S = frozen_matrix(self.selector, f"{self.label}: selector")
        W = frozen_matrix(self.weight, f"{self.label}: weight")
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
        object.__setattr__(self, "_responses", {})

    @property
    def peaking(self) -> tuple[str, ...]:
        """The components of eta(0) that grow like ``eps^-k``, ``k >= 1`` (empty: none)."""
        out = []
        for k, v in enumerate(self.eta0[1:], start=1):
            for i in np.flatnonzero(v):
                name = self.labels[i] if self.labels else f"eta[{i}]"
                out.append(f"{name} ~ eps^-{k}")
        return tuple(out)

    def impulse(self, selector: np.ndarray, A_f: np.ndarray, eps_bar: float) -> float:
        """A bound on ``int_0^inf |S eta_h(t)| dt`` for every eps in ``(0, eps_bar]``, where
        ``eta_h(t) = e^{A_f t / eps} eta(0)`` is the homogeneous fast solution (Remark 1).

        With ``s = t / eps`` the integral is ``int |S e^{A_f s} eps eta0(eps)| ds`` and
        ``eps eta0(eps) = sum_k eps^{1-k} eta0[k]``: at most
        ``eps_bar L(eta0[0]) + L(eta0[1])``, ``L(v) = int |S e^{A_f s} v| ds``, uniformly in
        eps; infinite when a part with ``k >= 2`` (an error in x~1) reaches ``S``.
        """
        total = 0.0
        for k, v in enumerate(self.eta0):
            if not np.any(v):
                continue
            key = (A_f.tobytes(), k)
            if key not in self._responses:   # one response per (A_f, eta0[k]), any selector
                self._responses[key] = impulse_response(A_f, v)
            L = float(l1_of_response(*self._responses[key], selector, per_row=False)[0])
            if L == 0.0:
                continue
            if k >= 2:
                return math.inf
            total += (eps_bar if k == 0 else 1.0) * L
        return total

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
            A = check_matrix(getattr(self, field), field, hurwitz=True).copy()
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


def fast_rate_reason(terms) -> str | None:
    """Why the fast part of a system is more than ``A_f``: its ``fast_rate`` couplings among
    ``terms``, named; None when there are none.

    The impulse split of Remark 1 (the homogeneous solution ``e^{A_f t / eps} eta(0)``) and
    the cross-term LMI assume that it is ``A_f`` alone, so they refuse such a system with
    this sentence instead of ignoring the couplings.
    """
    rate = [t.label for t in terms if t.enters == "fast_rate"]
    return f"couplings at the fast rate ({', '.join(rate)})" if rate else None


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


def impulse_gains(system: SingularSystem, terms, eps: float) -> tuple:
    """``m_i = k_i sup_{eps' <= eps} int |S_i eta_h| dt`` per term (0 for a term on x): the
    L1 size of what the homogeneous fast solution injects through each coupling
    (:meth:`InitialCondition.impulse`)."""
    return tuple(t.gain * system.initial.impulse(t.selector, system.A_f, eps)
                 if t.acts_on == "eta" and t.gain > 0.0 else 0.0 for t in terms)


def impulse_kick(terms, P_x, P_f, impulse) -> float:
    """``sum_i ||P^{1/2} G_i|| m_i`` (``P = P_x`` for a slow term, ``P_f`` for a fast one)."""
    total = 0.0
    for t, m in zip(terms, impulse):
        if m == 0.0:
            continue
        P = P_x if t.enters == "slow" else P_f
        G = t.input_matrix
        total += math.sqrt(max(float(np.linalg.eigvalsh(G.T @ P @ G)[-1]), 0.0)) * m
    return total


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


def preconditioner(system: SingularSystem) -> np.ndarray:
    """``R = H^{-1/2}``, ``H = sum_l S_l^T W_l S_l / c_l`` (identity if H is singular)."""
    H = sum(f.matrix for f in system.domain)
    w, V = np.linalg.eigh(0.5 * (H + H.T))
    if not w[0] > 1e-12 * w[-1]:
        return np.eye(system.n)
    return (V / np.sqrt(w)) @ V.T


def in_coordinates(system: SingularSystem, R: np.ndarray) -> SingularSystem:
    """The same system in ``z`` with ``x = R z`` (terms, inputs, domain and x0 moved)."""
    R_inv = np.linalg.inv(R)

    def move(term: NormBound) -> NormBound:
        G = R_inv @ term.input_matrix if term.enters == "slow" else term.input_matrix
        S = term.selector @ R if term.acts_on == "x" else term.selector
        return NormBound(term.label, term.enters, G, term.acts_on, S, term.gain, term.formula,
                         term.method, term.exact, term.eps_power)

    consts = tuple(ConstantBound(c.label, c.enters,
                                 R_inv @ c.input_matrix if c.enters == "slow" else c.input_matrix,
                                 c.bound, c.formula, c.method) for c in system.constant_inputs)
    domain = tuple(DomainFactor(f.label, f.selector @ R, f.weight, f.level) for f in system.domain)
    initial = InitialCondition(R_inv @ system.initial.x0, system.initial.eta0, system.initial.labels)
    return SingularSystem(A_x=R_inv @ system.A_x @ R, A_f=system.A_f,
                          terms=lambda eps: [move(t) for t in system.terms_at(eps)],
                          name=f"{system.name} (preconditioned)", constant_inputs=consts,
                          domain=domain, initial=initial)
