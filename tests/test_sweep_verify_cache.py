"""``verify = true`` in a study: one certificate per certificate key, not one per row.

Checks: the certificate key ignores exactly the tables the certificate does not read (the
loop as built and the real plant) and follows everything else; a sweep over noise seeds
and sample rates verifies once and gives every row the same verdict, with ``left_omega``
still per row; the certificate of a row with sampling, noise, rotor limits and a
mismatched plant is verify's answer for the bare scenario (its verdict, and the Omega its
runs are held to); and verify itself certifies the model: a ``[true_plant]`` does not change
what it computes.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import lrctl.stability.certificate as certificate
from lrctl.scenario import default_scenario, dumps, from_dict, to_dict
from lrctl.study import loads as load_study_text
import lrctl.sweeping as sweep_module
from lrctl.sweeping import certificate_key, sweep

AS_BUILT = {
    "implementation": {"rate_hz": 1000.0},
    "measurement": {"std": [1e-3] * 4, "bias": [0.0] * 4, "delay": 0.0, "seed": 1},
    "actuators": {"carrier_arm": 0.2, "thrust_min": [0.0, 0.0, -3.0, -3.0], "thrust_max": [12.0, 12.0, 3.0, 3.0]},
    "true_plant": {"m_P": 0.33},
}


#: ``lrctl verify --json`` of the default scenario, kept current by test_regression_json.py.
STORED = Path(__file__).resolve().parent / "data" / "regression_verify_paper.json"


@pytest.fixture(scope="module")
def bare():
    return default_scenario()


def as_built(sc, **tables):
    data = to_dict(sc)
    data.update(tables)
    return from_dict(data)


def test_the_key_ignores_the_loop_as_built_and_nothing_else(bare):
    key = certificate_key(bare)
    built = as_built(bare, **AS_BUILT)
    assert built.digest() != bare.digest() and certificate_key(built) == key
    assert certificate_key(built.replace(**{"measurement.seed": 2, "implementation.rate_hz": 2000.0})) == key
    for change in ({"observer.eps": 0.02}, {"gains.k1": 5.0}, {"plant.m_P": 0.33},
                   {"simulation.initial_estimate.beta1": 0.01}, {"certificate.delta": 0.05}):
        assert certificate_key(built.replace(**change)) != key, change


@pytest.fixture(scope="module")
def cached_sweep(tmp_path_factory, bare, verified):
    """A verify = true sweep over 2 noise seeds x 2 sample rates, counting verify calls (each
    answered by conftest's ``verified``: the bare default is the suite's most verified scenario)."""
    folder = tmp_path_factory.mktemp("verify_cache")
    (folder / "base.toml").write_text(dumps(as_built(bare, **AS_BUILT)))
    text = ('name = "cached"\nbase = "base.toml"\nverify = true\n'
            '[grid]\n"implementation.rate_hz" = [1000.0, 2000.0]\n"measurement.seed" = [1, 2]\n')
    calls = []

    def counting(sc, **kwargs):
        calls.append(sc.digest())
        return verified(sc, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(certificate, "verify", counting)
        mp.setattr(sweep_module, "_certificates", {})
        df = sweep(load_study_text(text, root=folder), out=folder / "out")
        cached = dict(sweep_module._certificates)
    return df, calls, cached


def test_rows_that_differ_in_seed_and_rate_share_one_certificate(cached_sweep):
    df, calls, cached = cached_sweep
    assert len(df) == 4 and len(calls) == 1 and len(cached) == 1
    assert df["certificate_sha256"].nunique() == 1
    for column in ("verify_passed", "verify_message", "eps_star_khalil", "eps_star_lmi"):
        assert df[column].nunique(dropna=False) == 1, column
    # omega_used and left_omega are each run's own: the run against the shared Omega.
    assert df["omega_used"].nunique() == 4 and np.all(np.isfinite(df["omega_used"]))
    outside = (df["omega_used"] > 1.0) | (df["status"] != "ok")
    assert list(df["left_omega"].astype(bool)) == list(outside)


def test_the_shared_certificate_is_verify_of_the_bare_scenario(cached_sweep, bare):
    """The certificate of a row with all four tables is `verify --json` of the bare default
    scenario (the stored regression document, to its tolerance), and its runs are held to
    that document's Omega: Omega_e at c_e and Omega_beta at c_beta."""
    _, _, cached = cached_sweep
    (found,) = cached.values()
    columns, held = found.columns, {f.label: f for f in found.held}
    stored = json.loads(STORED.read_text())
    assert stored["scenario"]["digest"] == bare.digest() == columns["certificate_sha256"]
    assert columns["verify_passed"] == stored["passed"]
    assert sorted(held) == ["Omega_beta", "Omega_e"]
    for name, found_value, value in (("c_e", held["Omega_e"].level, stored["c_e"]),
                                     ("c_beta", held["Omega_beta"].level, stored["c_beta"]),
                                     ("eps_star_khalil", columns["eps_star_khalil"], stored["eps_star"]["khalil"]),
                                     ("eps_star_lmi", columns["eps_star_lmi"], stored["eps_star"]["lmi"])):
        assert math.isclose(found_value, value, rel_tol=1e-6, abs_tol=0.0), (name, found_value, value)


def test_verify_certifies_the_model_not_the_true_plant(bare):
    from lrctl.stability.plant_eps import initial_errors

    model, mismatched = initial_errors(bare), initial_errors(bare.replace(**{"true_plant.m_P": 0.5, "true_plant.I_Q": 0.05}))
    assert np.array_equal(model.chi0, mismatched.chi0) and np.array_equal(model.chi_hat0, mismatched.chi_hat0)
