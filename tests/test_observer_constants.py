"""Constants of one EHGO channel: the docs/theory.md §5 table and the H-infinity norm."""

import dataclasses

import numpy as np
import pytest

from lrctl.exceptions import ConfigError
from lrctl.observer import observer_coefficients
from lrctl.stability.observer_constants import (PERTURBATION_B, _gain, hamiltonian_bound_holds,
                                                hinf_norm, observer_constants)

# docs/theory.md §5: rho, lambda_min(P), lambda_max(P), ||P B||, ||(sI - A0)^-1 B||_inf
TABLE = [
    ((3, 3, 1), 0.1966, 4.3372, 4.1533, 4.3589),
    ((6, 6, 2), 0.0910, 3.9335, 3.7975, 4.2720),
]


@pytest.mark.parametrize("rho,lam_min,lam_max,pb,hinf", TABLE)
def test_analysis_table(rho, lam_min, lam_max, pb, hinf):
    c = observer_constants(rho)
    assert round(c.lambda_min, 4) == lam_min
    assert round(c.lambda_max, 4) == lam_max
    assert round(c.pb_norm, 4) == pb
    assert round(c.hinf_norm, 4) == hinf
    assert c.hinf_certified
    np.testing.assert_array_equal(c.A0, [[-rho[0], 1, 0], [-rho[1], 0, 1], [-rho[2], 0, 0]])


def test_dc_peak_is_the_closed_form():
    # (sI - A0)^-1 B at s = 0 is -A0^-1 B = (1, rho1, rho2) / rho3 up to sign.
    for rho in [(3, 3, 1), (6, 6, 2)]:
        c = observer_constants(rho)
        assert c.hinf_frequency == 0.0
        assert c.hinf_norm == pytest.approx(np.linalg.norm([1, rho[0], rho[1]]) / rho[2], rel=1e-12)


def brute_force(A, B):
    omega = np.concatenate([np.linspace(0.0, 20.0, 200001), np.geomspace(20.0, 1e5, 20000)])
    gains = np.concatenate([_gain(A, B, chunk) for chunk in np.array_split(omega, 40)])
    return float(np.max(gains)), float(omega[np.argmax(gains)])


@pytest.mark.parametrize("poles", [(-1, -1, -1), (-1, -0.5 + 0.866j, -0.5 - 0.866j),
                                   (-0.2 + 3j, -0.2 - 3j, -2), (-5, -0.3, -1)])
def test_hinf_against_dense_grid(poles):
    c = observer_constants(observer_coefficients(poles))
    brute, w = brute_force(c.A0, PERTURBATION_B)
    assert brute <= c.hinf_norm * (1 + 1e-9)
    assert brute >= c.hinf_norm * (1 - 1e-6)
    assert c.hinf_frequency == pytest.approx(w, abs=1e-3 * max(1.0, w))
    assert c.hinf_certified


def test_resonant_peak_off_dc():
    c = observer_constants(observer_coefficients((-0.2 + 3j, -0.2 - 3j, -2)))
    assert c.hinf_frequency == pytest.approx(3.0, rel=0.05)


def test_hamiltonian_test_brackets_the_norm():
    A = observer_constants((2, 2, 1)).A0
    norm, _ = hinf_norm(A, PERTURBATION_B)
    assert hamiltonian_bound_holds(A, PERTURBATION_B, norm * (1 + 1e-6))
    assert not hamiltonian_bound_holds(A, PERTURBATION_B, norm * (1 - 1e-4))


def test_linfnorm_crosscheck_or_reason():
    c = observer_constants((3, 3, 1))
    if c.hinf_crosscheck is None:
        assert "unavailable" in c.crosscheck_note
    else:
        assert c.hinf_crosscheck == pytest.approx(c.hinf_norm, rel=1e-6)


def test_poles_normalized_and_physical():
    c = observer_constants(observer_coefficients((-1, -1, -1)), eps=0.01)
    np.testing.assert_array_equal(c.rho, [3, 3, 1])
    np.testing.assert_allclose(c.normalized_poles, [-1, -1, -1], rtol=1e-10)
    np.testing.assert_allclose(c.physical_poles, [-100, -100, -100], rtol=1e-10)
    c = observer_constants((2, 2, 1), eps=0.1)
    expected = np.array([-1, -0.5 - 0.8660254j, -0.5 + 0.8660254j]) / 0.1
    np.testing.assert_allclose(np.sort_complex(c.physical_poles), np.sort_complex(expected),
                               rtol=1e-6)
    assert observer_constants((3, 3, 1)).physical_poles is None


def test_sharpened_p0():
    plain = observer_constants((3, 3, 1))
    sharp = observer_constants((3, 3, 1), sharpen=True)
    assert sharp.lyapunov.method == "lmi"
    assert sharp.lyapunov.condition_number < plain.lyapunov.condition_number
    assert sharp.hinf_norm == plain.hinf_norm


def test_frozen_and_read_only():
    c = observer_constants((3, 3, 1))
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.pb_norm = 0.0
    with pytest.raises(ValueError):
        c.A0[0, 0] = 0.0


def test_unstable_rho_names_a0():
    with pytest.raises(ConfigError) as info:
        observer_constants((-1, 1, 1))
    assert info.value.field == "A0" and "eigenvalues" in str(info.value)
