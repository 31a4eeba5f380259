"""The empirical eps* by simulation (lrctl.empirical)."""

from pathlib import Path

import numpy as np
import pytest

from lrctl.empirical import empirical_eps
from lrctl.scenario import load
from lrctl.simulation import simulate
from lrctl.stability.certificate import verify

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_empirical_bracket_and_progress():
    """certifiable.toml at eps = 0.16 leaves Omega and at 0.04, 0.08 stays inside it (the
    exit lies near 0.11). Each run's verdict is re-derived from the simulator's own logged
    V_e and V_beta."""
    sc = load(ROOT / "analysis" / "certifiable.toml").replace(
        **{"certificate.eps_grid": [0.16, 0.04, 0.08]})
    omega = verify(sc).omega
    c_e, c_beta = omega.c_e, omega.c_beta
    calls = []
    bracket = empirical_eps(sc, c_e=c_e, c_beta=c_beta,
                            progress=lambda i, n, run: calls.append((i, n, run.eps)))
    assert calls == [(1, 3, 0.04), (2, 3, 0.08), (3, 3, 0.16)]  # ascending
    runs = {r.eps: r for r in bracket.runs}
    for eps, run in runs.items():
        sim = simulate(sc.replace(**{"observer.eps": eps}), mode="ehgo")
        inside = sim.ok and bool(np.all(sim.series["V_e"] <= c_e)
                                 and np.all(sim.series["V_beta"] <= c_beta))
        assert run.inside == inside
    assert runs[0.04].inside and runs[0.08].inside and not runs[0.16].inside
    assert bracket.eps_star == 0.16 and bracket.largest_inside == 0.08
    assert runs[0.16].t_exit is not None and runs[0.16].t_exit > 0.0
