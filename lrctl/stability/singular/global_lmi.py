"""The global LMI (no domain): one S-procedure certificate ``V = x^T P_x x + eta^T P_f eta``
for the whole interval ``(0, eps_bar]``, and :func:`lmi_eps_star`, which dispatches a system
with a domain to :class:`~.bounded_lmi.BoundedSearch`."""

from __future__ import annotations


import numpy as np

from ...exceptions import ConfigError, SolverError
from ..bisection import log_bisect
from ..lmi import SOLVER_ORDER, check_negative_definite, check_positive_definite, solve_lmi
from ..matrices import symmetric
from .bounded_lmi import BoundedSearch
from .lmi_form import BisectionStep, LMICertificate, derivative_form, embedding, fast_part, \
    place_block, structure_key
from .problem import SingularSystem


class _Family:
    """The LMI family for one term structure, in the scaled variable ``Q_f = P_f / eps_bar``.

    With ``P_f = eps_bar Q_f`` the fast block ``(1/eps_bar) (P_f A_f + A_f^T P_f)`` becomes
    ``Q_f A_f + A_f^T Q_f`` and the fast couplings ``eps_bar Q_f F_j``: every entry stays
    O(1) however small ``eps_bar`` is (posed in ``P_f`` the problem reaches entries of
    order ``1/eps_bar`` and solvers turn inaccurate). The problem is homogeneous, so
    normalizing ``Q_f >> m I`` instead of ``P_f >> m I`` changes nothing but the scale.
    ``eps_bar`` and the ``k_i^2`` are cvxpy parameters: a bisection re-solves without
    rebuilding (DPP cache).
    """

    def __init__(self, system: SingularSystem, terms, margin: float):
        import cvxpy as cp

        n, N = system.n, system.N
        size, offsets = embedding(terms, n, N)
        self.key = structure_key(terms)
        self.P_x = cp.Variable((n, n), symmetric=True)
        self.Q_f = cp.Variable((N, N), symmetric=True)
        self.taus = cp.Variable(len(terms), nonneg=True)
        self.eps = cp.Parameter(nonneg=True)
        self.gains_sq = cp.Parameter(len(terms), nonneg=True)

        def place(block, rows, cols):
            return place_block(block, rows, cols, size)

        x_idx, eta_idx = np.arange(n), np.arange(n, n + N)
        fast = self.Q_f @ system.A_f + system.A_f.T @ self.Q_f
        F = place(self.P_x @ system.A_x + system.A_x.T @ self.P_x, x_idx, x_idx)
        F = F + place(fast, eta_idx, eta_idx)
        for i, (term, start) in enumerate(zip(terms, offsets)):
            m = term.input_matrix.shape[1]
            phi_idx = np.arange(start, start + m)
            idx = x_idx if term.acts_on == "x" else eta_idx
            S_sq = place(term.selector.T @ term.selector, idx, idx)
            F = F + self.gains_sq[i] * self.taus[i] * S_sq
            if term.enters == "slow":
                coupling = place(self.P_x @ term.input_matrix, x_idx, phi_idx)
            elif term.enters == "fast":
                coupling = self.eps * place(self.Q_f @ term.input_matrix, eta_idx, phi_idx)
            else:   # fast_rate: P_f E / eps_bar = Q_f E
                coupling = place(self.Q_f @ term.input_matrix, eta_idx, phi_idx)
            F = F + coupling + coupling.T - self.taus[i] * place(np.eye(m), phi_idx, phi_idx)
        F = 0.5 * (F + F.T)
        # A pure feasibility problem: an objective (e.g. min t with P << t I) doubles the
        # interior-point iterations, and the re-check at m/2 already guards the scale.
        # F1 << -m I is not posed separately: the (eta, fast_rate phi) block of F << -m I is
        # F1 / eps_bar + (PSD multiplier terms) << -m I, which implies it.
        self.problem = cp.Problem(cp.Minimize(0), [
            self.P_x >> margin * np.eye(n), self.Q_f >> margin * np.eye(N),
            F << -margin * np.eye(size),
        ])


def _verify(system, terms, P_x, P_f, taus, eps, margin):
    """Re-check a solver point with eigvalsh; returns (ok, note, eigenvalue summary).

    The margins were posed on ``P_x`` and ``Q_f = P_f / eps``; they are re-checked there, at
    half their size, with ``F`` rebuilt by :func:`derivative_form` from ``P_f`` itself.
    """
    half = 0.5 * margin
    fast = fast_part(system, terms, P_f, taus, eps)
    ok_x, min_x = check_positive_definite(P_x, half)
    ok_f, min_f = check_positive_definite(P_f / eps, half)
    ok_fast, max_fast = check_negative_definite(fast / eps, half)
    ok_tau = bool(np.all(taus >= 0.0))
    ok_F, max_F = check_negative_definite(derivative_form(system, terms, P_x, P_f, taus, eps), half)
    summary = (max_F, eps * max_fast, min(min_x, eps * min_f))
    if ok_x and ok_f and ok_fast and ok_tau and ok_F:
        return True, "verified", summary
    return False, (f"re-check failed (need margin/2 = {half:.3g}): lambda_min(P_x)={min_x:.3g}, "
                   f"lambda_min(P_f/eps)={min_f:.3g}, lambda_max(F)={max_F:.3g}, "
                   f"lambda_max(F1)={max_fast:.3g}, "
                   f"min tau={np.min(taus) if taus.size else 0.0:.3g}"), summary



