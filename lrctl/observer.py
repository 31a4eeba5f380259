"""Extended high-gain observer (EHGO), paper eq. (9), with the errata of docs/theory.md §4.

One channel of the observer estimates a chain ``(x1, x2, sigma)`` with
``x1' = x2``, ``x2' = (known part) + sigma`` and ``sigma' = unknown``. The platform has three
such channels (x, y, alpha), the carrier one (beta). With normalized poles ``p_i`` the gains are
``rho = coefficients of prod(s - p_i)`` and the physical observer poles are ``p_i / eps``.
"""

from __future__ import annotations

import numpy as np

from .exceptions import ConfigError

#: The chain matrix A2 of one channel (printed 2x3 in the paper; it is 3x3).
CHAIN_A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])
CHAIN_C = np.array([[1.0, 0.0, 0.0]])


def observer_coefficients(normalized_poles) -> np.ndarray:
    """Return ``rho = (rho1, rho2, rho3)`` with ``s^3 + rho1 s^2 + rho2 s + rho3 = prod(s - p_i)``.

    Parameters
    ----------
    normalized_poles : sequence of 3 complex
        Poles of the normalized observer; complex ones must come in conjugate pairs and
        all must have negative real part. Repeated poles are allowed (``control.place``
        rejects them, ``numpy.poly`` does not).

    Returns
    -------
    rho : ndarray, shape (3,)
    """
    poles = np.asarray(normalized_poles, dtype=complex).ravel()
    if poles.size != 3:
        raise ConfigError("observer.poles", f"got {poles.size} poles; the EHGO needs exactly 3")
    if np.any(poles.real >= 0):
        raise ConfigError(
            "observer.poles",
            f"{_fmt_poles(poles)} has a pole with Re >= 0; allowed: Re < 0 (normalized, 1/s)",
        )
    coeffs = np.poly(poles)
    if np.max(np.abs(coeffs.imag)) > 1e-9 * max(1.0, np.max(np.abs(coeffs.real))):
        raise ConfigError(
            "observer.poles",
            f"{_fmt_poles(poles)} is not closed under conjugation; complex poles must come in pairs",
        )
    return coeffs.real[1:].copy()


def _fmt_poles(poles) -> str:
    return "[" + ", ".join(f"{p.real:g}{p.imag:+g}j" if p.imag else f"{p.real:g}" for p in poles) + "]"


def fast_matrix(rho) -> np.ndarray:
    """The normalized error matrix ``A0 = A - rho C`` of one channel (Lemma 2)."""
    rho = np.asarray(rho, dtype=float)
    return CHAIN_A - rho.reshape(3, 1) @ CHAIN_C


def observer_gain(rho, eps: float) -> np.ndarray:
    """Physical gain ``H = (rho1/eps, rho2/eps^2, rho3/eps^3)`` of one channel."""
    rho = np.asarray(rho, dtype=float)
    return rho / np.array([eps, eps**2, eps**3])


def observer_gain_acker(normalized_poles, eps: float) -> np.ndarray:
    """The same gain by Ackermann's formula in python-control (duality: place ``A^T``)."""
    import control

    poles = np.asarray(normalized_poles, dtype=complex) / eps
    return np.asarray(control.acker(CHAIN_A.T, CHAIN_C.T, poles)).ravel()
