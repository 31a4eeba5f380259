"""Lyapunov matrices ``P`` with ``P A + A^T P <= -I`` (paper (11), (12); docs/theory.md §5).

Two constructions return the same :class:`LyapunovSolution`, so every downstream constant
can be computed from either:

- :func:`lyapunov_solution`: the equation ``P A + A^T P = -I``, solved by python-control
  and by SciPy (their conventions differ: ``control.lyap(A.T, I)`` and
  ``scipy.linalg.solve_continuous_lyapunov(A.T, -I)`` are both this equation). Without
  slycot, python-control's ``lyap`` is that very SciPy call (:func:`control_lyap`);
- :func:`sharpened_lyapunov`: an LMI for a ``P`` of (nearly) least condition number
  ``lambda_max/lambda_min`` subject to ``P A + A^T P <= -I``. Its condition number is
  never larger than the equation's; its eigenvalues are never smaller (the equation's
  solution is the least feasible ``P``), so it helps only constants that depend on the
  condition number.
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass

import numpy as np

from ..exceptions import ConfigError, SolverError
from .matrices import check_matrix, symmetric
from .lmi import LMIOutcome, check_negative_definite, check_positive_definite, solve_lmi

# control.lyap and SciPy must agree to this relative precision, or neither is trusted.
_AGREEMENT_RTOL = 1e-8
# Rounding allowance when re-checking "P A + A^T P <= -I" after the exact rescaling.
_ROUNDING = 1e-9
# Stage-1 margin of P A + A^T P < 0, relative to ||A||: small, so t* is near the infimum.
_TINY = 1e-6


@dataclass(frozen=True)
class LyapunovSolution:
    """A symmetric ``P > 0`` with ``P A + A^T P <= -I``.

    Attributes
    ----------
    name : str
        The matrix ``A`` it belongs to (e.g. ``"A_e"``), used in messages.
    P : ndarray, shape (n, n)
        Exactly symmetric, read-only.
    residual_control, residual_scipy : float or None
        ``max |P A + A^T P + I|`` of each solver's own solution; None for the LMI, whose
        derivative form is an inequality.
    lambda_min, lambda_max : float
        Extreme eigenvalues of ``P``.
    derivative_lambda_max : float
        Largest eigenvalue of ``P A + A^T P``: ``-1`` for the equation, ``<= -1`` for the
        LMI, so ``V' <= -|x|^2`` for ``V = x^T P x`` either way.
    method : {"lyapunov", "lmi"}
    outcome : LMIOutcome or None
        The solver record of the LMI; None for the equation.
    """

    name: str
    P: np.ndarray
    residual_control: float | None
    residual_scipy: float | None
    lambda_min: float
    lambda_max: float
    derivative_lambda_max: float
    method: str = "lyapunov"
    outcome: LMIOutcome | None = None

    def __post_init__(self):
        P = np.array(self.P, dtype=float)
        if P.ndim != 2 or P.shape[0] != P.shape[1] or not np.array_equal(P, P.T):
            raise ValueError(f"{self.name}: P must be a symmetric square matrix")
        P.setflags(write=False)
        object.__setattr__(self, "P", P)
        if not 0.0 < self.lambda_min <= self.lambda_max:
            raise ValueError(f"{self.name}: need 0 < lambda_min <= lambda_max")
        if not self.derivative_lambda_max < 0.0:
            raise ValueError(f"{self.name}: P A + A^T P must be negative definite")
        if self.method not in ("lyapunov", "lmi"):
            raise ValueError(f"{self.name}: method must be 'lyapunov' or 'lmi'")
        from_lmi = self.method == "lmi"
        if (self.outcome is not None) != from_lmi:
            raise ValueError(f"{self.name}: an outcome goes with method 'lmi' only")
        if from_lmi != (self.residual_control is None) or from_lmi != (self.residual_scipy is None):
            raise ValueError(f"{self.name}: residuals go with method 'lyapunov' only")

    @property
    def condition_number(self) -> float:
        """``lambda_max / lambda_min``."""
        return self.lambda_max / self.lambda_min


def slycot_installed() -> bool:
    """Whether slycot (SLICOT's Python wrapper) is installed, without importing it: with it,
    python-control has solvers of its own; without it, ``control.lyap`` is SciPy's and
    ``control.linfnorm`` raises."""
    return importlib.util.find_spec("slycot") is not None


def control_lyap(A_T: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """python-control's ``control.lyap(A_T, Q)``: ``A_T X + X A_T^T + Q = 0``.

    python-control solves it with SLICOT's ``sb03md`` when slycot is installed, and
    otherwise by ``scipy.linalg.solve_continuous_lyapunov(A_T, -Q)`` (``control.mateqn.lyap``,
    method ``"scipy"``), whose answer it then returns unchanged. Without slycot this makes
    that call itself, and does not import python-control: its import (scipy.signal,
    scipy.stats and matplotlib with it) cost ``lrctl verify`` about 1 s for one answer
    that is SciPy's to the bit (``tests/test_lyapunov.py`` holds python-control to it).
    The agreement check of :func:`lyapunov_solution` then compares SciPy with itself: a
    second solver is there only with slycot.
    """
    if not slycot_installed():
        import scipy.linalg

        return scipy.linalg.solve_continuous_lyapunov(A_T, -Q)
    import control

    return control.lyap(A_T, Q)


def _residual(P: np.ndarray, A: np.ndarray) -> float:
    return float(np.max(np.abs(P @ A + A.T @ P + np.eye(A.shape[0]))))


def lyapunov_solution(A, *, name: str) -> LyapunovSolution:
    """Solve ``P A + A^T P = -I`` with python-control and with SciPy.

    Parameters
    ----------
    A : array_like, shape (n, n)
        A Hurwitz matrix.
    name : str
        Its name, used in every error message.

    Returns
    -------
    LyapunovSolution
        With the solution of smaller residual (symmetrized) and both residuals.

    Raises
    ------
    ConfigError
        If ``A`` is not square or not Hurwitz (the message lists its eigenvalues).
    SolverError
        If the two solvers disagree beyond a relative ``1e-8``.
    """
    import scipy.linalg

    A = check_matrix(A, name, hurwitz=True)
    eye = np.eye(A.shape[0])
    P_control = symmetric(control_lyap(A.T, eye))
    P_scipy = symmetric(scipy.linalg.solve_continuous_lyapunov(A.T, -eye))
    gap = np.max(np.abs(P_control - P_scipy))
    if gap > _AGREEMENT_RTOL * max(1.0, np.max(np.abs(P_scipy))):
        raise SolverError(f"{name}: control.lyap and SciPy disagree by {gap:.3g}")
    res_control, res_scipy = _residual(P_control, A), _residual(P_scipy, A)
    P = P_control if res_control <= res_scipy else P_scipy
    eig = np.linalg.eigvalsh(P)
    return LyapunovSolution(
        name=name, P=P, residual_control=res_control, residual_scipy=res_scipy,
        lambda_min=float(eig[0]), lambda_max=float(eig[-1]),
        derivative_lambda_max=float(np.linalg.eigvalsh(P @ A + A.T @ P)[-1]),
    )


def sharpened_lyapunov(A, *, name: str, slack: float = 0.1) -> LyapunovSolution:
    """A better-conditioned ``P`` with ``P A + A^T P <= -I``, by two small LMIs.

    What sharpening can and cannot do: if ``P A + A^T P <= -I`` then ``D = P - P_lyap``
    satisfies ``D A + A^T D <= 0``, so ``D >= 0``. The equation's solution ``P_lyap`` is the
    least feasible ``P`` in the Loewner order: *every* feasible ``P``, this one included,
    has ``lambda_min`` and ``lambda_max`` at least those of ``P_lyap``. Only the condition
    number can improve, and constants that grow with ``lambda_max`` alone get worse.

    The least condition number is usually not attained: it is approached as
    ``P A + A^T P`` becomes singular, and after the normalization ``P A + A^T P <= -I``
    ``lambda_max`` then grows without bound. So the problem is solved in two stages, both
    homogeneous in ``P`` (normalized by ``P >> I``):

    1. ``t* = min t  s.t.  I << P << t I,  P A + A^T P << -m I`` with a tiny ``m``;
    2. ``max mu  s.t.  I << P << (1 + slack) t* I,  P A + A^T P << -mu I``, the point on
       the trade-off curve within ``slack`` of the least condition number that needs the
       smallest ``P`` after normalization.

    The answer ``P_s`` is rescaled by ``-lambda_max(P_s A + A^T P_s)``, so that
    ``P A + A^T P <= -I`` holds with equality of the top eigenvalue, as re-checked by
    eigenvalues. A solver answer that fails its re-check, or is not better conditioned
    than ``P_lyap``, is not used: ``P_lyap`` (a feasible point) is returned, with the
    reason in ``outcome.message``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        A Hurwitz matrix.
    name : str
        Its name, used in every error message.
    slack : float, optional
        Relative excess over the least condition number accepted in stage 2 (> 0).

    Returns
    -------
    LyapunovSolution
        ``method="lmi"``, with stage 2's solver record in ``outcome`` (stage 1's is
        prepended to its message).
    """
    import cvxpy as cp

    if not slack > 0.0:
        raise ConfigError("slack", f"must be > 0, got {slack}")
    plain = lyapunov_solution(A, name=name)
    A = np.asarray(A, dtype=float)
    n = A.shape[0]
    eye = np.eye(n)
    margin = 1.0  # the normalization P >> I is the strictness margin of P > 0
    P = cp.Variable((n, n), symmetric=True)
    derivative = P @ A + A.T @ P
    derivative = 0.5 * (derivative + derivative.T)
    t = cp.Variable()
    first = solve_lmi(cp.Problem(cp.Minimize(t), [
        P >> margin * eye, P << t * eye, derivative << -_TINY * np.linalg.norm(A, 2) * eye,
    ]), margin=margin)
    if first.feasible:
        mu = cp.Variable()
        second = solve_lmi(cp.Problem(cp.Maximize(mu), [
            P >> margin * eye, P << (1.0 + slack) * first.value * eye, derivative << -mu * eye,
        ]), margin=margin)
        reason = _rejection(second, P.value, A, plain)
    else:
        second, reason = first, f"stage 1 gave no point (status {first.status})"
    message = f"stage 1 ({first.message}); stage 2 ({second.message})"
    if reason:
        kept = plain.P
        message += f"; {reason}; kept the Lyapunov equation's P"
    else:
        P_s = symmetric(P.value)
        kept = P_s / -np.linalg.eigvalsh(P_s @ A + A.T @ P_s)[-1]
    derivative_max = float(np.linalg.eigvalsh(kept @ A + A.T @ kept)[-1])
    if not check_negative_definite(kept @ A + A.T @ kept, 1.0 - _ROUNDING)[0]:
        # Unreachable unless eigvalsh contradicts itself: the rescaling makes it -1.
        raise SolverError(f"{name}: P A + A^T P <= -I fails its re-check ({derivative_max:.6g})")
    eig = np.linalg.eigvalsh(kept)
    return LyapunovSolution(
        name=name, P=kept, residual_control=None, residual_scipy=None,
        lambda_min=float(eig[0]), lambda_max=float(eig[-1]),
        derivative_lambda_max=derivative_max, method="lmi",
        outcome=LMIOutcome(second.status, second.solver, second.feasible, second.value,
                           message, second.margin),
    )


def _rejection(outcome: LMIOutcome, P_value, A: np.ndarray, plain: LyapunovSolution) -> str:
    """Why stage 2's ``P`` cannot be used ("" when it can)."""
    if not outcome.feasible:
        return f"stage 2 gave no point (status {outcome.status})"
    P_s = symmetric(P_value)
    pos_ok, lam_min = check_positive_definite(P_s, 0.5 * outcome.margin)
    neg_ok, lam_der = check_negative_definite(P_s @ A + A.T @ P_s, 0.5 * outcome.value)
    if not (outcome.value > 0.0 and pos_ok and neg_ok):
        return (f"re-check failed: lambda_min(P)={lam_min:.6g}, "
                f"lambda_max(PA+A^T P)={lam_der:.6g}, mu={outcome.value:.6g}")
    eig = np.linalg.eigvalsh(P_s)
    if eig[-1] / eig[0] > plain.condition_number:
        return "solver point is not better conditioned than the equation's"
    return ""
