"""The empirical eps* by simulation (lrctl.empirical)."""

from pathlib import Path

import numpy as np
import pytest

from lrctl.empirical import empirical_eps
from lrctl.held_set import factor_values
from lrctl.reference import ReferenceTrajectory
from lrctl.scenario import load
from lrctl.simulation import simulate

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
def test_exit_from_omega_is_bisected(verified):
    """certifiable.toml, held to its certified Omega, stays inside at eps = 0.16; at 0.32 its
    run stays inside to t_final but the loop at rest is unstable, and at 0.64 the run leaves.
    Each grid run's samples are re-derived from an independent simulation (e computed here
    from the states and the reference); the bisection then brackets the exit to rtol, every
    probe's verdict consistent with the bracket, and the bracket holds the rest point's
    limit (it binds: the runs themselves stay inside up to 0.488)."""
    sc = load(ROOT / "analysis" / "certifiable.toml").replace(
        **{"certificate.eps_grid": [0.64, 0.16, 0.32]})
    # verify reads certificate.eps_grid only with empirical=True: the Omega of certifiable.toml
    # as shipped is this scenario's, computed once per run (conftest.verified).
    cert = verified(load(ROOT / "analysis" / "certifiable.toml"))
    omega, held = cert.omega, cert.held
    P, c_e, c_beta = omega.rule.P, omega.c_e, omega.c_beta
    # The paper's design: Omega_e of e and Omega_beta of beta~, the construction's P and levels.
    assert [(f.label, f.coordinates, f.level) for f in held] == [("Omega_e", "e", c_e), ("Omega_beta", "beta~", c_beta)]
    assert np.array_equal(held[0].weight, P)
    calls = []
    bracket = empirical_eps(sc, held, progress=lambda i, n, run: calls.append((i, run.eps)))
    assert bracket.held == held
    assert [eps for _, eps in calls[:3]] == [0.16, 0.32, 0.64]      # the grid, ascending
    assert [i for i, _ in calls] == list(range(1, len(calls) + 1))
    runs = {r.eps: r for r in bracket.runs}
    for eps in (0.16, 0.32, 0.64):
        sim = simulate(sc.replace(**{"observer.eps": eps}), mode="ehgo")
        qd = ReferenceTrajectory(sc.reference)(sim.t)
        s = sim.series
        e = np.stack([s["x"] - qd[:, 0, 0], s["y"] - qd[:, 0, 1], s["alpha"] - qd[:, 0, 2],
                      s["x_dot"] - qd[:, 1, 0], s["y_dot"] - qd[:, 1, 1],
                      s["alpha_dot"] - qd[:, 1, 2]], axis=1)
        V_e = np.einsum("ni,ij,nj->n", e, P, e)
        assert np.allclose(V_e, factor_values(sim, held[0]))
        # The paper's P_beta is the simulator's Lyapunov one: its V_beta is this factor.
        assert np.allclose(s["V_beta"], factor_values(sim, held[1]), rtol=1e-9, atol=1e-15)
        samples_inside = sim.ok and bool(np.all(V_e <= c_e) and np.all(s["V_beta"] <= c_beta))
        assert runs[eps].used["Omega_e"] == pytest.approx(np.max(V_e) / c_e, rel=1e-12)
        assert runs[eps].inside == (samples_inside and runs[eps].rest_max_real < 0.0)
        assert (runs[eps].t_exit is None) == samples_inside
    assert runs[0.16].inside and not runs[0.32].inside and not runs[0.64].inside
    assert runs[0.32].t_exit is None and runs[0.32].rest_max_real > 0.0
    assert "loop at rest is unstable" in runs[0.32].message
    assert bracket.grid_eps_star == 0.32
    assert 0.16 <= bracket.largest_inside < bracket.eps_star <= 0.32
    assert bracket.eps_star / bracket.largest_inside <= 1 + 1.01 * bracket.rtol
    for r in bracket.runs:
        assert r.inside == (r.eps <= bracket.largest_inside)
    assert bracket.largest_inside <= bracket.rest.eps_limit <= bracket.eps_star
