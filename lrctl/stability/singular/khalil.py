"""Khalil's composite-Lyapunov bound on eps* (Theorems 11.3/11.4 of *Nonlinear Systems*),
in the global and the bounded sense (see :mod:`lrctl.stability.singular`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ...exceptions import ConfigError
from ..bisection import log_bisect
from ..lyapunov import LyapunovSolution, lyapunov_solution
from .problem import SingularSystem, input_bound, level_in_domain

@dataclass(frozen=True)
class KhalilBound:
    """Khalil's scalar bound, with every constant it is made of.

    ``V = x^T P_x x`` and ``W = eta^T P_f eta`` solve the Lyapunov equations with ``-I``,
    ``psi1 = |x|``, ``psi2 = |eta|``; each term contributes ``c = 2 ||P M|| k ||S||``
    (``P``, ``M`` its equation's Lyapunov and input matrices) to one of
    ``alpha1 = 1 - sum c`` (slow, on x), ``beta1`` (slow, on eta), ``beta2`` (fast, on x),
    ``gamma`` (fast, on eta) or ``alpha2 = 1 - sum c`` (fast_rate: inside the fast
    subsystem at its own rate, so it eats into the fast decay ``W' <= -alpha2 |eta|^2 / eps``).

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
          ("fast", "x"): "beta2", ("fast", "eta"): "gamma", ("fast_rate", "eta"): "alpha2"}


def khalil_constants(terms, P_x: np.ndarray, P_f: np.ndarray):
    sums = {"alpha1": 0.0, "alpha2": 0.0, "beta1": 0.0, "beta2": 0.0, "gamma": 0.0}
    contributions = []
    for term in terms:
        P = P_x if term.enters == "slow" else P_f
        c = (2.0 * np.linalg.norm(P @ term.input_matrix, 2) * term.gain
             * np.linalg.norm(term.selector, 2))
        role = _ROLES[term.enters, term.acts_on]
        sums[role] += c
        contributions.append((term.label, role, float(c)))
    alpha1, alpha2 = 1.0 - sums["alpha1"], 1.0 - sums["alpha2"]
    beta1, beta2, gamma = sums["beta1"], sums["beta2"], sums["gamma"]
    if alpha1 <= 0.0 or alpha2 <= 0.0:
        bound = 0.0
    else:
        denominator = alpha1 * gamma + beta1 * beta2
        bound = math.inf if denominator == 0.0 else alpha1 * alpha2 / denominator
    d = beta1 / (beta1 + beta2) if beta1 + beta2 > 0.0 else 0.5
    return bound, dict(alpha1=alpha1, alpha2=alpha2, beta1=beta1, beta2=beta2, gamma=gamma,
                       d=d, contributions=tuple(contributions))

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
    alpha1, alpha2, beta1, beta2, gamma = (constants[k] for k in
                                           ("alpha1", "alpha2", "beta1", "beta2", "gamma"))
    if alpha1 <= 0.0 or alpha2 <= 0.0 or not math.isfinite(W0) or not V0 < c_max:
        return None
    d = _D_GRID
    L11 = (1.0 - d) * alpha1
    L12 = -0.5 * ((1.0 - d) * beta1 + d * beta2)
    L22 = d * (alpha2 / eps - gamma)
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


class KhalilBoundedModel:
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
        _, constants = khalil_constants(terms, self.P_x.P, self.P_f.P)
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
        if constants["alpha2"] <= 0.0:
            return "alpha2 <= 0: the couplings at the fast rate alone defeat W"
        if not self.V0 < self.c_max:
            return (f"V(0) = {self.V0:.4g} >= c_max = {self.c_max:.4g}: the largest level set "
                    "of V inside Omega does not contain the initial state")
        return "no weight d and rate a keep both nu(0) and the ultimate bound s/a below (1-d) c_max"


def khalil_bounded(system, P_x, P_f, eps_hi, eps_lo, rtol) -> KhalilBound:
    model = KhalilBoundedModel(system, P_x, P_f)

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
    best = {eps_lo: (lo_point, lo_constants, lo_terms)}

    def certified(eps):
        point, constants, terms = model(eps)
        if point is not None:
            best[eps] = (point, constants, terms)
        return point is not None

    lo = log_bisect(certified, eps_lo, eps_hi, rtol=rtol).lo
    point = best[lo][0]
    return result(lo, *best[lo], False,
                  f"largest certified eps (Omega kept by the level {point['level']:.4g}: "
                  f"nu(0) = {point['initial_level']:.4g}, ultimate s/a = "
                  f"{point['ultimate_level']:.4g}, d = {point['d']:.3g}, a = {point['rate']:.3g})")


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
        return khalil_bounded(system, P_x, P_f, eps_hi, eps_lo, rtol)

    def evaluate(eps):
        terms = system.terms_at(eps)
        bound, constants = khalil_constants(terms, P_x.P, P_f.P)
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
    kept = {lo: (bound, constants, terms)}

    def certified(eps):
        kept[eps] = evaluate(eps)
        return eps <= kept[eps][0]

    lo = log_bisect(certified, lo, eps_hi, rtol=rtol).lo
    bound, constants, terms = kept[lo]
    return result(lo, constants, terms, True, False,
                  f"fixed point eps <= f(eps): f({lo:.6g}) = {bound:.6g}")
