"""Constants of one EHGO channel (paper Lemma 2; docs/theory.md §5).

One channel's scaled estimation error ``eta = ((x1 - x1^)/eps^2, (x2 - x2^)/eps, sigma - sigma^)``
obeys ``eps eta' = A0 eta + eps B w`` with ``A0`` from :func:`lrctl.observer.fast_matrix`
and ``B = (0, 0, 1)``: the perturbation ``w`` (the derivative of the lumped disturbance)
enters the sigma row. The numbers here are those the eps* bounds are built from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..observer import fast_matrix
from .lyapunov import LyapunovSolution, lyapunov_solution, sharpened_lyapunov, slycot_installed

#: Perturbation input of one channel's scaled error: ``w`` enters the sigma row.
PERTURBATION_B = np.array([[0.0], [0.0], [1.0]])

_GRID_DECADES = 4.0   # the grid spans this many decades either side of the pole scale
_GRID_POINTS = 4001
_HINF_RTOL = 1e-6     # the Hamiltonian test certifies (1 + _HINF_RTOL) * norm as an upper bound


@dataclass(frozen=True)
class ObserverConstants:
    """The constants of one observer channel.

    Attributes
    ----------
    rho : ndarray, shape (3,)
        Observer coefficients.
    A0 : ndarray, shape (3, 3)
        ``[[-rho1, 1, 0], [-rho2, 0, 1], [-rho3, 0, 0]]``.
    lyapunov : LyapunovSolution
        ``P0`` with ``P0 A0 + A0^T P0 <= -I`` (equation or sharpened).
    pb_norm : float
        ``||P0 B||`` with ``B = (0, 0, 1)``.
    hinf_norm : float
        ``sup_w ||(j w I - A0)^{-1} B||`` (normalized time).
    hinf_frequency : float
        Where the supremum is attained, in rad per normalized time unit (the physical
        frequency is this over ``eps``).
    hinf_certified : bool
        Whether the Hamiltonian test proved ``(1 + 1e-6) * hinf_norm`` an upper bound
        (no eigenvalue of the Hamiltonian matrix on the imaginary axis).
    hinf_crosscheck : float or None
        ``control.linfnorm`` of the same system, None when it cannot run.
    crosscheck_note : str
        Why the cross-check is None, or how far it is from ``hinf_norm``.
    normalized_poles : ndarray, shape (3,)
        Eigenvalues of ``A0`` (the ``p_i``), sorted, repeated ones merged to their mean.
    eps : float or None
        The scale parameter the physical poles are given for.
    physical_poles : ndarray or None
        ``p_i / eps`` when ``eps`` is given.
    """

    rho: np.ndarray
    A0: np.ndarray
    lyapunov: LyapunovSolution
    pb_norm: float
    hinf_norm: float
    hinf_frequency: float
    hinf_certified: bool
    hinf_crosscheck: float | None
    crosscheck_note: str
    normalized_poles: np.ndarray
    eps: float | None
    physical_poles: np.ndarray | None

    def __post_init__(self):
        for field in ("rho", "A0", "normalized_poles", "physical_poles"):
            value = getattr(self, field)
            if value is not None:
                value = np.array(value)
                value.setflags(write=False)
                object.__setattr__(self, field, value)
        if self.rho.shape != (3,) or self.A0.shape != (3, 3):
            raise ValueError("one channel has rho of shape (3,) and A0 of shape (3, 3)")
        if not (self.pb_norm > 0.0 and self.hinf_norm > 0.0 and self.hinf_frequency >= 0.0):
            raise ValueError("norms must be > 0 and the peak frequency >= 0")
        if (self.eps is None) != (self.physical_poles is None):
            raise ValueError("physical_poles go with eps")
        if self.eps is not None and not self.eps > 0.0:
            raise ValueError(f"eps must be > 0, got {self.eps}")

    @property
    def lambda_min(self) -> float:
        """``lambda_min(P0)``."""
        return self.lyapunov.lambda_min

    @property
    def lambda_max(self) -> float:
        """``lambda_max(P0)``."""
        return self.lyapunov.lambda_max


def observer_constants(rho, *, eps: float | None = None,
                       sharpen: bool = False) -> ObserverConstants:
    """Compute the constants of one observer channel.

    Parameters
    ----------
    rho : array_like, shape (3,)
        Observer coefficients (:func:`lrctl.observer.observer_coefficients`).
    eps : float, optional
        When given, the physical poles ``p_i / eps`` are reported too.
    sharpen : bool, optional
        Take ``P0`` from :func:`~lrctl.stability.lyapunov.sharpened_lyapunov` instead of
        the Lyapunov equation.

    Returns
    -------
    ObserverConstants

    Raises
    ------
    ConfigError
        If ``A0`` is not Hurwitz (the message names ``A0`` and lists its eigenvalues).
    """
    rho = np.asarray(rho, dtype=float).ravel()
    A0 = fast_matrix(rho)
    solve = sharpened_lyapunov if sharpen else lyapunov_solution
    lyap = solve(A0, name="A0")
    norm, frequency = hinf_norm(A0, PERTURBATION_B)
    crosscheck, note = _linfnorm_crosscheck(A0, PERTURBATION_B, norm)
    poles = _cluster_centroids(np.linalg.eigvals(A0))
    return ObserverConstants(
        rho=rho, A0=A0, lyapunov=lyap,
        pb_norm=float(np.linalg.norm(lyap.P @ PERTURBATION_B, 2)),
        hinf_norm=norm, hinf_frequency=frequency,
        hinf_certified=hamiltonian_bound_holds(A0, PERTURBATION_B, (1.0 + _HINF_RTOL) * norm),
        hinf_crosscheck=crosscheck, crosscheck_note=note,
        normalized_poles=poles, eps=eps,
        physical_poles=None if eps is None else poles / eps,
    )


def _cluster_centroids(eig: np.ndarray, rtol: float = 1e-4) -> np.ndarray:
    """Replace each cluster of eigenvalues by its mean, sorted; real when all are real.

    A repeated pole (the default -1, -1, -1) comes back from ``eigvals`` split by about
    ``machine eps ** (1/3)``; the mean of a cluster is well conditioned, its members are not.
    """
    eig = np.sort_complex(eig)
    out = eig.copy()
    unassigned = list(range(eig.size))
    while unassigned:
        i = unassigned[0]
        cluster = [j for j in unassigned
                   if abs(eig[j] - eig[i]) <= rtol * max(1.0, abs(eig[i]))]
        out[cluster] = np.mean(eig[cluster])
        unassigned = [j for j in unassigned if j not in cluster]
    out = np.sort_complex(out)
    return out.real if np.all(np.abs(out.imag) <= rtol * np.maximum(1.0, np.abs(out))) else out


def _gain(A: np.ndarray, B: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """``||(j w I - A)^{-1} B||_2`` for each ``w`` (the largest singular value)."""
    n = A.shape[0]
    M = 1j * omega[:, None, None] * np.eye(n) - A
    G = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (omega.size, *B.shape)))
    return np.linalg.norm(G, ord=2, axis=(1, 2))


def hinf_norm(A, B) -> tuple[float, float]:
    """H-infinity norm of ``(sI - A)^{-1} B`` for a Hurwitz ``A``, and its peak frequency.

    A dense logarithmic grid (plus ``w = 0``) spanning eight decades around the pole scale
    finds the peak; a bounded scalar search between the grid neighbours refines it. The
    result is a lower bound by construction; :func:`hamiltonian_bound_holds` turns it into
    a two-sided one.

    Returns
    -------
    norm : float
    frequency : float
        The maximizing ``w`` (0 for a peak at DC).
    """
    from scipy.optimize import minimize_scalar

    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    scale = float(np.max(np.abs(np.linalg.eigvals(A))))
    omega = np.concatenate([[0.0], scale * np.logspace(-_GRID_DECADES, _GRID_DECADES,
                                                      _GRID_POINTS)])
    gains = _gain(A, B, omega)
    i = int(np.argmax(gains))
    lo, hi = omega[max(i - 1, 0)], omega[min(i + 1, omega.size - 1)]
    refined = minimize_scalar(lambda w: -_gain(A, B, np.array([w]))[0], bounds=(lo, hi),
                              method="bounded", options={"xatol": 1e-10 * max(hi, 1e-300)})
    if -refined.fun > gains[i]:
        return float(-refined.fun), float(refined.x)
    return float(gains[i]), float(omega[i])


def hamiltonian_bound_holds(A, B, gamma: float) -> bool:
    """Whether ``||(sI - A)^{-1} B||_inf < gamma``, for Hurwitz ``A`` (C = I, D = 0).

    ``gamma`` is a singular value of ``(j w I - A)^{-1} B`` at some ``w`` exactly when the
    Hamiltonian ``[[A, B B^T / gamma], [-I / gamma, -A^T]]`` has the eigenvalue ``j w``;
    for a Hurwitz ``A`` the norm is below ``gamma`` iff no eigenvalue is imaginary.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n = A.shape[0]
    H = np.block([[A, B @ B.T / gamma], [-np.eye(n) / gamma, -A.T]])
    eig = np.linalg.eigvals(H)
    return bool(np.all(np.abs(eig.real) > 1e-9 * max(1.0, float(np.max(np.abs(eig))))))


def _linfnorm_crosscheck(A, B, norm: float) -> tuple[float | None, str]:
    # control.linfnorm needs slycot: without it, python-control (about 1 s to import, with
    # matplotlib) would only raise ControlSlycot.
    if not slycot_installed():
        return None, "control.linfnorm unavailable (it needs slycot, which is not installed)"
    import control

    sys = control.ss(A, B, np.eye(A.shape[0]), np.zeros((A.shape[0], B.shape[1])))
    try:
        value = float(control.linfnorm(sys)[0])
    except (ImportError, control.ControlSlycot) as exc:
        return None, f"control.linfnorm unavailable ({exc})"
    return value, f"control.linfnorm differs by {abs(value - norm):.3g}"
