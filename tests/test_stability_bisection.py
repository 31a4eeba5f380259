"""The one log-scale bisection (lrctl.stability.bisection)."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lrctl.stability.bisection import log_bisect, log_illinois


@settings(max_examples=50, deadline=None)
@given(st.floats(-8.0, 8.0), st.floats(1e-12, 1e-2))
def test_brackets_the_boundary(log_x, rtol):
    x_star = 10.0 ** log_x
    b = log_bisect(lambda x: x <= x_star, 1e-9, 1e9, rtol=rtol)
    assert b.converged and b.lo <= x_star < b.hi and b.hi / b.lo <= 1.0 + rtol
    # Geometric halving: about log2(log(hi/lo) / log(1 + rtol)) steps, never more than one over.
    assert b.steps <= math.ceil(math.log2(math.log(1e18) / math.log1p(rtol))) + 1


def test_never_evaluates_the_ends_and_honours_max_steps():
    seen = []
    b = log_bisect(lambda x: seen.append(x) or x <= 3.0, 1.0, 100.0, rtol=1e-9, max_steps=4)
    assert len(seen) == 4 == b.steps and 1.0 not in seen and 100.0 not in seen
    assert not b.converged and b.lo <= 3.0 < b.hi
    assert log_bisect(lambda x: True, 1.0, 2.0, rtol=0.5, max_steps=0).steps == 0


@pytest.mark.parametrize("lo, hi, rtol", [(0.0, 1.0, 1e-3), (2.0, 1.0, 1e-3), (1.0, 2.0, 0.0)])
def test_rejects_a_bad_interval(lo, hi, rtol):
    with pytest.raises(ValueError):
        log_bisect(lambda x: True, lo, hi, rtol=rtol)


@settings(max_examples=50, deadline=None)
@given(st.floats(-6.0, 6.0), st.floats(0.5, 8.0), st.floats(1e-9, 1e-2))
def test_illinois_brackets_the_zero_of_a_smooth_score(log_x, power, rtol):
    """A score ``p ln(x / x*)`` (the LMI's ln rho near eps* is about that): the bracket is a
    bisection's, and it takes no more steps than the bisection would."""
    x_star = 10.0 ** log_x

    def score(x):
        return power * math.log(x / x_star)

    lo, hi = x_star / 50.0, x_star * 30.0
    b = log_illinois(score, lo, hi, f_lo=score(lo), f_hi=score(hi), rtol=rtol)
    assert b.converged and b.lo <= x_star * (1 + 1e-12) and x_star * (1 - 1e-12) < b.hi
    assert b.hi / b.lo <= 1.0 + rtol
    bisect = log_bisect(lambda x: score(x) < 0.0, lo, hi, rtol=rtol)
    assert b.steps <= bisect.steps


def test_illinois_keeps_the_bracket_when_the_score_misleads():
    """A score that is wrong in size (but right in sign) and infinite on the rejected side:
    the bracket still closes on the boundary; an infinite end gives geometric midpoints."""
    seen = []

    def score(x):
        seen.append(x)
        return -1e-6 if x <= 3.0 else math.inf

    b = log_illinois(score, 1.0, 100.0, f_lo=-1e-6, f_hi=math.inf, rtol=1e-6)
    assert b.converged and b.lo <= 3.0 < b.hi and 1.0 not in seen and 100.0 not in seen
    assert not log_illinois(score, 1.0, 100.0, f_lo=-1.0, f_hi=1.0, rtol=1e-9,
                            max_steps=3).converged


@pytest.mark.parametrize("f_lo, f_hi", [(0.0, 1.0), (-1.0, -0.5), (1.0, 2.0)])
def test_illinois_rejects_scores_that_do_not_bracket(f_lo, f_hi):
    with pytest.raises(ValueError, match="f_lo"):
        log_illinois(lambda x: 0.0, 1.0, 2.0, f_lo=f_lo, f_hi=f_hi, rtol=1e-3)
