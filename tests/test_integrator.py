"""The integrator's domain checks and failure paths, on small closed loops written in Python
(``integrate`` runs as plain Python for them, the same source the EHGO loop compiles)."""

import numpy as np
import pytest

from lrctl import integrator as I


class Loop:
    """x' = f(t, x) on a state whose index 0 plays beta; rhs returns u1."""

    def __init__(self, f, u1=lambda t, x: 1.0):
        self.f, self.u1 = f, u1

    def rhs(self, t, x, dx):
        dx[:] = self.f(t, x)
        return self.u1(t, x)


def run(loop, x0, t_end=1.0, n=11, max_steps=100_000, rtol=1e-8, atol=1e-10):
    t_out = np.linspace(0.0, t_end, n)
    return I.integrate(loop, np.asarray(x0, float), t_out, rtol, atol, 0.05, max_steps, 0, I.DOPRI54)


def test_linear_decay_matches_the_exponential_with_dense_output():
    x, status, t_stop, counts = run(Loop(lambda t, x: -2.0 * x), [0.1, -0.3], n=101)
    t = np.linspace(0, 1, 101)
    assert status == I.STATUS_OK and t_stop == 1.0
    np.testing.assert_allclose(x, np.outer(np.exp(-2 * t), [0.1, -0.3]), rtol=1e-6, atol=1e-10)
    assert counts[2] == 6 * (counts[0] + counts[1]) + 1  # FSAL: six new stages a step


def test_beta_reaching_half_pi_stops_the_run_with_nan_after_it():
    # beta' = 1 from 1.5 reaches pi/2 at t = 0.0708
    x, status, t_stop, _ = run(Loop(lambda t, x: np.ones(1)), [1.5])
    assert status == I.STATUS_BETA
    assert np.pi / 2 - 1.5 <= t_stop < 0.2
    assert np.all(np.isnan(x[2:]))  # samples after the failure are never extrapolated


def test_thrust_at_or_below_zero_stops_the_run():
    loop = Loop(lambda t, x: np.zeros(1), u1=lambda t, x: 1.0 - 2.0 * t)
    _, status, t_stop, _ = run(loop, [0.0])
    assert status == I.STATUS_THRUST and 0.5 <= t_stop < 0.6


def test_finite_time_blow_up_is_a_failure_not_a_result():
    # x' = x^2 from x(0) = 1 (index 0 is the 'beta' that stays 0): blows up at t = 1
    loop = Loop(lambda t, x: np.array([0.0, x[1] ** 2]))
    x, status, t_stop, _ = run(loop, [0.0, 1.0], t_end=2.0, n=21)
    assert status in (I.STATUS_NONFINITE, I.STATUS_STEP_UNDERFLOW, I.STATUS_TOO_MANY_STEPS)
    assert t_stop <= 1.0 + 1e-6  # the singularity, to integration accuracy
    assert np.all(np.isnan(x[11:]))


def test_non_finite_derivative_is_reported():
    loop = Loop(lambda t, x: np.array([0.0, np.nan if t > 0.3 else 1.0]))
    _, status, t_stop, _ = run(loop, [0.0, 0.0])
    assert status in (I.STATUS_NONFINITE, I.STATUS_STEP_UNDERFLOW)
    assert t_stop <= 0.3 + 1e-9


def test_step_budget_is_enforced():
    _, status, _, counts = run(Loop(lambda t, x: np.cos(50 * t) * np.ones(1) * 0.01), [0.0], max_steps=5)
    assert status == I.STATUS_TOO_MANY_STEPS and counts[0] + counts[1] == 5


@pytest.mark.parametrize("code", sorted(I.STATUS_TEXT))
def test_every_status_has_a_message(code):
    assert I.STATUS_TEXT[code]
