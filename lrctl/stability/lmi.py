"""The solver discipline for every LMI in lrctl, in one place.

Three rules, applied by every caller:

1. Solvers are tried in order (:data:`SOLVER_ORDER`: CLARABEL, then SCS). A solver that
   raises, or that returns an inaccurate or unknown status, hands over to the next one.
2. ``prob.status`` is read after every solve. A proven-infeasible problem is a *result*
   (``feasible=False``), never an exception; :class:`~lrctl.exceptions.SolverError` is
   raised only when no solver ran to a status at all.
3. A solver's "optimal" is a claim, not a proof: the caller rebuilds the matrices it needs
   from the returned variables and re-checks them with :func:`numpy.linalg.eigvalsh`
   (:func:`check_negative_definite`, :func:`check_positive_definite`). Strict inequalities
   are posed with a stated margin ``m`` (``P >> m*I``) and re-checked with a smaller one,
   so that solver tolerances cannot turn a boundary point into a false certificate.

cvxpy is imported inside :func:`solve_lmi` only.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from ..exceptions import SolverError

#: The order in which solvers are tried.
SOLVER_ORDER = ("CLARABEL", "SCS")

# CLARABEL: these problems are small; a second thread only adds contention on a small
# machine. SCS: its default tolerance (1e-4) is too loose for an answer that is re-checked
# by eigenvalues, and the iteration cap bounds what a fallback can cost (about a second).
_SOLVER_OPTIONS = {"CLARABEL": {"max_threads": 1},
                   "SCS": {"eps_abs": 1e-6, "eps_rel": 1e-6, "max_iters": 2000}}

_STATUSES = ("optimal", "infeasible", "optimal_inaccurate", "infeasible_inaccurate",
             "unbounded", "unbounded_inaccurate", "user_limit", "solver_error")


@dataclass(frozen=True)
class LMIOutcome:
    """What the solvers said about one semidefinite program.

    Attributes
    ----------
    status : str
        The cvxpy status of the answer that was kept (``"optimal"``, ``"infeasible"``, or
        the last inaccurate/unknown status when no solver gave a clean one).
    solver : str
        The solver whose answer was kept.
    feasible : bool
        True only for status ``"optimal"``: there is a point, still to be re-verified.
    value : float or None
        The optimal value, when ``feasible``.
    message : str
        One line per solver tried, joined by ``"; "``.
    margin : float
        The margin ``m`` the strict inequalities were posed with.
    """

    status: str
    solver: str
    feasible: bool
    value: float | None
    message: str
    margin: float

    def __post_init__(self):
        if self.status not in _STATUSES:
            raise ValueError(f"unknown LMI status {self.status!r}")
        if self.feasible != (self.status == "optimal"):
            raise ValueError("feasible must be True exactly for status 'optimal'")
        if self.feasible and (self.value is None or np.isnan(self.value)):
            raise ValueError("a feasible outcome needs a value")
        if not self.margin >= 0.0:
            raise ValueError(f"margin must be >= 0, got {self.margin}")


def solve_lmi(problem, *, margin: float, solvers=SOLVER_ORDER) -> LMIOutcome:
    """Solve a cvxpy problem with each solver in turn until one gives a clean status.

    Parameters
    ----------
    problem : cvxpy.Problem
        The problem; its variables hold the kept solver's point afterwards.
    margin : float
        The margin its strict inequalities were posed with (recorded, not used).
    solvers : sequence of str, optional
        Solver names, tried in order.

    Returns
    -------
    LMIOutcome
        ``feasible=True`` for "optimal", ``feasible=False`` for a proven "infeasible" (a
        result) and for the case where every solver that ran returned an inaccurate or
        unknown status (reported, since a boundary point is not a certificate).

    Raises
    ------
    SolverError
        When every solver raised or ended in cvxpy's "solver_error" status.
    """
    import cvxpy as cp

    notes = []
    kept = None
    for solver in solvers:
        try:
            with warnings.catch_warnings():
                # cvxpy warns about inaccurate solutions; the status below says the same.
                warnings.simplefilter("ignore", UserWarning)
                problem.solve(solver=solver, **_SOLVER_OPTIONS.get(solver, {}))
        except cp.error.SolverError as exc:
            notes.append(f"{solver}: error ({exc})")
            continue
        status = problem.status if problem.status in _STATUSES else "solver_error"
        notes.append(f"{solver}: {status}")
        if status == "optimal":
            return LMIOutcome(status, solver, True, float(problem.value), "; ".join(notes), margin)
        if status == "infeasible":
            return LMIOutcome(status, solver, False, None, "; ".join(notes), margin)
        if status != "solver_error":
            kept = (status, solver)
    if kept is None:
        raise SolverError("every SDP solver failed: " + "; ".join(notes))
    return LMIOutcome(kept[0], kept[1], False, None,
                      "no solver returned an accurate answer: " + "; ".join(notes), margin)


def solve_unequilibrated(problem, margin: float, note: str) -> LMIOutcome:
    """CLARABEL once more without its equilibration, after it failed with it.

    With exact couplings at small eps (coefficients ``k eps^2`` next to O(1) ones) CLARABEL's
    equilibration can stall at the first step ("NumericalError"), while the same problem
    unequilibrated solves to optimality; the answer is re-checked by eigenvalues like any
    other. A failure here is still only "not certified at this alpha". ``note`` (what the
    first attempt said) goes into the outcome's message.
    """
    import cvxpy as cp

    try:
        with warnings.catch_warnings():
            # cvxpy warns about inaccurate solutions; the status below says the same.
            warnings.simplefilter("ignore", UserWarning)
            problem.solve(solver="CLARABEL", max_threads=1, equilibrate_enable=False)
    except cp.error.SolverError as exc:
        return LMIOutcome("solver_error", "CLARABEL", False, None, f"{note}; {exc}", margin)
    status = problem.status
    if status not in ("optimal", "optimal_inaccurate", "infeasible", "infeasible_inaccurate"):
        return LMIOutcome("solver_error", "CLARABEL", False, None, f"{note}; {status}", margin)
    return LMIOutcome(status, "CLARABEL (unequilibrated)", status == "optimal",
                      float(problem.value) if status == "optimal" else None, note, margin)


def _eigenvalues(M) -> np.ndarray | None:
    # The quadratic form of M is that of its symmetric part, so that is what is checked.
    M = np.asarray(getattr(M, "value", M), dtype=float)
    if M.ndim != 2 or M.shape[0] != M.shape[1]:
        raise ValueError(f"expected a square matrix, got shape {M.shape}")
    if not np.all(np.isfinite(M)):
        return None
    return np.linalg.eigvalsh(0.5 * (M + M.T))


def check_negative_definite(M, margin: float = 0.0) -> tuple[bool, float]:
    """Re-check ``M << -margin*I`` by eigenvalues.

    Parameters
    ----------
    M : array_like or cvxpy expression
        A square matrix (an expression is evaluated through ``.value``); its symmetric part
        is checked.
    margin : float, optional
        ``ok`` requires ``lambda_max(M) < -margin``; 0 checks plain negative definiteness.

    Returns
    -------
    ok : bool
        False as well for a matrix with non-finite entries.
    lambda_max : float
        The largest eigenvalue (``nan`` for non-finite entries).
    """
    eig = _eigenvalues(M)
    if eig is None:
        return False, float("nan")
    return bool(eig[-1] < -margin), float(eig[-1])


def check_positive_definite(M, margin: float = 0.0) -> tuple[bool, float]:
    """Re-check ``M >> margin*I`` by eigenvalues; returns ``(ok, lambda_min)``.

    See :func:`check_negative_definite`; ``ok`` requires ``lambda_min(M) > margin``.
    """
    eig = _eigenvalues(M)
    if eig is None:
        return False, float("nan")
    return bool(eig[0] > margin), float(eig[0])
