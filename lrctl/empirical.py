"""The empirical eps*: simulate the EHGO loop over eps and report when it leaves Omega.

This is the simulation side of ``lrctl verify --empirical`` and of the report's eps sweep:
one ehgo run per eps, each held to the levels of Omega (``V_e <= c_e`` and
``V_beta <= c_beta`` at every output sample, with the ``V_e`` and ``V_beta`` the simulator
logs). It sits above the simulator and below the stability layer, which only passes the
levels in, so the certificate never reaches into the simulator's internals.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .output import tracking_errors
from .scenario import Scenario
from .simulation import simulate

__all__ = ["EmpiricalBracket", "EmpiricalRun", "empirical_eps", "run_at"]


@dataclass(frozen=True)
class EmpiricalRun:
    """One ehgo simulation of the sweep.

    ``inside`` means: status "ok", ``V_e <= c_e`` and ``V_beta <= c_beta`` at every output
    sample. ``t_exit`` is the first time it failed (None when inside). ``errors`` holds the
    post-settle max tracking error per channel (``lrctl.output.tracking_errors``), None
    for a diverged run; the report's eps sweep is drawn from it.
    """

    eps: float
    status: str
    inside: bool
    V_e_max: float | None
    V_beta_max: float | None
    t_exit: float | None
    message: str
    errors: dict | None


@dataclass(frozen=True)
class EmpiricalBracket:
    """The empirical eps* on ``certificate.eps_grid``.

    Attributes
    ----------
    eps_star : float or None
        Smallest grid eps whose run diverged or left Omega (None: every run stayed inside,
        so the empirical eps* lies above the grid).
    largest_inside : float or None
        Largest grid eps whose run stayed inside (None: none did).
    runs : tuple of EmpiricalRun
    c_e, c_beta : float
        The levels of Omega the runs were held to.
    """

    eps_star: float | None
    largest_inside: float | None
    runs: tuple
    c_e: float
    c_beta: float


def empirical_eps(scenario: Scenario, *, c_e: float, c_beta: float,
                  progress: Callable[[int, int, EmpiricalRun], None] | None = None) -> EmpiricalBracket:
    """Sweep ``certificate.eps_grid`` (ascending) with ehgo simulations.

    Parameters
    ----------
    scenario : Scenario
    c_e, c_beta : float
        Omega's levels, for ``V_e`` and ``V_beta`` as logged by the simulator (weighted by
        the Lyapunov equation's P_e and P_beta).
    progress : callable, optional
        ``progress(i, n, run)`` after the i-th of n runs (1-based).
    """
    grid = sorted(scenario.certificate.eps_grid)
    runs = []
    for i, eps in enumerate(grid, start=1):
        run = run_at(scenario, float(eps), c_e=c_e, c_beta=c_beta)
        runs.append(run)
        if progress is not None:
            progress(i, len(grid), run)
    failed = [r.eps for r in runs if not r.inside]
    inside = [r.eps for r in runs if r.inside]
    return EmpiricalBracket(eps_star=min(failed) if failed else None,
                            largest_inside=max(inside) if inside else None,
                            runs=tuple(runs), c_e=float(c_e), c_beta=float(c_beta))


def run_at(scenario: Scenario, eps: float, *, c_e: float, c_beta: float) -> EmpiricalRun:
    """One ehgo run at ``eps``, held to Omega's levels ``c_e`` and ``c_beta``."""
    result = simulate(scenario.replace(**{"observer.eps": float(eps)}), mode="ehgo")
    V_e, V_b = result.series["V_e"], result.series["V_beta"]
    bad = ~((V_e <= c_e) & (V_b <= c_beta))  # NaN counts as outside
    inside = result.ok and not bool(np.any(bad))
    if inside:
        t_exit, why = None, "stayed inside Omega"
    elif np.any(bad):
        t_exit = float(result.t[np.argmax(bad)])
        why = f"left Omega at t = {t_exit:.4g} s"
    else:
        t_exit, why = result.t_stop, result.message
    if not result.ok and why != result.message:
        why = f"{why}; {result.message}"
    errors = tracking_errors(result)
    return EmpiricalRun(float(eps), result.status, inside, _finite_max(V_e), _finite_max(V_b),
                        t_exit, why,
                        None if errors is None else
                        {ch: e["max_after_settle"] for ch, e in errors.items()})


def _finite_max(x: np.ndarray) -> float | None:
    x = x[np.isfinite(x)]
    return float(np.max(x)) if x.size else None

