"""The bounded-mode LMI: invariance of Omega under non-vanishing inputs, with a search over
the rate alpha (see :mod:`lrctl.stability.singular` for the inequalities).

:class:`~.rate_search.RateSearch` searches ``log alpha`` at one candidate eps;
:class:`BoundedSearch` runs the search over eps: Khalil's certificate first, then an
expansion by factors of :data:`EXPANSION` and a regula falsi on ``ln rho`` that keeps a
bisection's bracket (:func:`~lrctl.stability.bisection.log_illinois`).
"""

from __future__ import annotations

import functools
import math

import numpy as np

from ...exceptions import SolverError
from ..bisection import log_illinois
from ..lmi import solve_lmi, solve_unequilibrated
from ..lyapunov import lyapunov_solution
from ..matrices import symmetric
from ..threads import one_blas_thread
from .bridge import khalil_lmi_point
from .khalil import KhalilBoundedModel, khalil_bounded
from .exact import substituted_forms, vertices
from .configured import configured_solve
from .bounded_recheck import block_scales, input_scale, verify_bounded
from .lmi_form import BisectionStep, LMICertificate, place_block, structure_key
from .problem import (SingularSystem, fast_rate_reason, impulse_gains, in_coordinates,
                      preconditioner)
from .rate_search import RATE_GRID_POINTS, RateSearch, rate_bounds

#: Margin of the strict inequalities of the bounded LMI (posed in coordinates where Omega is
#: O(1) and in the normalized variables phi_i / k_i, w_k / b_k), re-checked at half.
BOUNDED_MARGIN = 1e-6
#: The margin the solver is asked for: ten times the certificate's. CLARABEL ends most of
#: these solves "optimal_inaccurate" (its reduced tolerances); posed at BOUNDED_MARGIN,
#: 5 of 22 answers with rho < 1 (rates scanned at four eps on the default) missed the
#: re-check's BOUNDED_MARGIN / 2 by a few 1e-7, which made rho(alpha) ragged (a failed
#: re-check counts as rho >= 1) and cost solves; posed at 1e-5, none of 21 did (41
#: solves at the same points). The re-check is unchanged; the extra
#: 9e-6 (in coordinates where the entries are of order one) moves rho by less than the
#: solver's own scatter (about 0.3 %).
POSED_MARGIN = 1e-5
#: The levels are posed as V(0) <= 1 - m and gamma_w <= alpha (1 - m); the re-check asks
#: for max(V(0), gamma_w / alpha) < c_max computed from the returned P_x.
LEVEL_MARGIN = 1e-6


#: The search over log(alpha) spans this many decades below alpha_max.
ALPHA_DECADES = 7.0
#: Factor of the expansion of the certified eps before the bracket is shrunk: EXPANSION
#: while rho is below NEAR (far from the boundary, where rho hardly moves with eps), else
#: NEAR_EXPANSION (every candidate above eps* costs a full search over alpha).
#:
#: From eps_lo (no Khalil certificate to start from), while rho is below NEAR, the factor is
#: at least ``NEAR / rho``: where rho would reach NEAR if it grew only linearly in eps. It
#: grows faster (about like eps^1.8 on the eps-scaled filter's system), so this seldom
#: passes eps* by much, and passing it only brackets it sooner. On the eps-scaled filter at
#: c = 2 (no Khalil certificate; rho about 1e-10 at eps_lo = 1e-6 eps_hi) it goes to eps_hi at
#: once, where factors of 16 took five candidates. From Khalil's eps* (already near the
#: LMI's) the factors stay as they were.
EXPANSION = 16.0
NEAR = 0.1
NEAR_EXPANSION = 4.0
#: The statuses that prove the semidefinite part infeasible (an inaccurate one too: a
#: pruning can only lower eps*, never certify).
_PROVEN = ("infeasible", "infeasible_inaccurate")
#: The balance of a term's block with coefficient ``g`` when the search is ``balanced``
#: (:class:`_BoundedFamily`): ``a = 1 / sqrt(max(g, BALANCE_FLOOR))``. The block's variable is
#: then ``a u``, its coupling ``P G / a`` (or ``Q F / a``) and its S-procedure coefficient
#: ``(a g)^2``: both about ``sqrt(g)``, so the best multiplier is of order one whatever the
#: gain. Unbalanced (``a = 1``: coupling ``P G``, coefficient ``g^2``) the best multiplier of
#: a term with a tiny gain is about ``1/g``; on the eps-scaled filter's system (``g^2`` down
#: to 1e-13) CLARABEL crept towards it: 114 iterations ending "AlmostSolved" at rho 0.985,
#: where the balanced problem takes 34 to "Solved" at rho 0.924 (default scenario at c = 2,
#: eps = 3.3e-3, alpha = 1.5). The floor bounds the rescaling of a block's rows (``a <=
#: 100``), so that the solver's residuals, scaled back by up to ``a^2``, stay below the
#: re-check's slack (without it, gains down to 1e-24 at eps = 3.6e-9 failed the re-check).
BALANCE_FLOOR = 1e-4


