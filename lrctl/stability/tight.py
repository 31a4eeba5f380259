"""The tight construction of Omega: the same proof, with constants that are not thrown away.

The paper builds Omega from three bounds, each sound and each loose:

- ``ell`` of (14): ``sup u1 sqrt(1 + L^2) / lambda_min(M)`` bounds the derivative of e_beta in
  beta~1 in every direction, while e_beta moves only along the thrust direction ``B``:
  ``sup u1 sqrt(lambda_max(B^T M^-2 B))`` is the exact factor
  (:func:`~lrctl.stability.domain.lipschitz_from_thrust` with ``direction=True``).
- ``Omega_e`` of (16): ``c_e = lambda_max(P_e) (2 lambda_max(P_e) ell delta)^2`` from
  ``V_e' <= -|e|^2 + 2 lambda_max(P_e) |e| ell delta``. But e obeys
  ``e' = A_e e + B_e e_beta`` with ``|e_beta| <= ell delta`` on Omega_beta: a linear system with a
  peak-bounded input, whose invariant ellipsoids are known exactly (Boyd, El Ghaoui, Feron,
  Balakrishnan 1994, *LMIs in System and Control Theory*, §6.1.3): ``{e^T Q^-1 e <= 1}`` is
  invariant for ``|w| <= 1`` when ``A Q + Q A^T + a Q + B B^T / a <= 0`` for some ``a > 0``.
  For fixed ``a`` the smallest such ``Q`` solves the Lyapunov *equation*
  ``(A + a/2 I) Q + Q (A + a/2 I)^T + B B^T / a = 0`` (any feasible Q dominates it), so only
  the scalar ``a`` is searched (:func:`invariant_ellipsoid`). The peak-to-peak (L1) bound
  ``sup |C e(t)| <= int |C e^{A t} B| dt sup |w|`` (:func:`peak_to_peak`) is tighter still
  per output, but it bounds a box, not an ellipsoid, and is reported only.
- ``c_beta = lambda_min(P_beta) delta^2`` guarantees ``|beta~| <= delta``, but the coupling
  needs only ``|beta~1| <= delta``: the largest such level is ``delta^2 / (P_beta^-1)_11``
  (:func:`c_beta_tight`).

Everything here is analytic (Lyapunov equations and eigenvalues); the factors are reported
next to the paper's in ``lrctl verify``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
import scipy.integrate
import scipy.linalg

from .matrices import check_matrix

__all__ = ["Ellipsoid", "c_beta_tight", "impulse_response", "invariant_ellipsoid",
           "l1_of_response", "peak_to_peak",
           "platform_input_matrix", "rate_grid_minimum"]

#: Points of the log grid over a rate before the golden-section refinement.
RATE_GRID = 40
#: Golden-section steps of the refinement (the bracket shrinks by 0.618 each).
RATE_REFINE = 30
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0


def platform_input_matrix() -> np.ndarray:
    """``B_e``: e_beta enters ``e2'`` (``e2' = -k1 e1 - k2 e2 + e_beta``), shape (6, 3)."""
    return np.vstack([np.zeros((3, 3)), np.eye(3)])


def c_beta_tight(P_beta: np.ndarray, delta: float) -> float:
    """``delta^2 / (P_beta^-1)_11``: the largest level of ``beta~^T P_beta beta~`` on which
    ``|beta~1| <= delta`` (the sup of ``|beta~1|`` over the ellipsoid is
    ``sqrt(c (P_beta^-1)_11)``)."""
    return float(delta**2 / np.linalg.inv(np.asarray(P_beta, dtype=float))[0, 0])


def rate_grid_minimum(f, lo: float, hi: float, *, points: int = RATE_GRID,
                      refine: int = RATE_REFINE) -> tuple[float, float]:
    """A global search for the minimum of ``f`` over ``log a`` in ``[log lo, log hi]``.

    A log grid of ``points`` values first (a unimodality assumption would miss a second
    basin), then a golden-section search between the grid neighbours of the best point.
    ``f`` may return ``inf`` (infeasible). Returns ``(a, f(a))`` of the best point seen.
    """
    grid = np.geomspace(lo, hi, points)
    values = [f(a) for a in grid]
    best = int(np.argmin(values))
    seen = {float(grid[best]): values[best]}
    a, b = math.log(grid[max(best - 1, 0)]), math.log(grid[min(best + 1, points - 1)])
    c, d = b - _GOLDEN * (b - a), a + _GOLDEN * (b - a)
    fc, fd = f(math.exp(c)), f(math.exp(d))
    seen[math.exp(c)], seen[math.exp(d)] = fc, fd
    for _ in range(refine):
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = f(math.exp(c))
            seen[math.exp(c)] = fc
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = f(math.exp(d))
            seen[math.exp(d)] = fd
    arg = min(seen, key=seen.get)
    return float(arg), float(seen[arg])


@dataclass(frozen=True)
class Ellipsoid:
    """An invariant ellipsoid ``{e : e^T Q^-1 e <= 1}`` for ``e' = A e + B w``, ``|w| <= 1``.

    Attributes
    ----------
    Q : ndarray
        Solves ``(A + a/2 I) Q + Q (A + a/2 I)^T + B B^T / a = 0``.
    rate : float
        ``a``.
    objective : float
        The value the rate was chosen to minimize.
    residual : float
        ``max |A Q + Q A^T + a Q + B B^T / a|`` (round-off).
    """

    Q: np.ndarray
    rate: float
    objective: float
    residual: float

    @property
    def P(self) -> np.ndarray:
        """``Q^-1``: the ellipsoid is ``{e^T P e <= 1}``."""
        return np.linalg.inv(self.Q)


def _minimal_Q(A: np.ndarray, B: np.ndarray, a: float) -> np.ndarray | None:
    """The least Q at rate a, or None when SciPy warns that A + a/2 I is nearly singular
    (the rate is then too close to the admissible limit to be trusted)."""
    Aa = A + 0.5 * a * np.eye(A.shape[0])
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        try:
            Q = scipy.linalg.solve_continuous_lyapunov(Aa, -B @ B.T / a)
        except RuntimeWarning:
            return None
    return 0.5 * (Q + Q.T)


def invariant_ellipsoid(A, B, objective) -> Ellipsoid:
    """The invariant ellipsoid of Boyd et al. §6.1.3 whose ``objective(Q)`` is least.

    Parameters
    ----------
    A : array_like (n, n)
        Hurwitz.
    B : array_like (n, m)
        Input matrix of the peak-bounded input ``|w| <= 1``.
    objective : callable
        ``objective(Q) -> float`` to minimize over the rate ``a`` in
        ``(0, 2 min(-Re eig(A)))`` (the admissible rates: ``A + a/2 I`` must be Hurwitz).

    Returns
    -------
    Ellipsoid
    """
    A = check_matrix(A, "A", hurwitz=True)
    B = np.asarray(B, dtype=float)
    a_max = 2.0 * float(np.min(-np.linalg.eigvals(A).real))

    def f(a):
        Q = _minimal_Q(A, B, a)
        if Q is None or not np.all(np.isfinite(Q)) or not np.linalg.eigvalsh(Q)[0] > 0.0:
            return math.inf
        return float(objective(Q))

    a, value = rate_grid_minimum(f, 1e-6 * a_max, a_max * (1.0 - 1e-6))
    Q = _minimal_Q(A, B, a)
    residual = float(np.max(np.abs(A @ Q + Q @ A.T + a * Q + B @ B.T / a)))
    return Ellipsoid(Q=Q, rate=a, objective=value, residual=residual)


def impulse_response(A, B, *, points: int = 4001) -> tuple[np.ndarray, np.ndarray]:
    """``(t, X)`` with ``X[k] = e^{A t_k} B`` on ``points`` samples of 40 time constants of
    the slowest mode of ``A`` (the horizon of :func:`peak_to_peak`)."""
    A = check_matrix(A, "A", hurwitz=True)
    B = np.asarray(B, dtype=float)
    B = B.reshape(-1, 1) if B.ndim == 1 else B
    slowest = float(np.min(-np.linalg.eigvals(A).real))
    t = np.linspace(0.0, 40.0 / slowest, points)
    step = scipy.linalg.expm(A * (t[1] - t[0]))
    X = np.empty((points, *B.shape))
    X[0] = B
    for k in range(1, points):
        X[k] = step @ X[k - 1]
    return t, X


def l1_of_response(t: np.ndarray, X: np.ndarray, C, *, per_row: bool) -> np.ndarray:
    """``int |C X(t)|`` over the samples (trapezoidal), per row of ``C`` or as a whole; the
    tail past the horizon (40 time constants) is below round-off for the systems lrctl
    meets and is estimated from the last sample, not bounded."""
    Y = np.einsum("ij,kjl->kil", np.atleast_2d(np.asarray(C, dtype=float)), X)
    norms = np.linalg.norm(Y, axis=(1, 2) if not per_row else 2)
    norms = norms[:, None] if not per_row else norms
    rate = 40.0 / t[-1]
    return scipy.integrate.trapezoid(norms, t, axis=0) + norms[-1] / rate


def peak_to_peak(A, B, C, *, points: int = 4001) -> np.ndarray:
    """``int_0^inf |C_i e^{A t} B| dt`` per row ``C_i``: ``sup |C_i e(t)|`` for ``|w| <= 1``
    from ``e(0) = 0`` (the L1 norm of the impulse response, row by row), by the trapezoidal
    rule on :func:`impulse_response`."""
    t, X = impulse_response(A, B, points=points)
    return l1_of_response(t, X, C, per_row=True)
