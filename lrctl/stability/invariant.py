"""The positively invariant set Omega = Omega_e x Omega_beta of paper §IV-A.

- ``c_beta = lambda_min(P_beta) delta^2`` (after (11)): then ``|beta~1| <= |beta~| <= delta``
  on ``Omega_beta = {beta~^T P_beta beta~ <= c_beta}``.
- ``ell``, the Lipschitz constant of e_beta in beta~1 of (14) (the paper calls it ``L``,
  which is also the rod length; here the rod length is ``rod_length`` and the constant is
  ``lipschitz``), bounded by ``sup u1 sqrt(1 + rod_length^2) / lambda_min(M)``
  (:func:`lrctl.stability.domain.lipschitz_from_thrust`), the supremum of u1 being the
  analytic bound :class:`lrctl.stability.domain.ThrustBound` over the domain.
- ``c_e = lambda_max(P_e) (2 lambda_max(P_e) ell delta)^2``, (16), the smallest level the
  paper's argument allows.

The tight construction (:mod:`lrctl.stability.tight`) keeps the argument and changes the
rule: Omega_e is Boyd's invariant ellipsoid ``{e^T Q^-1 e <= (ell delta)^2}`` for the
peak-bounded input e_beta, and ell is the direction-exact bound. An :class:`OmegaERule`
holds either rule; :func:`fixed_point` and :func:`delta_max` iterate whichever they get.

(16) is circular: ``ell`` is a supremum over Omega_e, and Omega_e's level is (16) of
``ell``. :func:`fixed_point` iterates ``c_e -> ell(c_e) -> (16)`` from ``c_e = 0`` (the
domain with ``e = 0``). The map is nondecreasing in ``c_e``, so from 0 the iterates
increase; they converge to the least fixed point when there is one and grow without
bound otherwise. Just below the critical delta they converge slowly, and a run that needs
more than :data:`MAX_ITERATIONS` is reported as diverged (a conservative verdict). Since ``ell(c_e)`` does not depend on delta and (16) grows with delta,
convergence is monotone in delta, and :func:`delta_max` finds the largest delta by
bisection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..scenario import Scenario
from .domain import (DomainSampler, ReferenceGrid, ThrustBound, evaluate_domain,
                     lipschitz_from_thrust)
from .bisection import log_bisect
from .lyapunov import LyapunovSolution

#: Relative change of c_e between iterates below which the fixed point has converged.
FIXED_POINT_RTOL = 1e-6
MAX_ITERATIONS = 100
#: A level of Omega_e past any physical meaning (|e| up to ~3e3 for the default P_e): the
#: iterates only get there when they diverge, and then they grow superlinearly.
C_E_CAP = 1e6

CONVERGED = "converged"
DIVERGED_CAP = "diverged: c_e exceeded the cap"
DIVERGED_ITERATIONS = "diverged: no convergence within the iteration limit"


@dataclass(frozen=True)
class OmegaERule:
    """How Omega_e is built from ell: ``{e^T P e <= gain (ell delta)^2}``.

    Attributes
    ----------
    name : str
        ``"paper"`` or ``"tight"``.
    P : ndarray (6, 6)
        The shape of the ellipsoid.
    gain : float
        ``c_e = gain (ell delta)^2``: ``4 lambda_max(P_e)^3`` for (16) with the Lyapunov
        ``P_e``; 1 for Boyd's ellipsoid with ``P = Q^-1`` of a unit input.
    formula : str
    """

    name: str
    P: np.ndarray
    gain: float
    formula: str

    def level(self, lipschitz: float, delta: float) -> float:
        return float(self.gain * (lipschitz * delta) ** 2)


def paper_rule(P_e: LyapunovSolution) -> OmegaERule:
    """(16) with the Lyapunov ``P_e``."""
    lam = P_e.lambda_max
    return OmegaERule("paper", P_e.P, 4.0 * lam**3,
                      "c_e = lambda_max(P_e) (2 lambda_max(P_e) ell delta)^2, eq. (16)")


def c_beta(P_beta: LyapunovSolution, delta: float) -> float:
    """``c_beta = lambda_min(P_beta) delta^2``: Omega_beta then lies in ``|beta~| <= delta``."""
    return float(P_beta.lambda_min * delta**2)


def c_e_required(P_e: LyapunovSolution, lipschitz: float, delta: float) -> float:
    """(16): ``c_e = lambda_max(P_e) (2 lambda_max(P_e) lipschitz delta)^2``."""
    return paper_rule(P_e).level(lipschitz, delta)


@dataclass(frozen=True)
class FixedPointStep:
    """One iterate ``c_e_in -> u1_bound -> lipschitz -> c_e_out``.

    ``u1_sampled`` and ``lipschitz_sampled`` (the sampled sup of u1^c and the sampled
    difference-quotient estimate of ell on the same Omega_e) are None when sampling was
    not asked for.
    """

    iteration: int
    c_e_in: float
    u1_bound: float
    lipschitz: float
    c_e_out: float
    u1_sampled: float | None = None
    lipschitz_sampled: float | None = None


@dataclass(frozen=True)
class FixedPoint:
    """Outcome of :func:`fixed_point`.

    Attributes
    ----------
    delta : float
    converged : bool
    status : str
        :data:`CONVERGED`, :data:`DIVERGED_CAP` or :data:`DIVERGED_ITERATIONS`.
    c_e, lipschitz : float
        The fixed point when converged; otherwise the last iterate (not self-consistent).
    history : tuple of FixedPointStep
        Every iterate; ``history[0]`` is the paper's one-shot construction (ell on the
        domain with ``e = 0``, then (16)).
    direction : bool
        Which Lipschitz bound was iterated (see :func:`lipschitz_from_thrust`).
    message : str
    """

    delta: float
    converged: bool
    status: str
    c_e: float
    lipschitz: float
    history: tuple
    direction: bool
    message: str

    @property
    def first(self) -> FixedPointStep:
        """The first iterate (ell on e = 0, c_e from (16))."""
        return self.history[0]

    @property
    def iterations(self) -> int:
        return len(self.history)


def _rule(omega_e) -> OmegaERule:
    return omega_e if isinstance(omega_e, OmegaERule) else paper_rule(omega_e)


def fixed_point(scenario: Scenario, omega_e: LyapunovSolution | OmegaERule, delta: float, *,
                grid: ReferenceGrid, sampler: DomainSampler | None = None,
                direction: bool = False, rtol: float = FIXED_POINT_RTOL,
                max_iterations: int = MAX_ITERATIONS, cap: float = C_E_CAP) -> FixedPoint:
    """Iterate ``c_e -> ell(c_e) -> (16)`` from ``c_e = 0``.

    Parameters
    ----------
    scenario : Scenario
    omega_e : LyapunovSolution or OmegaERule
        The rule for Omega_e; a Lyapunov ``P_e`` stands for (16) with it.
    delta : float
    grid : ReferenceGrid
        The time grid the analytic bound on u1 is evaluated on.
    sampler : DomainSampler, optional
        When given (it must be built on the rule's ``P``), each iterate also records the
        sampled sup of u1^c and the sampled Lipschitz estimate on its Omega_e.
    direction : bool, optional
        Iterate the direction-exact Lipschitz bound instead of the norm bound.
    rtol : float, optional
        Converged when ``|c_out - c_in| <= rtol * c_out``.
    max_iterations : int, optional
    cap : float, optional
        Diverged when an iterate exceeds it.

    Returns
    -------
    FixedPoint
    """
    rule = _rule(omega_e)
    bound = ThrustBound(scenario, rule.P, grid)
    history = []
    c_in = 0.0
    status = DIVERGED_ITERATIONS
    for k in range(1, max_iterations + 1):
        u1 = bound(c_in)
        lipschitz = lipschitz_from_thrust(u1, scenario, direction=direction)
        c_out = rule.level(lipschitz, delta)
        sampled = {}
        if sampler is not None:
            ev = evaluate_domain(sampler(c_in, delta), scenario)
            sampled = dict(u1_sampled=ev.u1_sup, lipschitz_sampled=ev.lipschitz)
        history.append(FixedPointStep(k, c_in, u1, lipschitz, c_out, **sampled))
        if abs(c_out - c_in) <= rtol * c_out:
            status = CONVERGED
            break
        if c_out > cap:
            status = DIVERGED_CAP
            break
        c_in = c_out
    last = history[-1]
    if status == CONVERGED:
        # The last iterate built c_out from ell on c_in < c_out; ell on c_out itself may be
        # a hair larger. A level slightly above is checked to be self-consistent (ell on
        # it builds a level below it), which is what invariance needs.
        c_safe = last.c_e_out * (1.0 + 10.0 * rtol)
        ell_safe = lipschitz_from_thrust(bound(c_safe), scenario, direction=direction)
        if rule.level(ell_safe, delta) <= c_safe:
            last = FixedPointStep(len(history) + 1, c_safe, bound(c_safe), ell_safe, c_safe)
        else:
            status = DIVERGED_ITERATIONS
    if status == CONVERGED:
        message = (f"converged after {len(history)} iterations: c_e = {last.c_e_out:.6g}, "
                   f"ell = {last.lipschitz:.6g} (ell on that level builds a level below it)")
    elif status == DIVERGED_CAP:
        message = (f"diverged: c_e = {last.c_e_out:.6g} exceeded the cap {cap:.3g} after "
                   f"{len(history)} iterations (no invariant Omega_e for delta = {delta:.6g})")
    else:
        message = (f"diverged: no convergence in {max_iterations} iterations "
                   f"(last relative change {abs(last.c_e_out - last.c_e_in) / last.c_e_out:.3g})")
    return FixedPoint(delta=float(delta), converged=status == CONVERGED, status=status,
                      c_e=last.c_e_out, lipschitz=last.lipschitz, history=tuple(history),
                      direction=direction, message=message)


@dataclass(frozen=True)
class DeltaStep:
    """One bisection probe of :func:`delta_max`."""

    delta: float
    converged: bool
    iterations: int
    c_e: float


@dataclass(frozen=True)
class DeltaMax:
    """The largest delta for which the fixed point converges.

    Attributes
    ----------
    value : float
        The largest probe that converged (0.0 when none did; ``hi`` of the interval when
        its top converged, with ``capped``).
    diverged_at : float or None
        The smallest probe that diverged: the true delta_max lies in ``[value, diverged_at)``.
    capped : bool
    history : tuple of DeltaStep
    direction : bool
    message : str
    """

    value: float
    diverged_at: float | None
    capped: bool
    history: tuple
    direction: bool
    message: str


def delta_max(scenario: Scenario, omega_e: LyapunovSolution | OmegaERule, *,
              grid: ReferenceGrid,
              direction: bool = False, rtol: float = 1e-3,
              lo: float = 1e-9, hi: float = math.pi / 2 * (1.0 - 1e-9)) -> DeltaMax:
    """Bisection (geometric) on delta in ``[lo, hi]`` for the convergence of :func:`fixed_point`.

    Parameters
    ----------
    scenario, omega_e, grid, direction
        As for :func:`fixed_point`.
    rtol : float, optional
        Stop when ``diverged_at / value <= 1 + rtol``.
    lo, hi : float, optional
        The search interval inside ``(0, pi/2)``.
    """
    history = []

    def probe(delta):
        fp = fixed_point(scenario, omega_e, delta, grid=grid, direction=direction)
        history.append(DeltaStep(float(delta), fp.converged, fp.iterations, fp.c_e))
        return fp.converged

    if probe(hi):
        return DeltaMax(hi, None, True, tuple(history), direction,
                        f"converges on the whole interval; capped at {hi:.6g}")
    if not probe(lo):
        return DeltaMax(0.0, lo, False, tuple(history), direction,
                        f"does not converge even at delta = {lo:.3g}")
    found = log_bisect(probe, lo, hi, rtol=rtol)
    a, b = found.lo, found.hi
    return DeltaMax(a, b, False, tuple(history), direction,
                    f"delta_max in [{a:.6g}, {b:.6g}) after {len(history)} probes")
