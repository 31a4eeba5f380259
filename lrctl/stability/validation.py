"""The linear validation case of docs/theory.md §7: a known exact eps*.

Double integrator ``x'' = u + sigma`` with the model error ``sigma = theta1 x + theta2 x'``,
control ``u = -k1 x1^ - k2 x2^ - sigma^`` and a third-order EHGO with gains
``rho_i / eps^i``. Everything is linear, so the exact eps* is where the closed loop first
stops being Hurwitz. It is Hurwitz for every small eps whatever theta: as eps -> 0 its
spectrum tends to ``eig(A_x) U eig(A0)/eps`` because the estimate of sigma cancels it.

In the scaled error ``eta = ((x1 - x1^)/eps^2, (x2 - x2^)/eps, sigma - sigma^)``::

    x'       = A_x x + G c(eps)^T eta,            A_x = [[0, 1], [-k1, -k2]], G = (0, 1)
    eps eta' = A0 eta + eps B w,                  B = (0, 0, 1)
    w = sigma' = theta1 x2 + theta2 x2' = a^T x + theta2 c(eps)^T eta,
    c(eps) = (k1 eps^2, k2 eps, 1),  a = (-theta2 k1, theta1 - theta2 k2),

which :func:`comparison_system` writes as a :class:`~lrctl.stability.singular.SingularSystem`
so that :func:`benchmark` runs the plant's own eps* code on it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..exceptions import ConfigError
from ..observer import fast_matrix, observer_coefficients
from ..output import json_clean
from .bisection import log_bisect
from .observer_constants import PERTURBATION_B
from .singular import (KhalilBound, LMICertificate, NormBound, SingularSystem, khalil_eps_star,
                       lmi_eps_star)

#: Version of the ``lrctl benchmark-eps --json`` document (:meth:`ValidationCase.to_json`).
SCHEMA_VERSION = 1

_SPLITS = ("components", "norm")


def _gains(k, theta, rho):
    k1, k2 = (float(v) for v in k)
    theta1, theta2 = (float(v) for v in theta)
    rho = np.asarray(rho, dtype=float).ravel()
    if not (k1 > 0.0 and k2 > 0.0):
        raise ConfigError("k", f"need k1, k2 > 0 (A_x Hurwitz), got ({k1}, {k2})")
    if rho.shape != (3,):
        raise ConfigError("rho", f"need 3 observer coefficients, got {rho.size}")
    return k1, k2, theta1, theta2, rho


def closed_loop_matrix(k, theta, rho, eps: float) -> np.ndarray:
    """The exact closed loop in the original coordinates ``(x1, x2, x1^, x2^, sigma^)``.

    Parameters
    ----------
    k : (k1, k2)
    theta : (theta1, theta2)
    rho : (rho1, rho2, rho3)
    eps : float

    Returns
    -------
    ndarray, shape (5, 5)
    """
    k1, k2, theta1, theta2, (r1, r2, r3) = _gains(k, theta, rho)
    if not eps > 0.0:
        raise ConfigError("eps", f"must be > 0, got {eps}")
    h1, h2, h3 = r1 / eps, r2 / eps**2, r3 / eps**3
    # u = -k1 x1^ - k2 x2^ - sigma^; the observer's model of x2' is u + sigma^.
    return np.array([
        [0.0, 1.0, 0.0, 0.0, 0.0],
        [theta1, theta2, -k1, -k2, -1.0],
        [h1, 0.0, -h1, 1.0, 0.0],
        [h2, 0.0, -h2 - k1, -k2, 0.0],
        [h3, 0.0, -h3, 0.0, 0.0],
    ])


def scaled_closed_loop_matrix(k, theta, rho, eps: float) -> np.ndarray:
    """The same closed loop in ``(x1, x2, eta1, eta2, eta3)`` (similar to
    :func:`closed_loop_matrix`, so it has the same eigenvalues).

    It is the comparison system with every coupling at its exact value:
    ``[[A_x, G c^T], [B a^T, A0/eps + theta2 B c^T]]``. A certificate
    ``diag(P_x, P_f)`` from :func:`~lrctl.stability.singular.lmi_eps_star` must make
    ``P M + M^T P`` negative definite for every ``eps`` it covers.
    """
    k1, k2, theta1, theta2, rho = _gains(k, theta, rho)
    if not eps > 0.0:
        raise ConfigError("eps", f"must be > 0, got {eps}")
    c = np.array([[k1 * eps**2, k2 * eps, 1.0]])
    a = np.array([[-theta2 * k1, theta1 - theta2 * k2]])
    G = np.array([[0.0], [1.0]])
    return np.block([
        [np.array([[0.0, 1.0], [-k1, -k2]]), G @ c],
        [PERTURBATION_B @ a, fast_matrix(rho) / eps + theta2 * PERTURBATION_B @ c],
    ])


def _is_hurwitz(k, theta, rho, eps: float) -> bool:
    return bool(np.max(np.linalg.eigvals(closed_loop_matrix(k, theta, rho, eps)).real) < 0.0)


def exact_eps_star(k, theta, rho, *, eps_lo: float = 1e-3, eps_hi: float = 10.0,
                   points: int = 400, rtol: float = 1e-9) -> float:
    """The first eps at which the closed loop stops being Hurwitz.

    An eigenvalue sweep on a log grid of ``points`` values in ``[eps_lo, eps_hi]`` finds
    the first grid value that is not Hurwitz; bisection between it and its predecessor
    refines the crossing to ``rtol``. A loss and regain of stability entirely between two
    grid values would be missed (the grid is fine enough for the cases tested).

    Returns
    -------
    float
        The crossing, or ``math.inf`` when the loop is Hurwitz on the whole grid.

    Raises
    ------
    ConfigError
        If the loop is not Hurwitz at ``eps_lo`` (it should be, for every theta).
    """
    grid = np.geomspace(eps_lo, eps_hi, points)
    if not _is_hurwitz(k, theta, rho, grid[0]):
        raise ConfigError("theta", f"closed loop not Hurwitz at eps_lo = {eps_lo:g}; "
                                   "lower eps_lo")
    for prev, eps in zip(grid[:-1], grid[1:]):
        if not _is_hurwitz(k, theta, rho, eps):
            return float(log_bisect(lambda e: _is_hurwitz(k, theta, rho, e), prev, eps,
                                    rtol=rtol).lo)
    return math.inf


def comparison_system(k, theta, rho, *, split: str = "components") -> SingularSystem:
    """The validation case as a :class:`SingularSystem` (see the module docstring).

    Every term is analytic. On ``(0, eps_bar]`` the coefficients of ``c(eps)`` are at most
    those of ``c(eps_bar)``, which makes the gains nondecreasing.

    Parameters
    ----------
    split : {"components", "norm"}
        ``"components"``: ``c^T eta`` as three terms ``|c_i eta_i| <= c_i(eps_bar) |eta_i|``
        (slow, and times ``theta2`` in the fast equation) and ``a^T x`` exactly
        (``|a^T x| <= |a^T x|``, selector ``a^T``). ``"norm"``: the plain norm bounds
        ``|c^T eta| <= |c(eps_bar)| |eta|`` and ``|a^T x| <= |a| |x|`` (the
        "plain norm-bound S-procedure").
    """
    if split not in _SPLITS:
        raise ConfigError("split", f"{split!r}; allowed: {', '.join(_SPLITS)}")
    k1, k2, theta1, theta2, rho = _gains(k, theta, rho)
    a = np.array([[-theta2 * k1, theta1 - theta2 * k2]])
    G = np.array([[0.0], [1.0]])
    eta_rows = np.eye(3)
    # |c_i(eps) eta_i| <= c_i(eps_bar) |eta_i| on (0, eps_bar], component by component.
    parts = ("|k1 eps^2 eta1| <= k1 eps_bar^2 |eta1|", "|k2 eps eta2| <= k2 eps_bar |eta2|",
             "|eta3| <= |eta3|")

    def terms(eps_bar):
        c = np.array([k1 * eps_bar**2, k2 * eps_bar, 1.0])
        if split == "norm":
            return [
                NormBound("phi", "slow", G, "eta", eta_rows, float(np.linalg.norm(c)),
                          "|c(eps)^T eta| <= |c(eps_bar)| |eta|, c = (k1 eps^2, k2 eps, 1)",
                          "analytic"),
                NormBound("w_x", "fast", PERTURBATION_B, "x", np.eye(2), float(np.linalg.norm(a)),
                          "|a^T x| <= |a| |x|, a = (-theta2 k1, theta1 - theta2 k2)", "analytic"),
                NormBound("w_eta", "fast", PERTURBATION_B, "eta", eta_rows,
                          abs(theta2) * float(np.linalg.norm(c)),
                          "|theta2 c(eps)^T eta| <= |theta2| |c(eps_bar)| |eta|", "analytic"),
            ]
        slow = [NormBound(f"phi_{i + 1}", "slow", G, "eta", eta_rows[[i]], float(c[i]),
                          parts[i], "analytic") for i in range(3)]
        fast = [NormBound(f"w_eta{i + 1}", "fast", PERTURBATION_B, "eta", eta_rows[[i]],
                          abs(theta2) * float(c[i]), f"|theta2| times ({parts[i]})", "analytic")
                for i in range(3)]
        exact_x = NormBound("w_x", "fast", PERTURBATION_B, "x", a, 1.0,
                            "|a^T x| <= |a^T x|, a = (-theta2 k1, theta1 - theta2 k2) (exact)",
                            "analytic")
        return slow + [exact_x] + fast

    return SingularSystem(A_x=np.array([[0.0, 1.0], [-k1, -k2]]), A_f=fast_matrix(rho),
                          terms=terms, name=f"validation ({split})")


@dataclass(frozen=True)
class ValidationCase:
    """The validation case's three eps*: exact, and the Khalil and LMI lower bounds.

    Attributes
    ----------
    k, theta : (float, float)
        The gains ``(k1, k2)`` and the model error ``(theta1, theta2)``.
    poles : tuple of float
        The normalized observer poles.
    rho : ndarray, shape (3,)
        The observer coefficients they give.
    split : {"components", "norm"}
        How the comparison system bounds the coupling (:func:`comparison_system`).
    exact : float
        The exact eps* [s]: where the closed loop first stops being Hurwitz.
    khalil_bound : KhalilBound
    lmi_certificate : LMICertificate
    lmi_seconds : float
        Wall time of the LMI bisection [s].
    hurwitz_small_eps : bool
        The closed loop at ``eps = 1e-3`` is Hurwitz.
    """

    k: tuple
    theta: tuple
    poles: tuple
    rho: np.ndarray
    split: str
    exact: float
    khalil_bound: KhalilBound
    lmi_certificate: LMICertificate
    lmi_seconds: float
    hurwitz_small_eps: bool

    @property
    def khalil(self) -> float:
        """Khalil's eps* [s]."""
        return self.khalil_bound.eps_star

    @property
    def lmi(self) -> float:
        """The LMI certificate's eps* [s]."""
        return self.lmi_certificate.eps_star

    @property
    def ordered(self) -> bool:
        """``khalil <= lmi <= exact``: each bound below the next (what must hold)."""
        return self.khalil <= self.lmi <= self.exact

    def to_json(self) -> dict:
        """The ``lrctl benchmark-eps --json`` document (schema :data:`SCHEMA_VERSION`) as
        plain data, a non-finite number as None."""
        kh, lmi = self.khalil_bound, self.lmi_certificate
        return json_clean({
            "schema_version": SCHEMA_VERSION,
            "k": list(self.k), "theta": list(self.theta), "poles": list(self.poles), "rho": self.rho,
            "exact": self.exact, "khalil": self.khalil, "lmi": self.lmi,
            "khalil_constants": {"alpha1": kh.alpha1, "alpha2": kh.alpha2, "beta1": kh.beta1,
                                 "beta2": kh.beta2, "gamma": kh.gamma, "d": kh.d},
            "lmi_solver": lmi.solver, "lmi_seconds": self.lmi_seconds,
            "lmi_bisection": [{"eps": s.eps, "status": s.status, "certified": s.certified} for s in lmi.history],
        })