def _recheckable(outcome, family) -> bool:
    """Whether ``outcome`` left a point worth the eigenvalue re-check: "optimal", or
    "optimal_inaccurate" with the variables set (reduced solver tolerances, common at
    these conditionings; the re-check decides)."""
    return outcome.feasible or (outcome.status == "optimal_inaccurate"
                                and family.P_x.value is not None and family.Q_f.value is not None)


def lmi_eps_star(system: SingularSystem, *, eps_hi: float = 1.0, tol: float = 0.01,
                 eps_lo: float | None = None, margin: float = 1.0,
                 max_steps: int = 25, eps_check: float | None = None,
                 balanced: bool = False) -> LMICertificate:
    """The largest ``eps_bar`` whose LMI certifies every ``eps`` in ``(0, eps_bar]``.

    For a candidate ``eps_bar`` the variables are ``P_x >> 0``, ``P_f >> 0`` (so
    ``V = x^T P_x x + eta^T P_f eta``) and one multiplier ``tau_i >= 0`` per term, for the
    S-procedure ``tau_i (k_i^2 |S_i v|^2 - |phi_i|^2) >= 0``. With ``mu = 1/eps`` the
    derivative form is ``F(mu) = F0 + mu F1`` (:func:`derivative_form`), and the LMI asks
    ``F(1/eps_bar) << 0``. That includes ``P_f A_f + A_f^T P_f << 0``, i.e. ``F1 <= 0``
    strictly: the eta block of ``F`` is ``(1/eps_bar) (P_f A_f + A_f^T P_f)`` plus positive
    semidefinite multiplier terms, and every principal block of a negative definite matrix
    is negative definite. ``F1 <= 0`` is re-checked by eigenvalues with the rest. (Posed
    with margin ``m`` in the scaled variable ``Q_f = P_f / eps_bar``: see ``margin``.)

    Why one LMI covers the interval: for ``eps <= eps_bar``, ``mu >= 1/eps_bar`` and
    ``F1 <= 0`` give ``F(mu) <= F(1/eps_bar)``, and ``terms(eps_bar)`` bounds every such
    ``eps`` (the gains are nondecreasing). So the same ``V`` decreases along every system
    in the family with ``eps`` in ``(0, eps_bar]`` -- the whole interval, not a grid of it.
    For the same reason the certified set is an interval, which makes bisection exact.

    Khalil's certificate is a feasible point of this family: ``P = diag((1-d) P_x, d P_f)``
    with multipliers from Young's inequality at a common ratio reproduces his 2x2
    condition term by term (each term acts on x or on eta alone, which
    :class:`NormBound` enforces). So, up to ``tol`` and solver accuracy,
    ``lmi_eps_star >= khalil_eps_star`` for the same system and ``eps_hi``.

    Parameters
    ----------
    system : SingularSystem
    eps_hi : float, optional
        Largest candidate; certified, it is returned with ``capped=True``.
    tol : float, optional
        Relative tolerance of the log-scale bisection.
    eps_lo : float, optional
        Smallest candidate (default ``1e-6 * eps_hi``); if it is not certified the result
        is infeasible.
    margin : float, optional
        ``m`` of the strict inequalities ``P_x >> m I``, ``Q_f >> m I``, ``F << -m I``
        (hence ``Q_f A_f + A_f^T Q_f << -m I``). The problem is homogeneous, so ``m`` is a
        normalization; answers are re-checked with eigvalsh at ``m/2`` (``P_x``, ``Q_f``,
        ``F`` and ``Q_f A_f + A_f^T Q_f``), which leaves room for solver tolerances.
    max_steps : int, optional
        Cap on the number of LMI solves.
    eps_check : float, optional
        Bounded mode only: an eps (the scenario's) to decide independently of ``tol``.
        Strictly inside the search's final bracket it is solved directly
        (:class:`~.configured.ConfiguredSolve`, in ``LMICertificate.configured``), and
        certified it is ``eps_star``. Ignored without a domain.
    balanced : bool, optional
        Bounded mode only: pose each term's block balanced
        (:data:`~.bounded_lmi.BALANCE_FLOOR`), the same set in variables whose best
        multipliers are of order one. On the eps-scaled filter's system (many terms with
        gains down to 1e-7) it halves the CPU of the search (3.5 times fewer interior-point
        iterations a solve, which end "Solved" at a lower rho instead of "AlmostSolved");
        on the paper design's systems the answers moved by -20 % to +4 % (measured on
        analysis/certifiable.toml, where their rho is flat in alpha), so it is off by default.

    With a domain (``system.bounded``) the certificate is the invariance LMI of the module
    docstring instead, with a search over the rate alpha (:class:`~.rate_search.RateSearch`:
    local from the rate the neighbouring candidates, or Khalil's certificate, predict; a log
    grid and a bounded Brent minimization of ``rho`` on ``log alpha`` without one) and a
    regula falsi on ``ln rho`` over ``log eps``
    (:func:`~lrctl.stability.bisection.log_illinois`) instead of the bisection; ``margin``
    is then :data:`BOUNDED_MARGIN` (re-checked at half; the solver is asked for
    :data:`~.bounded_lmi.POSED_MARGIN`), since the level normalization removes the
    homogeneity. ``max_steps`` counts candidate eps, not solves.

    Returns
    -------
    LMICertificate
        Infeasibility is a result (``eps_star = 0.0`` with the reason), never an exception.
        A step counts as certified only if the numpy re-check of :func:`derivative_form`
        passes on the solver's point (an "optimal" one, or one the first solver called
        "optimal_inaccurate"; the re-check, not the status, is what makes it sound).

    Raises
    ------
    SolverError
        Only when every solver fails to run on a step.
    """
    eps_lo = 1e-6 * eps_hi if eps_lo is None else eps_lo
    if not 0.0 < eps_lo < eps_hi:
        raise ConfigError("eps_lo", f"need 0 < eps_lo < eps_hi, got {eps_lo}, {eps_hi}")
    if not tol > 0.0:
        raise ConfigError("tol", f"must be > 0, got {tol}")
    if system.bounded:
        return BoundedSearch(system, eps_hi=eps_hi, tol=tol, eps_lo=eps_lo, max_steps=max_steps,
                             eps_check=eps_check, balanced=balanced).run()
    family = None
    history = []
    best = None

    def attempt(eps):
        nonlocal family, best
        terms = system.terms_at(eps)
        if family is None or family.key != structure_key(terms):
            family = _Family(system, terms, margin)
        family.eps.value = eps
        family.gains_sq.value = np.array([t.gain**2 for t in terms])
        # One solver at a time, so that a point the solver calls inaccurate is still there
        # to be re-checked: the eigenvalue re-check is the arbiter, not the status (as in
        # the bounded search). The next solver runs only when a point fails or is missing.
        notes, certified = [], False
        for solver in SOLVER_ORDER:
            try:
                outcome = solve_lmi(family.problem, margin=margin, solvers=(solver,))
            except SolverError as exc:
                notes.append(str(exc))
                continue
            notes.append(outcome.message)
            if _recheckable(outcome, family):
                P_x, P_f = symmetric(family.P_x.value), eps * symmetric(family.Q_f.value)
                taus = np.asarray(family.taus.value, dtype=float).reshape(-1)
                certified, check, summary = _verify(system, terms, P_x, P_f, taus, eps, margin)
                notes.append(check)
                if certified:
                    best = dict(eps=eps, solver=outcome.solver, P_x=P_x, P_f=P_f, taus=taus,
                                terms=terms, summary=summary)
            if certified or outcome.status == "infeasible":
                break
        else:
            if not notes or all(n.startswith("every SDP solver failed") for n in notes):
                raise SolverError("; ".join(notes))
        note = "; ".join(notes)
        history.append(BisectionStep(eps, outcome.status, outcome.solver, certified, note))
        return certified

    def result(capped, reason):
        if best is None:
            return LMICertificate(0.0, False, False, reason, margin, "", None, None, (), None,
                                  None, None, (), tuple(history))
        max_F, max_fast, min_P = best["summary"]
        return LMICertificate(
            eps_star=best["eps"], feasible=True, capped=capped, reason=reason, margin=margin,
            solver=best["solver"], P_x=best["P_x"], P_f=best["P_f"],
            multipliers=tuple((t.label, float(tau)) for t, tau in zip(best["terms"], best["taus"])),
            lambda_max_derivative=max_F, lambda_max_fast=max_fast, lambda_min_P=min_P,
            terms=best["terms"], history=tuple(history))

    if attempt(eps_hi):
        return result(True, "eps_hi itself is certified; capped at eps_hi")
    if not attempt(eps_lo):
        return result(False, f"not certified even at eps_lo = {eps_lo:.3g}: "
                             f"{history[-1].status} ({history[-1].note})")
    found = log_bisect(attempt, eps_lo, eps_hi, rtol=tol, max_steps=max_steps - len(history))
    lo, hi = found.lo, found.hi
    bracket = "" if found.converged else f" (max_steps reached; bracket [{lo:.6g}, {hi:.6g}])"
    return result(False, f"largest certified eps_bar; the next candidate {hi:.6g} failed{bracket}")
