"""The carrier observer study (benchmarks/carrier_designs.py): its harness and its claims.

The study's ``paper`` loop must be lrctl's own (same trajectory as ``lrctl.simulate``); the
paper's carrier estimate must peak like 1/eps^2 from an initial platform estimation error
while the two alternatives do not; the coupling ratio must scale like 1/eps^2.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from lrctl.scenario import default_scenario
from lrctl.simulation import simulate

PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "carrier_designs.py"


@pytest.fixture(scope="module")
def study():
    spec = importlib.util.spec_from_file_location("carrier_designs", PATH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_harness_paper_loop_is_lrctls_loop(study):
    """The study's own loop (which also runs the ``beta`` design) in its ``paper`` form
    against ``lrctl.simulate``: the harness is checked before it measures anything."""
    sc = default_scenario().with_(t_final=1.5)
    r = study.study_run(sc, "paper")
    ref = simulate(sc, mode="ehgo")
    for j, name in enumerate(("x", "y", "alpha", "x_dot", "y_dot", "alpha_dot", "beta", "beta_dot")):
        assert np.max(np.abs(np.interp(r["t"], ref.t, ref.series[name]) - r["X"][j])) < 1e-6, name


def test_only_the_papers_carrier_estimate_peaks_like_one_over_eps_squared(study):
    base = study.hover(default_scenario())
    carriers = {"paper": study.PAPER, "beta": None, "filter": study.Design(omega=20.0)}
    runs = {design: [study.run(base.with_(eps=eps, t_final=0.5, settle_time=0.25), design, carriers[design])
                     for eps in (0.01, 0.005)] for design in study.DESIGNS}
    peaks = {design: [r["est_peak"][2] for r in rs] for design, rs in runs.items()}
    u2 = {design: [r["u2_peak"] for r in rs] for design, rs in runs.items()}
    paper = peaks["paper"][1] / peaks["paper"][0]
    assert 3.0 < paper < 5.0  # 1/eps^2 would be 4
    assert u2["paper"][1] > 1.3 * u2["paper"][0]
    # sigma_beta = 0 in the hover: nothing to estimate; the filter design's carrier observer
    # error does not see nu at all, so its estimates stay at round-off and u2 does not grow.
    assert max(peaks["beta"][1], peaks["filter"][1]) < 1e-6 < peaks["paper"][0]
    assert abs(u2["filter"][1] / u2["filter"][0] - 1.0) < 0.05 and u2["filter"][1] < 0.2 * u2["paper"][1]


def test_coupling_ratio_scales_like_one_over_eps_squared(study):
    sc = default_scenario()
    a, b = study.coupling_ratio(sc, 0.01, 12.5), study.coupling_ratio(sc, 0.005, 12.5)
    assert a > 0 and np.isclose(b / a, 4.0)
    assert np.isclose(study.coupling_ratio(sc, 0.01, 25.0), a / 2)
