"""Matrix checks shared by the stability modules, each naming the matrix it rejects.

python-control checks shapes in one helper (``control.statesp._ssmatrix`` and friends) and
names the argument in its error; these do the same for the stability layer. A rejected
matrix is a :class:`~lrctl.exceptions.ConfigError` (a user's gains or poles produced it),
except in :func:`frozen_matrix`, which guards the engine's own dataclasses and raises
``ValueError``.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ConfigError

__all__ = ["check_matrix", "frozen_matrix", "symmetric"]


def check_matrix(A, name: str, *, hurwitz: bool = False) -> np.ndarray:
    """``A`` as a finite, non-empty, square float array (and Hurwitz if asked).

    Parameters
    ----------
    A : array_like
    name : str
        The matrix's name in the error message, e.g. ``"A_e"``.
    hurwitz : bool, optional
        Also require every eigenvalue to have a negative real part.

    Returns
    -------
    ndarray
        ``A`` as a float array (not a copy when it already is one).

    Raises
    ------
    ConfigError
        Naming ``name``, the defect and what is allowed.

    Examples
    --------
    >>> check_matrix([[-1.0, 0.0], [0.0, -2.0]], "A", hurwitz=True).shape
    (2, 2)
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] == 0:
        raise ConfigError(name, f"must be a non-empty square matrix, got shape {A.shape}")
    if not np.all(np.isfinite(A)):
        raise ConfigError(name, "has non-finite entries")
    if hurwitz:
        eig = np.linalg.eigvals(A)
        if np.max(eig.real) >= 0.0:
            listed = ", ".join(f"{z.real:.6g}{z.imag:+.6g}j" for z in eig)
            raise ConfigError(name, f"is not Hurwitz: eigenvalues [{listed}]; "
                                    "allowed: every eigenvalue with Re < 0")
    return A


def frozen_matrix(value, what: str) -> np.ndarray:
    """A read-only float copy of a non-empty finite 2-D array (``ValueError`` naming ``what``)."""
    M = np.array(value, dtype=float)
    if M.ndim != 2 or M.size == 0 or not np.all(np.isfinite(M)):
        raise ValueError(f"{what} must be a non-empty finite 2-D array, got shape {M.shape}")
    M.setflags(write=False)
    return M


def symmetric(P) -> np.ndarray:
    """The symmetric part ``(P + P^T) / 2`` of a solver answer, as a float array."""
    P = np.asarray(P, dtype=float)
    return 0.5 * (P + P.T)
