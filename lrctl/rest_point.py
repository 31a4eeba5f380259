"""The loop at rest after the manoeuvre: its equilibrium, and the eps at which its
linearization there stops being Hurwitz.

Why. The empirical eps* (:mod:`lrctl.empirical`) asks whether a simulation stays in Omega,
and a simulation stops at ``simulation.t_final``. A run that stays inside until then says
nothing about later, and the certificate's claim is for all time. When the scenario ends
at rest (the reference holds its last target, and every disturbance term is constant), the
closed loop is autonomous after the last segment and settles on an equilibrium: the pose at
the target, the observers' errors zero, the extended states equal to the constant lumped
terms. If the loop's Jacobian there has an eigenvalue with a positive real part, every
trajectory that does not land exactly on the equilibrium leaves it, and Omega with it,
however long that takes. On ``analysis/certifiable.toml`` that is the case above
eps = 0.259 s: a run to its t_final = 10 s stays in Omega up to 0.488 s, while a run at
0.30 s held at rest diverges at t = 145 s.

What. :func:`rest_point` finds the equilibrium (a root of the right-hand side after the last
segment, in the integrated coordinates, where the observers' errors are scaled and the
equilibrium does not depend on eps) and checks it. :func:`max_real` is the largest real part
of the eigenvalues of the Jacobian there at one eps (central differences of the compiled
right-hand side). :func:`rest_limit` scans eps and bisects the first loss of Hurwitz-ness.
These are numerical linearizations, the simulation side of the empirical eps*: not proofs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .closed_loop import ehgo_args, ehgo_integrated_loop, initial_state
from .reference import ReferenceTrajectory
from .scenario import Scenario
from .stability.bisection import log_bisect

__all__ = ["RestPoint", "jacobian", "max_real", "rest_limit", "rest_point", "rest_reason"]

#: Relative step of the central differences (times max(1, |x_i|)).
STEP = 1e-6
#: Largest residual ``|f(x*)|`` (relative to the largest entry of the Jacobian times
#: ``max(1, |x*|)``) an equilibrium may keep.
RESIDUAL_RTOL = 1e-9
#: The scan of eps: a geometric grid with this ratio, then a bisection to :data:`LIMIT_RTOL`.
SCAN_RATIO = 1.25
LIMIT_RTOL = 1e-4


@dataclass(frozen=True)
class RestPoint:
    """The loop at rest, and where its linearization loses Hurwitz-ness.

    Attributes
    ----------
    applies : bool
        False when the scenario does not end at rest (``reason`` says why) or no
        equilibrium was found; every other field is then None.
    reason : str
        What was found, in words (why it does not apply, when it does not).
    t : float or None
        The time the loop is linearized at [s]: the end of the reference's last segment.
    state : tuple of float or None
        The equilibrium, in the integrated coordinates of :mod:`lrctl.closed_loop`.
    residual : float or None
        ``max |f(t, x*)|`` at the eps the equilibrium was solved at.
    eps_limit : float or None
        The smallest eps of the scan (ascending from ``eps_lo``) whose Jacobian is not
        Hurwitz, bisected to :data:`LIMIT_RTOL`: the loop at rest is unstable just above
        it. None when it is Hurwitz on the whole scan (up to ``eps_hi``).
    eps_lo, eps_hi : float or None
        The scanned range [s]. A loss between two scan points that is regained before the
        next one would be missed.
    """

    applies: bool
    reason: str
    t: float | None = None
    state: tuple | None = None
    residual: float | None = None
    eps_limit: float | None = None
    eps_lo: float | None = None
    eps_hi: float | None = None


def rest_reason(scenario: Scenario) -> str | None:
    """Why the scenario does not end at rest (None: it does). It does when every disturbance
    term is constant after the last segment (``amplitude = 0`` or ``omega = 0``)."""
    moving = [f"{channel} (omega = {term.omega:g} rad/s)"
              for channel in ("x", "y", "alpha", "beta")
              for term in getattr(scenario.disturbance, channel)
              if term.amplitude != 0.0 and term.omega != 0.0]
    if moving:
        return ("the disturbance varies in time (" + ", ".join(moving) + "): the loop has no "
                "rest point to linearize at")
    return None


def _rhs(scenario: Scenario, t: float):
    args = ehgo_args(scenario)

    def f(x):
        dx = np.zeros_like(x)
        ehgo_integrated_loop(t, x, args, dx)
        return dx
    return f


def jacobian(scenario: Scenario, t: float, x: np.ndarray) -> np.ndarray:
    """The Jacobian of the ehgo loop's right-hand side at ``(t, x)`` (integrated
    coordinates), by central differences with the step ``STEP * max(1, |x_i|)``."""
    f = _rhs(scenario, t)
    J = np.empty((x.size, x.size))
    for i in range(x.size):
        h = STEP * max(1.0, abs(x[i]))
        up, down = x.copy(), x.copy()
        up[i] += h
        down[i] -= h
        J[:, i] = (f(up) - f(down)) / (2.0 * h)
    return J


def max_real(scenario: Scenario, rest: RestPoint, eps: float) -> float:
    """The largest real part of the eigenvalues of the loop's Jacobian at ``rest``, at
    ``eps`` [1/s] (negative: locally exponentially stable)."""
    sc = scenario.replace(**{"observer.eps": float(eps)})
    return float(np.max(np.linalg.eigvals(jacobian(sc, rest.t, np.array(rest.state))).real))


def rest_point(scenario: Scenario) -> RestPoint:
    """The equilibrium of the ehgo loop after the reference's last segment (``applies``
    False, with the reason, when the scenario does not end at rest or none is found).

    The root is searched from the reference's final pose at rest, the estimates at zero
    (``scipy.optimize.root``), at the configured eps, and kept only when its residual is
    below :data:`RESIDUAL_RTOL` of the Jacobian's scale and its pose is the target's (an
    EHGO with constant lumped terms tracks a constant reference exactly)."""
    from scipy.optimize import root

    reason = rest_reason(scenario)
    if reason is not None:
        return RestPoint(False, reason)
    ref = ReferenceTrajectory(scenario.reference)
    t = float(ref.t0[-1])
    target = ref(t)[0]
    guess = np.zeros_like(initial_state(scenario, "ehgo"))
    guess[0:3] = target
    f = _rhs(scenario, t)
    sol = root(f, guess, method="hybr", tol=1e-14)
    x = sol.x
    scale = float(np.max(np.abs(jacobian(scenario, t, x)))) * max(1.0, float(np.max(np.abs(x))))
    residual = float(np.max(np.abs(f(x))))
    if not (np.all(np.isfinite(x)) and residual <= RESIDUAL_RTOL * scale):
        return RestPoint(False, f"no rest point found near the final pose (residual {residual:.3g})")
    if not np.allclose(x[0:3], target, rtol=0.0, atol=1e-9):
        return RestPoint(False, f"the loop's rest point {x[0:3]} is not the reference's target {target}")
    return RestPoint(True, "the loop at rest after the last segment", t=t, state=tuple(map(float, x)),
                     residual=residual)


def rest_limit(scenario: Scenario, *, eps_lo: float, eps_hi: float) -> RestPoint:
    """:func:`rest_point` with ``eps_limit``: the first eps of a geometric scan of
    ``[eps_lo, eps_hi]`` (ratio :data:`SCAN_RATIO`) whose Jacobian is not Hurwitz, bisected
    to :data:`LIMIT_RTOL` against the last Hurwitz one."""
    rest = rest_point(scenario)
    if not rest.applies:
        return rest
    if not (0.0 < eps_lo < eps_hi):
        raise ValueError(f"the scan needs 0 < eps_lo < eps_hi, got {eps_lo} and {eps_hi}")
    steps = math.ceil(math.log(eps_hi / eps_lo) / math.log(SCAN_RATIO))
    scan = np.geomspace(eps_lo, eps_hi, steps + 1)

    def hurwitz(eps):
        return max_real(scenario, rest, eps) < 0.0

    limit, last = None, None
    for eps in scan:
        if not hurwitz(eps):
            limit = float(eps) if last is None else log_bisect(hurwitz, last, float(eps), rtol=LIMIT_RTOL).hi
            break
        last = float(eps)
    where = ("Hurwitz on the whole scan" if limit is None else
             f"the loop at rest loses Hurwitz-ness at eps = {limit:.6g} s")
    return RestPoint(True, f"{rest.reason}: {where}", t=rest.t, state=rest.state,
                     residual=rest.residual, eps_limit=limit, eps_lo=float(eps_lo), eps_hi=float(eps_hi))
