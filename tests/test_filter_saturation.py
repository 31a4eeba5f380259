"""The saturation level of the third carrier estimate, per carrier design.

The paper's design estimates ``varsigma_beta = sigma_beta - beta^c''`` (bound: the declared
disturbance bound plus ``sup |beta^c''|``); the filter design's EHGO on ``beta - beta_f``,
with ``beta_f''`` fed forward, estimates the lumped term ``beta'' - u2 / I_Q``, which is the
declared carrier disturbance ``sigma_beta`` itself (analytic bound). The filter design's
bound is held against that lumped term read off simulated trajectories (finite differences
of the logged carrier rate, minus the logged torque over I_Q): nothing here takes the lumped
term from the code that claims it.
"""

from __future__ import annotations

import numpy as np
import pytest

from lrctl.reference import disturbance_series
from lrctl.scenario import default_scenario
from lrctl.simulation import simulate
from lrctl.stability.domain import saturation_bounds
from lrctl.stability.hypotheses import saturation_checks

FILTER = {"observer.carrier": "filter", "observer.carrier_bandwidth": 60.0}
#: A carrier disturbance with two terms and offsets that do not cancel: bound 0.7 + 0.4 + 0.3.
TWO_TERMS = [{"amplitude": 0.7, "omega": 5.0, "phase": 0.3, "offset": 0.2},
             {"amplitude": -0.4, "omega": 1.3, "phase": 0.0, "offset": -0.5}]


def _rows(sc, beta_c_ddot=7.5, method="sampled (10 points, jets)"):
    P_e, P_b = np.eye(6), np.array([[2.0, 0.3], [0.3, 1.0]])
    return {b.name: b for b in saturation_bounds(sc, P_e, 0.5, P_b, 0.02, beta_c_ddot, method)}


def _lumped(sc, t_final=3.0):
    """``beta'' - u2 / I_Q`` along a simulated filter-design run (central differences of the
    logged ``beta_dot`` at 0.2 ms), and the run's times."""
    run = simulate(sc.replace(**{"simulation.output_dt": 2e-4}), mode="ehgo", t_final=t_final)
    assert run.ok, run.message
    s = run.signals
    return np.gradient(s["beta_dot"], run.t) - s["u2"] / sc.plant.I_Q, run.t


@pytest.mark.parametrize("beta", [None, TWO_TERMS], ids=["default", "two_terms"])
def test_filter_bound_is_the_disturbance_bound_and_holds_along_simulations(beta):
    sc = default_scenario().replace(**FILTER)
    if beta is not None:
        sc = sc.with_(disturbance={"beta": beta})
    bound = sc.disturbance.bound("beta")
    row = _rows(sc)["varsigma_beta"]
    assert (row.estimate, row.sup, row.method) == ("sigma_beta", bound, "analytic")
    assert row.suggested == pytest.approx(1.5 * bound)
    lumped, t = _lumped(sc)
    # The simulated lumped term is sigma_beta(t) to the finite differences' error, and never
    # above the bound (tolerance: that error, measured at 4e-4 on the default).
    true = disturbance_series(np.ascontiguousarray(t), sc.disturbance.as_array(), 0)[0, 3]
    assert np.max(np.abs(lumped - true)) < 2e-3
    assert np.max(np.abs(lumped)) <= bound + 2e-3
    # Dense in time over a long horizon: the bound holds and is approached (not loose).
    dense = np.linspace(0.0, 200.0, 400_001)
    sigma = disturbance_series(dense, sc.disturbance.as_array(), 0)[0, 3]
    assert np.max(np.abs(sigma)) <= bound and np.max(np.abs(sigma)) > 0.98 * bound


def test_paper_design_bound_unchanged():
    """The paper's design keeps ``bound(sigma_beta) + sup |beta^c''|`` with that sup's method,
    and its check keeps its name; the filter design's check names the estimate it clips."""
    sc = default_scenario()
    assert sc.observer.carrier != "filter"
    row = _rows(sc)["varsigma_beta"]
    assert (row.estimate, row.method) == ("varsigma_beta", "sampled (10 points, jets)")
    assert row.sup == sc.disturbance.bound("beta") + 7.5
    (paper,) = saturation_checks([row])
    assert paper.name == "saturation varsigma_beta inactive on the domain"
    assert paper.cause["estimate"] == "varsigma_beta"
    others = _rows(sc)
    filt = _rows(sc.replace(**FILTER))
    assert all(filt[n] == others[n] for n in ("e1", "e2", "sigma_q", "beta1", "beta2"))
    (check,) = saturation_checks([filt["varsigma_beta"]])
    assert check.id == "saturation_varsigma_beta" and check.method == "analytic"
    assert check.name == "saturation varsigma_beta (clips sigma_beta^) inactive on the domain"
    assert check.cause["estimate"] == "sigma_beta" and "sigma_beta itself" in check.note


def test_filter_level_below_the_disturbance_says_so():
    sc = default_scenario().replace(**FILTER, **{"observer.saturation.varsigma_beta": 0.5})
    (check,) = saturation_checks([_rows(sc)["varsigma_beta"]])
    assert not check.passed and check.value == 1.0
    assert check.note.startswith("observer.saturation.varsigma_beta = 0.5 is below sup |sigma_beta| "
                                 "over Omega = 1, allowed: a level >= 1")
