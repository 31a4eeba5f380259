"""The carrier designs side by side (lrctl.reporting.carrier): the scenarios it builds, the
numbers of a run against the simulation they come from, and the peaking they are meant to
show (the paper's carrier estimates peak like 1/eps^2 on the hover, the filter's do not)."""

from __future__ import annotations

import numpy as np
import pytest

from lrctl.reporting import carrier as rc
from lrctl.simulation import simulate


@pytest.fixture(scope="module")
def short(default_sc):
    return default_sc.with_(t_final=1.5)


def test_design_scenarios_change_only_the_carrier(short):
    paper, filt = rc.design_scenario(short, None), rc.design_scenario(short, 60.0)
    assert (paper.observer.carrier, paper.observer.carrier_bandwidth) == ("paper", None)
    assert (filt.observer.carrier, filt.observer.carrier_bandwidth) == ("filter", 60.0)
    assert paper.replace(**{"observer.carrier": None}) == short
    assert rc.bandwidths(short) == rc.BANDWIDTHS
    assert rc.bandwidths(filt.replace(**{"observer.carrier_bandwidth": 90.0})) == (20.0, 60.0, 90.0, 200.0)


def test_hover_holds_the_origin_without_disturbance(short):
    h = rc.hover(short)
    assert [tuple(s.target) for s in h.reference.segments] == [(0.0, 0.0, 0.0)]
    assert not any(getattr(h.disturbance, ch) for ch in ("x", "y", "alpha", "beta"))
    assert tuple(h.simulation.initial_estimate.sigma_q) == rc.HOVER_ESTIMATE
    assert h.observer == short.observer and h.plant == short.plant


@pytest.mark.parametrize("omega", [None, 60.0])
def test_a_design_run_reports_its_simulation(short, omega):
    r = rc.design_run(short, omega, "scenario")
    run = simulate(rc.design_scenario(short, omega), mode="ehgo")
    s = run.series
    assert np.array_equal(r.run.states, run.states)
    assert r.errors["x"] == run.errors["x"].max_after_settle
    after = run.t >= short.simulation.settle_time
    assert r.errors["beta"] == np.max(np.abs(s["beta"] - s["beta_c_true"])[after])
    assert r.u2_peak == np.max(np.abs(s["u2"]))
    assert r.nu_peak == np.max(np.abs(s["beta_c_true"] - s["beta_c"]))
    names = ("beta1_hat", "beta2_hat", "varsigma_beta_hat")
    assert r.estimate_peaks == tuple(np.max(np.abs(s[n])) for n in names)
    assert r.label == ("paper" if omega is None else "filter, ω = 60 rad/s")


def test_hover_peaking_scales_like_one_over_eps_squared_for_the_paper_only(short):
    """sigma~_q(0) reaches the paper's carrier observer through nu = O(|eta_p|), amplified by
    rho/eps^2: halving eps should multiply the peak of its third estimate by about 4. The
    filter's carrier observer sees nu only through the filter: its estimates stay at round-off."""
    h = rc.hover(short)
    peaks = [rc.design_run(h.with_(eps=e), None, "hover").estimate_peaks[2] for e in (0.01, 0.005)]
    assert 2.5 < peaks[1] / peaks[0] < 4.5, peaks
    assert rc.design_run(h, 60.0, "hover").estimate_peaks[2] < 1e-9 * peaks[0]