def balance(g: float) -> float:
    """The balance ``a`` of a term's block with coefficient ``g`` (:data:`BALANCE_FLOOR`)."""
    return 1.0 / math.sqrt(max(g, BALANCE_FLOOR))


@functools.cache
def _clarabel_installed() -> bool:
    # cvxpy probes every solver it knows on each call (about 10 ms); the answer cannot
    # change within a process.
    import cvxpy as cp

    return "CLARABEL" in cp.installed_solvers()


def solve_fast(problem, margin):
    """One solve inside the search over alpha: CLARABEL alone when it is installed.

    An SCS fallback costs 0.1-1.5 s a solve on these problems, and a failed or inaccurate
    answer only means "not certified at this alpha" (the search moves on; every kept point
    is re-checked by eigenvalues anyway), so a solver failure is returned as an outcome with
    status "solver_error" instead of raising. Without CLARABEL the usual order is used.
    """
    solvers = ("CLARABEL",) if _clarabel_installed() else None
    try:
        if solvers is None:
            return solve_lmi(problem, margin=margin)
        return solve_lmi(problem, margin=margin, solvers=solvers)
    except SolverError as exc:
        return solve_unequilibrated(problem, margin, str(exc))


class _BoundedFamily:
    """The bounded-mode LMI of the module docstring for one term structure (in z).

    Variables: ``P`` (``P_x`` in z), ``Q = P_f / eps_bar`` (see :class:`_Family`), one
    ``tau`` per term, one ``sigma`` per constant input and ``rho``. Each input block uses the
    variable ``u = s phi`` of :func:`block_scales`: its coupling is ``P G`` (slow) or
    ``Q F`` (fast) exactly, and its gain goes into the S-procedure,
    ``tau (g^2 |S v|^2 - |u|^2)`` (``g = s k``), resp. into ``gamma_w = sum sigma g_w^2``. Every
    row of the semidefinite constraint then holds entries of order one, which the solver's
    equilibration needs (with the gains in the couplings, a row of a term with a tiny gain
    held tiny entries only, and CLARABEL failed numerically). Margins: ``T M T << -m D``,
    see :func:`~.bounded_recheck.recheck_scale`. Terms with ``k_i = 0`` and inputs with ``b_k = 0`` are left
    out. Parameters: ``eps_bar``, ``alpha``, ``alpha eps_bar``, the ``g^2`` and the margin
    diagonal.

    ``balanced``: each term's block is posed in the variable ``a u`` instead, ``a`` its balance
    (:func:`balance`): coupling ``P G / a`` (or ``Q F / a``), S-procedure coefficient ``(a g)^2``,
    the margin of its rows ``m D / a^2`` (the congruence ``diag(1, 1, 1/a)`` of ``T M T <= -m D``:
    the same set, so the re-check is unchanged) and the multiplier returned as ``tau (s a)^2``
    (:meth:`point`). Parameters then also ``1 / a``.
    """

    def __init__(self, system: SingularSystem, terms, margin: float, level_margin: float,
                 impulse: bool = False, balanced: bool = False):
        import cvxpy as cp

        n, N = system.n, system.N
        self.key = _bounded_key(terms)
        self.margin = margin
        self.balanced = balanced
        self.active = [i for i, t in enumerate(terms) if t.gain > 0.0 and not t.exact]
        # Exact linear couplings are substituted, one constraint per vertex in eps (exact.py).
        self.exact = [i for i, t in enumerate(terms) if t.gain > 0.0 and t.exact]
        self.lams = vertices(terms)
        self.coefs = cp.Parameter((len(self.lams), len(self.exact))) if self.exact else None
        self.inputs = [k for k, c in enumerate(system.constant_inputs) if c.bound > 0.0]
        used = [terms[i] for i in self.active]
        consts = [system.constant_inputs[k] for k in self.inputs]
        widths = [t.input_matrix.shape[1] for t in used] + [c.input_matrix.shape[1] for c in consts]
        size = n + N + sum(widths)
        self.P = cp.Variable((n, n), symmetric=True)
        self.Q = cp.Variable((N, N), symmetric=True)
        self.taus = cp.Variable(len(used), nonneg=True)
        self.sigmas = cp.Variable(len(consts), nonneg=True)
        self.rho = cp.Variable(nonneg=True)
        self.eps = cp.Parameter(nonneg=True)
        self.alpha = cp.Parameter(nonneg=True)
        self.alpha_eps = cp.Parameter(nonneg=True)
        self.gains_sq = cp.Parameter(len(used), nonneg=True)
        self.bounds_sq = cp.Parameter(len(consts), nonneg=True)
        self.couplings = cp.Parameter(len(used), nonneg=True) if balanced else None
        self.balance = np.ones(len(used))
        self.margins = cp.Parameter(size, nonneg=True)

        def place(block, rows, cols):
            return place_block(block, rows, cols, size)

        x_idx, eta_idx = np.arange(n), np.arange(n, n + N)

        def input_block(inp, idx, multiplier, scale=None):
            """``[P B; Q B]`` (times ``scale``, if any) in the row of the state ``inp`` enters,
            its transpose, and ``-multiplier I`` on the input's own diagonal block."""
            B = (self.P if inp.enters == "slow" else self.Q) @ inp.input_matrix
            coupling = place(B if scale is None else scale * B, x_idx if inp.enters == "slow" else eta_idx, idx)
            return coupling + coupling.T - multiplier * place(np.eye(len(idx)), idx, idx)

        M = place(self.P @ system.A_x + system.A_x.T @ self.P + self.alpha * self.P, x_idx, x_idx)
        M = M + place(self.Q @ system.A_f + system.A_f.T @ self.Q + self.alpha_eps * self.Q,
                      eta_idx, eta_idx)
        start = n + N
        for i, term in enumerate(used):
            m = term.input_matrix.shape[1]
            idx = np.arange(start, start + m)
            v_idx = x_idx if term.acts_on == "x" else eta_idx
            M = M + self.gains_sq[i] * self.taus[i] * place(term.selector.T @ term.selector,
                                                             v_idx, v_idx)
            M = M + input_block(term, idx, self.taus[i], self.couplings[i] if balanced else None)
            start += m
        for k, c in enumerate(consts):
            m = c.input_matrix.shape[1]
            idx = np.arange(start, start + m)
            M = M + input_block(c, idx, self.sigmas[k])
            start += m
        M = 0.5 * (M + M.T)
        vertex_forms = substituted_forms(M, [terms[i] for i in self.exact], self.coefs,
                                         self.P, self.Q, place, n, N, len(self.lams))
        # With the impulse split (Remark 1) zeta(0) = 0: the fast state starts at the origin.
        x0 = system.initial.x0
        eta0 = np.zeros(N) if impulse else system.initial.eta0[0]
        # rho = max(V(0), gamma_w / alpha) relative to the level 1 that P >= H puts inside
        # Omega; certified when rho < 1. Minimizing it (rather than asking rho <= 1) tells
        # the search over alpha how far each candidate is.
        constraints = [self.P >> margin * np.eye(n), self.Q >> margin * np.eye(N),
                       *[M_v + cp.diag(self.margins) << 0 for M_v in vertex_forms]]
        constraints += [self.P >> f.matrix for f in system.domain]
        if np.any(x0) or np.any(eta0):
            constraints.append(x0 @ self.P @ x0 + self.eps * (eta0 @ self.Q @ eta0)
                               <= (1.0 - level_margin) * self.rho)
        if consts:
            constraints.append(self.bounds_sq @ self.sigmas
                               <= (1.0 - level_margin) * self.alpha * self.rho)
        self.problem = cp.Problem(cp.Minimize(self.rho), constraints)

    def set(self, system: SingularSystem, terms, eps: float, alpha: float) -> None:
        self.eps.value = eps
        self.alpha.value = alpha
        self.alpha_eps.value = alpha * eps
        scales = block_scales(system, terms, eps)
        g = [scales[i][2] for i in self.active]
        b = [scales[len(terms) + k][2] for k in self.inputs]
        if self.balanced:
            self.balance = np.array([balance(v) for v in g])
            self.couplings.value = 1.0 / self.balance
        self.gains_sq.value = (np.array(g, dtype=float) * self.balance) ** 2
        self.bounds_sq.value = np.array([v * v for v in b])
        margins = [1.0] * (system.n + system.N)
        for i, a in zip(self.active, self.balance):
            margins += [1.0 / (max(1.0, scales[i][2] ** 2) * a * a)] * scales[i][3]
        for k in self.inputs:
            margins += [1.0 / max(1.0, scales[len(terms) + k][2] ** 2)] * scales[len(terms) + k][3]
        self.margins.value = self.margin * np.array(margins)
        # phi_i = lam g_i S_i v; a fast one enters the eta rows as P_f = eps_bar Q.
        if self.exact:
            self.coefs.value = np.array([[lam[i] * terms[i].gain * (1.0 if terms[i].enters == "slow"
                                                                    else eps) for i in self.exact]
                                         for lam in self.lams])

    def point(self, system: SingularSystem, terms):
        """``(P_x, P_f, taus, sigmas)`` of the solver answer, multipliers in the physical
        variables (``tau (s a)^2``, ``sigma s^2`` with ``s`` of :func:`block_scales` and ``a``
        the term's balance, 1 unless ``balanced``; 0 for left-out terms and inputs)."""
        eps = float(self.eps.value)
        taus = np.zeros(len(terms))
        values = np.asarray(self.taus.value, dtype=float).reshape(-1)
        for i, v, a in zip(self.active, values, self.balance):
            taus[i] = v * (input_scale(terms[i].enters, eps) * a) ** 2
        sigmas = np.zeros(len(system.constant_inputs))
        values = np.asarray(self.sigmas.value, dtype=float).reshape(-1) if self.inputs else ()
        for k, v in zip(self.inputs, values):
            sigmas[k] = v * input_scale(system.constant_inputs[k].enters, eps) ** 2
        return symmetric(self.P.value), eps * symmetric(self.Q.value), taus, sigmas


