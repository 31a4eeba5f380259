"""The carrier designs side by side (lrctl.reporting.carrier): the scenarios it builds, the
numbers of a run against the simulation they come from, the runs it reuses, and the peaking
they are meant to show (the paper's carrier estimates peak like 1/eps^2 on the hover, the
filter's do not; the eps-scaled filter's u2 peaks like 1/eps^2 instead)."""

from __future__ import annotations

import numpy as np
import pytest

from lrctl.reporting import carrier as rc
from lrctl.simulation import simulate


@pytest.fixture(scope="module")
def short(default_sc):
    return default_sc.with_(t_final=1.5)


def test_design_scenarios_change_only_the_carrier(short):
    paper, filt = rc.design_scenario(short, rc.PAPER), rc.design_scenario(short, rc.Design(omega=60.0))
    scaled = rc.design_scenario(short, rc.Design(ratio=0.5))
    assert (paper.observer.carrier, paper.observer.filter_bandwidth) == ("paper", None)
    assert (filt.observer.carrier, filt.observer.carrier_bandwidth) == ("filter", 60.0)
    assert (scaled.observer.carrier_bandwidth_ratio, scaled.observer.filter_bandwidth) == (0.5, 0.5 / short.observer.eps)
    assert paper.replace(**{"observer.carrier": None}) == short
    assert rc.design_scenario(scaled, rc.Design(omega=60.0)) == filt  # the ratio is cleared
    fixed = tuple(rc.Design(omega=w) for w in rc.BANDWIDTHS)
    assert rc.designs(short) == (rc.PAPER, *fixed, rc.Design(ratio=rc.RATIO))
    assert rc.designs(filt.replace(**{"observer.carrier_bandwidth": 90.0})) == (
        rc.PAPER, *(rc.Design(omega=w) for w in (20.0, 60.0, 90.0, 200.0)), rc.Design(ratio=rc.RATIO))
    assert rc.designs(scaled) == (rc.PAPER, *fixed, rc.Design(ratio=0.5), rc.Design(ratio=rc.RATIO))
    assert rc.Design(ratio=0.5).label(0.01) == "filter, ω = 0.5/ε = 50 rad/s"
    with pytest.raises(ValueError):
        rc.Design(omega=1.0, ratio=1.0)


def test_the_loop_key_is_the_simulated_loop(short):
    """Equal keys for the designs that simulate alike (absent and explicit paper; a ratio and
    its fixed omega at that eps; any simulation.mode, the runs being ehgo), different keys
    otherwise; a key shared is a run shared, bit for bit."""
    key = rc.loop_key
    scaled = rc.design_scenario(short, rc.Design(ratio=0.5))
    assert key(short) == key(rc.design_scenario(short, rc.PAPER)) == key(short.with_(mode="state"))
    assert key(scaled) == key(rc.design_scenario(short, rc.Design(omega=0.5 / short.observer.eps)))
    assert key(scaled) != key(rc.design_scenario(short, rc.Design(omega=60.0)))
    assert key(scaled.with_(eps=0.005)) != key(rc.design_scenario(short.with_(eps=0.005), rc.Design(omega=50.0)))
    a, b = (simulate(sc, mode="ehgo") for sc in (scaled, rc.design_scenario(short, rc.Design(omega=50.0))))
    assert np.array_equal(a.states, b.states) and np.array_equal(a.estimates, b.estimates)


def test_hover_holds_the_origin_without_disturbance(short):
    h = rc.hover(short)
    assert [tuple(s.target) for s in h.reference.segments] == [(0.0, 0.0, 0.0)]
    assert not any(getattr(h.disturbance, ch) for ch in ("x", "y", "alpha", "beta"))
    assert tuple(h.simulation.initial_estimate.sigma_q) == rc.HOVER_ESTIMATE
    assert h.observer == short.observer and h.plant == short.plant


@pytest.mark.parametrize("design", [rc.PAPER, rc.Design(omega=60.0), rc.Design(ratio=0.5)], ids=["paper", "fixed", "scaled"])
def test_a_design_run_reports_its_simulation(short, design):
    r = rc.design_run(short, design, "scenario")
    run = simulate(rc.design_scenario(short, design), mode="ehgo")
    s = run.series
    assert np.array_equal(r.run.states, run.states)
    assert r.errors["x"] == run.errors["x"].max_after_settle
    after = run.t >= short.simulation.settle_time
    assert r.errors["beta"] == np.max(np.abs(s["beta"] - s["beta_c_true"])[after])
    assert r.u2_peak == np.max(np.abs(s["u2"]))
    assert r.nu_peak == np.max(np.abs(s["beta_c_true"] - s["beta_c"]))
    names = ("beta1_hat", "beta2_hat", "varsigma_beta_hat")
    assert r.estimate_peaks == tuple(np.max(np.abs(s[n])) for n in names)
    assert r.label == design.label(short.observer.eps)
    # A run handed in is used as it is (compare matched its loop key): nothing is simulated.
    assert rc.design_run(short, design, "scenario", run).run is run


def test_hover_peaking_scales_like_one_over_eps_squared_for_the_paper_only(short):
    """sigma~_q(0) reaches the paper's carrier observer through nu = O(|eta_p|), amplified by
    rho/eps^2: halving eps should multiply the peak of its third estimate by about 4. The
    filter's carrier observer sees nu only through the filter: its estimates stay at round-off."""
    h = rc.hover(short)
    peaks = [rc.design_run(h.with_(eps=e), rc.PAPER, "hover").estimate_peaks[2] for e in (0.01, 0.005)]
    assert 2.5 < peaks[1] / peaks[0] < 4.5, peaks
    assert rc.design_run(h, rc.Design(omega=60.0), "hover").estimate_peaks[2] < 1e-9 * peaks[0]


def test_the_eps_scaled_filters_u2_peak_grows_like_one_over_eps_squared_on_the_hover(short):
    """The filter starts at rest on beta(0), the command beta^c-hat(0) is off by nu(0), and the
    feed-forward I_Q omega^2 (beta^c-hat - beta_f) is u2's first value: with omega = c/eps its
    peak is I_Q c^2 |nu(0)| / eps^2 (halving eps: 4 times), with a fixed omega it stays."""
    h = rc.hover(short)
    scaled = [rc.design_run(h.with_(eps=e), rc.Design(ratio=0.5), "hover") for e in (0.01, 0.005)]
    fixed = [rc.design_run(h.with_(eps=e), rc.Design(omega=50.0), "hover") for e in (0.01, 0.005)]
    I_Q = short.plant.I_Q
    for r in scaled:
        s = r.run.series
        nu0 = s["beta_c"][0] - s["beta"][0]
        assert r.u2_peak == pytest.approx(I_Q * (0.5 / r.eps) ** 2 * abs(nu0), rel=0.05)
    assert 3.5 < scaled[1].u2_peak / scaled[0].u2_peak < 4.5
    assert fixed[0].u2_peak == scaled[0].u2_peak and abs(fixed[1].u2_peak / fixed[0].u2_peak - 1.0) < 0.05
