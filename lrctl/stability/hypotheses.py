"""The hypotheses of the proof, each turned into a :class:`Check`.

- Hurwitz matrices: A_e (7a), A_beta (7b) and the observer's A0 (Lemma 2), by eigenvalues.
- Assumption 2: ``sup |beta^c| < pi/2 - delta`` over the domain; and ``u1^c > 0`` there,
  without which (6) has no attitude.
- Saturation inactive on the domain: every clip level at least the supremum of the
  quantity it clips (then ``|sat(x^) - x| <= |x^ - x|`` inside Omega, which is what lets the
  Lipschitz bounds of :mod:`lrctl.stability.plant_eps` hold for the saturated estimates).
- Lemma 1 with the composite ``V = d V_e + V_beta``, see :func:`lemma1`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .domain import DomainEvaluation, SaturationBound
from .lyapunov import LyapunovSolution


@dataclass(frozen=True)
class Check:
    """A verdict on one hypothesis or constant of the proof.

    Attributes
    ----------
    name : str
    reference : str
        Where the paper states it: ``"eq. (16)"``, ``"Assumption 2"``, ``"Lemma 1"``, ...
    value, threshold : float or None
        What was computed and what it is held to (None when it could not be computed;
        ``note`` says why).
    passed : bool
    method : str
        How ``value`` was obtained: ``"analytic"``, ``"sampled (N points)"``,
        ``"LMI (CLARABEL)"``, ``"simulation"``, ...
    note : str
        The relation tested and anything a reader needs to interpret it.
    """

    name: str
    reference: str
    value: float | None
    threshold: float | None
    passed: bool
    method: str
    note: str = ""

    def __post_init__(self):
        for field in ("value", "threshold"):
            v = getattr(self, field)
            if v is not None and not math.isfinite(v):
                object.__setattr__(self, field, None)
                object.__setattr__(self, "note", f"{self.note}; {field} was {v!r}".lstrip("; "))
            elif v is not None:
                object.__setattr__(self, field, float(v))
        object.__setattr__(self, "passed", bool(self.passed))


def hurwitz_check(A, *, name: str, reference: str) -> Check:
    """``max Re eig(A) < 0``."""
    top = float(np.max(np.linalg.eigvals(np.asarray(A, dtype=float)).real))
    return Check(f"{name} Hurwitz", reference, top, 0.0, top < 0.0, "analytic (eigenvalues)",
                 "max Re(eig) < 0")


def assumption_2(evaluation: DomainEvaluation, delta: float) -> Check:
    """``sup |beta^c| < pi/2 - delta`` over the sampled domain."""
    threshold = math.pi / 2 - delta
    return Check("sup |beta^c| < pi/2 - delta", "Assumption 2", evaluation.beta_c_sup, threshold,
                 evaluation.beta_c_sup < threshold, evaluation.method,
                 "carrier attitude command stays delta away from horizontal thrust")


def thrust_positive(evaluation: DomainEvaluation) -> Check:
    """``inf u1^c > 0`` over the sampled domain."""
    return Check("inf u1^c > 0", "eq. (6)", evaluation.u1_inf, 0.0, evaluation.u1_inf > 0.0,
                 evaluation.method, "the allocation (6) defines beta^c only where u1^c > 0")


def saturation_checks(bounds: Sequence[SaturationBound]) -> list[Check]:
    """One check per clip level: ``sup over the domain <= level``."""
    out = []
    for b in bounds:
        out.append(Check(
            f"saturation {b.name} inactive on the domain", "§III-C (peaking)", b.sup, b.level,
            b.inactive, b.method,
            f"sup = {b.formula}; suggested level (margin x sup) = {b.suggested:.6g}"))
    return out


@dataclass(frozen=True)
class Lemma1:
    """Lemma 1's composite Lyapunov function ``V = d V_e + V_beta`` and its rate.

    With ``|e_beta| <= ell |beta~1| <= ell |beta~|`` on Omega, (13) and ``V_beta' = -|beta~|^2``
    give ::

        V' <= -d |e|^2 + 2 d lambda_max(P_e) ell |e| |beta~| - |beta~|^2 = -z^T Q z,
        Q = [[d, -d k], [-d k, 1]],  k = lambda_max(P_e) ell,  z = (|e|, |beta~|),

    negative definite iff ``0 < d < 1/k^2``. With
    ``V <= max(d lambda_max(P_e), lambda_max(P_beta)) |z|^2`` this gives ``V' <= -rate V``,
    ``rate = lambda_min(Q) / max(d lambda_max(P_e), lambda_max(P_beta))``. ``d`` is chosen
    to maximize that rate over the open range (a bounded scalar search in ``log d``).

    Attributes
    ----------
    d_range : (float, float)
        ``(0, 1/k^2)``, open.
    d : float
    rate : float
        Guaranteed exponential rate of V [1/s] (half of it for ``|z|``).
    q_min : float
        ``lambda_min(Q)`` at ``d``.
    lipschitz : float
        The ell used.
    """

    d_range: tuple
    d: float
    rate: float
    q_min: float
    lipschitz: float


def _rate(d: float, k: float, lam_e: float, lam_b: float) -> tuple[float, float]:
    q_min = 0.5 * ((d + 1.0) - math.sqrt((d - 1.0) ** 2 + 4.0 * (d * k) ** 2))
    return q_min / max(d * lam_e, lam_b), q_min


def lemma1(P_e: LyapunovSolution, P_beta: LyapunovSolution, lipschitz: float) -> Lemma1:
    """The admissible range of d, the d of largest guaranteed rate, and that rate."""
    from scipy.optimize import minimize_scalar

    k = P_e.lambda_max * lipschitz
    hi = 1.0 / k**2
    lam_e, lam_b = P_e.lambda_max, P_beta.lambda_max
    # The rate vanishes at both ends of (0, hi); search strictly inside, in log d.
    res = minimize_scalar(lambda s: -_rate(math.exp(s), k, lam_e, lam_b)[0],
                          bounds=(math.log(hi) - 30.0, math.log(hi) - 1e-9), method="bounded",
                          options={"xatol": 1e-10})
    d = math.exp(res.x)
    rate, q_min = _rate(d, k, lam_e, lam_b)
    return Lemma1(d_range=(0.0, hi), d=d, rate=rate, q_min=q_min, lipschitz=float(lipschitz))


def lemma1_check(result: Lemma1) -> Check:
    """The composite V decreases at a positive guaranteed rate."""
    return Check("composite V = d V_e + V_beta decreases", "Lemma 1", result.rate, 0.0,
                 result.rate > 0.0, "analytic",
                 f"d = {result.d:.6g} in (0, {result.d_range[1]:.6g}) maximizes the rate; "
                 "V' <= -rate V")
