"""The one log-scale bisection (lrctl.stability.bisection)."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lrctl.stability.bisection import log_bisect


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