def _bounded_key(terms) -> tuple:
    return (structure_key(terms), tuple(t.gain > 0.0 for t in terms),
            tuple((t.exact, t.eps_power) for t in terms))


class BoundedSearch:
    """:func:`~lrctl.stability.singular.lmi_eps_star` for a system with a domain.

    The search is economical, because each solve costs 0.1-0.3 s on the plant (CLARABEL's
    interior point on a 58x58 semidefinite block; the problem is canonicalized once per term
    structure, every later solve only sets cvxpy Parameters):

    1. Khalil's bounded certificate (cheap, scalar) gives ``eps_K`` and its rate ``a``.
       Khalil's point is written as an LMI point (:func:`~.bridge.khalil_lmi_point`) and
       re-checked: this normally certifies ``eps_K`` at once, so ``lmi >= khalil`` holds by
       construction. Otherwise the LMI is solved at ``eps_K`` (Khalil's rate, then a
       golden-section search), and without a Khalil certificate at ``eps_lo``; if that
       fails, nothing is certified.
    2. From the largest certified eps the bracket is expanded by factors of :data:`EXPANSION`
       (from ``eps_lo``, or ``NEAR / rho`` when larger; :data:`NEAR_EXPANSION` once rho is
       above :data:`NEAR`), then shrunk to ``tol`` by
       :func:`~lrctl.stability.bisection.log_illinois` on the score ``ln rho``
       (:meth:`score`): the bracket is a bisection's, the steps fewer.
    3. At each candidate eps the search over alpha starts from a predicted rate
       (:meth:`predict`: the best rates of the neighbouring candidates, interpolated in
       ``ln eps``) and stays local (:meth:`RateSearch.around`); without a
       prediction, or when it finds no finite ``rho``, it is global
       (:meth:`RateSearch.global_`). Missing a better alpha only lowers eps* (every
       candidate is a feasible point, re-checked by eigenvalues); it never certifies
       wrongly.
    4. ``eps_check`` (the scenario's eps) strictly inside the final bracket is solved
       directly (:func:`~.configured.configured_solve`), so that whether it is certified
       does not depend on the bracket's width; certified, it becomes eps*.
    """

    def __init__(self, system: SingularSystem, *, eps_hi: float, tol: float, eps_lo: float,
                 max_steps: int, rate_points: int = RATE_GRID_POINTS,
                 eps_check: float | None = None, balanced: bool = False):
        self.system = system
        self.balanced = balanced
        self.eps_check = eps_check
        self.eps_hi, self.tol, self.eps_lo, self.max_steps = eps_hi, tol, eps_lo, max_steps
        self.rate_points = rate_points
        self.margin = BOUNDED_MARGIN
        self.history: list = []
        self.family = None
        self.best = None
        self.log_alpha = None
        self.solves = 0
        #: ``ln eps -> ln alpha`` of the smallest rho at each candidate (the minimum where
        #: the candidate was not certified, the certifying rate where it was): the good
        #: rates move smoothly with eps, see :meth:`predict`.
        self.ridge: dict = {}
        #: The sign of (best rate - predicted rate) at the last candidate where they differed.
        self.side = 1.0
        self.last_rho = math.inf
        #: ``(eps, log alpha)`` the solver found infeasible (also "infeasible_inaccurate":
        #: a pruning can only lower eps*, never certify). The semidefinite part only gets harder
        #: as eps grows (larger gains, ``alpha eps Q`` in the fast block) and as alpha grows
        #: (``alpha P``), so every rate at or above one of these is skipped at every eps at
        #: or above it: a pruning that saves solves and can only lower eps*.
        self.infeasible: list = []
        #: An initial estimation error that peaks is covered by the impulse bound (Remark 1).
        self.impulse = bool(system.initial.peaking)
        #: The impulse split takes the homogeneous fast solution to be e^{A_f t / eps} eta(0):
        #: a fast part beyond A_f is refused rather than ignored.
        beyond = fast_rate_reason(system.terms_at(eps_hi)) if self.impulse else None
        self.refusal = None if beyond is None else (
            f"the initial estimation error peaks ({', '.join(system.initial.peaking)}) and the "
            f"fast subsystem has {beyond}: the impulse bound of Remark 1, which takes the "
            "homogeneous fast solution to be e^(A_f t/eps) eta(0), does not cover them")
        R = preconditioner(system)
        self.zsys = in_coordinates(system, R)
        self.R_inv = np.linalg.inv(R)
        self.log_lo, self.log_hi = rate_bounds(system.A_x, ALPHA_DECADES)
        self.P_x0 = lyapunov_solution(system.A_x, name="A_x")
        self.P_f0 = lyapunov_solution(system.A_f, name="A_f")
        self.khalil_model = KhalilBoundedModel(system, self.P_x0, self.P_f0)
        # The same computation as khalil_eps_star with its defaults, so that the LMI starts
        # from exactly Khalil's eps*.
        self.khalil = khalil_bounded(system, self.P_x0, self.P_f0, eps_hi, 1e-9 * eps_hi, 1e-6)

    def failed(self, reason: str) -> LMICertificate:
        return LMICertificate(0.0, False, False, reason, self.margin, "", None, None, (), None,
                              None, None, (), tuple(self.history), bounded=True,
                              configured=configured_solve(self, None, None))

    def rates(self, eps: float) -> RateSearch:
        """The search over alpha at ``eps``, in the preconditioned coordinates."""
        zsys, margin = self.zsys, self.margin
        terms = zsys.terms_at(eps)
        if self.family is None or self.family.key != _bounded_key(terms):
            self.family = _BoundedFamily(zsys, terms, POSED_MARGIN, LEVEL_MARGIN, self.impulse,
                                         self.balanced)
        family = self.family
        impulse = impulse_gains(zsys, terms, eps) if self.impulse else None

        def solve(log_alpha):
            if any(e <= eps and la <= log_alpha for e, la in self.infeasible):
                return math.inf, ("skipped", "", None)
            alpha = math.exp(log_alpha)
            family.set(zsys, terms, eps, alpha)
            outcome = solve_fast(family.problem, POSED_MARGIN)
            self.solves += 1
            if outcome.status in _PROVEN:
                self.infeasible.append((eps, log_alpha))
            value, record = math.inf, (outcome.status, outcome.solver, None)
            # The re-check below is the arbiter, not the solver's status: an answer CLARABEL
            # calls inaccurate (its reduced tolerances, often at these conditionings) is
            # kept when it passes the eigenvalue re-check like any other.
            if outcome.feasible or (outcome.status == "optimal_inaccurate"
                                    and family.P.value is not None):
                P_z, P_f, taus, sigmas = family.point(zsys, terms)
                ok, _, summary = verify_bounded(zsys, terms, P_z, P_f, taus, sigmas, alpha, eps,
                                                 margin, impulse)
                if summary.get("c_max"):
                    value = summary["level"] / summary["c_max"]
                if ok:
                    record = (outcome.status, outcome.solver,
                              dict(eps=eps, solver=outcome.solver,
                                   P_x=self.R_inv.T @ P_z @ self.R_inv, P_f=P_f, taus=taus,
                                   sigmas=sigmas, alpha=alpha,
                                   terms=self.system.terms_at(eps), summary=summary))
                else:
                    value = max(value, 1.0)   # a point that fails the re-check certifies nothing
            return value, record

        return RateSearch(solve, self.log_lo, self.log_hi)

    def predict(self, eps: float) -> float | None:
        """The rate to start the search at ``eps`` from: the ridge (:attr:`ridge`)
        interpolated linearly in ``ln eps`` between its nearest points below and above
        ``eps``, or its nearest point when ``eps`` is outside it (no extrapolation: the
        certifying rates are not minima, and two of them close in eps give a wild slope);
        else the rate of Khalil's certificate (:meth:`embed`); else Khalil's rate at
        ``eps``; else None."""
        x = math.log(eps)
        below = [k for k in self.ridge if k <= x]
        above = [k for k in self.ridge if k > x]
        if below and above:
            x1, x2 = max(below), min(above)
            s1, s2 = self.ridge[x1], self.ridge[x2]
            return s1 + (s2 - s1) * (x - x1) / (x2 - x1)
        if below or above:
            return self.ridge[max(below) if below else min(above)]
        if self.log_alpha is not None:
            return self.log_alpha
        k_point = self.khalil_model(eps)[0]
        return math.log(k_point["rate"]) if k_point is not None else None

    def attempt(self, eps: float) -> bool:
        """Is ``eps`` certified? The local search from :meth:`predict`, else the global
        one. Sets :attr:`last_rho` (the smallest rho tried)."""
        search = self.rates(eps)
        centre = self.predict(eps)
        found = None if centre is None else search.around(centre, side=self.side)
        if found is None:
            found = search.global_(self.rate_points)
        best_log, value, (status, solver, point) = search.best()
        if centre is not None and best_log != centre:
            self.side = math.copysign(1.0, best_log - centre)
        certified = found and point is not None and value < 1.0
        if math.isfinite(value):
            self.ridge[math.log(eps)] = best_log
        self.last_rho = value
        if certified:
            self.best, self.log_alpha = point, best_log
        self.history.append(BisectionStep(
            eps, status, solver, certified,
            f"alpha = {math.exp(best_log):.4g}: max(V(0), gamma_w/alpha)/c_max = {value:.4g} "
            f"({len(search.tried)} rates tried)"))
        return certified

    def score(self, eps: float) -> float:
        """``ln rho`` at ``eps`` (:meth:`attempt`; ``< 0`` exactly when certified)."""
        certified = self.attempt(eps)
        value = math.log(self.last_rho) if math.isfinite(self.last_rho) else math.inf
        return min(value, -1e-12) if certified else max(value, 0.0)

    def embed(self, eps: float) -> bool:
        """Khalil's certificate at eps as an LMI point, re-checked like a solver answer."""
        system, margin = self.system, self.margin
        k_point, constants, k_terms = self.khalil_model(eps)
        if k_point is None:
            return False
        ok, note = False, "Khalil's point: the reserve leaves no strict certificate"
        for share in (1e-2, 1e-4, 1e-6, 1e-8):   # the smaller the reserve, the closer to his
            built = khalil_lmi_point(system, self.P_x0, self.P_f0, k_point, constants, k_terms,
                                     eps, share)
            if built is None:
                continue
            P_x, P_f, taus, sigmas, alpha = built
            ok, note, summary = verify_bounded(system, k_terms, P_x, P_f, taus, sigmas, alpha,
                                                eps, margin)
            note = f"Khalil's certificate as an LMI point (reserve share {share:g}): {note}"
            if ok:
                self.best = dict(eps=eps, solver="Khalil (no solver)", P_x=P_x, P_f=P_f,
                                 taus=taus, sigmas=sigmas, alpha=alpha, terms=k_terms,
                                 summary=summary)
                self.log_alpha = math.log(alpha)
                self.last_rho = summary["level"] / summary["c_max"]
                break
        self.history.append(BisectionStep(eps, "optimal" if ok else "infeasible", "", ok, note))
        return ok

    @one_blas_thread
    def run(self) -> LMICertificate:
        history = self.history
        eps_hi, eps_lo, tol = self.eps_hi, self.eps_lo, self.tol
        khalil = self.khalil
        if self.refusal is not None:
            return self.failed(f"not certified: {self.refusal}")
        lo = hi = None
        if khalil.feasible and self.embed(khalil.eps_star):
            lo = khalil.eps_star
        elif khalil.feasible and self.attempt(khalil.eps_star):
            lo = khalil.eps_star
        elif self.attempt(eps_lo):
            lo = eps_lo
        if lo is None:
            return self.failed(
                f"not certified for any eps_bar >= {eps_lo:.3g}: no rate alpha made the LMI "
                "feasible with V(0) and the ultimate bound inside Omega "
                f"({history[-1].note if history else 'no candidate'})")
        eps, f_lo, f_hi = lo, math.log(max(self.last_rho, 1e-300)), math.inf
        from_floor = lo == eps_lo
        while len(history) < self.max_steps:
            factor = EXPANSION if f_lo < math.log(NEAR) else NEAR_EXPANSION
            if from_floor and f_lo < math.log(NEAR):
                factor = max(factor, NEAR * math.exp(-f_lo))
            nxt = min(factor * eps, eps_hi)
            if nxt <= eps:
                break
            f = self.score(nxt)
            if f < 0.0:
                lo, eps, f_lo = nxt, nxt, f
                if nxt >= eps_hi:
                    break
            else:
                hi, f_hi = nxt, f
                break
        capped = hi is None and lo >= eps_hi
        converged = True
        if hi is not None:
            bracket = log_illinois(self.score, lo, hi, f_lo=f_lo, f_hi=f_hi, rtol=tol,
                                   max_steps=self.max_steps - len(history))
            lo, hi, converged = bracket.lo, bracket.hi, bracket.converged
        configured = configured_solve(self, lo, hi)
        return self._certificate(capped, hi, lo, converged, configured)

    def _certificate(self, capped, hi, lo, converged, configured=None) -> LMICertificate:
        best, system = self.best, self.system
        s = best["summary"]
        labels = [f.label for f in system.domain]
        if capped:
            reason = "eps_hi itself is certified; capped at eps_hi"
        else:
            bracket = "" if hi is None or converged else \
                f" (max_steps reached; bracket [{lo:.6g}, {hi:.6g}])"
            reason = (f"largest certified eps_bar ({self.solves} LMI solves); the next candidate "
                      f"{hi:.6g} failed{bracket}" if hi is not None else
                      f"largest certified eps_bar ({self.solves} LMI solves; max_steps reached)")
            if configured is not None and configured.solved and configured.certified:
                reason += f"; the configured eps {configured.eps:.6g}, solved directly"
        return LMICertificate(
            eps_star=best["eps"], feasible=True, capped=capped, reason=reason, margin=self.margin,
            solver=best["solver"], P_x=symmetric(best["P_x"]), P_f=best["P_f"],
            multipliers=tuple((t.label, float(tau)) for t, tau in zip(best["terms"], best["taus"])),
            lambda_max_derivative=s["max_M"], lambda_max_fast=s["max_fast"],
            lambda_min_P=s["min_P"], terms=best["terms"], history=tuple(self.history),
            bounded=True, rate=best["alpha"],
            input_multipliers=tuple((c.label, float(v)) for c, v in
                                    zip(system.constant_inputs, best["sigmas"])),
            level=s["c_max"], domain_ratios=tuple(zip(labels, s["ratios"])),
            initial_level=s["V0"], ultimate_level=s["ultimate"], impulse_kick=s["kick"],
            configured=configured)
