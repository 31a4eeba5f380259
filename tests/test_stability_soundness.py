"""Soundness of the certificate on perturbed scenarios (hypothesis).

A tighter eps* that is not sound is worse than the old one, so every draw is checked
against the simulator, independently of the certificate's own arithmetic:
khalil <= lmi, the ehgo loop at the certified eps* and at eps*/2 stays inside the
certified Omega (``Certificate.held``: ``e^T P e <= c_e``, ``V_beta <= c_beta``) for the whole
run, and on the perturbed draws certified < empirical (``verify --empirical``: the exit from
the same Omega, bisected from a short grid).

Each draw costs a full ``verify`` and two simulations, so the number of examples is small
by default; set ``LRCTL_SOUNDNESS_EXAMPLES`` for more.
"""

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from lrctl.held_set import used
from lrctl.scenario import load
from lrctl.simulation import simulate
from lrctl.stability.certificate import verify
from lrctl.stability.plant_eps import LMI_TOL

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = int(os.environ.get("LRCTL_SOUNDNESS_EXAMPLES", "3"))
BASE = load(ROOT / "analysis" / "certifiable.toml")
#: The hypothesis draws use the block-diagonal LMI alone: the cross-term chain costs about a
#: minute a verify; it is held to the simulator on BASE itself (test_certifiable_is_sound), on
#: one fixed perturbation with a short budget (test_a_perturbed_chain_is_sound) and in
#: test_cross_term.py.
BLOCK_DIAGONAL = BASE.replace(**{"certificate.cross_term_solves": None})
#: The perturbed draws' empirical grid [s]: the exit is bisected from it (BASE leaves at 0.26;
#: the block-diagonal eps* of the draws lies near 0.09, so a draw whose run at 0.04 left would
#: fail on the simulations at eps* already).
EMPIRICAL_GRID = [0.04, 0.16, 0.32]


def _held(result, eps):
    run = simulate(result.scenario.replace(**{"observer.eps": float(eps)}), mode="ehgo")
    assert run.ok, run.message
    levels = used(run, result.held)
    assert max(levels.values()) <= 1.0, (eps, levels)


def _sound(result):
    es = result.eps_star
    assert es.khalil <= es.lmi * (1 + LMI_TOL)
    if es.lmi > 0.0:
        for eps in (es.lmi, 0.5 * es.lmi):
            _held(result, eps)
    if result.empirical is not None:   # the exit from the same Omega, bisected
        assert result.empirical.eps_star is None or es.lmi < result.empirical.eps_star, (es, result.empirical)


scale = st.floats(0.7, 1.3)


def perturbed(base, *, m_Q, m_P, L, I_Q, I_P, k12, k34, pole, amplitude=0.0):
    """``base`` with the masses, inertias, L and gains scaled (k1, k2 by ``k12``; k3, k4 by
    ``k34``), a triple observer pole ``-pole``, a sinusoidal y disturbance of ``amplitude``
    (1 rad/s) and :data:`EMPIRICAL_GRID`."""
    p, g = base.plant, base.gains
    sigma = [{"amplitude": amplitude, "omega": 1.0, "phase": 0.0, "offset": 0.0}]
    return base.replace(**{
        "plant.m_Q": p.m_Q * m_Q, "plant.m_P": p.m_P * m_P, "plant.L": p.L * L,
        "plant.I_Q": p.I_Q * I_Q, "plant.I_P": p.I_P * I_P,
        "gains.k1": g.k1 * k12, "gains.k2": g.k2 * k12, "gains.k3": g.k3 * k34,
        "gains.k4": g.k4 * k34, "observer.poles": [-pole, -pole, -pole],
        "disturbance.y": sigma, "certificate.eps_grid": EMPIRICAL_GRID})


@pytest.mark.slow
@settings(max_examples=EXAMPLES, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(m_Q=scale, m_P=scale, L=scale, I_Q=scale, I_P=scale, k12=scale, k34=scale,
       pole=st.floats(0.7, 1.3), amplitude=st.floats(0.0, 0.05))
def test_perturbed_certifiable_is_sound(**factors):
    _sound(verify(perturbed(BLOCK_DIAGONAL, **factors), empirical=True))


def _pieces_held(result):
    """The runs at every cross-term piece's midpoint stay in Omega: each piece has its own
    V_eps, so each is tested (the run at eps* tests the last, at eps*/2 the block-diagonal)."""
    lmi = result.plant.lmi
    pieces = (lmi.extension, *lmi.chain)
    assert lmi.extension is not None and pieces[-1].b == result.eps_star.lmi
    assert 0.5 * result.eps_star.lmi < lmi.extension.a
    for piece in pieces:
        _held(result, 0.5 * (piece.a + piece.b))
    return pieces


@pytest.mark.slow
def test_a_perturbed_chain_is_sound():
    """The cross-term LMI and its chain off the shipped scenario: one perturbation of
    certifiable.toml with a 20-solve budget. Measured: the block-diagonal LMI (0, 0.0969], the
    extension [0.0969, 0.1300] and one chain piece [0.1300, 0.1326], against the empirical
    0.236 (1.78x); 94 s of one core, its own interval bounds included."""
    sc = perturbed(BASE, m_Q=1.1, m_P=0.9, L=1.05, I_Q=0.95, I_P=1.05, k12=1.05, k34=0.95, pole=1.1)
    result = verify(sc.replace(**{"certificate.cross_term_solves": 20}), empirical=True)
    _sound(result)
    assert len(_pieces_held(result)) >= 2   # the extension and at least one piece of the chain


@pytest.mark.slow
def test_certifiable_is_sound(verified):
    """(analysis/paper.toml, the default, is checked the same way in test_certificate.py.)
    BASE asks for the cross-term extension and its chain: eps* is the end of the last piece,
    so the run at eps* tests the last piece's certificate, the runs at each piece's midpoint
    test every piece, the run at eps*/2 the block-diagonal one."""
    result = verified(BASE)
    _sound(result)
    _pieces_held(result)
