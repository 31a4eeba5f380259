"""The bounded LMI solved at the configured eps when it lies inside the search's bracket
(:mod:`lrctl.stability.singular.configured`)."""
import dataclasses
import math

import pytest

from lrctl.stability.singular import ConstantBound, DomainFactor, InitialCondition, lmi_eps_star
from lrctl.stability.singular.configured import configured_solve
from lrctl.stability.validation import comparison_system

import numpy as np


def _system():
    """The validation case with a fast input |w| <= 1 held to the unit ball (as in
    test_eps_star's bounded mode)."""
    return dataclasses.replace(
        comparison_system((4.0, 4.0), (1.0, 0.5), (3.0, 3.0, 1.0)),
        constant_inputs=(ConstantBound("w", "fast", np.array([[0.0], [0.0], [1.0]]), 1.0,
                                       "|w| <= 1", "analytic"),),
        domain=(DomainFactor("ball", np.eye(2), np.eye(2), 1.0),),
        initial=InitialCondition(np.array([0.3, 0.0]), (np.zeros(3),)))


@pytest.fixture(scope="module")
def coarse():
    """A coarse search (tol 0.5) without, then with, an eps_check inside its bracket."""
    system = _system()
    plain = lmi_eps_star(system, eps_hi=10.0, tol=0.5)
    lo = plain.eps_star
    hi = min(step.eps for step in plain.history if not step.certified and step.eps > lo)
    inside = lo * (hi / lo) ** 0.25        # a quarter of the way up the bracket (log scale)
    return system, plain, lo, hi, inside, lmi_eps_star(system, eps_hi=10.0, tol=0.5,
                                                       eps_check=inside)


def test_configured_eps_inside_the_bracket_is_solved(coarse):
    system, plain, lo, hi, inside, checked = coarse
    fine = lmi_eps_star(system, eps_hi=10.0, tol=0.01)
    assert plain.configured is None
    assert lo < inside < hi and hi / lo > 1.2
    c = checked.configured
    assert c.solved and c.bracket == (lo, hi) and c.eps == inside
    # The truth (a fine search) decides what the direct solve must say.
    assert c.certified == (inside <= fine.eps_star)
    assert c.certified, "the test point should lie below the fine eps*"
    assert checked.eps_star == inside and c.rho < 1.0 and c.rate > 0.0
    assert "solved directly" in checked.reason
    # The kept certificate is the one at the configured eps: its own re-checked levels.
    assert checked.ultimate_level < checked.level


def test_configured_eps_outside_the_bracket_is_not_solved(coarse):
    system, plain, lo, hi, _, _ = coarse
    below = lmi_eps_star(system, eps_hi=10.0, tol=0.5, eps_check=0.5 * lo)
    assert below.configured.certified and not below.configured.solved
    assert below.eps_star == plain.eps_star
    above = lmi_eps_star(system, eps_hi=10.0, tol=0.5, eps_check=2.0 * hi)
    assert not above.configured.certified and not above.configured.solved
    assert above.eps_star == plain.eps_star


class _Search:
    """What configured_solve reads of a BoundedSearch."""

    def __init__(self, eps_check, certify):
        self.eps_check, self.eps_hi, self.certify = eps_check, 1.0, certify
        self.ridge, self.last_rho, self.calls = {}, math.inf, 0

    def attempt(self, eps):
        self.calls += 1
        self.ridge[math.log(eps)] = math.log(0.5)
        self.last_rho = 0.9 if self.certify else 1.3
        return self.certify


@pytest.mark.parametrize("eps, lo, hi, solved, certified", [
    (None, 0.1, 0.2, None, None),
    (0.15, None, None, False, False),      # nothing certified
    (0.1, 0.1, 0.2, False, True),          # at lo: the search's certificate covers it
    (0.2, 0.1, 0.2, False, False),         # at hi: a candidate as large failed
    (2.0, 0.1, None, False, False),        # above eps_hi
    (0.15, 0.1, 0.2, True, True),
    (0.15, 0.1, None, True, True),         # no candidate failed (max_steps)
])
def test_configured_solve_branches(eps, lo, hi, solved, certified):
    search = _Search(eps, certify=True)
    out = configured_solve(search, lo, hi)
    if eps is None:
        assert out is None
        return
    assert (out.solved, out.certified) == (solved, certified)
    assert search.calls == int(solved)
    if solved:
        assert out.rho == 0.9 and out.rate == pytest.approx(0.5)
    failing = configured_solve(_Search(0.15, certify=False), 0.1, 0.2)
    assert failing.solved and not failing.certified and failing.rho == 1.3
