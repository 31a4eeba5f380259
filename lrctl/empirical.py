"""The empirical eps*: simulate the EHGO loop over eps and report when it leaves Omega.

This is the simulation side of ``lrctl verify --empirical`` and of the report's eps sweep:
one ehgo run per eps, each held to the certificate's Omega at every output sample, in the
coordinates of its carrier design (:mod:`lrctl.held_set`: for a command filter Omega_beta is
a set of ``b = (beta - beta_f, beta' - beta_f')``, not of the paper's ``beta~``). It sits
above the simulator and below the stability layer, which only passes Omega in, so the
certificate never reaches into the simulator's internals.

A run ends at ``simulation.t_final``, the certificate's claim does not. When the scenario
ends at rest, a run also counts as leaving Omega when the loop's linearization at its rest
point is not Hurwitz at that eps (:mod:`lrctl.rest_point`): every trajectory then leaves,
later. On ``analysis/certifiable.toml`` this moves the empirical eps* from 0.488 s (runs to
t = 10 s that stay inside) to 0.26 s (the loop at rest is unstable above 0.259 s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .held_set import HeldFactor, factor_values, inside_samples, used
from .output import tracking_errors
from .rest_point import RestPoint, max_real, rest_limit
from .scenario import Scenario
from .simulation import simulate
from .stability.bisection import log_bisect

__all__ = ["EmpiricalBracket", "EmpiricalRun", "empirical_eps", "run_at"]

#: Relative width of the bracket the bisection of the exit stops at.
BISECTION_RTOL = 0.02
#: When every grid run stays inside, eps is doubled up to this value [s] to find an exit.
EPS_MAX = 2.0
#: The rest point's scan of eps starts at the grid's smallest eps or this [s], whichever is lower.
REST_EPS_LO = 1e-3


@dataclass(frozen=True)
class EmpiricalRun:
    """One ehgo simulation of the sweep.

    ``inside`` means: status "ok", every factor of Omega at or below its level at every
    output sample (``used``: per factor label, the max of ``v^T W v / level``, None when no
    sample is finite), and, when the scenario ends at rest, the loop at rest locally stable
    at this eps (``rest_max_real < 0``, the largest real part of its Jacobian's eigenvalues
    [1/s]; None when the scenario does not end at rest). ``t_exit`` is the first time a
    sample failed (None when every sample is inside, also for a run that fails only at rest). ``errors`` holds the post-settle max tracking
    error per channel (``lrctl.output.tracking_errors``), None for a diverged run; the
    report's eps sweep is drawn from it.
    """

    eps: float
    status: str
    inside: bool
    used: dict
    t_exit: float | None
    message: str
    errors: dict | None
    rest_max_real: float | None = None


@dataclass(frozen=True)
class EmpiricalBracket:
    """The empirical eps*: the exit from Omega, bracketed on the grid and then bisected.

    Attributes
    ----------
    eps_star : float or None
        The smallest eps found whose run diverged or left Omega (or stayed inside to
        t_final with the loop at rest unstable), after the bisection (the true exit lies in
        ``[largest_inside, eps_star]``, to ``rtol``, if the set of eps that stay inside is
        an interval). None: every run stayed inside up to :data:`EPS_MAX`.
    largest_inside : float or None
        The largest eps found whose run stayed inside below ``eps_star`` (None: none did).
    grid_eps_star : float or None
        The smallest grid (or doubled) eps that left Omega (the value before the bisection).
    runs : tuple of EmpiricalRun
        The grid runs, ascending, then the bisection's runs in the order they were made.
    held : tuple of HeldFactor
        The factors of Omega the runs were held to (:mod:`lrctl.held_set`).
    rtol : float
        The relative width the bisection stopped at.
    rest : RestPoint or None
        The loop at rest (:func:`lrctl.rest_point.rest_limit` on the grid's range up to
        :data:`EPS_MAX`): where its linearization loses Hurwitz-ness, or why it does not
        apply.
    """

    eps_star: float | None
    largest_inside: float | None
    runs: tuple
    held: tuple
    grid_eps_star: float | None = None
    rtol: float = BISECTION_RTOL
    rest: RestPoint | None = None


def empirical_eps(scenario: Scenario, held: tuple[HeldFactor, ...], *,
                  rtol: float = BISECTION_RTOL,
                  progress: Callable[[int, int, EmpiricalRun], None] | None = None) -> EmpiricalBracket:
    """The smallest eps at which the ehgo loop leaves Omega: a grid, then a bisection.

    Each run is held to Omega to t_final and, when the scenario ends at rest, to a
    stable rest point (:func:`run_at`).

    ``certificate.eps_grid`` (ascending) brackets the exit between the last grid eps whose
    run stayed inside and the first that left; :func:`~lrctl.bisection.log_bisect`
    then narrows the bracket to ``rtol``. Every grid eps is run (the report draws the sweep);
    when all of them stay inside, eps is doubled past the grid (up to :data:`EPS_MAX`) until
    one leaves.

    Parameters
    ----------
    scenario : Scenario
    held : tuple of HeldFactor
        Omega, in the coordinates of the certificate's carrier design
        (:func:`lrctl.stability.carrier_design.held_set`).
    rtol : float, optional
        Relative width of the final bracket.
    progress : callable, optional
        ``progress(i, n, run)`` after the i-th of n runs (1-based; n grows by the
        bisection's expected number of runs once the grid has found an exit).
    """
    grid = sorted(float(e) for e in scenario.certificate.eps_grid)
    rest = rest_limit(scenario, eps_lo=min(grid[0] if grid else REST_EPS_LO, REST_EPS_LO), eps_hi=EPS_MAX)
    runs = []
    steps = math.ceil(math.log2(math.log(2.0) / math.log1p(rtol))) if len(grid) else 0
    total = [len(grid)]

    def run(eps):
        r = run_at(scenario, eps, held, rest=rest)
        runs.append(r)
        if progress is not None:
            progress(len(runs), max(total[0], len(runs)), r)
        return r

    for eps in grid:
        run(eps)
    eps = grid[-1] if grid else None
    # Every grid run inside: the exit lies above the grid. Double until a run leaves Omega.
    while eps is not None and all(r.inside for r in runs) and eps * 2.0 <= EPS_MAX:
        eps *= 2.0
        total[0] += 1
        run(eps)
    outside = [r.eps for r in runs if not r.inside]
    inside = [r.eps for r in runs if r.inside]
    first_out = min(outside) if outside else None
    if first_out is None:
        return EmpiricalBracket(None, max(inside) if inside else None, tuple(runs), held, None, rtol, rest)
    lo = max((e for e in inside if e < first_out), default=None)
    if lo is None:
        return EmpiricalBracket(first_out, None, tuple(runs), held, first_out, rtol, rest)
    total[0] = len(runs) + steps
    bracket = log_bisect(lambda e: run(e).inside, lo, first_out, rtol=rtol)
    return EmpiricalBracket(bracket.hi, bracket.lo, tuple(runs), held, first_out, rtol, rest)


def run_at(scenario: Scenario, eps: float, held: tuple[HeldFactor, ...], *,
           rest: RestPoint | None = None) -> EmpiricalRun:
    """One ehgo run at ``eps``, held to Omega (the factors ``held``) and, when ``rest``
    applies, to a rest point that is locally stable at ``eps``."""
    result = simulate(scenario.replace(**{"observer.eps": float(eps)}), mode="ehgo")
    bad = ~inside_samples(result, held)  # NaN counts as outside
    growth = max_real(scenario, rest, eps) if rest is not None and rest.applies else None
    stays = result.ok and not bool(np.any(bad))
    inside = stays and (growth is None or growth < 0.0)
    if inside:
        t_exit, why = None, "stayed inside Omega"
    elif stays:
        t_exit, why = None, (f"stayed inside Omega to t = {result.t_stop:.4g} s, but the loop at rest "
                             f"is unstable (max Re lambda = {growth:.4g} 1/s): it leaves Omega later")
    elif np.any(bad):
        first = int(np.argmax(bad))
        t_exit = float(result.t[first])
        over = [f.label for f in held if not factor_values(result, f)[first] <= f.level]
        why = f"left Omega at t = {t_exit:.4g} s ({', '.join(over)})"
    else:
        t_exit, why = result.t_stop, result.message
    if not result.ok and why != result.message:
        why = f"{why}; {result.message}"
    errors = tracking_errors(result)
    return EmpiricalRun(float(eps), result.status, inside, used(result, held), t_exit, why,
                        None if errors is None else
                        {ch: e["max_after_settle"] for ch, e in errors.items()}, growth)
