"""What the eps-scaled command filter's certificate claims of the loop, held against the
simulator (tests/test_fast_filter.py on the default scenario, tests/test_fast_filter_soundness.py
on perturbed ones and on analysis/certifiable.toml).

At an eps in ``(0, eps*]``, along the whole ehgo run: e stays in Omega_e, ``b = (beta - beta_f,
beta_dot - beta_f')`` in Omega_b, ``|beta_f - beta^c|`` under the lag bound, and the platform
observers' errors under their a-priori bounds (:func:`lrctl.stability.fast_filter.filter_lag_bound`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lrctl.held_set import factor_values
from lrctl.simulation import simulate
from lrctl.stability.carrier_design import held_set

PLATFORM = ("x", "y", "alpha")


def platform_errors(run, eps: float) -> np.ndarray:
    """``|eta|`` of the platform observers along the run, ``(x~1/eps^2, x~2/eps, x~3)`` per
    channel, in the order of the lag bound's ``eta``."""
    s = run.series
    cols = []
    for ch in PLATFORM:
        cols += [np.abs(s[f"e1_{ch}_err"]) / eps**2, np.abs(s[f"e2_{ch}_err"]) / eps,
                 np.abs(s[f"sigma_{ch}_err"])]
    return np.stack(cols, axis=1)


@dataclass(frozen=True)
class Margins:
    """How much of each certified set one run used (each <= 1 when the claim holds).

    Attributes
    ----------
    eps : float
    omega_e : float
        ``max e^T P e / c_e``.
    omega_b : float
        ``max b^T P_b b / c_b``.
    lag : float
        ``max |beta_f - beta^c|`` over the lag bound.
    platform : float
        The largest ``max |eta_k| / bound_k`` of the nine platform errors (0 where the bound
        is 0: without a disturbance the errors stay 0).
    """

    eps: float
    omega_e: float
    omega_b: float
    lag: float
    platform: float


def held(scenario, plant, lag, eps: float) -> Margins:
    """Simulate ``scenario`` at ``eps`` (ehgo) and assert that the run stays where the
    certificate (its ``plant``'s domain factors, its lag bound ``lag``) says; return the
    margins. The platform errors' slack is 10 times the integrator's rtol: a slow
    sinusoidal ``sigma'`` nearly attains their L1 bounds."""
    run = simulate(scenario.replace(**{"observer.eps": float(eps)}), mode="ehgo")
    assert run.ok, run.message
    s = run.series
    factors = {f.label: f for f in held_set(scenario, plant, lag)}
    assert factors["Omega_beta"].coordinates == "b" and factors["filter_room"].level == lag.room**2
    used_e, used_b = (float(np.max(factor_values(run, factors[k])) / factors[k].level)
                      for k in ("Omega_e", "Omega_beta"))
    gap = np.max(np.abs(s["beta_f"] - s["beta_c_true"]))
    reached = np.max(platform_errors(run, eps), axis=0)
    used = np.divide(reached, lag.eta, out=np.zeros_like(reached), where=lag.eta > 0.0)  # 0 bounds 0
    margins = Margins(eps=float(eps), omega_e=used_e, omega_b=used_b,
                      lag=float(gap / lag.total), platform=float(np.max(used)))
    assert used_e <= 1.0 and used_b <= 1.0, margins
    assert gap <= lag.total <= lag.room, margins
    assert np.all(reached <= lag.eta * (1 + 10 * scenario.simulation.rtol)), (margins, reached, lag.eta)
    return margins