def benchmark(k1: float, k2: float, theta1: float, theta2: float, poles, *,
              split: str = "components", eps_hi: float = 10.0, tol: float = 0.01) -> ValidationCase:
    """Exact eps* against the Khalil and LMI lower bounds of the plant's own engine.

    Parameters
    ----------
    k1, k2 : float
        State-feedback gains (> 0).
    theta1, theta2 : float
        The model error ``sigma = theta1 x + theta2 x'``.
    poles : sequence of 3
        Normalized observer poles.
    split : {"components", "norm"}
        Passed to :func:`comparison_system`.
    eps_hi : float, optional
        Upper end for every search.
    tol : float, optional
        Relative tolerance of the LMI bisection.

    Returns
    -------
    ValidationCase
        ``khalil <= lmi <= exact`` (:attr:`ValidationCase.ordered`) is what the tests hold
        them to; :meth:`ValidationCase.to_json` is ``lrctl benchmark-eps --json``.

    Examples
    --------
    >>> case = benchmark(4.0, 4.0, 1.0, 0.5, (-1.0, -1.0, -1.0))
    >>> case.ordered, round(case.exact, 3)
    (True, 0.618)
    """
    rho = observer_coefficients(poles)
    k, theta = (k1, k2), (theta1, theta2)
    system = comparison_system(k, theta, rho, split=split)
    khalil = khalil_eps_star(system, eps_hi=eps_hi)
    start = time.perf_counter()
    lmi = lmi_eps_star(system, eps_hi=eps_hi, tol=tol)
    seconds = time.perf_counter() - start
    return ValidationCase(
        k=(float(k1), float(k2)), theta=(float(theta1), float(theta2)),
        poles=tuple(float(p) for p in poles), rho=rho, split=split,
        exact=exact_eps_star(k, theta, rho, eps_hi=eps_hi), khalil_bound=khalil,
        lmi_certificate=lmi, lmi_seconds=seconds, hurwitz_small_eps=_is_hurwitz(k, theta, rho, 1e-3))
